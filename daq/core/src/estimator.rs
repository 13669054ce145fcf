//! From encoder counts to the angle and a filtered rate.
//!
//! The angle is the unwrapped count times the angle of a count. The rate is
//! the backward difference of the angle, low-passed by a first-order filter
//! (the paper differentiates q numerically; raw, one count per tick is
//! already 1.57 rad/s at 1 kHz, so the filter is not optional).

use serde::{Deserialize, Serialize};

use crate::check::ConfigError;

/// Estimator settings (`[estimator]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Encoder counts per revolution after quadrature decoding.
    pub counts_per_rev: u32,
    /// Corner frequency of the rate filter, Hz.
    pub velocity_cutoff_hz: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            counts_per_rev: 4000,
            velocity_cutoff_hz: 50.0,
        }
    }
}

impl EstimatorConfig {
    /// Checks the ranges against the tick period `dt`.
    pub fn validate(&self, dt: f64) -> Result<(), ConfigError> {
        ConfigError::range(
            "estimator.counts_per_rev",
            (4..=COUNTS_PER_REV_MAX).contains(&self.counts_per_rev),
            &format!(
                "4 to {COUNTS_PER_REV_MAX} counts (one line decoded x4, to a 1000000-line encoder decoded x4, the finest the mock simulates)"
            ),
            self.counts_per_rev,
        )?;
        let nyquist = 0.5 / dt;
        ConfigError::range(
            "estimator.velocity_cutoff_hz",
            self.velocity_cutoff_hz >= 1.0 && self.velocity_cutoff_hz < nyquist,
            &format!(
                "a frequency from 1 Hz to below half the loop rate, {} Hz (under 1 Hz the rate lags the body's own 1.3 Hz closed-loop motion, and the damping turns against it; at half the loop rate nothing is filtered)",
                crate::check::readable(nyquist)
            ),
            self.velocity_cutoff_hz,
        )
    }
}

/// The finest encoder, counts a revolution: 1000000 lines decoded x4.
pub const COUNTS_PER_REV_MAX: u32 = 4_000_000;

/// Angle and rate from the encoder, one tick at a time.
#[derive(Debug, Clone)]
pub struct AngleEstimator {
    rad_per_count: f64,
    dt: f64,
    alpha: f64,
    last_raw: Option<i32>,
    counts: i64,
    zero: i64,
    q: f64,
    qd: f64,
}

impl AngleEstimator {
    /// An estimator for tick period `dt`, s.
    pub fn new(config: &EstimatorConfig, dt: f64) -> Self {
        Self {
            rad_per_count: std::f64::consts::TAU / f64::from(config.counts_per_rev),
            dt,
            alpha: 1.0 - (-std::f64::consts::TAU * config.velocity_cutoff_hz * dt).exp(),
            last_raw: None,
            counts: 0,
            zero: 0,
            q: 0.0,
            qd: 0.0,
        }
    }

    /// Takes this tick's raw 32-bit counter value; returns `(q, qd)`.
    pub fn step(&mut self, raw: i32) -> (f64, f64) {
        match self.last_raw {
            None => {
                self.counts = i64::from(raw);
                self.q = self.angle();
                self.qd = 0.0;
            }
            Some(last) => {
                self.counts += i64::from(raw.wrapping_sub(last));
                let q = self.angle();
                let raw_rate = (q - self.q) / self.dt;
                self.qd += self.alpha * (raw_rate - self.qd);
                self.q = q;
            }
        }
        self.last_raw = Some(raw);
        (self.q, self.qd)
    }

    fn angle(&self) -> f64 {
        (self.counts - self.zero) as f64 * self.rad_per_count
    }

    /// Makes the current position the new zero (the body held upright).
    pub fn zero_here(&mut self) {
        self.zero = self.counts;
        self.q = 0.0;
    }

    /// The unwrapped count since start.
    pub fn counts(&self) -> i64 {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counter_wrap_is_unwrapped() {
        let mut e = AngleEstimator::new(&EstimatorConfig::default(), 1e-3);
        e.step(i32::MAX - 1);
        e.step(i32::MIN + 1); // three counts on, across the wrap
        assert_eq!(e.counts(), i64::from(i32::MAX) + 2);
    }

    #[test]
    fn rate_converges_to_a_constant_slope() {
        let config = EstimatorConfig::default();
        let mut e = AngleEstimator::new(&config, 1e-3);
        // 2 rad/s: 4000 / 2 pi * 2 = 1273 counts per second.
        // The count steps by one or two each tick; the filter averages them.
        let mut mean = 0.0;
        for k in 0..1000 {
            let counts = (2.0 * k as f64 * 1e-3 * 4000.0 / std::f64::consts::TAU).floor();
            let qd = e.step(counts as i32).1;
            if k >= 500 {
                mean += qd / 500.0;
            }
        }
        assert!((mean - 2.0).abs() < 0.01, "{mean}");
    }
}
