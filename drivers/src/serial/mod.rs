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
//!
//! Every sample is answered from the session's start: until the loop takes
//! a session, the helper thread answers for it with the bridge open. A
//! COMMAND that drives answers a sample that came this period; with none,
//! nothing is sent and the board holds its duty (its watchdog, fed only by
//! answers to its newest samples, opens the bridge if that goes on).
//!
//! Every fault the board reports of itself (each FAULT code, unknown ones
//! too, and the trip bits of its samples) is latched by class
//! ([`BoardFaults`], `Rig::board_faults`) until `clear_fault`, and makes
//! `set_voltage` fail meanwhile.

mod clear_wait;
mod clock;
mod connect;
mod error;
mod stream_check;

pub use error::SerialError;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use std::os::fd::AsRawFd;

use clear_wait::ClearWait;
use connect::{Reconnector, Session};

use crate::fdio::{self, Io};
use crate::protocol::{Command, DecodeStats, MAX_ENCODED, Message, PROTOCOL_VERSION, encode};
use crate::{
    BoardFaults, CELL_COUNT, Device, DriverError, Encoder, ErrorKind, LinkStats, LoadCells, Rig,
    VoltageOutput,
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
    /// The board-side watchdog time to ask for, ms. A board that applies
    /// a longer one (its BOARD_HELLO says) is refused.
    pub watchdog_ms: u16,
    /// The sample rate the loop expects, Hz; a board announcing another is
    /// refused.
    pub rate_hz: u32,
    /// How long to wait for BOARD_HELLO.
    pub handshake_timeout: Duration,
    /// How often to try again after a disconnect.
    pub reconnect_interval: Duration,
}

/// A wait that ended with the link gone.
const LINK_LOST: DriverError = DriverError::new(Device::SampleClock, ErrorKind::Disconnected);
/// A wait that ended with no sample.
const NO_SAMPLE: DriverError = DriverError::new(Device::SampleClock, ErrorKind::Timeout);

/// How long a wait retries taking a session the helper thread is
/// answering for at that moment.
const TAKE_RETRY: Duration = Duration::from_micros(50);

/// The rig behind the serial DAQ board.
pub struct SerialRig {
    config: SerialConfig,
    /// The session in the loop's hands (its newest sample in `latest`).
    session: Option<Session>,
    reconnector: Reconnector,
    /// Whether this period's wait brought a new sample.
    fresh: bool,
    /// The first read of a session takes what queued up since the
    /// handshake without counting it late.
    catching_up: bool,
    /// The board's duty scale.
    pwm_max: u16,
    board_id: u32,
    /// The watchdog time the board applies, ms (its BOARD_HELLO).
    watchdog_ms: u16,
    enabled: bool,
    /// What the bridge drives while `enabled`, V (held when no sample
    /// came).
    applied_v: f64,
    /// A CLEAR_FAULT the board has not shown it read yet: the trip bits
    /// of the samples it sent before are ignored (H11).
    clear_wait: Option<ClearWait>,
    /// The board's faults, latched until `clear_fault`.
    board_faults: BoardFaults,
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
    ///
    /// From the hello on, the helper thread answers every sample (the
    /// bridge open) until the loop's first wait takes the session over.
    pub fn open(config: SerialConfig) -> Result<Self, SerialError> {
        let session = connect::open_session(&config)?;
        let (pwm_max, board_id, watchdog_ms) = (
            session.hello.pwm_max,
            session.hello.board_id,
            session.hello.watchdog_ms,
        );
        let reconnector = Reconnector::start(config.clone(), session)?;
        Ok(Self {
            config,
            session: None,
            reconnector,
            fresh: false,
            catching_up: true,
            pwm_max,
            board_id,
            watchdog_ms,
            enabled: false,
            applied_v: 0.0,
            clear_wait: None,
            board_faults: BoardFaults::NONE,
            stats: LinkStats {
                connected: true,
                ..LinkStats::default()
            },
            clock: clock::ClockEstimate::new(),
            past: DecodeStats::default(),
            rx: [0; 1024],
            tx: [0; MAX_ENCODED],
        })
    }

    /// Takes a session over from the helper thread, with what its frames
    /// told while the thread held it.
    fn install(&mut self, mut session: Session) {
        self.pwm_max = session.hello.pwm_max;
        self.board_id = session.hello.board_id;
        self.watchdog_ms = session.hello.watchdog_ms;
        self.drain(&mut session);
        self.session = Some(session);
        self.fresh = false;
        self.catching_up = true;
        self.clock = clock::ClockEstimate::new();
        self.enabled = false;
        self.clear_wait = None;
        self.stats.connected = true;
    }

    /// Moves what a session's frames told into the driver's counts and its
    /// latched faults.
    fn drain(&mut self, session: &mut Session) {
        let t = std::mem::take(&mut session.tally);
        self.stats.lost_samples += t.lost_samples;
        if t.fault_reports > 0 {
            self.stats.board_faults += t.fault_reports;
            self.stats.last_board_fault = t.last_fault_code;
        }
        self.board_faults |= t.faults;
        if let Some(s) = session.latest {
            self.stats.board_status = s.status;
        }
    }

    /// A session on offer, taken within `timeout` (the helper thread may be
    /// answering for it at this moment); `None` with none on offer.
    fn take_session(&mut self, timeout: Duration) -> Option<Session> {
        let start = Instant::now();
        loop {
            if let Some(session) = self.reconnector.take() {
                return Some(session);
            }
            let left = timeout.saturating_sub(start.elapsed());
            if !self.reconnector.offered() {
                std::thread::sleep(left);
                return None;
            }
            if left.is_zero() {
                return None;
            }
            std::thread::sleep(TAKE_RETRY.min(left));
        }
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

    /// Reads what the port holds and decodes it (gaps, faults, the clock).
    /// `Ok(true)` when a new sample came.
    fn pump(&mut self) -> Result<bool, ()> {
        let Some(mut session) = self.session.take() else {
            return Err(());
        };
        let clock = &mut self.clock;
        let got = session.pump(&mut self.rx, &mut self.clear_wait, self.enabled, |s| {
            clock.sample(s.timestamp_us, Instant::now());
        });
        self.drain(&mut session);
        self.session = Some(session);
        let got = got?;
        if got > 0 {
            // Samples that queued behind the first one: the loop takes only
            // the newest (after a new session's catch-up, counted late).
            if !self.catching_up {
                self.stats.late_samples += u64::from(got - 1);
            }
            self.catching_up = false;
        }
        Ok(got > 0)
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
        self.latest().map_or(0, |s| s.seq)
    }

    /// The session's newest sample.
    fn latest(&self) -> Option<crate::protocol::Sample> {
        self.session.as_ref().and_then(|s| s.latest)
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
        match self.latest() {
            Some(s) if self.fresh => Ok(s.encoder),
            _ => Err(self.sensor_error(Device::Encoder)),
        }
    }
}

impl LoadCells for SerialRig {
    fn read_raw(&mut self, raw: &mut [i32; CELL_COUNT]) -> Result<(), DriverError> {
        match self.latest() {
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
        if !self.board_faults.is_empty() {
            let _ = self.disable();
            return Err(DriverError::new(Device::Output, ErrorKind::Refused));
        }
        if !self.fresh {
            // No new sample this period: a COMMAND that drives answers
            // only a new one (docs/protocol.md). The board holds its duty.
            return Ok(if self.enabled { self.applied_v } else { 0.0 });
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
        self.applied_v = if self.enabled {
            duty / full * self.config.supply_v
        } else {
            0.0
        };
        result.map(|()| self.applied_v)
    }

    /// Sent whether or not a new sample came (the board obeys `enable = 0`
    /// from any COMMAND). With no link the board cannot be told, and needs
    /// not be: a board that hears no command opens its bridge within its
    /// watchdog time (docs/protocol.md), which is what the link's loss
    /// guarantees.
    fn disable(&mut self) -> Result<(), DriverError> {
        self.enabled = false;
        self.applied_v = 0.0;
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

    /// Only a CLEAR_FAULT that went out clears the latched board faults: a
    /// board that was not told still has its latch.
    fn clear_fault(&mut self) -> Result<(), DriverError> {
        self.send(&Message::ClearFault)?;
        // The board reads it within what the host waits for its hello:
        // one that still shows its trip after that did not read it.
        let bound =
            self.config.handshake_timeout.as_millis() * u128::from(self.config.rate_hz) / 1000;
        self.clear_wait = Some(ClearWait::new(
            self.latest().map(|s| s.seq),
            u32::try_from(bound).unwrap_or(u32::MAX),
        ));
        self.board_faults = BoardFaults::NONE;
        Ok(())
    }
}

impl Rig for SerialRig {
    fn wait_for_sample(&mut self, timeout_ns: u64) -> Result<(), DriverError> {
        self.fresh = false;
        let timeout = Duration::from_nanos(timeout_ns);
        let start = Instant::now();
        if self.session.is_none() {
            match self.take_session(timeout) {
                Some(session) => {
                    if !session.initial {
                        self.stats.reconnects += 1;
                    }
                    self.install(session);
                }
                None => return Err(LINK_LOST),
            }
        }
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

    fn board_faults(&self) -> BoardFaults {
        self.board_faults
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

    /// The board as its BOARD_HELLO announced it: the watchdog is the one
    /// it applies (and what was asked, when the board clamped it shorter).
    fn describe(&self) -> String {
        let asked = if self.watchdog_ms == self.config.watchdog_ms {
            String::new()
        } else {
            format!(", asked {} ms", self.config.watchdog_ms)
        };
        format!(
            "DAQ board {:#010x} on {} (protocol {}, {} Hz, PWM +-{}, watchdog {} ms{asked})",
            self.board_id,
            self.config.port.display(),
            PROTOCOL_VERSION,
            self.config.rate_hz,
            self.pwm_max,
            self.watchdog_ms,
        )
    }
}

impl Drop for SerialRig {
    /// The last command a dropped driver sends opens the bridge.
    fn drop(&mut self) {
        let _ = self.disable();
    }
}
