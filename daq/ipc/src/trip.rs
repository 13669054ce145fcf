//! The trip cause as the health report carries it: the supervisor's
//! [`TripCause`] into and out of [`Health`]'s `trip_*` fields.

use daq_core::supervisor::TripCause;

use crate::Health;

/// [`TripCause`] to and from the health report (`Health::trip_*`).
pub trait TripCauseInHealth {
    /// The cause as the health report carries it.
    fn from_health(h: &Health) -> Self;
    /// Puts the cause into a health report.
    fn write_to(&self, h: &mut Health);
}

impl TripCauseInHealth for TripCause {
    fn from_health(h: &Health) -> Self {
        Self {
            bits: h.trip_bits,
            tick_seq: h.trip_tick_seq,
            q: h.trip_q,
            qd: h.trip_qd,
            misses: h.trip_misses,
            sensor_fails: h.trip_sensor_fails,
            zmp_ticks: h.trip_zmp_ticks,
            longest_stall_ns: h.trip_longest_stall_ns,
            board: h.trip_board as u8,
        }
    }

    fn write_to(&self, h: &mut Health) {
        h.trip_bits = self.bits;
        h.trip_tick_seq = self.tick_seq;
        h.trip_q = self.q;
        h.trip_qd = self.qd;
        h.trip_misses = self.misses;
        h.trip_sensor_fails = self.sensor_fails;
        h.trip_zmp_ticks = self.zmp_ticks;
        h.trip_longest_stall_ns = self.longest_stall_ns;
        h.trip_board = u32::from(self.board);
    }
}

#[cfg(test)]
mod tests {
    use daq_core::supervisor::fault;

    use super::*;

    #[test]
    fn the_health_report_carries_the_cause_whole() {
        let cause = TripCause {
            bits: fault::TIMING | fault::SENSOR,
            tick_seq: 4200,
            q: 0.1,
            qd: -0.2,
            misses: 9,
            sensor_fails: 3,
            zmp_ticks: 1,
            longest_stall_ns: 8_500_000,
            board: drivers::BoardFaults::WATCHDOG.bits(),
        };
        let mut h = Health::default();
        cause.write_to(&mut h);
        assert_eq!(TripCause::from_health(&h), cause);
    }
}
