//! The wait for the board to read a CLEAR_FAULT (docs/protocol.md, H11).
//!
//! The samples the board sent before it read the CLEAR_FAULT still carry
//! the trip bits it cleared: they were in flight, or queued on a loaded
//! link (QEMU's pty held back tens of them). The first sample the board
//! takes after reading it shows its trip cleared (B7, B5a): one with
//! neither trip bit, or one that drives (a board drives only with no trip
//! latched). Until that sample the host ignores the trip bits; from it on
//! they latch again. A board that still shows them after the host's bound
//! did not read the CLEAR_FAULT (lost on the wire): the bits latch again
//! and the operator clears again. Nothing here allocates.

use crate::protocol::{Sample, status};

/// A CLEAR_FAULT sent and not yet read by the board.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ClearWait {
    /// The newest sample when the CLEAR_FAULT went out.
    sent_after: Option<u32>,
    /// How many samples the board may number before it shows it read it.
    bound: u32,
}

/// What a sample says of a CLEAR_FAULT waited for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Cleared {
    /// Sent before the board read it: its trip bits are the old ones.
    InFlight,
    /// The board read it (this sample shows so), or it never will (the
    /// bound passed): this sample's trip bits count.
    Done,
}

impl ClearWait {
    /// A CLEAR_FAULT sent after sample `newest` (`None`: no sample yet),
    /// to be read within `bound` samples.
    pub(crate) fn new(newest: Option<u32>, bound: u32) -> Self {
        Self {
            sent_after: newest,
            bound,
        }
    }

    /// Judges a new sample of the board's.
    pub(crate) fn sample(&self, s: &Sample) -> Cleared {
        let trips = status::OVERCURRENT | status::WATCHDOG_TRIPPED;
        if s.status & trips == 0 || s.status & status::OUTPUT_ENABLED != 0 {
            return Cleared::Done;
        }
        // Numbered since the CLEAR_FAULT went out (a sample of a new
        // session, numbered from 0, counts as the first).
        let since = self
            .sent_after
            .map_or(u32::MAX, |n| s.seq.wrapping_sub(n))
            .min(s.seq.wrapping_add(1));
        if since > self.bound {
            Cleared::Done
        } else {
            Cleared::InFlight
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(seq: u32, status: u16) -> Sample {
        Sample {
            seq,
            timestamp_us: seq * 1000,
            encoder: 0,
            adc: [0; 4],
            status,
        }
    }

    #[test]
    fn trip_bits_in_flight_are_ignored_until_the_board_shows_it_cleared_or_the_bound_passes() {
        let wait = ClearWait::new(Some(100), 1000);
        let tripped = status::WATCHDOG_TRIPPED;
        assert_eq!(wait.sample(&sample(101, tripped)), Cleared::InFlight);
        assert_eq!(wait.sample(&sample(1100, tripped)), Cleared::InFlight);
        assert_eq!(wait.sample(&sample(1101, tripped)), Cleared::Done);
        assert_eq!(wait.sample(&sample(150, 0)), Cleared::Done);
        assert_eq!(
            wait.sample(&sample(150, status::ADC_OVERRANGE)),
            Cleared::Done
        );
        assert_eq!(
            wait.sample(&sample(150, tripped | status::OUTPUT_ENABLED)),
            Cleared::Done
        );
        // A new session's samples (seq from 0) are counted from its start.
        assert_eq!(wait.sample(&sample(3, tripped)), Cleared::InFlight);
        assert_eq!(
            ClearWait::new(None, 10).sample(&sample(11, tripped)),
            Cleared::Done
        );
    }
}
