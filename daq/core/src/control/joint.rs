//! Joint-space PD (Eq. 20): `u = -kp1 q - kv1 qd`.

use serde::{Deserialize, Serialize};

use crate::check::ConfigError;

/// Gains of the joint controller (`[control.joint]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointGains {
    /// `kp1`, N m / rad.
    pub kp: f64,
    /// `kv1`, N m s / rad.
    pub kv: f64,
}

impl Default for JointGains {
    fn default() -> Self {
        Self {
            kp: 0.04,
            kv: 0.0025,
        }
    }
}

impl JointGains {
    /// Both gains finite and non-negative, `kp` positive;
    /// `daq::Config::validate` then holds both to `[control.bounds]`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::require(
            "control.joint.kp",
            self.kp.is_finite() && self.kp > 0.0,
            "a number > 0 (N m/rad)",
        )?;
        ConfigError::require(
            "control.joint.kv",
            self.kv.is_finite() && self.kv >= 0.0,
            "a number >= 0 (N m s/rad)",
        )
    }
}

/// The joint-space PD law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointController {
    gains: JointGains,
}

impl JointController {
    /// A controller with these gains.
    pub fn new(gains: JointGains) -> Self {
        Self { gains }
    }

    /// `u = -kp q - kv qd`, N m.
    pub fn command(&self, q: f64, qd: f64) -> f64 {
        -self.gains.kp * q - self.gains.kv * qd
    }

    /// The gains in use.
    pub fn gains(&self) -> JointGains {
        self.gains
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pd_law_signs() {
        let c = JointController::new(JointGains::default());
        assert!((c.command(0.1, 0.0) + 0.004).abs() < 1e-15);
        assert!((c.command(0.0, -2.0) - 0.005).abs() < 1e-15);
    }
}
