//! The controller's nominal model of the rig (Table 1 of the paper, from
//! config): what the controller believes, which may differ from the truth.

use serde::{Deserialize, Serialize};

use crate::check::ConfigError;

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

    /// Checks every parameter against Table 1: within a factor 100 of the
    /// paper's value (the nominal model is this rig's; further off is a slip
    /// of units, mm for m or g for kg), `a`, `b` and `kb` from 0, and `g`
    /// from 9.7 to 9.9 m/s^2 (gravity on the Earth's surface).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let table = Self::default();
        let keys = [
            ("model.m1", self.m1, table.m1, "kg", false),
            ("model.m2", self.m2, table.m2, "kg", false),
            ("model.izz", self.izz, table.izz, "kg m^2", false),
            ("model.l", self.l, table.l, "m", false),
            ("model.height", self.height, table.height, "m", false),
            ("model.a", self.a, table.a, "m", true),
            ("model.b", self.b, table.b, "m", true),
            ("model.c", self.c, table.c, "m", false),
            ("model.ra", self.ra, table.ra, "ohm", false),
            ("model.ka", self.ka, table.ka, "N m/A", false),
            ("model.kb", self.kb, table.kb, "V s/rad", true),
        ];
        use crate::check::{readable as show, significant};
        for (key, value, paper, unit, zero_ok) in keys {
            let (lo, hi) = (significant(paper / 100.0, 4), significant(paper * 100.0, 4));
            let ok = value.is_finite() && value <= hi && (value >= lo || zero_ok && value >= 0.0);
            let from = if zero_ok { "0".to_owned() } else { show(lo) };
            ConfigError::range(
                key,
                ok,
                &format!(
                    "{from} to {} {unit} (within a factor 100 of Table 1's {} {unit}: the nominal model is this rig's, and further off is a slip of units)",
                    show(hi),
                    show(paper)
                ),
                value,
            )?;
        }
        ConfigError::range(
            "model.g",
            (9.7..=9.9).contains(&self.g),
            "9.7 to 9.9 m/s^2 (gravity on the Earth's surface: 9.78 at the equator, 9.83 at the poles)",
            self.g,
        )
    }
}
