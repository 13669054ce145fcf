//! The calibration file `daq-calib` writes and the daemon loads: its
//! records, its checks and its hash.

use daq_core::calibration::{CellCalibration, Refusal, check_cells, ranges, refuse};
use drivers::CELL_COUNT;
use serde::{Deserialize, Serialize};

use crate::toml_file::{describe_toml_error, read_text_file};

/// The file's date an RFC 3339 time (`2026-12-13T05:10:00Z`, what
/// `daq-calib` writes): a date that cannot be read cannot say which
/// calibration is in force.
fn check_date(date: &str) -> Result<(), Refusal> {
    match humantime::parse_rfc3339_weak(date) {
        Ok(_) => Ok(()),
        Err(e) => Err(Refusal {
            key: "date".to_owned(),
            value: format!("{date:?}"),
            expected: format!("an RFC 3339 time such as \"2026-12-13T05:10:00Z\" ({e})"),
        }),
    }
}

/// The largest calibration file read, bytes (1 MiB: `daq-calib` writes
/// about 2 KiB, a few hundred placements included).
pub const CALIBRATION_FILE_MAX_BYTES: u64 = 1 << 20;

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
/// x_std = 4e-5
/// y_std = 4e-5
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

/// The rig's mount point on the plate, m, with its standard uncertainty
/// (0 in a file that states none).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MountRecord {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// Standard uncertainty of x, m.
    #[serde(default)]
    pub x_std: f64,
    /// Standard uncertainty of y, m.
    #[serde(default)]
    pub y_std: f64,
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
            toml::from_str(text).map_err(|e| fail(describe_toml_error(text, &e)))?;
        if file.version != 1 {
            return Err(fail(format!(
                "version = {}: expected 1 (this daemon reads version 1)",
                file.version
            )));
        }
        file.check()
            .map_err(|r| fail(format!("{} = {}: expected {}", r.key, r.value, r.expected)))?;
        Ok(file)
    }

    /// Every value of the file in its range: the cells as `[calibration]`
    /// is checked, their uncertainties, the tare and the placements.
    fn check(&self) -> Result<(), Refusal> {
        let c = &self.cells;
        check_cells(&self.to_cells(), &|name, i| match (name, i) {
            ("mount_x", _) => "mount.x".to_owned(),
            ("mount_y", _) => "mount.y".to_owned(),
            (name, Some(i)) => format!("cells.{name}[{i}]"),
            (name, None) => format!("cells.{name}"),
        })?;
        for i in 0..CELL_COUNT {
            refuse(
                format!("cells.gain_std[{i}]"),
                c.gain_std[i],
                ranges::gain_std(c.gain_std[i], c.gain[i]),
            )?;
            refuse(
                format!("cells.offset_std[{i}]"),
                c.offset_std[i],
                ranges::offset(c.offset_std[i], true),
            )?;
        }
        for (key, std) in [
            ("mount.x_std", self.mount.x_std),
            ("mount.y_std", self.mount.y_std),
        ] {
            refuse(
                key.to_owned(),
                std,
                ranges::between(
                    std,
                    0.0,
                    ranges::POSITION_MAX_M,
                    &format!("an uncertainty from 0 to {} m", ranges::POSITION_MAX_M),
                ),
            )?;
        }
        if let Some(tare) = &self.tare {
            refuse(
                "tare.samples".to_owned(),
                tare.samples as f64,
                (tare.samples == 0).then(|| "at least 1 sample".to_owned()),
            )?;
            for (i, &std) in tare.std.iter().enumerate() {
                refuse(format!("tare.std[{i}]"), std, ranges::offset(std, true))?;
            }
        }
        for (k, p) in self.placements.iter().enumerate() {
            let key = |name: &str| format!("placements[{k}].{name}");
            refuse(
                key("mass_kg"),
                p.mass_kg,
                (!(p.mass_kg > 0.0 && p.mass_kg <= ranges::MASS_MAX_KG)).then(|| {
                    format!(
                        "a mass above 0 and at most {} kg (a test mass the plate carries)",
                        ranges::MASS_MAX_KG
                    )
                }),
            )?;
            refuse(key("x"), p.x, ranges::position(p.x))?;
            refuse(key("y"), p.y, ranges::position(p.y))?;
            let most = ranges::FORCE_RESIDUAL_MAX_N;
            refuse(
                key("force_residual_n"),
                p.force_residual_n,
                ranges::between(
                    p.force_residual_n,
                    -most,
                    most,
                    &format!("a force within +-{most} N"),
                ),
            )?;
            let most = ranges::COP_ERROR_MAX_MM;
            refuse(
                key("cop_error_mm"),
                p.cop_error_mm,
                ranges::between(
                    p.cop_error_mm,
                    0.0,
                    most,
                    &format!("a distance from 0 to {most} mm"),
                ),
            )?;
        }
        check_date(&self.date)
    }

    /// Reads and checks a calibration file; returns it and its hash.
    ///
    /// Only a regular file of at most [`CALIBRATION_FILE_MAX_BYTES`] is
    /// read (a FIFO, a device such as /dev/zero or a directory is refused
    /// by name before it is opened, and a FIFO swapped in meanwhile cannot
    /// block: see [`read_text_file`]).
    pub fn load(path: &std::path::Path) -> Result<(Self, u64), CalibrationError> {
        let shown = path.display().to_string();
        let text =
            read_text_file(path, CALIBRATION_FILE_MAX_BYTES).map_err(|e| CalibrationError {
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
                "cal.toml: cells.gain[0] = 0.5: expected a gain from 2e-5 to 2e-3 N per count",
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

    #[test]
    fn every_field_is_checked_in_full() {
        let with = |extra: &str| GOOD.replace("[cells]\n", &format!("[cells]\n{extra}"));
        let full = format!(
            "{}[tare]\nsamples = 500\nstd = [80.0, 80.0, 80.0, 80.0]\n[[placements]]\nmass_kg = 0.2\nx = 0.03\ny = 0.03\nforce_residual_n = -0.002\ncop_error_mm = 0.3\n",
            with("gain_std = [1e-7, 1e-7, 1e-7, 1e-7]\noffset_std = [3.6, 3.6, 3.6, 3.6]\n")
        );
        let f = CalibrationFile::parse("cal.toml", &full).unwrap();
        assert_eq!(f.placements.len(), 1);
        let cases = [
            (
                with("offset_std = [3.6, nan, 3.6, 3.6]\n"),
                "cal.toml: cells.offset_std[1] = NaN: expected an uncertainty from 0 to 2147483648 counts",
            ),
            (
                with("gain_std = [1e-7, 1e-7, -1e-7, 1e-7]\n"),
                "cal.toml: cells.gain_std[2] = -1e-7: expected an uncertainty from 0 to the gain itself",
            ),
            (
                with("gain_std = [1e-3, 1e-7, 1e-7, 1e-7]\n"),
                "cal.toml: cells.gain_std[0] = 0.001: expected an uncertainty from 0 to the gain itself",
            ),
            (
                GOOD.replace("412.0", "1e300"),
                "cal.toml: cells.offset[0] = 1e300: expected an offset within +-2147483648 counts",
            ),
            (
                GOOD.replace("y = [0.04, 0.04", "y = [0.04, inf"),
                "cal.toml: cells.y[1] = inf: expected a position within +-0.5 m",
            ),
            (
                format!("{GOOD}[mount]\nx = 0.0\ny = -7.0\n"),
                "cal.toml: mount.y = -7: expected a position within +-0.5 m",
            ),
            (
                full.replace("samples = 500", "samples = 0"),
                "cal.toml: tare.samples = 0: expected at least 1 sample",
            ),
            (
                full.replace("std = [80.0, 80.0", "std = [80.0, -80.0"),
                "cal.toml: tare.std[1] = -80: expected an uncertainty from 0",
            ),
            (
                full.replace("mass_kg = 0.2", "mass_kg = -0.2"),
                "cal.toml: placements[0].mass_kg = -0.2: expected a mass above 0 and at most 100 kg",
            ),
            (
                full.replace("cop_error_mm = 0.3", "cop_error_mm = nan"),
                "cal.toml: placements[0].cop_error_mm = NaN: expected a distance from 0 to 1000 mm",
            ),
            (
                format!("{GOOD}[mount]\nx = 0.0\ny = 0.0\nx_std = -1e-5\n"),
                "cal.toml: mount.x_std = -1e-5: expected an uncertainty from 0 to 0.5 m",
            ),
            (
                format!("{GOOD}[mount]\nx = 0.0\ny = 0.0\ny_std = nan\n"),
                "cal.toml: mount.y_std = NaN: expected an uncertainty from 0 to 0.5 m",
            ),
            (
                GOOD.replace("2026-12-13T05:10:00Z", "yesterday"),
                "cal.toml: date = \"yesterday\": expected an RFC 3339 time such as \"2026-12-13T05:10:00Z\"",
            ),
            (
                full.replace("force_residual_n = -0.002", "force_residual_n = -inf"),
                "cal.toml: placements[0].force_residual_n = -inf: expected a force within +-1000 N",
            ),
        ];
        for (text, expected) in cases {
            let e = CalibrationFile::parse("cal.toml", &text)
                .unwrap_err()
                .to_string();
            assert!(e.starts_with(expected), "{e}");
        }
    }

    #[test]
    fn only_a_regular_file_is_loaded_and_a_fifo_does_not_block() {
        let dir = std::env::temp_dir().join(format!("daq-calfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("fifo.toml");
        let _ = std::fs::remove_file(&fifo);
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: mkfifo(3) on a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        for (path, expected) in [
            (
                fifo.clone(),
                format!(
                    "{}: cannot read: a FIFO, not a regular file",
                    fifo.display()
                ),
            ),
            (
                "/dev/zero".into(),
                "/dev/zero: cannot read: a character device, not a regular file".to_owned(),
            ),
            (
                dir.clone(),
                format!(
                    "{}: cannot read: a directory, not a regular file",
                    dir.display()
                ),
            ),
        ] {
            assert_eq!(
                CalibrationFile::load(&path).unwrap_err().to_string(),
                expected
            );
        }
        let big = dir.join("big.toml");
        let mut text = GOOD.to_owned();
        text.push_str(&"#".repeat(CALIBRATION_FILE_MAX_BYTES as usize));
        std::fs::write(&big, &text).unwrap();
        let e = CalibrationFile::load(&big).unwrap_err().to_string();
        assert!(
            e.contains("cannot read: ") && e.contains("more than the 1048576"),
            "{e}"
        );
        std::fs::write(&big, GOOD).unwrap();
        let (file, hash) = CalibrationFile::load(&big).unwrap();
        assert_eq!(
            (file.to_cells().gain[0], hash),
            (2.06e-4, calibration_hash(GOOD))
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
