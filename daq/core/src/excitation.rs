//! The identification excitation (`[excitation]`, command `excite`): a
//! seeded pseudo-random binary sequence of known amplitude added to the
//! voltage while the rig balances, so that `daq-ident` can fit Eq. 12 from
//! the record (docs/identification.md says what it separates).
//!
//! The sequence is a maximal-length 31-bit LFSR (`x^31 + x^28 + 1`) started
//! from the seed: the same configuration gives the same sequence, tick for
//! tick, from every start. Each bit holds `+amplitude_v` or `-amplitude_v`
//! for `bit_ticks` ticks. It runs inside the 1 kHz tick: no allocation, no
//! lock, a few integer operations a tick.
//!
//! ```
//! use daq_core::excitation::{Excitation, ExcitationConfig};
//!
//! let config = ExcitationConfig::default();
//! let mut e = Excitation::new(&config, 1000.0);
//! assert_eq!(e.volts(), 0.0); // not started
//! e.start();
//! assert_eq!(e.volts().abs(), config.amplitude_v);
//! ```

use serde::{Deserialize, Serialize};

use crate::check::{ConfigError, readable};

/// The excitation's settings (`[excitation]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExcitationConfig {
    /// Each bit's voltage, V (added to, not replacing, the controller's).
    pub amplitude_v: f64,
    /// How long each bit of the sequence is held, ticks.
    pub bit_ticks: u32,
    /// How long the excitation runs once started, s; it then ends itself.
    pub duration_s: f64,
    /// The sequence's seed.
    pub seed: u64,
    /// Start it once, on the first tick the rig balances (for unattended
    /// identification runs; a fault or disarm ends it and nothing restarts
    /// it).
    pub at_start: bool,
}

impl Default for ExcitationConfig {
    fn default() -> Self {
        Self {
            amplitude_v: 3.0,
            bit_ticks: 20,
            duration_s: 20.0,
            seed: 1,
            at_start: false,
        }
    }
}

/// The largest share of `control.v_max` the excitation may take: the
/// controller keeps three quarters of the voltage to hold the body.
pub const AMPLITUDE_SHARE_MAX: f64 = 0.25;

/// The longest bit, s: longer bits put the excitation's power below 2.5 Hz,
/// where the closed loop cancels it and the body barely moves.
pub const BIT_MAX_S: f64 = 0.2;

/// The longest run, s: ten minutes (600 000 ticks at 1 kHz) is already
/// 100 times what the fit needs; more is several records.
pub const DURATION_MAX_S: f64 = 600.0;

impl ExcitationConfig {
    /// Checks each value's range for a loop at `rate_hz` whose voltage is
    /// limited to `v_max`.
    pub fn validate(&self, rate_hz: f64, v_max: f64) -> Result<(), ConfigError> {
        let top = AMPLITUDE_SHARE_MAX * v_max;
        ConfigError::range(
            "excitation.amplitude_v",
            self.amplitude_v.is_finite() && self.amplitude_v > 0.0 && self.amplitude_v <= top,
            &format!(
                "a voltage above 0 and at most {} V (a quarter of control.v_max = {} V: the controller keeps three quarters to hold the body, and the supervisor's limits stay in force)",
                readable(top),
                readable(v_max)
            ),
            self.amplitude_v,
        )?;
        let most = crate::plant::ticks_within(BIT_MAX_S, rate_hz);
        ConfigError::range(
            "excitation.bit_ticks",
            (1..=most).contains(&self.bit_ticks),
            &format!(
                "1 to {most} ticks ({} ms at loop.rate_hz = {}: longer bits put the excitation below 2.5 Hz, where the closed loop cancels it)",
                BIT_MAX_S * 1e3,
                readable(rate_hz)
            ),
            self.bit_ticks,
        )?;
        let least = 100.0 * f64::from(self.bit_ticks) / rate_hz;
        ConfigError::range(
            "excitation.duration_s",
            self.duration_s.is_finite()
                && self.duration_s >= least
                && self.duration_s <= DURATION_MAX_S,
            &format!(
                "{} to {} s (at least 100 bits of the sequence, so that it excites every parameter; at most ten minutes, 100 times what the fit needs)",
                readable(least),
                readable(DURATION_MAX_S)
            ),
            self.duration_s,
        )
    }
}

/// The excitation's state in the loop.
#[derive(Debug, Clone)]
pub struct Excitation {
    amplitude: f64,
    bit_ticks: u32,
    duration_ticks: u64,
    seed_state: u32,
    lfsr: u32,
    level: f64,
    in_bit: u32,
    left: u64,
    started: bool,
}

impl Excitation {
    /// The excitation `config` describes, for a loop at `rate_hz`; not
    /// running.
    pub fn new(config: &ExcitationConfig, rate_hz: f64) -> Self {
        // A 31-bit LFSR state that is never zero, from any seed, mixed
        // (splitmix64) so that neighbouring seeds do not start in a run of
        // zeros.
        let mut z = config.seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        let seed_state = (z % 0x7FFF_FFFF) as u32 + 1;
        Self {
            amplitude: config.amplitude_v,
            bit_ticks: config.bit_ticks.max(1),
            duration_ticks: (config.duration_s * rate_hz).round() as u64,
            seed_state,
            lfsr: seed_state,
            level: 0.0,
            in_bit: 0,
            left: 0,
            started: false,
        }
    }

    /// Starts the sequence from its seed, for the configured duration.
    pub fn start(&mut self) {
        self.lfsr = self.seed_state;
        self.in_bit = 0;
        self.left = self.duration_ticks;
        self.started = true;
    }

    /// Ends it now (a fault, a disarm, the operator).
    pub fn stop(&mut self) {
        self.left = 0;
    }

    /// Whether it is running.
    pub fn running(&self) -> bool {
        self.left > 0
    }

    /// Whether it has been started since the daemon started.
    pub fn ever_started(&self) -> bool {
        self.started
    }

    /// This tick's voltage, V (0 when not running); moves the sequence on
    /// by one tick and ends it after its duration.
    pub fn volts(&mut self) -> f64 {
        if self.left == 0 {
            return 0.0;
        }
        if self.in_bit == 0 {
            let bit = ((self.lfsr >> 30) ^ (self.lfsr >> 27)) & 1;
            self.lfsr = ((self.lfsr << 1) | bit) & 0x7FFF_FFFF;
            self.level = if bit == 1 {
                self.amplitude
            } else {
                -self.amplitude
            };
        }
        self.in_bit = (self.in_bit + 1) % self.bit_ticks;
        self.left -= 1;
        self.level
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sequence(config: &ExcitationConfig, ticks: usize) -> Vec<f64> {
        let mut e = Excitation::new(config, 1000.0);
        e.start();
        (0..ticks).map(|_| e.volts()).collect()
    }

    #[test]
    fn the_sequence_is_known_from_its_seed_and_balanced() {
        let config = ExcitationConfig::default();
        let a = sequence(&config, 20_000);
        assert_eq!(a, sequence(&config, 20_000), "same seed, same sequence");
        let other = sequence(&ExcitationConfig { seed: 2, ..config }, 20_000);
        assert_ne!(a, other);
        // Held for bit_ticks, +-amplitude, about as often up as down.
        assert!(a.chunks(20).all(|bit| bit.iter().all(|v| *v == bit[0])));
        assert!(a.iter().all(|v| v.abs() == config.amplitude_v));
        let mean = a.iter().sum::<f64>() / a.len() as f64;
        assert!(mean.abs() < 0.15 * config.amplitude_v, "mean {mean}");
    }

    #[test]
    fn it_ends_after_its_duration_or_when_stopped_and_never_restarts_itself() {
        let config = ExcitationConfig {
            duration_s: 2.0,
            ..ExcitationConfig::default()
        };
        let mut e = Excitation::new(&config, 1000.0);
        assert!(!e.ever_started());
        e.start();
        let driven = (0..3000).filter(|_| e.volts() != 0.0).count();
        assert_eq!(driven, 2000);
        assert!(!e.running());
        e.start();
        e.volts();
        e.stop();
        assert_eq!(e.volts(), 0.0);
        assert!(e.ever_started());
    }

    #[test]
    fn each_setting_has_its_range() {
        let ok = ExcitationConfig::default();
        ok.validate(1000.0, 24.0).unwrap();
        let e = ExcitationConfig {
            amplitude_v: 7.0,
            ..ok
        }
        .validate(1000.0, 24.0)
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("excitation.amplitude_v: expected a voltage above 0 and at most 6 V"),
            "{e}"
        );
        assert!(e.ends_with("got 7"), "{e}");
        let e = ExcitationConfig { bit_ticks: 0, ..ok }
            .validate(1000.0, 24.0)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("excitation.bit_ticks: expected 1 to 200 ticks"),
            "{e}"
        );
        let e = ExcitationConfig {
            duration_s: 1.0,
            ..ok
        }
        .validate(1000.0, 24.0)
        .unwrap_err()
        .to_string();
        assert!(
            e.starts_with("excitation.duration_s: expected 2 to 600 s"),
            "{e}"
        );
    }
}
