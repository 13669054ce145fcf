//! How fast the board's clock runs against the host's, from the samples'
//! timestamps.
//!
//! Each sample's offset, the host's time at reading it minus the board's
//! timestamp, is the clocks' true offset plus however late the sample was
//! read. The smallest offset of a second is the promptest read of it, so
//! comparing the smallest of each second with the smallest of the first
//! leaves out the delays (a late wake-up, a burst read after a stall) and
//! keeps the drift. Nothing here allocates.

use std::time::Instant;

/// A second of board time, us.
const WINDOW_US: u64 = 1_000_000;

/// The running estimate.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ClockEstimate {
    origin: Option<Instant>,
    last_timestamp: u32,
    /// Board time since the first sample, us (unwrapped).
    board_us: u64,
    /// The first second's smallest offset and the board time it was seen at.
    first: Option<(f64, u64)>,
    /// The current second's.
    window: (f64, u64),
    window_end: u64,
    ppm: f64,
}

impl ClockEstimate {
    pub(crate) const fn new() -> Self {
        Self {
            origin: None,
            last_timestamp: 0,
            board_us: 0,
            first: None,
            window: (f64::INFINITY, 0),
            window_end: WINDOW_US,
            ppm: 0.0,
        }
    }

    /// Takes one sample's timestamp, read at `now`.
    pub(crate) fn sample(&mut self, timestamp_us: u32, now: Instant) {
        let Some(origin) = self.origin else {
            *self = Self::new();
            self.origin = Some(now);
            self.last_timestamp = timestamp_us;
            return;
        };
        self.board_us += u64::from(timestamp_us.wrapping_sub(self.last_timestamp));
        self.last_timestamp = timestamp_us;
        let offset = now.duration_since(origin).as_secs_f64() * 1e6 - self.board_us as f64;
        if offset < self.window.0 {
            self.window = (offset, self.board_us);
        }
        if self.board_us >= self.window_end {
            match self.first {
                None => self.first = Some(self.window),
                Some((o0, b0)) => {
                    let (o1, b1) = self.window;
                    if b1 > b0 {
                        self.ppm = (o1 - o0) / (b1 - b0) as f64 * 1e6;
                    }
                }
            }
            self.window = (f64::INFINITY, 0);
            self.window_end = self.board_us + WINDOW_US;
        }
    }

    /// Positive: the board's periods are longer than it counts them. 0 until
    /// two seconds of samples.
    pub(crate) fn ppm(&self) -> f64 {
        self.ppm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn late_reads_do_not_bias_the_estimate() {
        // A board 500 ppm slow: a sample every 1.0005 ms of host time,
        // stamped 1 ms apart; one read in ten is 3 ms late, one in a
        // hundred 20 ms.
        let start = Instant::now();
        let mut c = ClockEstimate::new();
        for k in 0..5000u64 {
            let arrival = Duration::from_nanos(k * 1_000_500);
            let delay = match k {
                k if k % 100 == 7 => 20_000,
                k if k % 10 == 3 => 3_000,
                _ => 0,
            };
            c.sample(
                (k * 1000) as u32,
                start + arrival + Duration::from_micros(delay),
            );
        }
        assert!((c.ppm() - 500.0).abs() < 1.0, "{}", c.ppm());
    }

    #[test]
    fn the_timestamp_may_wrap() {
        let start = Instant::now();
        let mut c = ClockEstimate::new();
        for k in 0..3000u64 {
            let stamp = (u64::from(u32::MAX) - 500_000 + k * 1000) as u32;
            c.sample(stamp, start + Duration::from_micros(k * 1000));
        }
        assert!(c.ppm().abs() < 1.0, "{}", c.ppm());
    }
}
