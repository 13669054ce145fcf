//! Eq. 12 simulated under a recorded voltage: the output of the
//! output-error fit. RK4 at [`SUBSTEPS`] steps a tick, the voltage held
//! over each tick (as the board holds it), and Coulomb friction as the
//! mock's: against the motion while the joint moves, and holding it at
//! rest while the driving voltage is below `fc Ra/ka` (Karnopp).

use super::lumped::Lumped;

/// Integration steps per tick.
pub const SUBSTEPS: usize = 4;

/// The direction friction acts in at rest at `q` under `v`, or `None`
/// while static friction holds the joint.
fn breakaway(p: &Lumped, v: f64, q: f64) -> Option<f64> {
    let driving = v + p.gravity * q.sin();
    (driving.abs() > p.coulomb).then(|| driving.signum())
}

fn rk4(p: &Lumped, v: f64, (q, qd): (f64, f64), h: f64, direction: f64) -> (f64, f64) {
    let f = |q: f64, qd: f64| (qd, p.acceleration(v, q, qd, direction));
    let k1 = f(q, qd);
    let k2 = f(q + 0.5 * h * k1.0, qd + 0.5 * h * k1.1);
    let k3 = f(q + 0.5 * h * k2.0, qd + 0.5 * h * k2.1);
    let k4 = f(q + h * k3.0, qd + h * k3.1);
    (
        q + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
        qd + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
    )
}

/// One integration step of `h` from (`q`, `qd`) at voltage `v`: where the
/// rate reverses inside it, the step is split there (linear interpolation,
/// as the mock does), and the joint sticks or moves on the other way.
fn step(p: &Lumped, v: f64, x: (f64, f64), h: f64) -> (f64, f64) {
    let direction = if x.1 != 0.0 {
        x.1.signum()
    } else {
        match breakaway(p, v, x.0) {
            Some(d) => d,
            None => return x,
        }
    };
    let next = rk4(p, v, x, h, direction);
    if next.1 * direction >= 0.0 {
        return next;
    }
    let alpha = if x.1 == 0.0 {
        0.0
    } else {
        x.1 / (x.1 - next.1)
    };
    let turn = (rk4(p, v, x, alpha * h, direction).0, 0.0);
    match breakaway(p, v, turn.0) {
        Some(d) if d * direction < 0.0 => rk4(p, v, turn, (1.0 - alpha) * h, d),
        _ => turn,
    }
}

/// The angle at each of `out.len()` ticks from the state `x0` at the
/// first, tick `k`'s voltage `v[k]` held until tick `k + 1`.
pub fn simulate(p: &Lumped, x0: [f64; 2], v: &[f64], dt: f64, out: &mut [f64]) {
    run(p, x0, v, dt, out.len(), |k, x| out[k] = x.0);
}

/// As [`simulate`], the angle and the rate.
pub fn simulate_states(p: &Lumped, x0: [f64; 2], v: &[f64], dt: f64, out: &mut [(f64, f64)]) {
    run(p, x0, v, dt, out.len(), |k, x| out[k] = x);
}

fn run(
    p: &Lumped,
    x0: [f64; 2],
    v: &[f64],
    dt: f64,
    n: usize,
    mut at: impl FnMut(usize, (f64, f64)),
) {
    let h = dt / SUBSTEPS as f64;
    let mut x = (x0[0], x0[1]);
    for (k, &volts) in v.iter().enumerate().take(n) {
        at(k, x);
        if k + 1 < n {
            for _ in 0..SUBSTEPS {
                x = step(p, volts, x, h);
            }
        }
    }
}

/// The angular acceleration at (`q`, `qd`) under `v`, rad/s^2: zero while
/// static friction holds the joint.
pub fn acceleration_at(p: &Lumped, v: f64, (q, qd): (f64, f64)) -> f64 {
    let direction = if qd != 0.0 {
        qd.signum()
    } else {
        match breakaway(p, v, q) {
            Some(d) => d,
            None => return 0.0,
        }
    };
    p.acceleration(v, q, qd, direction)
}

/// The angle at each tick as [`simulate`] gives it, and its derivatives
/// with respect to the fit's form of the combinations
/// ([`Lumped::to_rates`]: `b`, `a0`, `c`, `d`) and the initial angle and
/// rate (`sens[k]` = d q_k / d (b, a0, c, d, q0, qd0)),
/// integrated alongside (forward sensitivities). Where friction stops or
/// holds the joint the rate's sensitivities are held at zero with the rate
/// itself: the switching instants' own dependence on the parameters is left
/// out, which keeps the Jacobian smooth where finite differences would
/// jump.
pub fn simulate_sensitivity(
    p: &Lumped,
    x0: [f64; 2],
    v: &[f64],
    dt: f64,
    out: &mut [f64],
    sens: &mut [[f64; 6]],
) {
    let h = dt / SUBSTEPS as f64;
    let mut x = Augmented {
        q: x0[0],
        qd: x0[1],
        s: [[0.0; 2]; 6],
    };
    x.s[4] = [1.0, 0.0];
    x.s[5] = [0.0, 1.0];
    let n = out.len();
    for k in 0..n {
        out[k] = x.q;
        sens[k] = std::array::from_fn(|j| x.s[j][0]);
        if k + 1 < n {
            for _ in 0..SUBSTEPS {
                x = x.step(p, v[k], h);
            }
        }
    }
}

/// The state and its six sensitivities (each d/dp of (q, qd)).
#[derive(Debug, Clone, Copy)]
struct Augmented {
    q: f64,
    qd: f64,
    s: [[f64; 2]; 6],
}

impl Augmented {
    fn derivative(&self, p: &Lumped, v: f64, direction: f64) -> Self {
        let a = p.acceleration(v, self.q, self.qd, direction);
        let da_dq = p.gravity * self.q.cos() / p.inertia;
        let da_dqd = -p.damping / p.inertia;
        let direct = [
            v - p.damping * self.qd,
            self.q.sin(),
            -direction,
            -self.qd / p.inertia,
            0.0,
            0.0,
        ];
        Self {
            q: self.qd,
            qd: a,
            s: std::array::from_fn(|j| {
                let [sq, sqd] = self.s[j];
                [sqd, da_dq * sq + da_dqd * sqd + direct[j]]
            }),
        }
    }

    fn plus(&self, d: &Self, c: f64) -> Self {
        Self {
            q: self.q + c * d.q,
            qd: self.qd + c * d.qd,
            s: std::array::from_fn(|j| {
                [self.s[j][0] + c * d.s[j][0], self.s[j][1] + c * d.s[j][1]]
            }),
        }
    }

    fn held(mut self) -> Self {
        self.qd = 0.0;
        for s in &mut self.s {
            s[1] = 0.0;
        }
        self
    }

    fn rk4(&self, p: &Lumped, v: f64, h: f64, direction: f64) -> Self {
        let k1 = self.derivative(p, v, direction);
        let k2 = self.plus(&k1, 0.5 * h).derivative(p, v, direction);
        let k3 = self.plus(&k2, 0.5 * h).derivative(p, v, direction);
        let k4 = self.plus(&k3, h).derivative(p, v, direction);
        let mut next = *self;
        for (k, c) in [(k1, 1.0), (k2, 2.0), (k3, 2.0), (k4, 1.0)] {
            next = next.plus(&k, c * h / 6.0);
        }
        next
    }

    /// As [`step`], with the sensitivities: at a reversal the rate's jump
    /// in acceleration (friction turning round) moves them by
    /// `(a- - a+) dtau/dp`, `dtau/dp = -(d qd/dp) / a-`; stuck, they hold.
    fn step(&self, p: &Lumped, v: f64, h: f64) -> Self {
        let direction = if self.qd != 0.0 {
            self.qd.signum()
        } else {
            match breakaway(p, v, self.q) {
                Some(d) => d,
                None => return self.held(),
            }
        };
        let next = self.rk4(p, v, h, direction);
        if next.qd * direction >= 0.0 {
            return next;
        }
        let alpha = if self.qd == 0.0 {
            0.0
        } else {
            self.qd / (self.qd - next.qd)
        };
        let turn = self.rk4(p, v, alpha * h, direction);
        let before = p.acceleration(v, turn.q, 0.0, direction);
        let mut turn = turn.held_rate();
        match breakaway(p, v, turn.q) {
            Some(d) if d * direction < 0.0 => {
                let after = p.acceleration(v, turn.q, 0.0, d);
                if before.abs() > 1e-12 {
                    for s in &mut turn.s {
                        s[1] += (before - after) * (-s[1] / before);
                    }
                }
                turn.rk4(p, v, (1.0 - alpha) * h, d)
            }
            _ => turn.held(),
        }
    }

    /// The rate at zero, its sensitivities kept (a turning point).
    fn held_rate(mut self) -> Self {
        self.qd = 0.0;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use drivers::mock::{Drive, Plant, PlantParams, PlantState};

    #[test]
    fn it_follows_the_mocks_plant_under_the_same_voltage() {
        let params = PlantParams::default();
        let lumped = Lumped::of_plant(&params);
        let v: Vec<f64> = (0..300)
            .map(|k| if (k / 20) % 2 == 0 { 3.0 } else { -3.0 })
            .collect();
        let mut plant = Plant::new(params, PlantState { q: 0.01, qd: 0.1 });
        let mut truth = Vec::new();
        for &volts in &v {
            truth.push(plant.state().q);
            plant.advance(1e-3, Drive::Volts(volts), |_| 0.0);
        }
        let mut out = vec![0.0; v.len()];
        simulate(&lumped, [0.01, 0.1], &v, 1e-3, &mut out);
        let worst = out
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // Over 0.3 s of a 3 V square wave, well within a tenth of a count
        // (1.57 mrad).
        assert!(worst < 1.5e-4, "worst {worst} rad");
    }

    #[test]
    fn the_sensitivities_are_the_derivatives_where_the_joint_slides() {
        // No reversal in 0.2 s of a steady 4 V push: the smooth case.
        let p = Lumped::of_plant(&PlantParams::default());
        let v = vec![4.0; 200];
        let x0 = [0.0, 0.3];
        let (mut q, mut sens) = (vec![0.0; 200], vec![[0.0; 6]; 200]);
        simulate_sensitivity(&p, x0, &v, 1e-3, &mut q, &mut sens);
        let mut base = vec![0.0; 200];
        simulate(&p, x0, &v, 1e-3, &mut base);
        assert!(q.iter().zip(&base).all(|(a, b)| (a - b).abs() < 1e-12));
        let rates = p.to_rates();
        for j in 0..6 {
            let mut t = rates;
            let mut x = x0;
            let h = if j < 4 { 1e-6 * rates[j] } else { 1e-7 };
            if j < 4 {
                t[j] += h;
            } else {
                x[j - 4] += h;
            }
            let mut moved = vec![0.0; 200];
            simulate(&Lumped::from_rates(t), x, &v, 1e-3, &mut moved);
            let fd = (moved[199] - base[199]) / h;
            let rel = (fd - sens[199][j]).abs() / fd.abs();
            assert!(rel < 1e-4, "parameter {j}: {fd} against {}", sens[199][j]);
        }
    }
}
