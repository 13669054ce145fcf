//! The daemon's live services for Python: the tick state as raw
//! `TickState` records (224 bytes each, `#[repr(C)]`, no padding: a NumPy
//! structured array on the Python side, no Python object per tick), with
//! the gaps counted as docs/ipc.md D5 says, and the health reports and
//! events as JSON (the MCAP recorder's encoding).

use std::time::{Duration, Instant};

use daq_ipc::{self as ipc, Event, Health, IpcConfig, TickState};
use iceoryx2::node::Node;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ServiceName;
use iceoryx2::prelude::ipc::Service;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::PortFactory as _;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::commands::{ipc_config, seconds, whereabouts};
use crate::errors::{NoDaemonError, RigError};

/// How long a wait sleeps between looks at the port: well under a tick.
const POLL: Duration = Duration::from_micros(200);

fn open_node(config: &IpcConfig) -> PyResult<Node<Service>> {
    ipc::node(config, "balance_rig_py")
        .map_err(|e| RigError::new_err(format!("{e} ({})", whereabouts(config))))
}

/// The bytes of one tick state, as the daemon laid it out.
pub fn tick_bytes(s: &TickState) -> &[u8] {
    // SAFETY: `TickState` is `#[repr(C)]`, `Copy`, of integers and floats
    // only, with no padding (docs/ipc.md; daq/tests/ipc_layout.rs checks
    // every offset): each of its bytes is initialised.
    unsafe {
        std::slice::from_raw_parts(std::ptr::from_ref(s).cast::<u8>(), size_of::<TickState>())
    }
}

/// Counts a subscriber's ticks as docs/ipc.md D5 says: a `seq` gap is a
/// lost tick; a `seq` not above the last is a new run (the daemon
/// restarted).
#[derive(Debug, Default, Clone, Copy)]
pub struct GapCount {
    /// The last `seq` taken.
    pub last_seq: Option<u64>,
    /// Ticks lost between the ticks taken, all runs.
    pub lost: u64,
    /// Runs of lost ticks.
    pub gaps: u64,
    /// New runs seen after the first.
    pub restarts: u64,
    /// Ticks taken.
    pub received: u64,
}

impl GapCount {
    /// Counts tick `seq`.
    pub fn count(&mut self, seq: u64) {
        match self.last_seq {
            Some(last) if seq <= last => self.restarts += 1,
            Some(last) if seq > last + 1 => {
                self.lost += seq - last - 1;
                self.gaps += 1;
            }
            _ => {}
        }
        self.last_seq = Some(seq);
        self.received += 1;
    }
}

/// A subscriber to the daemon's tick state.
#[pyclass(unsendable, module = "balance_rig._native")]
pub struct StateStream {
    config: IpcConfig,
    subscriber: ipc::StateSubscriber,
    count: GapCount,
    _node: Node<Service>,
}

#[pymethods]
impl StateStream {
    /// Subscribes to `prefix`'s state with a buffer of `buffer` ticks (at
    /// most the daemon's `[ipc] state_buffer`), waiting up to `wait` s for
    /// the daemon to create the service: it is opened, never created
    /// (docs/ipc.md O1: a service a client created has the client's
    /// settings, and the daemon would refuse it). No service by then
    /// raises `NoDaemonError`. A lockstep daemon that waits for
    /// subscribers counts this one from here (D3: call `receive` soon).
    #[new]
    #[pyo3(signature = (prefix = "rig/", root = "", buffer = 1024, wait = 0.0))]
    fn new(py: Python<'_>, prefix: &str, root: &str, buffer: usize, wait: f64) -> PyResult<Self> {
        let config = ipc_config(prefix, root)?;
        if buffer == 0 {
            return Err(PyValueError::new_err(
                "buffer: expected at least 1 tick, got 0",
            ));
        }
        let deadline = Instant::now() + wait_for(wait)?;
        let node = open_node(&config)?;
        let subscriber = loop {
            match open_state(&node, &config, buffer)? {
                Some(subscriber) => break subscriber,
                None if Instant::now() < deadline => {
                    py.check_signals()?;
                    py.detach(|| std::thread::sleep(Duration::from_millis(20)));
                }
                None => {
                    return Err(NoDaemonError::new_err(format!(
                        "no daqd publishes {}: is it running? ({})",
                        ipc::service_name(&config, "state"),
                        whereabouts(&config)
                    )));
                }
            }
        };
        Ok(Self {
            config,
            subscriber,
            count: GapCount::default(),
            _node: node,
        })
    }

    /// Takes up to `max` ticks, waiting up to `timeout` s for the first
    /// (0: not at all): their `TickState` records back to back (an empty
    /// `bytes` when none came). Ctrl-C ends the wait.
    #[pyo3(signature = (max = 65536, timeout = 0.0))]
    fn receive<'py>(
        &mut self,
        py: Python<'py>,
        max: usize,
        timeout: f64,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let deadline = Instant::now() + wait_for(timeout)?;
        let mut out = Vec::with_capacity(size_of::<TickState>() * max.min(4096));
        let mut taken = 0;
        loop {
            while taken < max {
                match self.subscriber.receive() {
                    Ok(Some(sample)) => {
                        let tick = sample.payload();
                        self.count.count(tick.seq);
                        out.extend_from_slice(tick_bytes(tick));
                        taken += 1;
                    }
                    Ok(None) => break,
                    Err(e) => {
                        return Err(RigError::new_err(format!(
                            "{}: cannot receive: {e:?}",
                            ipc::service_name(&self.config, "state")
                        )));
                    }
                }
            }
            if taken > 0 || Instant::now() >= deadline {
                return Ok(PyBytes::new(py, &out));
            }
            py.check_signals()?;
            py.detach(|| std::thread::sleep(POLL));
        }
    }

    /// The ticks lost between those taken (docs/ipc.md D5), all runs.
    #[getter]
    fn lost(&self) -> u64 {
        self.count.lost
    }

    /// Runs of lost ticks.
    #[getter]
    fn gaps(&self) -> u64 {
        self.count.gaps
    }

    /// How often `seq` went back: the daemon restarted.
    #[getter]
    fn restarts(&self) -> u64 {
        self.count.restarts
    }

    /// Ticks taken.
    #[getter]
    fn received(&self) -> u64 {
        self.count.received
    }

    /// The last `seq` taken, if any.
    #[getter]
    fn last_seq(&self) -> Option<u64> {
        self.count.last_seq
    }
}

/// Opens the state service (`None` while it does not exist) and
/// subscribes to it with `buffer` samples, at most the service's own.
fn open_state(
    node: &Node<Service>,
    config: &IpcConfig,
    buffer: usize,
) -> PyResult<Option<ipc::StateSubscriber>> {
    let full = ipc::service_name(config, "state");
    let fail = |e: String| RigError::new_err(format!("{full}: {e}"));
    let name = ServiceName::new(&full).map_err(|e| fail(format!("{e:?}")))?;
    let service = match node
        .service_builder(&name)
        .publish_subscribe::<TickState>()
        .open()
    {
        Ok(service) => service,
        Err(PublishSubscribeOpenError::DoesNotExist) => return Ok(None),
        Err(e) => return Err(fail(format!("{e:?}"))),
    };
    let most = service.static_config().subscriber_max_buffer_size();
    service
        .subscriber_builder()
        .buffer_size(buffer.min(most))
        .create()
        .map(Some)
        .map_err(|e| fail(format!("{e:?}")))
}

/// A wait's `timeout`: 0 or more seconds, at most an hour.
fn wait_for(timeout: f64) -> PyResult<Duration> {
    if timeout == 0.0 {
        Ok(Duration::ZERO)
    } else {
        seconds("timeout", timeout)
    }
}

enum Port {
    Health(Subscriber<Service, Health, ()>),
    Events(Subscriber<Service, Event, ()>),
}

/// A subscriber to the health reports or to the events.
#[pyclass(unsendable, module = "balance_rig._native")]
pub struct Reports {
    port: Port,
    _node: Node<Service>,
}

#[pymethods]
impl Reports {
    /// Subscribes to `prefix`'s `service`: `health` (a new subscriber
    /// gets the latest report) or `events` (the latest few, then each).
    #[new]
    #[pyo3(signature = (service, prefix = "rig/", root = ""))]
    fn new(service: &str, prefix: &str, root: &str) -> PyResult<Self> {
        let config = ipc_config(prefix, root)?;
        let node = open_node(&config)?;
        let fail = |e: ipc::IpcError| RigError::new_err(e.to_string());
        let port = match service {
            "health" => Port::Health(ipc::open_health_subscriber(&node, &config).map_err(fail)?),
            "events" => Port::Events(ipc::open_events_subscriber(&node, &config).map_err(fail)?),
            other => {
                return Err(PyValueError::new_err(format!(
                    "service: expected `health` or `events`, got {other:?}"
                )));
            }
        };
        Ok(Self { port, _node: node })
    }

    /// Every report or event that came, as a JSON list (waiting up to
    /// `timeout` s for the first; an empty list when none came).
    #[pyo3(signature = (timeout = 0.0))]
    fn receive(&self, py: Python<'_>, timeout: f64) -> PyResult<String> {
        let deadline = Instant::now() + wait_for(timeout)?;
        loop {
            let json = match &self.port {
                Port::Health(s) => drain(s),
                Port::Events(s) => drain(s),
            }?;
            if json != "[]" || Instant::now() >= deadline {
                return Ok(json);
            }
            py.check_signals()?;
            py.detach(|| std::thread::sleep(Duration::from_millis(1)));
        }
    }
}

/// What `subscriber` holds, as a JSON list.
fn drain<T>(subscriber: &Subscriber<Service, T, ()>) -> PyResult<String>
where
    T: std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + serde::Serialize + Copy,
{
    let mut all = Vec::new();
    while let Some(sample) = subscriber
        .receive()
        .map_err(|e| RigError::new_err(format!("cannot receive: {e:?}")))?
    {
        all.push(*sample.payload());
    }
    serde_json::to_string(&all).map_err(|e| RigError::new_err(e.to_string()))
}
