//! The logger: subscribes to the daemon's services and records them. The
//! same code runs as `daq-log` and inside `daqd --record` (on its own
//! non-real-time thread, reading from the same IPC path as any tool).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};

use daq_core::calibration::CellCalibration;
use daq_ipc::replay::ReplayOrigin;
use daq_ipc::{self as ipc, IpcConfig};

use crate::error::RecordError;
use crate::report::RecordReport;
use crate::writer::{Recorder, Split};

/// Ticks taken in one turn of the recorder's loop (health comes once
/// every 1000 ticks, so it is read long before its 64 reports fill).
const STATE_BATCH: usize = 256;

/// What and how to record.
#[derive(Debug, Clone)]
pub struct LogOptions {
    /// The output file (the first of a split series).
    pub path: PathBuf,
    /// When to start a new file.
    pub split: Split,
    /// The state subscriber's buffer, samples (at most `[ipc] state_buffer`).
    pub buffer: usize,
    /// Stop by itself after this long (wall time).
    pub duration: Option<Duration>,
}

/// The `daqd` metadata record from the daemon's announced configuration.
/// A replay's announcement (`daq_ipc::replay`) makes it a record of the
/// replayed run: the run's own start (and experiment), and a `replay` key
/// saying it is a replay, of what, and when it was recorded
/// (docs/recording.md, "A record of a replay").
fn metadata(
    announced: &str,
    daemon_version: &str,
    calibration_hash: u64,
) -> BTreeMap<String, String> {
    let (origin, config_toml) = ReplayOrigin::split(announced);
    // The `[calibration]` in force as the daemon serialises it: read from
    // the announced configuration's table (the configuration's own type is
    // the daemon's, a layer above).
    let calibration = toml::from_str::<toml::Table>(config_toml)
        .ok()
        .and_then(|table| table.get("calibration").cloned())
        .and_then(|section| section.try_into::<CellCalibration>().ok())
        .map(|c| toml::to_string_pretty(&c).unwrap_or_default())
        .unwrap_or_default();
    let now = std::time::SystemTime::now();
    let unix = now
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let start = [
        (
            "wall_clock_start".to_owned(),
            humantime::format_rfc3339_millis(now).to_string(),
        ),
        ("wall_clock_start_unix_s".to_owned(), format!("{unix:.3}")),
    ];
    let mut m = BTreeMap::from([
        ("config".to_owned(), config_toml.to_owned()),
        ("calibration".to_owned(), calibration),
        (
            "calibration_hash".to_owned(),
            format!("{calibration_hash:016x}"),
        ),
        ("daemon_version".to_owned(), daemon_version.to_owned()),
        (
            "logger_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
    ]);
    match origin {
        None => m.extend(start),
        Some(origin) => {
            let replay = serde_json::json!({
                "file": origin.file,
                "replayer_version": origin.replayer_version,
                "wall_clock_start": start[0].1,
                "wall_clock_start_unix_s": start[1].1,
            });
            m.insert("replay".to_owned(), replay.to_string());
            // The original's start and experiment, and nothing else.
            m.extend(
                origin
                    .original
                    .into_iter()
                    .filter(|(k, _)| ReplayOrigin::CARRIED.contains(&k.as_str())),
            );
        }
    }
    m
}

/// Records until `stop` is set (then drains what is buffered) or the
/// duration ends. Called `on_start` with the first file's path once
/// subscribed, so that a caller can start the daemon only then. A daemon
/// that restarts on the prefix starts a new file (one record never mixes
/// two runs), said on standard error.
pub fn record(
    ipc_config: &IpcConfig,
    options: &LogOptions,
    stop: &AtomicBool,
    on_start: impl FnOnce(&std::path::Path),
) -> Result<RecordReport, String> {
    record_reporting(ipc_config, options, stop, on_start, &AtomicI32::new(0))
}

/// [`record`], and on a failure of the file (disk full, say) also stores
/// the OS error number into `failure` at once (-1 when it is not the
/// OS's), so that the daemon can say so while it runs. A file that fails
/// while recording ends the recording with a report all the same: what the
/// file held at its last sync, and the failure ([`RecordReport::failed`]);
/// `Err` is a recording that could not start.
pub fn record_reporting(
    ipc_config: &IpcConfig,
    options: &LogOptions,
    stop: &AtomicBool,
    on_start: impl FnOnce(&std::path::Path),
    failure: &AtomicI32,
) -> Result<RecordReport, String> {
    let failed = |e: &RecordError| failure.store(e.os_error().unwrap_or(-1), Ordering::Relaxed);
    let node = ipc::node(ipc_config, "daq_log").map_err(|e| e.to_string())?;
    let health = ipc::open_health_subscriber(&node, ipc_config).map_err(|e| e.to_string())?;
    let events = ipc::open_events_subscriber(&node, ipc_config).map_err(|e| e.to_string())?;
    let config = ipc::open_config_subscriber(&node, ipc_config).map_err(|e| e.to_string())?;
    let mut recorder = Recorder::create(&options.path, options.split).map_err(|e| {
        failed(&e);
        e.to_string()
    })?;
    // The state port last, just before the loop's first receive: a
    // lockstep daemon starts on it, and ticks reach it only once that
    // receive has attached it (docs/ipc.md). Refused (every subscriber
    // slot taken), the file just made is removed: it would only block the
    // name.
    let state = match ipc::open_state_subscriber(&node, ipc_config, options.buffer) {
        Ok(state) => state,
        Err(e) => {
            recorder.discard();
            return Err(e.to_string());
        }
    };
    let first = recorder.report().files.first().cloned().unwrap_or_default();
    on_start(&first);
    let started = Instant::now();
    let mut restarts_told = 0;
    let mut run = || -> Result<(), RecordError> {
        loop {
            for r in recorder.restarts_since(restarts_told) {
                restarts_told += 1;
                eprintln!(
                    "daq-log: the daemon on {} restarted ({}): {}; the next run goes to {}",
                    ipc_config.prefix,
                    r.why,
                    r.run_text(restarts_told as u64),
                    r.next.display()
                );
            }
            let stopping = stop.load(Ordering::Relaxed)
                || options.duration.is_some_and(|d| started.elapsed() >= d);
            let mut busy = false;
            // The configuration at start, and again whenever it changes (a
            // calibration loaded): each is a metadata record; the last wins.
            while let Ok(Some(c)) = config.receive() {
                let c = c.payload();
                let m = metadata(
                    &c.toml(),
                    &ipc::from_fixed(&c.daemon_version),
                    c.calibration_hash,
                );
                recorder.set_metadata(m)?;
            }
            // At most a batch of ticks before health and events get their
            // turn: a lockstep daemon that waits for this recorder never lets
            // the state buffer run dry, and health (a 64-report buffer) and
            // events must not overflow meanwhile.
            for _ in 0..STATE_BATCH {
                let Ok(Some(sample)) = state.receive() else {
                    break;
                };
                recorder.state(sample.payload())?;
                busy = true;
            }
            // A report or event of a new run (its seq went back) can come
            // while ticks of the run before still wait in the state buffer:
            // those are recorded first, in the run they belong to (the new
            // run's first tick among them then starts its file).
            while let Ok(Some(sample)) = health.receive() {
                if recorder.health_starts_a_run(sample.payload()) {
                    record_waiting_ticks(&mut recorder, &state)?;
                }
                recorder.health(sample.payload())?;
                busy = true;
            }
            while let Ok(Some(sample)) = events.receive() {
                if recorder.event_starts_a_run(sample.payload()) {
                    record_waiting_ticks(&mut recorder, &state)?;
                }
                recorder.event(sample.payload())?;
                busy = true;
            }
            recorder.maintain()?;
            if stopping && !busy {
                break;
            }
            if !busy {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(())
    };
    match run() {
        Ok(()) => {
            let held = recorder.held_later();
            recorder.finish().or_else(|e| {
                failed(&e);
                Ok(held.report(&e))
            })
        }
        Err(e) => {
            failed(&e);
            Ok(recorder.held(&e))
        }
    }
}

/// Records every tick waiting in the state subscriber's buffer.
fn record_waiting_ticks(
    recorder: &mut Recorder,
    state: &ipc::StateSubscriber,
) -> Result<(), RecordError> {
    while let Ok(Some(sample)) = state.receive() {
        recorder.state(sample.payload())?;
    }
    Ok(())
}

/// A recorder running on its own thread.
#[derive(Debug)]
pub struct RecorderThread {
    stop: std::sync::Arc<AtomicBool>,
    failure: Arc<AtomicI32>,
    handle: std::thread::JoinHandle<Result<RecordReport, String>>,
}

impl RecorderThread {
    /// Starts [`record`] on a thread of its own and returns once it has
    /// subscribed (so that a lockstep daemon started after it misses
    /// nothing).
    pub fn spawn(ipc_config: &IpcConfig, options: &LogOptions) -> Result<Self, String> {
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let failure = Arc::new(AtomicI32::new(0));
        let thread_failure = Arc::clone(&failure);
        let (ready_tx, ready_rx) = std::sync::mpsc::sync_channel(1);
        let (ipc_config, options, thread_stop) = (
            ipc_config.clone(),
            options.clone(),
            std::sync::Arc::clone(&stop),
        );
        let handle = std::thread::Builder::new()
            .name("daq-record".into())
            .spawn(move || {
                record_reporting(
                    &ipc_config,
                    &options,
                    &thread_stop,
                    |_| {
                        let _ = ready_tx.send(());
                    },
                    &thread_failure,
                )
            })
            .map_err(|e| format!("cannot start the recorder thread: {e}"))?;
        if ready_rx.recv().is_err() {
            return Err(match handle.join() {
                Ok(Err(e)) => e,
                _ => "the recorder thread ended during set-up".into(),
            });
        }
        Ok(Self {
            stop,
            failure,
            handle,
        })
    }

    /// 0 while it records; once its file has failed, the OS error number
    /// (28: ENOSPC) or -1. The loop reads it every tick.
    pub fn failure(&self) -> Arc<AtomicI32> {
        Arc::clone(&self.failure)
    }

    /// Ends a recording that must not stand (the daemon did not start):
    /// stops the thread and removes the files it made.
    pub fn discard(self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Ok(Ok(report)) = self.handle.join() {
            for file in &report.files {
                let _ = std::fs::remove_file(file);
            }
        }
    }

    /// Records what is still buffered, finishes the file and reports.
    pub fn finish(self) -> Result<RecordReport, String> {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .join()
            .unwrap_or_else(|_| Err("the recorder thread panicked".into()))
    }
}
