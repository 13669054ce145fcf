//! The combinations of Eq. 12's parameters that the voltage and the angle
//! determine. With `La = 0` Eq. 12 divided by nothing but itself reads
//!
//! ```text
//! v = (I Ra/ka) qdd - (m2 g l Ra/ka) sin q + (fc Ra/ka) sign(qd) + (kb + fv Ra/ka) qd
//! ```
//!
//! so a record of `v` and `q` fixes these four and nothing else: scaling
//! every torque (I, m2 g l, fc, fv) by `s` and `ka/Ra` by `s` leaves the
//! record unchanged, and `Ra` and `ka` appear only as their ratio (no
//! current is measured).

use daq_core::model::NominalModel;
use drivers::mock::PlantParams;

/// The four identifiable combinations, in volts (docs/identification.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lumped {
    /// `I Ra/ka`, V s^2/rad: the voltage per unit of angular acceleration.
    pub inertia: f64,
    /// `m2 g l Ra/ka`, V: the voltage that holds gravity at 90 degrees.
    pub gravity: f64,
    /// `fc Ra/ka`, V: the voltage that overcomes Coulomb friction.
    pub coulomb: f64,
    /// `kb + fv Ra/ka`, V s/rad: back EMF and viscous friction together.
    pub damping: f64,
}

/// Each combination's name, unit and the key its refusal names.
pub const NAMES: [(&str, &str); 4] = [
    ("I Ra/ka", "V s^2/rad"),
    ("m2 g l Ra/ka", "V"),
    ("fc Ra/ka", "V"),
    ("kb + fv Ra/ka", "V s/rad"),
];

impl Lumped {
    /// The combinations of a nominal model with friction `fc` (N m) and
    /// `fv` (N m s/rad).
    pub fn of_model(m: &NominalModel, fc: f64, fv: f64) -> Self {
        let r = m.ra / m.ka;
        Self {
            inertia: m.inertia() * r,
            gravity: m.m2 * m.g * m.l * r,
            coulomb: fc * r,
            damping: m.kb + fv * r,
        }
    }

    /// The combinations of the mock's true plant.
    pub fn of_plant(p: &PlantParams) -> Self {
        let r = p.ra / p.ka;
        Self {
            inertia: p.inertia() * r,
            gravity: p.m2 * p.g * p.l * r,
            coulomb: p.fc * r,
            damping: p.kb + p.fv * r,
        }
    }

    /// As an array, in the order of [`NAMES`].
    pub fn to_array(self) -> [f64; 4] {
        [self.inertia, self.gravity, self.coulomb, self.damping]
    }

    /// From an array in the order of [`NAMES`].
    pub fn from_array(a: [f64; 4]) -> Self {
        Self {
            inertia: a[0],
            gravity: a[1],
            coulomb: a[2],
            damping: a[3],
        }
    }

    /// The angular acceleration, rad/s^2, at voltage `v` and state
    /// (`q`, `qd`), friction acting against `direction` (+1, -1).
    pub fn acceleration(&self, v: f64, q: f64, qd: f64, direction: f64) -> f64 {
        (v - self.damping * qd + self.gravity * q.sin() - self.coulomb * direction) / self.inertia
    }

    /// The form the fit moves in, `[1 / (I Ra/ka), m2 g l / I, fc / I,
    /// kb + fv Ra/ka]`: Eq. 12 as an acceleration, linear in the first three
    /// (`qdd = b (v - d qd) + a0 sin q - c sign(qd)`), so that a
    /// Gauss-Newton step is nearly exact from far off.
    pub fn to_rates(self) -> [f64; 4] {
        let b = 1.0 / self.inertia;
        [b, self.gravity * b, self.coulomb * b, self.damping]
    }

    /// From [`Self::to_rates`]' form.
    pub fn from_rates(r: [f64; 4]) -> Self {
        Self {
            inertia: 1.0 / r[0],
            gravity: r[1] / r[0],
            coulomb: r[2] / r[0],
            damping: r[3],
        }
    }
}
