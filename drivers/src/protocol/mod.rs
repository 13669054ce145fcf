//! The DAQ board's wire protocol, sans-IO and `no_std`: bytes in, messages
//! out; messages in, bytes into the caller's buffer. Nothing here
//! allocates. `docs/protocol.md` is the specification, with test vectors.
//!
//! A frame on the wire is `COBS(type, payload, CRC-32C) 0x00`: COBS keeps
//! `0x00` out of the frame so that the delimiter always resynchronises, and
//! the CRC-32C (Castagnoli) over type and payload rejects corrupted frames.
//!
//! ```
//! use drivers::protocol::{Command, FrameDecoder, Message, encode};
//!
//! let mut wire = [0u8; 64];
//! let n = encode(&Message::Command(Command { answers_seq: 7, duty: -1200, enable: true }), &mut wire).unwrap();
//! let mut decoder = FrameDecoder::new();
//! let got: Vec<_> = wire[..n].iter().filter_map(|b| decoder.push(*b)).collect();
//! assert_eq!(got, [Ok(Message::Command(Command { answers_seq: 7, duty: -1200, enable: true }))]);
//! ```

mod codec;
mod message;

pub use codec::{
    DecodeStats, EncodeError, FrameDecoder, FrameError, MAX_ENCODED, MAX_FRAME, encode,
};
pub use message::{
    BoardHello, Command, FaultReport, HostHello, Message, PROTOCOL_VERSION, Sample,
    WATCHDOG_FRESH_SAMPLES, fault_code, feeds_watchdog, message_type, status,
};
