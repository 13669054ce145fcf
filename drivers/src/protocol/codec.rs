//! Framing (COBS, `0x00` delimiter) and integrity (CRC-32C), into and out of
//! fixed buffers.

use crc::{CRC_32_ISCSI, Crc};

use super::message::Message;

/// CRC-32C (Castagnoli, the iSCSI polynomial 0x1EDC6F41, reflected, init and
/// xor-out 0xFFFFFFFF).
const CRC32C: Crc<u32> = Crc::<u32>::new(&CRC_32_ISCSI);

/// Largest decoded frame: type, the longest payload, CRC.
pub const MAX_FRAME: usize = 1 + 30 + 4;

/// Largest encoded frame, the delimiter included.
pub const MAX_ENCODED: usize = cobs::max_encoding_length(MAX_FRAME) + 1;

/// Why encoding failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The output buffer is shorter than [`MAX_ENCODED`].
    BufferTooSmall,
}

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// More bytes before a delimiter than any frame has.
    Oversize,
    /// Not valid COBS.
    Cobs,
    /// Shorter than type and CRC.
    TooShort,
    /// The CRC does not match.
    Crc,
    /// An unknown type byte.
    UnknownType(u8),
    /// The right type, the wrong length or a bad field value.
    BadPayload(u8),
}

/// Encodes `message` as a delimited frame into `out`; returns its length.
/// A frame is sent as `0x00`-free bytes followed by `0x00`; a sender may
/// also put a `0x00` before it, which a decoder skips.
pub fn encode(message: &Message, out: &mut [u8]) -> Result<usize, EncodeError> {
    if out.len() < MAX_ENCODED {
        return Err(EncodeError::BufferTooSmall);
    }
    let mut frame = [0u8; MAX_FRAME];
    frame[0] = message.type_byte();
    let n = 1 + message.write_payload(&mut frame[1..]);
    let crc = CRC32C.checksum(&frame[..n]);
    frame[n..n + 4].copy_from_slice(&crc.to_le_bytes());
    let len = cobs::try_encode(&frame[..n + 4], out).map_err(|_| EncodeError::BufferTooSmall)?;
    out[len] = 0;
    Ok(len + 1)
}

/// What the decoder has seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeStats {
    /// Valid frames.
    pub frames: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Runs that were not valid COBS.
    pub cobs_errors: u64,
    /// Runs longer than any frame.
    pub oversize: u64,
    /// Frames too short, of an unknown type or with a bad payload.
    pub malformed: u64,
}

impl core::ops::AddAssign for DecodeStats {
    fn add_assign(&mut self, other: Self) {
        self.frames += other.frames;
        self.crc_errors += other.crc_errors;
        self.cobs_errors += other.cobs_errors;
        self.oversize += other.oversize;
        self.malformed += other.malformed;
    }
}

/// A streaming decoder: bytes in, messages out, one byte at a time, with a
/// fixed buffer. After any error it resynchronises at the next `0x00`.
#[derive(Debug, Clone)]
pub struct FrameDecoder {
    buf: [u8; MAX_ENCODED],
    len: usize,
    overflow: bool,
    stats: DecodeStats,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self {
            buf: [0; MAX_ENCODED],
            len: 0,
            overflow: false,
            stats: DecodeStats {
                frames: 0,
                crc_errors: 0,
                cobs_errors: 0,
                oversize: 0,
                malformed: 0,
            },
        }
    }

    /// What has been decoded and rejected so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Takes one byte; at a delimiter returns the frame's outcome (`None`
    /// for an empty run between two delimiters).
    pub fn push(&mut self, byte: u8) -> Option<Result<Message, FrameError>> {
        if byte != 0 {
            if self.len < self.buf.len() {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow = true;
            }
            return None;
        }
        let (len, overflow) = (self.len, self.overflow);
        self.len = 0;
        self.overflow = false;
        if overflow {
            self.stats.oversize += 1;
            return Some(Err(FrameError::Oversize));
        }
        if len == 0 {
            return None;
        }
        Some(self.finish(len))
    }

    fn finish(&mut self, len: usize) -> Result<Message, FrameError> {
        let Ok(n) = cobs::decode_in_place(&mut self.buf[..len]) else {
            self.stats.cobs_errors += 1;
            return Err(FrameError::Cobs);
        };
        if n < 5 {
            self.stats.malformed += 1;
            return Err(FrameError::TooShort);
        }
        let (body, crc) = self.buf[..n].split_at(n - 4);
        let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
        if CRC32C.checksum(body) != crc {
            self.stats.crc_errors += 1;
            return Err(FrameError::Crc);
        }
        let type_byte = body[0];
        if Message::payload_len(type_byte).is_none() {
            self.stats.malformed += 1;
            return Err(FrameError::UnknownType(type_byte));
        }
        match Message::parse(type_byte, &body[1..]) {
            Some(m) => {
                self.stats.frames += 1;
                Ok(m)
            }
            None => {
                self.stats.malformed += 1;
                Err(FrameError::BadPayload(type_byte))
            }
        }
    }
}
