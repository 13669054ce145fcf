//! Opening the port and the HELLO handshake, and the thread that does both
//! again after a disconnect. All of it allocates and blocks, so none of it
//! runs on the real-time thread: a new session reaches the loop through a
//! lock-free queue, and a dead one goes back the same way to be dropped.
//!
//! The host answers every sample from the session's start (H4,
//! docs/protocol.md): until the loop takes a new session, the thread holds
//! it and answers each sample with a COMMAND that keeps the bridge open,
//! counting gaps and latching fault reports as the loop would.

use std::os::fd::AsRawFd;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam::queue::ArrayQueue;
use serialport::TTYPort;

use super::clear_wait::{ClearWait, Cleared};
use super::stream_check::StreamCheck;
use super::{SerialConfig, SerialError};
use crate::BoardFaults;
use crate::fdio::{self, FrameWriter, Io};
use crate::protocol::{
    BoardHello, Command, FrameDecoder, HostHello, MAX_ENCODED, Message, PROTOCOL_VERSION, Sample,
    encode, fault_code,
};

/// How often the handshake repeats HOST_HELLO while no answer came (a
/// board busy rebooting, or garbage that swallowed the first).
const HELLO_REPEAT: Duration = Duration::from_millis(100);

/// How often the thread answers a session the loop has not taken yet.
const HOLD_POLL: Duration = Duration::from_micros(200);

/// A board in session: its port, the decoder that read its hello (it may
/// hold the start of the first sample), what it announced, and what its
/// frames have told so far.
pub(crate) struct Session {
    pub(crate) port: TTYPort,
    pub(crate) decoder: FrameDecoder,
    pub(crate) writer: FrameWriter,
    pub(crate) hello: BoardHello,
    /// The newest sample of this session.
    pub(crate) latest: Option<Sample>,
    /// What the frames told since the driver last drained it.
    pub(crate) tally: Tally,
    /// Whether the sample stream keeps the protocol's rules.
    pub(crate) stream: StreamCheck,
    /// The session the driver opened at start (not a reconnection).
    pub(crate) initial: bool,
}

/// What a session's frames told since the driver last drained it.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Tally {
    /// Samples numbered but never received (gaps in `seq`).
    pub(crate) lost_samples: u64,
    /// FAULT reports.
    pub(crate) fault_reports: u64,
    /// The last FAULT code (0: none).
    pub(crate) last_fault_code: u16,
    /// The classes reported: every FAULT, and the trip bits of samples.
    pub(crate) faults: BoardFaults,
}

impl Session {
    /// Reads what the port holds and decodes it. Each new sample becomes
    /// `latest` (a gap before it counted lost) and goes to `on_sample`;
    /// each FAULT report, and each trip bit of a sample, latches its class
    /// in the tally, except the trip bits of samples the board sent before
    /// it read the CLEAR_FAULT of `clear` (which ends when a sample shows
    /// it read it, H11), and a watchdog expiry while the host drives
    /// nothing (`host_drives`: whether its last COMMAND drove the bridge).
    /// A BOARD_HELLO starts the session anew ([`Self::restart`]). Returns
    /// how many new samples of the session came; `Err` on a hang-up.
    pub(crate) fn pump(
        &mut self,
        rx: &mut [u8],
        clear: &mut Option<ClearWait>,
        host_drives: bool,
        mut on_sample: impl FnMut(&Sample),
    ) -> Result<u32, ()> {
        let fd = self.port.as_raw_fd();
        let mut got = 0;
        loop {
            let n = match fdio::read(fd, rx) {
                Io::Ready(n) => n,
                Io::WouldBlock => return Ok(got),
                Io::HangUp => return Err(()),
            };
            for &byte in &rx[..n] {
                match self.decoder.push(byte) {
                    Some(Ok(Message::Sample(s))) => {
                        if let Some(prev) = self.latest {
                            let gap = s.seq.wrapping_sub(prev.seq);
                            if gap == 0 {
                                // The same sample again: not news.
                                continue;
                            }
                            let elapsed = s.timestamp_us.wrapping_sub(prev.timestamp_us);
                            let period_us = 1e6 / f64::from(self.hello.sample_rate_hz.max(1));
                            if self.stream.step(gap, elapsed, period_us).is_err() {
                                self.tally.faults |= BoardFaults::SAMPLING;
                            } else {
                                self.tally.lost_samples += u64::from(gap - 1);
                            }
                        }
                        match clear.map(|wait| wait.sample(&s)) {
                            Some(Cleared::InFlight) => {}
                            Some(Cleared::Done) | None => {
                                *clear = None;
                                self.tally.faults |= BoardFaults::from_status(s.status);
                            }
                        }
                        self.latest = Some(s);
                        on_sample(&s);
                        got += 1;
                    }
                    Some(Ok(Message::Fault(f))) => {
                        self.tally.fault_reports += 1;
                        self.tally.last_fault_code = f.code;
                        // A watchdog expiry while the host drove nothing
                        // (before the loop took the session, or with the
                        // output off) opened nothing: it is counted with
                        // the reports, not latched. A trip while driving
                        // latches, by this report or by its status bit.
                        if f.code != fault_code::WATCHDOG || host_drives {
                            self.tally.faults |= BoardFaults::from_fault_code(f.code);
                        }
                    }
                    Some(Ok(Message::BoardHello(h))) => {
                        self.restart(&h, host_drives);
                        got = 0;
                    }
                    // The host's own kinds, garbage: nothing to do.
                    Some(Ok(_)) | Some(Err(_)) | None => {}
                }
            }
        }
    }

    /// A BOARD_HELLO within the session: the board's answer to a repeated
    /// HOST_HELLO that the link held back (QEMU's pty delivers up to a
    /// second of them at once), which began its session anew (B1, H10).
    /// Its samples count from `seq` 0 again: what was known of the stream
    /// is dropped, and no sample before it is answered. A board that now
    /// announces otherwise, or that restarted while the host drove (the
    /// bridge opened under it, B1), latches a fault.
    fn restart(&mut self, hello: &BoardHello, host_drives: bool) {
        if *hello != self.hello {
            self.tally.faults |= BoardFaults::PROTOCOL;
        }
        if host_drives {
            self.tally.faults |= BoardFaults::SAMPLING;
        }
        self.latest = None;
        self.stream = StreamCheck::default();
    }

    /// Held by the thread: answers the newest sample, if a new one came,
    /// with a COMMAND that keeps the bridge open. `Err` on a hang-up.
    fn answer_idle(&mut self, rx: &mut [u8]) -> Result<(), ()> {
        // The thread that holds a session never drives it.
        if self.pump(rx, &mut None, false, |_| {})? == 0 {
            return Ok(());
        }
        let Some(s) = self.latest else {
            return Ok(());
        };
        let mut tx = [0u8; MAX_ENCODED];
        let command = Message::Command(Command {
            answers_seq: s.seq,
            duty: 0,
            enable: false,
        });
        if let Ok(n) = encode(&command, &mut tx)
            && self.writer.send(self.port.as_raw_fd(), &tx[..n]) == Io::HangUp
        {
            return Err(());
        }
        Ok(())
    }
}

/// Opens the port, says hello, and checks the board's answer.
pub(crate) fn open_session(config: &SerialConfig) -> Result<Session, SerialError> {
    let path = config.port.display().to_string();
    let port = serialport::new(&path, config.baud)
        .timeout(Duration::from_millis(10))
        .open_native()
        .map_err(|e| SerialError::Open {
            path: path.clone(),
            reason: e.to_string(),
        })?;
    let fd = port.as_raw_fd();
    fdio::set_nonblocking(fd).map_err(|e| SerialError::Open {
        path: path.clone(),
        reason: e.to_string(),
    })?;
    // Whatever the board sent before this session (to an earlier host that
    // died) is stale.
    fdio::flush_input(fd);
    let mut hello = [0u8; MAX_ENCODED + 3];
    let n = encode(
        &Message::HostHello(HostHello {
            protocol_version: PROTOCOL_VERSION,
            watchdog_ms: config.watchdog_ms,
        }),
        &mut hello[3..],
    )
    .map_err(|_| SerialError::Io {
        path: path.clone(),
        reason: "cannot encode HOST_HELLO".into(),
    })?;
    // Leading zeros end whatever the board was receiving.
    let hello = &hello[..3 + n];
    let hung_up = || SerialError::Io {
        path: path.clone(),
        reason: "the port hung up during the handshake".into(),
    };
    let mut decoder = FrameDecoder::new();
    let start = Instant::now();
    let mut last_sent: Option<Instant> = None;
    // One byte a read: what follows the hello (the first samples) stays in
    // the port for the loop, whole.
    let mut buf = [0u8; 1];
    loop {
        let now = Instant::now();
        if now.duration_since(start) >= config.handshake_timeout {
            return Err(SerialError::NoHello {
                path,
                waited_ms: config.handshake_timeout.as_millis() as u64,
            });
        }
        if last_sent.is_none_or(|t| now.duration_since(t) >= HELLO_REPEAT) {
            if fdio::write(fd, hello) == Io::HangUp {
                return Err(hung_up());
            }
            last_sent = Some(now);
        }
        match fdio::wait_readable(fd, Duration::from_millis(10)) {
            Io::HangUp => {
                return Err(hung_up());
            }
            Io::WouldBlock => continue,
            Io::Ready(_) => {}
        }
        let n = match fdio::read(fd, &mut buf) {
            Io::Ready(n) => n,
            Io::WouldBlock => continue,
            Io::HangUp => {
                return Err(hung_up());
            }
        };
        for &byte in &buf[..n] {
            match decoder.push(byte) {
                Some(Ok(Message::BoardHello(h))) => {
                    check_hello(config, &path, &h)?;
                    return Ok(Session {
                        port,
                        decoder,
                        writer: FrameWriter::default(),
                        hello: h,
                        latest: None,
                        tally: Tally::default(),
                        stream: StreamCheck::default(),
                        initial: false,
                    });
                }
                Some(Ok(Message::Fault(f))) if f.code == fault_code::VERSION => {
                    return Err(SerialError::VersionRefusedByBoard { path });
                }
                // Samples of an earlier session, garbage: not an answer.
                _ => {}
            }
        }
    }
}

/// Refuses a board this daemon cannot drive, saying why.
fn check_hello(config: &SerialConfig, path: &str, h: &BoardHello) -> Result<(), SerialError> {
    let path = path.to_owned();
    if h.protocol_version != PROTOCOL_VERSION {
        return Err(SerialError::Version {
            path,
            board: h.protocol_version,
        });
    }
    if usize::from(h.channels) != crate::CELL_COUNT {
        return Err(SerialError::Board {
            path,
            what: format!(
                "announces {} load-cell channels; the rig has {}",
                h.channels,
                crate::CELL_COUNT
            ),
        });
    }
    if u32::from(h.sample_rate_hz) != config.rate_hz {
        return Err(SerialError::Board {
            path,
            what: format!(
                "samples at {} Hz; loop.rate_hz is {} (the board's clock paces the loop: set them equal)",
                h.sample_rate_hz, config.rate_hz
            ),
        });
    }
    if h.watchdog_ms == 0 || h.watchdog_ms > config.watchdog_ms {
        return Err(SerialError::Board {
            path,
            what: format!(
                "applies a watchdog of {} ms; driver.watchdog_ms asks {} ms (expected 1 ms up to what was asked: a longer watchdog leaves the motor on longer than configured when the host dies)",
                h.watchdog_ms, config.watchdog_ms
            ),
        });
    }
    if h.pwm_max == 0 || h.pwm_max > i16::MAX as u16 {
        return Err(SerialError::Board {
            path,
            what: format!(
                "announces a full-scale PWM duty of {}; expected 1 to 32767",
                h.pwm_max
            ),
        });
    }
    Ok(())
}

/// What the loop and the reconnecting thread share, lock-free.
pub(crate) struct Handover {
    /// A new session, for the loop to take. The thread takes it out for a
    /// moment to answer its samples, and puts it back.
    pub(crate) ready: ArrayQueue<Session>,
    /// A session is on offer: in `ready`, or in the thread's hands for a
    /// moment. Set before the session goes in; cleared by whoever takes
    /// it for good (the loop, or the thread when it hung up).
    pub(crate) offered: AtomicBool,
    /// Dead sessions, for the thread to drop (closing a port frees memory).
    pub(crate) dead: ArrayQueue<Session>,
    /// The loop has no session and wants one.
    pub(crate) wanted: AtomicBool,
    /// The driver is going away.
    stop: AtomicBool,
}

/// The thread that reconnects after a disconnect.
pub(crate) struct Reconnector {
    pub(crate) handover: Arc<Handover>,
    thread: Option<JoinHandle<()>>,
}

impl Reconnector {
    /// Starts the thread with the session opened at start on offer: it
    /// answers that session's samples until the loop takes it, then idles
    /// until the loop asks for another.
    pub(crate) fn start(config: SerialConfig, mut initial: Session) -> Result<Self, SerialError> {
        initial.initial = true;
        let handover = Arc::new(Handover {
            ready: ArrayQueue::new(1),
            offered: AtomicBool::new(true),
            dead: ArrayQueue::new(4),
            wanted: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
        let _ = handover.ready.push(initial);
        let shared = Arc::clone(&handover);
        let path = config.port.display().to_string();
        let thread = std::thread::Builder::new()
            .name("daq-serial".into())
            .spawn(move || reconnect_loop(&config, &shared))
            .map_err(|e| SerialError::Io {
                path,
                reason: format!("cannot start the reconnecting thread: {e}"),
            })?;
        Ok(Self {
            handover,
            thread: Some(thread),
        })
    }

    /// From the loop: hands a dead session over and asks for a new one.
    /// Wakes the thread without allocating.
    pub(crate) fn lost(&self, session: Session) {
        // A full queue (never, at one loss per reconnect) drops it here.
        let _ = self.handover.dead.force_push(session);
        self.handover.wanted.store(true, Ordering::Release);
        if let Some(t) = &self.thread {
            t.thread().unpark();
        }
    }

    /// From the loop: a new session, if one is ready.
    pub(crate) fn take(&self) -> Option<Session> {
        let session = self.handover.ready.pop()?;
        self.handover.offered.store(false, Ordering::Release);
        Some(session)
    }

    /// From the loop: whether a session is on offer (`take` may miss it
    /// while the thread answers its samples; try again).
    pub(crate) fn offered(&self) -> bool {
        self.handover.offered.load(Ordering::Acquire)
    }
}

impl Drop for Reconnector {
    fn drop(&mut self) {
        self.handover.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

fn reconnect_loop(config: &SerialConfig, h: &Handover) {
    let mut last_error = String::new();
    let mut rx = [0u8; 1024];
    while !h.stop.load(Ordering::Acquire) {
        while let Some(dead) = h.dead.pop() {
            drop(dead);
        }
        if h.offered.load(Ordering::Acquire) {
            // A session the loop has not taken yet: answer its samples.
            // (`None`: the loop has just taken it.)
            if let Some(mut session) = h.ready.pop() {
                if session.answer_idle(&mut rx).is_ok() {
                    let _ = h.ready.push(session);
                } else {
                    tracing::warn!(
                        port = %config.port.display(),
                        "the board hung up before the loop took its session; reconnecting"
                    );
                    drop(session);
                    h.offered.store(false, Ordering::Release);
                    h.wanted.store(true, Ordering::Release);
                }
            }
            std::thread::sleep(HOLD_POLL);
            continue;
        }
        if h.wanted.load(Ordering::Acquire) {
            match open_session(config) {
                Ok(session) => {
                    let board_id = session.hello.board_id;
                    h.wanted.store(false, Ordering::Release);
                    // On offer before it is in the queue: the loop clears
                    // the flag only after taking it.
                    h.offered.store(true, Ordering::Release);
                    let _ = h.ready.push(session);
                    tracing::info!(
                        port = %config.port.display(),
                        board_id = format_args!("{board_id:#010x}"),
                        "board reconnected; any fault stays latched until cleared"
                    );
                    last_error.clear();
                    continue;
                }
                Err(e) => {
                    let text = e.to_string();
                    if text != last_error {
                        tracing::warn!("reconnecting: {text}; retrying");
                        last_error = text;
                    }
                }
            }
            std::thread::park_timeout(config.reconnect_interval);
        } else {
            std::thread::park_timeout(Duration::from_millis(200));
        }
    }
}
