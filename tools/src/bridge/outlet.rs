//! The bridge's Foxglove channels and what goes out on each: the daemon's
//! messages as the MCAP recorder writes them (its JSON encoding and JSON
//! Schemas, [`daq_record::schema`]), logged at their ticks' times; the
//! supervisor's state changes and faults on a `foxglove.Log` channel; and
//! the bridge's own counts once a second. A client that subscribes to the
//! configuration or the events gets the latest ones at once, as an
//! iceoryx2 subscriber does from the daemon's history.

use std::collections::VecDeque;
use std::sync::Arc;

use daq::Config;
use daq_core::supervisor::TripCause;
use daq_ipc::TripCauseInHealth;
use daq_ipc::text::{Severity, describe};
use daq_ipc::{ConfigText, Event, Health, TickState};
use daq_record::schema::{self, ChannelSchema, ConfigMessage};
use foxglove::schemas::{Log, Timestamp, log::Level};
use foxglove::{Channel, ChannelBuilder, PartialMetadata, RawChannel, Schema, SinkId};
use serde::Serialize;

/// Topic of the supervisor's state changes and faults, as `foxglove.Log`.
pub const LOG_TOPIC: &str = "rig/log";
/// Topic of the bridge's own counts ([`BridgeStats`]).
pub const STATS_TOPIC: &str = "daq-foxglove/stats";
/// Events a new subscriber of `rig/events` or `rig/log` gets at once (the
/// daemon's own `[ipc] events_history` default).
pub const EVENTS_REPLAYED: usize = 16;

/// What the bridge counted so far, published once a second on
/// [`STATS_TOPIC`] and printed when it ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct BridgeStats {
    /// Ticks the bridge's subscriber received.
    pub received_ticks: u64,
    /// Ticks it never received (gaps in `seq` between its first and its
    /// latest): the daemon found its buffer full.
    pub missed_by_subscriber: u64,
    /// Messages the ring between subscriber and server dropped: the
    /// server side fell a whole ring behind.
    pub dropped_by_ring: u64,
    /// Ticks passed on to the clients (after `--state-rate`).
    pub served_ticks: u64,
    /// Ticks left out by `--state-rate`.
    pub decimated_ticks: u64,
    /// Clients connected now.
    pub clients: u64,
    /// Clients whose connections the bridge closed: they had read nothing
    /// for `bridge::stalled::STALL_LIMIT` with messages waiting.
    pub closed_stalled_clients: u64,
}

/// Schema of [`STATS_TOPIC`].
fn stats_schema() -> Vec<u8> {
    let count = |d: &str| serde_json::json!({"type": "integer", "minimum": 0, "description": d});
    let schema = serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "daq_foxglove::BridgeStats",
        "description": "What daq-foxglove counted since it started: what its clients could not get from it. A client's own losses (its outbox full) show as gaps in rig/state's seq.",
        "type": "object",
        "properties": {
            "received_ticks": count("ticks the bridge's subscriber received"),
            "missed_by_subscriber": count("ticks it never received (its iceoryx2 buffer was full)"),
            "dropped_by_ring": count("messages the ring between subscriber and server dropped"),
            "served_ticks": count("ticks passed on to the clients"),
            "decimated_ticks": count("ticks left out by --state-rate"),
            "clients": count("clients connected now"),
            "closed_stalled_clients": count("clients closed for reading nothing for 10 s with messages waiting"),
        },
        "required": ["received_ticks", "missed_by_subscriber", "dropped_by_ring", "served_ticks", "decimated_ticks", "clients", "closed_stalled_clients"],
        "additionalProperties": false,
    });
    serde_json::to_vec_pretty(&schema).unwrap_or_default()
}

fn json_channel(topic: &str, name: &str, data: Vec<u8>) -> Result<Arc<RawChannel>, String> {
    ChannelBuilder::new(topic)
        .message_encoding(schema::MESSAGE_ENCODING)
        .schema(Schema::new(name, schema::SCHEMA_ENCODING, data))
        .build_raw()
        .map_err(|e| format!("cannot create the Foxglove channel {topic}: {e}"))
}

fn recorded(c: &ChannelSchema) -> Result<Arc<RawChannel>, String> {
    json_channel(c.topic, c.name, (c.schema)())
}

/// Which ticks `--state-rate` lets through: one in each period of the
/// ticks' own clock, a tick counting as in its slot from half a period
/// before it (the loop's jitter never drops one); a rate at or above the
/// daemon's loop rate lets every tick through.
#[derive(Debug, Clone, Copy)]
pub struct Decimation {
    period_ns: u64,
    next_ns: Option<u64>,
    every: bool,
}

impl Decimation {
    /// Every tick (`None`) or `hz` ticks a second of the ticks' time.
    pub fn new(hz: Option<f64>) -> Self {
        Self {
            period_ns: hz.map_or(0, |hz| (1e9 / hz).round() as u64),
            next_ns: None,
            every: hz.is_none(),
        }
    }

    /// The daemon's loop runs at `loop_hz`: a rate at or above it passes
    /// every tick. True when that is new.
    pub fn loop_rate(&mut self, loop_hz: f64) -> bool {
        let every = self.period_ns == 0 || (1e9 / self.period_ns as f64) >= loop_hz - 1e-6;
        let new = every && !self.every;
        self.every = every;
        new
    }

    /// Whether the tick at `time_ns` goes out.
    pub fn admit(&mut self, time_ns: u64) -> bool {
        if self.every || self.period_ns == 0 {
            return true;
        }
        let early = time_ns + self.period_ns / 2;
        let next = self.next_ns.unwrap_or(time_ns);
        if early < next {
            return false;
        }
        // The next slot after this tick's: a stall skips slots, never
        // bursts to catch up.
        let behind = (early - next) / self.period_ns;
        self.next_ns = Some(next + (behind + 1) * self.period_ns);
        true
    }
}

/// The server's side of the bridge: its channels, and the JSON buffer and
/// counts they share.
pub struct Outlet {
    state: Arc<RawChannel>,
    health: Arc<RawChannel>,
    events: Arc<RawChannel>,
    config: Arc<RawChannel>,
    stats: Arc<RawChannel>,
    log: Channel<Log>,
    decimation: Decimation,
    buffer: Vec<u8>,
    daemon: Config,
    last_trip_seq: u64,
    latest_config: Option<(ConfigMessage, u64)>,
    recent_events: VecDeque<Event>,
    /// What was counted so far (the server side's part of it).
    pub counts: BridgeStats,
}

impl Outlet {
    /// Creates the channels (with the SDK's default context, which the
    /// WebSocket server serves).
    pub fn new(state_rate_hz: Option<f64>) -> Result<Self, String> {
        Ok(Self {
            state: recorded(&schema::STATE)?,
            health: recorded(&schema::HEALTH)?,
            events: recorded(&schema::EVENTS)?,
            config: recorded(&schema::CONFIG)?,
            stats: json_channel(STATS_TOPIC, "daq_foxglove::BridgeStats", stats_schema())?,
            log: ChannelBuilder::new(LOG_TOPIC).build::<Log>(),
            decimation: Decimation::new(state_rate_hz),
            buffer: Vec::with_capacity(2048),
            daemon: Config::default(),
            last_trip_seq: 0,
            latest_config: None,
            recent_events: VecDeque::with_capacity(EVENTS_REPLAYED),
            counts: BridgeStats::default(),
        })
    }

    /// Logs `value` to every subscriber, or to `sink` alone.
    fn emit<T: Serialize>(
        channel: &RawChannel,
        buffer: &mut Vec<u8>,
        time_ns: u64,
        value: &T,
        sink: Option<SinkId>,
    ) {
        // Encoding costs only when a client listens.
        if channel.has_sinks() {
            schema::encode(value, buffer);
            channel.log_with_meta_to_sink(buffer, PartialMetadata::with_log_time(time_ns), sink);
        }
    }

    fn log(&self, time_ns: u64, severity: Severity, message: String, sink: Option<SinkId>) {
        let level = match severity {
            Severity::Info => Level::Info,
            Severity::Warning => Level::Warning,
            Severity::Error => Level::Error,
        };
        let timestamp = Timestamp::new(
            (time_ns / 1_000_000_000) as u32,
            (time_ns % 1_000_000_000) as u32,
        );
        let entry = Log {
            timestamp: Some(timestamp),
            level: level as i32,
            message,
            name: "daqd".to_owned(),
            file: String::new(),
            line: 0,
        };
        self.log
            .log_with_meta_to_sink(&entry, PartialMetadata::with_log_time(time_ns), sink);
    }

    /// A tick, unless `--state-rate` leaves it out. Decimated on its
    /// deadline, so a late wake followed by a prompt one is never two ticks
    /// too close: at or above the loop rate every tick goes out, also
    /// before the daemon's configuration (its loop rate) has come.
    pub fn state(&mut self, s: &TickState) {
        if self.decimation.admit(s.deadline_ns()) {
            self.counts.served_ticks += 1;
            Self::emit(&self.state, &mut self.buffer, s.time_ns, s, None);
        } else {
            self.counts.decimated_ticks += 1;
        }
    }

    /// A health report; one that carries a new trip says its cause in the
    /// log, with the daemon's limits.
    pub fn health(&mut self, h: &Health) {
        Self::emit(&self.health, &mut self.buffer, h.time_ns, h, None);
        let cause = TripCause::from_health(h);
        if cause.bits != 0 && cause.tick_seq != self.last_trip_seq {
            self.last_trip_seq = cause.tick_seq;
            let text = format!(
                "fault at seq {}: {}",
                cause.tick_seq,
                cause.explain(&self.daemon.supervisor)
            );
            self.log(h.time_ns, Severity::Error, text, None);
        }
    }

    /// An event, and its line in the log.
    pub fn event(&mut self, e: &Event) {
        if self.recent_events.len() == EVENTS_REPLAYED {
            self.recent_events.pop_front();
        }
        self.recent_events.push_back(*e);
        self.send_event(e, None);
    }

    fn send_event(&mut self, e: &Event, sink: Option<SinkId>) {
        Self::emit(&self.events, &mut self.buffer, e.time_ns, e, sink);
        let (severity, text) = describe(e);
        self.log(e.time_ns, severity, text, sink);
    }

    /// The daemon's configuration (its limits explain later trips), logged
    /// at `time_ns` (the latest tick's: the announcement carries no time);
    /// `parsed` is its text parsed, `None` when it did not parse.
    pub fn config(&mut self, c: &ConfigText, parsed: Option<Config>, time_ns: u64) {
        if let Some(config) = parsed {
            let hz = config.loop_.rate_hz;
            if self.decimation.loop_rate(hz) {
                eprintln!(
                    "daq-foxglove: --state-rate is at or above the daemon's loop rate ({} Hz): every tick goes out",
                    daq_core::check::readable(hz)
                );
            }
            self.daemon = config;
        }
        let message = ConfigMessage::from(c);
        Self::emit(&self.config, &mut self.buffer, time_ns, &message, None);
        self.latest_config = Some((message, time_ns));
    }

    /// A client (`sink`) has just subscribed to `topic`: the latest
    /// configuration, or the latest events, for it alone.
    pub fn replay(&mut self, topic: &str, sink: SinkId) {
        if topic == schema::CONFIG_TOPIC
            && let Some((message, time_ns)) = &self.latest_config
        {
            Self::emit(
                &self.config,
                &mut self.buffer,
                *time_ns,
                message,
                Some(sink),
            );
        }
        if topic == schema::EVENTS_TOPIC || topic == LOG_TOPIC {
            let events: Vec<Event> = self.recent_events.iter().copied().collect();
            for e in &events {
                if topic == LOG_TOPIC {
                    let (severity, text) = describe(e);
                    self.log(e.time_ns, severity, text, Some(sink));
                } else {
                    Self::emit(&self.events, &mut self.buffer, e.time_ns, e, Some(sink));
                }
            }
        }
    }

    /// The counts, at `time_ns`.
    pub fn stats(&mut self, time_ns: u64) {
        let counts = self.counts;
        Self::emit(&self.stats, &mut self.buffer, time_ns, &counts, None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_late_wake_then_a_prompt_one_are_both_served_before_the_loop_rate_is_known() {
        // CI's loaded machine: one tick 0.9 ms late, the next on time, 0.1
        // ms after it; at 2000 Hz, before the configuration came, the
        // second was left out.
        for hz in [1000.0, 2000.0] {
            let mut d = Decimation::new(Some(hz));
            let ticks = (0..100u64).map(|i| TickState {
                seq: i + 1,
                time_ns: i * 1_000_000 + if i == 50 { 900_000 } else { 0 },
                wake_latency_ns: if i == 50 { 900_000 } else { 0 },
                ..TickState::default()
            });
            let admitted = ticks.filter(|t| d.admit(t.deadline_ns())).count();
            assert_eq!(admitted, 100, "--state-rate {hz}");
        }
    }

    #[test]
    fn decimation_keeps_the_asked_rate_of_the_ticks_clock() {
        let mut d = Decimation::new(Some(300.0));
        let admitted = (0..3000u64)
            .filter(|i| d.admit(1_000_000_000 + i * 1_000_000))
            .count();
        // 3 s of 1 kHz ticks at 300 Hz: 900 (one slot each, none twice).
        assert!((899..=901).contains(&admitted), "{admitted}");
        let mut every = Decimation::new(None);
        assert!((0..10).all(|i| every.admit(i)));
    }

    /// 1 kHz ticks whose times jitter by up to ±`jitter_ns`.
    fn jittery(n: u64, jitter_ns: u64) -> impl Iterator<Item = u64> {
        let mut x = 12345u64;
        (0..n).map(move |i| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let j = (x >> 33) % (2 * jitter_ns + 1);
            1_000_000_000 + i * 1_000_000 + j - jitter_ns
        })
    }

    #[test]
    fn at_the_loop_rate_or_above_every_tick_goes_out() {
        for hz in [1000.0, 2000.0] {
            let mut d = Decimation::new(Some(hz));
            assert!(d.loop_rate(1000.0), "said once");
            assert!(!d.loop_rate(1000.0), "said once");
            let n = 7032;
            assert_eq!(
                jittery(n, 400_000).filter(|&t| d.admit(t)).count() as u64,
                n
            );
        }
        // Below it, not.
        let mut d = Decimation::new(Some(999.0));
        assert!(!d.loop_rate(1000.0));
    }

    #[test]
    fn a_jittery_loop_loses_no_slot() {
        // 10 s of 1 kHz ticks jittering by ±0.4 ms, at 200 Hz: 2000 (1 %).
        let mut d = Decimation::new(Some(200.0));
        d.loop_rate(1000.0);
        let admitted = jittery(10_000, 400_000).filter(|&t| d.admit(t)).count();
        assert!((1980..=2020).contains(&admitted), "{admitted}");
        // At 500 Hz, every other tick: 5000 of 10 000.
        let mut d = Decimation::new(Some(500.0));
        d.loop_rate(1000.0);
        let admitted = jittery(10_000, 400_000).filter(|&t| d.admit(t)).count();
        assert!((4950..=5050).contains(&admitted), "{admitted}");
    }

    #[test]
    fn a_stall_skips_slots_rather_than_bursting() {
        let mut d = Decimation::new(Some(100.0));
        assert!(d.admit(0));
        // 50 ms without ticks, then 1 kHz again: one at once, then one in each 10 ms slot.
        assert!(d.admit(50_000_000));
        assert!(!d.admit(51_000_000));
        assert!(!d.admit(54_000_000));
        // Half a slot early counts as in the 60 ms slot; the next is at 70 ms.
        assert!(d.admit(55_000_000));
        assert!(!d.admit(64_000_000));
        assert!(d.admit(65_000_000));
    }
}
