//! SysTick as the board's sample clock: one interrupt per millisecond from
//! the 12.5 MHz core clock of QEMU's lm3s6965evb, the core asleep in WFI
//! between (QEMU keeps 970-1000 ticks per wall second that way, and drops
//! late ticks when the guest busy-polls).

use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;

/// The core clock, Hz.
const CORE_HZ: u32 = 12_500_000;
/// The sample rate, Hz.
pub const RATE_HZ: u32 = 1000;
/// The sample period, us.
const PERIOD_US: u32 = 1_000_000 / RATE_HZ;
const RELOAD: u32 = CORE_HZ / RATE_HZ - 1;

/// Ticks the SysTick exception counted and the main loop has not taken.
static PENDING: AtomicU32 = AtomicU32::new(0);

/// The SysTick exception's work.
pub fn on_tick() {
    PENDING.fetch_add(1, Ordering::Release);
}

/// At most this many late periods are caught up at once (a guest held
/// off its CPU for longer loses the rest, as a board whose loop overran).
const CATCH_UP: u32 = 20;

/// The running sample clock. Its time is the sample instants': each
/// period taken advances it by one period, so that a sample's timestamp
/// is its tick's instant even when the period is taken late (QEMU's
/// guest, held off the host's CPU, takes several ticks at once).
pub struct SampleClock {
    _syst: SYST,
    instant_us: u32,
}

impl SampleClock {
    /// Starts SysTick at [`RATE_HZ`] from the core clock.
    pub fn start(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(RELOAD);
        syst.clear_current();
        syst.enable_interrupt();
        syst.enable_counter();
        Self {
            _syst: syst,
            instant_us: 0,
        }
    }

    /// Whether a tick came that [`Self::take_periods`] has not taken.
    pub fn is_due(&self) -> bool {
        PENDING.load(Ordering::Acquire) != 0
    }

    /// Takes the ticks that came: how many periods to run now (at most
    /// [`CATCH_UP`]; the clock passes over the rest).
    pub fn take_periods(&mut self) -> u32 {
        let ticks = PENDING.swap(0, Ordering::Acquire);
        let lost = ticks.saturating_sub(CATCH_UP);
        self.instant_us = self.instant_us.wrapping_add(lost.wrapping_mul(PERIOD_US));
        ticks - lost
    }

    /// Advances the clock to the next period's instant.
    pub fn next_instant(&mut self) {
        self.instant_us = self.instant_us.wrapping_add(PERIOD_US);
    }

    /// The current period's instant, us since start (wraps after 71
    /// minutes).
    pub fn now_us(&self) -> u32 {
        self.instant_us
    }
}
