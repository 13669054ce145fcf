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
    /// device can produce.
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
