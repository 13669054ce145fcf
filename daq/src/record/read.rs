//! Reading a recording back: for export, plots, replay and tests, and
//! recovering what a crash left.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use enumset::enum_set;
use mcap::read::{LinearReader, Options};
use mcap::records::Record;
use mcap::{MessageStream, WriteOptions};

use super::writer::{EVENTS_TOPIC, GAPS_TOPIC, HEALTH_TOPIC, METADATA_NAME, STATE_TOPIC};
use crate::ipc::{Event, Health, TickState};

/// Why a recording could not be read; every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("{}: cannot read: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The reason.
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{}: not an MCAP file (no MCAP magic at the start)", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file ends before its footer: a recording cut short.
    #[error("{}: truncated or damaged MCAP ({reason}); `daq-log recover` saves every complete chunk", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// What the reader found.
        reason: String,
    },
    /// A message could not be decoded.
    #[error("{}: message {index} on {topic}: {reason}", path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// Its index in the file.
        index: usize,
        /// What is wrong.
        reason: String,
    },
    /// The output file could not be written (recovery).
    #[error("{}: cannot write: {reason}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The reason.
        reason: String,
    },
}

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
    /// Set when the file was cut short and only its complete chunks were read.
    pub truncated: Option<String>,
}

fn load(path: &Path) -> Result<Vec<u8>, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    Ok(bytes)
}

/// Reads `path`. A truncated file is an error unless `lenient`, in which
/// case every message of its complete chunks is returned and `truncated`
/// says what was lost.
pub fn read_recording(path: &Path, lenient: bool) -> Result<Recording, ReadError> {
    let bytes = load(path)?;
    let mut rec = Recording::default();
    let options = enum_set!(Options::IgnoreEndMagic);
    // Metadata records sit outside chunks: a linear pass finds them, even
    // in a truncated file.
    if let Ok(reader) = LinearReader::new_with_options(&bytes, options) {
        for record in reader {
            match record {
                Ok(Record::Metadata(m)) if m.name == METADATA_NAME => rec.metadata = m.metadata,
                Ok(_) => {}
                Err(_) => break,
            }
        }
    }
    let stream =
        MessageStream::new_with_options(&bytes, if lenient { options } else { enum_set!() })
            .map_err(|e| ReadError::Truncated {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
    for (index, message) in stream.enumerate() {
        let message = match message {
            Ok(m) => m,
            Err(e) if lenient => {
                rec.truncated = Some(e.to_string());
                break;
            }
            Err(e) => {
                return Err(ReadError::Truncated {
                    path: path.to_path_buf(),
                    reason: e.to_string(),
                });
            }
        };
        let topic = message.channel.topic.as_str();
        let bad = |reason: serde_json::Error| ReadError::BadMessage {
            path: path.to_path_buf(),
            topic: topic.to_owned(),
            index,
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
    }
    if !lenient && bytes.len() < 2 * mcap::MAGIC.len() + 8 {
        return Err(ReadError::Truncated {
            path: path.to_path_buf(),
            reason: "too short".into(),
        });
    }
    Ok(rec)
}

/// What a recovery saved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recovered {
    /// Messages saved.
    pub messages: u64,
    /// Whether the input was cut short (else it was whole already).
    pub was_truncated: bool,
}

/// Copies every message of `input`'s complete chunks, and its metadata,
/// into a new, whole MCAP file `output`.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, ReadError> {
    let bytes = load(input)?;
    let options = enum_set!(Options::IgnoreEndMagic);
    let fail = |reason: String| ReadError::Write {
        path: output.to_path_buf(),
        reason,
    };
    let file = super::writer::create_record_file(output).map_err(|e| fail(e.to_string()))?;
    let mut writer = WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .library(concat!("daq-log recover ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|e| fail(e.to_string()))?;
    if let Ok(reader) = LinearReader::new_with_options(&bytes, options) {
        for record in reader {
            match record {
                Ok(Record::Metadata(m)) => {
                    writer.write_metadata(&m).map_err(|e| fail(e.to_string()))?
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
    }
    let mut messages = 0;
    let mut was_truncated = false;
    let stream =
        MessageStream::new_with_options(&bytes, options).map_err(|e| ReadError::Truncated {
            path: input.to_path_buf(),
            reason: e.to_string(),
        })?;
    for message in stream {
        match message {
            Ok(m) => {
                writer.write(&m).map_err(|e| fail(e.to_string()))?;
                messages += 1;
            }
            Err(_) => {
                was_truncated = true;
                break;
            }
        }
    }
    writer.finish().map_err(|e| fail(e.to_string()))?;
    if !was_truncated {
        was_truncated = MessageStream::new(&bytes)
            .map(|s| s.into_iter().any(|m| m.is_err()))
            .unwrap_or(true);
    }
    Ok(Recovered {
        messages,
        was_truncated,
    })
}
