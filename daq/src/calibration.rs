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

/// The calibration file `daq-calib` writes and the daemon loads: versioned,
/// human-readable TOML.
///
/// ```toml
/// version = 1
/// date = "2026-12-13T05:10:00Z"
/// [cells]
/// x = [0.04, -0.04, -0.04, 0.04]
/// y = [0.04, 0.04, -0.04, -0.04]
/// gain = [2.06e-4, 1.93e-4, 2.11e-4, 1.97e-4]
/// gain_std = [1e-7, 1e-7, 1e-7, 1e-7]
/// offset = [412.0, -287.0, 153.0, -96.0]
/// offset_std = [3.6, 3.6, 3.6, 3.6]
/// [mount]
/// x = 0.0
/// y = 0.0
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Format version: 1.
    pub version: u32,
    /// When it was made (RFC 3339, UTC).
    pub date: String,
    /// The cells.
    pub cells: CellsRecord,
    /// Where the rig's axis stands on the plate.
    #[serde(default)]
    pub mount: MountRecord,
    /// How the tare went.
    #[serde(default)]
    pub tare: Option<TareRecord>,
    /// The placements the gains were solved from.
    #[serde(default)]
    pub placements: Vec<PlacementRecord>,
}

/// The cells' calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellsRecord {
    /// x of each cell, m.
    pub x: [f64; CELL_COUNT],
    /// y of each cell, m.
    pub y: [f64; CELL_COUNT],
    /// Gain of each cell, N per count.
    pub gain: [f64; CELL_COUNT],
    /// Standard uncertainty of each gain, N per count.
    #[serde(default)]
    pub gain_std: [f64; CELL_COUNT],
    /// Reading of each cell with the plate empty, counts.
    pub offset: [f64; CELL_COUNT],
    /// Standard uncertainty of each offset, counts.
    #[serde(default)]
    pub offset_std: [f64; CELL_COUNT],
}

/// The rig's mount point on the plate, m.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountRecord {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
}

/// The tare's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TareRecord {
    /// Samples averaged per cell.
    pub samples: usize,
    /// Spread of each cell's readings, counts.
    pub std: [f64; CELL_COUNT],
}

/// One placement and how well the calibration explains it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementRecord {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Position, m.
    pub x: f64,
    /// Position, m.
    pub y: f64,
    /// Calibrated force minus the weight, N.
    pub force_residual_n: f64,
    /// Calibrated centre of pressure's distance from the position, mm.
    pub cop_error_mm: f64,
}

/// A calibration file that was refused: names the file and the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct CalibrationError {
    /// The file.
    pub path: String,
    /// What is wrong, with the key or line.
    pub problem: String,
}

/// A stable 64-bit hash (FNV-1a) of a calibration's text: what the daemon
/// publishes and records as "the calibration in force".
pub fn calibration_hash(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl CalibrationFile {
    /// The calibration the stack uses.
    pub fn to_cells(&self) -> CellCalibration {
        CellCalibration {
            x: self.cells.x,
            y: self.cells.y,
            gain: self.cells.gain,
            offset: self.cells.offset,
            mount_x: self.mount.x,
            mount_y: self.mount.y,
        }
    }

    /// The file's text.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Parses and checks a calibration's text; `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<Self, CalibrationError> {
        let fail = |problem: String| CalibrationError {
            path: path.to_owned(),
            problem,
        };
        let file: CalibrationFile =
            toml::from_str(text).map_err(|e| fail(crate::config::describe_toml_error(text, &e)))?;
        if file.version != 1 {
            return Err(fail(format!(
                "version = {}: expected 1 (this daemon reads version 1)",
                file.version
            )));
        }
        let c = &file.cells;
        for i in 0..CELL_COUNT {
            let g = c.gain[i];
            if !(g.is_finite() && g > 0.0) {
                return Err(fail(format!(
                    "cells.gain[{i}] = {g}: expected a gain > 0 (N per count)"
                )));
            }
            let ratio = g / NOMINAL_GAIN_N_PER_COUNT;
            if !(0.1..=10.0).contains(&ratio) {
                return Err(fail(format!(
                    "cells.gain[{i}] = {g:e}: implausible, {ratio:.2} times the nominal {NOMINAL_GAIN_N_PER_COUNT:e} N per count"
                )));
            }
            for (key, v) in [
                ("offset", c.offset[i]),
                ("x", c.x[i]),
                ("y", c.y[i]),
                ("gain_std", c.gain_std[i]),
            ] {
                if !v.is_finite() {
                    return Err(fail(format!(
                        "cells.{key}[{i}] = {v}: expected a finite number"
                    )));
                }
            }
        }
        if !(file.mount.x.is_finite() && file.mount.y.is_finite()) {
            return Err(fail("mount: expected finite x and y (m)".into()));
        }
        Ok(file)
    }

    /// Reads and checks a calibration file; returns it and its hash.
    pub fn load(path: &std::path::Path) -> Result<(Self, u64), CalibrationError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| CalibrationError {
            path: shown.clone(),
            problem: format!("cannot read: {e}"),
        })?;
        Ok((Self::parse(&shown, &text)?, calibration_hash(&text)))
    }
}

#[cfg(test)]
mod file_tests {
    use super::*;

    const GOOD: &str = "version = 1\ndate = \"2026-12-13T05:10:00Z\"\n[cells]\nx = [0.04, -0.04, -0.04, 0.04]\n\
        y = [0.04, 0.04, -0.04, -0.04]\ngain = [2.06e-4, 1.93e-4, 2.11e-4, 1.97e-4]\noffset = [412.0, -287.0, 153.0, -96.0]\n";

    #[test]
    fn a_good_file_loads_and_hashes_stably() {
        let f = CalibrationFile::parse("cal.toml", GOOD).unwrap();
        assert_eq!(f.to_cells().gain[2], 2.11e-4);
        assert_eq!(calibration_hash(GOOD), calibration_hash(GOOD));
        assert_ne!(
            calibration_hash(GOOD),
            calibration_hash(&GOOD.replace("412.0", "413.0"))
        );
        let back = CalibrationFile::parse("cal.toml", &f.to_toml()).unwrap();
        assert_eq!(back, f);
    }

    #[test]
    fn bad_files_are_refused_naming_the_file_and_the_key() {
        let cases = [
            (
                GOOD.replace("2.11e-4", "-2.11e-4"),
                "cal.toml: cells.gain[2] = -0.000211: expected a gain > 0",
            ),
            (
                GOOD.replace("1.93e-4", "0.0"),
                "cal.toml: cells.gain[1] = 0: expected a gain > 0",
            ),
            (
                GOOD.replace("2.06e-4", "0.5"),
                "cal.toml: cells.gain[0] = 5e-1: implausible",
            ),
            (
                GOOD.replace("version = 1", "version = 7"),
                "cal.toml: version = 7: expected 1",
            ),
            (
                GOOD.replace("[cells]", "[cells]\nfudge = 2"),
                "cal.toml: line 4, column 1: unknown field `fudge`",
            ),
            (
                "version = 1\ndate = \"x\"\n[cells]\ngain = [1, 2]\n".to_owned(),
                "cal.toml: line 4",
            ),
        ];
        for (text, expected) in cases {
            let e = CalibrationFile::parse("cal.toml", &text)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(expected), "{e}");
        }
    }
}
