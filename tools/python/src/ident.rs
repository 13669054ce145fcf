//! Identification for Python: daq-ident's own fit (`calib::ident`, the
//! output-error fit of Eq. 12 with its uncertainties and refusals) on a
//! record, its results as dicts, and the fit's segments simulated with the
//! identified and with the configured model, for a figure of the response.

use std::path::{Path, PathBuf};

use calib::ident::fit::{Fit, KEEP_NAMES, Kept};
use calib::ident::lumped::{Lumped, NAMES};
use calib::ident::simulate::simulate;
use calib::ident::{Identification, TorqueScale, compare, identify_recording};
use daq::config::DriverConfig;
use daq_record::{Recording, read_recording};
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::IdentificationError;

/// The combinations to hold at the configured model's value, from their
/// names (`inertia`, `gravity`, `coulomb`, `damping`).
fn kept(keep: &[String]) -> PyResult<Kept> {
    if let Some(bad) = keep.iter().find(|k| !KEEP_NAMES.contains(&k.as_str())) {
        return Err(PyValueError::new_err(format!(
            "keep: expected combinations among {}, got `{bad}`",
            KEEP_NAMES.join(", ")
        )));
    }
    Ok(std::array::from_fn(|i| {
        keep.iter().any(|k| k == KEEP_NAMES[i])
    }))
}

/// Where the torque scale comes from, by daq-ident's name for it.
fn torque_scale(scale: &str) -> PyResult<TorqueScale> {
    match scale {
        "cells" => Ok(TorqueScale::Cells),
        "configured" => Ok(TorqueScale::Configured),
        other => Err(PyValueError::new_err(format!(
            "scale: expected `cells` (the load cells' moment) or `configured` (the configured m2 and l), got `{other}`"
        ))),
    }
}

/// The record at `path`, its configuration completed from `config_toml`
/// when given (a recovered copy has none; one that has its own refuses
/// another, as `daq-ident --config` does).
fn recording(path: &Path, config_toml: Option<&str>) -> PyResult<Recording> {
    let mut rec = read_recording(path, false).map_err(crate::record::raise)?;
    if let Some(text) = config_toml {
        if rec
            .metadata
            .get("config")
            .is_some_and(|t| !t.trim().is_empty())
        {
            return Err(PyValueError::new_err(format!(
                "{}: carries the configuration it was taken with: config is only for a record without one (a recovered copy)",
                path.display()
            )));
        }
        let config = daq::Config::from_toml_str(text)
            .map_err(|e| PyValueError::new_err(format!("config: {e}")))?;
        rec.metadata.insert("config".to_owned(), config.to_toml());
    }
    Ok(rec)
}

/// Identifies Eq. 12 from the excited ticks of the record at `path`, as
/// `daq-ident` does: `keep` holds combinations at the configured model's
/// values, `scale` (`cells` or `configured`) gives the torque scale,
/// `config_toml` the configuration a record without its own was taken with.
/// Returns a dict (see `balance_rig.identify`); a record that does not
/// identify the model raises `IdentificationError` with daq-ident's reason.
#[pyfunction]
#[pyo3(signature = (path, keep = Vec::new(), scale = "cells", config_toml = None))]
pub fn identify<'py>(
    py: Python<'py>,
    path: PathBuf,
    keep: Vec<String>,
    scale: &str,
    config_toml: Option<&str>,
) -> PyResult<Bound<'py, PyDict>> {
    let kept = kept(&keep)?;
    let scale = torque_scale(scale)?;
    let rec = recording(&path, config_toml)?;
    let id = py
        .detach(|| identify_recording(&rec, &path, kept, scale))
        .map_err(|e| IdentificationError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    let configured = configured(&id);
    d.set_item("combinations", combinations(py, &id.fit, &configured)?)?;
    d.set_item("derived", derived(py, &id)?)?;
    d.set_item("model_json", json(&id.identified.model)?)?;
    d.set_item(
        "fragment",
        calib::ident::fragment::fragment(&path.display().to_string(), &id.fit, &id.identified),
    )?;
    d.set_item("scale", scale_dict(py, &id)?)?;
    d.set_item("truth", truth(py, &id)?)?;
    figures(&d, &id)?;
    d.set_item("response", response(py, &id, &configured)?)?;
    Ok(d)
}

/// The configured model's combinations (the fit's start), with Table 1's
/// Coulomb friction, as `identify_recording` takes them.
fn configured(id: &Identification) -> Lumped {
    Lumped::of_model(
        &id.data.config.model,
        drivers::mock::PlantParams::default().fc,
        0.0,
    )
}

/// `value` as JSON text (a `[model]` for Python's `json.loads`).
fn json(value: &impl serde::Serialize) -> PyResult<String> {
    serde_json::to_string(value).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The four combinations: name, unit, value, uncertainties, configured.
fn combinations<'py>(
    py: Python<'py>,
    fit: &Fit,
    configured: &Lumped,
) -> PyResult<Bound<'py, PyList>> {
    let (values, start) = (fit.lumped.to_array(), configured.to_array());
    let list = PyList::empty(py);
    for (i, (name, unit)) in NAMES.iter().enumerate() {
        let c = PyDict::new(py);
        c.set_item("name", *name)?;
        c.set_item("key", KEEP_NAMES[i])?;
        c.set_item("unit", *unit)?;
        c.set_item("value", values[i])?;
        c.set_item("sigma", fit.sigma[i])?;
        c.set_item("sigma_with_kept", fit.sigma_with_kept[i])?;
        c.set_item("configured", start[i])?;
        c.set_item("kept", fit.kept[i])?;
        list.append(c)?;
    }
    Ok(list)
}

/// The identified `[model]`'s parameters with their uncertainties.
fn derived<'py>(py: Python<'py>, id: &Identification) -> PyResult<Bound<'py, PyList>> {
    let list = PyList::empty(py);
    for x in &id.identified.derived {
        let c = PyDict::new(py);
        c.set_item("key", x.key)?;
        c.set_item("unit", x.unit)?;
        c.set_item("value", x.value)?;
        c.set_item("sigma", x.sigma)?;
        list.append(c)?;
    }
    Ok(list)
}

/// The torque scale from the cells, when taken from them.
fn scale_dict<'py>(py: Python<'py>, id: &Identification) -> PyResult<Option<Bound<'py, PyDict>>> {
    let Some(s) = &id.identified.scale else {
        return Ok(None);
    };
    let d = PyDict::new(py);
    d.set_item("ka_over_ra", s.gain)?;
    d.set_item("sigma", s.sigma)?;
    d.set_item("ticks", s.ticks)?;
    d.set_item("rms_N_m", s.rms)?;
    Ok(Some(d))
}

/// On a record of the mock, its true parameters (the record's
/// `[mock.plant]`): the combinations and the `[model]` that is the truth
/// (viscous friction in `kb`, as the identified one holds it).
fn truth<'py>(py: Python<'py>, id: &Identification) -> PyResult<Option<Bound<'py, PyDict>>> {
    let config = &id.data.config;
    if config.driver != DriverConfig::Mock {
        return Ok(None);
    }
    let plant = &config.mock.plant;
    let d = PyDict::new(py);
    d.set_item("combinations", Lumped::of_plant(plant).to_array().to_vec())?;
    d.set_item("model_json", json(&compare::true_model(plant))?)?;
    d.set_item("plant_json", json(plant)?)?;
    Ok(Some(d))
}

/// The fit's and the data's figures, into `d`.
fn figures(d: &Bound<'_, PyDict>, id: &Identification) -> PyResult<()> {
    d.set_item("rms_rad", id.fit.rms_rad)?;
    d.set_item("count_rad", id.data.count_rad)?;
    d.set_item("residuals", id.fit.residuals)?;
    d.set_item("iterations", id.fit.iterations)?;
    d.set_item("segments", id.fit.segments.len())?;
    d.set_item("segment_s", calib::ident::fit::SEGMENT_S)?;
    d.set_item("excited_ticks", id.data.ticks())?;
    d.set_item("stretches", id.data.stretches.len())?;
    d.set_item("left_out", id.data.left_out())?;
    let early = id.data.early_end.as_ref().map(|e| {
        format!(
            "the excitation ended after {:.2} s of its {} s (last excited tick seq {}) by {}",
            e.ran_s, e.duration_s, e.last_seq, e.cause
        )
    });
    d.set_item("early_end", early)?;
    let warning =
        calib::ident::mock_disturbance(&id.data.config).map(|k| calib::ident::disturbed_hint(&k));
    d.set_item("warning", warning)
}

/// Every segment of the fit as the fit saw it: the recorded angle (at the
/// middle of its count) and the voltage, and Eq. 12 simulated under that
/// voltage from the segment's fitted first state with the identified and
/// with the configured model; `t_s` from the first excited tick.
fn response<'py>(
    py: Python<'py>,
    id: &Identification,
    configured: &Lumped,
) -> PyResult<Bound<'py, PyDict>> {
    let (data, fit) = (&id.data, &id.fit);
    let n: usize = fit.segments.iter().map(|s| s.len).sum();
    let (mut t, mut seg) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut q, mut v) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut ident, mut conf) = (vec![0.0; n], vec![0.0; n]);
    let first = data.stretches.first().map_or(0, |s| s.first_seq);
    let mut at = 0;
    for (k, s) in fit.segments.iter().enumerate() {
        let st = &data.stretches[s.stretch];
        let range = s.start..s.start + s.len;
        let vs = &st.v[range.clone()];
        simulate(&fit.lumped, s.x0, vs, data.dt, &mut ident[at..at + s.len]);
        simulate(configured, s.x0, vs, data.dt, &mut conf[at..at + s.len]);
        for i in range.clone() {
            t.push((st.first_seq - first + i as u64) as f64 * data.dt);
            seg.push(k as u32);
        }
        q.extend_from_slice(&st.q[range]);
        v.extend_from_slice(vs);
        at += s.len;
    }
    let d = PyDict::new(py);
    d.set_item("t_s", t.into_pyarray(py))?;
    d.set_item("segment", seg.into_pyarray(py))?;
    d.set_item("q_rad", q.into_pyarray(py))?;
    d.set_item("v_V", v.into_pyarray(py))?;
    d.set_item("q_identified_rad", ident.into_pyarray(py))?;
    d.set_item("q_configured_rad", conf.into_pyarray(py))?;
    Ok(d)
}
