//! The emulated board's end of the wire: the pty, or bytes in memory.

use std::collections::VecDeque;

use super::pty;
use crate::fdio::{self, FrameWriter, Io};

/// The board's end of the wire, non-blocking.
pub(super) trait Port {
    /// Reads what the host sent.
    fn read(&mut self, buf: &mut [u8]) -> Io;
    /// Writes one encoded frame (delimiter included).
    fn send_frame(&mut self, frame: &[u8]) -> Io;
    /// Writes raw bytes (garbage between frames).
    fn write(&mut self, bytes: &[u8]) -> Io;
}

/// The pty, with a writer that keeps a frame cut short from spoiling the
/// next.
pub(super) struct PtyPort {
    pub(super) pty: pty::Pty,
    writer: FrameWriter,
}

impl PtyPort {
    pub(super) fn new(pty: pty::Pty) -> Self {
        Self {
            pty,
            writer: FrameWriter::default(),
        }
    }
}

impl Port for PtyPort {
    fn read(&mut self, buf: &mut [u8]) -> Io {
        fdio::read(self.pty.fd(), buf)
    }
    fn send_frame(&mut self, frame: &[u8]) -> Io {
        self.writer.send(self.pty.fd(), frame)
    }
    fn write(&mut self, bytes: &[u8]) -> Io {
        fdio::write(self.pty.fd(), bytes)
    }
}

/// Bytes in memory: what the host sent, not yet read, and what the board
/// wrote, not yet taken.
#[derive(Debug, Default)]
pub(super) struct MemoryPort {
    pub(super) from_host: VecDeque<u8>,
    pub(super) to_host: Vec<u8>,
}

impl Port for MemoryPort {
    fn read(&mut self, buf: &mut [u8]) -> Io {
        if self.from_host.is_empty() {
            return Io::WouldBlock;
        }
        let n = buf.len().min(self.from_host.len());
        for (b, byte) in buf.iter_mut().zip(self.from_host.drain(..n)) {
            *b = byte;
        }
        Io::Ready(n)
    }
    fn send_frame(&mut self, frame: &[u8]) -> Io {
        self.write(frame)
    }
    fn write(&mut self, bytes: &[u8]) -> Io {
        self.to_host.extend_from_slice(bytes);
        Io::Ready(bytes.len())
    }
}
