//! One daemon run, in its phases: the configuration and calibration
//! checked, the services started (IPC root, recorder, publisher, stop
//! socket, rig), the loop spawned, the housekeeping turns until the loop
//! ends, and the run's summary.

use std::sync::Arc;
use std::time::{Duration, Instant};

use drivers::Rig;
use rt_loop::{RtReport, Running, spawn};

use super::error::RunError;
use super::housekeeping::Housekeeping;
use super::relay::{self, Publisher, Relay};
use super::stop::StopServer;
use super::task::{RigTask, Shared, TaskOutput, TaskParts};
use super::{RunOptions, RunSummary, StopOnDrop, build_rig, executor_config, rt_bits, signals};
use crate::config::{Config, PacingConfig};
use daq_ipc as ipc;

/// What the start made, up to the loop.
struct Started {
    relay: Relay,
    publisher: Publisher,
    stop_server: StopServer,
    rig: Box<dyn Rig>,
    logger: Option<daq_record::RecorderThread>,
}

/// Runs the daemon until a signal or the end of the duration. Returns the
/// run's summary; the output is off when it returns.
pub fn run(
    mut config: Config,
    options: &RunOptions,
    mut on_event: impl FnMut(&str),
) -> Result<RunSummary, RunError> {
    let calibration_hash = checked(&mut config, options)?;
    let stop = options.stop.clone().unwrap_or_default();
    signals::stop_on_signals(&stop).map_err(RunError::Signals)?;
    // Every thread started from here on blocks the stop signals but the
    // loop's, which unblocks them: the handler runs on the loop's thread.
    let _blocked = signals::block_in_this_thread();
    let shared = Arc::new(Shared::with_stop(stop));
    let _guard = StopOnDrop(Arc::clone(&shared));
    // The loop's CPU is the loop's: this thread, and every thread started
    // from it from here on (recorder, publisher, stop socket, the serial
    // link's helper, calibration reads), runs off it; the loop's thread
    // pins itself to it. The mask is given back when the run ends.
    let off_loop_cpu = config.loop_.cpu.map(rt_loop::keep_off_cpu);
    let started = start_services(&config, options, &shared, calibration_hash, &mut on_event)?;
    let Started {
        relay,
        publisher,
        stop_server,
        rig,
        logger,
    } = started;
    let rig_line = rig.describe();
    let recorder_failure = logger.as_ref().map(daq_record::RecorderThread::failure);
    let parts = TaskParts {
        rig,
        config: config.clone(),
        relay,
        shared: Arc::clone(&shared),
        duration_s: options.duration_s,
        calibration_hash,
        recorder_failure: recorder_failure.clone(),
    };
    let running = match spawn_loop(&config, parts) {
        Ok(r) => r,
        Err(e) => return Err(abandon_start(e, Some(publisher), logger)),
    };
    let rt = running.rt().clone();
    say_started(
        &config,
        &rig_line,
        &rt,
        off_loop_cpu.as_ref(),
        &mut on_event,
    );
    let mut housekeeping = Housekeeping::new(
        &config,
        &shared,
        &publisher,
        calibration_hash,
        recorder_failure,
        options.status_lines,
    )?;
    on_event(&format!(
        "daqd: disarm on {} (daqctl disarm), whatever holds the command service",
        stop_server.path().display()
    ));
    let run_started = Instant::now();
    while !running.is_finished() {
        housekeeping.turn(&mut on_event);
        std::thread::sleep(Duration::from_millis(5));
    }
    housekeeping.close();
    let finished = running.join();
    let published = publisher.finish();
    let recorded = logger.map(daq_record::RecorderThread::finish);
    let finished = finished.map_err(RunError::LoopPanicked)?;
    drop(stop_server);
    let mut summary = RunSummary::new(&config, &rt, &finished, published, run_started.elapsed());
    add_record(&mut summary, recorded, &finished.output);
    Ok(summary)
}

/// The same checks as `daqd --check` and the command line's (an embedder,
/// a test or a tool, gets no way around them), and the calibration in
/// force put into `config`; its hash.
fn checked(config: &mut Config, options: &RunOptions) -> Result<u64, RunError> {
    config.validate()?;
    let (cells, calibration_hash) = match options.calibration {
        Some(loaded) => loaded,
        None => config.load_calibration()?,
    };
    config.calibration = cells;
    Ok(calibration_hash)
}

/// The IPC root checked, then the recorder, the publisher, the stop socket
/// and the rig, in that order; a failure undoes what it started.
fn start_services(
    config: &Config,
    options: &RunOptions,
    shared: &Arc<Shared>,
    calibration_hash: u64,
    on_event: &mut impl FnMut(&str),
) -> Result<Started, RunError> {
    // Nothing is created in the iceoryx2 root (the recorder's node
    // included) before it is known to be the daemon's.
    ipc::root::trust(&config.ipc).map_err(RunError::IpcRoot)?;
    let logger = match &options.record {
        Some(log) => {
            Some(daq_record::RecorderThread::spawn(&config.ipc, log).map_err(RunError::Recording)?)
        }
        None => None,
    };
    let lockstep = config.loop_.pacing == PacingConfig::Lockstep;
    let wait = options.wait_for_subscribers + usize::from(logger.is_some() && lockstep);
    let announce = Box::new(ipc::ConfigText::new(&config.to_toml(), calibration_hash));
    // In lockstep with a recorder or subscribers it waited for, the
    // publisher waits for them: nothing is late in virtual time, so
    // nothing may be dropped. Subscribers it did not wait for may drop.
    let lossless = lockstep && wait > 0;
    if options.wait_for_subscribers > 0 {
        on_event(&format!(
            "daqd: waiting for {} subscriber(s) on {}state (at most 30 s; the output is off, and the stop socket is served once they came)",
            options.wait_for_subscribers,
            config.ipc.prefix_dir()
        ));
    }
    let (relay, publisher) = match relay::start(&config.ipc, wait, Some(announce), lossless) {
        Ok(started) => started,
        Err(e) => return Err(abandon_start(RunError::Publisher(e), None, logger)),
    };
    let stop_server = match StopServer::start(&config.ipc, Arc::clone(shared)) {
        Ok(s) => s,
        Err(e) => {
            return Err(abandon_start(
                RunError::StopSocket(e),
                Some(publisher),
                logger,
            ));
        }
    };
    // The rig last, just before the loop: a board in session wants every
    // sample answered, and until the loop takes the session over a helper
    // thread of normal priority answers for it.
    let rig = match build_rig(config) {
        Ok(rig) => rig,
        Err(e) => return Err(abandon_start(e.into(), Some(publisher), logger)),
    };
    Ok(Started {
        relay,
        publisher,
        stop_server,
        rig,
        logger,
    })
}

/// The loop's thread, its task built there with the real-time grants it
/// got.
fn spawn_loop(config: &Config, parts: TaskParts) -> Result<Running<TaskOutput>, RunError> {
    let running = spawn(executor_config(config), move |rt| {
        signals::unblock_in_this_thread();
        Ok(RigTask::new(parts, rt_bits(rt)))
    })?;
    Ok(running)
}

/// The rig, the pacing, what real time was granted, where the other
/// threads run.
fn say_started(
    config: &Config,
    rig_line: &str,
    rt: &RtReport,
    off_loop_cpu: Option<&rt_loop::OffCpu>,
    on_event: &mut impl FnMut(&str),
) {
    on_event(&format!(
        "daqd: {rig_line}; pacing {}",
        config.loop_.pacing.to_rt().as_str()
    ));
    for line in rt.to_string().lines() {
        on_event(&format!("daqd: {line}"));
    }
    if let (Some(cpu), Some(off)) = (config.loop_.cpu, off_loop_cpu) {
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
}

/// The daemon's own record in the summary: its report, with the daemon's
/// own last tick (stop event or not), or why it failed. The summary is
/// written whatever happened to the record.
fn add_record(
    summary: &mut RunSummary,
    recorded: Option<Result<daq_record::RecordReport, String>>,
    output: &TaskOutput,
) {
    match recorded {
        Some(Ok(mut report)) => {
            report.daemon_last_seq = Some(output.last.seq);
            // A file that failed (a full disk) still says what it holds.
            summary.record_error.clone_from(&report.failed);
            summary.record = Some(report);
        }
        Some(Err(e)) => summary.record_error = Some(e),
        None => {}
    }
}

/// A start that failed before the loop ran: the publisher thread ends,
/// and the record begun is removed (a daemon that never ran leaves no
/// record behind: an empty file would only block the same path on the
/// next try, and might hold another daemon's ticks). Returns `reason`.
fn abandon_start(
    reason: RunError,
    publisher: Option<Publisher>,
    logger: Option<daq_record::RecorderThread>,
) -> RunError {
    if let Some(publisher) = publisher {
        publisher.finish();
    }
    if let Some(logger) = logger {
        logger.discard();
    }
    reason
}
