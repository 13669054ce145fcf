//! Operational-space controller (Eq. 21-23): the body's centre of mass
//! `x_c = -l sin(q)` follows `xc'' + kv2 xc' + kp2 xc = 0`, which gives
//!
//! ```text
//! u = I [ (qd^2 - kp2) tan(q) - kv2 qd ]
//! ```
//!
//! valid for |q| < pi/2 only; the controller refuses beyond its configured
//! limit (and the supervisor trips well before).

use serde::{Deserialize, Serialize};

use crate::check::ConfigError;

use super::ControlError;

/// Gains of the operational controller (`[control.operational]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperationalGains {
    /// `kp2`, 1/s^2.
    pub kp: f64,
    /// `kv2`, 1/s.
    pub kv: f64,
    /// Largest |q| the law is used at, degrees (below 90).
    pub q_limit_deg: f64,
}

impl Default for OperationalGains {
    fn default() -> Self {
        Self {
            kp: 30.0,
            kv: 1.0,
            q_limit_deg: 60.0,
        }
    }
}

impl OperationalGains {
    /// Gains finite and non-negative, `kp` positive, limit inside (0, 90);
    /// `daq::Config::validate` then holds both gains to
    /// `[control.bounds]`.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::require(
            "control.operational.kp",
            self.kp.is_finite() && self.kp > 0.0,
            "a number > 0 (1/s^2)",
        )?;
        ConfigError::require(
            "control.operational.kv",
            self.kv.is_finite() && self.kv >= 0.0,
            "a number >= 0 (1/s)",
        )?;
        ConfigError::range(
            "control.operational.q_limit_deg",
            self.q_limit_deg > 0.0 && self.q_limit_deg < 90.0,
            "an angle between 0 and 90 degrees (the law's tan q is infinite at 90)",
            self.q_limit_deg,
        )
    }
}

/// The operational-space CoM law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperationalController {
    gains: OperationalGains,
    inertia: f64,
    q_limit: f64,
}

impl OperationalController {
    /// A controller for a body of inertia `inertia` (kg m^2, nominal).
    pub fn new(gains: OperationalGains, inertia: f64) -> Self {
        Self {
            gains,
            inertia,
            q_limit: gains.q_limit_deg.to_radians(),
        }
    }

    /// `u`, N m, or a refusal beyond the angle limit.
    pub fn command(&self, q: f64, qd: f64) -> Result<f64, ControlError> {
        if q.is_nan() || q.abs() >= self.q_limit {
            return Err(ControlError::OutOfDomain);
        }
        let g = &self.gains;
        Ok(self.inertia * ((qd * qd - g.kp) * q.tan() - g.kv * qd))
    }

    /// The gains in use.
    pub fn gains(&self) -> OperationalGains {
        self.gains
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refused_beyond_its_limit() {
        let c = OperationalController::new(OperationalGains::default(), 6.3e-4);
        assert!(c.command(59f64.to_radians(), 0.0).is_ok());
        assert_eq!(
            c.command(61f64.to_radians(), 0.0),
            Err(ControlError::OutOfDomain)
        );
        assert_eq!(c.command(f64::NAN, 0.0), Err(ControlError::OutOfDomain));
    }
}
