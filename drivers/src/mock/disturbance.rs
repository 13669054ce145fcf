//! Disturbance scenarios: the torque an outside body applies to the
//! pendulum, as a function of time.
//!
//! Every scenario is a torque about the axis with the body upright, `tau_p`
//! of the paper's Eq. 4; the plant applies it as a horizontal push at its
//! contact height, so the ground reaction feels it (see
//! [`PlantParams::contact_height`](super::PlantParams::contact_height)).
//!
//! The paper's presets (`e1`, `e2`, `e3`) reproduce its disturbing
//! pendulum; `docs/scenarios.md` derives their magnitudes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// When the presets' disturbance starts, s.
pub const PRESET_START_S: f64 = 1.0;

/// Mass at the tip of the paper's disturbing pendulum, kg.
pub const DISTURBING_MASS_KG: f64 = 0.019;

/// The disturbing pendulum's inclination when it leans on the robot (E1, E2).
pub const LEAN_ANGLE_DEG: f64 = 10.0;

/// Horizontal push of the leaning pendulum: a pendulum of tip mass m held at
/// angle theta by a horizontal contact force at its tip needs
/// `F = m g tan(theta)`, whatever its length.
pub fn leaning_push_n() -> f64 {
    DISTURBING_MASS_KG * 9.81 * LEAN_ANGLE_DEG.to_radians().tan()
}

/// The constant load of E1 and E2, N m: the leaning pendulum's push at the
/// default contact height.
pub fn preset_load_torque_nm() -> f64 {
    leaning_push_n() * super::PlantParams::default().contact_height
}

/// Duration of E3's strike, s (a half-sine force pulse).
pub const PRESET_IMPULSE_DURATION_S: f64 = 0.05;

/// Peak torque of E3's strike, N m (angular impulse `2/pi * peak * duration`).
pub const PRESET_IMPULSE_PEAK_NM: f64 = 0.035;

/// A disturbance scenario as written in the config (`[mock.disturbance]`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DisturbanceConfig {
    /// Nothing touches the robot.
    #[default]
    None,
    /// A constant torque from `start_s` until `end_s`.
    Step {
        /// Start, s.
        start_s: f64,
        /// Torque, N m (positive leans the body towards negative x).
        torque_nm: f64,
        /// End, s (`inf`, the default, holds it for ever).
        #[serde(default = "forever")]
        end_s: f64,
    },
    /// A half-sine torque pulse.
    Impulse {
        /// Start, s.
        start_s: f64,
        /// Duration, s.
        duration_s: f64,
        /// Peak torque, N m.
        peak_torque_nm: f64,
    },
    /// A torque profile from a CSV file of `time_s,torque_nm` rows
    /// (increasing times; linear between rows; zero before the first row and
    /// the last value after the last).
    Profile {
        /// The CSV file.
        file: PathBuf,
    },
    /// The paper's E1 load: the disturbing pendulum leans on the robot.
    E1,
    /// The paper's E2 load (the same load as E1; E2 differs in the
    /// controller's compensation).
    E2,
    /// The paper's E3 strike: the disturbing pendulum hits the robot and is
    /// pulled back.
    E3,
}

fn forever() -> f64 {
    f64::INFINITY
}

/// Why a disturbance configuration was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DisturbanceError {
    /// A field is outside its range.
    #[error("mock.disturbance.{key}: expected {expected}")]
    Invalid {
        /// The field.
        key: &'static str,
        /// What was expected.
        expected: &'static str,
    },
    /// The profile file could not be read.
    #[error("{file}: cannot read the torque profile: {reason}")]
    Unreadable {
        /// The file.
        file: PathBuf,
        /// The operating system's reason.
        reason: String,
    },
    /// A line of the profile file is malformed.
    #[error("{file}:{line}: {problem}")]
    BadLine {
        /// The file.
        file: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        problem: String,
    },
}

/// A disturbance ready to evaluate: profiles are loaded, presets resolved.
#[derive(Debug, Clone, PartialEq)]
pub enum Disturbance {
    /// No disturbance.
    None,
    /// Constant torque over `[start, end)`.
    Step {
        /// Start, s.
        start: f64,
        /// End, s.
        end: f64,
        /// Torque, N m.
        torque: f64,
    },
    /// Half-sine pulse.
    Impulse {
        /// Start, s.
        start: f64,
        /// Duration, s.
        duration: f64,
        /// Peak torque, N m.
        peak: f64,
    },
    /// Piecewise-linear profile of (time, torque) points.
    Profile(Vec<(f64, f64)>),
}

impl Disturbance {
    /// Resolves a configuration (reads a profile file, expands presets).
    pub fn from_config(config: &DisturbanceConfig) -> Result<Self, DisturbanceError> {
        let invalid = |key, expected| Err(DisturbanceError::Invalid { key, expected });
        Ok(match config {
            DisturbanceConfig::None => Disturbance::None,
            DisturbanceConfig::Step {
                start_s,
                torque_nm,
                end_s,
            } => {
                if !(start_s.is_finite() && *start_s >= 0.0) {
                    return invalid("start_s", "a finite time >= 0 (s)");
                }
                if end_s.is_nan() || end_s <= start_s {
                    return invalid("end_s", "a time after start_s (s), or inf");
                }
                if !torque_nm.is_finite() {
                    return invalid("torque_nm", "a finite torque (N m)");
                }
                Disturbance::Step {
                    start: *start_s,
                    end: *end_s,
                    torque: *torque_nm,
                }
            }
            DisturbanceConfig::Impulse {
                start_s,
                duration_s,
                peak_torque_nm,
            } => {
                if !(start_s.is_finite() && *start_s >= 0.0) {
                    return invalid("start_s", "a finite time >= 0 (s)");
                }
                if !(duration_s.is_finite() && *duration_s > 0.0) {
                    return invalid("duration_s", "a finite duration > 0 (s)");
                }
                if !peak_torque_nm.is_finite() {
                    return invalid("peak_torque_nm", "a finite torque (N m)");
                }
                Disturbance::Impulse {
                    start: *start_s,
                    duration: *duration_s,
                    peak: *peak_torque_nm,
                }
            }
            DisturbanceConfig::Profile { file } => Disturbance::Profile(read_profile(file)?),
            DisturbanceConfig::E1 | DisturbanceConfig::E2 => Disturbance::Step {
                start: PRESET_START_S,
                end: f64::INFINITY,
                torque: preset_load_torque_nm(),
            },
            DisturbanceConfig::E3 => Disturbance::Impulse {
                start: PRESET_START_S,
                duration: PRESET_IMPULSE_DURATION_S,
                peak: PRESET_IMPULSE_PEAK_NM,
            },
        })
    }

    /// The torque at time `t`, N m.
    pub fn torque_at(&self, t: f64) -> f64 {
        match self {
            Disturbance::None => 0.0,
            Disturbance::Step { start, end, torque } => {
                if t >= *start && t < *end {
                    *torque
                } else {
                    0.0
                }
            }
            Disturbance::Impulse {
                start,
                duration,
                peak,
            } => {
                let s = (t - start) / duration;
                if (0.0..=1.0).contains(&s) {
                    peak * (std::f64::consts::PI * s).sin()
                } else {
                    0.0
                }
            }
            Disturbance::Profile(points) => profile_at(points, t),
        }
    }
}

fn profile_at(points: &[(f64, f64)], t: f64) -> f64 {
    let Some(first) = points.first() else {
        return 0.0;
    };
    if t < first.0 {
        return 0.0;
    }
    let i = points.partition_point(|p| p.0 <= t);
    if i >= points.len() {
        return points[points.len() - 1].1;
    }
    let (t0, y0) = points[i - 1];
    let (t1, y1) = points[i];
    y0 + (y1 - y0) * (t - t0) / (t1 - t0)
}

/// The largest torque profile read, bytes (16 MiB, some 800 000 rows: a
/// quarter of an hour at 1 kHz).
pub const PROFILE_MAX_BYTES: u64 = 16 << 20;

fn read_profile(file: &Path) -> Result<Vec<(f64, f64)>, DisturbanceError> {
    let text = crate::textfile::read(file, PROFILE_MAX_BYTES).map_err(|e| {
        DisturbanceError::Unreadable {
            file: file.to_path_buf(),
            reason: e.to_string(),
        }
    })?;
    parse_profile(file, &text)
}

fn parse_profile(file: &Path, text: &str) -> Result<Vec<(f64, f64)>, DisturbanceError> {
    let bad = |line: usize, problem: String| DisturbanceError::BadLine {
        file: file.to_path_buf(),
        line,
        problem,
    };
    let mut points: Vec<(f64, f64)> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let row = raw.trim();
        if row.is_empty() || row.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = row.split(',').map(str::trim).collect();
        if fields.len() != 2 {
            return Err(bad(
                line,
                format!(
                    "expected 2 fields `time_s,torque_nm`, found {}",
                    fields.len()
                ),
            ));
        }
        let (Ok(t), Ok(tau)) = (fields[0].parse::<f64>(), fields[1].parse::<f64>()) else {
            if points.is_empty() && fields[0].parse::<f64>().is_err() && line == 1 {
                continue; // a header row
            }
            return Err(bad(line, format!("expected two numbers, found `{row}`")));
        };
        if !t.is_finite() || !tau.is_finite() {
            return Err(bad(line, "time and torque must be finite".into()));
        }
        if let Some(last) = points.last()
            && t <= last.0
        {
            return Err(bad(
                line,
                format!("time {t} s is not after the previous row's {} s", last.0),
            ));
        }
        points.push((t, tau));
    }
    if points.is_empty() {
        return Err(bad(0, "no rows: expected `time_s,torque_nm` lines".into()));
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_interpolates_and_holds() {
        let p = parse_profile(Path::new("p.csv"), "time_s,torque_nm\n1,0\n2,0.004\n").unwrap();
        let d = Disturbance::Profile(p);
        assert_eq!(d.torque_at(0.5), 0.0);
        assert!((d.torque_at(1.5) - 0.002).abs() < 1e-15);
        assert!((d.torque_at(9.0) - 0.004).abs() < 1e-15);
    }

    #[test]
    fn profile_errors_name_file_and_line() {
        let e = parse_profile(Path::new("p.csv"), "0,1\n0.5,x\n").unwrap_err();
        assert_eq!(
            e.to_string(),
            "p.csv:2: expected two numbers, found `0.5,x`"
        );
        let e = parse_profile(Path::new("p.csv"), "0,1\n0,2\n").unwrap_err();
        assert!(
            e.to_string().starts_with("p.csv:2: time 0 s is not after"),
            "{e}"
        );
    }

    #[test]
    fn a_profile_is_read_only_from_a_regular_file() {
        let e = read_profile(Path::new("/dev/zero")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: cannot read the torque profile: a character device, not a regular file"
        );
        let fifo = std::env::temp_dir().join(format!("mock-profile-{}.fifo", std::process::id()));
        let _ = std::fs::remove_file(&fifo);
        let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: mkfifo(3) on a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = read_profile(&fifo).unwrap_err();
        assert!(e.to_string().ends_with("a FIFO, not a regular file"), "{e}");
        let _ = std::fs::remove_file(&fifo);
    }

    #[test]
    fn impulse_is_a_half_sine_of_the_given_area() {
        let d = Disturbance::Impulse {
            start: 1.0,
            duration: 0.05,
            peak: 0.02,
        };
        let dt = 1e-5;
        let area: f64 = (0..200_000).map(|k| d.torque_at(k as f64 * dt) * dt).sum();
        let expected = 2.0 / std::f64::consts::PI * 0.02 * 0.05;
        assert!(
            (area - expected).abs() < 1e-3 * expected,
            "{area} vs {expected}"
        );
    }

    #[test]
    fn leaning_pendulum_push_follows_its_statics() {
        // 0.019 kg at 10 degrees: 0.019 * 9.81 * tan(10 deg) = 0.03286 N.
        assert!((leaning_push_n() - 0.032_865).abs() < 1e-5);
    }
}
