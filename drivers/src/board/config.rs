//! What a board announces and the limits it applies.

use crate::protocol::PROTOCOL_VERSION;

/// A board's fixed settings: what its BOARD_HELLO announces and the limits
/// it applies. Checked by [`BoardConfig::check`] (and
/// [`Board::new`](super::Board::new)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardConfig {
    /// Serial number announced.
    pub board_id: u32,
    /// The sample clock, Hz: the rate at which the caller steps
    /// [`Board::period`](super::Board::period).
    pub sample_rate_hz: u16,
    /// Full-scale duty, 1 to 32767.
    pub pwm_max: u16,
    /// The protocol version spoken (another than [`PROTOCOL_VERSION`]
    /// makes a board of another version, for tests).
    pub protocol_version: u16,
    /// The shortest watchdog applied, ms (B9: a request below it, 0
    /// included, is clamped up to it); at least 1.
    pub watchdog_min_ms: u16,
    /// The longest watchdog applied, ms; at least `watchdog_min_ms`.
    pub watchdog_max_ms: u16,
    /// The bridge's current limit, mA (B8); `None`: none checked by the
    /// board logic (a hardware comparator may still call
    /// [`Board::trip_overcurrent`](super::Board::trip_overcurrent)).
    pub current_limit_ma: Option<u32>,
    /// The cell ADC's resolution, bits (2 to 32): a reading at its rail
    /// sets `ADC_OVERRANGE`.
    pub adc_bits: u8,
}

impl Default for BoardConfig {
    /// The emulator's board: id 0x5eed0001, 1 kHz, `pwm_max` 4095,
    /// watchdog 1-100 ms, 16-bit cells, no current limit.
    fn default() -> Self {
        Self {
            board_id: 0x5EED_0001,
            sample_rate_hz: 1000,
            pwm_max: 4095,
            protocol_version: PROTOCOL_VERSION,
            watchdog_min_ms: 1,
            watchdog_max_ms: 100,
            current_limit_ma: None,
            adc_bits: 16,
        }
    }
}

/// A [`BoardConfig`] field out of its range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConfigError {
    /// The field.
    pub field: &'static str,
    /// What it must be.
    pub expected: &'static str,
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: expected {}", self.field, self.expected)
    }
}

impl BoardConfig {
    /// Checks every field's range; the error names the first one out.
    pub const fn check(&self) -> Result<(), ConfigError> {
        if self.sample_rate_hz == 0 {
            return Err(ConfigError {
                field: "sample_rate_hz",
                expected: "1 to 65535 Hz",
            });
        }
        if self.pwm_max == 0 || self.pwm_max > i16::MAX as u16 {
            return Err(ConfigError {
                field: "pwm_max",
                expected: "1 to 32767",
            });
        }
        if self.watchdog_min_ms == 0 {
            return Err(ConfigError {
                field: "watchdog_min_ms",
                expected: "1 to 65535 ms (B9: no board runs without a watchdog)",
            });
        }
        if self.watchdog_max_ms < self.watchdog_min_ms {
            return Err(ConfigError {
                field: "watchdog_max_ms",
                expected: "at least watchdog_min_ms",
            });
        }
        if self.adc_bits < 2 || self.adc_bits > 32 {
            return Err(ConfigError {
                field: "adc_bits",
                expected: "2 to 32 bits",
            });
        }
        Ok(())
    }

    /// The watchdog applied for a request of `asked_ms` (B9).
    pub const fn applied_watchdog_ms(&self, asked_ms: u16) -> u16 {
        if asked_ms < self.watchdog_min_ms {
            self.watchdog_min_ms
        } else if asked_ms > self.watchdog_max_ms {
            self.watchdog_max_ms
        } else {
            asked_ms
        }
    }

    /// `watchdog_ms` in sample periods: the first whole number of periods
    /// at least that long (at least one).
    pub(super) const fn watchdog_periods(&self, watchdog_ms: u16) -> u64 {
        let p = (watchdog_ms as u64 * self.sample_rate_hz as u64).div_ceil(1000);
        if p == 0 { 1 } else { p }
    }

    /// Whether a reading sits at the ADC's rail.
    pub(super) const fn at_rail(&self, adc: i32) -> bool {
        let rail = 1i64 << (self.adc_bits - 1);
        adc as i64 >= rail - 1 || adc as i64 <= -rail
    }
}
