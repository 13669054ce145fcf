//! Writing a recording: MCAP, zstd-compressed chunks, one channel per
//! service, metadata, and durability: at least once a second the current
//! chunk is closed and the file synced, so a crash or a power cut loses at
//! most about a second.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};
use serde::Serialize;

use daq_ipc::{Event, Health, TickState};

use crate::error::RecordError;
use crate::file::{METADATA_NAME, SPLIT_KEY, create_record_file};
use crate::held::Held;
use crate::report::{RecordReport, Restart};
use crate::schema;

/// When to start a new file, and how much to keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Split {
    /// After the file reaches this many bytes.
    pub size: Option<u64>,
    /// After the file has covered this long, by its ticks' time: a tick
    /// this long or more after the file's first starts the next file, so
    /// that no file spans more (a file without ticks is never split by
    /// time).
    pub time: Option<Duration>,
    /// Delete the oldest split files of this recording's folder once they
    /// together exceed this many bytes (the file being written is kept, and
    /// so is every file whose name the split naming does not produce).
    pub keep_total: Option<u64>,
}

/// A message on the gaps channel.
#[derive(Debug, Clone, Copy, Serialize)]
struct Gap {
    first_missing: u64,
    missing: u64,
    time_ns: u64,
}

struct Channels {
    state: u16,
    health: u16,
    events: u16,
    gaps: u16,
}

/// The file under the MCAP writer, counting what reached it (the end of
/// what was written: a chunk is written whole), so that `--split-size` is
/// checked as chunks are written, at the cost of an add.
struct Counted {
    file: File,
    position: u64,
    written: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl std::io::Write for Counted {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.position += n as u64;
        self.written
            .fetch_max(self.position, std::sync::atomic::Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl std::io::Seek for Counted {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.position = self.file.seek(pos)?;
        Ok(self.position)
    }
}

/// The uncompressed size of a chunk: 4 MiB, and with `--split-size` at most
/// an eighth of it (at least 64 KiB), so that a file exceeds the split size
/// by at most one chunk, a small part of it.
fn chunk_size(split_size: Option<u64>) -> u64 {
    let most = 4 << 20;
    split_size.map_or(most, |size| (size / 8).clamp(64 << 10, most))
}

struct OpenFile {
    writer: Writer<BufWriter<Counted>>,
    /// Bytes that reached the file so far.
    written: std::sync::Arc<std::sync::atomic::AtomicU64>,
    sync: File,
    path: PathBuf,
    /// The time of the file's first tick (for `--split-time`).
    first_tick_ns: Option<u64>,
    channels: Channels,
    sequence: u32,
    /// The `split` metadata value of a split file (JSON): written with
    /// every metadata record of the file.
    split: Option<String>,
}

impl OpenFile {
    fn create(
        path: &Path,
        metadata: Option<&BTreeMap<String, String>>,
        split: Option<String>,
        chunk_size: u64,
    ) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mc = |source| RecordError::Mcap {
            path: path.to_path_buf(),
            source,
        };
        let file = create_record_file(path).map_err(io)?;
        let sync = file.try_clone().map_err(io)?;
        let options = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .chunk_size(Some(chunk_size))
            .profile("")
            .library(concat!("daq-log ", env!("CARGO_PKG_VERSION")));
        let written = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let counted = Counted {
            file,
            position: 0,
            written: std::sync::Arc::clone(&written),
        };
        let mut writer = options.create(BufWriter::new(counted)).map_err(mc)?;
        let none = BTreeMap::new();
        let mut channel = |c: &schema::ChannelSchema| -> Result<u16, RecordError> {
            let data = (c.schema)();
            let id = writer
                .add_schema(c.name, schema::SCHEMA_ENCODING, &data)
                .map_err(mc)?;
            writer
                .add_channel(id, c.topic, schema::MESSAGE_ENCODING, &none)
                .map_err(mc)
        };
        let channels = Channels {
            state: channel(&schema::STATE)?,
            health: channel(&schema::HEALTH)?,
            events: channel(&schema::EVENTS)?,
            gaps: channel(&schema::GAPS)?,
        };
        let mut open = Self {
            writer,
            written,
            sync,
            path: path.to_path_buf(),
            first_tick_ns: None,
            channels,
            sequence: 0,
            split,
        };
        match metadata {
            Some(m) => open.metadata(m)?,
            // No configuration yet: the split key alone, so that the file
            // says what it continues whatever comes.
            None if open.split.is_some() => open.metadata(&BTreeMap::new())?,
            None => {}
        }
        Ok(open)
    }

    fn metadata(&mut self, m: &BTreeMap<String, String>) -> Result<(), RecordError> {
        let mut metadata = m.clone();
        if let Some(split) = &self.split {
            metadata.insert(SPLIT_KEY.to_owned(), split.clone());
        }
        let record = mcap::records::Metadata {
            name: METADATA_NAME.to_owned(),
            metadata,
        };
        self.writer
            .write_metadata(&record)
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    fn write(&mut self, channel: u16, time_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| RecordError::Mcap {
                path: self.path.clone(),
                source,
            })
    }

    /// Closes the current chunk and syncs the data to disk.
    fn sync(&mut self) -> Result<u64, RecordError> {
        self.writer.flush().map_err(|source| RecordError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        let io = |source| RecordError::Io {
            path: self.path.clone(),
            source,
        };
        self.sync.sync_data().map_err(io)?;
        Ok(self.sync.metadata().map_err(io)?.len())
    }

    fn finish(mut self) -> Result<u64, RecordError> {
        self.writer.finish().map_err(|source| RecordError::Mcap {
            path: self.path.clone(),
            source,
        })?;
        let io = |source| RecordError::Io {
            path: self.path.clone(),
            source,
        };
        // The buffer's last bytes (the summary, the footer): flushed here,
        // so that a full disk is an error, not a footer lost silently.
        self.writer
            .into_inner()
            .into_inner()
            .map_err(|e| io(e.into_error()))?;
        self.sync.sync_all().map_err(io)?;
        Ok(self.sync.metadata().map_err(io)?.len())
    }
}

/// A recording in progress: one file, or a series of split files.
pub struct Recorder {
    base: PathBuf,
    /// Whether the files are named after the start time (a folder was
    /// given): `--keep-total` then counts every run's split files.
    by_time: bool,
    split: Split,
    index: u32,
    file: Option<OpenFile>,
    metadata: Option<BTreeMap<String, String>>,
    /// Configurations announced while a run with ticks was being recorded:
    /// a calibration loaded (this run's, written at its next tick) or a new
    /// daemon's (the next run's metadata, when its first tick shows the
    /// restart).
    pending: Vec<BTreeMap<String, String>>,
    /// The last health report's and event's `seq` of the run being
    /// recorded (0: none): each numbers from 1 in a run.
    run_health_seq: u64,
    run_event_seq: u64,
    last_sync: Instant,
    /// The current run's first file (for the split key).
    run_first_file: Option<PathBuf>,
    /// Where the current run's files begin in the report's files.
    run_start: usize,
    /// The files `--keep-total` deleted.
    deleted: Vec<PathBuf>,
    report: RecordReport,
    /// The report at the last sync: what the files surely hold.
    synced: RecordReport,
    /// The report when the current file was opened: what the files before
    /// it hold.
    rolled: RecordReport,
    buffer: Vec<u8>,
}

impl Recorder {
    /// Starts a recording at `path` (with splitting: `stem-0000.mcap`,
    /// `stem-0001.mcap`, ...). When `path` is a folder, the files are named
    /// after the wall-clock start, `rig-20261213T045200Z-0000.mcap`, ..., so
    /// that a restarted logger never overwrites a recording.
    pub fn create(path: &Path, split: Split) -> Result<Self, RecordError> {
        let by_time = path.is_dir();
        let (base, split) = if by_time {
            let stamp: String = humantime::format_rfc3339_seconds(std::time::SystemTime::now())
                .to_string()
                .chars()
                .filter(|c| !matches!(c, '-' | ':'))
                .collect();
            let numbered = Split {
                size: split.size.or(Some(u64::MAX)),
                ..split
            };
            (path.join(format!("rig-{stamp}.mcap")), numbered)
        } else {
            (path.to_path_buf(), split)
        };
        let mut recorder = Self {
            base,
            by_time,
            split,
            index: 0,
            file: None,
            metadata: None,
            pending: Vec::new(),
            run_health_seq: 0,
            run_event_seq: 0,
            last_sync: Instant::now(),
            run_first_file: None,
            run_start: 0,
            deleted: Vec::new(),
            report: RecordReport::default(),
            synced: RecordReport::default(),
            rolled: RecordReport::default(),
            buffer: Vec::with_capacity(2048),
        };
        recorder.open_next(false)?;
        recorder.synced = recorder.report.clone();
        recorder.rolled = recorder.report.clone();
        Ok(recorder)
    }

    fn next_path(&self) -> PathBuf {
        // Without splitting, the file named; after a restart, the next run
        // goes on in the split naming (`stem-0001.mcap`, ...).
        if self.split == Split::default() && self.index == 0 {
            return self.base.clone();
        }
        let stem = self
            .base
            .file_stem()
            .map_or("record".into(), |s| s.to_string_lossy().into_owned());
        let ext = self
            .base
            .extension()
            .map_or("mcap".into(), |s| s.to_string_lossy().into_owned());
        self.base
            .with_file_name(format!("{stem}-{:04}.{ext}", self.index))
    }

    /// Opens the next file; `continues`: it goes on with the run of the
    /// file before (a split), which its split key then says.
    fn open_next(&mut self, continues: bool) -> Result<(), RecordError> {
        let path = self.next_path();
        let name = |p: &Path| {
            p.file_name()
                .map_or(String::new(), |n| n.to_string_lossy().into_owned())
        };
        let previous = self.report.files.last().cloned();
        if !continues || self.run_first_file.is_none() {
            self.run_first_file = Some(path.clone());
        }
        let split = (path != self.base).then(|| {
            let mut v = serde_json::json!({
                "index": self.index,
                "run_first_file": self.run_first_file.as_deref().map(name),
            });
            if let (true, Some(previous), Some(first), Some(last)) = (
                continues,
                &previous,
                self.report.first_seq,
                self.report.last_seq,
            ) {
                v["continues"] = name(previous).into();
                v["continues_after_seq"] = last.into();
                v["run_first_seq"] = first.into();
            }
            v.to_string()
        });
        self.index += 1;
        self.file = Some(OpenFile::create(
            &path,
            self.metadata.as_ref(),
            split,
            chunk_size(self.split.size),
        )?);
        self.report.files.push(path);
        Ok(())
    }

    fn current(&mut self) -> &mut OpenFile {
        self.file.as_mut().expect("a file is open while recording")
    }

    /// Sets (and writes) the file's metadata: every later split file of
    /// the same run gets it too. Announced once the run has ticks, it is
    /// held until the next tick tells whether it is this run's (a
    /// calibration loaded: written then) or a restarted daemon's (the next
    /// run's file gets it).
    pub fn set_metadata(&mut self, metadata: BTreeMap<String, String>) -> Result<(), RecordError> {
        if self.report.last_seq.is_some() {
            self.pending.push(metadata);
            return Ok(());
        }
        self.current().metadata(&metadata)?;
        self.metadata = Some(metadata);
        Ok(())
    }

    /// Writes the configurations held into the current file: they were
    /// this run's.
    fn write_pending(&mut self) -> Result<(), RecordError> {
        for m in std::mem::take(&mut self.pending) {
            self.current().metadata(&m)?;
            self.metadata = Some(m);
        }
        Ok(())
    }

    /// Finishes the current file and opens the next (with the metadata
    /// in force), deleting the oldest beyond `--keep-total`.
    fn roll(&mut self, continues: bool) -> Result<(), RecordError> {
        if let Some(file) = self.file.take() {
            self.report.bytes += file.finish()?;
        }
        self.open_next(continues)?;
        self.prune()?;
        self.synced = self.report.clone();
        self.rolled = self.report.clone();
        Ok(())
    }

    /// The daemon restarted (`why`): the run recorded so far ends with its
    /// file, and the next run starts a file of its own, with the
    /// configuration the new daemon announced (none, if it announced none
    /// yet: never the run before's).
    fn restart(&mut self, why: String) -> Result<(), RecordError> {
        let ended = self.report.files.last().cloned().unwrap_or_default();
        self.metadata = self.pending.pop();
        self.pending.clear();
        self.roll(false)?;
        let next = self.report.files.last().cloned().unwrap_or_default();
        let newest = self.report.files.len().saturating_sub(1);
        let run_files = self.report.files[self.run_start.min(newest)..newest].to_vec();
        self.run_start = newest;
        let deleted = run_files
            .iter()
            // By name: the deleted ones are named as the folder lists them
            // (`./kt-0000.mcap`).
            .filter(|f| self.deleted.iter().any(|d| d.file_name() == f.file_name()))
            .cloned()
            .collect();
        self.report.next_run(Restart {
            why,
            ended,
            next,
            run_files,
            deleted,
        });
        self.run_health_seq = 0;
        self.run_event_seq = 0;
        self.synced = self.report.clone();
        self.rolled = self.report.clone();
        Ok(())
    }

    /// Notes that something of the run is being recorded (the first
    /// message makes it run 1).
    fn in_run(&mut self) {
        self.report.runs = self.report.runs.max(1);
    }

    /// The restarts that are new since `seen` were noticed (for the
    /// logger to say so).
    pub fn restarts_since(&self, seen: usize) -> &[Restart] {
        self.report.restarts.get(seen..).unwrap_or(&[])
    }

    /// Writes `value` as JSON on the channel `channel` picks, at `time_ns`.
    fn emit<T: Serialize>(
        &mut self,
        channel: impl Fn(&Channels) -> u16,
        time_ns: u64,
        value: &T,
    ) -> Result<(), RecordError> {
        schema::encode(value, &mut self.buffer);
        let file = self.file.as_mut().expect("a file is open while recording");
        let ch = channel(&file.channels);
        file.write(ch, time_ns, &self.buffer)?;
        // By size as chunks reach the file: it exceeds the split size by
        // at most the chunk that reached it (and the summary, the footer).
        if self
            .split
            .size
            .is_some_and(|limit| file.written.load(std::sync::atomic::Ordering::Relaxed) >= limit)
        {
            self.roll(true)?;
        }
        Ok(())
    }

    /// Records a tick, noting any gap in the sequence numbers. A tick whose
    /// `seq` goes back, or that comes after the daemon's stop, is a new
    /// run's: it starts the next file. With `--split-time`, a tick that
    /// long after the file's first starts the next file too.
    pub fn state(&mut self, s: &TickState) -> Result<(), RecordError> {
        let restarted = match (self.report.last_seq, self.report.daemon_last_seq) {
            (Some(last), _) if s.seq <= last => {
                Some(format!("seq went back from {last} to {}", s.seq))
            }
            (Some(_), Some(stop)) if s.seq > stop => Some(format!(
                "tick seq {} came after the daemon's stop at seq {stop}",
                s.seq
            )),
            _ => None,
        };
        if let Some(why) = restarted {
            self.restart(why)?;
        } else {
            self.write_pending()?;
        }
        self.in_run();
        if let Some(limit) = self.split.time {
            let limit = u64::try_from(limit.as_nanos()).unwrap_or(u64::MAX);
            if self
                .current()
                .first_tick_ns
                .is_some_and(|first| s.time_ns.saturating_sub(first) >= limit)
            {
                self.roll(true)?;
            }
        }
        self.current().first_tick_ns.get_or_insert(s.time_ns);
        if let Some((first_missing, missing)) = self.report.count_tick(s.seq) {
            let gap = Gap {
                first_missing,
                missing,
                time_ns: s.time_ns,
            };
            self.emit(|c| c.gaps, s.time_ns, &gap)?;
        }
        self.emit(|c| c.state, s.time_ns, s)
    }

    /// Whether `h` is a new run's report (its seq went back): the caller
    /// first records every tick it still holds of the run before, so that
    /// the old run's last ticks are not taken into the new run's file.
    pub fn health_starts_a_run(&self, h: &Health) -> bool {
        h.seq != 0 && h.seq < self.run_health_seq
    }

    /// Whether `e` is a new run's event (its seq went back), as
    /// [`Self::health_starts_a_run`].
    pub fn event_starts_a_run(&self, e: &Event) -> bool {
        e.seq != 0 && e.seq < self.run_event_seq
    }

    /// Records health figures.
    pub fn health(&mut self, h: &Health) -> Result<(), RecordError> {
        // Reports number from 1 in a run: one that goes back is a new
        // run's (it can come before the new run's first tick).
        if self.health_starts_a_run(h) {
            self.restart(format!(
                "health seq went back from {} to {}",
                self.run_health_seq, h.seq
            ))?;
        }
        self.run_health_seq = h.seq;
        self.in_run();
        self.report.health += 1;
        self.emit(|c| c.health, h.time_ns, h)
    }

    /// Records an event.
    pub fn event(&mut self, e: &Event) -> Result<(), RecordError> {
        if self.event_starts_a_run(e) {
            self.restart(format!(
                "event seq went back from {} to {}",
                self.run_event_seq, e.seq
            ))?;
        }
        self.run_event_seq = e.seq;
        self.in_run();
        self.report.count_event(e);
        self.emit(|c| c.events, e.time_ns, e)
    }

    /// Once a second: closes the chunk and syncs; starts the next file when
    /// the split policy says so. Call it often.
    pub fn maintain(&mut self) -> Result<(), RecordError> {
        if self.last_sync.elapsed() < Duration::from_secs(1) {
            return Ok(());
        }
        self.last_sync = Instant::now();
        let bytes = self.current().sync()?;
        // By size here; by time at the tick that reaches it (`state`).
        if self.split.size.is_some_and(|limit| bytes >= limit) {
            return self.roll(true);
        }
        let mut synced = self.report.clone();
        synced.bytes += bytes;
        self.synced = synced;
        Ok(())
    }

    /// Whether `name` is one [`Self::next_path`] produces: `stem-0000.ext`,
    /// ...; in a folder, any run's `rig-20261213T045200Z-0000.mcap`, ...
    fn is_split_name(&self, name: &str) -> bool {
        let numbered = |rest: &str, ext: &str| {
            rest.strip_suffix(ext)
                .and_then(|n| n.strip_suffix('.'))
                .is_some_and(|n| n.len() >= 4 && n.bytes().all(|b| b.is_ascii_digit()))
        };
        if self.by_time {
            // rig-, the stamp (8 digits, T, 6 digits, Z), -, the number.
            let Some(rest) = name.strip_prefix("rig-") else {
                return false;
            };
            let stamp = rest.as_bytes();
            return stamp.len() > 17
                && stamp[..8].iter().all(u8::is_ascii_digit)
                && stamp[8] == b'T'
                && stamp[9..15].iter().all(u8::is_ascii_digit)
                && &stamp[15..17] == b"Z-"
                && numbered(&rest[17..], "mcap");
        }
        let (Some(stem), Some(ext)) = (
            self.base.file_stem().and_then(|s| s.to_str()),
            self.base.extension().and_then(|s| s.to_str()),
        ) else {
            return false;
        };
        name.strip_prefix(stem)
            .and_then(|r| r.strip_prefix('-'))
            .is_some_and(|r| numbered(r, ext))
    }

    /// Deletes the oldest split files of the recording's folder while they
    /// exceed `keep_total` (never the file being written, nor a file the
    /// split naming does not produce: a crashed record awaiting recovery,
    /// a colleague's run), naming each on standard error.
    fn prune(&mut self) -> Result<(), RecordError> {
        let Some(limit) = self.split.keep_total else {
            return Ok(());
        };
        let folder = self
            .base
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let io = |source| RecordError::Io {
            path: folder.to_path_buf(),
            source,
        };
        let current = self.report.files.last().cloned();
        let mut files: Vec<(std::time::SystemTime, u64, PathBuf)> = std::fs::read_dir(folder)
            .map_err(io)?
            .filter_map(Result::ok)
            .filter(|e| {
                e.file_name()
                    .to_str()
                    .is_some_and(|n| self.is_split_name(n))
            })
            .filter_map(|e| {
                let m = e.metadata().ok()?;
                Some((m.modified().ok()?, m.len(), e.path()))
            })
            .collect();
        files.sort();
        let mut total: u64 = files.iter().map(|f| f.1).sum();
        for (_, len, path) in files {
            if total <= limit {
                break;
            }
            if Some(&path) == current.as_ref() {
                continue;
            }
            std::fs::remove_file(&path).map_err(|source| RecordError::Io {
                path: path.clone(),
                source,
            })?;
            eprintln!(
                "daq-log: --keep-total: deleted {} ({len} bytes): the split files were over {limit} bytes",
                path.display()
            );
            self.deleted.push(path);
            total -= len;
        }
        Ok(())
    }

    /// What has been recorded so far.
    pub fn report(&self) -> &RecordReport {
        &self.report
    }

    /// What the files held at the last sync: all that a file which failed
    /// since surely holds.
    pub fn synced(&self) -> &RecordReport {
        &self.synced
    }

    /// What the files hold, read back from the current one after it failed
    /// (`error`): its intact chunks (all of them, also one completed after
    /// the last sync, or before a sync that failed later) counted on what
    /// the files before it hold; the ticks received beyond them are
    /// [`RecordReport::lost_in_failure`].
    pub fn held(&self, error: &RecordError) -> RecordReport {
        self.held_later().report(error)
    }

    /// What [`Self::held`] needs, to tell it once the recorder is gone
    /// (its last file failed to finish).
    pub fn held_later(&self) -> Held {
        Held {
            rolled: self.rolled.clone(),
            synced: self.synced.clone(),
            path: self.report.files.last().cloned(),
            received: self.report.states,
        }
    }

    /// Removes the files of a recording that recorded nothing.
    pub fn discard(mut self) {
        drop(self.file.take());
        for file in &self.report.files {
            let _ = std::fs::remove_file(file);
        }
    }

    /// Finishes the last file (summary, index, footer) and reports. A
    /// configuration still held is this run's unless the run had stopped
    /// (then it was announced by a daemon that recorded no tick, and is not
    /// this file's).
    pub fn finish(mut self) -> Result<RecordReport, RecordError> {
        if self.report.daemon_last_seq.is_none() {
            self.write_pending()?;
        }
        if let Some(file) = self.file.take() {
            self.report.bytes += file.finish()?;
        }
        Ok(self.report)
    }
}
