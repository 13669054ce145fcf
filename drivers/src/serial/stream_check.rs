//! Whether a board's sample stream keeps its own rules (docs/protocol.md):
//! `seq` goes up by one a sample, and the board's timestamps advance by its
//! announced period a sample. A stream that breaks them is a board that
//! reset without a hello, or one whose clock or rate is not what its hello
//! said: the loop would control with the wrong period, or count billions
//! of samples lost and go on. Nothing here allocates.
//!
//! What is judged, and why these bounds:
//! - `seq` going back (a step of more than half the counter's range): a
//!   board reset, or a stream that is not one board's. A repeat of the
//!   newest sample is not news and is left out before this check.
//! - A jump of more periods than the board's own clock says passed (its
//!   timestamps), with 10 % and two periods to spare: a gap is lost
//!   samples only when the time for them passed.
//! - Over each second of board time, the board's clock advancing less than
//!   90 % of the announced period per numbered sample: more samples a
//!   second than the hello announced (1500 for an announced 1000 gives
//!   67 %), or a clock that stands still. A board that falls behind its
//!   period instead (fewer samples) is what a stalled host or board shows
//!   too, and the host's own deadlines judge that (missing samples, the
//!   timing fault).

/// A second of board time, us.
const WINDOW_US: u64 = 1_000_000;
/// The least board time per numbered sample, in announced periods, over a
/// window.
const SLOWEST_CLOCK: f64 = 0.9;

/// The check's running state for one session.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct StreamCheck {
    board_us: u64,
    periods: u64,
}

/// What the stream did wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Broken {
    /// `seq` went back.
    Back,
    /// More samples skipped than the board's clock allows.
    Jump,
    /// More samples per board second than the announced rate.
    Fast,
}

impl StreamCheck {
    /// Takes the step from one sample to the next: `gap` numbers (1 for
    /// consecutive samples, never 0) over `elapsed_us` of board time, at
    /// an announced period of `period_us`.
    pub(crate) fn step(&mut self, gap: u32, elapsed_us: u32, period_us: f64) -> Result<(), Broken> {
        if gap >= u32::MAX / 2 {
            return Err(Broken::Back);
        }
        if f64::from(gap) > f64::from(elapsed_us) / period_us * 1.1 + 2.0 {
            return Err(Broken::Jump);
        }
        self.board_us += u64::from(elapsed_us);
        self.periods += u64::from(gap);
        // A window ends at a second of board time, or of numbered periods
        // (a clock that stands still never reaches the first).
        if self.board_us >= WINDOW_US || self.periods as f64 * period_us >= WINDOW_US as f64 {
            let ratio = self.board_us as f64 / (self.periods as f64 * period_us);
            *self = Self::default();
            if ratio < SLOWEST_CLOCK {
                return Err(Broken::Fast);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(steps: impl Iterator<Item = (u32, u32)>) -> Result<(), Broken> {
        let mut c = StreamCheck::default();
        for (gap, us) in steps {
            c.step(gap, us, 1000.0)?;
        }
        Ok(())
    }

    #[test]
    fn a_board_true_to_its_hello_passes_with_jitter_stalls_and_lost_samples() {
        // Timestamps 1 ms apart with 300 us of jitter, a 50 ms stall that
        // skipped its periods, and a few samples lost on the wire.
        let steps = (0..10_000u32).map(|k| match k % 1000 {
            500 => (1, 50_000),
            700 => (4, 4_000),
            _ if k % 2 == 0 => (1, 700),
            _ => (1, 1_300),
        });
        assert_eq!(run(steps), Ok(()));
    }

    #[test]
    fn going_back_jumping_ahead_or_sampling_too_fast_is_named() {
        assert_eq!(
            run([(1, 1000), (u32::MAX - 5, 1000)].into_iter()),
            Err(Broken::Back)
        );
        assert_eq!(
            run([(1, 1000), (2_000_000_000, 1000)].into_iter()),
            Err(Broken::Jump)
        );
        // 1500 samples a second, stamped truly: 667 us apart.
        assert_eq!(run((0..2000).map(|_| (1, 667))), Err(Broken::Fast));
        // A clock that stands still.
        assert_eq!(run((0..2000).map(|_| (1, 0))), Err(Broken::Fast));
    }
}
