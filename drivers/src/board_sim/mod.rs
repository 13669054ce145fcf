//! The DAQ board, emulated: the firmware's behaviour of `docs/protocol.md`
//! served on a pseudo-terminal, with the simulated rig as its plant. That
//! behaviour is the board logic a firmware runs ([`crate::board`]), with
//! the mock rig as its hardware and the pty as its wire; what is the
//! emulator's own is its clock, the wire's faults, the injected faults and
//! the operator's hand on the body (below).
//!
//! It runs its own sample clock (1 kHz by default) on its own thread,
//! answers HOST_HELLO, streams samples, applies each COMMAND's duty to the
//! plant, and keeps the board-side watchdog while the bridge drives: only
//! a COMMAND answering one of the board's last
//! [`WATCHDOG_FRESH_SAMPLES`](crate::protocol::WATCHDOG_FRESH_SAMPLES)
//! samples feeds it (an older one may open the bridge, never drive it).
//! When none came for the watchdog time while it drives, it opens the
//! bridge, reports FAULT 2 and latches the trip until CLEAR_FAULT and a
//! command with enable. Faults on the wire (bit flips, garbage, dropped
//! frames), a stall, a hang-up and the board's own fault reports
//! ([`BoardSim::inject`]) can be injected. `daq-board-sim` is its command
//! line.
//!
//! Each session (each HOST_HELLO of its version) stands the simulated body
//! back up at rest, as an operator does by hand before a new run, and
//! holds it there until the bridge first drives: a daemon that reconnects
//! after a hang-up finds it upright, so that clear-fault and arm work.
//!
//! When the host machine stalls (a VM's hypervisor), the emulator stalls
//! with it: its clock skips the periods it slept through instead of
//! bursting them, as a board frozen together with its host would.
//!
//! [`Firmware`] is the same firmware without its clock and its pty: bytes
//! in, periods stepped by the caller, bytes out, for tests that check the
//! rules of `docs/protocol.md` frame by frame.

mod counters;
mod events;
mod firmware;
mod plant;
mod port;
mod pty;
mod uplink;
mod wire;

pub use counters::SimCounters;
pub use events::SimEvent;
pub use pty::check_link;
pub use wire::WireFaults;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;

use crate::mock::{MockConfig, MockRig};
use crate::protocol::{PROTOCOL_VERSION, fault_code, status};
use counters::Shared;
use firmware::Board;
use plant::TimeBase;
use port::{MemoryPort, PtyPort};

/// The emulated board.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardSimConfig {
    /// Sample clock, Hz.
    pub rate_hz: u16,
    /// Serial number announced.
    pub board_id: u32,
    /// Full-scale PWM duty.
    pub pwm_max: u16,
    /// Protocol version announced (another than [`PROTOCOL_VERSION`]
    /// emulates an incompatible board).
    pub protocol_version: u16,
    /// The longest watchdog a host may ask for, ms (longer requests are
    /// clamped to it; shorter than 1 ms, 0 included, to 1 ms). BOARD_HELLO
    /// announces the value applied.
    pub watchdog_max_ms: u16,
    /// The plant.
    pub mock: MockConfig,
    /// Faults on the wire.
    pub wire: WireFaults,
    /// A stable link to the pty, replaced atomically (as a by-id link).
    pub link: Option<PathBuf>,
    /// Run the board's clock at this SCHED_FIFO priority if the system
    /// allows (a board's clock is hardware: it should not jitter with the
    /// PC's load); `None` or a refusal leaves it a normal thread.
    pub fifo_priority: Option<u8>,
    /// The bridge's current limit, A: above it the board opens the bridge,
    /// latches OVERCURRENT and reports FAULT 1 (`None`: no limit).
    pub current_limit_a: Option<f64>,
    /// The board's crystal error, ppm: positive makes its periods and its
    /// microseconds longer than it believes (its timestamps count them).
    pub clock_ppm: f64,
}

impl Default for BoardSimConfig {
    fn default() -> Self {
        Self {
            rate_hz: 1000,
            board_id: 0x5EED_0001,
            pwm_max: 4095,
            protocol_version: PROTOCOL_VERSION,
            watchdog_max_ms: 100,
            mock: MockConfig::default(),
            wire: WireFaults::default(),
            link: None,
            fifo_priority: Some(70),
            current_limit_a: None,
            clock_ppm: 0.0,
        }
    }
}

/// A fault the emulated board reports of itself, on demand
/// ([`BoardSim::inject`]), at its next sample period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InjectedFault {
    /// The FAULT report to send: code (any value, unknown ones too) and
    /// detail; `None`: none (as if the wire had lost it).
    pub report: Option<(u16, u32)>,
    /// Status bits to show. The trip bits (OVERCURRENT, WATCHDOG_TRIPPED)
    /// do what the firmware does: the bridge opens and the bit shows in
    /// every sample until CLEAR_FAULT. Any other bit shows in the next
    /// sample only.
    pub status: u16,
}

impl InjectedFault {
    /// What the firmware does for `code`: the report, and for an
    /// overcurrent or a watchdog trip the bridge opened and the status bit
    /// latched (other codes have no status bit).
    pub fn firmware(code: u16) -> Self {
        let status = match code {
            fault_code::OVERCURRENT => status::OVERCURRENT,
            fault_code::WATCHDOG => status::WATCHDOG_TRIPPED,
            _ => 0,
        };
        Self {
            report: Some((code, 0)),
            status,
        }
    }

    /// The FAULT report alone: no status bit, the bridge as it was.
    pub fn report_only(code: u16) -> Self {
        Self {
            report: Some((code, 0)),
            status: 0,
        }
    }

    /// Status bits alone, without a report (one the wire lost).
    pub fn status_only(bits: u16) -> Self {
        Self {
            report: None,
            status: bits,
        }
    }
}

/// Why the emulator could not start.
#[derive(Debug, thiserror::Error)]
pub enum BoardSimError {
    /// A value outside its range.
    #[error("{0}")]
    Invalid(String),
    /// No pty.
    #[error("{0}")]
    Pty(String),
    /// The link could not be made.
    #[error("{}: cannot make the link to the pty: {reason}", link.display())]
    Link {
        /// The link's path.
        link: PathBuf,
        /// The system's reason.
        reason: String,
    },
}

/// A running emulator. Dropping it hangs up.
pub struct BoardSim {
    shared: Arc<Shared>,
    realtime: bool,
    thread: Option<JoinHandle<()>>,
    pty_path: PathBuf,
    link: Option<PathBuf>,
}

impl BoardSim {
    /// Opens the pty and starts the board's clock. `on_event` hears what
    /// the board does (on the emulator's thread).
    pub fn start(
        config: BoardSimConfig,
        on_event: impl FnMut(SimEvent) + Send + 'static,
    ) -> Result<Self, BoardSimError> {
        let rig = validate(&config)?;
        let pty = pty::Pty::open(config.link.as_deref())?;
        let pty_path = pty.path().to_path_buf();
        let shared = Arc::new(Shared::default());
        let board = Board::new(
            config.clone(),
            rig,
            PtyPort::new(pty),
            TimeBase::Real(std::time::Instant::now()),
            Arc::clone(&shared),
            on_event,
        )
        .map_err(BoardSimError::Invalid)?;
        let (granted_tx, granted) = std::sync::mpsc::sync_channel(1);
        let priority = config.fifo_priority;
        let thread = std::thread::Builder::new()
            .name("daq-board-sim".into())
            .spawn(move || {
                let _ = granted_tx.send(priority.is_some_and(set_fifo));
                board.run()
            })
            .map_err(|e| BoardSimError::Pty(format!("cannot start the board's thread: {e}")))?;
        Ok(Self {
            realtime: granted.recv().unwrap_or(false),
            shared,
            thread: Some(thread),
            pty_path,
            link: config.link,
        })
    }

    /// The path a daemon opens: the link if there is one, else the pty.
    pub fn path(&self) -> &Path {
        self.link.as_deref().unwrap_or(&self.pty_path)
    }

    /// The pty's slave path.
    pub fn pty_path(&self) -> &Path {
        &self.pty_path
    }

    /// Whether the board's clock runs at SCHED_FIFO.
    pub fn realtime(&self) -> bool {
        self.realtime
    }

    /// Sends no sample for `samples` sample periods (a hung link); the
    /// board's counter runs on, so the host sees the gap, and it goes on
    /// reading commands (and its watchdog on counting: none can answer a
    /// sample it sent since). FAULT reports still go out.
    pub fn stall(&self, samples: u64) {
        self.shared.stall_samples.store(samples, Ordering::Relaxed);
    }

    /// Numbers the next sample `seq` and counts on from there, without a
    /// hello: a board that reset (`seq` 0) or whose counter jumped, which
    /// breaks docs/protocol.md B4 (the host latches a fault, H9).
    pub fn renumber(&self, seq: u32) {
        self.shared
            .renumber
            .store(u64::from(seq), Ordering::Relaxed);
    }

    /// Makes the board report a fault of its own at its next sample
    /// period (as its firmware would, or only part of it: see
    /// [`InjectedFault`]). It goes on reading commands and sampling.
    pub fn inject(&self, fault: InjectedFault) {
        self.shared
            .injected
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(fault);
    }

    /// What the board has done so far.
    pub fn counters(&self) -> SimCounters {
        self.shared.snapshot()
    }

    /// Hangs up: the pty closes (the host reads a hang-up) and the link
    /// goes, as when the board's cable is pulled. Returns the last counts.
    pub fn hang_up(mut self) -> SimCounters {
        self.stop();
        self.counters()
    }

    fn stop(&mut self) {
        self.shared.hang_up.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for BoardSim {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Checks the configuration's ranges (the message names the field) and
/// builds the plant.
fn validate(config: &BoardSimConfig) -> Result<MockRig, BoardSimError> {
    if !(10..=10_000).contains(&config.rate_hz) {
        return Err(BoardSimError::Invalid(format!(
            "rate_hz: expected 10 to 10000 Hz, got {}",
            config.rate_hz
        )));
    }
    if config.pwm_max == 0 || config.pwm_max > i16::MAX as u16 {
        return Err(BoardSimError::Invalid(format!(
            "pwm_max: expected 1 to 32767, got {}",
            config.pwm_max
        )));
    }
    if config.watchdog_max_ms == 0 {
        return Err(BoardSimError::Invalid(
            "watchdog_max_ms: expected 1 to 65535 ms, got 0".into(),
        ));
    }
    config.wire.validate().map_err(BoardSimError::Invalid)?;
    if !(config.clock_ppm.is_finite() && config.clock_ppm.abs() <= 100_000.0) {
        return Err(BoardSimError::Invalid(format!(
            "clock_ppm: expected -100000 to 100000 ppm, got {}",
            config.clock_ppm
        )));
    }
    MockRig::new(&config.mock).map_err(|e| BoardSimError::Invalid(e.to_string()))
}

/// The emulated board's firmware without a clock or a pty: what a host
/// sends goes in as bytes, the caller steps the sample periods, and what
/// the board sends comes out as bytes. The rules are [`BoardSim`]'s,
/// exactly (it runs the same code); a sample's timestamp is the periods
/// stepped at the nominal rate, and `link` and `fifo_priority` are unused.
pub struct Firmware {
    board: Board<MemoryPort, Box<dyn FnMut(SimEvent) + Send>>,
    shared: Arc<Shared>,
}

impl Firmware {
    /// The board at power-up, before any period. `on_event` hears what it
    /// does.
    pub fn new(
        config: BoardSimConfig,
        on_event: impl FnMut(SimEvent) + Send + 'static,
    ) -> Result<Self, BoardSimError> {
        let rig = validate(&config)?;
        let shared = Arc::new(Shared::default());
        let board = Board::new(
            config,
            rig,
            MemoryPort::default(),
            TimeBase::Stepped,
            Arc::clone(&shared),
            Box::new(on_event) as Box<dyn FnMut(SimEvent) + Send>,
        )
        .map_err(BoardSimError::Invalid)?;
        Ok(Self { board, shared })
    }

    /// Bytes from the host, acted on at once (as the board's UART
    /// interrupt would): a HOST_HELLO is answered, a COMMAND applied.
    pub fn receive(&mut self, bytes: &[u8]) {
        self.board.uplink.port.from_host.extend(bytes);
        self.board.receive();
    }

    /// One sample period ends: injected faults, the watchdog, the plant,
    /// and (in a session) the sample.
    pub fn period(&mut self) {
        self.board.step();
    }

    /// Everything the board has sent since the last call, delimiters
    /// included.
    pub fn take_sent(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.board.uplink.port.to_host)
    }

    /// Makes the board report a fault of its own at the next period (as
    /// [`BoardSim::inject`]).
    pub fn inject(&self, fault: InjectedFault) {
        self.shared
            .injected
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(fault);
    }

    /// Sends no sample for the next `samples` periods (as
    /// [`BoardSim::stall`]).
    pub fn stall(&self, samples: u64) {
        self.shared.stall_samples.store(samples, Ordering::Relaxed);
    }

    /// What the board has done so far.
    pub fn counters(&self) -> SimCounters {
        self.shared.snapshot()
    }
}

/// Puts the calling thread at SCHED_FIFO `priority`; false if refused.
fn set_fifo(priority: u8) -> bool {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: sched_setscheduler on the calling thread with a valid param.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}
