//! The rig's true plant: the pendulum on its direct-drive motor (NOTES Eq. 3,
//! 4, 10-12) with Coulomb and viscous friction, integrated finer than the
//! control tick, and the ground reaction the feet receive (Eq. 6, 8).
//!
//! This is the *truth* of the simulation. The controller in `daq` holds its
//! own nominal model; the two are kept apart on purpose so that they may
//! differ.

use serde::{Deserialize, Serialize};

/// The true physical parameters (Table 1 of the paper by default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    /// Feet (stator + base) mass, kg.
    pub m1: f64,
    /// Legs + body (rotor + pendulum) mass, kg.
    pub m2: f64,
    /// Inertia of body 2 about its centre of mass, kg m^2.
    pub izz: f64,
    /// Gravity, m/s^2.
    pub g: f64,
    /// Axis to body-2 centre of mass, m.
    pub l: f64,
    /// Axis to feet centre of mass (vertical), m.
    pub a: f64,
    /// Feet centre of mass to ground contact (vertical), m.
    pub b: f64,
    /// Armature resistance, ohm.
    pub ra: f64,
    /// Torque constant, N m / A.
    pub ka: f64,
    /// Back-EMF constant, V s / rad.
    pub kb: f64,
    /// Coulomb friction, N m.
    pub fc: f64,
    /// Viscous friction, N m s / rad.
    pub fv: f64,
    /// Height along the body (from the axis) where a disturbance pushes, m.
    /// A disturbance torque `tau` is applied as a horizontal force
    /// `tau / contact_height` there, so the ground reaction feels the push.
    pub contact_height: f64,
    /// Mechanical end stop, degrees either side of upright (the body lies on
    /// the floor). `inf` removes it.
    pub end_stop_deg: f64,
    /// Integration step, s. The voltage is held over each control tick and
    /// the plant is integrated with RK4 at this step or finer.
    pub step_s: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            m1: 0.26,
            m2: 0.02066,
            izz: 3.326e-4,
            g: 9.81,
            l: 0.12,
            a: 0.005,
            b: 0.02,
            ra: 14.7,
            ka: 0.037,
            kb: 0.037,
            fc: 0.0024,
            fv: 1e-6,
            contact_height: 0.124,
            end_stop_deg: 90.0,
            step_s: 1e-4,
        }
    }
}

impl PlantParams {
    /// Inertia of body 2 about the rotation axis, `m2 l^2 + Izz`.
    pub fn inertia(&self) -> f64 {
        self.m2 * self.l * self.l + self.izz
    }

    /// Mechanical energy of body 2 (kinetic plus potential, zero at the axis
    /// height), J.
    pub fn energy(&self, state: &PlantState) -> f64 {
        0.5 * self.inertia() * state.qd * state.qd + self.m2 * self.g * self.l * state.q.cos()
    }

    /// Checks every parameter's range; names the first bad key and says
    /// what it expected and what it got. The rig's own parameters lie
    /// within a factor 100 of Table 1's (further off is a slip of units, mm
    /// for m or g for kg, as the nominal model's check says); friction,
    /// `kb` and the offsets `a` and `b` may also be 0; gravity is the
    /// Earth's; the end stops lie within half a turn (or nowhere: `inf`).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let table = Self::default();
        let scaled = [
            ("m1", self.m1, table.m1, "kg", false),
            ("m2", self.m2, table.m2, "kg", false),
            ("izz", self.izz, table.izz, "kg m^2", false),
            ("l", self.l, table.l, "m", false),
            ("ra", self.ra, table.ra, "ohm", false),
            ("ka", self.ka, table.ka, "N m/A", false),
            (
                "contact_height",
                self.contact_height,
                table.contact_height,
                "m",
                false,
            ),
            ("a", self.a, table.a, "m", true),
            ("b", self.b, table.b, "m", true),
            ("kb", self.kb, table.kb, "V s/rad", true),
            ("fc", self.fc, table.fc, "N m", true),
            ("fv", self.fv, table.fv, "N m s/rad", true),
        ];
        for (key, value, paper, unit, zero_ok) in scaled {
            let (lo, hi) = (paper / 100.0, paper * 100.0);
            let ok = value.is_finite() && value <= hi && (value >= lo || zero_ok && value >= 0.0);
            if !ok {
                let from = if zero_ok { 0.0 } else { lo };
                return Err((
                    key,
                    format!(
                        "{from:.3e} to {hi:.3e} {unit} (within a factor 100 of Table 1's {paper:e} {unit}; further off is a slip of units), got {value:e}"
                    ),
                ));
            }
        }
        if !(9.7..=9.9).contains(&self.g) {
            return Err((
                "g",
                format!(
                    "9.7 to 9.9 m/s^2 (gravity on the Earth's surface), got {:e}",
                    self.g
                ),
            ));
        }
        let stop = self.end_stop_deg;
        if !(stop == f64::INFINITY || stop > 0.0 && stop <= 180.0) {
            return Err((
                "end_stop_deg",
                format!("an angle above 0 and at most 180 degrees, or inf for none, got {stop:e}"),
            ));
        }
        if !(1e-6..=1e-3).contains(&self.step_s) {
            return Err((
                "step_s",
                format!(
                    "1e-6 to 0.001 s (finer than the 1 ms tick; at 1 us already 1000 RK4 steps a tick, finer only burns the loop's CPU), got {:e}",
                    self.step_s
                ),
            ));
        }
        Ok(())
    }
}

/// The plant's state: angle and rate of body 2, q = 0 upright.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Angle, rad; q > 0 tips the centre of mass towards negative x.
    pub q: f64,
    /// Angular rate, rad/s.
    pub qd: f64,
}

/// What the plant does at one instant: accelerations, torques, and the
/// ground reaction on the feet.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantForces {
    /// Angular acceleration, rad/s^2.
    pub qdd: f64,
    /// Motor torque `ka ia`, N m.
    pub tau_m: f64,
    /// Friction torque the joint exerts against motion, N m (`fm` of Eq. 4).
    pub friction: f64,
    /// Disturbance torque about the axis, N m (`tau_p` of Eq. 4).
    pub tau_p: f64,
    /// Armature current, A.
    pub current: f64,
    /// Horizontal ground reaction on the feet, N (Eq. 6 plus the push).
    pub r_h: f64,
    /// Vertical ground reaction on the feet, N (Eq. 6).
    pub r_v: f64,
    /// Zero moment point on the ground in the rig's frame, m (Eq. 8).
    pub zmp_x: f64,
}

/// The armature drive during an integration step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// The bridge is open: no current flows, whatever the back EMF.
    Open,
    /// The armature is held at this voltage.
    Volts(f64),
}

/// Integrates the true plant. Holds no clock: the caller says how far to go.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    inertia: f64,
    stop: f64,
    state: PlantState,
}

impl Plant {
    /// A plant at `state`. `params` must have passed [`PlantParams::validate`].
    pub fn new(params: PlantParams, state: PlantState) -> Self {
        Self {
            inertia: params.inertia(),
            stop: params.end_stop_deg.to_radians(),
            params,
            state,
        }
    }

    /// The parameters in use.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// The current state.
    pub fn state(&self) -> PlantState {
        self.state
    }

    fn motor_torque(&self, drive: Drive, qd: f64) -> (f64, f64) {
        match drive {
            Drive::Open => (0.0, 0.0),
            Drive::Volts(v) => {
                let current = (v - self.params.kb * qd) / self.params.ra;
                (self.params.ka * current, current)
            }
        }
    }

    /// Every torque but friction: motor, gravity and the disturbance.
    fn driving_torque(&self, s: PlantState, drive: Drive, tau_p: f64) -> f64 {
        let p = &self.params;
        self.motor_torque(drive, s.qd).0 + p.m2 * p.g * p.l * s.q.sin() + tau_p * s.q.cos()
    }

    /// The friction torque against motion, and whether the joint sticks.
    ///
    /// Moving: `fc sign(qd) + fv qd`. At rest: static friction holds up to
    /// `fc`, so the joint stays stuck while the driving torque is below it
    /// (Karnopp's model).
    fn friction(&self, s: PlantState, driving: f64, direction: f64) -> (f64, bool) {
        let p = &self.params;
        if direction == 0.0 {
            if driving.abs() <= p.fc {
                return (driving, true);
            }
            return (p.fc * driving.signum(), false);
        }
        (p.fc * direction + p.fv * s.qd, false)
    }

    fn acceleration(&self, s: PlantState, drive: Drive, tau_p: f64, direction: f64) -> f64 {
        let driving = self.driving_torque(s, drive, tau_p);
        let (friction, stuck) = self.friction(s, driving, direction);
        if stuck {
            0.0
        } else {
            (driving - friction) / self.inertia
        }
    }

    /// Advances the plant by `dt` seconds with the drive held, the
    /// disturbance torque given as a function of the time since the start of
    /// this call. Uses RK4 at the configured step or finer.
    pub fn advance(&mut self, dt: f64, drive: Drive, mut tau_p: impl FnMut(f64) -> f64) {
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        let steps = (dt / self.params.step_s).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        for k in 0..steps {
            self.substep(k as f64 * h, h, drive, &mut tau_p);
        }
    }

    /// The direction friction acts in from state `s`, or `None` when static
    /// friction holds the joint.
    fn motion_direction(&self, s: PlantState, drive: Drive, tau_p: f64) -> Option<f64> {
        if s.qd != 0.0 {
            return Some(s.qd.signum());
        }
        let driving = self.driving_torque(s, drive, tau_p);
        (driving.abs() > self.params.fc).then(|| driving.signum())
    }

    /// One RK4 step of `h` from `s` starting at `t`, friction acting against
    /// `direction` throughout.
    fn rk4(
        &self,
        s: PlantState,
        t: f64,
        h: f64,
        drive: Drive,
        direction: f64,
        tau_p: &mut impl FnMut(f64) -> f64,
    ) -> PlantState {
        let (tau0, tau_mid, tau1) = (tau_p(t), tau_p(t + 0.5 * h), tau_p(t + h));
        let f = |st: PlantState, tp: f64| (st.qd, self.acceleration(st, drive, tp, direction));
        let at = |k: (f64, f64), c: f64| PlantState {
            q: s.q + c * k.0,
            qd: s.qd + c * k.1,
        };
        let k1 = f(s, tau0);
        let k2 = f(at(k1, 0.5 * h), tau_mid);
        let k3 = f(at(k2, 0.5 * h), tau_mid);
        let k4 = f(at(k3, h), tau1);
        PlantState {
            q: s.q + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
            qd: s.qd + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
        }
    }

    /// One integration step of `h` starting at `t`. Friction's direction is
    /// frozen over a step; where the rate reverses inside it, the step is
    /// split at the reversal (found by linear interpolation), and the joint
    /// either sticks there or moves on the other way.
    fn substep(&mut self, t: f64, h: f64, drive: Drive, tau_p: &mut impl FnMut(f64) -> f64) {
        let s = self.state;
        let Some(direction) = self.motion_direction(s, drive, tau_p(t)) else {
            return; // stuck: static friction holds the joint.
        };
        let mut next = self.rk4(s, t, h, drive, direction, tau_p);
        if next.qd * direction < 0.0 {
            let alpha = if s.qd == 0.0 {
                0.0
            } else {
                s.qd / (s.qd - next.qd)
            };
            let mut turn = self.rk4(s, t, alpha * h, drive, direction, tau_p);
            turn.qd = 0.0;
            let t_turn = t + alpha * h;
            next = match self.motion_direction(turn, drive, tau_p(t_turn)) {
                // Stuck at the turning point, or pushed on the same way
                // (rounding): either way the step ends there.
                Some(d) if d * direction < 0.0 => {
                    self.rk4(turn, t_turn, (1.0 - alpha) * h, drive, d, tau_p)
                }
                _ => turn,
            };
        }
        if next.q.abs() >= self.stop {
            next.q = self.stop.copysign(next.q);
            if next.qd * next.q > 0.0 {
                next.qd = 0.0; // inelastic stop.
            }
        }
        self.state = next;
    }

    /// Accelerations, torques and the ground reaction at the current state.
    ///
    /// The disturbance is a horizontal push at the contact height, so the
    /// ground reaction includes it: `R_H = m2 xc'' - F_push`, and the moment
    /// balance of the feet about the axis (Eq. 8) uses the torque the joint
    /// transmits, `tau_m - fm`.
    pub fn forces(&self, drive: Drive, tau_p: f64) -> PlantForces {
        let p = &self.params;
        let s = self.state;
        let (tau_m, current) = self.motor_torque(drive, s.qd);
        let driving = self.driving_torque(s, drive, tau_p);
        let direction = if s.qd == 0.0 { 0.0 } else { s.qd.signum() };
        let (friction, stuck) = self.friction(s, driving, direction);
        let qdd = if stuck {
            0.0
        } else {
            (driving - friction) / self.inertia
        };
        let (sin, cos) = s.q.sin_cos();
        let push_x = -tau_p / p.contact_height;
        let r_h = p.m2 * p.l * sin * s.qd * s.qd - p.m2 * p.l * cos * qdd - push_x;
        let r_v = (p.m1 + p.m2) * p.g - p.m2 * p.l * sin * qdd - p.m2 * p.l * cos * s.qd * s.qd;
        let tau_joint = tau_m - friction;
        let zmp_x = (tau_joint - r_h * (p.a + p.b)) / r_v;
        PlantForces {
            qdd,
            tau_m,
            friction,
            tau_p: tau_p * cos,
            current,
            r_h,
            r_v,
            zmp_x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frictionless() -> PlantParams {
        PlantParams {
            fc: 0.0,
            fv: 0.0,
            end_stop_deg: f64::INFINITY,
            ..PlantParams::default()
        }
    }

    #[test]
    fn free_plant_conserves_energy_over_ten_seconds() {
        let params = frictionless();
        // Swinging about the hanging position (q = pi) through 100 degrees.
        let mut plant = Plant::new(params, PlantState { q: 2.3, qd: 0.0 });
        let e0 = params.energy(&plant.state());
        let mut worst: f64 = 0.0;
        for _ in 0..10_000 {
            plant.advance(1e-3, Drive::Open, |_| 0.0);
            worst = worst.max((params.energy(&plant.state()) - e0).abs());
        }
        let scale = params.m2 * params.g * params.l;
        assert!(
            worst / scale < 1e-9,
            "relative energy drift {}",
            worst / scale
        );
    }

    #[test]
    fn shorted_winding_brakes_by_back_emf() {
        let params = frictionless();
        let mut plant = Plant::new(params, PlantState { q: 2.3, qd: 0.0 });
        let e0 = params.energy(&plant.state());
        plant.advance(5.0, Drive::Volts(0.0), |_| 0.0);
        assert!(params.energy(&plant.state()) < e0 - 1e-3);
    }

    #[test]
    fn static_zmp_is_ground_projection_of_centre_of_mass() {
        let params = PlantParams::default();
        for q_deg in [-8.0_f64, -2.0, 3.5, 10.0] {
            let q = q_deg.to_radians();
            let plant = Plant::new(params, PlantState { q, qd: 0.0 });
            // The voltage that holds the body still: tau_m = -m2 g l sin q.
            let hold = -params.m2 * params.g * params.l * q.sin() * params.ra / params.ka;
            let f = plant.forces(Drive::Volts(hold), 0.0);
            let expected = -params.m2 * params.l * q.sin() / (params.m1 + params.m2);
            assert!(f.qdd.abs() < 1e-12);
            assert!(
                (f.zmp_x - expected).abs() < 1e-12,
                "q {q_deg}: {} vs {expected}",
                f.zmp_x
            );
        }
    }

    #[test]
    fn coulomb_friction_holds_below_its_level_and_yields_above() {
        let params = PlantParams::default();
        let start = PlantState { q: 0.0, qd: 0.0 };
        let mut held = Plant::new(params, start);
        held.advance(1.0, Drive::Open, |_| 0.9 * params.fc);
        assert_eq!(held.state(), start);
        let mut pushed = Plant::new(params, start);
        pushed.advance(0.1, Drive::Open, |_| 1.5 * params.fc);
        assert!(pushed.state().q > 0.0);
    }

    #[test]
    fn viscous_and_coulomb_friction_bring_a_spinning_rotor_to_rest() {
        let params = PlantParams {
            g: 1e-9,
            ..PlantParams::default()
        };
        let mut plant = Plant::new(params, PlantState { q: 0.0, qd: 2.0 });
        plant.advance(1.0, Drive::Open, |_| 0.0);
        // Coulomb deceleration fc / I stops 2 rad/s in about 0.53 s.
        let stop_time = 2.0 * params.inertia() / params.fc;
        assert!(stop_time < 1.0);
        assert_eq!(plant.state().qd, 0.0);
        let travelled = 0.5 * 2.0 * stop_time;
        assert!((plant.state().q - travelled).abs() < 0.01 * travelled);
    }
}
