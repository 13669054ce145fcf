//! `daq-foxglove`'s bridge: the daemon's services served over the Foxglove
//! WebSocket protocol, by the Foxglove SDK's server.
//!
//! ```text
//! iceoryx2 subscribers          ring (4096, drops oldest)       server side
//! state, health, events,  -->   never waits for the reader  --> JSON (the recorder's), log
//! config (this thread)                                          to the SDK's channels; the
//!                                                               SDK's per-client outbox
//!                                                               drops oldest for a slow client
//! ```
//!
//! Neither a slow browser nor a slow server side ever stalls the
//! subscriber: what is lost is counted where it is lost ([`BridgeStats`],
//! published on `daq-foxglove/stats`), and a client sees its own losses as
//! gaps in `rig/state`'s `seq`. A client that stops reading altogether is
//! closed after [`stalled::STALL_LIMIT`], its outbox freed.

pub mod commands;
pub mod nodelay;
pub mod outlet;
pub mod ring;
pub mod stalled;

use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use daq::Config;
use daq_ipc::{self as ipc, ConfigText, Event, Health, IpcConfig, TickState};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{SinkId, WebSocketServer};

pub use outlet::{BridgeStats, LOG_TOPIC, Outlet, STATS_TOPIC};
use ring::Ring;

/// Messages the ring holds: 4 s of ticks at 1 kHz.
pub const RING_CAPACITY: usize = 4096;
/// Messages each client's outbox in the SDK holds before it drops the
/// oldest, unless `--client-backlog` says otherwise: the SDK's default,
/// one second of ticks, behind the kernel's socket buffers (which hold
/// several seconds more for a client that pauses). A client that stops
/// reading holds this many messages in the bridge (about 0.6 kB each) until
/// it is closed ([`stalled::STALL_LIMIT`]).
pub const CLIENT_BACKLOG: usize = 1024;

/// What the bridge serves, and where.
#[derive(Debug, Clone)]
pub struct Options {
    /// Where the daemon's services are.
    pub ipc: IpcConfig,
    /// The address to listen on.
    pub bind: IpAddr,
    /// The port to listen on (0: any free one, printed).
    pub port: u16,
    /// Ticks a second on `rig/state` (`None`: every tick).
    pub state_rate_hz: Option<f64>,
    /// Serve the command services and the gain parameters.
    pub allow_commands: bool,
    /// Stop by itself after this long.
    pub duration: Option<Duration>,
    /// Messages each client's outbox holds ([`CLIENT_BACKLOG`] by default).
    pub client_backlog: usize,
}

/// One message from the daemon, on its way to the server side.
enum Message {
    State(TickState),
    Health(Health),
    Event(Event),
    Config(Box<ConfigText>),
}

/// What the subscriber side counts for the server side's reports.
struct Counts {
    received_ticks: AtomicU64,
    missed_by_subscriber: AtomicU64,
    clients: AtomicU64,
    /// Subscriptions made since the server side last looked: (topic, the
    /// client's sink), for [`Outlet::replay`].
    joined: Mutex<Vec<(String, SinkId)>>,
    subscribed: Summary,
    unsubscribed: Summary,
    connected: Summary,
    left: Summary,
    closed: Summary,
}

impl Default for Counts {
    fn default() -> Self {
        Self {
            received_ticks: AtomicU64::default(),
            missed_by_subscriber: AtomicU64::default(),
            clients: AtomicU64::default(),
            joined: Mutex::default(),
            subscribed: Summary::new("subscriptions"),
            unsubscribed: Summary::new("unsubscriptions"),
            connected: Summary::new("connections"),
            left: Summary::new("departures"),
            closed: Summary::new("stalled clients closed"),
        }
    }
}

/// Lines of one kind on standard error, at most one a second: the first
/// at once, then how many came since, the latest named.
#[derive(Debug)]
pub struct Summary {
    kind: &'static str,
    inner: Mutex<SummaryState>,
}

#[derive(Debug)]
struct SummaryState {
    printed: Option<Instant>,
    pending: u64,
    latest: String,
}

impl Summary {
    /// Lines of `kind` ("subscriptions", ...).
    pub fn new(kind: &'static str) -> Self {
        Self {
            kind,
            inner: Mutex::new(SummaryState {
                printed: None,
                pending: 0,
                latest: String::new(),
            }),
        }
    }

    /// One more at `now`: the line to print now, if any.
    pub fn note(&self, now: Instant, line: String) -> Option<String> {
        let mut s = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        s.pending += 1;
        s.latest = line;
        Self::due(self.kind, &mut s, now)
    }

    /// What is left to say at `now`, if a second has passed since the last line.
    pub fn flush(&self, now: Instant) -> Option<String> {
        let mut s = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        Self::due(self.kind, &mut s, now)
    }

    fn due(kind: &str, s: &mut SummaryState, now: Instant) -> Option<String> {
        if s.pending == 0
            || s.printed
                .is_some_and(|t| now.duration_since(t) < Duration::from_secs(1))
        {
            return None;
        }
        let line = if s.pending == 1 {
            std::mem::take(&mut s.latest)
        } else {
            format!("{} {kind} (the latest: {})", s.pending, s.latest)
        };
        s.pending = 0;
        s.printed = Some(now);
        Some(line)
    }
}

fn say(line: Option<String>) {
    if let Some(line) = line {
        eprintln!("daq-foxglove: {line}");
    }
}

/// Says on standard error who connects and what they subscribe to (at
/// most a line a second of each kind: any client could flood the log),
/// counts the clients and notes each new subscription.
struct Listener(Arc<Counts>);

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        say(self.0.subscribed.note(
            Instant::now(),
            format!("client {} subscribed to {}", client.id(), channel.topic()),
        ));
        if let Some(sink) = client.sink_id() {
            let mut joined = self.0.joined.lock().unwrap_or_else(|e| e.into_inner());
            joined.push((channel.topic().to_owned(), sink));
        }
    }

    fn on_unsubscribe(&self, client: Client, channel: ChannelView) {
        say(self.0.unsubscribed.note(
            Instant::now(),
            format!(
                "client {} unsubscribed from {}",
                client.id(),
                channel.topic()
            ),
        ));
    }

    fn on_client_connect(&self) {
        let n = self.0.clients.fetch_add(1, Ordering::Relaxed) + 1;
        say(self
            .0
            .connected
            .note(Instant::now(), format!("a client connected ({n} now)")));
    }

    fn on_client_disconnect(&self) {
        let n = self
            .0
            .clients
            .fetch_sub(1, Ordering::Relaxed)
            .saturating_sub(1);
        say(self
            .0
            .left
            .note(Instant::now(), format!("a client left ({n} now)")));
    }
}

/// The server side: takes the ring's messages to the channels until the
/// ring is closed and empty; the counts once a second.
fn serve(
    ring: &Ring<Message>,
    mut outlet: Outlet,
    counts: &Counts,
    gate: Option<&commands::Gate>,
    port: u16,
) -> BridgeStats {
    let mut batch = Vec::with_capacity(RING_CAPACITY);
    let mut latest_ns = None;
    let mut reported = Instant::now();
    let mut watched = Instant::now();
    let mut watch = stalled::StallWatch::new();
    let mut trim = false;
    while ring.drain_into(&mut batch, Duration::from_millis(100)) {
        for message in batch.drain(..) {
            match message {
                Message::State(s) => {
                    latest_ns = Some(s.time_ns);
                    outlet.state(&s);
                }
                Message::Health(h) => outlet.health(&h),
                Message::Event(e) => outlet.event(&e),
                Message::Config(c) => {
                    // Parsed once, for the gate's gains and the outlet's
                    // limits and loop rate.
                    let config = Config::from_toml_str(&c.toml()).ok();
                    if let (Some(gate), Some(config)) = (gate, &config) {
                        gate.announce(config);
                    }
                    outlet.config(&c, config, latest_ns.unwrap_or_default());
                }
            }
        }
        let joined = std::mem::take(&mut *counts.joined.lock().unwrap_or_else(|e| e.into_inner()));
        for (topic, sink) in joined {
            outlet.replay(&topic, sink);
        }
        outlet.counts.received_ticks = counts.received_ticks.load(Ordering::Relaxed);
        outlet.counts.missed_by_subscriber = counts.missed_by_subscriber.load(Ordering::Relaxed);
        outlet.counts.dropped_by_ring = ring.dropped();
        outlet.counts.clients = counts.clients.load(Ordering::Relaxed);
        if watched.elapsed() >= Duration::from_secs(1) {
            watched = Instant::now();
            if trim {
                // The clients closed a second ago are gone by now: give
                // their outboxes' memory back to the system (glibc keeps
                // freed memory otherwise).
                // SAFETY: malloc_trim(3) only releases free heap memory.
                unsafe { libc::malloc_trim(0) };
            }
            trim = close_stalled(port, &mut watch, watched, counts, &mut outlet.counts) > 0;
        }
        if reported.elapsed() >= Duration::from_secs(1)
            && let Some(t) = latest_ns
        {
            reported = Instant::now();
            outlet.stats(t);
            for summary in [
                &counts.subscribed,
                &counts.unsubscribed,
                &counts.connected,
                &counts.left,
                &counts.closed,
            ] {
                say(summary.flush(reported));
            }
        }
    }
    outlet.counts
}

/// Closes the connections on `port` that have acknowledged nothing of
/// what waits for them for [`stalled::STALL_LIMIT`], saying so (at most a
/// line a second) and counting them; how many it closed.
fn close_stalled(
    port: u16,
    watch: &mut stalled::StallWatch<stalled::Connection>,
    now: Instant,
    counts: &Counts,
    stats: &mut BridgeStats,
) -> usize {
    let samples = stalled::connections(port);
    let stalled = watch.stalled(now, &samples, stalled::STALL_LIMIT);
    for (fd, peer) in &stalled {
        let (fd, peer) = (*fd, peer);
        let waiting = samples
            .iter()
            .find(|(c, _)| c.0 == fd && &c.1 == peer)
            .map_or(0, |(_, s)| s.unsent);
        stalled::close(fd);
        stats.closed_stalled_clients += 1;
        say(counts.closed.note(
            now,
            format!(
                "closed the connection of {peer}: it read nothing for {} s ({waiting} bytes waiting in its socket, its outbox full)",
                stalled::STALL_LIMIT.as_secs()
            ),
        ));
    }
    stalled.len()
}

/// The URL a client opens: `ws://127.0.0.1:8765`, `ws://[::1]:8765`.
pub fn url(bind: IpAddr, port: u16) -> String {
    format!("ws://{}", SocketAddr::new(bind, port))
}

/// Serves the daemon's services until `stop` is set or the duration ends;
/// the counts when it ends. `on_listening` gets the port it listens on.
pub fn run(
    options: &Options,
    stop: &AtomicBool,
    on_listening: impl FnOnce(u16),
) -> Result<BridgeStats, String> {
    let c = &options.ipc;
    let node = ipc::node(c, "daq_foxglove").map_err(|e| e.to_string())?;
    let state = ipc::open_state_subscriber(&node, c, c.state_buffer).map_err(|e| e.to_string())?;
    let health = ipc::open_health_subscriber(&node, c).map_err(|e| e.to_string())?;
    let events = ipc::open_events_subscriber(&node, c).map_err(|e| e.to_string())?;
    let config = ipc::open_config_subscriber(&node, c).map_err(|e| e.to_string())?;
    if let Some(line) = daq::cli::waiting_unless_served("daq-foxglove", c) {
        eprintln!("{line}");
    }

    let counts = Arc::new(Counts::default());
    let outlet = Outlet::new(options.state_rate_hz)?;
    let mut server = WebSocketServer::new()
        .name("daq-foxglove")
        .bind(options.bind.to_string(), options.port)
        .message_backlog_size(options.client_backlog)
        .listener(Arc::new(Listener(Arc::clone(&counts))));
    let gate = if options.allow_commands {
        let gate = commands::Gate::start(c)?;
        server = server
            .supported_encodings(commands::DISARM_ENCODINGS)
            .services(commands::services(&gate))
            .parameter_handler(Arc::new(commands::GainParameters(Arc::clone(&gate))));
        Some(gate)
    } else {
        None
    };
    let handle = server.start_blocking().map_err(|e| {
        format!(
            "--bind {} --port {}: cannot listen there: {e}",
            options.bind, options.port
        )
    })?;
    if nodelay::set_on_listener(handle.port()) == 0 {
        eprintln!(
            "daq-foxglove: could not set TCP_NODELAY on the server's socket: ticks may reach a client tens of ms late"
        );
    }
    on_listening(handle.port());

    let ring = Arc::new(Ring::new(RING_CAPACITY));
    let server_side = {
        let ring = Arc::clone(&ring);
        let counts = Arc::clone(&counts);
        let gate = gate.clone();
        let port = handle.port();
        std::thread::Builder::new()
            .name("daq-foxglove-serve".into())
            .spawn(move || serve(&ring, outlet, &counts, gate.as_deref(), port))
            .map_err(|e| format!("cannot start the server side: {e}"))?
    };

    let started = Instant::now();
    let mut last_seq: Option<u64> = None;
    while !stop.load(Ordering::Relaxed) && options.duration.is_none_or(|d| started.elapsed() < d) {
        let mut idle = true;
        // The configuration first: its loop rate decides what
        // `--state-rate` lets through.
        while let Ok(Some(sample)) = config.receive() {
            idle = false;
            ring.push(Message::Config(Box::new(*sample.payload())));
        }
        while let Ok(Some(sample)) = state.receive() {
            let s = *sample.payload();
            drop(sample);
            idle = false;
            counts.received_ticks.fetch_add(1, Ordering::Relaxed);
            if let Some(last) = last_seq
                && s.seq > last + 1
            {
                counts
                    .missed_by_subscriber
                    .fetch_add(s.seq - last - 1, Ordering::Relaxed);
            }
            last_seq = Some(s.seq);
            ring.push(Message::State(s));
        }
        while let Ok(Some(sample)) = events.receive() {
            idle = false;
            ring.push(Message::Event(*sample.payload()));
        }
        while let Ok(Some(sample)) = health.receive() {
            idle = false;
            ring.push(Message::Health(*sample.payload()));
        }
        if idle {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    ring.close();
    let stats = server_side
        .join()
        .map_err(|_| "the server side panicked".to_owned())?;
    let stuck = stalled::close_stuck(handle.port(), Duration::from_millis(500));
    if stuck > 0 {
        eprintln!("daq-foxglove: closed {stuck} clients that read nothing, to stop");
    }
    handle.stop().wait_blocking();
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_ipv6_address_is_bracketed_in_the_url() {
        assert_eq!(url("::1".parse().unwrap(), 18772), "ws://[::1]:18772");
        assert_eq!(
            url("127.0.0.1".parse().unwrap(), 8765),
            "ws://127.0.0.1:8765"
        );
    }

    #[test]
    fn a_flood_of_subscriptions_is_a_line_a_second() {
        let s = Summary::new("subscriptions");
        let t0 = Instant::now();
        let mut lines = Vec::new();
        for i in 0..20_000u64 {
            let now = t0 + Duration::from_micros(i * 20); // 0.4 s of them
            lines.extend(s.note(now, format!("client {i} subscribed to rig/state")));
        }
        assert_eq!(lines, ["client 0 subscribed to rig/state"]);
        assert_eq!(s.flush(t0 + Duration::from_millis(500)), None);
        assert_eq!(
            s.flush(t0 + Duration::from_secs(1)).as_deref(),
            Some("19999 subscriptions (the latest: client 19999 subscribed to rig/state)")
        );
        assert_eq!(s.flush(t0 + Duration::from_secs(5)), None);
        // Quiet for a while: the next one at once.
        assert!(s.note(t0 + Duration::from_secs(6), "x".into()).is_some());
    }
}
