//! A calibration plan: the steps `daq-calib --plan FILE` runs without
//! prompts.
//!
//! ```toml
//! samples = 500          # readings averaged per step
//! mock = true            # drive the simulated rig (lift it, place masses by command)
//! verify = true          # step 4: the rig back on the plate, weight and mount point
//! weight_tolerance_pct = 1 # step 4: a rig weight further off fails the calibration
//! max_noise_counts = 400 # a cell noisier than this (tare or placement) is refused
//! adc_bits = 16          # a reading at or within 5 % of the ADC's rails is saturated
//!
//! [[placement]]
//! mass_g = 200           # or mass_kg = 0.2
//! x_mm = 30              # or x_m = 0.03
//! y_mm = 30              # or y_m = 0.03
//! ```

use std::path::Path;

use serde::Deserialize;

/// One placement of the plan. Each value is written with its unit in its
/// name: `mass_g` or `mass_kg`, `x_mm` or `x_m`, `y_mm` or `y_m` (kg and
/// m are what `daqctl place-mass` and the calibration file use).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "PlacementKeys")]
pub struct PlannedPlacement {
    /// Mass, g.
    pub mass_g: f64,
    /// Position on the plate, mm.
    pub x_mm: f64,
    /// Position on the plate, mm.
    pub y_mm: f64,
}

/// A placement as written: each value in one of two units.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlacementKeys {
    mass_g: Option<f64>,
    mass_kg: Option<f64>,
    x_mm: Option<f64>,
    x_m: Option<f64>,
    y_mm: Option<f64>,
    y_m: Option<f64>,
}

/// The one value of a pair of keys in two units, in the first's unit
/// (`scale` converts the second's).
fn one_of(
    (first, a): (&str, Option<f64>),
    (second, b): (&str, Option<f64>),
    scale: f64,
) -> Result<f64, String> {
    match (a, b) {
        (Some(v), None) => Ok(v),
        (None, Some(v)) => Ok(v * scale),
        (None, None) => Err(format!("missing `{first}` (or `{second}`)")),
        (Some(_), Some(_)) => Err(format!(
            "both `{first}` and `{second}`: give the value once, in one unit"
        )),
    }
}

impl TryFrom<PlacementKeys> for PlannedPlacement {
    type Error = String;

    fn try_from(k: PlacementKeys) -> Result<Self, String> {
        Ok(Self {
            mass_g: one_of(("mass_g", k.mass_g), ("mass_kg", k.mass_kg), 1e3)?,
            x_mm: one_of(("x_mm", k.x_mm), ("x_m", k.x_m), 1e3)?,
            y_mm: one_of(("y_mm", k.y_mm), ("y_m", k.y_m), 1e3)?,
        })
    }
}

/// The plan.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Readings averaged per step.
    #[serde(default = "default_samples")]
    pub samples: usize,
    /// Drive the simulated rig by command.
    #[serde(default)]
    pub mock: bool,
    /// Check with the rig on the plate and store its mount point.
    #[serde(default = "yes")]
    pub verify: bool,
    /// The verification's weight check: the rig's weight with the new gains
    /// further than this from (m1+m2) g, %, fails the calibration.
    #[serde(default = "default_weight_tolerance")]
    pub weight_tolerance_pct: f64,
    /// A cell noisier than this (standard deviation, counts) in the tare or
    /// a placement is refused.
    #[serde(default = "default_noise")]
    pub max_noise_counts: f64,
    /// The ADC's resolution: a reading at or within 5 % of full scale from
    /// its rails is saturated.
    #[serde(default = "default_bits")]
    pub adc_bits: u32,
    /// The placements, in order.
    #[serde(rename = "placement")]
    pub placements: Vec<PlannedPlacement>,
}

fn default_samples() -> usize {
    500
}
fn yes() -> bool {
    true
}
fn default_weight_tolerance() -> f64 {
    1.0
}
fn default_noise() -> f64 {
    400.0
}
fn default_bits() -> u32 {
    16
}

/// Why a plan was refused: names the file and the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {problem}")]
pub struct PlanError {
    /// The plan file.
    pub path: String,
    /// What is wrong.
    pub problem: String,
}

impl Plan {
    /// The default placements of the interactive mode: near each cell, the
    /// centre and off-centre, 200 g and 500 g.
    pub fn default_placements() -> Vec<PlannedPlacement> {
        let p = |mass_g, x_mm, y_mm| PlannedPlacement { mass_g, x_mm, y_mm };
        vec![
            p(200.0, 30.0, 30.0),
            p(200.0, -30.0, 30.0),
            p(200.0, -30.0, -30.0),
            p(200.0, 30.0, -30.0),
            p(500.0, 0.0, 0.0),
            p(200.0, 15.0, 0.0),
        ]
    }

    /// Parses and checks a plan; `path` names it in errors.
    pub fn parse(path: &str, text: &str) -> Result<Self, PlanError> {
        let fail = |problem: String| PlanError {
            path: path.to_owned(),
            problem,
        };
        let plan: Plan = toml::from_str(text)
            .map_err(|e| fail(daq::toml_file::describe_toml_error(text, &e)))?;
        if !(1..=1_000_000).contains(&plan.samples) {
            return Err(fail(format!(
                "samples = {}: expected 1 to 1000000",
                plan.samples
            )));
        }
        if !(plan.max_noise_counts.is_finite() && plan.max_noise_counts > 0.0) {
            return Err(fail("max_noise_counts: expected a number > 0".into()));
        }
        if !(plan.weight_tolerance_pct.is_finite()
            && plan.weight_tolerance_pct > 0.0
            && plan.weight_tolerance_pct <= 50.0)
        {
            return Err(fail(format!(
                "weight_tolerance_pct = {}: expected more than 0 and at most 50 (%)",
                plan.weight_tolerance_pct
            )));
        }
        if !(8..=31).contains(&plan.adc_bits) {
            return Err(fail(format!(
                "adc_bits = {}: expected 8 to 31",
                plan.adc_bits
            )));
        }
        for (i, p) in plan.placements.iter().enumerate() {
            if !(p.mass_g.is_finite() && p.mass_g > 0.0) {
                return Err(fail(format!(
                    "placement {}: mass_g = {}: expected a mass > 0 g",
                    i + 1,
                    p.mass_g
                )));
            }
            if !(p.x_mm.is_finite() && p.y_mm.is_finite()) {
                return Err(fail(format!(
                    "placement {}: x_mm and y_mm must be finite",
                    i + 1
                )));
            }
        }
        Ok(plan)
    }

    /// Reads and checks a plan file.
    pub fn load(path: &Path) -> Result<Self, PlanError> {
        let shown = path.display().to_string();
        // A plan is a short text: regular files only, 1 MiB at most (a
        // FIFO or /dev/zero is refused at once).
        let text = drivers::textfile::read(path, 1 << 20).map_err(|e| PlanError {
            path: shown.clone(),
            problem: format!("cannot read: {e}"),
        })?;
        Self::parse(&shown, &text)
    }
}

/// Whether the calibration can be written to `path` (`-o`), checked
/// before anything is touched or measured: a folder that exists, no file
/// there yet, and this user may create it there (a file is created and
/// removed again to find out). The refusal names the path and what was
/// expected.
pub fn check_output(path: &Path) -> Result<(), String> {
    let shown = path.display();
    if path.as_os_str().is_empty() {
        return Err("-o: empty: expected the path of the calibration file to write".into());
    }
    if let Ok(meta) = std::fs::symlink_metadata(path) {
        let what = if meta.is_dir() { "a folder" } else { "a file" };
        return Err(format!(
            "-o {shown}: {what} of that name exists: expected a new file (remove it or name another)"
        ));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    match std::fs::metadata(parent) {
        Ok(meta) if meta.is_dir() => {}
        Ok(_) => {
            return Err(format!(
                "-o {shown}: {} is not a folder: expected the file in an existing folder",
                parent.display()
            ));
        }
        Err(e) => {
            return Err(format!(
                "-o {shown}: the folder {} cannot be used ({e}): expected the file in an existing folder",
                parent.display()
            ));
        }
    }
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(file) => {
            drop(file);
            std::fs::remove_file(path).map_err(|e| {
                format!("-o {shown}: created to test it, cannot be removed again: {e}")
            })
        }
        Err(e) => Err(format!(
            "-o {shown}: cannot be created ({e}): expected a file this user may write in {}",
            parent.display()
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_that_cannot_be_written_is_refused_naming_it() {
        let dir = std::env::temp_dir().join(format!("calib-plan-out-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let new = dir.join("cal.toml");
        check_output(&new).unwrap();
        assert!(!new.exists(), "the test file is removed again");
        std::fs::write(&new, "x").unwrap();
        let e = check_output(&new).unwrap_err();
        assert_eq!(
            e,
            format!(
                "-o {}: a file of that name exists: expected a new file (remove it or name another)",
                new.display()
            )
        );
        let e = check_output(&dir).unwrap_err();
        assert!(e.contains("a folder of that name exists"), "{e}");
        let e = check_output(&dir.join("missing/cal.toml")).unwrap_err();
        assert!(
            e.starts_with(&format!(
                "-o {}: the folder {} cannot be used (",
                dir.join("missing/cal.toml").display(),
                dir.join("missing").display()
            )),
            "{e}"
        );
        assert!(
            e.ends_with("expected the file in an existing folder"),
            "{e}"
        );
        let e = check_output(&new.join("cal.toml")).unwrap_err();
        assert!(
            e.contains(" is not a folder: expected the file in an existing folder"),
            "{e}"
        );
        assert!(check_output(Path::new("")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn bad_plans_name_the_file_and_the_key() {
        let good = "samples = 100\n[[placement]]\nmass_g = 200\nx_mm = 30\ny_mm = 0\n";
        assert_eq!(Plan::parse("p.toml", good).unwrap().placements.len(), 1);
        let e = Plan::parse("p.toml", &good.replace("mass_g = 200", "mass_g = 0"))
            .unwrap_err()
            .to_string();
        assert_eq!(e, "p.toml: placement 1: mass_g = 0: expected a mass > 0 g");
        let e = Plan::parse(
            "p.toml",
            &good.replace("samples = 100", "samples = 100\nspeed = 2"),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("p.toml: line 2, column 1: unknown field `speed`"),
            "{e}"
        );
        let e = Plan::parse("p.toml", &good.replace("x_mm", "z_mm"))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("p.toml: line 4, column 1: unknown field `z_mm`"),
            "{e}"
        );
        assert!(e.ends_with("(in [[placement]])"), "{e}");
    }

    #[test]
    fn placements_take_the_units_daqctl_and_the_file_use_too() {
        let plan = Plan::parse(
            "p.toml",
            "[[placement]]\nmass_kg = 0.2\nx_m = 0.03\ny_mm = -30\n",
        )
        .unwrap();
        let p = plan.placements[0];
        assert!((p.mass_g - 200.0).abs() < 1e-9 && (p.x_mm - 30.0).abs() < 1e-9);
        assert_eq!(p.y_mm, -30.0);
        let e = Plan::parse(
            "p.toml",
            "[[placement]]\nmass_kg = 0.2\nmass_g = 200\nx_m = 0.03\ny_m = 0\n",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("both `mass_g` and `mass_kg`: give the value once, in one unit"),
            "{e}"
        );
        let e = Plan::parse("p.toml", "[[placement]]\nmass_g = 200\nx_mm = 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing `y_mm` (or `y_m`)"), "{e}");
    }
}
