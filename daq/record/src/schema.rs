//! The JSON Schemas of the recorded channels, embedded in every MCAP file
//! so that Foxglove and the official Python `mcap` readers decode the
//! messages without any code of ours (message encoding `json`, schema
//! encoding `jsonschema`).

use serde::Serialize;
use serde_json::{Map, Value, json};

use daq_ipc::ConfigText;

/// Topic of the tick state channel.
pub const STATE_TOPIC: &str = "rig/state";
/// Topic of the health channel.
pub const HEALTH_TOPIC: &str = "rig/health";
/// Topic of the events channel.
pub const EVENTS_TOPIC: &str = "rig/events";
/// Topic of the logger's own gap reports.
pub const GAPS_TOPIC: &str = "daq-log/gaps";
/// Topic of the daemon's announced configuration (served live by
/// `daq-foxglove`; a record keeps it in its metadata instead).
pub const CONFIG_TOPIC: &str = "rig/config";
/// Every channel's message encoding.
pub const MESSAGE_ENCODING: &str = "json";
/// Every channel's schema encoding.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// A channel as the MCAP recorder writes it and `daq-foxglove` serves it:
/// one definition for both.
#[derive(Debug, Clone, Copy)]
pub struct ChannelSchema {
    /// The topic.
    pub topic: &'static str,
    /// The schema's name (the payload's iceoryx2 type name).
    pub name: &'static str,
    /// The JSON Schema of its messages.
    pub schema: fn() -> Vec<u8>,
}

/// `rig/state`: one [`crate::ipc::TickState`] per tick.
pub const STATE: ChannelSchema = ChannelSchema {
    topic: STATE_TOPIC,
    name: "rig::TickState",
    schema: tick_state,
};
/// `rig/health`: one [`crate::ipc::Health`] a second.
pub const HEALTH: ChannelSchema = ChannelSchema {
    topic: HEALTH_TOPIC,
    name: "rig::Health",
    schema: health,
};
/// `rig/events`: every [`crate::ipc::Event`].
pub const EVENTS: ChannelSchema = ChannelSchema {
    topic: EVENTS_TOPIC,
    name: "rig::Event",
    schema: event,
};
/// `daq-log/gaps`: what the logger found missing.
pub const GAPS: ChannelSchema = ChannelSchema {
    topic: GAPS_TOPIC,
    name: "daq_log::Gap",
    schema: gap,
};
/// `rig/config`: the daemon's configuration ([`ConfigMessage`]).
pub const CONFIG: ChannelSchema = ChannelSchema {
    topic: CONFIG_TOPIC,
    name: "rig::ConfigText",
    schema: config,
};

/// Writes `value` as a channel's JSON message into `buffer` (cleared
/// first): NaN becomes `null`, as the schemas say.
pub fn encode<T: Serialize>(value: &T, buffer: &mut Vec<u8>) {
    buffer.clear();
    // Writing JSON into a Vec cannot fail for these plain structures.
    let _ = serde_json::to_writer(buffer, value);
}

/// A [`ConfigText`] as its JSON message: the TOML as a string.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConfigMessage {
    /// Payload layout version.
    pub version: u32,
    /// Hash of the calibration in force.
    pub calibration_hash: u64,
    /// daqd's version.
    pub daemon_version: String,
    /// The effective configuration, TOML.
    pub toml: String,
}

impl From<&ConfigText> for ConfigMessage {
    fn from(c: &ConfigText) -> Self {
        Self {
            version: c.version,
            calibration_hash: c.calibration_hash,
            daemon_version: daq_ipc::from_fixed(&c.daemon_version),
            toml: c.toml(),
        }
    }
}

/// How a field appears in JSON.
#[derive(Clone, Copy)]
enum Kind {
    /// An unsigned integer.
    Uint,
    /// A signed integer.
    Int,
    /// A number (NaN is written as `null`).
    Number,
    /// Four numbers.
    Numbers4,
    /// Four integers.
    Ints4,
    /// Sixteen unsigned integers.
    Uints16,
}

fn field(kind: Kind, description: &str) -> Value {
    let items = |t: &str, n: usize| json!({"type": "array", "items": {"type": t}, "minItems": n, "maxItems": n});
    let mut v = match kind {
        Kind::Uint => json!({"type": "integer", "minimum": 0}),
        Kind::Int => json!({"type": "integer"}),
        Kind::Number => json!({"type": ["number", "null"]}),
        Kind::Numbers4 => items("number", 4),
        Kind::Ints4 => items("integer", 4),
        Kind::Uints16 => items("integer", 16),
    };
    v["description"] = Value::from(description);
    v
}

fn object(title: &str, description: &str, fields: &[(&str, Kind, &str)]) -> Vec<u8> {
    let mut properties = Map::new();
    for (name, kind, text) in fields {
        properties.insert((*name).to_owned(), field(*kind, text));
    }
    let required: Vec<&str> = fields.iter().map(|f| f.0).collect();
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    });
    serde_json::to_vec_pretty(&schema).unwrap_or_default()
}

/// Schema of `rig/state`: one message per tick.
pub fn tick_state() -> Vec<u8> {
    use Kind::*;
    object(
        "rig::TickState",
        "One tick of daqd's 1 kHz loop (docs/ipc.md). SI units: rad, rad/s, N m, V, m, N; times in ns.",
        &[
            ("version", Uint, "payload layout version"),
            (
                "state",
                Uint,
                "supervisor state: 0 disabled, 1 armed, 2 balancing, 3 fault",
            ),
            ("seq", Uint, "sequence number, +1 per tick"),
            (
                "time_ns",
                Uint,
                "time of the readings, ns (CLOCK_MONOTONIC, or virtual in lockstep)",
            ),
            ("tick", Uint, "executor tick index, counting skipped ticks"),
            (
                "counts",
                Int,
                "encoder counts, unwrapped (4000 per revolution)",
            ),
            ("q", Number, "angle, rad (0 upright)"),
            ("qd", Number, "filtered rate, rad/s"),
            ("u", Number, "input u of the feedback linearisation, N m"),
            ("tau_hat", Number, "observer's estimate of tau_fp, N m"),
            ("v_cmd", Number, "voltage asked by Eq. 14, V"),
            (
                "v_applied",
                Number,
                "voltage applied, V (0 with the output off)",
            ),
            ("pxc", Number, "computed ZMP, m"),
            ("pxm", Number, "measured ZMP x, m (null when not valid)"),
            ("pym", Number, "measured ZMP y, m (null when not valid)"),
            ("cell_force", Numbers4, "calibrated force of cells 0-3, N"),
            ("cell_raw", Ints4, "raw ADC readings of cells 0-3, counts"),
            ("faults", Uint, "latched fault bits"),
            ("warnings", Uint, "warning bits of this tick"),
            (
                "flags",
                Uint,
                "flag bits (1 output enabled, 2 saturated, 4 compensation, 8 operational, 16 ZMP valid, 32 truth valid, 64 stale)",
            ),
            ("wake_latency_ns", Uint, "wake-up latency of this tick, ns"),
            ("work_ns", Uint, "work time of the previous tick, ns"),
            ("skipped", Uint, "ticks skipped before this one"),
            ("truth_q", Number, "simulation: true angle, rad"),
            ("truth_qd", Number, "simulation: true rate, rad/s"),
            (
                "truth_tau_p",
                Number,
                "simulation: true disturbance torque, N m",
            ),
            ("truth_zmp", Number, "simulation: true ZMP, m"),
            ("calibration_hash", Uint, "hash of the calibration in force"),
        ],
    )
}

/// Schema of `rig/health`: once a second.
pub fn health() -> Vec<u8> {
    use Kind::*;
    object(
        "rig::Health",
        "daqd's timing and health figures since start, once a second (docs/ipc.md).",
        &[
            ("version", Uint, "payload layout version"),
            ("state", Uint, "supervisor state"),
            ("seq", Uint, "report number"),
            ("time_ns", Uint, "time of the report, ns"),
            ("ticks", Uint, "ticks run"),
            ("overruns", Uint, "ticks that overran"),
            ("skipped", Uint, "deadlines skipped"),
            ("missing_samples", Uint, "device samples that did not come"),
            ("sensor_errors", Uint, "failed sensor reads"),
            (
                "publish_failures",
                Uint,
                "messages that did not reach the bus",
            ),
            (
                "wake_us",
                Numbers4,
                "wake-up latency us: p50, p99, p99.9, max",
            ),
            ("work_us", Numbers4, "tick work us: p50, p99, p99.9, max"),
            (
                "wake_log2_us",
                Uints16,
                "wake-up latency histogram, power-of-two us bins",
            ),
            ("faults", Uint, "latched fault bits"),
            ("rt_granted", Uint, "1 SCHED_FIFO, 2 mlockall, 4 pinned"),
            (
                "link_state",
                Uint,
                "serial board: 0 no link, 1 in session, 2 disconnected",
            ),
            ("board_status", Uint, "the board's latest status bits"),
            ("link_frames", Uint, "valid frames received"),
            ("link_crc_errors", Uint, "frames with a bad CRC"),
            (
                "link_framing_errors",
                Uint,
                "runs of bytes that were no frame",
            ),
            (
                "link_lost_samples",
                Uint,
                "board samples that never arrived",
            ),
            (
                "link_late_samples",
                Uint,
                "samples queued behind a newer one",
            ),
            (
                "link_reconnects",
                Uint,
                "sessions begun again after a disconnect",
            ),
            ("board_faults", Uint, "fault reports from the board"),
            (
                "board_clock_ppm",
                Number,
                "the board's clock against the host's, ppm (+ slower)",
            ),
            (
                "trip_bits",
                Uint,
                "fault bits of the tick that latched the fault (0: none latched)",
            ),
            ("trip_misses", Uint, "deadlines missed in a row at the trip"),
            (
                "trip_tick_seq",
                Uint,
                "sequence number of the tripping tick",
            ),
            ("trip_q", Number, "angle at the trip, rad"),
            ("trip_qd", Number, "rate at the trip, rad/s"),
            (
                "trip_longest_stall_ns",
                Uint,
                "longest stall (late wake or long tick) in the run of missed deadlines, ns",
            ),
            (
                "trip_sensor_fails",
                Uint,
                "failed sensor reads in a row at the trip",
            ),
            (
                "trip_zmp_ticks",
                Uint,
                "ticks in a row with the measured ZMP outside the support",
            ),
            (
                "trip_board",
                Uint,
                "the board's fault classes when it reported the fault (1 encoder, 2 load cells, 4 overcurrent, 8 watchdog, 16 protocol)",
            ),
            ("trip_reserved", Uint, "reserved, 0"),
        ],
    )
}

/// Schema of `rig/events`.
pub fn event() -> Vec<u8> {
    use Kind::*;
    object(
        "rig::Event",
        "Something that happened in daqd: 1 state change, 2 fault, 3 command, 4 stop (docs/ipc.md).",
        &[
            ("version", Uint, "payload layout version"),
            ("kind", Uint, "1 state change, 2 fault, 3 command, 4 stop"),
            ("seq", Uint, "event number"),
            ("time_ns", Uint, "time, ns"),
            ("tick_seq", Uint, "the tick's sequence number"),
            ("state", Uint, "supervisor state after it"),
            ("faults", Uint, "latched faults after it"),
            ("code", Uint, "kind-specific code"),
            ("reserved", Uint, "0"),
        ],
    )
}

/// Schema of `daq-log/gaps`: what the logger found missing.
pub fn gap() -> Vec<u8> {
    use Kind::*;
    object(
        "daq_log::Gap",
        "A run of tick sequence numbers the logger did not receive.",
        &[
            ("first_missing", Uint, "first missing sequence number"),
            ("missing", Uint, "how many in a row"),
            ("time_ns", Uint, "time of the sample after the gap, ns"),
        ],
    )
}

/// Schema of `rig/config`: the daemon's effective configuration.
pub fn config() -> Vec<u8> {
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "rig::ConfigText",
        "description": "daqd's effective configuration, announced at start, when a calibration is loaded and when a gains command is applied (docs/ipc.md).",
        "type": "object",
        "properties": {
            "version": field(Kind::Uint, "payload layout version"),
            "calibration_hash": field(Kind::Uint, "hash of the calibration in force"),
            "daemon_version": {"type": "string", "description": "daqd's version"},
            "toml": {"type": "string", "description": "the configuration as TOML (its [calibration] is the one in force)"},
        },
        "required": ["version", "calibration_hash", "daemon_version", "toml"],
        "additionalProperties": false,
    });
    serde_json::to_vec_pretty(&schema).unwrap_or_default()
}
