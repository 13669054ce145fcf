//! A periodic real-time executor that knows nothing about the rig.
//!
//! It runs one [`Periodic`] task on a thread pinned to a configured CPU, at
//! SCHED_FIFO with a configured priority, with memory locked and the stack
//! pre-faulted; paces it by absolute timer deadlines, by the device's own
//! sample clock, or in virtual time; and measures, as cyclictest does, the
//! wake-up latency and the work time into allocation-free histograms.
//! Missed ticks are counted and skipped, never run in a burst. It holds the
//! kernel's CPU latency QoS while the loop runs, keeps the threads started
//! after it off the loop's CPU ([`keep_off_cpu`]), and says what the machine
//! can do for a loop ([`Machine`], [`measure_latency`]).
//!
//! ```
//! use rt_loop::{ExecutorConfig, Flow, LoopStats, Pacing, Periodic, RtRequest, TickInfo, spawn};
//!
//! struct Ten(u32);
//! impl Periodic for Ten {
//!     type Output = u32;
//!     fn tick(&mut self, _: &TickInfo, _: &LoopStats) -> Flow {
//!         self.0 += 1;
//!         if self.0 == 10 { Flow::Stop } else { Flow::Continue }
//!     }
//!     fn finish(self, _: &LoopStats) -> u32 { self.0 }
//! }
//!
//! let config = ExecutorConfig {
//!     period_ns: 1_000_000,
//!     pacing: Pacing::Lockstep,
//!     spin_ns: 0,
//!     rt: RtRequest { cpu: None, fifo_priority: None, lock_memory: false, prefault_stack: 0, cpu_dma_latency_us: None },
//!     require_rt: false,
//!     thread_name: "doc".into(),
//! };
//! let done = spawn(config, |_| Ok(Ten(0))).unwrap().join().unwrap();
//! assert_eq!((done.output, done.stats.ticks), (10, 10));
//! ```

mod capability;
mod clock;
mod executor;
mod histogram;
mod rt_setup;

pub use capability::{
    Fact, LatencyProbe, Machine, Verdict, cpu_online, cpu_online_at, measure_latency,
    parse_cpu_list,
};
pub use clock::{monotonic_ns, sleep_until, wait_until};
pub use executor::{
    DeviceWait, ExecutorConfig, Finished, Flow, LoopStats, Pacing, Periodic, Running, StartError,
    TickInfo, run, spawn,
};
pub use histogram::{BINS, Histogram};
pub use rt_setup::{
    CPU_DMA_LATENCY, Grant, LatencyHold, OffCpu, RtReport, RtRequest, apply, keep_off_cpu, probe,
    rt_throttling,
};
