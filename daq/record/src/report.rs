//! What a recording holds and lost: the report daq-log prints, and the
//! daemon restarts it noticed.

use std::path::PathBuf;

use serde::Serialize;

use crate::error::RecordError;
use daq_ipc::Event;

/// A daemon restart the recorder noticed: one run ended there and the
/// next went to a new file (one record never mixes two runs).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Restart {
    /// What showed it ("seq went back from 3912 to 1").
    pub why: String,
    /// The last file of the run before.
    pub ended: PathBuf,
    /// The first file of the next run.
    pub next: PathBuf,
    /// Every file of the run before, in order (`ended` the last).
    pub run_files: Vec<PathBuf>,
    /// Of those, the ones `--keep-total` had deleted when it ended.
    pub deleted: Vec<PathBuf>,
}

/// "the first run", "the second run", ..., "run 7".
fn nth_run(n: u64) -> String {
    match n {
        1 => "the first run".into(),
        2 => "the second run".into(),
        3 => "the third run".into(),
        n => format!("run {n}"),
    }
}

impl Restart {
    /// Where run `run` (this restart ended it) is, by its files:
    /// "rt.mcap holds the first run", "the first run ends in tm-0002.mcap
    /// (its files tm-0000..tm-0002)", naming the files `--keep-total`
    /// deleted as deleted.
    pub fn run_text(&self, run: u64) -> String {
        let nth = nth_run(run);
        let gone = |p: &PathBuf| self.deleted.contains(p);
        let stem = |p: &PathBuf| {
            p.file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into_owned())
        };
        let last = self.ended.display();
        match self.run_files.as_slice() {
            [] | [_] if gone(&self.ended) => {
                format!("{nth} was in {last}, deleted by --keep-total")
            }
            [] | [_] => format!("{last} holds {nth}"),
            [first, .., end] => {
                let deleted: Vec<String> = self
                    .run_files
                    .iter()
                    .filter(|p| gone(p))
                    .map(&stem)
                    .collect();
                let note = match deleted.len() {
                    0 => String::new(),
                    n if n == self.run_files.len() => "; all deleted by --keep-total".to_owned(),
                    _ => format!("; {} deleted by --keep-total", deleted.join(", ")),
                };
                format!(
                    "{nth} ends in {last}{} (its files {}..{}{note})",
                    if gone(&self.ended) {
                        ", deleted by --keep-total"
                    } else {
                        ""
                    },
                    stem(first),
                    stem(end)
                )
            }
        }
    }
}

/// What a recording holds, at the end.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct RecordReport {
    /// The files written, in order.
    pub files: Vec<PathBuf>,
    /// Tick state messages.
    pub states: u64,
    /// Health messages.
    pub health: u64,
    /// Event messages.
    pub events: u64,
    /// Runs of missing tick sequence numbers.
    pub gaps: u64,
    /// Tick sequence numbers missing in all (between the first and the
    /// last recorded).
    pub missing: u64,
    /// Bytes on disk.
    pub bytes: u64,
    /// The first tick recorded (the daemon numbers its ticks from 1).
    pub first_seq: Option<u64>,
    /// The last tick recorded.
    pub last_seq: Option<u64>,
    /// The daemon's last tick, when its stop event was recorded.
    pub daemon_last_seq: Option<u64>,
    /// Why the file failed while recording (a full disk), naming it. The
    /// counts are then of what the file held at its last sync, and every
    /// tick after that is lacking.
    pub failed: Option<String>,
    /// Daemon runs recorded: 1, and one more for every restart (each run
    /// in files of its own). `first_seq`, `last_seq` and
    /// `daemon_last_seq` are the last run's.
    pub runs: u64,
    /// Every restart noticed, in order.
    pub restarts: Vec<Restart>,
    /// Ticks the runs before the last lacked at their ends (before the
    /// recorder's first tick of each, after its last).
    pub earlier_runs_lack: u64,
    /// Of a split file read on its own (`daq-log info`): the file it
    /// continues and the last seq that file (or one before it) holds: the
    /// ticks up to it are in the earlier files of the record, not lacking.
    #[serde(skip)]
    pub continues: Option<(String, u64)>,
    /// Of a file that failed: ticks the recorder received that the file
    /// does not hold (after its last intact chunk): lost, with every tick
    /// after them.
    pub lost_in_failure: u64,
}

impl RecordReport {
    /// Counts tick `seq` (in the order received); returns the gap before
    /// it, `(first missing, how many)`, if there is one. The recorder and
    /// `daq-log info` count a record's ticks with this alone.
    pub fn count_tick(&mut self, seq: u64) -> Option<(u64, u64)> {
        let gap = self
            .last_seq
            .filter(|last| seq > last + 1)
            .map(|last| (last + 1, seq - last - 1));
        if let Some((_, missing)) = gap {
            self.gaps += 1;
            self.missing += missing;
        }
        self.first_seq.get_or_insert(seq);
        self.last_seq = Some(seq);
        self.states += 1;
        gap
    }

    /// Counts an event: the daemon's stop event tells its last tick.
    pub fn count_event(&mut self, e: &Event) {
        if e.kind == daq_ipc::event_kind::STOP {
            self.daemon_last_seq = Some(e.tick_seq);
        }
        self.events += 1;
    }

    /// Ticks the daemon published before the recorder's first (of a
    /// continuation file, [`Self::continues`], those after the earlier
    /// files' last).
    pub fn before_join(&self) -> u64 {
        let held = self.continues.as_ref().map_or(0, |c| c.1);
        self.first_seq
            .map_or(0, |first| first.saturating_sub(1).saturating_sub(held))
    }

    /// Ticks the daemon published after the recorder's last (known once
    /// the daemon's stop event was recorded, or told by the daemon).
    pub fn after_leave(&self) -> Option<u64> {
        let last = self.last_seq.unwrap_or(0);
        self.daemon_last_seq.map(|end| end.saturating_sub(last))
    }

    /// This report, of a file that failed with `error`.
    pub fn failed_by(self, error: &RecordError) -> Self {
        Self {
            failed: Some(error.to_string()),
            ..self
        }
    }

    /// Every tick the record lacks, start and end included.
    pub fn lost(&self) -> u64 {
        self.earlier_runs_lack
            + self.before_join()
            + self.missing
            + self.after_leave().unwrap_or(if self.failed.is_some() {
                self.lost_in_failure
            } else {
                0
            })
    }

    /// A new run begins (the daemon restarted): the run before's ends are
    /// counted into [`Self::earlier_runs_lack`] and the per-run figures
    /// start again.
    pub(crate) fn next_run(&mut self, restart: Restart) {
        self.earlier_runs_lack += self.before_join() + self.after_leave().unwrap_or(0);
        self.first_seq = None;
        self.last_seq = None;
        self.daemon_last_seq = None;
        self.runs += 1;
        self.restarts.push(restart);
    }

    /// "N ticks before the recorder joined, N missing in M gaps, N after it
    /// left" (or "... after it failed: why"), as a person reads it.
    pub fn coverage_text(&self) -> String {
        let after = match (self.after_leave(), &self.failed) {
            (Some(n), None) => format!("{n} after it left"),
            (None, None) => "the daemon was still running when it left".to_owned(),
            (Some(n), Some(why)) => format!("{n} after it failed: {why}"),
            (None, Some(why)) => format!(
                "every tick after seq {} ({}the daemon was still running when it failed: {why})",
                self.last_seq.unwrap_or(0),
                match self.lost_in_failure {
                    0 => String::new(),
                    n => format!("{n} received after it were lost with the file, and "),
                }
            ),
        };
        let earlier = if self.runs > 1 {
            format!(
                " ({} runs: the last run's ends; {} more at the ends of the runs before)",
                self.runs, self.earlier_runs_lack
            )
        } else {
            String::new()
        };
        let start = match &self.continues {
            Some((file, last)) => format!(
                "continues {file} (ticks before seq {} are in the earlier files){}",
                last + 1,
                match self.before_join() {
                    0 => String::new(),
                    n => format!(", {n} lost between them and this file's first"),
                }
            ),
            None => format!("{} ticks before the recorder joined", self.before_join()),
        };
        format!(
            "{start}, {} missing in {} gaps, {after}{earlier}",
            self.missing, self.gaps
        )
    }
}
