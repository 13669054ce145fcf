//! Fault scenarios of the simulated rig: what a real rig's devices do wrong,
//! on cue, so that every path of the supervisor can be exercised.

use serde::{Deserialize, Serialize};

use crate::{CELL_COUNT, Device, ErrorKind};

/// A fault scenario (`[mock.fault]`). Times are simulated seconds since
/// start.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum FaultConfig {
    /// Nothing goes wrong.
    #[default]
    None,
    /// The encoder read fails (timeout) for a while.
    EncoderDropout {
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        duration_s: f64,
    },
    /// The load-cell read fails (timeout) for a while.
    CellsDropout {
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        duration_s: f64,
    },
    /// Every device is gone (cable out) for a while, then back.
    Disconnect {
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        duration_s: f64,
    },
    /// The encoder count jumps by `counts` (electrical noise on the lines).
    EncoderGlitch {
        /// Start, s.
        start_s: f64,
        /// Size of the jump, counts.
        counts: i32,
    },
    /// One cell's reading sticks at a value.
    CellStuck {
        /// Start, s.
        start_s: f64,
        /// Which cell, 0-3.
        cell: usize,
        /// The stuck reading, counts.
        counts: i32,
    },
    /// The output refuses every write from then on.
    OutputRefusal {
        /// Start, s.
        start_s: f64,
    },
    /// The device stops answering for a while: the next read blocks (timer
    /// pacing) or no sample arrives (device pacing).
    Stall {
        /// Start, s.
        start_s: f64,
        /// Duration, ms.
        duration_ms: f64,
    },
}

/// Why a fault configuration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("mock.fault.{key}: expected {expected}")]
pub struct FaultConfigError {
    /// The field.
    pub key: &'static str,
    /// What it accepts.
    pub expected: &'static str,
}

fn time_ok(t: f64) -> bool {
    t.is_finite() && t >= 0.0
}

impl FaultConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), FaultConfigError> {
        let err = |key, expected| Err(FaultConfigError { key, expected });
        match *self {
            FaultConfig::None => Ok(()),
            FaultConfig::EncoderDropout {
                start_s,
                duration_s,
            }
            | FaultConfig::CellsDropout {
                start_s,
                duration_s,
            }
            | FaultConfig::Disconnect {
                start_s,
                duration_s,
            } => {
                if !time_ok(start_s) {
                    return err("start_s", "a time >= 0 (s)");
                }
                if !(duration_s.is_finite() && duration_s > 0.0) {
                    return err("duration_s", "a duration > 0 (s)");
                }
                Ok(())
            }
            FaultConfig::EncoderGlitch { start_s, .. } | FaultConfig::OutputRefusal { start_s } => {
                if time_ok(start_s) {
                    Ok(())
                } else {
                    err("start_s", "a time >= 0 (s)")
                }
            }
            FaultConfig::CellStuck { start_s, cell, .. } => {
                if !time_ok(start_s) {
                    return err("start_s", "a time >= 0 (s)");
                }
                if cell >= CELL_COUNT {
                    return err("cell", "a cell number from 0 to 3");
                }
                Ok(())
            }
            FaultConfig::Stall {
                start_s,
                duration_ms,
            } => {
                if !time_ok(start_s) {
                    return err("start_s", "a time >= 0 (s)");
                }
                if !(duration_ms.is_finite() && duration_ms > 0.0 && duration_ms <= 60_000.0) {
                    return err("duration_ms", "a duration above 0 and at most 60000 ms");
                }
                Ok(())
            }
        }
    }

    fn window(start: f64, duration: f64, t: f64) -> bool {
        t >= start && t < start + duration
    }

    /// How a read of `device` fails at simulated time `t`, if it does: the
    /// devices unplugged, or that device's own dropout.
    pub fn read_failure(&self, device: Device, t: f64) -> Option<ErrorKind> {
        if self.disconnected(t) {
            return Some(ErrorKind::Disconnected);
        }
        let dropout = match (self, device) {
            (
                &FaultConfig::EncoderDropout {
                    start_s,
                    duration_s,
                },
                Device::Encoder,
            )
            | (
                &FaultConfig::CellsDropout {
                    start_s,
                    duration_s,
                },
                Device::LoadCells,
            ) => Self::window(start_s, duration_s, t),
            _ => false,
        };
        dropout.then_some(ErrorKind::Timeout)
    }

    /// Whether the devices are unplugged at `t`.
    pub fn disconnected(&self, t: f64) -> bool {
        matches!(*self, FaultConfig::Disconnect { start_s, duration_s } if Self::window(start_s, duration_s, t))
    }

    /// The encoder's added offset at `t`, counts.
    pub fn encoder_offset(&self, t: f64) -> i32 {
        match *self {
            FaultConfig::EncoderGlitch { start_s, counts } if t >= start_s => counts,
            _ => 0,
        }
    }

    /// A stuck cell at `t`: (cell, reading).
    pub fn stuck_cell(&self, t: f64) -> Option<(usize, i32)> {
        match *self {
            FaultConfig::CellStuck {
                start_s,
                cell,
                counts,
            } if t >= start_s => Some((cell, counts)),
            _ => None,
        }
    }

    /// Whether the output refuses writes at `t`.
    pub fn output_refuses(&self, t: f64) -> bool {
        matches!(*self, FaultConfig::OutputRefusal { start_s } if t >= start_s)
    }

    /// The stall, if any: (start, duration in seconds).
    pub fn stall(&self) -> Option<(f64, f64)> {
        match *self {
            FaultConfig::Stall {
                start_s,
                duration_ms,
            } => Some((start_s, duration_ms * 1e-3)),
            _ => None,
        }
    }
}
