//! Opening a record and reading it with every check the format has.
//!
//! A record is read from a regular file only: its type is checked before
//! it is opened (opening a FIFO could block, a device could be endless or
//! act on the open), it is opened non-blocking and checked again on the
//! descriptor, then memory-mapped: nothing is read whole into memory, and
//! no read waits. A file that shrinks while mapped is named, not a bus
//! error (see [`super::shrink`]).
//!
//! [`scan`] walks the file record by record, with the offset of each:
//!
//! - every chunk is decompressed and its CRC checked before any of its
//!   records is used; one that fails is [`Damage`] (which chunk, where, how
//!   long, and how many messages it held by the message index records after
//!   it), never data;
//! - the data section's CRC (in the data end record) and the summary's (in
//!   the footer) are checked where the writer stored them;
//! - a length field is trusted only as far as the file goes: a record that
//!   claims more than remains, an unknown opcode, a record that does not
//!   parse are damage, and the walk resynchronises on the next chunk record
//!   that verifies (or whose length leads to the next record). No
//!   allocation is sized by a field the file could have wrong: a record
//!   inside a chunk may be no longer than the file nor than the chunk's
//!   declared size, and every string and map length of a record is checked
//!   against the record before it is parsed.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::FileType;
use std::io::Read;
use std::ops::Deref;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

use mcap::read::ChannelAccumulator;
use mcap::records::{self, Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Attachment, MAGIC, McapError, Message};

use crate::damage::{Damage, Part};
use crate::error::ReadError;

/// CRC-32 (ISO-HDLC, as zlib's crc32 and every MCAP library).
const CRC32: crc::Crc<u32, crc::Table<16>> =
    crc::Crc::<u32, crc::Table<16>>::new(&crc::CRC_32_ISO_HDLC);
/// The opcode and the length in front of every record.
const PREFIX: usize = 1 + 8;
/// A footer record: prefix, summary start, summary offset start, CRC.
const FOOTER_LEN: usize = PREFIX + 8 + 8 + 4;
/// A data end record: prefix, data section CRC.
const DATA_END_LEN: usize = PREFIX + 4;
/// A chunk header without its compression name: start and end time,
/// uncompressed size, CRC, the name's length, compressed size.
const CHUNK_FIXED: usize = 8 + 8 + 8 + 4 + 4 + 8;

/// A record's bytes: its regular file mapped (or, where the file system
/// cannot map, read, at most as many bytes as the file had when opened).
pub(crate) enum Bytes {
    /// The map, registered with the SIGBUS handler.
    Mapped(super::shrink::Guarded),
    Read(Vec<u8>),
}

impl Deref for Bytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Bytes::Mapped(m) => m,
            Bytes::Read(v) => v,
        }
    }
}

fn kind(t: &FileType) -> &'static str {
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a file"
    }
}

fn regular(path: &Path, t: &FileType) -> Result<(), ReadError> {
    if t.is_file() {
        Ok(())
    } else {
        Err(ReadError::NotAFile {
            path: path.to_path_buf(),
            kind: kind(t),
        })
    }
}

/// Opens the record at `path`: a regular file only, checked before the
/// open and again on the descriptor, opened non-blocking (a FIFO swapped in
/// between cannot block), and mapped.
pub(crate) fn open(path: &Path) -> Result<Bytes, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    regular(path, &std::fs::metadata(path).map_err(io)?.file_type())?;
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    regular(path, &meta.file_type())?;
    let not_mcap = || ReadError::NotMcap {
        path: path.to_path_buf(),
    };
    if meta.len() < MAGIC.len() as u64 {
        return Err(not_mcap());
    }
    // SAFETY: the map is read only, of a regular file. Records are created
    // new and only ever appended to (never truncated or rewritten in place),
    // so the mapped bytes stay there while the map lives; a file cut by
    // someone else meanwhile raises SIGBUS, never shows wrong data, and
    // the handler `shrink` registers the map with says so by name.
    let bytes = match unsafe { memmap2::Mmap::map(&file) } {
        Ok(map) => {
            let _ = map.advise(memmap2::Advice::Sequential);
            Bytes::Mapped(super::shrink::guard(map, path))
        }
        Err(_) => {
            let len = usize::try_from(meta.len()).map_err(|_| {
                io(std::io::Error::new(
                    std::io::ErrorKind::FileTooLarge,
                    "too large to read",
                ))
            })?;
            let mut v = Vec::with_capacity(len);
            (&mut file)
                .take(meta.len())
                .read_to_end(&mut v)
                .map_err(io)?;
            Bytes::Read(v)
        }
    };
    if !bytes.starts_with(MAGIC) {
        return Err(not_mcap());
    }
    Ok(bytes)
}

/// Where the walk over the data section goes after a record.
enum Step {
    /// On to the record at this offset.
    Next(usize),
    /// The walk ends; whether at a data end record found on the way.
    End(bool),
}

/// What [`scan`] hands over, in file order.
pub(crate) enum Item<'a> {
    Metadata(records::Metadata),
    Message(Message<'a>),
    Attachment(Attachment<'a>),
}

/// What [`scan`] found.
#[derive(Debug, Default)]
pub(crate) struct Scanned {
    /// Chunks read (verified, or without a CRC to check).
    pub chunks: usize,
    /// Of those, chunks whose writer stored no CRC (0): not verifiable.
    pub unverified: usize,
    /// Messages handed over.
    pub messages: u64,
    /// Every damaged part, in file order (the data section's and the
    /// summary's after the chunks').
    pub damage: Vec<Damage>,
    /// Set when the file ends before its footer: a recording cut short.
    pub truncated: Option<String>,
    /// What outside the chunks was not handed over, unverifiable: the data
    /// section's CRC fails and nothing else verifies it.
    pub left_out: Option<String>,
    /// Messages outside the chunks not handed over for that.
    pub loose_dropped: u64,
}

/// Walks `bytes` (a whole record, starting with the magic), handing every
/// verified message, metadata and attachment to `visit`, and returns what
/// is damaged or missing.
pub(crate) fn scan<'a, E>(
    bytes: &'a [u8],
    visit: impl FnMut(Item<'a>) -> Result<(), E>,
) -> Result<Scanned, E> {
    let tail = Tail::find(bytes);
    let mut scanner = Scanner {
        bytes,
        limit: tail.as_ref().map_or(bytes.len(), |t| t.data_end_at),
        channels: ChannelAccumulator::default(),
        out: Scanned::default(),
        chunk_no: 0,
        counting: None,
        orphans: BTreeMap::new(),
        index: BTreeMap::new(),
        data_ok: None,
        loose_dropped: 0,
        left_out: [0; 2],
        visit,
    };
    // The data section's CRC before the walk: it decides whether messages
    // outside the chunks can be read.
    let data_mismatch = tail.as_ref().and_then(|t| {
        let stored = u32_at(bytes, t.data_end_at + PREFIX).is_some_and(|c| c != 0);
        let mismatch = data_section_crc(bytes, t.data_end_at);
        scanner.data_ok = stored.then_some(mismatch.is_none());
        mismatch
    });
    // The summary's schemas and channels first: messages of an intact chunk
    // stay readable when the chunk that defined their channel is damaged.
    let summary_damage = tail.as_ref().and_then(|t| scanner.summary(t));
    let ended = scanner.walk(MAGIC.len(), tail.is_some())?;
    if let Some(t) = &tail {
        scanner.data_crc(data_mismatch, t.data_end_at);
    } else if !ended && scanner.out.truncated.is_none() {
        scanner.out.truncated = Some(format!(
            "no footer: the recording was not finished ({} complete chunks)",
            scanner.out.chunks
        ));
    }
    for (id, (offset, n)) in std::mem::take(&mut scanner.orphans) {
        scanner.out.damage.push(Damage {
            part: Part::Channel(id),
            offset,
            bytes: 0,
            messages: Some(n),
            reason: "no intact record defines the channel (it was in damaged data)".into(),
        });
    }
    scanner.out.damage.extend(summary_damage);
    scanner.out.loose_dropped = scanner.loose_dropped;
    if let [metadata, attachments] = scanner.left_out
        && metadata + attachments > 0
    {
        scanner.out.left_out = Some(format!(
            "{metadata} metadata record(s) and {attachments} attachment(s) without a CRC outside the chunks: unverifiable (the data section's CRC fails and nothing else verifies them)"
        ));
    }
    Ok(scanner.out)
}

/// Where the footer, the summary and the data end are, when the file ends
/// as a finished record does.
struct Tail {
    footer_at: usize,
    data_end_at: usize,
    footer: records::Footer,
}

impl Tail {
    fn find(bytes: &[u8]) -> Option<Tail> {
        let len = bytes.len();
        if len < 2 * MAGIC.len() + DATA_END_LEN + FOOTER_LEN || !bytes.ends_with(MAGIC) {
            return None;
        }
        let footer_at = len - MAGIC.len() - FOOTER_LEN;
        if prefix(bytes, footer_at)? != (op::FOOTER, 20) {
            return None;
        }
        let f = &bytes[footer_at + PREFIX..];
        let footer = records::Footer {
            summary_start: u64_at(f, 0)?,
            summary_offset_start: u64_at(f, 8)?,
            summary_crc: u32_at(f, 16)?,
        };
        let data_end_at = if footer.summary_start == 0 {
            footer_at.checked_sub(DATA_END_LEN)?
        } else {
            let start = usize::try_from(footer.summary_start).ok()?;
            if start > footer_at {
                return None;
            }
            start.checked_sub(DATA_END_LEN)?
        };
        if data_end_at < MAGIC.len() || prefix(bytes, data_end_at)? != (op::DATA_END, 4) {
            return None;
        }
        Some(Tail {
            footer_at,
            data_end_at,
            footer,
        })
    }
}

struct Scanner<'a, V> {
    bytes: &'a [u8],
    /// Where the data section ends: the data end record, or the file's end.
    limit: usize,
    channels: ChannelAccumulator<'a>,
    out: Scanned,
    chunk_no: usize,
    /// The damage entry whose message count the message index records
    /// being read add to.
    counting: Option<usize>,
    /// Messages without a channel: channel, (first chunk's offset, count).
    orphans: BTreeMap<u16, (u64, u64)>,
    /// The summary's chunk indexes, by chunk offset: a damaged chunk's
    /// length and message count when its own fields are unreadable.
    index: BTreeMap<u64, records::ChunkIndex>,
    /// Whether the data section's CRC matches (`None`: none stored, or no
    /// data end found). Messages, metadata and attachments without a CRC
    /// of their own outside the chunks: read only when this is not
    /// `Some(false)`.
    data_ok: Option<bool>,
    /// Messages outside the chunks not read for that.
    loose_dropped: u64,
    /// Metadata records and attachments outside the chunks not read for
    /// that.
    left_out: [u64; 2],
    visit: V,
}

impl<'a, E, V: FnMut(Item<'a>) -> Result<(), E>> Scanner<'a, V> {
    fn damage(&mut self, part: Part, offset: usize, bytes: usize, reason: String) {
        self.out.damage.push(Damage {
            part,
            offset: offset as u64,
            bytes: bytes as u64,
            messages: None,
            reason,
        });
    }

    /// Records a damaged chunk; its message count comes from the summary's
    /// index when there is one, else from the message index records after
    /// it (when its length could be trusted to find them).
    fn damaged_chunk(&mut self, offset: usize, bytes: usize, count_after: bool, reason: String) {
        self.damage(Part::Chunk(self.chunk_no), offset, bytes, reason);
        let indexed = self.indexed_messages(offset);
        self.counting = None;
        match indexed {
            Some(n) => self.out.damage.last_mut().expect("just pushed").messages = Some(n),
            None if count_after => self.counting = Some(self.out.damage.len() - 1),
            None => {}
        }
    }

    /// How many messages the summary says the chunk at `offset` holds.
    fn indexed_messages(&self, offset: usize) -> Option<u64> {
        let index = self.index.get(&(offset as u64))?;
        let mut n = 0;
        for &at in index.message_index_offsets.values() {
            let at = usize::try_from(at).ok()?;
            let (opcode, len) = prefix(self.bytes, at)?;
            let end = end_of(at, len, self.limit)?;
            match parse(opcode, &self.bytes[at + PREFIX..end]) {
                Some(Record::MessageIndex(m)) if opcode == op::MESSAGE_INDEX => {
                    n += m.records.len() as u64;
                }
                _ => return None,
            }
        }
        Some(n)
    }

    /// Where the damaged chunk at `offset` ends by the summary's index, if
    /// that leads to the next record.
    fn indexed_end(&self, offset: usize) -> Option<usize> {
        let index = self.index.get(&(offset as u64))?;
        let end = end_of(
            offset,
            index.chunk_length.checked_sub(PREFIX as u64)?,
            self.limit,
        )?;
        (end == self.limit || self.leads_to_a_record(end)).then_some(end)
    }

    /// Checks the summary's CRC and takes its schemas and channels.
    fn summary(&mut self, t: &Tail) -> Option<Damage> {
        let start = t.data_end_at + DATA_END_LEN;
        let saved = t.footer.summary_crc;
        if saved != 0 {
            // Up to the footer's CRC field.
            let calculated = CRC32.checksum(&self.bytes[start..t.footer_at + PREFIX + 16]);
            if calculated != saved {
                return Some(Damage {
                    part: Part::Summary,
                    offset: start as u64,
                    bytes: (self.bytes.len() - start) as u64,
                    messages: None,
                    reason: crc_mismatch(saved, calculated),
                });
            }
        }
        let mut pos = start;
        while let Some((opcode, len)) = prefix(self.bytes, pos) {
            let Some(end) = end_of(pos, len, t.footer_at) else {
                break;
            };
            if matches!(opcode, op::SCHEMA | op::CHANNEL | op::CHUNK_INDEX) {
                match parse(opcode, &self.bytes[pos + PREFIX..end]) {
                    Some(Record::ChunkIndex(index)) => {
                        self.index.insert(index.chunk_start_offset, index);
                    }
                    Some(record) => self.define(record),
                    None => break,
                }
            }
            pos = end;
        }
        None
    }

    /// Reports the data section's CRC failing: as the damage when nothing
    /// else was found, or for what outside the chunks it left unread.
    fn data_crc(&mut self, mismatch: Option<(u32, u32)>, data_end_at: usize) {
        let Some((saved, calculated)) = mismatch else {
            return;
        };
        let reason = if self.out.damage.is_empty() {
            "though every chunk verified: the damage is outside the chunks (in the header, metadata or index records)".to_owned()
        } else if self.loose_dropped > 0 {
            "with the damage above".to_owned()
        } else {
            return;
        };
        let dropped = if self.loose_dropped > 0 {
            format!(
                "; {} messages outside the chunks were not read (nothing else verifies them)",
                self.loose_dropped
            )
        } else {
            String::new()
        };
        self.damage(
            Part::DataSection,
            0,
            data_end_at,
            format!("{}, {reason}{dropped}", crc_mismatch(saved, calculated)),
        );
    }

    /// Walks the data section from `pos`. Returns whether it ended at a
    /// data end record found on the way (the footer being unreadable).
    fn walk(&mut self, mut pos: usize, whole: bool) -> Result<bool, E> {
        while pos < self.limit {
            match self.step(pos, whole)? {
                Step::Next(next) => pos = next,
                Step::End(at_data_end) => return Ok(at_data_end),
            }
        }
        Ok(false)
    }

    /// The record at `pos`: read, or skipped as damage up to the next one.
    fn step(&mut self, pos: usize, whole: bool) -> Result<Step, E> {
        let limit = self.limit;
        let header = if limit - pos >= PREFIX {
            prefix(self.bytes, pos)
        } else {
            None
        };
        let Some((opcode, len)) = header else {
            self.lost_tail(pos, whole, false, "a record cut short".into());
            return Ok(Step::End(false));
        };
        let known = (op::HEADER..=op::DATA_END).contains(&opcode) || opcode >= 0x80;
        match end_of(pos, len, limit).filter(|_| known) {
            Some(end) => self.record(pos, opcode, end, whole),
            None => Ok(self.unframed(pos, opcode, len, known, whole)),
        }
    }

    /// A record whose opcode is unknown or whose length runs past the
    /// data section: damage up to the next record found, or the lost tail.
    fn unframed(&mut self, pos: usize, opcode: u8, len: u64, known: bool, whole: bool) -> Step {
        let limit = self.limit;
        let reason = if known {
            format!(
                "a record (opcode {opcode:#04x}) claims {len} bytes, {} remain",
                limit - pos - PREFIX
            )
        } else {
            format!("no record starts here (opcode {opcode:#04x})")
        };
        if opcode == op::CHUNK {
            // A chunk whose length is wrong: still a chunk, counted and
            // named as one.
            self.chunk_no += 1;
            let next = self
                .indexed_end(pos)
                .or_else(|| self.resync(pos + 1, limit));
            if let Some(next) = next {
                self.damaged_chunk(pos, next - pos, false, reason);
                return Step::Next(next);
            }
        } else if let Some(next) = self.resync(pos + 1, limit) {
            self.damage(Part::Bytes, pos, next - pos, reason);
            return Step::Next(next);
        }
        self.lost_tail(pos, whole, known, reason);
        Step::End(false)
    }

    /// A whole record from `pos` to `end`, by its opcode.
    fn record(&mut self, pos: usize, opcode: u8, end: usize, whole: bool) -> Result<Step, E> {
        if opcode != op::MESSAGE_INDEX {
            self.counting = None;
        }
        let body = &self.bytes[pos + PREFIX..end];
        match opcode {
            op::CHUNK => return self.chunk_record(pos, end),
            op::MESSAGE_INDEX => {
                if let Some(i) = self.counting
                    && let Some(Record::MessageIndex(index)) = parse(opcode, body)
                {
                    *self.out.damage[i].messages.get_or_insert(0) += index.records.len() as u64;
                }
            }
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => {
                self.loose_record(pos, opcode, end)?;
            }
            // An attachment's own CRC vouches for it, where one is stored.
            op::ATTACHMENT => match attachment(body) {
                Ok(_) if self.data_ok == Some(false) && body.ends_with(&[0; 4]) => {
                    self.left_out[1] += 1;
                }
                Ok(a) => (self.visit)(Item::Attachment(a))?,
                Err(reason) => self.damage(Part::Attachment, pos, end - pos, reason),
            },
            op::FOOTER => {
                if !whole {
                    self.damage(
                        Part::Summary,
                        pos,
                        self.bytes.len() - pos,
                        "a footer where the data end record should be".into(),
                    );
                }
                return Ok(Step::End(true));
            }
            op::DATA_END => {
                if !whole {
                    self.data_end_without_footer(pos, end);
                }
                return Ok(Step::End(true));
            }
            _ => {}
        }
        Ok(Step::Next(end))
    }

    /// A chunk record: its messages, or the damage up to where the next
    /// chunk starts (a length grown by the damage would swallow the chunks
    /// after it: one that starts inside this one's span ends it).
    fn chunk_record(&mut self, pos: usize, end: usize) -> Result<Step, E> {
        self.chunk_no += 1;
        match decode_chunk(&self.bytes[pos..end], self.bytes.len()) {
            Ok(chunk) => {
                self.chunk(pos, chunk)?;
                Ok(Step::Next(end))
            }
            Err(reason) => {
                let next = self
                    .indexed_end(pos)
                    .filter(|&e| e <= end)
                    .or_else(|| self.resync(pos + 1, end))
                    .unwrap_or(end);
                self.damaged_chunk(pos, next - pos, next == end, reason);
                Ok(Step::Next(next))
            }
        }
    }

    /// A schema, channel, message or metadata record outside any chunk
    /// (left out when the data section's CRC fails: nothing vouches for it).
    fn loose_record(&mut self, pos: usize, opcode: u8, end: usize) -> Result<(), E> {
        let body = &self.bytes[pos + PREFIX..end];
        match parse(opcode, body) {
            Some(Record::Metadata(_)) if self.data_ok == Some(false) => {
                self.left_out[0] += 1;
            }
            Some(Record::Metadata(m)) => (self.visit)(Item::Metadata(m))?,
            Some(Record::Message { .. }) if self.data_ok == Some(false) => {
                self.loose_dropped += 1;
            }
            Some(Record::Message { header, data }) => self.message(pos, header, data)?,
            Some(record) => self.define(record),
            None => self.damage(
                Part::Bytes,
                pos,
                end - pos,
                format!("a record (opcode {opcode:#04x}) that does not parse"),
            ),
        }
        Ok(())
    }

    /// The data end record of a file whose footer is unreadable: the data
    /// section ends here, its CRC is checked, and what follows is damage or
    /// a recording cut short after its data.
    fn data_end_without_footer(&mut self, pos: usize, end: usize) {
        self.limit = pos;
        self.data_crc(data_section_crc(self.bytes, pos), pos);
        if end < self.bytes.len() {
            self.damage(
                Part::Summary,
                end,
                self.bytes.len() - end,
                "no valid footer at the end of the file".into(),
            );
        } else {
            self.out.truncated =
                Some("cut short after the data section (no summary, no footer)".into());
        }
    }

    /// Nothing readable from `pos` to the end of the data section. In a
    /// file without a footer whose last record runs past the end, that is
    /// a recording cut short; otherwise damage.
    fn lost_tail(&mut self, pos: usize, whole: bool, runs_past_end: bool, reason: String) {
        if !whole && (runs_past_end || self.limit - pos < PREFIX) {
            self.out.truncated = Some(format!(
                "the file ends inside the record at offset {pos} ({reason}): the recording was cut short"
            ));
        } else {
            self.damage(
                Part::Bytes,
                pos,
                self.limit - pos,
                format!("{reason}; no readable record after it"),
            );
            if !whole {
                self.out.truncated = Some("no footer".into());
            }
        }
    }

    /// The first offset in `from..to` where a chunk record starts: one
    /// whose length leads exactly to the next record (its header may still
    /// be damaged: it is then named as a damaged chunk), or one that
    /// verifies.
    fn resync(&self, mut from: usize, to: usize) -> Option<usize> {
        let to = to.min(self.limit);
        while from < to {
            from += self.bytes[from..to].iter().position(|&b| b == op::CHUNK)?;
            if let Some((_, len)) = prefix(self.bytes, from)
                && let Some(end) = end_of(from, len, self.limit)
                && (self.leads_to_a_record(end)
                    || (chunk_shape(self.bytes, from, self.limit).is_some()
                        && decode_chunk(&self.bytes[from..end], self.bytes.len()).is_ok()))
            {
                return Some(from);
            }
            from += 1;
        }
        None
    }

    fn leads_to_a_record(&self, end: usize) -> bool {
        if end == self.limit {
            return self.limit < self.bytes.len();
        }
        matches!(
            prefix(self.bytes, end),
            Some((op::MESSAGE_INDEX | op::CHUNK | op::METADATA | op::ATTACHMENT | op::DATA_END, len))
                if end_of(end, len, self.limit).is_some()
        )
    }

    fn chunk(&mut self, offset: usize, chunk: Decoded) -> Result<(), E> {
        self.out.chunks += 1;
        if !chunk.verified {
            self.out.unverified += 1;
        }
        for (opcode, data) in chunk.records {
            if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                continue;
            }
            match parse(opcode, &data).map(Record::into_owned) {
                Some(Record::Message { header, data }) => self.message(offset, header, data)?,
                Some(record) => self.define(record),
                None => {}
            }
        }
        Ok(())
    }

    fn define(&mut self, record: Record<'a>) {
        // A second, different definition of an ID is ignored: the first
        // one read (the summary's, or the chunk's) stands.
        match record {
            Record::Schema { header, data } => {
                let _ = self.channels.add_schema(header, data);
            }
            Record::Channel(channel) => {
                let _ = self.channels.add_channel(channel);
            }
            _ => {}
        }
    }

    fn message(
        &mut self,
        offset: usize,
        header: records::MessageHeader,
        data: Cow<'a, [u8]>,
    ) -> Result<(), E> {
        match self.channels.get(header.channel_id) {
            Some(channel) => {
                self.out.messages += 1;
                (self.visit)(Item::Message(Message {
                    channel,
                    sequence: header.sequence,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data,
                }))
            }
            None => {
                self.orphans
                    .entry(header.channel_id)
                    .or_insert((offset as u64, 0))
                    .1 += 1;
                Ok(())
            }
        }
    }
}

/// A chunk's records, decompressed.
struct Decoded {
    records: Vec<(u8, Vec<u8>)>,
    /// Whether its CRC was checked (a writer may store 0: none).
    verified: bool,
}

/// The data section's stored and computed CRCs when they differ (`None`
/// when they match or none was stored).
fn data_section_crc(bytes: &[u8], data_end_at: usize) -> Option<(u32, u32)> {
    let saved = u32_at(bytes, data_end_at + PREFIX)?;
    if saved == 0 {
        return None;
    }
    let calculated = CRC32.checksum(&bytes[..data_end_at]);
    (calculated != saved).then_some((saved, calculated))
}

/// Decompresses the chunk record `record` (opcode, length and body, the
/// length checked against the file) and checks its CRC. No record inside
/// may be longer than the chunk's declared size or than the file.
fn decode_chunk(record: &[u8], file_len: usize) -> Result<Decoded, String> {
    let body = &record[PREFIX..];
    if body.len() < CHUNK_FIXED {
        return Err(format!("{} bytes: too short for a chunk", body.len()));
    }
    let uncompressed = u64_at(body, 16).unwrap_or(0);
    let crc = u32_at(body, 24).unwrap_or(0);
    let name_len = u32_at(body, 28).unwrap_or(0) as usize;
    if name_len > body.len() - CHUNK_FIXED {
        return Err(format!(
            "its compression name claims {name_len} bytes, the chunk has {}",
            body.len()
        ));
    }
    let name = &body[32..32 + name_len];
    if !matches!(name, b"" | b"zstd" | b"lz4") {
        return Err(format!(
            "unknown compression `{}`",
            String::from_utf8_lossy(name).escape_debug()
        ));
    }
    let compressed = u64_at(body, 32 + name_len).unwrap_or(0);
    if compressed > (body.len() - CHUNK_FIXED - name_len) as u64 {
        return Err(format!(
            "its compressed size claims {compressed} bytes, the chunk has {}",
            body.len() - CHUNK_FIXED - name_len
        ));
    }
    let limit = usize::try_from(uncompressed)
        .unwrap_or(usize::MAX)
        .max(record.len())
        .min(file_len);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut input = record;
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| match e {
            McapError::BadChunkCrc { saved, calculated } => crc_mismatch(saved, calculated),
            other => format!("cannot be decompressed or read: {other}"),
        })? {
            LinearReadEvent::ReadRequest(n) => {
                let n = n.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            LinearReadEvent::Record { opcode, data } => records.push((opcode, data.to_vec())),
        }
    }
    Ok(Decoded {
        records,
        verified: crc != 0,
    })
}

/// Whether a chunk record could start at `at`: its opcode, a length within
/// `limit`, a header that fits, a known compression. Returns its end.
fn chunk_shape(bytes: &[u8], at: usize, limit: usize) -> Option<usize> {
    let (opcode, len) = prefix(bytes, at)?;
    let end = end_of(at, len, limit)?;
    if opcode != op::CHUNK || end - at - PREFIX < CHUNK_FIXED {
        return None;
    }
    let body = &bytes[at + PREFIX..end];
    let name_len = u32_at(body, 28)? as usize;
    if name_len > 8 || CHUNK_FIXED + name_len > body.len() {
        return None;
    }
    let compressed = u64_at(body, 32 + name_len)?;
    let fits = compressed <= (body.len() - CHUNK_FIXED - name_len) as u64;
    let known = matches!(&body[32..32 + name_len], b"" | b"zstd" | b"lz4");
    let ordered = u64_at(body, 0)? <= u64_at(body, 8)?;
    (fits && known && ordered && u32_at(body, 24)? != 0).then_some(end)
}

fn attachment(body: &[u8]) -> Result<Attachment<'_>, String> {
    match parse_checked(op::ATTACHMENT, body) {
        Ok(Record::Attachment { header, data, .. }) => Ok(Attachment {
            log_time: header.log_time,
            create_time: header.create_time,
            name: header.name,
            media_type: header.media_type,
            data,
        }),
        Ok(_) => Err("not an attachment".into()),
        Err(McapError::BadAttachmentCrc { saved, calculated }) => {
            Err(crc_mismatch(saved, calculated))
        }
        Err(e) => Err(format!("does not parse: {e}")),
    }
}

fn crc_mismatch(saved: u32, calculated: u32) -> String {
    format!("CRC mismatch (stored {saved:08x}, computed {calculated:08x})")
}

/// The opcode and length of the record at `at`, if the file holds them.
fn prefix(bytes: &[u8], at: usize) -> Option<(u8, u64)> {
    let opcode = *bytes.get(at)?;
    Some((opcode, u64_at(bytes, at.checked_add(1)?)?))
}

/// Where the record at `at` with body length `len` ends, if within `limit`.
fn end_of(at: usize, len: u64, limit: usize) -> Option<usize> {
    let end = at
        .checked_add(PREFIX)?
        .checked_add(usize::try_from(len).ok()?)?;
    (end <= limit).then_some(end)
}

fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(
        b.get(at..at.checked_add(8)?)?.try_into().ok()?,
    ))
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(
        b.get(at..at.checked_add(4)?)?.try_into().ok()?,
    ))
}

/// Parses a record body whose every length field has been checked against
/// it ([`fits`]), or `None`.
fn parse(opcode: u8, body: &[u8]) -> Option<Record<'_>> {
    parse_checked(opcode, body).ok()
}

fn parse_checked(opcode: u8, body: &[u8]) -> Result<Record<'_>, McapError> {
    if !fits(opcode, body) {
        return Err(McapError::UnexpectedEoc);
    }
    mcap::parse_record(opcode, body)
}

/// Whether every string and map length in a record body stays within the
/// body: the parser reserves what a length says before it reads.
fn fits(opcode: u8, body: &[u8]) -> bool {
    let mut c = Cursor { b: body, at: 0 };
    let ok = match opcode {
        op::HEADER => c.string().and_then(|_| c.string()),
        op::SCHEMA => c.skip(2).and_then(|_| c.string()).and_then(|_| c.string()),
        op::CHANNEL => c
            .skip(4)
            .and_then(|_| c.string())
            .and_then(|_| c.string())
            .and_then(|_| c.map()),
        op::METADATA => c.string().and_then(|_| c.map()),
        // Times, name, media type, then the data's length and the CRC.
        op::ATTACHMENT => c
            .skip(16)
            .and_then(|_| c.string())
            .and_then(|_| c.string())
            .and_then(|_| c.skip(12)),
        op::MESSAGE => c.skip(2 + 4 + 8 + 8),
        // Times, offset, length, the message index offsets, their length,
        // compression, sizes.
        op::CHUNK_INDEX => c
            .skip(32)
            .and_then(|_| c.bytes())
            .and_then(|_| c.skip(8))
            .and_then(|_| c.string())
            .and_then(|_| c.skip(16)),
        // Their lists grow element by element as they are read.
        _ => Some(()),
    };
    ok.is_some()
}

struct Cursor<'a> {
    b: &'a [u8],
    at: usize,
}

impl Cursor<'_> {
    fn skip(&mut self, n: usize) -> Option<()> {
        let end = self.at.checked_add(n)?;
        (end <= self.b.len()).then(|| self.at = end)
    }
    /// A string, or any field of a u32 byte length.
    fn string(&mut self) -> Option<()> {
        let n = u32_at(self.b, self.at)? as usize;
        self.skip(4)?;
        self.skip(n)
    }
    fn bytes(&mut self) -> Option<()> {
        self.string()
    }
    fn map(&mut self) -> Option<()> {
        let n = u32_at(self.b, self.at)? as usize;
        self.skip(4)?;
        let end = self.at.checked_add(n)?;
        if end > self.b.len() {
            return None;
        }
        let mut inner = Cursor {
            b: &self.b[..end],
            at: self.at,
        };
        while inner.at < end {
            inner.string()?;
            inner.string()?;
        }
        self.at = end;
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;
    use std::io::Cursor;

    use super::*;

    /// An MCAP record of `n` messages in chunks of about `chunk` bytes, a
    /// metadata record, and (unless `cut`) its summary and footer.
    fn record(n: u32, chunk: u64) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(chunk))
            .create(&mut out)
            .unwrap();
        let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let channel = w
            .add_channel(schema, "rig/state", "json", &BTreeMap::new())
            .unwrap();
        w.write_metadata(&records::Metadata {
            name: "daqd".into(),
            metadata: BTreeMap::from([("k".into(), "v".into())]),
        })
        .unwrap();
        for seq in 0..n {
            let header = records::MessageHeader {
                channel_id: channel,
                sequence: seq,
                log_time: u64::from(seq) * 1000,
                publish_time: u64::from(seq) * 1000,
            };
            let data = format!("{{\"seq\":{seq},\"q\":{}}}", f64::from(seq).sin());
            w.write_to_known_channel(&header, data.as_bytes()).unwrap();
        }
        w.finish().unwrap();
        drop(w);
        out.into_inner()
    }

    /// (offset, length, messages) of every chunk, from the summary.
    fn chunks(bytes: &[u8]) -> Vec<(usize, usize, usize)> {
        let summary = mcap::Summary::read(bytes).unwrap().unwrap();
        summary
            .chunk_indexes
            .iter()
            .map(|i| {
                let n = summary.stream_chunk(bytes, i).unwrap().count();
                (i.chunk_start_offset as usize, i.chunk_length as usize, n)
            })
            .collect()
    }

    /// Every message's sequence and data, and the scan's findings.
    fn read(bytes: &[u8]) -> (Vec<(u32, Vec<u8>)>, Scanned) {
        let mut got = Vec::new();
        let scanned = scan(bytes, |item| {
            if let Item::Message(m) = item {
                got.push((m.sequence, m.data.into_owned()));
            }
            Ok::<(), ()>(())
        })
        .unwrap();
        (got, scanned)
    }

    #[test]
    fn a_whole_record_reads_clean() {
        let bytes = record(2000, 4000);
        let (got, scanned) = read(&bytes);
        assert_eq!(got.len(), 2000);
        assert!(scanned.damage.is_empty(), "{:?}", scanned.damage);
        assert!(scanned.truncated.is_none());
        assert_eq!(scanned.chunks, chunks(&bytes).len());
        assert_eq!(scanned.unverified, 0);
    }

    #[test]
    fn a_chunk_with_a_flipped_bit_is_named_and_not_read() {
        let bytes = record(2000, 4000);
        let chunks = chunks(&bytes);
        let (start, len, n) = chunks[3];
        let mut damaged = bytes.clone();
        damaged[start + len - 20] ^= 0x01;
        let (got, scanned) = read(&damaged);
        assert_eq!(got.len(), 2000 - n);
        assert_eq!(
            scanned.damage,
            vec![Damage {
                part: Part::Chunk(4),
                offset: start as u64,
                bytes: len as u64,
                messages: Some(n as u64),
                reason: scanned.damage[0].reason.clone(),
            }]
        );
        // Either the decompressor or the CRC notices.
        let reason = &scanned.damage[0].reason;
        assert!(
            reason.contains("CRC mismatch") || reason.contains("decompress"),
            "{reason}"
        );
    }

    #[test]
    fn a_cut_record_is_truncated_not_damaged() {
        let bytes = record(2000, 4000);
        let chunks = chunks(&bytes);
        let (start, len, _) = chunks[5];
        let complete: usize = chunks[..5].iter().map(|c| c.2).sum();
        for cut in [start + 3, start + len / 2, start + len - 1] {
            let (got, scanned) = read(&bytes[..cut]);
            assert_eq!(got.len(), complete, "cut at {cut}");
            assert!(scanned.damage.is_empty(), "{:?}", scanned.damage);
            assert!(scanned.truncated.is_some());
        }
        // Cut between records: no footer.
        let (got, scanned) = read(&bytes[..start]);
        assert_eq!(got.len(), complete);
        assert!(scanned.truncated.unwrap().starts_with("no footer"));
    }

    /// A zstd frame of one raw (stored) block: what a compressor could have
    /// written, here holding a record whose length was read from JSON text.
    fn zstd_raw(content: &[u8]) -> Vec<u8> {
        assert!(content.len() < 128 * 1024);
        let mut frame = vec![0x28, 0xb5, 0x2f, 0xfd];
        // Single segment, a 4-byte content size, no checksum.
        frame.push(0xa0);
        frame.extend_from_slice(&(content.len() as u32).to_le_bytes());
        // Last block, raw, its size.
        let block = 1 | ((content.len() as u32) << 3);
        frame.extend_from_slice(&block.to_le_bytes()[..3]);
        frame.extend_from_slice(content);
        frame
    }

    #[test]
    fn a_record_length_of_3_5e18_inside_a_chunk_allocates_nothing() {
        let bytes = record(2000, 4000);
        let chunks = chunks(&bytes);
        let (start, len, n) = chunks[2];
        // The chunk's records: one message whose length is JSON text.
        let mut inner = vec![op::MESSAGE];
        inner.extend_from_slice(b"\"seq\":10");
        inner.extend_from_slice(&[0; 64]);
        let frame = zstd_raw(&inner);
        let mut chunk = Vec::new();
        chunk.extend_from_slice(&0u64.to_le_bytes());
        chunk.extend_from_slice(&1u64.to_le_bytes());
        chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
        chunk.extend_from_slice(&CRC32.checksum(&inner).to_le_bytes());
        chunk.extend_from_slice(&4u32.to_le_bytes());
        chunk.extend_from_slice(b"zstd");
        chunk.extend_from_slice(&(frame.len() as u64).to_le_bytes());
        chunk.extend_from_slice(&frame);
        let mut forged = vec![op::CHUNK];
        forged.extend_from_slice(&(chunk.len() as u64).to_le_bytes());
        forged.extend_from_slice(&chunk);
        // In place of chunk 3, its message indexes kept; the summary and
        // footer dropped (their offsets no longer hold): a crashed file.
        let last = chunks.last().unwrap();
        let mut damaged = bytes[..start].to_vec();
        damaged.extend_from_slice(&forged);
        damaged.extend_from_slice(&bytes[start + len..last.0 + last.1]);
        let (got, scanned) = read(&damaged);
        let total: usize = chunks.iter().map(|c| c.2).sum();
        assert_eq!(got.len(), total - n, "every other chunk");
        assert_eq!(scanned.damage.len(), 1, "{:?}", scanned.damage);
        let d = &scanned.damage[0];
        assert_eq!(
            (d.part, d.offset, d.bytes),
            (Part::Chunk(3), start as u64, forged.len() as u64)
        );
        assert!(d.reason.contains("exceeds limit"), "{}", d.reason);
        assert_eq!(
            d.messages,
            Some(n as u64),
            "by the message indexes after it"
        );
    }

    #[test]
    fn zeroed_bytes_anywhere_are_skipped_to_the_next_chunk() {
        let bytes = record(2000, 4000);
        let chunks = chunks(&bytes);
        let total: usize = chunks.iter().map(|c| c.2).sum();
        // Over the end of chunk 4's last message index (its entries: still
        // a record) and chunk 5's opcode and header: chunk 5 is lost, and
        // the walk picks up at chunk 6.
        let (start5, _, n5) = chunks[4];
        let mut damaged = bytes.clone();
        damaged[start5 - 10..start5 + 30].fill(0);
        let (got, scanned) = read(&damaged);
        assert_eq!(got.len(), total - n5);
        assert_eq!(scanned.damage.len(), 1, "{:?}", scanned.damage);
        let d = &scanned.damage[0];
        assert_eq!(
            (d.part, d.offset, d.bytes),
            (Part::Bytes, start5 as u64, (chunks[5].0 - start5) as u64)
        );
        assert!(d.reason.contains("no record starts here"), "{}", d.reason);
    }

    /// A little generator of positions and bytes, the same every run.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0 >> 33
        }
    }

    #[test]
    fn no_damage_is_ever_read_as_data() {
        let bytes = record(600, 3000);
        let (plain, _) = read(&bytes);
        let plain: BTreeMap<u32, Vec<u8>> = plain.into_iter().collect();
        let mut rng = Lcg(12);
        for round in 0..300 {
            let mut damaged = bytes.clone();
            for _ in 0..1 + rng.next() % 3 {
                let at = rng.next() as usize % damaged.len();
                match rng.next() % 3 {
                    0 => damaged[at] ^= 1 << (rng.next() % 8),
                    1 => {
                        let end = (at + 1 + rng.next() as usize % 300).min(damaged.len());
                        damaged[at..end].fill(0);
                    }
                    _ => {
                        let end = (at + 1 + rng.next() as usize % 16).min(damaged.len());
                        for b in &mut damaged[at..end] {
                            *b = rng.next() as u8;
                        }
                    }
                }
            }
            if !damaged.starts_with(MAGIC) {
                continue;
            }
            let (got, scanned) = read(&damaged);
            for (seq, data) in &got {
                assert_eq!(plain.get(seq), Some(data), "round {round}: seq {seq}");
            }
            if got.len() < plain.len() {
                assert!(
                    !scanned.damage.is_empty() || scanned.truncated.is_some(),
                    "round {round}: messages lost silently"
                );
            }
            // And cut short as well: never a panic, never an invented message
            // from a chunk.
            let cut = rng.next() as usize % damaged.len();
            let _ = read(&damaged[..cut.max(MAGIC.len())]);
        }
    }

    #[test]
    fn damage_outside_the_chunks_fails_the_data_section_crc() {
        let bytes = record(500, 4000);
        // The metadata value "v": a byte no chunk CRC covers.
        let at = bytes
            .windows(5)
            .position(|w| w == b"\x01\0\0\0v")
            .expect("the metadata value")
            + 4;
        let mut damaged = bytes.clone();
        damaged[at] = b'w';
        let (got, scanned) = read(&damaged);
        assert_eq!(got.len(), 500, "the chunks are intact");
        assert_eq!(scanned.damage.len(), 1, "{:?}", scanned.damage);
        assert_eq!(scanned.damage[0].part, Part::DataSection);
        assert!(scanned.damage[0].reason.contains("outside the chunks"));
        // The summary's CRC covers the summary.
        let mut damaged = bytes.clone();
        let n = damaged.len();
        damaged[n - 8 - 29 - 40] ^= 0x04;
        let (_, scanned) = read(&damaged);
        assert!(
            scanned.damage.iter().any(|d| d.part == Part::Summary),
            "{:?}",
            scanned.damage
        );
    }

    #[test]
    fn messages_outside_chunks_are_read_only_when_the_data_crc_holds() {
        let mut out = Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .use_chunks(false)
            .create(&mut out)
            .unwrap();
        let channel = w.add_channel(0, "t", "json", &BTreeMap::new()).unwrap();
        for seq in 0..10 {
            let header = records::MessageHeader {
                channel_id: channel,
                sequence: seq,
                log_time: 0,
                publish_time: 0,
            };
            w.write_to_known_channel(&header, b"{\"x\":1}").unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let bytes = out.into_inner();
        let (got, scanned) = read(&bytes);
        assert_eq!((got.len(), scanned.damage.len()), (10, 0));
        let at = bytes.windows(7).position(|w| w == b"{\"x\":1}").unwrap() + 5;
        let mut damaged = bytes.clone();
        damaged[at] = b'2';
        let (got, scanned) = read(&damaged);
        assert!(got.is_empty(), "no message the CRC cannot vouch for");
        assert_eq!(scanned.damage.len(), 1);
        assert!(
            scanned.damage[0]
                .reason
                .contains("10 messages outside the chunks"),
            "{}",
            scanned.damage[0].reason
        );
    }

    #[test]
    fn lengths_are_checked_before_a_record_is_parsed() {
        // A metadata record whose name claims 4 GiB.
        let mut body = u32::MAX.to_le_bytes().to_vec();
        body.extend_from_slice(b"daqd");
        assert!(!fits(op::METADATA, &body));
        assert!(parse(op::METADATA, &body).is_none());
        let mut ok = 4u32.to_le_bytes().to_vec();
        ok.extend_from_slice(b"daqd");
        ok.extend_from_slice(&0u32.to_le_bytes());
        assert!(fits(op::METADATA, &ok));
        assert!(matches!(
            parse(op::METADATA, &ok),
            Some(Record::Metadata(_))
        ));
        // An attachment too short for its CRC.
        assert!(!fits(op::ATTACHMENT, &[0; 20]));
    }
}
