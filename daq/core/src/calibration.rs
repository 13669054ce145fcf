//! The load-cell calibration in force: per cell a gain and an offset, the
//! cells' positions on the plate, and where the rig's axis stands on it.
//!
//! `F_i = gain_i (raw_i - offset_i)`, newtons.

use drivers::CELL_COUNT;
use drivers::NOMINAL_GAIN_N_PER_COUNT;
use serde::{Deserialize, Serialize};

use crate::check::{ConfigError, readable};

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

    /// Every value finite and in its range ([`ranges`]); the first problem
    /// names its key (`calibration.gain[2]`).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_cells(self, &|name, i| match i {
            Some(i) => format!("calibration.{name}[{i}]"),
            None => format!("calibration.{name}"),
        })
        .map_err(|r| ConfigError::Invalid {
            key: r.key,
            expected: format!("{}, got {}", r.expected, r.value),
        })
    }
}

/// The ranges of a calibration's values, with their units and reasons:
/// what both `[calibration]` and a calibration file are checked against.
pub mod ranges {
    use drivers::NOMINAL_GAIN_N_PER_COUNT;

    /// A cell's gain, N per count: from 0.1 to 10 times the nominal
    /// (2e-5 to 2e-3); further off is a wrong channel or unit, not a cell.
    pub const GAIN_RATIO: [f64; 2] = [0.1, 10.0];
    /// The largest |offset|, counts: a raw reading is a 32-bit number.
    pub const OFFSET_MAX: f64 = 2_147_483_648.0;
    /// The largest |x|, |y| of a cell or the mount, m: the plate is 80 mm
    /// square, the rig stands on it.
    pub const POSITION_MAX_M: f64 = 0.5;
    /// The largest test mass, kg (the cells read a few kg at full scale).
    pub const MASS_MAX_KG: f64 = 100.0;
    /// The largest force residual, N.
    pub const FORCE_RESIDUAL_MAX_N: f64 = 1000.0;
    /// The largest centre-of-pressure error, mm.
    pub const COP_ERROR_MAX_MM: f64 = 1000.0;

    /// Why a gain is refused, or `None`.
    pub fn gain(g: f64) -> Option<String> {
        let [lo, hi] =
            GAIN_RATIO.map(|r| crate::check::significant(r * NOMINAL_GAIN_N_PER_COUNT, 3));
        if !(g.is_finite() && g > 0.0) {
            Some("a gain > 0 (N per count)".to_owned())
        } else if !(lo..=hi).contains(&g) {
            Some(format!(
                "a gain from {lo:e} to {hi:e} N per count (0.1 to 10 times the nominal {NOMINAL_GAIN_N_PER_COUNT:e}: further off is a wrong channel or unit, not a cell)"
            ))
        } else {
            None
        }
    }

    /// Why an uncertainty of `of` (a gain, N per count) is refused.
    pub fn gain_std(std: f64, of: f64) -> Option<String> {
        (!(std.is_finite() && std >= 0.0 && std <= of.abs())).then(|| {
            "an uncertainty from 0 to the gain itself (N per count: beyond 100 % the gain is not known)".to_owned()
        })
    }

    /// Why an offset (or with `std`, its uncertainty) is refused.
    pub fn offset(o: f64, std: bool) -> Option<String> {
        let ok = o.is_finite() && o.abs() <= OFFSET_MAX && (!std || o >= 0.0);
        (!ok).then(|| {
            if std {
                format!("an uncertainty from 0 to {OFFSET_MAX} counts (a raw reading is 32 bits)")
            } else {
                format!("an offset within +-{OFFSET_MAX} counts (a raw reading is 32 bits)")
            }
        })
    }

    /// Why a position on the plate is refused.
    pub fn position(v: f64) -> Option<String> {
        (!(v.is_finite() && v.abs() <= POSITION_MAX_M)).then(|| {
            format!("a position within +-{POSITION_MAX_M} m of the plate's centre (the plate is 80 mm square)")
        })
    }

    /// Why a number that must be finite, from `lo` to `hi`, is refused.
    pub fn between(v: f64, lo: f64, hi: f64, what: &str) -> Option<String> {
        (!(v.is_finite() && v >= lo && v <= hi)).then(|| what.to_owned())
    }
}

/// One refused value of a calibration.
pub struct Refusal {
    /// The key, as the message names it.
    pub key: String,
    /// The value as the message shows it.
    pub value: String,
    /// What the key accepts.
    pub expected: String,
}

/// `Ok` when `problem` is `None`, else the refusal of `key` for `value`.
pub fn refuse(key: String, value: f64, problem: Option<String>) -> Result<(), Refusal> {
    match problem {
        None => Ok(()),
        Some(expected) => Err(Refusal {
            key,
            value: readable(value),
            expected,
        }),
    }
}

/// The four cells' gains, offsets and positions and the mount point in
/// their ranges; `key(name, index)` names a value.
pub fn check_cells(
    c: &CellCalibration,
    key: &dyn Fn(&str, Option<usize>) -> String,
) -> Result<(), Refusal> {
    for i in 0..CELL_COUNT {
        refuse(key("gain", Some(i)), c.gain[i], ranges::gain(c.gain[i]))?;
        refuse(
            key("offset", Some(i)),
            c.offset[i],
            ranges::offset(c.offset[i], false),
        )?;
        refuse(key("x", Some(i)), c.x[i], ranges::position(c.x[i]))?;
        refuse(key("y", Some(i)), c.y[i], ranges::position(c.y[i]))?;
    }
    refuse(key("mount_x", None), c.mount_x, ranges::position(c.mount_x))?;
    refuse(key("mount_y", None), c.mount_y, ranges::position(c.mount_y))
}
