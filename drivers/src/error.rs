//! The error every driver call returns: small, `Copy`, and matchable by kind.

use core::fmt;

/// What went wrong in a driver call, in terms a caller can act on.
///
/// The set grows with new drivers, so matches need a wildcard arm.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// No answer within the time the device is allowed.
    Timeout,
    /// The device is gone (cable out, port closed).
    Disconnected,
    /// Bytes arrived but did not form a valid frame.
    CorruptFrame,
    /// The device lost data because it was not read in time.
    Overrun,
    /// A value outside what the device can represent or accept.
    OutOfRange,
    /// The device answered with the same sample as before.
    Stale,
    /// The device refused the request (output disabled by the device itself,
    /// a fault latched on the board, ...).
    Refused,
}

impl ErrorKind {
    /// A short lower-case name, for status lines and logs.
    pub const fn as_str(self) -> &'static str {
        match self {
            ErrorKind::Timeout => "timeout",
            ErrorKind::Disconnected => "disconnected",
            ErrorKind::CorruptFrame => "corrupt frame",
            ErrorKind::Overrun => "overrun",
            ErrorKind::OutOfRange => "out of range",
            ErrorKind::Stale => "stale sample",
            ErrorKind::Refused => "refused",
        }
    }
}

/// Which device an error came from.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Device {
    /// The quadrature encoder on the axis.
    Encoder,
    /// The four load cells under the plate.
    LoadCells,
    /// The motor's voltage output (PWM / DAC and H-bridge).
    Output,
    /// The device's sample clock (device pacing).
    SampleClock,
}

/// A driver error: which device, and what kind of failure.
///
/// It is `Copy` and carries no heap data, so the real-time loop can return,
/// count and publish it without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct DriverError {
    device: Device,
    kind: ErrorKind,
}

impl DriverError {
    /// An error of `kind` on `device`.
    pub const fn new(device: Device, kind: ErrorKind) -> Self {
        Self { device, kind }
    }

    /// The kind of failure, to match on.
    pub const fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// The device that failed.
    pub const fn device(&self) -> Device {
        self.device
    }
}

impl fmt::Display for DriverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let device = match self.device {
            Device::Encoder => "encoder",
            Device::LoadCells => "load cells",
            Device::Output => "voltage output",
            Device::SampleClock => "sample clock",
        };
        write!(f, "{device}: {}", self.kind.as_str())
    }
}

impl core::error::Error for DriverError {}
