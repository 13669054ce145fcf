//! Reading a recording back: for export, plots, replay and tests, and
//! recovering what a crash or a damaged disk left.
//!
//! Every reader here goes through [`super::verify`]: regular files only,
//! memory-mapped, every chunk's CRC (and the data section's and the
//! summary's) checked before its data is used. A damaged record is refused
//! by name; [`recover`] keeps its intact chunks.

use std::collections::BTreeMap;

use std::path::Path;

use daq_ipc::{Event, Health, TickState};

use crate::damage::Damage;
use crate::error::ReadError;
use crate::file::METADATA_NAME;
use crate::schema::{EVENTS_TOPIC, GAPS_TOPIC, HEALTH_TOPIC, STATE_TOPIC};
use crate::verify::{self, Item};

/// A recording in memory.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Tick states in file order.
    pub states: Vec<TickState>,
    /// Health reports.
    pub health: Vec<Health>,
    /// Events.
    pub events: Vec<Event>,
    /// Gap reports the logger wrote.
    pub gap_reports: usize,
    /// The `daqd` metadata record (config, calibration, versions, start).
    pub metadata: BTreeMap<String, String>,
    /// Chunks read (each verified, where its writer stored a CRC).
    pub chunks: usize,
    /// Of those, chunks without a CRC: not verifiable.
    pub unverified_chunks: usize,
    /// Set when the file was cut short and only its complete chunks were read.
    pub truncated: Option<String>,
    /// What is damaged (only a lenient read returns a damaged recording:
    /// what it holds is the intact part).
    pub damage: Vec<Damage>,
    /// What outside the chunks was not read, unverifiable (the metadata of
    /// a record whose data section's CRC fails).
    pub left_out: Option<String>,
}

/// Reads `path`, verifying it. A truncated or damaged file is an error
/// unless `lenient`, in which case every message of its intact chunks is
/// returned, `truncated` says what was cut and `damage` what is damaged.
pub fn read_recording(path: &Path, lenient: bool) -> Result<Recording, ReadError> {
    let bytes = verify::open(path)?;
    let mut rec = Recording::default();
    let mut index = 0;
    let scanned = verify::scan(&bytes, |item| {
        let message = match item {
            Item::Metadata(m) if m.name == METADATA_NAME => {
                rec.metadata = m.metadata;
                return Ok(());
            }
            Item::Message(m) => m,
            _ => return Ok(()),
        };
        let topic = message.channel.topic.as_str();
        let this = index;
        index += 1;
        let bad = |reason: serde_json::Error| ReadError::BadMessage {
            path: path.to_path_buf(),
            topic: topic.to_owned(),
            index: this,
            reason: reason.to_string(),
        };
        match topic {
            STATE_TOPIC => rec
                .states
                .push(serde_json::from_slice(&message.data).map_err(bad)?),
            HEALTH_TOPIC => rec
                .health
                .push(serde_json::from_slice(&message.data).map_err(bad)?),
            EVENTS_TOPIC => rec
                .events
                .push(serde_json::from_slice(&message.data).map_err(bad)?),
            GAPS_TOPIC => rec.gap_reports += 1,
            _ => {}
        }
        Ok(())
    })?;
    rec.chunks = scanned.chunks;
    rec.unverified_chunks = scanned.unverified;
    rec.truncated = scanned.truncated;
    rec.damage = scanned.damage;
    rec.left_out = scanned.left_out;
    if !lenient {
        if !rec.damage.is_empty() {
            return Err(ReadError::Damaged {
                path: path.to_path_buf(),
                damage: rec.damage,
            });
        }
        if let Some(reason) = rec.truncated {
            return Err(ReadError::Truncated {
                path: path.to_path_buf(),
                reason,
            });
        }
    }
    Ok(rec)
}
