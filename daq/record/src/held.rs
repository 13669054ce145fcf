//! What a failed recording holds, read back from its last file.

use std::path::PathBuf;

use crate::error::RecordError;
use crate::read::read_recording;
use crate::report::RecordReport;

/// What a failed recording holds, to be read back from its last file.
#[derive(Debug, Clone)]
pub struct Held {
    /// What the files before the current one hold.
    pub(crate) rolled: RecordReport,
    /// The report at the current file's last sync.
    pub(crate) synced: RecordReport,
    /// The current file.
    pub(crate) path: Option<PathBuf>,
    /// Ticks received in all.
    pub(crate) received: u64,
}

impl Held {
    /// The report of what the files hold, the file having failed with
    /// `error`: read back from the failed file (its intact chunks), or,
    /// unreadable, the report at the last sync.
    pub fn report(self, error: &RecordError) -> RecordReport {
        let read = self
            .path
            .as_deref()
            .and_then(|p| read_recording(p, true).ok().map(|r| (p, r)));
        let mut held = match read {
            Some((path, rec)) => {
                let mut held = self.rolled;
                for tick in &rec.states {
                    held.count_tick(tick.seq);
                }
                for event in &rec.events {
                    held.count_event(event);
                }
                held.health += rec.health.len() as u64;
                held.bytes += std::fs::metadata(path).map_or(0, |m| m.len());
                held.runs = held.runs.max(u64::from(held.states > 0));
                held
            }
            None => self.synced,
        };
        held.lost_in_failure = self.received.saturating_sub(held.states);
        held.failed_by(error)
    }
}
