//! The mock rig in lockstep for Python: `daq::Lockstep` (the mock rig and
//! the daemon's control stack, tick by tick in virtual time), each tick as
//! the daemon would publish it, returned as the CSV export's NumPy columns
//! and, when asked, recorded to MCAP by daq-log's recorder as
//! daq-experiment records its runs (the configuration in the metadata, the
//! stop at the duration), so that `daq-ident` and `read_record` take it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use daq::Config;
use daq_ipc::TickState;
use daq_record::{Recorder, Split};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::RigError;

/// The longest run, s of virtual time (an hour: 3.6 million ticks at 1 kHz).
const LONGEST_S: f64 = 3600.0;

/// The configuration from TOML text or JSON text (a Python dict), checked
/// as daqd checks its file; its errors name the key.
fn config(toml_text: Option<&str>, json_text: Option<&str>) -> PyResult<Config> {
    let text = match (toml_text, json_text) {
        (Some(_), Some(_)) => {
            return Err(PyValueError::new_err(
                "config: give TOML text or a dict, not both",
            ));
        }
        (Some(t), None) => t.to_owned(),
        (None, Some(j)) => {
            let value: toml::Value = serde_json::from_str(j)
                .map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
            toml::to_string(&value).map_err(|e| PyValueError::new_err(format!("config: {e}")))?
        }
        (None, None) => String::new(),
    };
    Config::from_toml_str(&text).map_err(|e| PyValueError::new_err(format!("config: {e}")))
}

/// Runs the mock rig in lockstep for `seconds` of virtual time with the
/// configuration `config_toml` (TOML text) or `config_json` (a dict as
/// JSON; neither: the defaults), set up first for `scenario` (`none`,
/// `e1`, `e2`, `e3`: the paper's experiment's disturbance, controller and
/// compensation) when given; every tick recorded to the new MCAP file
/// `record` when given (never over an existing file). Returns a dict of
/// `ticks` (the CSV export's columns) and `config` (the effective
/// configuration as TOML).
#[pyfunction]
#[pyo3(signature = (seconds, config_toml = None, config_json = None, scenario = None, record = None))]
pub fn lockstep<'py>(
    py: Python<'py>,
    seconds: f64,
    config_toml: Option<&str>,
    config_json: Option<&str>,
    scenario: Option<&str>,
    record: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= LONGEST_S) {
        return Err(PyValueError::new_err(format!(
            "seconds: expected virtual seconds above 0 and at most {LONGEST_S}, got {}",
            daq_core::check::readable(seconds)
        )));
    }
    let mut config = config(config_toml, config_json)?;
    if let Some(name) = scenario {
        config = daq::experiment::scenario(&config, name)
            .map_err(|e| PyValueError::new_err(format!("scenario: {e}")))?;
    }
    let mut recorder = record.as_deref().map(start_record).transpose()?;
    if let Some(r) = &mut recorder {
        r.set_metadata(metadata(&config))
            .map_err(|e| RigError::new_err(format!("record: {e}")))?;
    }
    let states = py
        .detach(|| run(&config, seconds, recorder))
        .map_err(RigError::new_err)?;
    let d = PyDict::new(py);
    d.set_item("ticks", crate::columns::columns(py, &states)?)?;
    d.set_item("config", config.to_toml())?;
    Ok(d)
}

/// A new record at `path`, refused (the message names it) when it exists.
fn start_record(path: &Path) -> PyResult<Recorder> {
    Recorder::create(path, Split::default()).map_err(|e| RigError::new_err(e.to_string()))
}

/// The record's metadata, as daq-experiment writes it: the configuration
/// run, its calibration, what ran, the version.
fn metadata(config: &Config) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("config".to_owned(), config.to_toml()),
        (
            "calibration".to_owned(),
            toml::to_string_pretty(&config.calibration).unwrap_or_default(),
        ),
        (
            "experiment".to_owned(),
            "balance_rig.lockstep: the mock rig in lockstep from Python".to_owned(),
        ),
        (
            "daemon_version".to_owned(),
            env!("CARGO_PKG_VERSION").to_owned(),
        ),
    ])
}

/// Runs `config` for `seconds`, each tick kept and recorded to `recorder`
/// when given; the record ends with the stop at the duration (docs/ipc.md,
/// E4: readers then know it whole to its end).
fn run(
    config: &Config,
    seconds: f64,
    mut recorder: Option<Recorder>,
) -> Result<Vec<TickState>, String> {
    let mut sim = daq::Lockstep::new(config).map_err(|e| format!("config: {e}"))?;
    let mut states = Vec::with_capacity((seconds / sim.period()).round() as usize);
    let mut failure = None;
    sim.run(seconds, |t| {
        if let Some(r) = &mut recorder
            && failure.is_none()
        {
            failure = r.state(&t.state).err();
        }
        states.push(t.state);
    })
    .map_err(|e| format!("the mock rig failed: {e}"))?;
    let Some(mut r) = recorder else {
        return Ok(states);
    };
    if let Some(e) = failure {
        return Err(format!("record: {e}"));
    }
    if let Some(last) = states.last() {
        r.event(&daq::lockstep::duration_stop(last))
            .map_err(|e| format!("record: {e}"))?;
    }
    r.finish().map_err(|e| format!("record: {e}"))?;
    Ok(states)
}
