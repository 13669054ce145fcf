//! Reading a recording back: for export, plots, replay and tests, and
//! recovering what a crash or a damaged disk left.
//!
//! Every reader here goes through [`super::verify`]: regular files only,
//! memory-mapped, every chunk's CRC (and the data section's and the
//! summary's) checked before its data is used. A damaged record is refused
//! by name; [`recover`] keeps its intact chunks.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::WriteOptions;

use super::schema::{EVENTS_TOPIC, GAPS_TOPIC, HEALTH_TOPIC, STATE_TOPIC};
use super::verify::{self, Damage, Item};
use super::writer::METADATA_NAME;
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
    /// A FIFO, a device, a folder: a record is read from a regular file
    /// only (a FIFO would block, a device never end).
    #[error("{}: not a regular file ({kind}): a record is read from a regular file only", path.display())]
    NotAFile {
        /// The path.
        path: PathBuf,
        /// What it is: "a FIFO", "a character device", "a directory", ...
        kind: &'static str,
    },
    /// The file does not start with the MCAP magic.
    #[error("{}: not an MCAP file (no MCAP magic at the start)", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file ends before its footer: a recording cut short.
    #[error("{}: truncated: {reason}; `daq-log recover` saves every complete chunk", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
        /// What the reader found.
        reason: String,
    },
    /// A chunk (or another part) fails its CRC or cannot be read: the
    /// record is refused, never read with changed or missing data.
    #[error("{}: damaged: {}; `daq-log recover` saves the intact part", path.display(), describe(damage))]
    Damaged {
        /// The file.
        path: PathBuf,
        /// Every damaged part, in file order.
        damage: Vec<Damage>,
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
    /// Recovery found no intact chunk (and no message) to save: no file
    /// is written.
    #[error("{}: nothing to recover: no intact chunk{}; no file was written", path.display(), reason.as_ref().map_or(String::new(), |r| format!(" ({r})")))]
    NothingToRecover {
        /// The input.
        path: PathBuf,
        /// How the input was cut or damaged, when it was.
        reason: Option<String>,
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

fn describe(damage: &[Damage]) -> String {
    match damage {
        [] => "no part named".into(),
        [one] => one.to_string(),
        [first, rest @ ..] => format!(
            "{first} (and {} more: `daq-log info` lists them)",
            rest.len()
        ),
    }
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

/// What a recovery saved, and what it skipped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages saved.
    pub messages: u64,
    /// Intact chunks they came from.
    pub chunks: usize,
    /// Whether the input was cut short (else it was finished).
    pub was_truncated: bool,
    /// How it was cut short.
    pub truncated: Option<String>,
    /// What was skipped: damaged chunks and bytes, dropped whole.
    pub skipped: Vec<Damage>,
    /// What outside the chunks was not copied, unverifiable (metadata and
    /// attachments without a CRC, when the data section's CRC fails).
    pub left_out: Option<String>,
    /// Messages outside the chunks not copied for that.
    pub loose_dropped: u64,
}

/// Copies every message of `input`'s intact chunks, and its metadata and
/// attachments, into a new, whole MCAP file `output`. A damaged chunk is
/// skipped whole (never copied, so never given a fresh CRC), and the walk
/// goes on at the next chunk that verifies. When the data section's CRC
/// fails, the metadata and the attachments without a CRC of their own are
/// left out too: nothing verifies them. When writing fails (a full disk),
/// or the input shrinks while it is read, the partial output is removed;
/// an input with no intact chunk (cut before its first) is refused, and
/// no output is left.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, ReadError> {
    let bytes = verify::open(input)?;
    let fail = |reason: String| ReadError::Write {
        path: output.to_path_buf(),
        reason,
    };
    let file = super::writer::create_record_file(output).map_err(|e| fail(e.to_string()))?;
    let _partial = super::shrink::remove_if_shrunk(output);
    let copied = copy(&bytes, file).map_err(|e| {
        let _ = std::fs::remove_file(output);
        match e {
            Copy::Write(e) => fail(format!(
                "{}; the partial copy was removed",
                super::writer::reason(&e)
            )),
            Copy::Read(e) => e,
        }
    })?;
    if copied.chunks == 0 && copied.messages == 0 {
        let _ = std::fs::remove_file(output);
        let reason = copied
            .truncated
            .clone()
            .or_else(|| copied.skipped.first().map(ToString::to_string));
        return Err(ReadError::NothingToRecover {
            path: input.to_path_buf(),
            reason,
        });
    }
    Ok(copied)
}

/// Why [`copy`] stopped.
enum Copy {
    /// Reading the input.
    Read(ReadError),
    /// Writing the output.
    Write(mcap::McapError),
}

impl From<ReadError> for Copy {
    fn from(e: ReadError) -> Self {
        Copy::Read(e)
    }
}

/// [`recover`]'s copy of what verifies in `bytes` into `file`.
fn copy(bytes: &[u8], file: std::fs::File) -> Result<Recovered, Copy> {
    let mut writer = WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .library(concat!("daq-log recover ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(Copy::Write)?;
    let scanned = verify::scan(bytes, |item| {
        match item {
            Item::Metadata(m) => writer.write_metadata(&m),
            Item::Message(m) => writer.write(&m),
            Item::Attachment(a) => writer.attach(&a),
        }
        .map_err(Copy::Write)
    })?;
    writer.finish().map_err(Copy::Write)?;
    // The buffer's last bytes reach the file as the writer drops: flushed
    // here, so that a full disk is an error, not lost silently.
    writer
        .into_inner()
        .into_inner()
        .map_err(|e| Copy::Write(mcap::McapError::Io(e.into_error())))?
        .sync_all()
        .map_err(|e| Copy::Write(mcap::McapError::Io(e)))?;
    Ok(Recovered {
        messages: scanned.messages,
        chunks: scanned.chunks,
        was_truncated: scanned.truncated.is_some(),
        truncated: scanned.truncated,
        skipped: scanned.damage,
        left_out: scanned.left_out,
        loose_dropped: scanned.loose_dropped,
    })
}
