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

    /// One line saying what this rig is.
    fn describe(&self) -> std::string::String;
}
