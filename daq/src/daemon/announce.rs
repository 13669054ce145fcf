//! What a command on its way into the loop changes in the configuration
//! the daemon announces, once the loop has applied it.

use super::commands;
use crate::config::Config;

/// What a command on its way into the loop changes in the configuration
/// the daemon announces, once the loop has applied it.
pub(super) enum Announce {
    /// A calibration, and its hash.
    Calibration(daq_core::calibration::CellCalibration, u64),
    /// A controller's gains, kp and kv.
    Gains(daq_core::control::ControllerMode, f64, f64),
    /// The controller in force.
    Controller(daq_core::control::ControllerMode),
    /// The disturbance compensation on or off.
    Compensation(bool),
    /// A scenario: the mock's disturbance, with the controller and the
    /// compensation it sets (none: the disturbance off, the rest kept).
    Scenario(Option<crate::experiment::Experiment>),
}

impl Announce {
    /// What `request`, once applied, changes in the announced
    /// configuration (a calibration is announced where it is read).
    pub(super) fn of(request: &commands::Request) -> Option<Self> {
        use commands::Request as R;
        match request {
            R::SetGains { mode, kp, kv } => Some(Self::Gains(*mode, *kp, *kv)),
            R::SetController(mode) => Some(Self::Controller(*mode)),
            R::SetCompensation(on) => Some(Self::Compensation(*on)),
            R::StartScenario(experiment) => Some(Self::Scenario(experiment.clone())),
            _ => None,
        }
    }

    /// Writes the change into `config`; the calibration and its hash go to
    /// `hash`.
    pub(super) fn apply(self, config: &mut Config, hash: &mut u64) {
        use daq_core::control::ControllerMode;
        let c = &mut config.control;
        match self {
            Self::Calibration(cells, h) => {
                config.calibration = cells;
                *hash = h;
            }
            Self::Gains(ControllerMode::Joint, kp, kv) => (c.joint.kp, c.joint.kv) = (kp, kv),
            Self::Gains(ControllerMode::Operational, kp, kv) => {
                (c.operational.kp, c.operational.kv) = (kp, kv);
            }
            Self::Controller(mode) => c.mode = mode,
            Self::Compensation(on) => c.compensation = on,
            Self::Scenario(None) => {
                config.mock.disturbance = drivers::mock::DisturbanceConfig::None
            }
            Self::Scenario(Some(e)) => {
                c.mode = e.mode;
                c.compensation = e.compensation;
                config.mock.disturbance = e.disturbance;
            }
        }
    }
}
