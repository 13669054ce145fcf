//! The record's files: the metadata's names, how a record file is created,
//! and an MCAP error said as the system says it.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;

/// Name of the metadata record.
pub const METADATA_NAME: &str = "daqd";

/// The metadata key of a split file (and of every file after a restart):
/// JSON, `{"index": 3, "run_first_file": "t-0000.mcap", "run_first_seq": 1,
/// "continues": "t-0002.mcap", "continues_after_seq": 5997}`. `index` is
/// the file's number; `run_first_file` the run's first file; the
/// `continues` keys only in a file that continues a run begun in an
/// earlier file: the ticks up to `continues_after_seq` (the seq the
/// previous file ended at) are in the earlier files, from `run_first_seq`
/// in `run_first_file`.
pub const SPLIT_KEY: &str = "split";

/// What a file's [`SPLIT_KEY`] says it continues: the previous file's name
/// and the seq it ended at, if it continues a run.
pub fn split_continues(metadata: &BTreeMap<String, String>) -> Option<(String, u64)> {
    let v: serde_json::Value = serde_json::from_str(metadata.get(SPLIT_KEY)?).ok()?;
    Some((
        v["continues"].as_str()?.to_owned(),
        v["continues_after_seq"].as_u64()?,
    ))
}

/// The mode of a record: the user and the group read it, no one else (a
/// record holds the lab's configuration and its data).
pub const RECORD_MODE: u32 = 0o640;

/// Creates a new record file: never over an existing one (a record is the
/// lab's evidence, and a crashed one is still to be recovered: deleting it
/// must be the operator's own act), with [`RECORD_MODE`].
pub fn create_record_file(path: &Path) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(RECORD_MODE)
        .open(path)
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                std::io::Error::new(
                    e.kind(),
                    "exists: a record is never overwritten (remove it yourself, or name another file)",
                )
            } else {
                e
            }
        })
}

/// What went wrong: for an MCAP error that is an I/O error, the OS's
/// reason ("No space left on device (os error 28)").
pub(crate) fn reason(error: &mcap::McapError) -> String {
    match error {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}
