//! The device traits: one small, object-safe trait per kind of device.
//!
//! Every method is fallible and the caller owns the buffers, as in
//! embedded-hal. A rig is assembled at start from whatever implements these
//! (the mock rig, the serial DAQ board), so the loop never knows which.

use crate::DriverError;
#[cfg(feature = "std")]
use crate::mock::{GroundTruth, MockRig};

/// Number of load cells under the plate.
pub const CELL_COUNT: usize = 4;

/// The nominal sensitivity of a cell channel, N per ADC count (datasheet
/// figure the daemon's default calibration starts from).
pub const NOMINAL_GAIN_N_PER_COUNT: f64 = 2.0e-4;

/// The quadrature encoder on the pendulum's axis.
pub trait Encoder {
    /// The hardware counter, in quadrature counts (four per line).
    ///
    /// The counter is 32 bits wide and wraps; callers unwrap it with
    /// `wrapping_sub` against the previous reading.
    fn read_counts(&mut self) -> Result<i32, DriverError>;
}

/// The four load-cell channels under the plate.
pub trait LoadCells {
    /// Fills `raw` with the latest ADC reading of each cell, in counts.
    fn read_raw(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), DriverError>;
}

/// The motor's voltage output (an H-bridge driven by PWM, or a DAC into a
/// power amplifier).
pub trait VoltageOutput {
    /// Drives the armature with `volts` (zero-order hold until the next
    /// call). Enables the output if it was disabled.
    ///
    /// Returns the voltage actually applied, which may be clamped to what the
    /// device can produce. A device paced by its own samples drives only in
    /// answer to a new one: called when none came, it sends nothing, holds
    /// what it drives, and returns that.
    fn set_voltage(&mut self, volts: f64) -> Result<f64, DriverError>;

    /// Switches the output off: the bridge opens and the armature carries no
    /// current. Must be safe to call at any time, any number of times.
    fn disable(&mut self) -> Result<(), DriverError>;

    /// Clears a fault the device latched on its own (a board's watchdog or
    /// current trip). Called only when an operator clears the daemon's
    /// fault; the output stays off until the next `set_voltage`. Devices
    /// that latch nothing have nothing to do.
    fn clear_fault(&mut self) -> Result<(), DriverError> {
        Ok(())
    }

    /// Whether the output is currently driving the motor.
    fn is_enabled(&self) -> bool;
}

/// A whole rig as the daemon sees it: encoder, load cells and output, plus
/// what a simulated rig needs from the loop (time) and offers it (truth).
///
/// Assembled at start from configuration and used as `Box<dyn Rig>`: the
/// real-time loop never knows which rig it drives.
#[cfg(feature = "std")]
pub trait Rig: Encoder + LoadCells + VoltageOutput + Send {
    /// A simulated rig moves its plant on to `t_ns` since the loop started;
    /// real hardware ignores it.
    fn advance_to(&mut self, t_ns: u64) {
        let _ = t_ns;
    }

    /// Device pacing: blocks until the device's next sample, or fails with
    /// a timeout after `timeout_ns`.
    fn wait_for_sample(&mut self, timeout_ns: u64) -> Result<(), DriverError>;

    /// What really happened, when the rig is simulated.
    fn truth(&self) -> Option<GroundTruth> {
        None
    }

    /// The simulation itself, when the rig is simulated (scenario and test
    /// commands act on it).
    fn simulation(&mut self) -> Option<&mut MockRig> {
        None
    }

    /// The serial link's counters, when the rig is behind one.
    fn link(&self) -> Option<LinkStats> {
        None
    }

    /// The faults the device reported of itself, latched until
    /// [`VoltageOutput::clear_fault`] (the operator's clear): a board's
    /// FAULT reports and the trip bits of its samples. A rig that reports
    /// nothing of itself (the mock) has none.
    fn board_faults(&self) -> BoardFaults {
        BoardFaults::NONE
    }

    /// One line saying what this rig is.
    fn describe(&self) -> std::string::String;
}

/// What a rig behind a serial link has seen of it since start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "std", derive(serde::Serialize))]
pub struct LinkStats {
    /// A board is connected and in session now.
    pub connected: bool,
    /// Valid frames received.
    pub frames: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Runs of bytes that were no frame (bad COBS, oversize, too short,
    /// unknown type, bad payload).
    pub framing_errors: u64,
    /// Samples the board numbered but that never arrived (gaps in its
    /// sequence).
    pub lost_samples: u64,
    /// Samples that arrived while an earlier one was still unread: the
    /// loop took only the newest.
    pub late_samples: u64,
    /// Sessions begun again after a disconnect.
    pub reconnects: u64,
    /// Fault reports from the board.
    pub board_faults: u64,
    /// The last fault code the board reported (0: none).
    pub last_board_fault: u16,
    /// The status bits of the board's latest sample.
    pub board_status: u16,
    /// How fast the board's clock runs against the host's, ppm (positive:
    /// its periods are longer), from its sample timestamps over the
    /// session; 0 until two seconds of samples.
    pub board_clock_ppm: f64,
}

/// The classes of fault a device reported of itself (a set of bits), as
/// the driver latches them: from the board's FAULT reports (every code,
/// unknown ones included) and from the trip bits of its samples. Cleared
/// only by the operator's clear (`VoltageOutput::clear_fault`); the
/// daemon's supervisor trips on any of them in the tick it arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct BoardFaults(u8);

impl BoardFaults {
    /// Nothing reported.
    pub const NONE: Self = Self(0);
    /// The encoder's counter failed (FAULT 4).
    pub const ENCODER: Self = Self(1 << 0);
    /// The load cells' ADC failed (FAULT 3).
    pub const LOAD_CELLS: Self = Self(1 << 1);
    /// The bridge's current limit opened it (FAULT 1, status OVERCURRENT).
    pub const BRIDGE: Self = Self(1 << 2);
    /// The board's watchdog expired (FAULT 2, status WATCHDOG_TRIPPED).
    pub const WATCHDOG: Self = Self(1 << 3);
    /// A report that fits no other class: the protocol version refused
    /// (FAULT 5) in session, or a code this driver does not know.
    pub const PROTOCOL: Self = Self(1 << 4);
    /// The sample stream broke the protocol's rules (found by the host, not
    /// reported by the board): `seq` went back without a hello (a reset),
    /// jumped further than the board's clock allows, or came faster than
    /// the announced rate.
    pub const SAMPLING: Self = Self(1 << 5);

    /// Every class with its name.
    pub const NAMES: [(BoardFaults, &'static str); 6] = [
        (Self::ENCODER, "encoder"),
        (Self::LOAD_CELLS, "load cells"),
        (Self::BRIDGE, "bridge overcurrent"),
        (Self::WATCHDOG, "board watchdog"),
        (Self::PROTOCOL, "protocol or unknown"),
        (Self::SAMPLING, "sample stream"),
    ];

    /// The class of a FAULT report's code (docs/protocol.md); an unknown
    /// code is [`Self::PROTOCOL`], never nothing.
    pub const fn from_fault_code(code: u16) -> Self {
        use crate::protocol::fault_code;
        match code {
            fault_code::OVERCURRENT => Self::BRIDGE,
            fault_code::WATCHDOG => Self::WATCHDOG,
            fault_code::ADC => Self::LOAD_CELLS,
            fault_code::ENCODER => Self::ENCODER,
            _ => Self::PROTOCOL,
        }
    }

    /// The classes a sample's status bits latch: its trip bits
    /// (OVERCURRENT, WATCHDOG_TRIPPED). ADC_OVERRANGE and SAMPLES_DROPPED
    /// latch nothing, and nor do the reserved bits.
    pub const fn from_status(status: u16) -> Self {
        use crate::protocol::status;
        let mut bits = 0;
        if status & status::OVERCURRENT != 0 {
            bits |= Self::BRIDGE.0;
        }
        if status & status::WATCHDOG_TRIPPED != 0 {
            bits |= Self::WATCHDOG.0;
        }
        Self(bits)
    }

    /// The classes of `bits` as [`Self::bits`] gives them (bits of no
    /// class dropped).
    pub const fn from_bits(bits: u8) -> Self {
        Self(bits & 0b11_1111)
    }

    /// The classes in both.
    pub const fn intersection(self, other: Self) -> Self {
        Self(self.0 & other.0)
    }

    /// The raw bits.
    pub const fn bits(self) -> u8 {
        self.0
    }

    /// Whether nothing is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether every class of `other` is set.
    pub const fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Whether any class of `other` is set.
    pub const fn intersects(self, other: Self) -> bool {
        self.0 & other.0 != 0
    }

    /// Both sets.
    pub const fn union(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }
}

impl core::ops::BitOr for BoardFaults {
    type Output = Self;
    fn bitor(self, other: Self) -> Self {
        self.union(other)
    }
}

impl core::ops::BitOrAssign for BoardFaults {
    fn bitor_assign(&mut self, other: Self) {
        *self = self.union(other);
    }
}

impl core::fmt::Display for BoardFaults {
    /// The classes' names, comma separated ("none" for none).
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.is_empty() {
            return f.write_str("none");
        }
        let mut first = true;
        for (class, name) in Self::NAMES {
            if self.intersects(class) {
                if !first {
                    f.write_str(", ")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        Ok(())
    }
}
