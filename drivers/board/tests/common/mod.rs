//! A host and a board's hardware on the board logic's wire, stepped by the
//! test: what the board sends is decoded, what the bridge was told is kept.

#![allow(dead_code)] // each test file uses its part of the bench

use daq_board::protocol::{
    Command, FrameDecoder, HostHello, MAX_ENCODED, Message, PROTOCOL_VERSION, Sample, encode,
};
use daq_board::{
    Board, BoardConfig, CellAdc, Clock, CurrentSense, Event, HBridge, Outbox, Quadrature,
    SensorFailed,
};

/// The board's hardware, as a test sets it.
#[derive(Debug, Default)]
pub struct Pins {
    /// What the bridge was last told: `Some(duty)` drives, `None` open.
    pub bridge: Option<i16>,
    /// Every `drive` call's duty.
    pub drives: Vec<i16>,
    pub current_ma: u32,
    pub encoder_fails: bool,
    pub cells_fail: bool,
    pub adc: [i32; 4],
    pub us: u32,
}

impl Quadrature for Pins {
    fn count(&mut self) -> Result<i32, SensorFailed> {
        if self.encoder_fails {
            Err(SensorFailed)
        } else {
            Ok(0)
        }
    }
}
impl CellAdc for Pins {
    fn read(&mut self, raw: &mut [i32; 4]) -> Result<(), SensorFailed> {
        *raw = self.adc;
        if self.cells_fail {
            Err(SensorFailed)
        } else {
            Ok(())
        }
    }
}
impl HBridge for Pins {
    fn drive(&mut self, duty: i16) {
        self.bridge = Some(duty);
        self.drives.push(duty);
    }
    /// An open bridge carries no current.
    fn open(&mut self) {
        self.bridge = None;
        self.current_ma = 0;
    }
}
impl CurrentSense for Pins {
    fn current_ma(&mut self) -> u32 {
        self.current_ma
    }
}
impl Clock for Pins {
    fn now_us(&mut self) -> u32 {
        self.us
    }
}

/// The board's transmit side: bytes kept, or refused when `full`.
#[derive(Debug, Default)]
pub struct Wire {
    pub bytes: Vec<u8>,
    pub full: bool,
    pub events: Vec<Event>,
}

impl Outbox for Wire {
    fn send(&mut self, _: &Message, frame: &[u8]) -> bool {
        if self.full {
            return false;
        }
        self.bytes.extend_from_slice(frame);
        true
    }
    fn event(&mut self, event: Event) {
        self.events.push(event);
    }
}

/// A host on the board's wire.
pub struct Bench {
    pub board: Board,
    pub pins: Pins,
    pub wire: Wire,
    decoder: FrameDecoder,
    /// The newest sample the host got.
    pub newest: Option<Sample>,
}

impl Bench {
    pub fn new(config: BoardConfig) -> Self {
        Self {
            board: Board::new(config).unwrap(),
            pins: Pins::default(),
            wire: Wire::default(),
            decoder: FrameDecoder::new(),
            newest: None,
        }
    }

    /// Raw bytes from the host; what the board answered at once.
    pub fn bytes(&mut self, bytes: &[u8]) -> Vec<Message> {
        self.board.on_bytes(bytes, &mut self.pins, &mut self.wire);
        self.sent()
    }

    pub fn send(&mut self, message: Message) -> Vec<Message> {
        let mut frame = [0u8; MAX_ENCODED];
        let n = encode(&message, &mut frame).unwrap();
        self.bytes(&frame[..n])
    }

    pub fn hello_version(&mut self, protocol_version: u16, watchdog_ms: u16) -> Vec<Message> {
        self.send(Message::HostHello(HostHello {
            protocol_version,
            watchdog_ms,
        }))
    }

    pub fn hello(&mut self, watchdog_ms: u16) -> Vec<Message> {
        self.hello_version(PROTOCOL_VERSION, watchdog_ms)
    }

    pub fn answer(&mut self, answers_seq: u32, duty: i16, enable: bool) -> Vec<Message> {
        self.send(Message::Command(Command {
            answers_seq,
            duty,
            enable,
        }))
    }

    /// A COMMAND answering the newest sample.
    pub fn command(&mut self, duty: i16, enable: bool) -> Vec<Message> {
        let seq = self.newest.expect("a sample to answer").seq;
        self.answer(seq, duty, enable)
    }

    /// One sample period (the clock 1 ms on); what the board sent in it.
    pub fn period(&mut self) -> Vec<Message> {
        self.pins.us = self.pins.us.wrapping_add(1000);
        self.board.period(&mut self.pins, &mut self.wire);
        self.sent()
    }

    /// The one sample of a period with nothing else in it.
    pub fn quiet_period(&mut self) -> Sample {
        match self.period().as_slice() {
            [Message::Sample(s)] => *s,
            other => panic!("expected a sample alone, got {other:?}"),
        }
    }

    fn sent(&mut self) -> Vec<Message> {
        let mut out = Vec::new();
        for b in std::mem::take(&mut self.wire.bytes) {
            if let Some(frame) = self.decoder.push(b) {
                let message = frame.expect("the board sends only valid frames");
                if let Message::Sample(s) = message {
                    self.newest = Some(s);
                }
                out.push(message);
            }
        }
        out
    }
}

/// A frame of any type and payload, with its CRC-32C, COBS and delimiter:
/// for fields the encoder would never write.
pub fn raw_frame(type_byte: u8, payload: &[u8]) -> Vec<u8> {
    let mut body = vec![type_byte];
    body.extend_from_slice(payload);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI).checksum(&body);
    body.extend_from_slice(&crc.to_le_bytes());
    let mut out = cobs::encode_vec(&body);
    out.push(0);
    out
}
