//! `balance_rig._native`: the project's own Rust for Python. The pure
//! Python package `balance_rig` (beside this crate) wraps it with
//! dataclasses, pandas and NumPy; nothing here re-implements the wire or
//! the file format, it calls the daemon's and the tools' code:
//!
//! - [`commands`]: the command client (`daq_ipc::request`) and the stop
//!   socket's disarm (`daq_ipc::stop::disarm`), as daqctl sends them;
//! - [`live`]: the state subscriber, its ticks as raw `TickState` records
//!   (a NumPy structured array on the Python side) with the gaps counted as
//!   docs/ipc.md D5 says, and the health and event subscribers;
//! - [`capture`]: a stretch of live state kept in memory, or recorded to
//!   MCAP by daq-log's own recorder;
//! - [`record`]: `daq_record::read_recording` with its CRC checks and the
//!   record's loss report, its ticks as NumPy columns;
//! - [`lockstep`]: `daq::Lockstep`, the mock rig and the daemon's control
//!   stack in virtual time, recorded to MCAP when asked;
//! - [`ident`]: daq-ident's fit of the rig's Eq. 12 (`calib::ident`) on a
//!   record, with the fit's segments simulated for a figure;
//! - [`columns`]: tick states as the CSV export's columns.

use pyo3::prelude::*;

pub mod capture;
pub mod columns;
pub mod commands;
pub mod errors;
pub mod ident;
pub mod live;
pub mod lockstep;
pub mod record;

/// The module `balance_rig._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    m.add("IPC_VERSION", daq_ipc::IPC_VERSION)?;
    m.add("TICK_STATE_SIZE", size_of::<daq_ipc::TickState>())?;
    m.add("CSV_HEADER", tools::csv::HEADER)?;
    // Whether this module was built optimised (`[profile.python]`) or as a
    // dev build, for the figures bench/speed.py prints.
    m.add("OPTIMISED", !cfg!(debug_assertions))?;
    // Each command kind by daqctl's name for it (`arm`, `clear-fault`, ...).
    let kinds = pyo3::types::PyDict::new(m.py());
    for kind in 1..=daq_ipc::command_kind::EXCITE {
        kinds.set_item(daq_ipc::text::command_name(kind), kind)?;
    }
    m.add("COMMAND_KINDS", kinds)?;
    m.add_class::<commands::Client>()?;
    m.add_function(wrap_pyfunction!(commands::disarm, m)?)?;
    m.add_function(wrap_pyfunction!(commands::check_prefix, m)?)?;
    m.add_function(wrap_pyfunction!(commands::root_dir, m)?)?;
    m.add_class::<live::StateStream>()?;
    m.add_class::<live::Reports>()?;
    m.add_class::<capture::Capture>()?;
    m.add_function(wrap_pyfunction!(record::read_record, m)?)?;
    m.add_function(wrap_pyfunction!(lockstep::lockstep, m)?)?;
    m.add_function(wrap_pyfunction!(ident::identify, m)?)?;
    Ok(())
}
