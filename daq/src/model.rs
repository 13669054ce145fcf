//! The controller's nominal model of the rig (Table 1 of the paper, from
//! config): what the controller believes, which may differ from the truth.

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;

/// The nominal parameters the controller and the computed ZMP use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NominalModel {
    /// Feet (stator + base) mass, kg.
    pub m1: f64,
    /// Legs + body mass, kg.
    pub m2: f64,
    /// Inertia of body 2 about its centre of mass, kg m^2.
    pub izz: f64,
    /// Gravity, m/s^2.
    pub g: f64,
    /// Axis to body-2 centre of mass, m.
    pub l: f64,
    /// Axis to head (robot height), m.
    pub height: f64,
    /// Axis to feet centre of mass (vertical), m.
    pub a: f64,
    /// Feet centre of mass to ground contact (vertical), m.
    pub b: f64,
    /// Base (feet) length, m: the support polygon is x in [-c/2, c/2].
    pub c: f64,
    /// Armature resistance, ohm.
    pub ra: f64,
    /// Torque constant, N m / A.
    pub ka: f64,
    /// Back-EMF constant, V s / rad.
    pub kb: f64,
}

impl Default for NominalModel {
    fn default() -> Self {
        Self {
            m1: 0.26,
            m2: 0.02066,
            izz: 3.326e-4,
            g: 9.81,
            l: 0.12,
            height: 0.205,
            a: 0.005,
            b: 0.02,
            c: 0.037,
            ra: 14.7,
            ka: 0.037,
            kb: 0.037,
        }
    }
}

impl NominalModel {
    /// Inertia of body 2 about the axis, `I = m2 l^2 + Izz`, kg m^2.
    pub fn inertia(&self) -> f64 {
        self.m2 * self.l * self.l + self.izz
    }

    /// Gravity's torque on body 2, `m2 g l sin(q)`, N m.
    pub fn gravity_torque(&self, q: f64) -> f64 {
        self.m2 * self.g * self.l * q.sin()
    }

    /// Motor torque for armature voltage `v` at rate `qd` (Eq. 10, 11 with
    /// La = 0), N m.
    pub fn motor_torque(&self, v: f64, qd: f64) -> f64 {
        self.ka * (v - self.kb * qd) / self.ra
    }

    /// Half the base length, m: the support polygon's edge.
    pub fn half_base(&self) -> f64 {
        0.5 * self.c
    }

    /// Checks every parameter is a positive finite number (`a`, `b`, `kb`
    /// may be zero).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = [
            ("model.m1", self.m1),
            ("model.m2", self.m2),
            ("model.izz", self.izz),
            ("model.g", self.g),
            ("model.l", self.l),
            ("model.height", self.height),
            ("model.c", self.c),
            ("model.ra", self.ra),
            ("model.ka", self.ka),
        ];
        for (key, value) in positive {
            ConfigError::require(key, value.is_finite() && value > 0.0, "a finite number > 0")?;
        }
        for (key, value) in [
            ("model.a", self.a),
            ("model.b", self.b),
            ("model.kb", self.kb),
        ] {
            ConfigError::require(
                key,
                value.is_finite() && value >= 0.0,
                "a finite number >= 0",
            )?;
        }
        Ok(())
    }
}
