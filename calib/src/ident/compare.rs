//! Does the identified model matter? On a mock whose true parameters are
//! neither Table 1's nor each other's multiples, E1-E3 run with three
//! `[model]`s: Table 1's, the one `daq-ident` identified from an
//! excitation record of that mock, and the truth itself (the best any
//! model can do). `daq-ident --compare` prints the tables.

use std::fmt::Write;
use std::path::Path;

use daq::Config;
use daq::experiment::experiments;
use daq_core::model::NominalModel;
use drivers::mock::PlantParams;

use super::lumped::{Lumped, NAMES};
use super::run::{excitation_config, record_run};
use super::{IdentError, Identification, TorqueScale, identify};

/// The comparison's truth: every parameter of Eq. 12 off Table 1, none by
/// the same factor (m2 +15 %, Izz +25 %, l +10 %, Ra +18 %, ka -15 %,
/// kb +22 %, fc +28 %, fv +30 %, m1 -12 %).
pub fn off_nominal_plant() -> PlantParams {
    let t = PlantParams::default();
    PlantParams {
        m1: t.m1 * 0.88,
        m2: t.m2 * 1.15,
        izz: t.izz * 1.25,
        l: t.l * 1.10,
        ra: t.ra * 1.18,
        ka: t.ka * 0.85,
        kb: t.kb * 1.22,
        fc: t.fc * 1.28,
        fv: t.fv * 1.30,
        ..t
    }
}

/// The `[model]` that is the mock's truth (viscous friction in `kb`, as
/// the identified one holds it).
pub fn true_model(p: &PlantParams) -> NominalModel {
    NominalModel {
        m1: p.m1,
        m2: p.m2,
        izz: p.izz,
        g: p.g,
        l: p.l,
        a: p.a,
        b: p.b,
        ra: p.ra,
        ka: p.ka,
        kb: p.kb + p.fv * p.ra / p.ka,
        ..NominalModel::default()
    }
}

/// What the comparison holds: the back EMF's damping, which a 20 s
/// excitation of this motor does not determine (docs/identification.md).
pub const DAMPING_KEPT: super::fit::Kept = [false, false, false, true];

/// One run's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    /// Largest |q|, deg.
    pub q_max_deg: f64,
    /// Mean q over the last second, deg.
    pub q_ss_deg: f64,
    /// RMS of the observer's estimate less the true `tau_fp`, N m.
    pub tau_rms: f64,
    /// Mean |p_xc - p_xm| where p_xm is valid, m.
    pub zmp_gap_mean: f64,
    /// Largest |p_xc - p_xm|, m.
    pub zmp_gap_max: f64,
    /// Largest |p_xc|, m.
    pub pxc_max: f64,
    /// Largest |p_xm|, m.
    pub pxm_max: f64,
}

/// Runs `name` (e1, e2, e3) on `truth` with `model`.
pub fn run_experiment(
    name: &str,
    truth: &PlantParams,
    model: &NominalModel,
) -> Result<Row, String> {
    let experiment = experiments()
        .into_iter()
        .find(|e| e.name == name)
        .ok_or_else(|| format!("no experiment {name}"))?;
    let mut base = Config::default();
    base.mock.plant = *truth;
    base.model = *model;
    let (mut sq, mut n, mut gap_sum, mut gap_n, mut gap_max) = (0.0, 0usize, 0.0, 0usize, 0.0f64);
    let summary = experiment
        .run(&base, |t| {
            let e = t.out.tau_hat - t.truth.tau_fp;
            sq += e * e;
            n += 1;
            if t.out.zmp_measured.valid {
                let gap = (t.out.zmp_computed.x - t.out.zmp_measured.x).abs();
                gap_sum += gap;
                gap_n += 1;
                gap_max = gap_max.max(gap);
            }
        })
        .map_err(|e| e.to_string())?;
    Ok(Row {
        q_max_deg: summary.q_max_deg,
        q_ss_deg: summary.q_ss_deg,
        tau_rms: (sq / n.max(1) as f64).sqrt(),
        zmp_gap_mean: gap_sum / gap_n.max(1) as f64,
        zmp_gap_max: gap_max,
        pxc_max: summary.pxc_max_m,
        pxm_max: summary.pxm_max_m,
    })
}

/// Records an excitation run of the off-nominal mock in `dir` and
/// identifies it.
pub fn identify_off_nominal(dir: &Path, scale: TorqueScale) -> Result<Identification, String> {
    let path = dir.join(format!("daq-ident-compare-{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let prefix = format!("daq-ident-compare-{}/", std::process::id());
    record_run(excitation_config(off_nominal_plant(), 1, &prefix), &path)?;
    let id = identify(&path, DAMPING_KEPT, scale).map_err(|e: IdentError| e.to_string());
    let _ = std::fs::remove_file(&path);
    id
}

/// The comparison's tables, in markdown.
pub fn compare(dir: &Path) -> Result<String, String> {
    let truth = off_nominal_plant();
    let id = identify_off_nominal(dir, TorqueScale::Cells)?;
    let by_m2_l = super::fragment::identified_model(&id.data.config.model, &id.fit, None)
        .map_err(|e| e.to_string())?
        .model;
    let table1 = NominalModel::default();
    let mut out = String::new();
    let t1 = Lumped::of_model(&table1, PlantParams::default().fc, 0.0);
    let tl = Lumped::of_plant(&truth);
    let _ = writeln!(
        out,
        "Identified from one 20 s excitation record (3 V PRBS, 20 ms bits) of the mock with the truth of `off_nominal_plant()`:\n\n\
         | combination | Table 1 | identified | standard uncertainty: data / with the kept damping's 30 % | truth | error | error / sigma (with kept) |\n\
         |---|---:|---:|---:|---:|---:|---:|"
    );
    for (i, (name, unit)) in NAMES.iter().enumerate() {
        let (a, b, c) = (
            t1.to_array()[i],
            id.fit.lumped.to_array()[i],
            tl.to_array()[i],
        );
        let (s, total) = (id.fit.sigma[i], id.fit.sigma_with_kept[i]);
        let (sigma, z) = if id.fit.kept[i] {
            (
                format!("kept (Table 1's), {total:.1e} assumed"),
                format!("{:+.1}", (b - c) / total),
            )
        } else {
            (
                format!("{s:.2e} / {total:.2e}"),
                format!("{:+.1}", (b - c) / total),
            )
        };
        let _ = writeln!(
            out,
            "| {name} ({unit}) | {a:.4} | {b:.4} | {sigma} | {c:.4} | {:+.2} % | {z} |",
            100.0 * (b - c) / c
        );
    }
    let _ = writeln!(
        out,
        "\nThe `[model]` written (torque scale from the load cells, calibrated as configured; l, height, a, b, c, g, Ra kept):\n\n\
         | key | Table 1 | identified | standard uncertainty | truth | error |\n\
         |---|---:|---:|---:|---:|---:|"
    );
    let true_values = true_model(&truth);
    for d in &id.identified.derived {
        let (t1, tv) = match d.key {
            "ka" => (table1.ka, true_values.ka),
            "izz" => (table1.izz, true_values.izz),
            "kb" => (table1.kb, true_values.kb),
            "fc" => (PlantParams::default().fc, truth.fc),
            "m2" => (table1.m2, true_values.m2),
            _ => (table1.m1, true_values.m1),
        };
        let _ = writeln!(
            out,
            "| {} ({}) | {t1:.4e} | {:.4e} | {:.1e} | {tv:.4e} | {:+.2} % |",
            d.key,
            d.unit,
            d.value,
            d.sigma,
            100.0 * (d.value - tv) / tv
        );
    }
    // The products the record determines, beside the keys (which carry the
    // kept l and Ra's own errors).
    let m = &id.identified.model;
    for (name, unit, t1, got, tv) in [
        (
            "ka/Ra",
            "N m/V",
            table1.ka / table1.ra,
            m.ka / m.ra,
            truth.ka / truth.ra,
        ),
        (
            "m2 l",
            "kg m",
            table1.m2 * table1.l,
            m.m2 * m.l,
            truth.m2 * truth.l,
        ),
        (
            "I = izz + m2 l^2",
            "kg m^2",
            table1.inertia(),
            m.inertia(),
            truth.inertia(),
        ),
    ] {
        let _ = writeln!(
            out,
            "| {name} ({unit}) | {t1:.4e} | {got:.4e} | | {tv:.4e} | {:+.2} % |",
            100.0 * (got - tv) / tv
        );
    }
    experiments_table(
        &mut out,
        &truth,
        [
            ("Table 1", table1),
            ("identified, scale from the cells", id.identified.model),
            ("identified, scale from Table 1's m2 l", by_m2_l),
            ("truth", true_model(&truth)),
        ],
    )?;
    Ok(out)
}

/// The comparison's third table: E1-E3 on the mock of `truth` with each
/// labelled `[model]`.
fn experiments_table(
    out: &mut String,
    truth: &PlantParams,
    models: [(&str, NominalModel); 4],
) -> Result<(), String> {
    let _ = writeln!(
        out,
        "\nE1-E3 on that mock with each `[model]` (lockstep, `daq-ident --compare`):\n\n\
         | scenario | model | max abs(q) deg | steady q deg | RMS(tau_hat - tau_fp) mN m | mean abs(pxc - pxm) mm | max abs(pxc - pxm) mm | max abs(pxc) mm | max abs(pxm) mm |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|"
    );
    for name in ["e1", "e2", "e3"] {
        for (label, model) in &models {
            let r = run_experiment(name, truth, model)?;
            let _ = writeln!(
                out,
                "| {} | {label} | {:.2} | {:+.2} | {:.3} | {:.2} | {:.2} | {:.2} | {:.2} |",
                name.to_uppercase(),
                r.q_max_deg,
                r.q_ss_deg,
                1e3 * r.tau_rms,
                1e3 * r.zmp_gap_mean,
                1e3 * r.zmp_gap_max,
                1e3 * r.pxc_max,
                1e3 * r.pxm_max
            );
        }
    }
    Ok(())
}
