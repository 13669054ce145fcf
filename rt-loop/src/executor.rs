//! The periodic executor: one task, one thread, one period.
//!
//! The thread is set up (CPU, SCHED_FIFO, mlockall, stack) before the task
//! is built on it, so the task's own set-up (ports, buffers) happens under
//! locked memory and the first tick finds everything in place. Then, each
//! period:
//!
//! ```text
//! timer:    sleep until deadline (absolute, CLOCK_MONOTONIC; optional spin tail)
//! device:   the task waits for its device's sample, up to one period late
//! lockstep: no wait; virtual time advances by one period per tick
//! -> latency = wake - deadline -> task.tick() -> work = end - wake
//! -> past the next deadline? count an overrun, skip every deadline already
//!    gone (never run them in a burst), and tell the task how many
//! ```

use std::sync::mpsc;
use std::thread;

use crate::clock::{monotonic_ns, wait_until};
use crate::histogram::Histogram;
use crate::rt_setup::{self, RtReport, RtRequest};

/// How the loop is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Pacing {
    /// Absolute deadlines on CLOCK_MONOTONIC.
    Timer,
    /// The device's own sample clock wakes the loop.
    Device,
    /// Virtual time, as fast as possible.
    Lockstep,
}

impl Pacing {
    /// The name used in config and on the command line.
    pub const fn as_str(self) -> &'static str {
        match self {
            Pacing::Timer => "timer",
            Pacing::Device => "device",
            Pacing::Lockstep => "lockstep",
        }
    }
}

/// The executor's settings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExecutorConfig {
    /// Period, ns.
    pub period_ns: u64,
    /// Pacing.
    pub pacing: Pacing,
    /// Timer pacing: spin this long before each deadline instead of sleeping, ns.
    pub spin_ns: u64,
    /// Real-time conditions to ask for.
    pub rt: RtRequest,
    /// Refuse to run unless every real-time request is granted.
    pub require_rt: bool,
    /// Name of the thread.
    pub thread_name: String,
}

/// What the executor tells the task each tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickInfo {
    /// Tick number since start, counting skipped ticks.
    pub index: u64,
    /// This tick's deadline: CLOCK_MONOTONIC ns (timer, device) or virtual
    /// ns since start (lockstep).
    pub deadline_ns: u64,
    /// Wake-up latency: actual wake minus deadline, ns (0 in lockstep).
    pub latency_ns: u64,
    /// Ticks skipped just before this one because the last one overran.
    pub skipped: u64,
    /// How many ticks in a row have overrun, up to the last one.
    pub consecutive_overruns: u32,
    /// Device pacing: no sample arrived within a period of its due time.
    pub sample_missing: bool,
    /// The previous tick's work time, ns.
    pub last_work_ns: u64,
}

/// What a device-paced task reports from its wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DeviceWait {
    /// A sample arrived.
    Sample,
    /// None arrived before the timeout.
    Timeout,
}

/// Whether the loop goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Run the next tick.
    Continue,
    /// Stop after this tick.
    Stop,
}

/// The loop's timing figures, kept by the executor.
#[derive(Debug, Clone, Default)]
pub struct LoopStats {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks whose work ended after the next deadline.
    pub overruns: u64,
    /// Deadlines skipped after overruns.
    pub skipped: u64,
    /// Device pacing: samples that did not arrive in time.
    pub missing_samples: u64,
    /// Wake-up latency.
    pub wake: Histogram,
    /// Work time of the task's tick.
    pub work: Histogram,
}

/// The task the executor runs.
pub trait Periodic {
    /// What the task hands back when the loop ends.
    type Output: Send + 'static;

    /// One tick's work. Must not block (but on its own device's I/O).
    fn tick(&mut self, info: &TickInfo, stats: &LoopStats) -> Flow;

    /// Device pacing: blocks until the device's next sample or `timeout_ns`.
    /// The default has no device and says so by timing out at once.
    fn wait_for_sample(&mut self, timeout_ns: u64) -> DeviceWait {
        let _ = timeout_ns;
        DeviceWait::Timeout
    }

    /// Called once after the last tick, on the loop's thread.
    fn finish(self, stats: &LoopStats) -> Self::Output;
}

/// Why the loop could not start.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    /// Real-time conditions were required and refused.
    #[error("real-time operation required but refused: {}", .0.refusals().join("; "))]
    RtRefused(Box<RtReport>),
    /// The task could not be built.
    #[error("{0}")]
    Setup(String),
    /// The thread could not be spawned.
    #[error("cannot start the loop thread: {0}")]
    Spawn(std::io::Error),
}

/// What a finished loop hands back.
#[derive(Debug)]
pub struct Finished<T> {
    /// The task's output.
    pub output: T,
    /// The loop's figures.
    pub stats: LoopStats,
}

/// A running loop.
#[derive(Debug)]
pub struct Running<T> {
    rt: RtReport,
    handle: thread::JoinHandle<Option<Finished<T>>>,
}

impl<T> Running<T> {
    /// What the thread was granted.
    pub fn rt(&self) -> &RtReport {
        &self.rt
    }

    /// Whether the loop has ended.
    pub fn is_finished(&self) -> bool {
        self.handle.is_finished()
    }

    /// Waits for the loop to end. `Err` carries the panic message if the
    /// task panicked (its drop guards have run by then).
    pub fn join(self) -> Result<Finished<T>, String> {
        match self.handle.join() {
            Ok(Some(finished)) => Ok(finished),
            Ok(None) => Err("the loop thread ended during set-up".to_owned()),
            Err(payload) => Err(payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "the loop thread panicked".to_owned())),
        }
    }
}

/// Starts the loop on its own thread: applies the real-time request, builds
/// the task there with `make`, and returns once the first tick is due.
pub fn spawn<P, F>(config: ExecutorConfig, make: F) -> Result<Running<P::Output>, StartError>
where
    P: Periodic,
    F: FnOnce(&RtReport) -> Result<P, String> + Send + 'static,
{
    let (ready_tx, ready_rx) = mpsc::sync_channel::<Result<RtReport, StartError>>(1);
    let handle = thread::Builder::new()
        .name(config.thread_name.clone())
        .spawn(move || {
            // The latency QoS is held until the loop has ended.
            let (rt, _qos) = rt_setup::apply(&config.rt);
            if config.require_rt && !rt.fully_granted() {
                let _ = ready_tx.send(Err(StartError::RtRefused(Box::new(rt))));
                return None;
            }
            let task = match make(&rt) {
                Ok(task) => task,
                Err(e) => {
                    let _ = ready_tx.send(Err(StartError::Setup(e)));
                    return None;
                }
            };
            let _ = ready_tx.send(Ok(rt));
            Some(run(&config, task))
        })
        .map_err(StartError::Spawn)?;
    match ready_rx.recv() {
        Ok(Ok(rt)) => Ok(Running { rt, handle }),
        Ok(Err(e)) => {
            let _ = handle.join();
            Err(e)
        }
        Err(_) => Err(StartError::Setup(match handle.join() {
            Err(_) => "the loop thread panicked during set-up".to_owned(),
            Ok(_) => "the loop thread ended during set-up".to_owned(),
        })),
    }
}

/// The loop itself, on the calling thread.
pub fn run<P: Periodic>(config: &ExecutorConfig, mut task: P) -> Finished<P::Output> {
    let period = config.period_ns.max(1);
    let mut stats = LoopStats::default();
    let mut info = TickInfo::default();
    let lockstep = config.pacing == Pacing::Lockstep;
    let device = config.pacing == Pacing::Device;
    let mut deadline = if lockstep { 0 } else { monotonic_ns() + period };
    let mut index = 0u64;
    loop {
        let mut sample_missing = false;
        let wake = match config.pacing {
            Pacing::Lockstep => deadline,
            Pacing::Timer => {
                wait_until(deadline, config.spin_ns);
                monotonic_ns()
            }
            Pacing::Device => {
                // The sample is due at the deadline; allow one period late.
                let timeout = (deadline + period).saturating_sub(monotonic_ns());
                let arrived = task.wait_for_sample(timeout) == DeviceWait::Sample;
                if !arrived {
                    sample_missing = true;
                    stats.missing_samples += 1;
                }
                let now = monotonic_ns();
                if index == 0 {
                    deadline = now;
                }
                now
            }
        };
        let latency = wake.saturating_sub(deadline);
        // A wait that timed out has no wake-up to measure.
        if !sample_missing {
            stats.wake.record(latency);
        }
        info.index = index;
        info.deadline_ns = deadline;
        info.latency_ns = latency;
        info.sample_missing = sample_missing;
        let flow = task.tick(&info, &stats);
        let end = if lockstep { wake } else { monotonic_ns() };
        let work = if lockstep { 0 } else { end - wake };
        stats.work.record(work);
        stats.ticks += 1;
        info.last_work_ns = work;
        if flow == Flow::Stop {
            break;
        }
        // Device pacing: the device's clock sets the grid. The next sample
        // is due a period after this one came (or after the wait for a
        // missing one gave up), so a board crystal that runs fast or slow
        // against CLOCK_MONOTONIC never piles up samples nor times out,
        // latency is the jitter of the device's period as the loop sees it,
        // and only work longer than a period is an overrun (a missing
        // sample is counted as missing, once).
        let next = if device { wake } else { deadline } + period;
        if !lockstep && end > next {
            // Overran: skip every deadline already gone.
            let behind = (end - next) / period + 1;
            stats.overruns += 1;
            stats.skipped += behind;
            info.skipped = behind;
            info.consecutive_overruns += 1;
            deadline = next + behind * period;
            index += 1 + behind;
        } else {
            info.skipped = 0;
            info.consecutive_overruns = 0;
            deadline = next;
            index += 1;
        }
    }
    let output = task.finish(&stats);
    Finished { output, stats }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Counter {
        ticks: u64,
        stop_at: u64,
        stall_at: Option<u64>,
        seen: Vec<TickInfo>,
    }

    impl Periodic for Counter {
        type Output = Vec<TickInfo>;
        fn tick(&mut self, info: &TickInfo, _: &LoopStats) -> Flow {
            self.seen.push(*info);
            if Some(self.ticks) == self.stall_at {
                std::thread::sleep(std::time::Duration::from_micros(3500));
            }
            self.ticks += 1;
            if self.ticks == self.stop_at {
                Flow::Stop
            } else {
                Flow::Continue
            }
        }
        fn finish(self, _: &LoopStats) -> Vec<TickInfo> {
            self.seen
        }
    }

    fn config(pacing: Pacing) -> ExecutorConfig {
        ExecutorConfig {
            period_ns: 1_000_000,
            pacing,
            spin_ns: 0,
            rt: RtRequest {
                cpu: None,
                fifo_priority: None,
                lock_memory: false,
                prefault_stack: 0,
                cpu_dma_latency_us: None,
            },
            require_rt: false,
            thread_name: "test-loop".into(),
        }
    }

    #[test]
    fn lockstep_runs_virtual_time_without_gaps() {
        let task = Counter {
            ticks: 0,
            stop_at: 100,
            stall_at: None,
            seen: Vec::new(),
        };
        let done = spawn(config(Pacing::Lockstep), move |_| Ok(task))
            .unwrap()
            .join()
            .unwrap();
        assert_eq!(done.stats.ticks, 100);
        assert_eq!(done.stats.overruns, 0);
        for (k, info) in done.output.iter().enumerate() {
            assert_eq!(info.index, k as u64);
            assert_eq!(info.deadline_ns, k as u64 * 1_000_000);
        }
    }

    #[test]
    fn an_overrun_is_counted_and_its_missed_deadlines_skipped_not_bunched() {
        let task = Counter {
            ticks: 0,
            stop_at: 20,
            stall_at: Some(5),
            seen: Vec::new(),
        };
        let done = spawn(config(Pacing::Timer), move |_| Ok(task))
            .unwrap()
            .join()
            .unwrap();
        assert!(done.stats.overruns >= 1);
        // Tick 5 took 3.5 ms: deadlines 6, 7, 8 were gone when it ended.
        let after = done.output[6];
        assert!(after.skipped >= 3, "{after:?}");
        // On a loaded machine earlier ticks may have skipped deadlines too:
        // count from the tick before it, not from 0.
        assert_eq!(
            after.index,
            done.output[5].index + 1 + after.skipped,
            "{after:?} after {:?}",
            done.output[5]
        );
        assert_eq!(
            after.deadline_ns,
            done.output[5].deadline_ns + (1 + after.skipped) * 1_000_000
        );
        assert!(after.consecutive_overruns >= 1);
    }

    /// A device whose sample clock runs 5 % slow against the host's.
    struct SlowDevice {
        next: Option<u64>,
        ticks: u64,
    }

    impl Periodic for SlowDevice {
        type Output = ();
        fn tick(&mut self, _: &TickInfo, _: &LoopStats) -> Flow {
            self.ticks += 1;
            if self.ticks == 200 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        }
        fn wait_for_sample(&mut self, timeout_ns: u64) -> DeviceWait {
            let now = monotonic_ns();
            let due = *self.next.get_or_insert(now);
            if due > now + timeout_ns {
                wait_until(now + timeout_ns, 0);
                return DeviceWait::Timeout;
            }
            wait_until(due, 0);
            self.next = Some(due + 1_050_000);
            DeviceWait::Sample
        }
        fn finish(self, _: &LoopStats) {}
    }

    #[test]
    fn device_pacing_follows_a_drifting_device_clock() {
        // Against a grid fixed at the first sample, a clock 5 % slow is a
        // whole period late after 20 samples, and every sample after that
        // would time out: 180 of 200. Counted from each sample, none does
        // but for a machine stall longer than a period, which a busy
        // machine makes now and then: a quarter of the ticks is far above
        // that noise and far below the 90 % a fixed grid gives.
        let task = SlowDevice {
            next: None,
            ticks: 0,
        };
        let done = spawn(config(Pacing::Device), move |_| Ok(task))
            .unwrap()
            .join()
            .unwrap();
        assert_eq!(done.stats.ticks, 200);
        assert!(
            done.stats.missing_samples < done.stats.ticks / 4,
            "{} of 200 samples counted missing",
            done.stats.missing_samples
        );
    }

    #[test]
    fn a_failing_set_up_is_reported() {
        let err =
            spawn::<Counter, _>(config(Pacing::Timer), |_| Err("no port".into())).unwrap_err();
        assert_eq!(err.to_string(), "no port");
    }
}
