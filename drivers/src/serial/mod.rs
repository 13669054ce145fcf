//! The USB DAQ board's driver: the protocol of `docs/protocol.md` over a
//! serial port, behind the rig traits.
//!
//! The board's sample clock paces the loop (`Rig::wait_for_sample`): each
//! sample is read, the loop runs, and `set_voltage` (or `disable`) answers
//! it with one COMMAND. The real-time side only reads, decodes and writes
//! on an already open descriptor, into fixed buffers; opening the port and
//! the handshake run on a helper thread, at start and again after a
//! disconnect, and reach the loop through a lock-free queue.
//!
//! After a disconnect the driver reconnects by itself, but it never drives
//! by itself: the loop sees failed reads meanwhile, its supervisor latches
//! a fault, and the output stays off until an operator clears it and arms.
//! A board's own latched trip (watchdog, overcurrent) makes `set_voltage`
//! fail until `clear_fault`.

mod clock;
mod connect;
mod error;

pub use error::SerialError;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use std::os::fd::AsRawFd;

use connect::{Reconnector, Session};

use crate::fdio::{self, Io};
use crate::protocol::{
    Command, DecodeStats, MAX_ENCODED, Message, PROTOCOL_VERSION, Sample, encode, status,
};
use crate::{
    CELL_COUNT, Device, DriverError, Encoder, ErrorKind, LinkStats, LoadCells, Rig, VoltageOutput,
};

/// How the driver reaches the board.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialConfig {
    /// The port: a stable `/dev/serial/by-id/...` link, `/dev/daq-board`
    /// from the udev rule, or a pty from `daq-board-sim`.
    pub port: PathBuf,
    /// Baud rate (a USB CDC-ACM board ignores it; a UART needs at least
    /// 460 800 at 1 kHz).
    pub baud: u32,
    /// The H-bridge's supply, V: full-scale duty applies this.
    pub supply_v: f64,
    /// The board-side watchdog time to ask for, ms.
    pub watchdog_ms: u16,
    /// The sample rate the loop expects, Hz; a board announcing another is
    /// refused.
    pub rate_hz: u32,
    /// How long to wait for BOARD_HELLO.
    pub handshake_timeout: Duration,
    /// How often to try again after a disconnect.
    pub reconnect_interval: Duration,
}

/// Status bits that mean the board has opened the bridge by itself.
const BOARD_TRIPPED: u16 = status::WATCHDOG_TRIPPED | status::OVERCURRENT;

/// A wait that ended with the link gone.
const LINK_LOST: DriverError = DriverError::new(Device::SampleClock, ErrorKind::Disconnected);
/// A wait that ended with no sample.
const NO_SAMPLE: DriverError = DriverError::new(Device::SampleClock, ErrorKind::Timeout);

/// Samples after a CLEAR_FAULT during which a trip bit still shown is the
/// board not having read it yet.
const CLEAR_GRACE_SAMPLES: u32 = 10;

/// The rig behind the serial DAQ board.
pub struct SerialRig {
    config: SerialConfig,
    session: Option<Session>,
    reconnector: Reconnector,
    /// The newest sample, and whether this tick got it.
    latest: Option<Sample>,
    fresh: bool,
    /// The first read of a session takes what queued up since the
    /// handshake without counting it late.
    catching_up: bool,
    /// The board's duty scale.
    pwm_max: u16,
    board_id: u32,
    enabled: bool,
    /// Trip bits are ignored up to this sample after a CLEAR_FAULT.
    clear_grace_until: Option<u32>,
    stats: LinkStats,
    /// The board's clock against the host's, this session.
    clock: clock::ClockEstimate,
    /// Decoder counts of the sessions that ended.
    past: DecodeStats,
    rx: [u8; 1024],
    tx: [u8; MAX_ENCODED],
}

impl SerialRig {
    /// Opens the port and brings the board into session; fails with the
    /// reason (port missing, no answer, another protocol version, a
    /// sample rate or channel count that does not fit).
    pub fn open(config: SerialConfig) -> Result<Self, SerialError> {
        let session = connect::open_session(&config)?;
        let reconnector = Reconnector::start(config.clone())?;
        let mut rig = Self {
            config,
            session: None,
            reconnector,
            latest: None,
            fresh: false,
            catching_up: true,
            pwm_max: 1,
            board_id: 0,
            enabled: false,
            clear_grace_until: None,
            stats: LinkStats::default(),
            clock: clock::ClockEstimate::new(),
            past: DecodeStats::default(),
            rx: [0; 1024],
            tx: [0; MAX_ENCODED],
        };
        rig.install(session);
        Ok(rig)
    }

    fn install(&mut self, session: Session) {
        self.pwm_max = session.hello.pwm_max;
        self.board_id = session.hello.board_id;
        self.session = Some(session);
        // A new session's numbering starts afresh: no gap to count.
        self.latest = None;
        self.fresh = false;
        self.catching_up = true;
        self.clock = clock::ClockEstimate::new();
        self.enabled = false;
        self.clear_grace_until = None;
        self.stats.connected = true;
    }

    /// The session is gone: hand it to the reconnecting thread.
    fn lose(&mut self) {
        self.enabled = false;
        self.fresh = false;
        self.stats.connected = false;
        if let Some(session) = self.session.take() {
            self.past += session.decoder.stats();
            self.reconnector.lost(session);
        }
    }

    /// Reads what the port holds and decodes it. `Ok(true)` when a new
    /// sample came.
    fn pump(&mut self) -> Result<bool, ()> {
        let Some(session) = self.session.as_mut() else {
            return Err(());
        };
        let fd = session.port.as_raw_fd();
        let mut got = false;
        loop {
            let n = match fdio::read(fd, &mut self.rx) {
                Io::Ready(n) => n,
                Io::WouldBlock => {
                    if got {
                        self.catching_up = false;
                    }
                    return Ok(got);
                }
                Io::HangUp => return Err(()),
            };
            for &byte in &self.rx[..n] {
                match session.decoder.push(byte) {
                    Some(Ok(Message::Sample(s))) => {
                        if let Some(prev) = self.latest {
                            let gap = s.seq.wrapping_sub(prev.seq);
                            if gap == 0 {
                                // The same sample again: not news.
                                continue;
                            }
                            if gap < u32::MAX / 2 {
                                self.stats.lost_samples += u64::from(gap - 1);
                            }
                        }
                        self.clock.sample(s.timestamp_us, Instant::now());
                        if (self.fresh || got) && !self.catching_up {
                            self.stats.late_samples += 1;
                        }
                        self.latest = Some(s);
                        self.stats.board_status = s.status;
                        got = true;
                    }
                    Some(Ok(Message::Fault(f))) => {
                        self.stats.board_faults += 1;
                        self.stats.last_board_fault = f.code;
                    }
                    // A repeated hello, or the host's own kinds: nothing to do.
                    Some(Ok(_)) | Some(Err(_)) | None => {}
                }
            }
        }
    }

    /// Sends one command answering the newest sample.
    fn send(&mut self, message: &Message) -> Result<(), DriverError> {
        let Some(session) = self.session.as_mut() else {
            return Err(DriverError::new(Device::Output, ErrorKind::Disconnected));
        };
        let n = encode(message, &mut self.tx)
            .map_err(|_| DriverError::new(Device::Output, ErrorKind::OutOfRange))?;
        match session.writer.send(session.port.as_raw_fd(), &self.tx[..n]) {
            Io::Ready(k) if k == n => Ok(()),
            Io::Ready(_) | Io::WouldBlock => {
                Err(DriverError::new(Device::Output, ErrorKind::Overrun))
            }
            Io::HangUp => {
                self.lose();
                Err(DriverError::new(Device::Output, ErrorKind::Disconnected))
            }
        }
    }

    fn answered_seq(&self) -> u32 {
        self.latest.map_or(0, |s| s.seq)
    }

    /// Whether the board has opened the bridge by itself (and it is not
    /// just the CLEAR_FAULT still in flight).
    fn board_tripped(&self) -> bool {
        let Some(s) = self.latest else {
            return false;
        };
        if s.status & BOARD_TRIPPED == 0 {
            return false;
        }
        self.clear_grace_until
            .is_none_or(|until| until.wrapping_sub(s.seq) >= u32::MAX / 2)
    }

    fn sensor_error(&self, device: Device) -> DriverError {
        DriverError::new(
            device,
            if self.session.is_none() {
                ErrorKind::Disconnected
            } else {
                ErrorKind::Timeout
            },
        )
    }
}

impl Encoder for SerialRig {
    fn read_counts(&mut self) -> Result<i32, DriverError> {
        match self.latest {
            Some(s) if self.fresh => Ok(s.encoder),
            _ => Err(self.sensor_error(Device::Encoder)),
        }
    }
}

impl LoadCells for SerialRig {
    fn read_raw(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), DriverError> {
        match self.latest {
            Some(s) if self.fresh => {
                *raw = s.adc;
                Ok(())
            }
            _ => Err(self.sensor_error(Device::LoadCells)),
        }
    }
}

impl VoltageOutput for SerialRig {
    fn set_voltage(&mut self, volts: f64) -> Result<f64, DriverError> {
        if self.session.is_none() {
            self.enabled = false;
            return Err(DriverError::new(Device::Output, ErrorKind::Disconnected));
        }
        if !volts.is_finite() {
            let _ = self.disable();
            return Err(DriverError::new(Device::Output, ErrorKind::OutOfRange));
        }
        if self.board_tripped() {
            let _ = self.disable();
            return Err(DriverError::new(Device::Output, ErrorKind::Refused));
        }
        let full = f64::from(self.pwm_max);
        let duty = (volts / self.config.supply_v * full)
            .round()
            .clamp(-full, full);
        let result = self.send(&Message::Command(Command {
            answers_seq: self.answered_seq(),
            duty: duty as i16,
            enable: true,
        }));
        self.enabled = result.is_ok();
        result.map(|()| duty / full * self.config.supply_v)
    }

    /// With no link the board cannot be told, and needs not be: a board
    /// that hears no command opens its bridge within its watchdog time
    /// (docs/protocol.md), which is what the link's loss guarantees.
    fn disable(&mut self) -> Result<(), DriverError> {
        self.enabled = false;
        if self.session.is_none() {
            return Ok(());
        }
        self.send(&Message::Command(Command {
            answers_seq: self.answered_seq(),
            duty: 0,
            enable: false,
        }))
    }

    fn is_enabled(&self) -> bool {
        self.enabled && self.session.is_some()
    }

    fn clear_fault(&mut self) -> Result<(), DriverError> {
        self.send(&Message::ClearFault)?;
        self.clear_grace_until = Some(self.answered_seq().wrapping_add(CLEAR_GRACE_SAMPLES));
        Ok(())
    }
}

impl Rig for SerialRig {
    fn wait_for_sample(&mut self, timeout_ns: u64) -> Result<(), DriverError> {
        self.fresh = false;
        let timeout = Duration::from_nanos(timeout_ns);
        if self.session.is_none() {
            match self.reconnector.take() {
                Some(session) => {
                    self.install(session);
                    self.stats.reconnects += 1;
                }
                None => {
                    std::thread::sleep(timeout);
                    return Err(LINK_LOST);
                }
            }
        }
        let start = Instant::now();
        loop {
            match self.pump() {
                Ok(true) => {
                    self.fresh = true;
                    return Ok(());
                }
                Ok(false) => {}
                Err(()) => {
                    self.lose();
                    return Err(LINK_LOST);
                }
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Err(NO_SAMPLE);
            }
            let fd = match &self.session {
                Some(s) => s.port.as_raw_fd(),
                None => {
                    return Err(LINK_LOST);
                }
            };
            if fdio::wait_readable(fd, left) == Io::HangUp {
                self.lose();
                return Err(LINK_LOST);
            }
        }
    }

    fn link(&self) -> Option<LinkStats> {
        let mut s = self.stats;
        let mut d = self.past;
        if let Some(session) = &self.session {
            d += session.decoder.stats();
        }
        s.frames = d.frames;
        s.crc_errors = d.crc_errors;
        s.framing_errors = d.cobs_errors + d.oversize + d.malformed;
        s.board_clock_ppm = self.clock.ppm();
        Some(s)
    }

    fn describe(&self) -> String {
        format!(
            "DAQ board {:#010x} on {} (protocol {}, {} Hz, PWM +-{}, watchdog asked {} ms)",
            self.board_id,
            self.config.port.display(),
            PROTOCOL_VERSION,
            self.config.rate_hz,
            self.pwm_max,
            self.config.watchdog_ms
        )
    }
}

impl Drop for SerialRig {
    /// The last command a dropped driver sends opens the bridge.
    fn drop(&mut self) {
        let _ = self.disable();
    }
}
