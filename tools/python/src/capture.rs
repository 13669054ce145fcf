//! A stretch of the daemon's live state, taken on a thread of its own while
//! Python does something else: into memory (ticks, health, events) or into
//! an MCAP file through daq-log's own recorder (`daq_record::RecorderThread`,
//! the same code as `daq-log` and `daqd --record`).

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use daq_ipc::{self as ipc, Event, Health, IpcConfig, TickState};
use daq_record::{LogOptions, RecorderThread, Recording, Split};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::commands::{ipc_config, whereabouts};
use crate::errors::RigError;

/// What the memory capture's thread took.
#[derive(Default)]
struct Taken {
    states: Vec<TickState>,
    health: Vec<Health>,
    events: Vec<Event>,
}

type MemoryThread = std::thread::JoinHandle<Result<Taken, String>>;

enum Running {
    Memory(Arc<AtomicBool>, MemoryThread),
    File(RecorderThread),
    Done,
}

/// Takes the daemon's state, health and events into memory until `stop`
/// is set, then what is still buffered. `ready` is told once subscribed.
fn take(
    config: &IpcConfig,
    buffer: usize,
    stop: &AtomicBool,
    ready: std::sync::mpsc::SyncSender<Result<(), String>>,
) -> Result<Taken, String> {
    let open = || -> Result<_, ipc::IpcError> {
        let node = ipc::node(config, "balance_rig_capture")?;
        let health = ipc::open_health_subscriber(&node, config)?;
        let events = ipc::open_events_subscriber(&node, config)?;
        // The state last (a lockstep daemon may be waiting for it, D3).
        let state = ipc::open_state_subscriber(&node, config, buffer)?;
        Ok((node, health, events, state))
    };
    let (_node, health, events, state) = match open() {
        Ok(ports) => {
            let _ = ready.send(Ok(()));
            ports
        }
        Err(e) => {
            let _ = ready.send(Err(e.to_string()));
            return Err(e.to_string());
        }
    };
    let mut taken = Taken::default();
    let fail = |e: String| format!("{}: {e}", whereabouts(config));
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        let mut busy = false;
        while let Some(s) = state.receive().map_err(|e| fail(format!("{e:?}")))? {
            taken.states.push(*s.payload());
            busy = true;
        }
        while let Some(h) = health.receive().map_err(|e| fail(format!("{e:?}")))? {
            taken.health.push(*h.payload());
        }
        while let Some(e) = events.receive().map_err(|e| fail(format!("{e:?}")))? {
            taken.events.push(*e.payload());
        }
        if stopping && !busy {
            return Ok(taken);
        }
        if !busy {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

/// A capture of the daemon's live services, running until `finish`.
#[pyclass(unsendable, module = "balance_rig._native")]
pub struct Capture {
    running: Running,
}

#[pymethods]
impl Capture {
    /// Starts taking `prefix`'s services: into memory, or with `path` into
    /// that MCAP file through daq-log's recorder (`split_size`: start a new
    /// file after this many bytes, as `daq-log --split-size`). Returns once
    /// subscribed, so that a lockstep daemon started after it misses
    /// nothing.
    #[new]
    #[pyo3(signature = (prefix = "rig/", root = "", path = None, buffer = 1024, split_size = None))]
    fn new(
        py: Python<'_>,
        prefix: &str,
        root: &str,
        path: Option<PathBuf>,
        buffer: usize,
        split_size: Option<u64>,
    ) -> PyResult<Self> {
        let config = ipc_config(prefix, root)?;
        if buffer == 0 {
            return Err(PyValueError::new_err(
                "buffer: expected at least 1 tick, got 0",
            ));
        }
        let running = match path {
            Some(path) => {
                let options = LogOptions {
                    path,
                    split: Split {
                        size: split_size,
                        ..Split::default()
                    },
                    buffer,
                    duration: None,
                };
                let thread = py
                    .detach(|| RecorderThread::spawn(&config, &options))
                    .map_err(RigError::new_err)?;
                Running::File(thread)
            }
            None => {
                let stop = Arc::new(AtomicBool::new(false));
                let (tx, rx) = std::sync::mpsc::sync_channel(1);
                let thread_stop = Arc::clone(&stop);
                let handle = std::thread::Builder::new()
                    .name("balance-rig-capture".into())
                    .spawn(move || take(&config, buffer, &thread_stop, tx))
                    .map_err(|e| RigError::new_err(format!("cannot start a thread: {e}")))?;
                match py.detach(move || rx.recv()) {
                    Ok(Ok(())) => Running::Memory(stop, handle),
                    Ok(Err(e)) => return Err(RigError::new_err(e)),
                    Err(_) => return Err(RigError::new_err("the capture thread ended at start")),
                }
            }
        };
        Ok(Self { running })
    }

    /// Stops, takes what is still buffered, and returns a dict: in memory
    /// `ticks` (the CSV export's columns), `t0_ns`, `health` and `events`
    /// (JSON lists) and `loss` (as a record's); to a file `report`, the
    /// recorder's report as JSON (files, ticks, gaps, missing, ...).
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        match std::mem::replace(&mut self.running, Running::Done) {
            Running::Memory(stop, handle) => {
                stop.store(true, Ordering::Relaxed);
                let taken = py
                    .detach(|| handle.join())
                    .map_err(|_| RigError::new_err("the capture thread panicked"))?
                    .map_err(RigError::new_err)?;
                let rec = Recording {
                    states: taken.states,
                    health: taken.health,
                    events: taken.events,
                    ..Recording::default()
                };
                d.set_item("ticks", crate::columns::columns(py, &rec.states)?)?;
                d.set_item("t0_ns", rec.states.first().map_or(0, |s| s.time_ns))?;
                let json = |e: serde_json::Error| RigError::new_err(e.to_string());
                d.set_item("health", serde_json::to_string(&rec.health).map_err(json)?)?;
                d.set_item("events", serde_json::to_string(&rec.events).map_err(json)?)?;
                d.set_item("loss", crate::record::loss(py, &rec)?)?;
            }
            Running::File(thread) => {
                let report = py.detach(|| thread.finish()).map_err(RigError::new_err)?;
                let json =
                    serde_json::to_string(&report).map_err(|e| RigError::new_err(e.to_string()))?;
                d.set_item("report", json)?;
            }
            Running::Done => return Err(RigError::new_err("this capture has already finished")),
        }
        Ok(d)
    }
}
