//! Reading a record for Python: `daq_record::read_recording` (regular
//! files only, mapped, every chunk's CRC checked), its ticks as the CSV
//! export's NumPy columns, and the record's loss report as `daq-log info`
//! counts it.

use std::path::PathBuf;

use daq_record::{self as record, Part, ReadError, RecordReport, Recording};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{DamagedRecordError, NotMcapError, RecordError, TruncatedRecordError};

/// The exception for a record that cannot be read, with the reader's
/// message (it names the file).
pub(crate) fn raise(e: ReadError) -> PyErr {
    let text = e.to_string();
    match e {
        ReadError::NotMcap { .. } => NotMcapError::new_err(text),
        ReadError::Truncated { .. } => TruncatedRecordError::new_err(text),
        ReadError::Damaged { .. } => DamagedRecordError::new_err(text),
        ReadError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            pyo3::exceptions::PyFileNotFoundError::new_err(text)
        }
        _ => RecordError::new_err(text),
    }
}

/// What a record lacks, counted as `daq-log info` counts it (docs/ipc.md
/// D5: before its first tick, the gaps, after its last; a split file's
/// earlier ticks are in its earlier files, not lacking).
pub fn coverage(rec: &Recording) -> RecordReport {
    let mut report = RecordReport {
        continues: record::split_continues(&rec.metadata),
        ..RecordReport::default()
    };
    for tick in &rec.states {
        report.count_tick(tick.seq);
    }
    for event in &rec.events {
        report.count_event(event);
    }
    report
}

/// The loss report of `rec` as a dict: `ticks_missing` (all it lacks),
/// `gaps` and `missing` (between its first and last tick), `first_seq`,
/// `last_seq`, `daemon_last_seq`, `runs` (the seq went back: the daemon
/// restarted within it), `text` (daq-log info's words), the damaged parts
/// skipped (`damaged`, `damaged_chunks`), `truncated`, `not_read`, the
/// chunks read and those without a CRC, and the logger's gap reports.
pub fn loss<'py>(py: Python<'py>, rec: &Recording) -> PyResult<Bound<'py, PyDict>> {
    let report = coverage(rec);
    let d = PyDict::new(py);
    d.set_item("ticks_missing", report.lost())?;
    d.set_item("gaps", report.gaps)?;
    d.set_item("missing", report.missing)?;
    d.set_item("first_seq", report.first_seq)?;
    d.set_item("last_seq", report.last_seq)?;
    d.set_item("daemon_last_seq", report.daemon_last_seq)?;
    let backs = rec.states.windows(2).filter(|w| w[1].seq <= w[0].seq);
    d.set_item("runs", backs.count() + 1)?;
    d.set_item("text", report.coverage_text())?;
    let damaged: Vec<String> = rec.damage.iter().map(ToString::to_string).collect();
    d.set_item("damaged", damaged)?;
    let chunks = rec
        .damage
        .iter()
        .filter(|x| matches!(x.part, Part::Chunk(_)));
    d.set_item("damaged_chunks", chunks.count())?;
    d.set_item("truncated", rec.truncated.clone())?;
    d.set_item("not_read", rec.left_out.clone())?;
    d.set_item("chunks", rec.chunks)?;
    d.set_item("unverified_chunks", rec.unverified_chunks)?;
    d.set_item("gap_reports", rec.gap_reports)?;
    Ok(d)
}

/// Reads the record at `path`: a dict of `ticks` (the CSV export's
/// columns as NumPy arrays), `t0_ns`, `health` and `events` (JSON lists),
/// `metadata` (the daemon's record: config, calibration, versions, start)
/// and `loss` (see `loss`). A damaged or truncated record raises, as
/// daq-export refuses it, unless `lenient`: then its intact chunks are
/// read and `loss` names what was skipped.
#[pyfunction]
#[pyo3(signature = (path, lenient = false))]
pub fn read_record<'py>(
    py: Python<'py>,
    path: PathBuf,
    lenient: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let rec = py
        .detach(|| record::read_recording(&path, lenient))
        .map_err(raise)?;
    let d = PyDict::new(py);
    d.set_item("ticks", crate::columns::columns(py, &rec.states)?)?;
    d.set_item("t0_ns", rec.states.first().map_or(0, |s| s.time_ns))?;
    let json = |e: serde_json::Error| RecordError::new_err(e.to_string());
    d.set_item("health", serde_json::to_string(&rec.health).map_err(json)?)?;
    d.set_item("events", serde_json::to_string(&rec.events).map_err(json)?)?;
    d.set_item("metadata", rec.metadata.clone())?;
    d.set_item("loss", loss(py, &rec)?)?;
    Ok(d)
}
