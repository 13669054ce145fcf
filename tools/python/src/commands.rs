//! Commanding the daemon: one `Command` on the command service and its
//! `Reply`, as `daqctl` sends them, and the disarm on the stop socket,
//! which no other client can lock out (daqctl's `disarm`).

use std::time::Duration;

use daq_core::supervisor::State;
use daq_ipc::{self as ipc, Command, IpcConfig, stop};
use iceoryx2::node::Node;
use iceoryx2::prelude::ipc::Service;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::errors::{NoDaemonError, RigError};

/// The `[ipc]` settings of the daemon at `prefix` under iceoryx2 root
/// `root` (empty: this user's default, `/tmp/iceoryx2-<uid>`), checked as daqd checks its own: a
/// prefix daqd refuses names no daemon.
pub fn ipc_config(prefix: &str, root: &str) -> PyResult<IpcConfig> {
    let config = IpcConfig {
        prefix: prefix.to_owned(),
        root: root.to_owned(),
        ..IpcConfig::default()
    };
    config
        .validate()
        .map_err(|e| PyValueError::new_err(format!("prefix {prefix:?}, root {root:?}: {e}")))?;
    Ok(config)
}

/// Where the daemon was looked for, for a message.
pub fn whereabouts(config: &IpcConfig) -> String {
    format!(
        "prefix {}, iceoryx2 root {}",
        config.prefix_dir(),
        daq_ipc::root::root_dir(config).display()
    )
}

/// Checks `prefix` and `root` as daqd would; raises `ValueError` naming
/// what is wrong.
#[pyfunction]
#[pyo3(signature = (prefix, root = ""))]
pub fn check_prefix(prefix: &str, root: &str) -> PyResult<()> {
    ipc_config(prefix, root).map(|_| ())
}

/// The iceoryx2 root that `root` names, as every program of the workspace
/// resolves it (`daq_ipc::root::root_dir`): `root` itself, or when empty
/// this user's default, `/tmp/iceoryx2-<uid>`.
#[pyfunction]
#[pyo3(signature = (root = ""))]
pub fn root_dir(root: &str) -> String {
    let config = IpcConfig {
        root: root.to_owned(),
        ..IpcConfig::default()
    };
    daq_ipc::root::root_dir(&config).display().to_string()
}

/// The name of a supervisor state code, as daqctl prints it.
pub fn state_name(code: u32) -> &'static str {
    State::from_code(code).map_or("?", State::as_str)
}

/// A seconds argument: above 0 and at most an hour.
pub fn seconds(what: &str, s: f64) -> PyResult<Duration> {
    if s.is_finite() && s > 0.0 && s <= 3600.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(PyValueError::new_err(format!(
            "{what}: expected seconds above 0 and at most 3600, got {}",
            daq_core::check::readable(s)
        )))
    }
}

/// A client of the daemon's command service.
#[pyclass(unsendable, module = "balance_rig._native")]
pub struct Client {
    config: IpcConfig,
    client: ipc::CommandClient,
    _node: Node<Service>,
}

#[pymethods]
impl Client {
    /// Opens the command service of the daemon at `prefix` (under iceoryx2
    /// root `root`, empty for its default).
    #[new]
    #[pyo3(signature = (prefix = "rig/", root = ""))]
    fn new(prefix: &str, root: &str) -> PyResult<Self> {
        let config = ipc_config(prefix, root)?;
        let fail = |e: ipc::IpcError| RigError::new_err(format!("{e} ({})", whereabouts(&config)));
        let node = ipc::node(&config, "balance_rig_py").map_err(fail)?;
        let client = ipc::command_client(&node, &config).map_err(fail)?;
        Ok(Self {
            config,
            client,
            _node: node,
        })
    }

    /// Sends command `kind` (docs/ipc.md, `Command`) with arguments `a`,
    /// `b`, `c` and `text`, and waits up to `timeout` s for the reply:
    /// `(accepted, state name, faults, reason)`. No daemon raises
    /// `NoDaemonError` naming the prefix and root.
    #[pyo3(signature = (kind, a = 0.0, b = 0.0, c = 0.0, text = None, timeout = 2.0))]
    fn send(
        &self,
        kind: u32,
        a: f64,
        b: f64,
        c: f64,
        text: Option<&str>,
        timeout: f64,
    ) -> PyResult<(bool, &'static str, u32, String)> {
        let timeout = seconds("timeout", timeout)?;
        let command = match text {
            Some(t) => Command::with_text(kind, t)
                .map_err(|e| PyValueError::new_err(format!("{t}: {e}")))?,
            None => Command::new(kind, a, b, c),
        };
        // With the GIL held: iceoryx2's ports may not cross threads (and
        // `Python::detach` runs only what is `Send`); a reply comes within
        // a few ticks (docs/ipc.md C2).
        let reply = ipc::request(&self.client, command, timeout);
        match reply {
            Ok(r) => Ok((r.accepted == 1, state_name(r.state), r.faults, r.reason())),
            Err(e) => Err(NoDaemonError::new_err(format!(
                "{e} ({})",
                whereabouts(&self.config)
            ))),
        }
    }

    /// The prefix this client commands, with its trailing `/`.
    #[getter]
    fn prefix(&self) -> String {
        self.config.prefix_dir()
    }
}

/// Disarms the daemon at `prefix` through its stop socket, as `daqctl
/// disarm` does (never blocked by other clients): `(accepted, state,
/// faults, reason)`, the state `disabled` or `FAULT` once the output is
/// off. No daemon raises `NoDaemonError` naming the socket.
#[pyfunction]
#[pyo3(signature = (prefix = "rig/", root = "", timeout = 2.0))]
pub fn disarm(
    py: Python<'_>,
    prefix: &str,
    root: &str,
    timeout: f64,
) -> PyResult<(bool, String, u32, String)> {
    let config = ipc_config(prefix, root)?;
    let timeout = seconds("timeout", timeout)?;
    let answer = py.detach(|| stop::disarm(&config, timeout));
    match answer {
        Ok(stop::StopAnswer::Accepted { state, faults }) => {
            Ok((true, state, faults, "disarmed: output off".to_owned()))
        }
        Ok(stop::StopAnswer::Refused(reason)) => Ok((false, String::new(), 0, reason)),
        Err(e) => Err(NoDaemonError::new_err(e)),
    }
}
