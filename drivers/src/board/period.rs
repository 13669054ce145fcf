//! One sample period: the watchdog (B6), the current limit (B8), the
//! sensors' failures (FAULT 3, 4) and the sample (B4, status bits).

use super::hal::{Event, Hal, Outbox};
use super::state::Board;
use crate::CELL_COUNT;
use crate::protocol::{Message, Sample, fault_code, status};

impl Board {
    /// The sample instant: the caller's timer calls it once per period
    /// (`1 / sample_rate_hz`), with every byte received before the instant
    /// already given to [`Board::on_bytes`]. In this order: the watchdog
    /// opens the bridge if no fresh COMMAND came for its time while it
    /// drives (FAULT 2), the current limit is checked (FAULT 1), and in a
    /// session the sample is taken and sent (a sensor failure reported
    /// before it).
    pub fn period(&mut self, hal: &mut impl Hal, out: &mut impl Outbox) {
        self.check_watchdog(hal, out);
        if let Some(limit) = self.config.current_limit_ma {
            let current_ma = hal.current_ma();
            if current_ma > limit {
                self.trip_overcurrent(current_ma, hal, out);
            }
        }
        self.periods += 1;
        if self.session {
            self.sample(hal, out);
        }
    }

    /// B6: while the bridge drives, the first sample instant
    /// `watchdog_periods` after the last fresh COMMAND's period (at least
    /// `watchdog_ms` after it, less than a period more) opens it.
    fn check_watchdog(&mut self, hal: &mut impl Hal, out: &mut impl Outbox) {
        let waited = self.periods - self.last_fed;
        if !self.driving || waited < self.watchdog_periods {
            return;
        }
        let since_ms = (waited * 1000 / u64::from(self.config.sample_rate_hz)) as u32;
        self.stop_driving(hal);
        self.trips |= status::WATCHDOG_TRIPPED;
        out.event(Event::WatchdogTripped { since_ms });
        self.report(fault_code::WATCHDOG, since_ms, out);
    }

    /// Takes this period's sample and sends it.
    fn sample(&mut self, hal: &mut impl Hal, out: &mut impl Outbox) {
        let encoder = hal.count();
        let mut adc = [0i32; CELL_COUNT];
        let cells = hal.read(&mut adc);
        let failed = match (encoder, cells) {
            (Err(_), _) => Some(fault_code::ENCODER),
            (_, Err(_)) => Some(fault_code::ADC),
            _ => None,
        };
        self.report_sensor(failed, out);
        let mut bits = self.trips | core::mem::take(&mut self.pulse_status);
        if self.driving {
            bits |= status::OUTPUT_ENABLED;
        }
        if adc.iter().any(|&a| self.config.at_rail(a)) {
            bits |= status::ADC_OVERRANGE;
        }
        if self.unsent {
            bits |= status::SAMPLES_DROPPED;
        }
        let sample = Sample {
            seq: self.seq,
            timestamp_us: hal.now_us(),
            encoder: encoder.unwrap_or(0),
            adc,
            status: bits,
        };
        self.newest = Some(self.seq);
        self.seq = self.seq.wrapping_add(1);
        self.unsent = !self.send(&Message::Sample(sample), out);
    }

    /// FAULT 3 or 4: when the failure begins, with the first sample after
    /// a CLEAR_FAULT or a new session while it lasts, and every 100 ms
    /// while it lasts (a report the wire lost is not the last word).
    fn report_sensor(&mut self, failed: Option<u16>, out: &mut impl Outbox) {
        let Some(code) = failed else {
            self.sensor_reported = None;
            return;
        };
        let every = (u64::from(self.config.sample_rate_hz) / 10).max(1);
        let due = match self.sensor_reported {
            Some((last, at)) => last != code || self.periods - at >= every,
            None => true,
        };
        if due {
            self.report(code, 0, out);
            self.sensor_reported = Some((code, self.periods));
        }
    }
}
