//! The voltage law (Eq. 14) with the motor's +-24 V limit, and the `u` that
//! really reached the plant once the voltage was clamped.
//!
//! ```text
//! v = (Ra/ka) (u - m2 g l sin q) + kb qd            (Eq. 14)
//! u_applied = (ka/Ra) (v_clamped - kb qd) + m2 g l sin q
//! ```

use crate::model::NominalModel;

/// The voltage for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VoltageCommand {
    /// What Eq. 14 asked for, V.
    pub requested: f64,
    /// What is written to the output: `requested` clamped to the limit, V.
    pub volts: f64,
    /// The `u` that `volts` delivers (feed this to the observer), N m.
    pub u_applied: f64,
    /// Whether the clamp acted.
    pub saturated: bool,
}

/// Eq. 14 with a symmetric voltage limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoltageLaw {
    model: NominalModel,
    v_max: f64,
}

impl VoltageLaw {
    /// The law for the nominal `model`, clamped at +-`v_max` volts.
    pub fn new(model: NominalModel, v_max: f64) -> Self {
        Self { model, v_max }
    }

    /// The voltage that makes `I qdd = u + tau_fp` at state `(q, qd)`.
    pub fn command(&self, u: f64, q: f64, qd: f64) -> VoltageCommand {
        let m = &self.model;
        let requested = m.ra / m.ka * (u - m.gravity_torque(q)) + m.kb * qd;
        let volts = requested.clamp(-self.v_max, self.v_max);
        let u_applied = self.applied_u(volts, q, qd);
        VoltageCommand {
            requested,
            volts,
            u_applied,
            saturated: volts != requested,
        }
    }

    /// The `u` a voltage `volts` delivers at state `(q, qd)` (Eq. 14
    /// inverted): what the observer must be fed.
    pub fn applied_u(&self, volts: f64, q: f64, qd: f64) -> f64 {
        let m = &self.model;
        m.motor_torque(volts, qd) + m.gravity_torque(q)
    }

    /// The voltage limit, V.
    pub fn v_max(&self) -> f64 {
        self.v_max
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voltage_is_clamped_and_observer_input_is_what_was_applied() {
        let law = VoltageLaw::new(NominalModel::default(), 24.0);
        let within = law.command(0.01, 0.02, 0.3);
        assert!(!within.saturated);
        assert!((within.u_applied - 0.01).abs() < 1e-15);
        let beyond = law.command(0.2, 0.02, 0.3);
        assert!(beyond.saturated);
        assert_eq!(beyond.volts, 24.0);
        assert!(beyond.requested > 24.0);
        assert!(beyond.u_applied < 0.2 && beyond.u_applied > 0.0);
        assert!((law.command(beyond.u_applied, 0.02, 0.3).volts - 24.0).abs() < 1e-9);
    }
}
