//! The daemon `daqd`: assembles the rig from the configuration, runs the
//! control tick on the real-time loop, serves commands and prints status on
//! the housekeeping thread, and stops cleanly (output off first) on SIGINT,
//! SIGTERM or at the end of `--duration`.

pub mod advice;
mod announce;
mod calibration_read;
pub mod commands;
pub mod console;
mod error;
mod housekeeping;
pub mod notify;
pub mod relay;
mod report;
mod run;
mod signals;
pub mod stop;
pub mod task;

pub use error::{RigError, RunError};
pub use report::{RunSummary, status_line};
pub use run::run;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use drivers::Rig;
use drivers::mock::MockRig;
use rt_loop::{ExecutorConfig, RtReport, RtRequest};

use crate::config::{Config, DriverConfig};
use task::Shared;

/// How long the loop may go without a tick before the daemon says it is
/// stalled.
pub const STALL_WARNING: Duration = Duration::from_secs(1);

/// How a run is asked for (the command line's part of it).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stop after this many seconds (of loop time).
    pub duration_s: Option<f64>,
    /// Print the status line once a second.
    pub status_lines: bool,
    /// Lockstep: wait (before the first tick) until this many subscribers
    /// have connected to the state service, for up to 30 s.
    pub wait_for_subscribers: usize,
    /// Set to stop the daemon as a signal would (for embedding it): the
    /// loop reads this very flag, and SIGINT/SIGTERM set it.
    pub stop: Option<Arc<AtomicBool>>,
    /// Record every sample to MCAP on a non-real-time thread of the daemon
    /// (`--record FILE`), through the same IPC path as `daq-log`.
    pub record: Option<daq_record::LogOptions>,
    /// The calibration and its hash, when the caller has already loaded
    /// them with [`Config::load_calibration`] (daqd does, to refuse a bad
    /// file with the configuration's exit code): then the file is not
    /// read a second time.
    pub calibration: Option<(daq_core::calibration::CellCalibration, u64)>,
}

/// Builds the rig the configuration names.
pub fn build_rig(config: &Config) -> Result<Box<dyn Rig>, RigError> {
    match &config.driver {
        DriverConfig::Mock => {
            let mut rig = MockRig::new(&config.mock)?;
            rig.set_sample_period_ns(config.loop_.period_ns());
            Ok(Box::new(rig))
        }
        DriverConfig::Serial(serial) => {
            let rig = drivers::serial::SerialRig::open(serial.to_driver(config.loop_.rate_hz))?;
            Ok(Box::new(rig))
        }
    }
}

/// The executor's settings from the configuration.
pub fn executor_config(config: &Config) -> ExecutorConfig {
    let l = &config.loop_;
    ExecutorConfig {
        period_ns: l.period_ns(),
        pacing: l.pacing.to_rt(),
        spin_ns: u64::from(l.spin_us) * 1000,
        rt: RtRequest {
            cpu: l.cpu,
            // Lockstep runs flat out: at SCHED_FIFO it would starve the
            // machine, so it stays a normal thread.
            fifo_priority: (l.priority > 0 && l.pacing != crate::config::PacingConfig::Lockstep)
                .then_some(l.priority),
            lock_memory: l.lock_memory,
            prefault_stack: l.prefault_stack_kib * 1024,
            // Lockstep never sleeps: no idle state to keep it out of.
            cpu_dma_latency_us: l
                .cpu_dma_latency()
                .filter(|_| l.pacing != crate::config::PacingConfig::Lockstep),
        },
        require_rt: l.require_rt,
        thread_name: "daqd-rt".into(),
    }
}

fn rt_bits(rt: &RtReport) -> u32 {
    u32::from(rt.fifo.is_granted())
        | u32::from(rt.memory_lock.is_granted()) << 1
        | u32::from(rt.affinity.is_granted()) << 2
        | u32::from(rt.cpu_dma_latency.is_granted()) << 3
}

/// Stops the loop if the housekeeping side unwinds (a bug): the loop then
/// switches the output off.
struct StopOnDrop(Arc<Shared>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.stop.store(true, Ordering::Relaxed);
    }
}
