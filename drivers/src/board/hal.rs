//! The board's hardware, as the board logic reaches it: one small trait
//! per part, in the embedded-hal style of `crate::traits` (the caller owns
//! the buffers, nothing allocates). A firmware implements them on its
//! peripherals; the emulator on its simulated rig.

use crate::CELL_COUNT;
use crate::protocol::Message;

/// A sensor that cannot be read at this sample (the board reports it:
/// FAULT 3 for the load cells, 4 for the encoder).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorFailed;

/// The quadrature counter on the pendulum's axis.
pub trait Quadrature {
    /// The x4 count, 32 bits, wrapping; 0 at power-up, never reset by the
    /// board logic (docs/protocol.md, "Conventions").
    fn count(&mut self) -> Result<i32, SensorFailed>;
}

/// The four load-cell channels, read together at each sample instant.
pub trait CellAdc {
    /// Fills `raw` with each cell's signed ADC reading, sign-extended.
    fn read(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), SensorFailed>;
}

/// The motor's H-bridge: PWM duty and the enable that opens it.
pub trait HBridge {
    /// Drives the bridge at `duty` (already clamped to
    /// `-pwm_max..=pwm_max`; positive towards increasing counts) and
    /// enables it. Held until the next call of either method.
    fn drive(&mut self, duty: i16);
    /// Opens the bridge: no current. Called at every opening, so it may
    /// come when the bridge is already open.
    fn open(&mut self);
}

/// The bridge's current sense.
pub trait CurrentSense {
    /// The armature current's magnitude now, mA.
    fn current_ma(&mut self) -> u32;
}

/// The board's free-running microsecond timer (`SAMPLE.timestamp_us`).
pub trait Clock {
    /// Microseconds since power-up, as the board's crystal counts them
    /// (wraps after 71 minutes).
    fn now_us(&mut self) -> u32;
}

/// All of the board's hardware: implemented for any type that has each part.
pub trait Hal: Quadrature + CellAdc + HBridge + CurrentSense + Clock {}

impl<T: Quadrature + CellAdc + HBridge + CurrentSense + Clock> Hal for T {}

/// Where the board's frames go (its UART or USB endpoint), and what it did.
pub trait Outbox {
    /// Writes one encoded frame (`frame`, delimiter included; `message` is
    /// what it encodes) whole, or nothing: false when there is no room
    /// (the transmit buffer full, the host not reading). A SAMPLE that
    /// could not go sets `SAMPLES_DROPPED` in the next one sent.
    fn send(&mut self, message: &Message, frame: &[u8]) -> bool;

    /// What the board logic did (for a log, a LED, counters). Does
    /// nothing unless implemented.
    fn event(&mut self, event: Event) {
        let _ = event;
    }
}

/// What the board logic did, as [`Outbox::event`] hears it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A HOST_HELLO of the board's version started a session.
    Session {
        /// The host's version (the board's own).
        host_version: u16,
        /// The watchdog applied, ms.
        watchdog_ms: u16,
    },
    /// A HOST_HELLO of another version was refused (FAULT 5 sent).
    VersionRefused {
        /// The version the host asked for.
        host_version: u16,
    },
    /// A valid COMMAND came.
    Command {
        /// The sample it answers.
        answers_seq: u32,
        /// It answers one of the last 3 samples of this session (B5).
        fresh: bool,
    },
    /// A run of bytes from the host was no valid frame (bad COBS, CRC,
    /// length, type or field): discarded as if it had not come.
    Rejected,
    /// The bridge began to drive.
    OutputEnabled,
    /// The bridge opened after driving, on a COMMAND or a HOST_HELLO (a
    /// trip says so with its own event).
    OutputDisabled,
    /// The watchdog opened the bridge and latched (FAULT 2 sent).
    WatchdogTripped {
        /// Time since the last fresh COMMAND, ms.
        since_ms: u32,
    },
    /// The current limit opened the bridge and latched (FAULT 1 sent).
    Overcurrent {
        /// The current, mA.
        current_ma: u32,
    },
    /// A CLEAR_FAULT came.
    ClearFault {
        /// A trip was latched and is now cleared.
        cleared: bool,
    },
}
