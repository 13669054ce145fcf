//! SysTick as the board's sample clock: one interrupt per millisecond from
//! the 12.5 MHz core clock of QEMU's lm3s6965evb, the core asleep in WFI
//! between (QEMU keeps 970-1000 ticks per wall second that way, and drops
//! late ticks when the guest busy-polls).

use core::sync::atomic::{AtomicBool, AtomicU32, Ordering};

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;

/// The core clock, Hz.
const CORE_HZ: u32 = 12_500_000;
/// The sample rate, Hz.
pub const RATE_HZ: u32 = 1000;
/// Core cycles per microsecond.
const CYCLES_PER_US: u32 = CORE_HZ / 1_000_000;
const RELOAD: u32 = CORE_HZ / RATE_HZ - 1;

/// Milliseconds since start, counted by the SysTick exception.
static TICKS: AtomicU32 = AtomicU32::new(0);
/// Set by each tick, taken by the main loop: a sample is due.
static DUE: AtomicBool = AtomicBool::new(false);

/// The SysTick exception's work.
pub fn on_tick() {
    TICKS.fetch_add(1, Ordering::Relaxed);
    DUE.store(true, Ordering::Release);
}

/// The running sample clock.
pub struct SampleClock {
    syst: SYST,
}

impl SampleClock {
    /// Starts SysTick at [`RATE_HZ`] from the core clock.
    pub fn start(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(RELOAD);
        syst.clear_current();
        syst.enable_interrupt();
        syst.enable_counter();
        Self { syst }
    }

    /// Whether a tick came since the last call (one sample is due; ticks
    /// that came while a sample was still due are QEMU's late ticks, lost
    /// as a real board's would be when its loop overran).
    pub fn take_due(&mut self) -> bool {
        DUE.swap(false, Ordering::Acquire)
    }

    /// Whether a tick came that [`Self::take_due`] has not taken.
    pub fn is_due(&self) -> bool {
        DUE.load(Ordering::Acquire)
    }

    /// Microseconds since start (wraps after 71 minutes).
    pub fn now_us(&self) -> u32 {
        loop {
            let ms = TICKS.load(Ordering::Acquire);
            let left = SYST::get_current();
            if TICKS.load(Ordering::Acquire) == ms && !self.syst.has_wrapped_pending() {
                let into = (RELOAD - left.min(RELOAD)) / CYCLES_PER_US;
                return ms.wrapping_mul(1000).wrapping_add(into);
            }
        }
    }
}

trait WrapPending {
    fn has_wrapped_pending(&self) -> bool;
}

impl WrapPending for SYST {
    /// Whether SysTick wrapped and its exception has not run yet (the
    /// count would then be a period behind the counter).
    fn has_wrapped_pending(&self) -> bool {
        cortex_m::peripheral::SCB::is_pendst_pending()
    }
}
