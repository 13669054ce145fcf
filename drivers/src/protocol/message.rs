//! The messages and their exact little-endian layouts.

/// The protocol version this code speaks; a board announcing another is
/// refused.
pub const PROTOCOL_VERSION: u16 = 1;

/// Message type bytes: board to host below 0x80, host to board from 0x80.
pub mod message_type {
    /// Board -> host: who the board is (answers HostHello).
    pub const BOARD_HELLO: u8 = 0x01;
    /// Board -> host: one sample, every sample period.
    pub const SAMPLE: u8 = 0x02;
    /// Board -> host: a fault the board detected.
    pub const FAULT: u8 = 0x03;
    /// Host -> board: start of a session.
    pub const HOST_HELLO: u8 = 0x81;
    /// Host -> board: the output for the sample just received.
    pub const COMMAND: u8 = 0x82;
    /// Host -> board: clear the board's latched fault.
    pub const CLEAR_FAULT: u8 = 0x83;
}

/// `Sample::status` bits.
pub mod status {
    /// The bridge drives the motor.
    pub const OUTPUT_ENABLED: u16 = 1 << 0;
    /// The bridge's current limit tripped (output off, latched).
    pub const OVERCURRENT: u16 = 1 << 1;
    /// No valid command came within the watchdog time (output off,
    /// latched until a command with `enable` after a ClearFault).
    pub const WATCHDOG_TRIPPED: u16 = 1 << 2;
    /// A load-cell channel is at its ADC's rail (a warning: the reading is
    /// clipped; the board does nothing about it).
    pub const ADC_OVERRANGE: u16 = 1 << 3;
    /// The board dropped samples it could not send (host too slow).
    pub const SAMPLES_DROPPED: u16 = 1 << 4;
    /// The bits that say the board opened the bridge by itself (latched
    /// until CLEAR_FAULT).
    pub const TRIPS: u16 = OVERCURRENT | WATCHDOG_TRIPPED;
}

/// A COMMAND feeds the board's watchdog only when it answers one of the
/// last this many samples the board sent: `answers_seq` is the newest
/// sample's `seq`, or one of the `WATCHDOG_FRESH_SAMPLES - 1` before it
/// (docs/protocol.md, "Watchdog").
pub const WATCHDOG_FRESH_SAMPLES: u32 = 3;

/// Whether a COMMAND answering `answers_seq` feeds the watchdog of a board
/// whose newest sample this session is `newest` (`None`: none sent yet, so
/// no COMMAND can answer one). Sequence numbers wrap.
pub const fn feeds_watchdog(newest: Option<u32>, answers_seq: u32) -> bool {
    match newest {
        Some(newest) => newest.wrapping_sub(answers_seq) < WATCHDOG_FRESH_SAMPLES,
        None => false,
    }
}

/// `FaultReport::code` values.
pub mod fault_code {
    /// The bridge's current limit tripped.
    pub const OVERCURRENT: u16 = 1;
    /// No valid command within the watchdog time.
    pub const WATCHDOG: u16 = 2;
    /// The load-cell ADC failed.
    pub const ADC: u16 = 3;
    /// The encoder counter failed.
    pub const ENCODER: u16 = 4;
    /// The host's protocol version was refused.
    pub const VERSION: u16 = 5;
    // Any other code is one this side does not know: the host treats it
    // as a board fault all the same (docs/protocol.md).
}

/// Board -> host: the board's identity and capabilities (13 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardHello {
    /// The protocol version the board speaks.
    pub protocol_version: u16,
    /// The board's serial number.
    pub board_id: u32,
    /// Its sample clock, Hz.
    pub sample_rate_hz: u16,
    /// Load-cell channels.
    pub channels: u8,
    /// Full-scale PWM duty (`Command::duty` runs from minus to plus this).
    pub pwm_max: u16,
    /// The watchdog time the board applies, ms.
    pub watchdog_ms: u16,
}

/// Board -> host: one sample (30 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// The board's sample counter, +1 per sample.
    pub seq: u32,
    /// The board's clock at the sample, us (wraps).
    pub timestamp_us: u32,
    /// The quadrature counter, counts (wraps).
    pub encoder: i32,
    /// The four load-cell ADC readings, counts.
    pub adc: [i32; 4],
    /// [`status`] bits.
    pub status: u16,
}

/// Board -> host: a fault report (6 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FaultReport {
    /// A [`fault_code`] value.
    pub code: u16,
    /// Code-specific detail.
    pub detail: u32,
}

/// Host -> board: the start of a session (4 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostHello {
    /// The protocol version the host speaks.
    pub protocol_version: u16,
    /// The watchdog time the host asks for, ms (the board may clamp it).
    pub watchdog_ms: u16,
}

/// Host -> board: the output, answering one sample (7 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Command {
    /// The `Sample::seq` this answers.
    pub answers_seq: u32,
    /// PWM duty, -pwm_max..=pwm_max (the sign is the direction).
    pub duty: i16,
    /// Drive the bridge (false: open, no current).
    pub enable: bool,
}

/// Every message of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// Board identity.
    BoardHello(BoardHello),
    /// A sample.
    Sample(Sample),
    /// A fault report.
    Fault(FaultReport),
    /// Host session start.
    HostHello(HostHello),
    /// Output command.
    Command(Command),
    /// Clear the board's fault.
    ClearFault,
}

/// Reads little-endian fields off a payload.
struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
}

impl Message {
    /// The type byte.
    pub const fn type_byte(&self) -> u8 {
        match self {
            Message::BoardHello(_) => message_type::BOARD_HELLO,
            Message::Sample(_) => message_type::SAMPLE,
            Message::Fault(_) => message_type::FAULT,
            Message::HostHello(_) => message_type::HOST_HELLO,
            Message::Command(_) => message_type::COMMAND,
            Message::ClearFault => message_type::CLEAR_FAULT,
        }
    }

    /// The payload's exact length for a type byte, or `None` for an unknown
    /// type.
    pub const fn payload_len(type_byte: u8) -> Option<usize> {
        match type_byte {
            message_type::BOARD_HELLO => Some(13),
            message_type::SAMPLE => Some(30),
            message_type::FAULT => Some(6),
            message_type::HOST_HELLO => Some(4),
            message_type::COMMAND => Some(7),
            message_type::CLEAR_FAULT => Some(0),
            _ => None,
        }
    }

    /// Writes the payload into `out` (which must hold [`Self::payload_len`]
    /// bytes); returns its length.
    pub fn write_payload(&self, out: &mut [u8]) -> usize {
        let mut at = 0;
        let mut put = |bytes: &[u8]| {
            out[at..at + bytes.len()].copy_from_slice(bytes);
            at += bytes.len();
        };
        match self {
            Message::BoardHello(h) => {
                put(&h.protocol_version.to_le_bytes());
                put(&h.board_id.to_le_bytes());
                put(&h.sample_rate_hz.to_le_bytes());
                put(&[h.channels]);
                put(&h.pwm_max.to_le_bytes());
                put(&h.watchdog_ms.to_le_bytes());
            }
            Message::Sample(s) => {
                put(&s.seq.to_le_bytes());
                put(&s.timestamp_us.to_le_bytes());
                put(&s.encoder.to_le_bytes());
                for a in s.adc {
                    put(&a.to_le_bytes());
                }
                put(&s.status.to_le_bytes());
            }
            Message::Fault(f) => {
                put(&f.code.to_le_bytes());
                put(&f.detail.to_le_bytes());
            }
            Message::HostHello(h) => {
                put(&h.protocol_version.to_le_bytes());
                put(&h.watchdog_ms.to_le_bytes());
            }
            Message::Command(c) => {
                put(&c.answers_seq.to_le_bytes());
                put(&c.duty.to_le_bytes());
                put(&[u8::from(c.enable)]);
            }
            Message::ClearFault => {}
        }
        at
    }

    /// Parses a payload of exactly the right length (checked by the caller
    /// with [`Self::payload_len`]); `None` for a bad field value.
    pub fn parse(type_byte: u8, payload: &[u8]) -> Option<Message> {
        if Self::payload_len(type_byte) != Some(payload.len()) {
            return None;
        }
        let mut r = Reader {
            buf: payload,
            at: 0,
        };
        Some(match type_byte {
            message_type::BOARD_HELLO => Message::BoardHello(BoardHello {
                protocol_version: r.u16(),
                board_id: r.u32(),
                sample_rate_hz: r.u16(),
                channels: r.u8(),
                pwm_max: r.u16(),
                watchdog_ms: r.u16(),
            }),
            message_type::SAMPLE => Message::Sample(Sample {
                seq: r.u32(),
                timestamp_us: r.u32(),
                encoder: r.i32(),
                adc: [r.i32(), r.i32(), r.i32(), r.i32()],
                status: r.u16(),
            }),
            message_type::FAULT => Message::Fault(FaultReport {
                code: r.u16(),
                detail: r.u32(),
            }),
            message_type::HOST_HELLO => Message::HostHello(HostHello {
                protocol_version: r.u16(),
                watchdog_ms: r.u16(),
            }),
            message_type::COMMAND => {
                let answers_seq = r.u32();
                let duty = i16::from_le_bytes(r.take());
                let enable = match r.u8() {
                    0 => false,
                    1 => true,
                    _ => return None,
                };
                Message::Command(Command {
                    answers_seq,
                    duty,
                    enable,
                })
            }
            message_type::CLEAR_FAULT => Message::ClearFault,
            _ => return None,
        })
    }
}
