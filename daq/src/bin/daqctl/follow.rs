//! Following the daemon's publish-subscribe services live: `daqctl echo`
//! (every message as a JSON line, the MCAP recorder's own encoding) and
//! `daqctl events` (state changes, faults and commands in words). What
//! `hz` and `watch` read comes through here too.

use std::time::{Duration, Instant};

use clap::ValueEnum;
use daq::Config;
use daq_ipc::{self as ipc, ConfigText, Event, Health, TickState, text};
use daq_record::schema::{self, ConfigMessage};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ipc::Service as Ipc;

/// One of the daemon's publish-subscribe services.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Topic {
    /// Every tick (1 kHz).
    State,
    /// Health figures, once a second.
    Health,
    /// State changes, faults, commands, the stop.
    Events,
    /// The daemon's configuration.
    Config,
}

/// One message of a service.
pub enum Message {
    /// A tick.
    State(TickState),
    /// A health report.
    Health(Health),
    /// An event.
    Event(Event),
    /// The configuration.
    Config(Box<ConfigText>),
}

impl Message {
    /// Its sequence number (`None`: the configuration has none).
    pub fn seq(&self) -> Option<u64> {
        match self {
            Message::State(s) => Some(s.seq),
            Message::Health(h) => Some(h.seq),
            Message::Event(e) => Some(e.seq),
            Message::Config(_) => None,
        }
    }

    /// The time it carries, ns (`None`: the configuration has none).
    pub fn time_ns(&self) -> Option<u64> {
        match self {
            Message::State(s) => Some(s.time_ns),
            Message::Health(h) => Some(h.time_ns),
            Message::Event(e) => Some(e.time_ns),
            Message::Config(_) => None,
        }
    }

    /// Its JSON, as the recorder and daq-foxglove encode it.
    pub fn json(&self, buffer: &mut Vec<u8>) {
        match self {
            Message::State(s) => schema::encode(s, buffer),
            Message::Health(h) => schema::encode(h, buffer),
            Message::Event(e) => schema::encode(e, buffer),
            Message::Config(c) => schema::encode(&ConfigMessage::from(&**c), buffer),
        }
    }
}

enum Port {
    State(Subscriber<Ipc, TickState, ()>),
    Health(Subscriber<Ipc, Health, ()>),
    Events(Subscriber<Ipc, Event, ()>),
    Config(Subscriber<Ipc, ConfigText, ()>),
}

/// A subscriber to one service, under a deadline.
pub struct Follow {
    port: Port,
    // The port lives as long as its node.
    _node: iceoryx2::node::Node<Ipc>,
    deadline: Option<Instant>,
}

impl Follow {
    /// Subscribes to `topic` (the state with its whole buffer, so that
    /// nothing is missed between reads), saying on standard error where it
    /// waits; it ends after `duration` if one is given.
    pub fn open(config: &Config, topic: Topic, duration: Option<Duration>) -> Result<Self, String> {
        let c = &config.ipc;
        let node = ipc::node(c, "daqctl").map_err(|e| e.to_string())?;
        let port = match topic {
            Topic::State => Port::State(
                ipc::open_state_subscriber(&node, c, c.state_buffer).map_err(|e| e.to_string())?,
            ),
            Topic::Health => {
                Port::Health(ipc::open_health_subscriber(&node, c).map_err(|e| e.to_string())?)
            }
            Topic::Events => {
                Port::Events(ipc::open_events_subscriber(&node, c).map_err(|e| e.to_string())?)
            }
            Topic::Config => {
                Port::Config(ipc::open_config_subscriber(&node, c).map_err(|e| e.to_string())?)
            }
        };
        if let Some(line) = daq::cli::waiting_unless_served("daqctl", c) {
            eprintln!("{line}");
        }
        Ok(Self {
            port,
            _node: node,
            deadline: duration.map(|d| Instant::now() + d),
        })
    }

    fn receive(&self) -> Option<Message> {
        match &self.port {
            Port::State(s) => s
                .receive()
                .ok()
                .flatten()
                .map(|m| Message::State(*m.payload())),
            Port::Health(s) => s
                .receive()
                .ok()
                .flatten()
                .map(|m| Message::Health(*m.payload())),
            Port::Events(s) => s
                .receive()
                .ok()
                .flatten()
                .map(|m| Message::Event(*m.payload())),
            Port::Config(s) => s
                .receive()
                .ok()
                .flatten()
                .map(|m| Message::Config(Box::new(*m.payload()))),
        }
    }

    /// The next message, waiting for it; `None` once the duration is over.
    pub fn next_message(&self) -> Option<Message> {
        loop {
            if self.deadline.is_some_and(|d| Instant::now() >= d) {
                return None;
            }
            if let Some(m) = self.receive() {
                return Some(m);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Every message there is now, without waiting.
    pub fn pending(&self) -> impl Iterator<Item = Message> + '_ {
        std::iter::from_fn(|| self.receive())
    }

    /// Whether the duration is over.
    pub fn over(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

/// `daqctl echo`: every message as one JSON line, `count` of them at most.
pub fn echo(follow: &Follow, count: Option<u64>) {
    let mut buffer = Vec::with_capacity(2048);
    let mut printed = 0;
    while count.is_none_or(|n| printed < n) {
        let Some(message) = follow.next_message() else {
            break;
        };
        message.json(&mut buffer);
        println!("{}", String::from_utf8_lossy(&buffer));
        printed += 1;
    }
}

/// `daqctl events`: each event in words, with its tick and time, and a
/// gap in their numbers said where it is; `count` of them at most.
pub fn events(follow: &Follow, count: Option<u64>) {
    let mut printed = 0;
    let mut last_seq: Option<u64> = None;
    while count.is_none_or(|n| printed < n) {
        let Some(Message::Event(e)) = follow.next_message() else {
            break;
        };
        if let Some(last) = last_seq
            && e.seq > last + 1
        {
            println!("({} events lost before this one)", e.seq - last - 1);
        }
        last_seq = Some(e.seq);
        let (severity, words) = text::describe(&e);
        let mark = match severity {
            text::Severity::Info => "",
            text::Severity::Warning => "warning: ",
            text::Severity::Error => "error: ",
        };
        println!(
            "event {} at tick {} (t = {:.3} s): {mark}{words}",
            e.seq,
            e.tick_seq,
            e.time_ns as f64 * 1e-9
        );
        printed += 1;
    }
}
