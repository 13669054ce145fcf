//! The zero-phase low-pass filter and the derivatives the identification
//! takes from the quantised angle: a second-order Butterworth run forwards
//! and then backwards (no lag at any frequency, the magnitude squared), and
//! central differences of what it gives.
//!
//! The same filter is applied once to every signal of a regression (the
//! voltage as well as each function of the angle), so that no term is
//! delayed or attenuated against another.

/// A second-order Butterworth low-pass section (bilinear transform).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass {
    b: [f64; 3],
    a: [f64; 2],
}

impl LowPass {
    /// Cut-off `cutoff_hz` at sample rate `rate_hz` (the cut-off must lie
    /// below half the rate).
    pub fn new(cutoff_hz: f64, rate_hz: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
        }
    }

    fn run(&self, x: &[f64]) -> Vec<f64> {
        let mut y = Vec::with_capacity(x.len());
        // Started at rest on the first sample: no step at the start.
        let (mut x1, mut x2) = (x[0], x[0]);
        let (mut y1, mut y2) = (x[0], x[0]);
        for &x0 in x {
            let y0 =
                self.b[0] * x0 + self.b[1] * x1 + self.b[2] * x2 - self.a[0] * y1 - self.a[1] * y2;
            (x2, x1, y2, y1) = (x1, x0, y1, y0);
            y.push(y0);
        }
        y
    }

    /// `x` filtered forwards and backwards (zero phase), its ends padded by
    /// odd reflection so that the filter's start-up does not bend them.
    pub fn zero_phase(&self, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        if n < 2 {
            return x.to_vec();
        }
        let pad = (n - 1).min(300);
        let mut padded = Vec::with_capacity(n + 2 * pad);
        padded.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
        padded.extend_from_slice(x);
        padded.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
        let mut y = self.run(&padded);
        y.reverse();
        let mut y = self.run(&y);
        y.reverse();
        y[pad..pad + n].to_vec()
    }
}

/// The first derivative of `x` sampled every `dt`, by central differences
/// (one-sided at the ends).
pub fn derivative(x: &[f64], dt: f64) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|k| match k {
            _ if n < 2 => 0.0,
            0 => (x[1] - x[0]) / dt,
            k if k == n - 1 => (x[k] - x[k - 1]) / dt,
            k => (x[k + 1] - x[k - 1]) / (2.0 * dt),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slow_sine_passes_without_lag_and_fast_noise_is_removed() {
        let rate = 1000.0;
        let f = LowPass::new(20.0, rate);
        let t: Vec<f64> = (0..4000).map(|k| k as f64 / rate).collect();
        let slow: Vec<f64> = t
            .iter()
            .map(|t| (std::f64::consts::TAU * 2.0 * t).sin())
            .collect();
        let noisy: Vec<f64> = slow
            .iter()
            .enumerate()
            .map(|(k, s)| s + if k % 2 == 0 { 0.1 } else { -0.1 })
            .collect();
        let y = f.zero_phase(&noisy);
        let worst = y[100..3900]
            .iter()
            .zip(&slow[100..3900])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        // 2 Hz through a 20 Hz zero-phase Butterworth: no lag, gain
        // 1 - 1e-4; the 500 Hz square noise is gone (away from the ends,
        // where the reflected padding carries it in).
        assert!(worst < 2e-3, "worst {worst}");
        let d = derivative(&y, 1.0 / rate);
        let expected = std::f64::consts::TAU * 2.0;
        assert!((d[1000] - expected * (std::f64::consts::TAU * 2.0 * t[1000]).cos()).abs() < 0.05);
    }
}
