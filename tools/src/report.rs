//! The summary of an experiment run: `summary.json` (figures by scenario)
//! and `summary.md` (simulation beside the paper, and why they differ).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use daq::experiment::{Check, Experiment, Summary};
use serde::Serialize;

/// One scenario's figures and checks, as `summary.json` holds them.
#[derive(Debug, Clone, Serialize)]
pub struct ScenarioReport {
    /// The figures (the paper's under `paper`).
    #[serde(flatten)]
    pub summary: Summary,
    /// The acceptance checks and their outcome.
    pub checks: Vec<Check>,
}

/// `summary.json`: scenario name to its report.
pub fn to_json(reports: &BTreeMap<String, ScenarioReport>) -> String {
    serde_json::to_string_pretty(reports).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

fn mm(m: f64) -> String {
    format!("{:.2}", m * 1e3)
}

/// `summary.md`: one table per scenario, simulation beside paper, the
/// checks, and the explanation of the differences.
pub fn to_markdown(runs: &[(Experiment, ScenarioReport)]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# E1-E3 on the simulated rig, beside the paper\n");
    let _ = writeln!(
        md,
        "Lockstep at 1 kHz on the mock rig (the paper's Table 1 as truth, stiction, 4000-count encoder, \
         noisy 16-bit load cells). Angles in degrees, ZMPs in millimetres (the support polygon is +-{} mm). \
         `ss` is the mean of the last second; `max` the largest magnitude. Produced by `daq-experiment`.\n",
        mm(runs.first().map_or(0.0185, |r| r.1.summary.support_half_m))
    );
    for (e, r) in runs {
        let s = &r.summary;
        let paper = |k: &str, scale: f64| {
            s.paper
                .get(k)
                .map_or_else(|| "-".to_owned(), |v| format!("{:.2}", v * scale))
        };
        let _ = writeln!(md, "## {}: {}\n", e.name.to_uppercase(), e.title);
        let _ = writeln!(md, "| figure | simulation | paper |\n|---|---:|---:|");
        let rows = [
            (
                "abs(q) max, deg",
                format!("{:.2}", s.q_max_deg),
                paper("q_max_deg", 1.0),
            ),
            (
                "q ss, deg",
                format!("{:.2}", s.q_ss_deg),
                paper("q_ss_deg", 1.0),
            ),
            (
                "abs(p_xc) max, mm",
                mm(s.pxc_max_m),
                paper("pxc_max_m", 1e3),
            ),
            (
                "abs(p_xm) max, mm",
                mm(s.pxm_max_m),
                paper("pxm_max_m", 1e3),
            ),
            ("p_xc ss, mm", mm(s.pxc_ss_m), paper("pxc_ss_m", 1e3)),
            ("p_xm ss, mm", mm(s.pxm_ss_m), paper("pxm_ss_m", 1e3)),
            (
                "p_xm noise (std, last s), mm",
                mm(s.pxm_noise_m),
                "0.5 (approx.)".to_owned(),
            ),
            (
                "abs(true ZMP) max, mm",
                mm(s.zmp_true_max_m),
                "-".to_owned(),
            ),
            ("abs(v) max, V", format!("{:.2}", s.v_max), "-".to_owned()),
        ];
        for (name, sim, pap) in rows {
            let _ = writeln!(md, "| {name} | {sim} | {pap} |");
        }
        let _ = writeln!(md);
        for c in &r.checks {
            let _ = writeln!(md, "- [{}] {}", if c.pass { "x" } else { " " }, c.what);
        }
        let _ = writeln!(md, "\n{}\n", explanation(e.name, s));
    }
    md.push_str(COMMON_NOTES);
    md
}

fn explanation(name: &str, s: &Summary) -> String {
    match name {
        "e1" => format!(
            "The steady lean is set by the scenario, not fitted: the load is the leaning pendulum's push \
             `m g tan(10 deg)` at a contact height chosen so that the PD loop, overshooting once, sticks \
             (Coulomb friction) at 3.5 deg (docs/scenarios.md). The paper's ZMP figures contradict each other \
             (its steady |p_xc| of 6 mm exceeds its maximum of 3 mm), so they are compared in shape only. At \
             rest Eq. 9 reduces to the centre of mass's ground projection, -m2 l sin(q)/(m1+m2) = {} mm here, \
             whatever the load, while the feet also carry the motor's holding torque and the push's \
             horizontal reaction: p_xm settles at {} mm. p_xc and p_xm differ in steady state, as in the paper, \
             and for a physical reason the paper's text names: p_xc uses estimated quantities.",
            mm(s.pxc_ss_m),
            mm(s.pxm_ss_m)
        ),
        "e2" => format!(
            "With compensation the observer's slow pole (-1.02 rad/s) integrates the load away: the body \
             returns upright (lean {:.2} deg) and the peak is lower than in E1. The two ZMPs now differ more, \
             as the paper notes: upright and at rest, tau2 = tau_m + tau_fp_hat = 0 and p_xc = {} mm, but the \
             feet still carry the motor's torque holding the load, so p_xm = {} mm.",
            s.q_ss_deg,
            mm(s.pxc_ss_m),
            mm(s.pxm_ss_m)
        ),
        "e3" => format!(
            "The strike is a 50 ms half-sine push whose peak is set so that the peak angle is the paper's \
             9.5 deg (docs/scenarios.md). The paper's p_xm peaked near the support edge; here it peaks at {} mm \
             of {} mm: a push high on the body is taken mostly by the body's inertia, and only its horizontal \
             reaction times (a + b) and the motor's reaction reach the feet. The paper's sharper impact and its \
             mount and cell errors are not modelled.",
            mm(s.pxm_max_m),
            mm(s.support_half_m)
        ),
        _ => String::new(),
    }
}

const COMMON_NOTES: &str = "## Where the simulation differs from the rig in general\n\n\
- The disturbances are torques at a contact height; the disturbing pendulum's own dynamics and the impact are not modelled.\n\
- The mock's load cells have true gains 0.6-1.2 % off nominal and small offsets; the run uses the nominal (datasheet) \
calibration, so p_xm carries a bias of a few tenths of a millimetre until the cells are calibrated.\n\
- The measured-ZMP noise (about 0.5 mm) is set through the cells' noise to match what the paper reports.\n\
- Friction is Karnopp stick-slip with the paper's fc and fv; the real motor's cogging is not modelled.\n";
