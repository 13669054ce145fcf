//! Faults on the wire: bit flips, garbage bursts and dropped frames, each
//! at a configured rate, from a seeded generator.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What the wire does to the bytes (`daq-board-sim --flip-rate ...`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireFaults {
    /// Probability that a byte has one bit flipped, each direction.
    pub bit_flip_rate: f64,
    /// Bursts of random bytes between frames, per second (each 1 to 40
    /// bytes, then a `0x00`, so that a burst costs no frame).
    pub garbage_per_s: f64,
    /// Probability that a sample frame is not sent at all.
    pub drop_rate: f64,
    /// Seed of the fault generator.
    pub seed: u64,
}

impl Default for WireFaults {
    fn default() -> Self {
        Self {
            bit_flip_rate: 0.0,
            garbage_per_s: 0.0,
            drop_rate: 0.0,
            seed: 7,
        }
    }
}

impl WireFaults {
    /// Checks the rates; the message names the option.
    pub fn validate(&self) -> Result<(), String> {
        for (name, rate) in [
            ("bit_flip_rate", self.bit_flip_rate),
            ("drop_rate", self.drop_rate),
        ] {
            if !(0.0..=1.0).contains(&rate) {
                return Err(format!(
                    "{name}: expected a probability from 0 to 1, got {rate}"
                ));
            }
        }
        if !(self.garbage_per_s.is_finite() && self.garbage_per_s >= 0.0) {
            return Err(format!(
                "garbage_per_s: expected a rate >= 0 per second, got {}",
                self.garbage_per_s
            ));
        }
        Ok(())
    }
}

/// The wire's fault generator.
pub(crate) struct Wire {
    faults: WireFaults,
    rng: ChaCha8Rng,
}

impl Wire {
    pub(crate) fn new(faults: WireFaults) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(faults.seed),
            faults,
        }
    }

    /// Flips bits in `bytes` at the configured rate; returns how many bytes
    /// were hit and whether the last one (a frame's delimiter) was.
    pub(crate) fn flip(&mut self, bytes: &mut [u8]) -> (usize, bool) {
        let rate = self.faults.bit_flip_rate;
        if rate <= 0.0 {
            return (0, false);
        }
        let mut hit = 0;
        let mut last = false;
        let n = bytes.len();
        for (i, b) in bytes.iter_mut().enumerate() {
            if self.rng.random_bool(rate) {
                *b ^= 1 << self.rng.random_range(0..8);
                hit += 1;
                last = i + 1 == n;
            }
        }
        (hit, last)
    }

    /// Whether this sample frame is dropped.
    pub(crate) fn drop_frame(&mut self) -> bool {
        self.faults.drop_rate > 0.0 && self.rng.random_bool(self.faults.drop_rate)
    }

    /// A garbage burst for this period of `period_s`, if one falls in it:
    /// its length, written into `out` (which holds at least 41 bytes).
    pub(crate) fn garbage(&mut self, period_s: f64, out: &mut [u8]) -> usize {
        let p = (self.faults.garbage_per_s * period_s).min(1.0);
        if p <= 0.0 || !self.rng.random_bool(p) {
            return 0;
        }
        let n = self.rng.random_range(1..=40usize);
        self.rng.fill(&mut out[..n]);
        out[n] = 0;
        n + 1
    }
}
