//! The daemon `daqd`: assembles the rig from the configuration, runs the
//! control tick on the real-time loop, serves commands and prints status on
//! the housekeeping thread, and stops cleanly (output off first) on SIGINT,
//! SIGTERM or at the end of `--duration`.

pub mod advice;
mod calibration_read;
pub mod commands;
pub mod console;
pub mod notify;
pub mod relay;
mod report;
mod signals;
pub mod stop;
pub mod task;

pub use report::{RunSummary, status_line};

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use drivers::Rig;
use drivers::mock::MockRig;
use iceoryx2::active_request::ActiveRequest;
use rt_loop::{ExecutorConfig, RtReport, RtRequest, spawn};

use crate::config::{Config, DriverConfig};
use calibration_read::CalibrationRead;
use commands::{Checked, Outcome, check};
use daq_ipc::{self as ipc, Command, IPC_VERSION, Reply, to_fixed_marked};
use stop::StopServer;
use task::{RigTask, Shared, TaskParts};

/// How long the loop may go without a tick before the daemon says it is
/// stalled.
pub const STALL_WARNING: Duration = Duration::from_secs(1);

/// What a command on its way into the loop changes in the configuration
/// the daemon announces, once the loop has applied it.
enum Announce {
    /// A calibration, and its hash.
    Calibration(daq_core::calibration::CellCalibration, u64),
    /// A controller's gains, kp and kv.
    Gains(daq_core::control::ControllerMode, f64, f64),
    /// The controller in force.
    Controller(daq_core::control::ControllerMode),
    /// The disturbance compensation on or off.
    Compensation(bool),
    /// A scenario: the mock's disturbance, with the controller and the
    /// compensation it sets (none: the disturbance off, the rest kept).
    Scenario(Option<crate::experiment::Experiment>),
}

impl Announce {
    /// What `request`, once applied, changes in the announced
    /// configuration (a calibration is announced where it is read).
    fn of(request: &commands::Request) -> Option<Self> {
        use commands::Request as R;
        match request {
            R::SetGains { mode, kp, kv } => Some(Self::Gains(*mode, *kp, *kv)),
            R::SetController(mode) => Some(Self::Controller(*mode)),
            R::SetCompensation(on) => Some(Self::Compensation(*on)),
            R::StartScenario(experiment) => Some(Self::Scenario(experiment.clone())),
            _ => None,
        }
    }

    /// Writes the change into `config`; the calibration and its hash go to
    /// `hash`.
    fn apply(self, config: &mut Config, hash: &mut u64) {
        use daq_core::control::ControllerMode;
        let c = &mut config.control;
        match self {
            Self::Calibration(cells, h) => {
                config.calibration = cells;
                *hash = h;
            }
            Self::Gains(ControllerMode::Joint, kp, kv) => (c.joint.kp, c.joint.kv) = (kp, kv),
            Self::Gains(ControllerMode::Operational, kp, kv) => {
                (c.operational.kp, c.operational.kv) = (kp, kv);
            }
            Self::Controller(mode) => c.mode = mode,
            Self::Compensation(on) => c.compensation = on,
            Self::Scenario(None) => {
                config.mock.disturbance = drivers::mock::DisturbanceConfig::None
            }
            Self::Scenario(Some(e)) => {
                c.mode = e.mode;
                c.compensation = e.compensation;
                config.mock.disturbance = e.disturbance;
            }
        }
    }
}

/// A command the loop has not answered yet.
type PendingCommand = ActiveRequest<iceoryx2::service::ipc::Service, Command, (), Reply, ()>;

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
pub fn build_rig(config: &Config) -> Result<Box<dyn Rig>, String> {
    match &config.driver {
        DriverConfig::Mock => {
            let mut rig = MockRig::new(&config.mock).map_err(|e| e.to_string())?;
            rig.set_sample_period_ns(config.loop_.period_ns());
            Ok(Box::new(rig))
        }
        DriverConfig::Serial(serial) => {
            let rig = drivers::serial::SerialRig::open(serial.to_driver(config.loop_.rate_hz))
                .map_err(|e| e.to_string())?;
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

/// Runs the daemon until a signal or the end of the duration. Returns the
/// run's summary; the output is off when it returns.
pub fn run(
    mut config: Config,
    options: &RunOptions,
    mut on_event: impl FnMut(&str),
) -> Result<RunSummary, String> {
    // The same checks as `daqd --check` and the command line's: an
    // embedder (a test, a tool) gets no way around them.
    config
        .validate()
        .map_err(|e| format!("configuration: {e}"))?;
    let (cells, calibration_hash) = match options.calibration {
        Some(loaded) => loaded,
        None => config
            .load_calibration()
            .map_err(|e| format!("calibration: {e}"))?,
    };
    config.calibration = cells;
    let stop = options.stop.clone().unwrap_or_default();
    signals::stop_on_signals(&stop)?;
    // Every thread started from here on blocks the stop signals but the
    // loop's, which unblocks them: the handler runs on the loop's thread.
    let _blocked = signals::block_in_this_thread();
    let shared = Arc::new(Shared::with_stop(stop));
    let _guard = StopOnDrop(Arc::clone(&shared));
    let executor = executor_config(&config);
    let loop_config = config.clone();
    let loop_shared = Arc::clone(&shared);
    let duration_s = options.duration_s;
    // The loop's CPU is the loop's: this thread, and every thread started
    // from it from here on (recorder, publisher, stop socket, the serial
    // link's helper, calibration reads), runs off it; the loop's thread
    // pins itself to it. The mask is given back when the run ends.
    let off_loop_cpu = config.loop_.cpu.map(rt_loop::keep_off_cpu);
    // Nothing is created in the iceoryx2 root (the recorder's node
    // included) before it is known to be the daemon's.
    ipc::root::trust(&config.ipc)?;
    let logger = match &options.record {
        Some(log) => Some(
            daq_record::RecorderThread::spawn(&config.ipc, log)
                .map_err(|e| format!("recording: {e}"))?,
        ),
        None => None,
    };
    let wait = options.wait_for_subscribers
        + usize::from(
            logger.is_some() && config.loop_.pacing == crate::config::PacingConfig::Lockstep,
        );
    let announce = Box::new(ipc::ConfigText::new(&config.to_toml(), calibration_hash));
    // In lockstep with a recorder or subscribers it waited for, the
    // publisher waits for them: nothing is late in virtual time, so
    // nothing may be dropped. Subscribers it did not wait for may drop.
    let lossless = config.loop_.pacing == crate::config::PacingConfig::Lockstep && wait > 0;
    if options.wait_for_subscribers > 0 {
        on_event(&format!(
            "daqd: waiting for {} subscriber(s) on {}state (at most 30 s; the output is off, and the stop socket is served once they came)",
            options.wait_for_subscribers,
            config.ipc.prefix_dir()
        ));
    }
    let (relay, publisher) = match relay::start(&config.ipc, wait, Some(announce), lossless) {
        Ok(started) => started,
        Err(e) => return Err(abandon_start(e, None, logger)),
    };
    let stop_server = match StopServer::start(&config.ipc, Arc::clone(&shared)) {
        Ok(s) => s,
        Err(e) => return Err(abandon_start(e, Some(publisher), logger)),
    };
    // The rig last, just before the loop: a board in session wants every
    // sample answered, and until the loop takes the session over a helper
    // thread of normal priority answers for it.
    let rig = match build_rig(&config) {
        Ok(rig) => rig,
        Err(e) => return Err(abandon_start(e, Some(publisher), logger)),
    };
    let rig_line = rig.describe();
    let simulated = matches!(config.driver, crate::config::DriverConfig::Mock);
    let recorder_failure = logger.as_ref().map(daq_record::RecorderThread::failure);
    let watch_recorder = recorder_failure.clone();
    let mut recorder_reported = false;
    let running = spawn(executor, move |rt| {
        signals::unblock_in_this_thread();
        Ok(RigTask::new(TaskParts {
            rig,
            config: loop_config,
            relay,
            shared: loop_shared,
            duration_s,
            rt_granted: rt_bits(rt),
            calibration_hash,
            recorder_failure,
        }))
    });
    let running = match running {
        Ok(r) => r,
        Err(e) => return Err(abandon_start(e.to_string(), Some(publisher), logger)),
    };
    let rt = running.rt().clone();
    on_event(&format!(
        "daqd: {rig_line}; pacing {}",
        config.loop_.pacing.to_rt().as_str()
    ));
    for line in rt.to_string().lines() {
        on_event(&format!("daqd: {line}"));
    }
    if let (Some(cpu), Some(off)) = (config.loop_.cpu, &off_loop_cpu) {
        on_event(&match &off.outcome {
            rt_loop::Grant::Granted(cpus) => {
                format!("daqd: other threads: {cpus}, off the loop's CPU {cpu}")
            }
            other => format!("daqd: other threads: on the loop's CPU {cpu} too: {other}"),
        });
    }
    if !rt.fully_granted() {
        on_event(
            "daqd: WARNING: running degraded, without all real-time guarantees (see above; --require-rt refuses this)",
        );
    }

    let node = ipc::node(&config.ipc, "daqd").map_err(|e| e.to_string())?;
    let server = ipc::command_server(&node, &config.ipc).map_err(|e| e.to_string())?;
    on_event(&format!(
        "daqd: disarm on {} (daqctl disarm), whatever holds the command service",
        stop_server.path().display()
    ));
    let mut pending: Vec<(u64, PendingCommand, Option<Announce>)> = Vec::new();
    let mut reading: Option<(CalibrationRead, PendingCommand)> = None;
    let mut announced = config.clone();
    // What an applied command changes (`Announce`) is announced with the
    // configuration, so that its subscribers (daq-foxglove, a record
    // started later) see what is in force.
    let mut announced_hash = calibration_hash;
    let mut token = 0u64;
    let started = Instant::now();
    let mut notifier = notify::Notifier::from_env();
    // Every command is answered here within READ_LIMIT (a calibration
    // read) or a few ticks (the rest): nothing on this thread blocks.
    // A loop that has not ticked for a second is said to be stalled, once
    // per stall (the status lines stop with it).
    let mut stall_reported = false;
    while !running.is_finished() {
        notifier.poll(&shared);
        let beat = shared.heartbeat_ns.load(Ordering::Relaxed);
        let silent_ns = rt_loop::monotonic_ns().saturating_sub(beat);
        if beat != 0 && silent_ns > STALL_WARNING.as_nanos() as u64 {
            if !stall_reported {
                stall_reported = true;
                on_event(&format!(
                    "daqd: WARNING: the loop has not ticked for {:.1} s (stalled in a read, a write or the scheduler); when it ticks again the supervisor judges the deadlines it missed",
                    silent_ns as f64 * 1e-9
                ));
            }
        } else if stall_reported && silent_ns < STALL_WARNING.as_nanos() as u64 {
            stall_reported = false;
            on_event("daqd: the loop ticks again");
        }
        while let Ok(Some(request)) = server.receive() {
            let command = *request.payload();
            let (state_now, faults_now) = shared.state_now();
            match check(&command, &config) {
                Ok(Checked::Ready(req)) => {
                    token += 1;
                    let change = Announce::of(&req);
                    if shared.commands.push((token, req)).is_ok() {
                        pending.push((token, request, change));
                    } else {
                        let _ = request.send_copy(refusal(
                            "the loop is busy: too many commands queued",
                            state_now,
                            faults_now,
                        ));
                    }
                }
                Ok(Checked::ReadCalibration(path)) => {
                    if reading.is_some() {
                        let _ = request.send_copy(refusal(
                            "another calibration file is being read: try again",
                            state_now,
                            faults_now,
                        ));
                    } else {
                        match CalibrationRead::start(path) {
                            Ok(read) => reading = Some((read, request)),
                            Err(e) => {
                                let _ = request.send_copy(refusal(&e, state_now, faults_now));
                            }
                        }
                    }
                }
                Err(reason) => {
                    let _ = request.send_copy(refusal(&reason, state_now, faults_now));
                }
            }
        }
        if let Some(result) = reading.as_ref().and_then(|(read, _)| read.poll())
            && let Some((_, request)) = reading.take()
        {
            let (state_now, faults_now) = shared.state_now();
            match result {
                Ok((cells, hash)) => {
                    token += 1;
                    if shared
                        .commands
                        .push((token, commands::Request::SetCalibration(cells, hash)))
                        .is_ok()
                    {
                        pending.push((token, request, Some(Announce::Calibration(cells, hash))));
                    } else {
                        let _ = request.send_copy(refusal(
                            "the loop is busy: too many commands queued",
                            state_now,
                            faults_now,
                        ));
                    }
                }
                Err(e) => {
                    // The reply holds 96 bytes of it: the whole reason in
                    // the log (the journal under systemd).
                    on_event(&format!("daqd: load-calibration refused: {e}"));
                    let _ = request.send_copy(refusal(&e, state_now, faults_now));
                }
            }
        }
        while let Some((done, outcome, state, faults)) = shared.outcomes.pop() {
            if let Some(i) = pending.iter().position(|(t, _, _)| *t == done) {
                let (_, request, change) = pending.swap_remove(i);
                if let (Outcome::Accepted(_), Some(change)) = (outcome, change) {
                    change.apply(&mut announced, &mut announced_hash);
                    publisher.announce(Box::new(ipc::ConfigText::new(
                        &announced.to_toml(),
                        announced_hash,
                    )));
                }
                let reply = match outcome {
                    Outcome::Accepted(what) => Reply {
                        version: IPC_VERSION,
                        accepted: 1,
                        state: state as u32,
                        faults,
                        reason: to_fixed_marked(what),
                    },
                    Outcome::Refused(why) => refusal(why, state as u32, faults),
                };
                let _ = request.send_copy(reply);
            }
        }
        if !recorder_reported
            && let Some(code) = watch_recorder
                .as_ref()
                .map(|f| f.load(Ordering::Relaxed))
                .filter(|code| *code != 0)
        {
            recorder_reported = true;
            let why = if code > 0 {
                std::io::Error::from_raw_os_error(code).to_string()
            } else {
                "the record could not be written".to_owned()
            };
            on_event(&format!(
                "daqd: RECORDING FAILED: {why}; the loop goes on (its output never depends on the record), the record ends here"
            ));
        }
        while let Some(status) = shared.status.pop() {
            let line = status_line(&status, &config.supervisor, simulated);
            notifier.status(&line);
            if options.status_lines {
                on_event(&line);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    notifier.stopping();
    let finished = running.join();
    let published = publisher.finish();
    let recorded = logger.map(daq_record::RecorderThread::finish);
    let finished = finished
        .map_err(|panic| format!("the real-time loop panicked (output switched off): {panic}"))?;
    for (_, request, _) in pending.drain(..) {
        let _ = request.send_copy(refusal("the daemon stopped", 0, 0));
    }
    if let Some((_, request)) = reading.take() {
        let _ = request.send_copy(refusal("the daemon stopped", 0, 0));
    }
    drop(stop_server);
    let mut summary = RunSummary::new(&config, &rt, &finished, published, started.elapsed());
    match recorded {
        Some(Ok(mut report)) => {
            // The daemon knows its own last tick, stop event or not.
            report.daemon_last_seq = Some(finished.output.last.seq);
            // A file that failed (a full disk) still says what it holds.
            summary.record_error.clone_from(&report.failed);
            summary.record = Some(report);
        }
        // The summary is written whatever happened to the record.
        Some(Err(e)) => summary.record_error = Some(e),
        None => {}
    }
    Ok(summary)
}

/// A start that failed before the loop ran: the publisher thread ends,
/// and the record begun is removed (a daemon that never ran leaves no
/// record behind: an empty file would only block the same path on the
/// next try, and might hold another daemon's ticks). Returns `reason`.
fn abandon_start(
    reason: String,
    publisher: Option<relay::Publisher>,
    logger: Option<daq_record::RecorderThread>,
) -> String {
    if let Some(publisher) = publisher {
        publisher.finish();
    }
    if let Some(logger) = logger {
        logger.discard();
    }
    reason
}

fn refusal(reason: &str, state: u32, faults: u32) -> Reply {
    Reply {
        version: IPC_VERSION,
        accepted: 0,
        state,
        faults,
        reason: to_fixed_marked(reason),
    }
}
