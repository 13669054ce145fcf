//! Why a record could not be written or read; every message names the file.

use std::path::PathBuf;

use crate::damage::Damage;
use crate::file::reason;

/// A recording failure, naming the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created, written or synced.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The reason.
        source: std::io::Error,
    },
    /// The MCAP writer failed (an I/O failure says the OS's reason alone).
    #[error("{}: {}", path.display(), reason(source))]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The reason.
        source: mcap::McapError,
    },
}

impl RecordError {
    /// The OS error number behind it (28 for ENOSPC), if there is one.
    pub fn os_error(&self) -> Option<i32> {
        match self {
            RecordError::Io { source, .. } => source.raw_os_error(),
            RecordError::Mcap {
                source: mcap::McapError::Io(io),
                ..
            } => io.raw_os_error(),
            RecordError::Mcap { .. } => None,
        }
    }
}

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
