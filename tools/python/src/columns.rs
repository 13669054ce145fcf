//! Tick states as the CSV export's columns (`tools::csv::HEADER`: the
//! names, with their units, and the values `daq-export` writes), each a
//! NumPy array built here: no Python object per tick.

use daq_ipc::TickState;
use numpy::IntoPyArray;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The values of CSV column `name` over `states`, as a NumPy array; `t0_ns`
/// is the time that becomes `t_s = 0` (daq-export's: the first tick's).
/// A column this does not know is an error naming it (the CSV grew one).
fn column<'py>(
    py: Python<'py>,
    name: &str,
    states: &[TickState],
    t0_ns: u64,
) -> PyResult<Bound<'py, PyAny>> {
    fn each<'py, T: numpy::Element>(
        py: Python<'py>,
        states: &[TickState],
        f: impl Fn(&TickState) -> T,
    ) -> Bound<'py, PyAny> {
        states
            .iter()
            .map(f)
            .collect::<Vec<T>>()
            .into_pyarray(py)
            .into_any()
    }
    let cell = |i: usize| move |s: &TickState| s.cell_force[i];
    let raw = |i: usize| move |s: &TickState| s.cell_raw[i];
    Ok(match name {
        "seq" => each(py, states, |s| s.seq),
        "t_s" => each(py, states, |s| {
            s.time_ns.saturating_sub(t0_ns) as f64 * 1e-9
        }),
        "state" => each(py, states, |s| s.state),
        "faults" => each(py, states, |s| s.faults),
        "counts" => each(py, states, |s| s.counts),
        "q_rad" => each(py, states, |s| s.q),
        "qd_rad_s" => each(py, states, |s| s.qd),
        "u_N_m" => each(py, states, |s| s.u),
        "tau_hat_N_m" => each(py, states, |s| s.tau_hat),
        "v_cmd_V" => each(py, states, |s| s.v_cmd),
        "v_applied_V" => each(py, states, |s| s.v_applied),
        "pxc_m" => each(py, states, |s| s.pxc),
        "pxm_m" => each(py, states, |s| s.pxm),
        "pym_m" => each(py, states, |s| s.pym),
        "cell0_N" => each(py, states, cell(0)),
        "cell1_N" => each(py, states, cell(1)),
        "cell2_N" => each(py, states, cell(2)),
        "cell3_N" => each(py, states, cell(3)),
        "cell0_raw" => each(py, states, raw(0)),
        "cell1_raw" => each(py, states, raw(1)),
        "cell2_raw" => each(py, states, raw(2)),
        "cell3_raw" => each(py, states, raw(3)),
        "flags" => each(py, states, |s| s.flags),
        "wake_latency_us" => each(py, states, |s| f64::from(s.wake_latency_ns) * 1e-3),
        "true_q_rad" => each(py, states, |s| s.truth_q),
        "true_qd_rad_s" => each(py, states, |s| s.truth_qd),
        "true_tau_p_N_m" => each(py, states, |s| s.truth_tau_p),
        "true_zmp_m" => each(py, states, |s| s.truth_zmp),
        other => {
            return Err(PyRuntimeError::new_err(format!(
                "CSV column `{other}` (tools::csv::HEADER) has no NumPy column here"
            )));
        }
    })
}

/// Every CSV column of `states`, in the CSV's order, as a dict of NumPy
/// arrays; `t_s` counts from the first tick, as daq-export's does.
pub fn columns<'py>(py: Python<'py>, states: &[TickState]) -> PyResult<Bound<'py, PyDict>> {
    let t0 = states.first().map_or(0, |s| s.time_ns);
    let dict = PyDict::new(py);
    for name in tools::csv::HEADER.split(',') {
        dict.set_item(name, column(py, name, states, t0)?)?;
    }
    Ok(dict)
}
