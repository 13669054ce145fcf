//! Which part of a record is damaged, where, and what it held.

use std::fmt;

/// Which part of a record is damaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// The n-th chunk record of the file, counting from 1: its CRC fails,
    /// or it cannot be decompressed or parsed.
    Chunk(usize),
    /// Bytes where no record can be: an unknown opcode, a length past the
    /// end, a record that does not parse.
    Bytes,
    /// An attachment whose CRC fails.
    Attachment,
    /// The data section as a whole: its CRC fails though every chunk in it
    /// verified, so the damage is outside the chunks (the header, metadata
    /// or index records).
    DataSection,
    /// The summary section or the footer.
    Summary,
    /// Messages of intact chunks on a channel whose definition was only in
    /// damaged data: they cannot be read.
    Channel(u16),
}

/// A damaged part of a record, where it is and what it held.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Which part.
    pub part: Part,
    /// Its offset in the file.
    pub offset: u64,
    /// Its length, bytes.
    pub bytes: u64,
    /// How many messages it held, where known (for a chunk: from the
    /// message index records after it).
    pub messages: Option<u64>,
    /// What is wrong.
    pub reason: String,
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (offset, bytes, reason) = (self.offset, self.bytes, &self.reason);
        let messages = self
            .messages
            .map_or(String::new(), |m| format!(", {m} messages"));
        match self.part {
            Part::Chunk(n) => {
                write!(
                    f,
                    "chunk {n} at offset {offset} ({bytes} bytes{messages}): {reason}"
                )
            }
            Part::Bytes => write!(f, "{bytes} bytes at offset {offset}: {reason}"),
            Part::Attachment => {
                write!(f, "attachment at offset {offset} ({bytes} bytes): {reason}")
            }
            Part::DataSection => write!(f, "data section ({bytes} bytes): {reason}"),
            Part::Summary => write!(f, "summary at offset {offset} ({bytes} bytes): {reason}"),
            Part::Channel(id) => write!(
                f,
                "{} messages on channel {id}, first in the chunk at offset {offset}: {reason}",
                self.messages.unwrap_or(0)
            ),
        }
    }
}
