//! The mock rig in lockstep for Python: `daq::Lockstep` (the mock rig and
//! the daemon's control stack, tick by tick in virtual time), each tick as
//! the daemon would publish it (`tools::tick::from_lockstep`), returned as
//! the CSV export's NumPy columns.

use daq::Config;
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
/// compensation) when given. Returns a dict of `ticks` (the CSV export's
/// columns) and `config` (the effective configuration as TOML).
#[pyfunction]
#[pyo3(signature = (seconds, config_toml = None, config_json = None, scenario = None))]
pub fn lockstep<'py>(
    py: Python<'py>,
    seconds: f64,
    config_toml: Option<&str>,
    config_json: Option<&str>,
    scenario: Option<&str>,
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
    let run = |config: &Config| -> Result<Vec<daq_ipc::TickState>, String> {
        let mut sim = daq::Lockstep::new(config).map_err(|e| format!("config: {e}"))?;
        let mut states = Vec::with_capacity((seconds / sim.period()).round() as usize);
        sim.run(seconds, |t| {
            states.push(t.state);
        })
        .map_err(|e| format!("the mock rig failed: {e}"))?;
        Ok(states)
    };
    let states = py.detach(|| run(&config)).map_err(RigError::new_err)?;
    let d = PyDict::new(py);
    d.set_item("ticks", crate::columns::columns(py, &states)?)?;
    d.set_item("config", config.to_toml())?;
    Ok(d)
}
