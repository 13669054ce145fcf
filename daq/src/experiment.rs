//! The paper's three experiments (E1-E3) on the mock rig, and the figures
//! that compare a run with what the paper reports.
//!
//! | name | controller | disturbance | compensation |
//! |---|---|---|---|
//! | e1 | joint (20)-(14) | constant load | off |
//! | e2 | joint (20)-(14) | constant load | on |
//! | e3 | operational (23)-(14) | impulse | on |

use std::collections::BTreeMap;

use drivers::DriverError;
use drivers::mock::DisturbanceConfig;
use serde::Serialize;

use crate::config::Config;
use crate::lockstep::{Lockstep, LockstepTick};
use daq_core::ConfigError;
use daq_core::control::ControllerMode;

/// Length of the window the steady-state figures average over, s.
pub const STEADY_WINDOW_S: f64 = 1.0;

/// One of the paper's experiments.
#[derive(Debug, Clone, PartialEq)]
pub struct Experiment {
    /// Short name: `e1`, `e2`, `e3`.
    pub name: &'static str,
    /// One line saying what it is.
    pub title: &'static str,
    /// Controller.
    pub mode: ControllerMode,
    /// Disturbance compensation.
    pub compensation: bool,
    /// The disturbance preset.
    pub disturbance: DisturbanceConfig,
    /// How long it runs, s.
    pub duration_s: f64,
    /// The paper's figures, by summary key.
    pub paper: &'static [(&'static str, f64)],
}

/// The three experiments, in order.
pub fn experiments() -> [Experiment; 3] {
    [
        Experiment {
            name: "e1",
            title: "joint controller, constant load, no compensation",
            mode: ControllerMode::Joint,
            compensation: false,
            disturbance: DisturbanceConfig::E1,
            duration_s: 15.0,
            paper: &[
                ("q_ss_deg", 3.5),
                ("pxc_max_m", 0.003),
                ("pxm_max_m", 0.0015),
                ("pxc_ss_m", 0.006),
                ("pxm_ss_m", 0.004),
            ],
        },
        Experiment {
            name: "e2",
            title: "joint controller, constant load, compensation on",
            mode: ControllerMode::Joint,
            compensation: true,
            disturbance: DisturbanceConfig::E2,
            duration_s: 15.0,
            paper: &[("q_ss_deg", 0.0)],
        },
        Experiment {
            name: "e3",
            title: "operational controller, impulse, compensation on",
            mode: ControllerMode::Operational,
            compensation: true,
            disturbance: DisturbanceConfig::E3,
            duration_s: 15.0,
            paper: &[("q_max_deg", 9.5), ("q_ss_deg", 0.0)],
        },
    ]
}

/// The experiment called `name`, if there is one.
pub fn find(name: &str) -> Option<Experiment> {
    experiments().into_iter().find(|e| e.name == name)
}

/// `base` set up for a named scenario: `none` (no disturbance), or one of
/// the paper's experiments (its disturbance, controller and compensation).
pub fn scenario(base: &Config, name: &str) -> Result<Config, String> {
    if name == "none" {
        let mut config = base.clone();
        config.mock.disturbance = drivers::mock::DisturbanceConfig::None;
        return Ok(config);
    }
    find(name)
        .map(|e| e.configure(base))
        .ok_or_else(|| format!("unknown scenario `{name}`: expected none, e1, e2 or e3"))
}

/// The figures of one run, in degrees, metres and volts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Largest |q| (encoder), degrees.
    pub q_max_deg: f64,
    /// Mean q over the last second, degrees.
    pub q_ss_deg: f64,
    /// Largest |p_xc|, m.
    pub pxc_max_m: f64,
    /// Largest |p_xm|, m.
    pub pxm_max_m: f64,
    /// Mean p_xc over the last second, m.
    pub pxc_ss_m: f64,
    /// Mean p_xm over the last second, m.
    pub pxm_ss_m: f64,
    /// Largest |v|, V.
    pub v_max: f64,
    /// Largest |true ZMP| (mock ground truth), m.
    pub zmp_true_max_m: f64,
    /// Standard deviation of p_xm about its mean over the last second, m.
    pub pxm_noise_m: f64,
    /// Half the base length, m: the support polygon is +-this.
    pub support_half_m: f64,
    /// Whether p_xc and p_xm stayed inside the support polygon throughout.
    pub zmp_inside_support: bool,
    /// Ticks run.
    pub ticks: u64,
    /// The paper's figure for each key it reports.
    pub paper: BTreeMap<String, f64>,
}

/// Accumulates a [`Summary`] tick by tick.
#[derive(Debug, Clone)]
pub struct SummaryBuilder {
    steady_from: f64,
    half_base: f64,
    q_max: f64,
    pxc_max: f64,
    pxm_max: f64,
    v_max: f64,
    true_max: f64,
    inside: bool,
    ticks: u64,
    steady_n: u64,
    q_sum: f64,
    pxc_sum: f64,
    pxm_sum: f64,
    pxm_sq: f64,
}

impl SummaryBuilder {
    /// A builder for a run of `duration` seconds with support half-width
    /// `half_base` metres.
    pub fn new(duration: f64, half_base: f64) -> Self {
        Self {
            steady_from: duration - STEADY_WINDOW_S,
            half_base,
            q_max: 0.0,
            pxc_max: 0.0,
            pxm_max: 0.0,
            v_max: 0.0,
            true_max: 0.0,
            inside: true,
            ticks: 0,
            steady_n: 0,
            q_sum: 0.0,
            pxc_sum: 0.0,
            pxm_sum: 0.0,
            pxm_sq: 0.0,
        }
    }

    /// Takes one tick.
    pub fn add(&mut self, t: &LockstepTick) {
        let out = &t.out;
        let pxc = out.zmp_computed.x;
        let pxm = out.zmp_measured.x;
        self.ticks += 1;
        self.q_max = self.q_max.max(out.q.abs());
        self.pxc_max = self.pxc_max.max(pxc.abs());
        self.pxm_max = self.pxm_max.max(pxm.abs());
        self.v_max = self.v_max.max(out.voltage.volts.abs());
        self.true_max = self.true_max.max(t.truth.forces.zmp_x.abs());
        self.inside &= pxc.abs() < self.half_base && pxm.abs() < self.half_base;
        if t.time >= self.steady_from {
            self.steady_n += 1;
            self.q_sum += out.q;
            self.pxc_sum += pxc;
            self.pxm_sum += pxm;
            self.pxm_sq += pxm * pxm;
        }
    }

    /// The figures, with the paper's beside them.
    pub fn finish(&self, paper: &[(&str, f64)]) -> Summary {
        let n = self.steady_n.max(1) as f64;
        let pxm_mean = self.pxm_sum / n;
        Summary {
            q_max_deg: self.q_max.to_degrees(),
            q_ss_deg: (self.q_sum / n).to_degrees(),
            pxc_max_m: self.pxc_max,
            pxm_max_m: self.pxm_max,
            pxc_ss_m: self.pxc_sum / n,
            pxm_ss_m: pxm_mean,
            v_max: self.v_max,
            zmp_true_max_m: self.true_max,
            pxm_noise_m: (self.pxm_sq / n - pxm_mean * pxm_mean).max(0.0).sqrt(),
            support_half_m: self.half_base,
            zmp_inside_support: self.inside,
            ticks: self.ticks,
            paper: paper.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect(),
        }
    }
}

/// Why an experiment could not run.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The configuration was refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The `[mock]` section could not build the simulated rig.
    #[error(transparent)]
    Mock(#[from] drivers::mock::MockConfigError),
    /// The mock rig failed (it does not, unless a fault scenario says so).
    #[error(transparent)]
    Driver(#[from] DriverError),
}

impl From<crate::lockstep::LockstepError> for ExperimentError {
    fn from(e: crate::lockstep::LockstepError) -> Self {
        match e {
            crate::lockstep::LockstepError::Config(e) => Self::Config(e),
            crate::lockstep::LockstepError::Mock(e) => Self::Mock(e),
        }
    }
}

impl Experiment {
    /// `base` with this experiment's controller, compensation and
    /// disturbance.
    pub fn configure(&self, base: &Config) -> Config {
        let mut config = base.clone();
        config.control.mode = self.mode;
        config.control.compensation = self.compensation;
        config.mock.disturbance = self.disturbance.clone();
        config
    }

    /// Runs the experiment in lockstep on `base`, handing every tick to
    /// `on_tick`, and returns its figures.
    pub fn run(
        &self,
        base: &Config,
        mut on_tick: impl FnMut(&LockstepTick),
    ) -> Result<Summary, ExperimentError> {
        let config = self.configure(base);
        let mut sim = Lockstep::new(&config)?;
        let mut summary = SummaryBuilder::new(self.duration_s, config.model.half_base());
        sim.run(self.duration_s, |t| {
            summary.add(t);
            on_tick(t);
        })?;
        Ok(summary.finish(self.paper))
    }
}

/// One acceptance check of a run against the paper.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    /// What is checked, with its bound.
    pub what: String,
    /// Whether the run passes it.
    pub pass: bool,
}

impl Experiment {
    /// What "reproduces the paper" means for this experiment: the paper's
    /// reported angle within its tolerance, and both ZMPs inside the support
    /// polygon throughout.
    pub fn checks(&self, s: &Summary) -> Vec<Check> {
        let check = |what: &str, pass: bool| Check {
            what: what.to_owned(),
            pass,
        };
        let mut checks = match self.name {
            "e1" => vec![check(
                "steady lean 3.5 +- 0.5 deg",
                (s.q_ss_deg.abs() - 3.5).abs() <= 0.5,
            )],
            "e2" => vec![check("steady lean under 0.2 deg", s.q_ss_deg.abs() < 0.2)],
            "e3" => vec![
                check("peak 9.5 +- 1.5 deg", (s.q_max_deg - 9.5).abs() <= 1.5),
                check("steady lean under 0.2 deg", s.q_ss_deg.abs() < 0.2),
            ],
            _ => Vec::new(),
        };
        checks.push(check(
            "p_xc and p_xm inside +-c/2 throughout",
            s.zmp_inside_support,
        ));
        checks
    }
}
