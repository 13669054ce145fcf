//! The payloads on the daemon's iceoryx2 services: `#[repr(C)]`, fixed
//! size, no pointers, versioned. `docs/ipc.md` gives every field's offset,
//! type and unit (a test checks the table against these definitions).

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Deserializer, Serialize};

/// Reads a number or `null` (how JSON writes NaN) as f64.
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Version of every payload layout below; bumped on any change.
pub const IPC_VERSION: u32 = 4;

/// `TickState::flags` bits.
pub mod flags {
    /// The output drove the motor this tick.
    pub const OUTPUT_ENABLED: u32 = 1 << 0;
    /// The voltage was clamped.
    pub const SATURATED: u32 = 1 << 1;
    /// Disturbance compensation is on.
    pub const COMPENSATION: u32 = 1 << 2;
    /// The operational controller runs (else the joint one).
    pub const OPERATIONAL: u32 = 1 << 3;
    /// The measured ZMP is valid (enough weight on the plate).
    pub const ZMP_MEASURED_VALID: u32 = 1 << 4;
    /// The `truth_*` fields hold the simulation's ground truth.
    pub const TRUTH_VALID: u32 = 1 << 5;
    /// A sensor read failed this tick; the last good reading was used.
    pub const SENSOR_STALE: u32 = 1 << 6;
    /// The daemon's own recorder (`daqd --record`) has failed and records
    /// nothing more (the `RECORDER` event says why).
    pub const RECORDER_FAILED: u32 = 1 << 7;
    /// The identification excitation (`[excitation]`) was added to this
    /// tick's voltage.
    pub const EXCITED: u32 = 1 << 8;
}

/// One tick of the loop (service `<prefix>state`, every tick).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rig::TickState")]
#[repr(C)]
pub struct TickState {
    /// [`IPC_VERSION`].
    pub version: u32,
    /// Supervisor state: 0 disabled, 1 armed, 2 balancing, 3 fault.
    pub state: u32,
    /// Sequence number, +1 every published tick: a gap is a lost sample.
    pub seq: u64,
    /// Tick time, ns: CLOCK_MONOTONIC (timer, device) or virtual since
    /// start (lockstep).
    pub time_ns: u64,
    /// The executor's tick index (counts skipped ticks).
    pub tick: u64,
    /// Encoder count, unwrapped.
    pub counts: i64,
    /// Angle, rad.
    #[serde(deserialize_with = "nan_if_null")]
    pub q: f64,
    /// Filtered rate, rad/s.
    #[serde(deserialize_with = "nan_if_null")]
    pub qd: f64,
    /// Input u of the feedback linearisation (with compensation), N m.
    #[serde(deserialize_with = "nan_if_null")]
    pub u: f64,
    /// Observer's estimate of tau_fp, N m.
    #[serde(deserialize_with = "nan_if_null")]
    pub tau_hat: f64,
    /// Voltage Eq. 14 asked for, V.
    #[serde(deserialize_with = "nan_if_null")]
    pub v_cmd: f64,
    /// Voltage applied to the motor, V (0 with the output off).
    #[serde(deserialize_with = "nan_if_null")]
    pub v_applied: f64,
    /// Computed ZMP x, m.
    #[serde(deserialize_with = "nan_if_null")]
    pub pxc: f64,
    /// Measured ZMP x, m (NaN when not valid).
    #[serde(deserialize_with = "nan_if_null")]
    pub pxm: f64,
    /// Measured ZMP y, m (NaN when not valid).
    #[serde(deserialize_with = "nan_if_null")]
    pub pym: f64,
    /// Calibrated force of each cell, N.
    pub cell_force: [f64; 4],
    /// Raw reading of each cell, ADC counts.
    pub cell_raw: [i32; 4],
    /// Latched fault bits (see `daq::supervisor::fault`).
    pub faults: u32,
    /// Warning bits of this tick (see `daq::supervisor::warning`).
    pub warnings: u32,
    /// [`flags`] bits.
    pub flags: u32,
    /// Wake-up latency of this tick, ns (saturates at u32::MAX).
    pub wake_latency_ns: u32,
    /// Work time of the previous tick, ns.
    pub work_ns: u32,
    /// Ticks skipped just before this one after an overrun.
    pub skipped: u32,
    /// Simulation only: true angle, rad.
    #[serde(deserialize_with = "nan_if_null")]
    pub truth_q: f64,
    /// Simulation only: true rate, rad/s.
    #[serde(deserialize_with = "nan_if_null")]
    pub truth_qd: f64,
    /// Simulation only: true disturbance torque, N m.
    #[serde(deserialize_with = "nan_if_null")]
    pub truth_tau_p: f64,
    /// Simulation only: true ZMP x, m.
    #[serde(deserialize_with = "nan_if_null")]
    pub truth_zmp: f64,
    /// Hash of the load-cell calibration in force (0: the defaults).
    pub calibration_hash: u64,
}

impl TickState {
    /// The tick's deadline on the loop's grid, ns: its time less its
    /// wake-up latency (`time_ns` is when it woke). Ticks a late wake put
    /// close together are a period apart by it.
    pub fn deadline_ns(&self) -> u64 {
        self.time_ns.saturating_sub(u64::from(self.wake_latency_ns))
    }
}

/// Timing and health figures (service `<prefix>health`, once a second).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rig::Health")]
#[repr(C)]
pub struct Health {
    /// [`IPC_VERSION`].
    pub version: u32,
    /// Supervisor state.
    pub state: u32,
    /// Sequence number of this report.
    pub seq: u64,
    /// Time of the report, ns (as `TickState::time_ns`).
    pub time_ns: u64,
    /// Ticks run since start.
    pub ticks: u64,
    /// Ticks that overran since start.
    pub overruns: u64,
    /// Deadlines skipped since start.
    pub skipped: u64,
    /// Device samples that did not arrive in time since start.
    pub missing_samples: u64,
    /// Sensor reads that failed since start.
    pub sensor_errors: u64,
    /// Tick samples that could not be published since start.
    pub publish_failures: u64,
    /// Wake-up latency since start, us: p50, p99, p99.9, max.
    pub wake_us: [f64; 4],
    /// Tick work time since start, us: p50, p99, p99.9, max.
    pub work_us: [f64; 4],
    /// Wake-up latency histogram: bin 0 below 1 us, bin i in
    /// [2^(i-1), 2^i) us, the last bin everything beyond.
    pub wake_log2_us: [u64; 16],
    /// Latched fault bits.
    pub faults: u32,
    /// Real-time grants: bit 0 SCHED_FIFO, bit 1 mlockall, bit 2 CPU pinned, bit 3 CPU latency QoS held.
    pub rt_granted: u32,
    /// Serial DAQ board: 0 no link (mock rig), 1 in session, 2
    /// disconnected (reconnecting). This and the link figures below read
    /// as 0 from recordings made before they existed (IPC version 2).
    #[serde(default)]
    pub link_state: u32,
    /// The board's latest sample status bits.
    #[serde(default)]
    pub board_status: u32,
    /// Valid frames received since start.
    #[serde(default)]
    pub link_frames: u64,
    /// Frames whose CRC did not match.
    #[serde(default)]
    pub link_crc_errors: u64,
    /// Runs of bytes that were no frame.
    #[serde(default)]
    pub link_framing_errors: u64,
    /// Samples the board numbered that never arrived.
    #[serde(default)]
    pub link_lost_samples: u64,
    /// Samples that queued behind a newer one.
    #[serde(default)]
    pub link_late_samples: u64,
    /// Sessions begun again after a disconnect.
    #[serde(default)]
    pub link_reconnects: u64,
    /// Fault reports from the board.
    #[serde(default)]
    pub board_faults: u64,
    /// How fast the board's clock runs against the host's, ppm (positive:
    /// slower); 0 until two seconds of samples.
    #[serde(default)]
    pub board_clock_ppm: f64,
    /// Why the latched fault tripped (IPC version 4): the bits of the tick
    /// that latched it (0: none latched); the figures below are that
    /// tick's (`daq::trip::TripCause`).
    #[serde(default)]
    pub trip_bits: u32,
    /// Deadlines missed in a row.
    #[serde(default)]
    pub trip_misses: u32,
    /// The tick's `TickState::seq`.
    #[serde(default)]
    pub trip_tick_seq: u64,
    /// Angle, rad.
    #[serde(default)]
    pub trip_q: f64,
    /// Rate, rad/s.
    #[serde(default)]
    pub trip_qd: f64,
    /// The longest stall in the run of missed deadlines (the later of a tick's wake-up latency and the previous tick's work time), ns.
    #[serde(default)]
    pub trip_longest_stall_ns: u64,
    /// Failed sensor reads in a row.
    #[serde(default)]
    pub trip_sensor_fails: u32,
    /// Ticks in a row with the measured ZMP outside the support.
    #[serde(default)]
    pub trip_zmp_ticks: u32,
    /// The DAQ board's own fault classes when it reported the fault
    /// (`drivers::BoardFaults` bits: 1 encoder, 2 load cells, 4 bridge
    /// overcurrent, 8 board watchdog, 16 protocol or unknown); 0 otherwise.
    #[serde(default)]
    pub trip_board: u32,
    /// Reserved, 0.
    #[serde(default)]
    pub trip_reserved: u32,
}

impl Health {
    /// The serial link in a few words (`None` on the mock rig).
    pub fn link_text(&self) -> Option<String> {
        match self.link_state {
            0 => None,
            1 => Some(format!(
                "link: crc={} framing={} lost={} late={} reconnects={} board-faults={} clock={:+.0}ppm",
                self.link_crc_errors,
                self.link_framing_errors,
                self.link_lost_samples,
                self.link_late_samples,
                self.link_reconnects,
                self.board_faults,
                self.board_clock_ppm
            )),
            _ => Some("link: DISCONNECTED, reconnecting".to_owned()),
        }
    }
}

/// `Event::kind` values.
pub mod event_kind {
    /// The supervisor changed state (`code` = new state).
    pub const STATE: u32 = 1;
    /// The latched faults changed (`code` = the bits newly latched; 0 when
    /// the change only cleared bits, i.e. a clear-fault).
    pub const FAULT: u32 = 2;
    /// A command was applied (`code` = its [`command_kind`](super::command_kind);
    /// one event per accepted command, in the order applied, a stop-socket
    /// disarm included; refused commands publish none).
    pub const COMMAND: u32 = 3;
    /// The loop has ended (`code` = a [`stop_code`](super::stop_code)).
    pub const STOP: u32 = 4;
    /// The daemon's own recorder failed (`code` = the OS error number, e.g.
    /// 28 for ENOSPC, or 0 when the failure was not the OS's).
    pub const RECORDER: u32 = 5;
}

/// `Event::code` of a [`event_kind::STOP`] event: why the loop ended.
pub mod stop_code {
    /// SIGINT, SIGTERM or SIGHUP (or an embedder's stop flag).
    pub const SIGNAL: u32 = 1;
    /// `--duration` reached.
    pub const DURATION: u32 = 2;
    /// The loop ended by an error (it panicked: a bug); the output was
    /// switched off.
    pub const ERROR: u32 = 3;
}

/// Something that happened (service `<prefix>events`, when it happens).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, Serialize, Deserialize)]
#[type_name("rig::Event")]
#[repr(C)]
pub struct Event {
    /// [`IPC_VERSION`].
    pub version: u32,
    /// [`event_kind`] value.
    pub kind: u32,
    /// Sequence number of this event.
    pub seq: u64,
    /// Tick time, ns (as `TickState::time_ns`).
    pub time_ns: u64,
    /// The tick's `TickState::seq`.
    pub tick_seq: u64,
    /// Supervisor state after the event.
    pub state: u32,
    /// Latched fault bits after the event.
    pub faults: u32,
    /// Kind-specific code.
    pub code: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// Largest configuration text [`ConfigText`] carries, bytes.
pub const CONFIG_TEXT_MAX: usize = 16 * 1024;

/// The daemon's effective configuration as TOML (service `<prefix>config`,
/// at start and whenever it changes; history 1, so a late subscriber gets
/// it). The calibration in force is its `[calibration]` table.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rig::ConfigText")]
#[repr(C)]
pub struct ConfigText {
    /// [`IPC_VERSION`].
    pub version: u32,
    /// Bytes of `text` in use.
    pub len: u32,
    /// Hash of the load-cell calibration in force (as `TickState`).
    pub calibration_hash: u64,
    /// The daemon's version (`CARGO_PKG_VERSION`), zero-padded.
    pub daemon_version: [u8; 32],
    /// The configuration, TOML, UTF-8.
    pub text: [u8; CONFIG_TEXT_MAX],
}

impl ConfigText {
    /// The text for `toml` (cut at [`CONFIG_TEXT_MAX`] bytes).
    pub fn new(toml: &str, calibration_hash: u64) -> Self {
        let text: [u8; CONFIG_TEXT_MAX] = to_fixed(toml);
        Self {
            version: IPC_VERSION,
            len: toml.len().min(CONFIG_TEXT_MAX) as u32,
            calibration_hash,
            daemon_version: to_fixed(env!("CARGO_PKG_VERSION")),
            text,
        }
    }

    /// The configuration text.
    pub fn toml(&self) -> String {
        String::from_utf8_lossy(&self.text[..(self.len as usize).min(CONFIG_TEXT_MAX)]).into_owned()
    }
}

/// `Command::kind` values.
pub mod command_kind {
    /// Arm (|q| must be within the arm window).
    pub const ARM: u32 = 1;
    /// Disarm: output off.
    pub const DISARM: u32 = 2;
    /// Clear a latched fault (back to disabled).
    pub const CLEAR_FAULT: u32 = 3;
    /// Make the current encoder position zero (only while disabled).
    pub const ZERO_ENCODER: u32 = 4;
    /// Choose the controller: `a` = 0 joint, 1 operational.
    pub const SET_CONTROLLER: u32 = 5;
    /// Compensation: `a` = 0 off, 1 on.
    pub const SET_COMPENSATION: u32 = 6;
    /// Gains: `a` = 0 joint, 1 operational; `b` = kp, `c` = kv.
    pub const SET_GAINS: u32 = 7;
    /// Mock only: start the scenario named in `text` (none, e1, e2, e3).
    pub const START_SCENARIO: u32 = 8;
    /// Load the calibration file whose path is `text`.
    pub const LOAD_CALIBRATION: u32 = 9;
    /// Mock only: put `a` kg at plate position (`b`, `c`) m.
    pub const PLACE_MASS: u32 = 10;
    /// Mock only: take every test mass off the plate.
    pub const CLEAR_MASSES: u32 = 11;
    /// Mock only: `a` = 0 lifts the rig off the plate, 1 puts it back.
    pub const RIG_ON_PLATE: u32 = 12;
    /// Mock only, output off: stand the simulated body up at rest (after a
    /// fall), its disturbance started again.
    pub const STAND_UP: u32 = 13;
    /// The identification excitation: `a` = 1 starts it (only while
    /// balancing), 0 ends it.
    pub const EXCITE: u32 = 14;
}

/// A request on the command service (`<prefix>command`).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rig::Command")]
#[repr(C)]
pub struct Command {
    /// [`IPC_VERSION`].
    pub version: u32,
    /// [`command_kind`] value.
    pub kind: u32,
    /// First argument.
    pub a: f64,
    /// Second argument.
    pub b: f64,
    /// Third argument.
    pub c: f64,
    /// Text argument, UTF-8, zero-padded.
    pub text: [u8; 128],
}

/// The answer to a [`Command`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("rig::Reply")]
#[repr(C)]
pub struct Reply {
    /// [`IPC_VERSION`].
    pub version: u32,
    /// 1 accepted, 0 refused.
    pub accepted: u32,
    /// Supervisor state after the command.
    pub state: u32,
    /// Latched fault bits after the command.
    pub faults: u32,
    /// Why it was refused (or what was done), UTF-8, zero-padded.
    pub reason: [u8; 96],
}

impl Default for Reply {
    fn default() -> Self {
        Self {
            version: IPC_VERSION,
            accepted: 0,
            state: 0,
            faults: 0,
            reason: [0; 96],
        }
    }
}

/// Copies `text` into a zero-padded buffer, cut at a character boundary.
pub fn to_fixed<const N: usize>(text: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let mut end = text.len().min(N);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    out[..end].copy_from_slice(&text.as_bytes()[..end]);
    out
}

/// What a text cut to fit its field ends with, so that a reader sees it
/// was cut.
pub const CUT_MARK: &str = "...";

/// Copies `text` into a zero-padded buffer; a text too long for it is cut
/// at a character boundary and ends with [`CUT_MARK`].
pub fn to_fixed_marked<const N: usize>(text: &str) -> [u8; N] {
    if text.len() <= N {
        return to_fixed(text);
    }
    let mut end = N - CUT_MARK.len();
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let mut out = [0u8; N];
    out[..end].copy_from_slice(&text.as_bytes()[..end]);
    out[end..end + CUT_MARK.len()].copy_from_slice(CUT_MARK.as_bytes());
    out
}

/// The text in a zero-padded buffer (up to the first zero; invalid UTF-8
/// is replaced).
pub fn from_fixed(bytes: &[u8]) -> String {
    let end = bytes.iter().position(|b| *b == 0).unwrap_or(bytes.len());
    String::from_utf8_lossy(&bytes[..end]).into_owned()
}

/// The longest text argument of a [`Command`], bytes: the field holds 128
/// and keeps at least one zero after the text, so that a text that fills
/// it can be told from one that was cut.
pub const COMMAND_TEXT_MAX: usize = 127;

/// A text argument that does not fit [`Command::text`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{len} bytes long: a command's text holds at most {COMMAND_TEXT_MAX} bytes (use a shorter path, e.g. a symbolic link)"
)]
pub struct TextTooLong {
    /// The text's length, bytes.
    pub len: usize,
}

/// The text argument of a command as sent: refused when it has no
/// terminating zero (it filled the field, so it may have been cut).
pub fn command_text(command: &Command) -> Result<String, String> {
    if !command.text.contains(&0) {
        return Err(format!(
            "the text argument fills its {}-byte field without a terminating zero: it may have been cut (at most {COMMAND_TEXT_MAX} bytes)",
            command.text.len()
        ));
    }
    Ok(from_fixed(&command.text))
}

impl Command {
    /// A command of `kind` with numeric arguments.
    pub fn new(kind: u32, a: f64, b: f64, c: f64) -> Self {
        Self {
            version: IPC_VERSION,
            kind,
            a,
            b,
            c,
            text: [0; 128],
        }
    }

    /// A command of `kind` with a text argument; a text longer than
    /// [`COMMAND_TEXT_MAX`] bytes is refused, never cut.
    pub fn with_text(kind: u32, text: &str) -> Result<Self, TextTooLong> {
        if text.len() > COMMAND_TEXT_MAX {
            return Err(TextTooLong { len: text.len() });
        }
        Ok(Self {
            text: to_fixed(text),
            ..Self::new(kind, 0.0, 0.0, 0.0)
        })
    }
}

impl Reply {
    /// The reason as text.
    pub fn reason(&self) -> String {
        from_fixed(&self.reason)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_health_report_recorded_before_the_link_and_trip_figures_still_reads() {
        let mut value = serde_json::to_value(Health::default()).unwrap();
        let map = value.as_object_mut().unwrap();
        map.retain(|k, _| {
            !k.starts_with("link_") && !k.starts_with("board_") && !k.starts_with("trip_")
        });
        let back: Health = serde_json::from_value(value).unwrap();
        assert_eq!(back, Health::default());
    }

    #[test]
    fn sizes_are_fixed_and_padding_free() {
        assert_eq!(size_of::<TickState>(), 224);
        assert_eq!(size_of::<Health>(), 400);
        assert_eq!(size_of::<Event>(), 48);
        assert_eq!(size_of::<Command>(), 160);
        assert_eq!(size_of::<Reply>(), 112);
    }

    #[test]
    fn fixed_text_round_trips_and_cuts_at_a_char_boundary() {
        let b: [u8; 8] = to_fixed("e1");
        assert_eq!(from_fixed(&b), "e1");
        let b: [u8; 4] = to_fixed("aé€");
        assert_eq!(from_fixed(&b), "aé");
    }

    #[test]
    fn a_text_that_does_not_fit_is_refused_or_marked_never_cut_silently() {
        let long = "/".repeat(COMMAND_TEXT_MAX + 1);
        assert_eq!(
            Command::with_text(command_kind::LOAD_CALIBRATION, &long),
            Err(TextTooLong { len: 128 })
        );
        let fits = "x".repeat(COMMAND_TEXT_MAX);
        let c = Command::with_text(command_kind::LOAD_CALIBRATION, &fits).unwrap();
        assert_eq!(command_text(&c), Ok(fits));
        let mut full = c;
        full.text = [b'x'; 128];
        let e = command_text(&full).unwrap_err();
        assert!(e.contains("may have been cut"), "{e}");
        // A reason cut to fit says so, at a character boundary.
        let b: [u8; 8] = to_fixed_marked("ab€€€€");
        assert_eq!(from_fixed(&b), "ab€...");
        let b: [u8; 7] = to_fixed_marked("ab€€€€");
        assert_eq!(from_fixed(&b), "ab...");
        let b: [u8; 8] = to_fixed_marked("abcdefgh");
        assert_eq!(from_fixed(&b), "abcdefgh");
        let b: [u8; 8] = to_fixed_marked("abcdefghi");
        assert_eq!(from_fixed(&b), "abcde...");
    }
}
