//! The exceptions the package raises, each carrying the project's own
//! message (it names the prefix, the file or the key).

use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;

create_exception!(
    _native,
    RigError,
    PyException,
    "Something the rig or its daemon did not do; the message says what and why."
);
create_exception!(
    _native,
    NoDaemonError,
    RigError,
    "No daqd answers on this IPC prefix and root (the message names both)."
);
create_exception!(
    _native,
    RefusedError,
    RigError,
    "The daemon refused a command; `args[0]` is its reason."
);
create_exception!(
    _native,
    RecordError,
    PyValueError,
    "A record that cannot be read as asked (the message names the file)."
);
create_exception!(
    _native,
    NotMcapError,
    RecordError,
    "The file is not an MCAP file."
);
create_exception!(
    _native,
    TruncatedRecordError,
    RecordError,
    "The record ends before its footer (cut short); `lenient=True` reads its complete chunks."
);
create_exception!(
    _native,
    DamagedRecordError,
    RecordError,
    "A chunk or another part fails its CRC; `lenient=True` reads past it."
);

create_exception!(
    _native,
    IdentificationError,
    RecordError,
    "A record that does not identify the rig's model (daq-ident's refusal: what it lacks and the way out)."
);

/// Adds the exceptions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("RigError", py.get_type::<RigError>())?;
    m.add("NoDaemonError", py.get_type::<NoDaemonError>())?;
    m.add("RefusedError", py.get_type::<RefusedError>())?;
    m.add("RecordError", py.get_type::<RecordError>())?;
    m.add("IdentificationError", py.get_type::<IdentificationError>())?;
    m.add("NotMcapError", py.get_type::<NotMcapError>())?;
    m.add(
        "TruncatedRecordError",
        py.get_type::<TruncatedRecordError>(),
    )?;
    m.add("DamagedRecordError", py.get_type::<DamagedRecordError>())?;
    Ok(())
}
