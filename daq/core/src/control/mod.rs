//! The paper's pose controllers. Each takes the estimated state and returns
//! the new input `u` of the feedback linearisation (Eq. 14-15), in N m; the
//! disturbance compensation (`- tau_fp_hat`) is added by the caller when it
//! is on, so that a controller is the same law with or without it.

mod bounds;
mod config;
mod joint;
mod operational;

pub use bounds::{GainBounds, GainCeilings};
pub use config::ControlConfig;
pub use joint::{JointController, JointGains};
pub use operational::{OperationalController, OperationalGains};

use serde::{Deserialize, Serialize};

/// Which controller runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerMode {
    /// Joint-space PD, Eq. 20.
    Joint,
    /// Operational-space CoM law, Eq. 23.
    Operational,
}

impl ControllerMode {
    /// The name used in config and on the command line.
    pub const fn as_str(self) -> &'static str {
        match self {
            ControllerMode::Joint => "joint",
            ControllerMode::Operational => "operational",
        }
    }
}

/// Why a controller produced no command this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ControlError {
    /// The operational law holds only for |q| < pi/2; it is refused beyond
    /// its configured limit.
    #[error("the operational controller is refused beyond its angle limit")]
    OutOfDomain,
}

/// The controller in force: one of the two laws, chosen at start or by
/// command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Controller {
    /// Joint-space PD.
    Joint(JointController),
    /// Operational-space CoM law.
    Operational(OperationalController),
}

impl Controller {
    /// `u` for the state `(q, qd)`, without compensation.
    pub fn command(&self, q: f64, qd: f64) -> Result<f64, ControlError> {
        match self {
            Controller::Joint(c) => Ok(c.command(q, qd)),
            Controller::Operational(c) => c.command(q, qd),
        }
    }

    /// Which law this is.
    pub fn mode(&self) -> ControllerMode {
        match self {
            Controller::Joint(_) => ControllerMode::Joint,
            Controller::Operational(_) => ControllerMode::Operational,
        }
    }
}
