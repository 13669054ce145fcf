//! Opening the port and the HELLO handshake, and the thread that does both
//! again after a disconnect. All of it allocates and blocks, so none of it
//! runs on the real-time thread: a new session reaches the loop through a
//! lock-free queue, and a dead one goes back the same way to be dropped.

use std::os::fd::AsRawFd;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam::queue::ArrayQueue;
use serialport::TTYPort;

use super::{SerialConfig, SerialError};
use crate::fdio::{self, FrameWriter, Io};
use crate::protocol::{
    BoardHello, FrameDecoder, HostHello, MAX_ENCODED, Message, PROTOCOL_VERSION, encode, fault_code,
};

/// How often the handshake repeats HOST_HELLO while no answer came (a
/// board busy rebooting, or garbage that swallowed the first).
const HELLO_REPEAT: Duration = Duration::from_millis(100);

/// A board in session: its port, the decoder that read its hello (it may
/// hold the start of the first sample), and what it announced.
pub(crate) struct Session {
    pub(crate) port: TTYPort,
    pub(crate) decoder: FrameDecoder,
    pub(crate) writer: FrameWriter,
    pub(crate) hello: BoardHello,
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
    /// New sessions, for the loop to take.
    pub(crate) ready: ArrayQueue<Session>,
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
    /// Starts the thread; it idles until the loop asks for a session.
    pub(crate) fn start(config: SerialConfig) -> Result<Self, SerialError> {
        let handover = Arc::new(Handover {
            ready: ArrayQueue::new(1),
            dead: ArrayQueue::new(4),
            wanted: AtomicBool::new(false),
            stop: AtomicBool::new(false),
        });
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
        self.handover.ready.pop()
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
    while !h.stop.load(Ordering::Acquire) {
        while let Some(dead) = h.dead.pop() {
            drop(dead);
        }
        if h.wanted.load(Ordering::Acquire) && h.ready.is_empty() {
            match open_session(config) {
                Ok(session) => {
                    tracing::info!(
                        port = %config.port.display(),
                        board_id = format_args!("{:#010x}", session.hello.board_id),
                        "board reconnected; any fault stays latched until cleared"
                    );
                    h.wanted.store(false, Ordering::Release);
                    let _ = h.ready.push(session);
                    last_error.clear();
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
