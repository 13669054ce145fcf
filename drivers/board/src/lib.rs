//! The DAQ board's logic of docs/protocol.md, for a firmware: `no_std`,
//! no allocation, no MCU of its own. It is `drivers::board` (the module
//! `daq-board-sim` runs, so that what the emulator tests is what a board
//! runs) with the wire protocol beside it, on `drivers` built without
//! `std`. (The code lives in `drivers` because `drivers::board_sim` runs
//! it: a crate of its own on top of `drivers` would make a cycle.)
//!
//! # Time
//!
//! The board is **stepped by its caller**: a timer interrupt at the
//! sample rate (1 kHz) calls [`Board::period`], and the host's bytes go to
//! [`Board::on_bytes`] as they arrive (from the UART or USB interrupt, or
//! read between periods). The watchdog counts periods, so it needs no
//! clock of its own; [`Clock`] gives the samples' `timestamp_us` only.
//! A frame counts as arrived in a period when its 0x00 was given to
//! `on_bytes` before that period's [`Board::period`] call.
//!
//! # Hardware
//!
//! One small trait per part, as in embedded-hal: [`Quadrature`] (the x4
//! encoder count), [`CellAdc`] (the four bridges' readings), [`HBridge`]
//! (PWM duty and the enable that opens it), [`CurrentSense`] (mA, for the
//! limit B8) and [`Clock`] (microseconds). [`Hal`] is all five. Frames go
//! out through an [`Outbox`], which also hears an [`Event`] for each
//! thing the board did.
//!
//! # Example
//!
//! ```
//! use daq_board::protocol::{FrameDecoder, HostHello, MAX_ENCODED, Message, encode};
//! use daq_board::{Board, BoardConfig, CellAdc, Clock, CurrentSense, HBridge, Outbox, Quadrature, SensorFailed};
//!
//! /// The board's peripherals (here: fixed readings).
//! struct Pins { duty: Option<i16>, us: u32 }
//! impl Quadrature for Pins { fn count(&mut self) -> Result<i32, SensorFailed> { Ok(0) } }
//! impl CellAdc for Pins {
//!     fn read(&mut self, raw: &mut [i32; 4]) -> Result<(), SensorFailed> { *raw = [3400; 4]; Ok(()) }
//! }
//! impl HBridge for Pins {
//!     fn drive(&mut self, duty: i16) { self.duty = Some(duty) }
//!     fn open(&mut self) { self.duty = None }
//! }
//! impl CurrentSense for Pins { fn current_ma(&mut self) -> u32 { 0 } }
//! impl Clock for Pins { fn now_us(&mut self) -> u32 { self.us } }
//!
//! /// The UART's transmit side (here: a buffer).
//! struct Uart(Vec<u8>);
//! impl Outbox for Uart {
//!     fn send(&mut self, _: &Message, frame: &[u8]) -> bool { self.0.extend_from_slice(frame); true }
//! }
//!
//! let mut board = Board::new(BoardConfig::default()).unwrap();
//! let (mut pins, mut uart) = (Pins { duty: None, us: 0 }, Uart(Vec::new()));
//! // The host's HOST_HELLO arrives (the UART interrupt hands its bytes over).
//! let mut hello = [0u8; MAX_ENCODED];
//! let n = encode(&Message::HostHello(HostHello { protocol_version: 1, watchdog_ms: 5 }), &mut hello).unwrap();
//! board.on_bytes(&hello[..n], &mut pins, &mut uart);
//! // The 1 kHz timer interrupt.
//! pins.us += 1000;
//! board.period(&mut pins, &mut uart);
//! let mut decoder = FrameDecoder::new();
//! let sent: Vec<Message> = uart.0.iter().filter_map(|b| decoder.push(*b)).map(Result::unwrap).collect();
//! assert!(matches!(sent[0], Message::BoardHello(h) if h.watchdog_ms == 5));
//! assert!(matches!(sent[1], Message::Sample(s) if s.seq == 0 && s.timestamp_us == 1000));
//! assert_eq!(pins.duty, None); // nothing drives without a fresh COMMAND
//! ```

#![no_std]

pub use drivers::board::*;
pub use drivers::protocol;
