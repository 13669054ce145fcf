//! The load-cell calibration in force: per cell a gain and an offset, the
//! cells' positions on the plate, and where the rig's axis stands on it.
//!
//! `F_i = gain_i (raw_i - offset_i)`, newtons.

use drivers::CELL_COUNT;
use drivers::mock::NOMINAL_GAIN_N_PER_COUNT;
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// Gains, offsets and geometry of the four cells (`[calibration]`). The
/// default is the datasheet's: nominal gain, zero offset, the plate's
/// nominal geometry, the rig at the plate's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellCalibration {
    /// x of each cell on the plate, m.
    pub x: [f64; CELL_COUNT],
    /// y of each cell on the plate, m.
    pub y: [f64; CELL_COUNT],
    /// Gain of each channel, N per count.
    pub gain: [f64; CELL_COUNT],
    /// Reading of each channel with the plate empty, counts.
    pub offset: [f64; CELL_COUNT],
    /// Where the rig's axis stands on the plate, x, m.
    pub mount_x: f64,
    /// Where the rig's axis stands on the plate, y, m.
    pub mount_y: f64,
}

impl Default for CellCalibration {
    fn default() -> Self {
        Self {
            x: [0.04, -0.04, -0.04, 0.04],
            y: [0.04, 0.04, -0.04, -0.04],
            gain: [NOMINAL_GAIN_N_PER_COUNT; CELL_COUNT],
            offset: [0.0; CELL_COUNT],
            mount_x: 0.0,
            mount_y: 0.0,
        }
    }
}

impl CellCalibration {
    /// Calibrated force of each cell, N.
    pub fn forces(&self, raw: &[i32; CELL_COUNT]) -> [f64; CELL_COUNT] {
        let mut f = [0.0; CELL_COUNT];
        for (i, f) in f.iter_mut().enumerate() {
            *f = self.gain[i] * (f64::from(raw[i]) - self.offset[i]);
        }
        f
    }

    /// Gains positive and finite, everything else finite.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::require(
            "calibration.gain",
            self.gain.iter().all(|g| g.is_finite() && *g > 0.0),
            "four finite gains > 0 (N per count)",
        )?;
        ConfigError::require(
            "calibration.offset",
            self.offset.iter().all(|o| o.is_finite()),
            "four finite offsets (counts)",
        )?;
        ConfigError::require(
            "calibration.x",
            self.x.iter().chain(&self.y).all(|v| v.is_finite()),
            "finite cell positions (m)",
        )?;
        ConfigError::require(
            "calibration.mount_x",
            self.mount_x.is_finite() && self.mount_y.is_finite(),
            "a finite mount point (m)",
        )
    }
}
