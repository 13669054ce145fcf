//! Recovering a damaged or cut record: every intact chunk copied into a new
//! file.

use std::io::BufWriter;
use std::path::Path;

use mcap::WriteOptions;

use crate::damage::Damage;
use crate::error::ReadError;
use crate::file::{create_record_file, reason};
use crate::verify::{self, Item};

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
    let file = create_record_file(output).map_err(|e| fail(e.to_string()))?;
    let _partial = crate::shrink::remove_if_shrunk(output);
    let copied = copy(&bytes, file).map_err(|e| {
        let _ = std::fs::remove_file(output);
        match e {
            Copy::Write(e) => fail(format!("{}; the partial copy was removed", reason(&e))),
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
