//! The disturbance observer of Eq. 16-17 (with the NOTES correction: the
//! last term of Eq. 16 is `u / I`).
//!
//! ```text
//! z1' = -k1z z2 - k1z k2z q
//! z2' =  z1 - k2z z2 + (k1z - k2z^2) q + u / I
//! tau_fp_hat = I (k1z q + z1)
//! ```
//!
//! so that `tau_fp_hat / tau_fp = k1z / (s^2 + k2z s + k1z)`.
//!
//! Discretisation: exact, not an Euler step. Over a tick the applied `u` is
//! held (it *is* piecewise constant: the voltage is a zero-order hold) and
//! `q` is taken as moving linearly from one sample to the next (first-order
//! hold). The observer is linear, so the transition over one period `T` is
//! the exponential of the augmented matrix of `[z1, z2, q, u, dq]`, computed
//! once at construction; each tick is then a handful of multiply-adds.

use nalgebra::{Matrix2, SMatrix, Vector2};
use serde::{Deserialize, Serialize};

use crate::check::ConfigError;

/// Observer gains (`[observer]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObserverConfig {
    /// `k1z`, rad^2/s^2: the product of the two pole magnitudes.
    pub k1z: f64,
    /// `k2z`, rad/s: the sum of the two pole magnitudes.
    pub k2z: f64,
}

impl Default for ObserverConfig {
    fn default() -> Self {
        Self {
            k1z: 50.0,
            k2z: 50.0,
        }
    }
}

impl ObserverConfig {
    /// Both gains positive (both poles in the left half plane) and bounded,
    /// for a loop at `rate_hz`: `k1z` so that `I k1z` times one encoder
    /// count stays below the full 24 V of the paper's plant (the estimate
    /// `I (k1z q + z1)` would otherwise be quantisation noise at full scale),
    /// `k2z`, the poles' sum, below the Nyquist frequency `pi x rate_hz`.
    pub fn validate(&self, rate_hz: f64) -> Result<(), ConfigError> {
        let k1z_max = Self::k1z_ceiling();
        ConfigError::range(
            "observer.k1z",
            self.k1z.is_finite() && self.k1z > 0.0 && self.k1z <= k1z_max,
            &format!(
                "a number above 0 and at most {} rad^2/s^2 (I k1z times one encoder count, 0.09 deg, already asks for the paper's full 24 V there)",
                crate::check::readable(k1z_max)
            ),
            self.k1z,
        )?;
        let k2z_max = std::f64::consts::PI * rate_hz;
        ConfigError::range(
            "observer.k2z",
            self.k2z.is_finite() && self.k2z > 0.0 && self.k2z <= k2z_max,
            &format!(
                "a number above 0 and at most {} rad/s (pi x loop.rate_hz: the observer's poles must stay below the Nyquist frequency)",
                crate::check::readable(k2z_max.floor())
            ),
            self.k2z,
        )
    }

    /// The largest `k1z`, rad^2/s^2, from the paper's plant, to two figures
    /// (6.1e4: the same as the operational kp2's ceiling, for the same law
    /// `I k q`).
    pub fn k1z_ceiling() -> f64 {
        use crate::plant;
        plant::two_figures(plant::full_torque() / (plant::inertia() * plant::count_rad()))
    }

    /// The continuous-time poles (alpha, beta) of `s^2 + k2z s + k1z`, as
    /// (real, imaginary) pairs.
    pub fn poles(&self) -> [(f64, f64); 2] {
        let half = -0.5 * self.k2z;
        let disc = 0.25 * self.k2z * self.k2z - self.k1z;
        if disc >= 0.0 {
            let r = disc.sqrt();
            [(half + r, 0.0), (half - r, 0.0)]
        } else {
            let w = (-disc).sqrt();
            [(half, w), (half, -w)]
        }
    }
}

/// The observer, stepping once a tick.
#[derive(Debug, Clone)]
pub struct DisturbanceObserver {
    inertia: f64,
    k1z: f64,
    k2z: f64,
    dt: f64,
    phi: Matrix2<f64>,
    gamma_q: Vector2<f64>,
    gamma_u: Vector2<f64>,
    gamma_dq: Vector2<f64>,
    z: Vector2<f64>,
    last: Option<(f64, f64)>,
}

impl DisturbanceObserver {
    /// An observer for a body of inertia `inertia` (kg m^2), ticking every
    /// `dt` seconds.
    pub fn new(config: &ObserverConfig, inertia: f64, dt: f64) -> Self {
        let (k1, k2) = (config.k1z, config.k2z);
        #[rustfmt::skip]
        let m = SMatrix::<f64, 5, 5>::from_row_slice(&[
            0.0, -k1, -k1 * k2,     0.0,           0.0,
            1.0, -k2,  k1 - k2 * k2, 1.0 / inertia, 0.0,
            0.0, 0.0,  0.0,         0.0,           1.0,
            0.0, 0.0,  0.0,         0.0,           0.0,
            0.0, 0.0,  0.0,         0.0,           0.0,
        ]);
        let e = (m * dt).exp();
        Self {
            inertia,
            k1z: k1,
            k2z: k2,
            dt,
            phi: e.fixed_view::<2, 2>(0, 0).into_owned(),
            gamma_q: e.fixed_view::<2, 1>(0, 2).into_owned(),
            gamma_u: e.fixed_view::<2, 1>(0, 3).into_owned(),
            gamma_dq: e.fixed_view::<2, 1>(0, 4).into_owned(),
            z: Vector2::zeros(),
            last: None,
        }
    }

    /// Takes this tick's angle `q` and returns the estimate of `tau_fp`
    /// (N m), having integrated the observer over the last tick with the
    /// input applied then (see [`Self::applied`]).
    pub fn step(&mut self, q: f64) -> f64 {
        match self.last {
            None => self.settle_at(q),
            Some((q_prev, u_prev)) => {
                let dq = (q - q_prev) / self.dt;
                self.z = self.phi * self.z
                    + self.gamma_q * q_prev
                    + self.gamma_u * u_prev
                    + self.gamma_dq * dq;
            }
        }
        self.last = Some((q, 0.0));
        self.estimate(q)
    }

    /// Records the `u` that actually reached the plant this tick (after the
    /// voltage clamp), for the next step.
    pub fn applied(&mut self, u: f64) {
        if let Some((q, _)) = self.last {
            self.last = Some((q, u));
        }
    }

    /// The estimate of `tau_fp` at angle `q` with the current state, N m.
    pub fn estimate(&self, q: f64) -> f64 {
        self.inertia * (self.k1z * q + self.z[0])
    }

    /// Sets the state of rest at `q`: zero estimate, no transient. The next
    /// step starts from the first angle it is given.
    pub fn settle_at(&mut self, q: f64) {
        self.z = Vector2::new(-self.k1z * q, -self.k2z * q);
        self.last = None;
    }

    /// Restarts from rest at `q` (zero estimate) but keeps this tick's
    /// angle and applied input, so that the next step integrates on from
    /// them: used when arming, so the estimate never carries a stale state.
    pub fn restart_at(&mut self, q: f64) {
        self.z = Vector2::new(-self.k1z * q, -self.k2z * q);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const I: f64 = 6.301e-4;

    #[test]
    fn paper_gains_have_the_poles_of_the_notes() {
        let [(a, _), (b, _)] = ObserverConfig::default().poles();
        assert!((a + 1.0206).abs() < 1e-3, "{a}");
        assert!((b + 48.979).abs() < 1e-3, "{b}");
        assert!((a + b + 50.0).abs() < 1e-12 && (a * b - 50.0).abs() < 1e-9);
    }

    /// Drives a body of inertia I with a known torque and a known u, exactly
    /// integrated, and checks the estimate against the continuous transfer
    /// function's step response: 1 - (b e^{at} - a e^{bt}) / (b - a).
    #[test]
    fn observer_converges_to_constant_disturbance_with_the_notes_poles() {
        let config = ObserverConfig::default();
        let [(a, _), (b, _)] = config.poles();
        let dt = 1e-3;
        let tau = 0.003;
        let mut obs = DisturbanceObserver::new(&config, I, dt);
        // Body under a constant torque tau plus a u that cancels half of it:
        // q(t) = (tau + u) t^2 / (2 I). Exact at the samples.
        let u = -0.5 * tau;
        let mut worst: f64 = 0.0;
        for k in 0..=5000 {
            let t = k as f64 * dt;
            let q = (tau + u) * t * t / (2.0 * I);
            let hat = obs.step(q);
            obs.applied(u);
            let expected = tau * (1.0 - (b * (a * t).exp() - a * (b * t).exp()) / (b - a));
            worst = worst.max((hat - expected).abs());
        }
        assert!(worst < 1e-3 * tau, "worst deviation {worst}");
    }

    #[test]
    fn estimate_returns_to_zero_after_an_impulse() {
        let dt = 1e-3;
        let mut obs = DisturbanceObserver::new(&ObserverConfig::default(), I, dt);
        // A 20 ms torque pulse on a free body, then nothing: exact samples.
        let (tau, width) = (0.01, 0.02);
        let mut peak: f64 = 0.0;
        let mut last = 0.0;
        for k in 0..=8000 {
            let t = k as f64 * dt;
            let q = if t <= width {
                tau * t * t / (2.0 * I)
            } else {
                let (q1, w1) = (tau * width * width / (2.0 * I), tau * width / I);
                q1 + w1 * (t - width)
            };
            last = obs.step(q);
            obs.applied(0.0);
            peak = peak.max(last);
        }
        // The estimate is the pulse filtered by k1z / (s^2 + k2z s + k1z):
        // for a short pulse of area A, A times the impulse response's peak
        // k1z / (a - b) (e^{a t*} - e^{b t*}), t* = ln(b / a) / (a - b).
        let [(a, _), (b, _)] = ObserverConfig::default().poles();
        let t_star = (b / a).ln() / (a - b);
        let h_peak = 50.0 / (a - b) * ((a * t_star).exp() - (b * t_star).exp());
        let expected = tau * width * h_peak;
        assert!(
            (peak - expected).abs() < 0.02 * expected,
            "peak {peak} vs {expected}"
        );
        assert!(last.abs() < 1e-3 * peak, "after 8 s: {last}");
    }
}
