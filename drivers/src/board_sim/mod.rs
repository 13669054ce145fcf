//! The DAQ board, emulated: the firmware's behaviour of `docs/protocol.md`
//! served on a pseudo-terminal, with the simulated rig as its plant.
//!
//! It runs its own sample clock (1 kHz by default) on its own thread,
//! answers HOST_HELLO, streams samples, applies each COMMAND's duty to the
//! plant, and keeps the board-side watchdog: when no valid command came for
//! the watchdog time while the output drives, it opens the bridge, latches
//! the trip and reports it, until CLEAR_FAULT and a command with enable.
//! Faults on the wire (bit flips, garbage, dropped frames), a stall and a
//! hang-up can be injected. `daq-board-sim` is its command line.
//!
//! When the host machine stalls (a VM's hypervisor), the emulator stalls
//! with it: its clock skips the periods it slept through instead of
//! bursting them, as a board frozen together with its host would.

mod pty;
mod wire;

pub use wire::WireFaults;

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::fdio::{self, FrameWriter, Io};
use crate::mock::{MockConfig, MockRig};
use crate::protocol::{
    BoardHello, FaultReport, FrameDecoder, MAX_ENCODED, Message, PROTOCOL_VERSION, Sample, encode,
    status,
};
use crate::{CELL_COUNT, Encoder, LoadCells, VoltageOutput};

/// FAULT codes (`docs/protocol.md`).
mod fault_code {
    pub const OVERCURRENT: u16 = 1;
    pub const WATCHDOG: u16 = 2;
    pub const ADC: u16 = 3;
    pub const ENCODER: u16 = 4;
    pub const VERSION: u16 = 5;
}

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
    /// clamped to it).
    pub watchdog_max_ms: u16,
    /// Hold the plant at rest until the first HOST_HELLO (someone holds
    /// the pendulum upright until the daemon is up).
    pub hold_until_hello: bool,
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
    /// The board's crystal error, ppm: positive makes its periods longer
    /// than it believes (its timestamps count nominal periods).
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
            hold_until_hello: true,
            mock: MockConfig::default(),
            wire: WireFaults::default(),
            link: None,
            fifo_priority: Some(70),
            current_limit_a: None,
            clock_ppm: 0.0,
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

/// Something the board did, for its log.
#[derive(Debug, Clone, PartialEq)]
pub enum SimEvent {
    /// A host said hello.
    Session {
        /// The host's protocol version.
        host_version: u16,
        /// The watchdog applied, ms.
        watchdog_ms: u16,
    },
    /// A host of another protocol version was refused.
    VersionRefused {
        /// The host's protocol version.
        host_version: u16,
    },
    /// The bridge drives.
    OutputEnabled,
    /// The bridge opened on command.
    OutputDisabled,
    /// The watchdog opened the bridge.
    WatchdogTripped {
        /// Time since the last valid command, ms.
        since_ms: u32,
    },
    /// The current limit opened the bridge.
    Overcurrent {
        /// The armature current, A.
        amps: f64,
    },
    /// A CLEAR_FAULT cleared a latched trip.
    FaultCleared,
    /// A stall began.
    StallBegins {
        /// Its length, in samples.
        samples: u64,
    },
    /// The stall is over.
    StallEnds,
}

impl fmt::Display for SimEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimEvent::Session {
                host_version,
                watchdog_ms,
            } => write!(
                f,
                "session: host speaks protocol {host_version}, watchdog {watchdog_ms} ms"
            ),
            SimEvent::VersionRefused { host_version } => write!(
                f,
                "refused a host of protocol {host_version} (FAULT 5), staying silent"
            ),
            SimEvent::OutputEnabled => write!(f, "output enabled"),
            SimEvent::OutputDisabled => write!(f, "output disabled by command"),
            SimEvent::WatchdogTripped { since_ms } => write!(
                f,
                "watchdog tripped: no command for {since_ms} ms, output off (latched)"
            ),
            SimEvent::Overcurrent { amps } => write!(
                f,
                "overcurrent: {amps:.2} A over the limit, output off (latched)"
            ),
            SimEvent::FaultCleared => write!(f, "fault cleared by the host"),
            SimEvent::StallBegins { samples } => {
                write!(f, "stall: sending nothing for {samples} samples")
            }
            SimEvent::StallEnds => write!(f, "stall over"),
        }
    }
}

/// What the emulator has done, as a snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimCounters {
    /// Host sessions begun (HOST_HELLOs answered).
    pub sessions: u64,
    /// Sample frames written whole to the wire.
    pub samples_sent: u64,
    /// Samples of the current session a host cannot have received, after
    /// the first intact one: dropped, cut by a full port, withheld by a
    /// stall, or corrupted by a flip (a flipped delimiter also costs the
    /// frame after it). A host that numbers gaps counts exactly these.
    pub samples_lost: u64,
    /// Valid commands received.
    pub commands: u64,
    /// Runs of bytes from the host that were no valid frame.
    pub rejected_frames: u64,
    /// Bytes the wire flipped, board to host.
    pub bytes_flipped_up: u64,
    /// Bytes the wire flipped, host to board.
    pub bytes_flipped_down: u64,
    /// Garbage bursts sent.
    pub garbage_bursts: u64,
    /// Watchdog trips.
    pub watchdog_trips: u64,
    /// Overcurrent trips.
    pub overcurrent_trips: u64,
    /// The largest armature current so far, A.
    pub peak_current_a: f64,
    /// The bridge drives now.
    pub output_enabled: bool,
    /// A trip (watchdog or overcurrent) is latched now.
    pub latched: bool,
    /// The plant's simulated time, s.
    pub time_s: f64,
    /// The plant's true angle, rad.
    pub q_rad: f64,
    /// Samples answered by a command naming them.
    pub answered: u64,
    /// From writing a sample to reading the command that answers it, us:
    /// median (5 us bins).
    pub answer_p50_us: f64,
    /// The same, 99th percentile.
    pub answer_p99_us: f64,
    /// The same, largest.
    pub answer_max_us: f64,
}

struct Shared {
    hang_up: AtomicBool,
    stall_samples: AtomicU64,
    sessions: AtomicU64,
    samples_sent: AtomicU64,
    samples_lost: AtomicU64,
    commands: AtomicU64,
    rejected_frames: AtomicU64,
    bytes_flipped_up: AtomicU64,
    bytes_flipped_down: AtomicU64,
    garbage_bursts: AtomicU64,
    watchdog_trips: AtomicU64,
    overcurrent_trips: AtomicU64,
    peak_current_a: AtomicU64,
    output_enabled: AtomicBool,
    latched: AtomicBool,
    time_s: AtomicU64,
    q_rad: AtomicU64,
    /// Answer times in [`ANSWER_BIN_US`] bins, the last one the overflow.
    answer_bins: [AtomicU64; ANSWER_BINS + 1],
    answer_max_ns: AtomicU64,
}

/// Width of an answer-time bin, us.
const ANSWER_BIN_US: u64 = 5;
/// Bins up to 2 ms.
const ANSWER_BINS: usize = 400;

impl Shared {
    fn record_answer(&self, took: Duration) {
        let ns = took.as_nanos().min(u128::from(u64::MAX)) as u64;
        let bin = ((ns / 1000 / ANSWER_BIN_US) as usize).min(ANSWER_BINS);
        self.answer_bins[bin].fetch_add(1, Ordering::Relaxed);
        self.answer_max_ns.fetch_max(ns, Ordering::Relaxed);
    }

    /// (answered, p50 us, p99 us, max us).
    fn answers(&self) -> (u64, f64, f64, f64) {
        let bins: Vec<u64> = self
            .answer_bins
            .iter()
            .map(|b| b.load(Ordering::Relaxed))
            .collect();
        let total: u64 = bins.iter().sum();
        let max = self.answer_max_ns.load(Ordering::Relaxed) as f64 * 1e-3;
        let quantile = |q: f64| {
            let want = (q * total as f64).ceil().max(1.0) as u64;
            let mut seen = 0;
            for (i, n) in bins.iter().enumerate() {
                seen += n;
                if seen >= want {
                    // The bin's upper edge, but never above the maximum.
                    return (((i as u64 + 1) * ANSWER_BIN_US) as f64).min(max);
                }
            }
            max
        };
        if total == 0 {
            return (0, 0.0, 0.0, 0.0);
        }
        (total, quantile(0.5), quantile(0.99), max)
    }
}

impl Default for Shared {
    fn default() -> Self {
        Self {
            hang_up: AtomicBool::new(false),
            stall_samples: AtomicU64::new(0),
            sessions: AtomicU64::new(0),
            samples_sent: AtomicU64::new(0),
            samples_lost: AtomicU64::new(0),
            commands: AtomicU64::new(0),
            rejected_frames: AtomicU64::new(0),
            bytes_flipped_up: AtomicU64::new(0),
            bytes_flipped_down: AtomicU64::new(0),
            garbage_bursts: AtomicU64::new(0),
            watchdog_trips: AtomicU64::new(0),
            overcurrent_trips: AtomicU64::new(0),
            peak_current_a: AtomicU64::new(0),
            output_enabled: AtomicBool::new(false),
            latched: AtomicBool::new(false),
            time_s: AtomicU64::new(0),
            q_rad: AtomicU64::new(0),
            answer_bins: std::array::from_fn(|_| AtomicU64::new(0)),
            answer_max_ns: AtomicU64::new(0),
        }
    }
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
        config.wire.validate().map_err(BoardSimError::Invalid)?;
        if !(config.clock_ppm.is_finite() && config.clock_ppm.abs() <= 100_000.0) {
            return Err(BoardSimError::Invalid(format!(
                "clock_ppm: expected -100000 to 100000 ppm, got {}",
                config.clock_ppm
            )));
        }
        let rig = MockRig::new(&config.mock).map_err(|e| BoardSimError::Invalid(e.to_string()))?;
        let pty = pty::Pty::open(config.link.as_deref())?;
        let pty_path = pty.path().to_path_buf();
        let shared = Arc::new(Shared::default());
        let board = Board::new(config.clone(), rig, pty, Arc::clone(&shared), on_event);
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

    /// Sends nothing for `samples` sample periods (a hung link); the
    /// board's counter runs on, so the host sees the gap.
    pub fn stall(&self, samples: u64) {
        self.shared.stall_samples.store(samples, Ordering::Relaxed);
    }

    /// What the board has done so far.
    pub fn counters(&self) -> SimCounters {
        let s = &self.shared;
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let (answered, answer_p50_us, answer_p99_us, answer_max_us) = s.answers();
        SimCounters {
            sessions: get(&s.sessions),
            samples_sent: get(&s.samples_sent),
            samples_lost: get(&s.samples_lost),
            commands: get(&s.commands),
            rejected_frames: get(&s.rejected_frames),
            bytes_flipped_up: get(&s.bytes_flipped_up),
            bytes_flipped_down: get(&s.bytes_flipped_down),
            garbage_bursts: get(&s.garbage_bursts),
            watchdog_trips: get(&s.watchdog_trips),
            overcurrent_trips: get(&s.overcurrent_trips),
            peak_current_a: f64::from_bits(get(&s.peak_current_a)),
            output_enabled: s.output_enabled.load(Ordering::Relaxed),
            latched: s.latched.load(Ordering::Relaxed),
            time_s: f64::from_bits(get(&s.time_s)),
            q_rad: f64::from_bits(get(&s.q_rad)),
            answered,
            answer_p50_us,
            answer_p99_us,
            answer_max_us,
        }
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

/// Puts the calling thread at SCHED_FIFO `priority`; false if refused.
fn set_fifo(priority: u8) -> bool {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: sched_setscheduler on the calling thread with a valid param.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
}

/// The firmware's state, on the emulator's thread.
struct Board<F> {
    config: BoardSimConfig,
    rig: MockRig,
    pty: pty::Pty,
    shared: Arc<Shared>,
    on_event: F,
    wire: wire::Wire,
    decoder: FrameDecoder,
    writer: FrameWriter,
    period: Duration,
    /// Samples taken (the board's counter since start).
    tick: u64,
    session: bool,
    plant_running: bool,
    seq: u32,
    /// Losses count from the first intact sample of a session.
    delivered_one: bool,
    /// The last frame's delimiter was flipped: the next frame merges with it.
    merge_next: bool,
    unsent_since_last: bool,
    watchdog_ticks: u64,
    last_command_tick: u64,
    enabled: bool,
    duty: i16,
    /// The watchdog's latch.
    latched: bool,
    /// The current limit's latch.
    overcurrent: bool,
    peak_current: f64,
    stall_left: u64,
    sensor_failed: bool,
    /// The last intact sample, and when it was written, until answered.
    awaiting: Option<(u32, Instant)>,
}

impl<F: FnMut(SimEvent)> Board<F> {
    fn new(
        config: BoardSimConfig,
        rig: MockRig,
        pty: pty::Pty,
        shared: Arc<Shared>,
        on_event: F,
    ) -> Self {
        let nominal_ns = 1_000_000_000 / u64::from(config.rate_hz);
        let period =
            Duration::from_nanos((nominal_ns as f64 * (1.0 + config.clock_ppm * 1e-6)) as u64);
        Self {
            wire: wire::Wire::new(config.wire),
            plant_running: !config.hold_until_hello,
            config,
            rig,
            pty,
            shared,
            on_event,
            decoder: FrameDecoder::new(),
            writer: FrameWriter::default(),
            period,
            tick: 0,
            session: false,
            seq: 0,
            delivered_one: false,
            merge_next: false,
            unsent_since_last: false,
            watchdog_ticks: 5,
            last_command_tick: 0,
            enabled: false,
            duty: 0,
            latched: false,
            overcurrent: false,
            peak_current: 0.0,
            stall_left: 0,
            sensor_failed: false,
            awaiting: None,
        }
    }

    fn run(mut self) {
        let mut next = Instant::now() + self.period;
        while !self.shared.hang_up.load(Ordering::Relaxed) {
            // Commands are read as they come (as a UART interrupt would),
            // so that each answer's time is known to the microsecond.
            loop {
                let now = Instant::now();
                if now >= next {
                    break;
                }
                if fdio::wait_readable(self.pty.fd(), next - now) == Io::Ready(1) {
                    self.receive();
                }
            }
            // Skip, do not burst, the periods a stall of this machine ate.
            let now = Instant::now();
            next += self.period;
            if now > next {
                next = now + self.period;
            }
            self.step();
        }
        // Hanging up: the bridge opens with the board's link gone.
        let _ = self.rig.disable();
        self.shared.output_enabled.store(false, Ordering::Relaxed);
    }

    /// One sample period: commands in, watchdog, plant, sample out.
    fn step(&mut self) {
        self.receive();
        if self.enabled && self.tick - self.last_command_tick > self.watchdog_ticks {
            self.enabled = false;
            self.latched = true;
            self.shared.watchdog_trips.fetch_add(1, Ordering::Relaxed);
            let since_ms = ((self.tick - self.last_command_tick) * 1000
                / u64::from(self.config.rate_hz)) as u32;
            self.send(&Message::Fault(FaultReport {
                code: fault_code::WATCHDOG,
                detail: since_ms,
            }));
            (self.on_event)(SimEvent::WatchdogTripped { since_ms });
        }
        if self.plant_running {
            if self.enabled {
                let volts = f64::from(self.duty) / f64::from(self.config.pwm_max)
                    * self.config.mock.supply_v;
                let _ = self.rig.set_voltage(volts);
            } else {
                let _ = self.rig.disable();
            }
            self.rig.advance_ns(self.period.as_nanos() as u64);
            self.check_current();
        }
        self.tick += 1;
        if self.session {
            self.sample();
        }
        let s = &self.shared;
        s.output_enabled.store(self.enabled, Ordering::Relaxed);
        s.latched
            .store(self.latched || self.overcurrent, Ordering::Relaxed);
        s.time_s.store(self.rig.time().to_bits(), Ordering::Relaxed);
        s.q_rad
            .store(self.rig.plant().state().q.to_bits(), Ordering::Relaxed);
    }

    /// The bridge's current limit, checked once a period.
    fn check_current(&mut self) {
        let amps = self.rig.truth().forces.current.abs();
        if amps > self.peak_current {
            self.peak_current = amps;
            self.shared
                .peak_current_a
                .store(amps.to_bits(), Ordering::Relaxed);
        }
        if let Some(limit) = self.config.current_limit_a
            && self.enabled
            && amps > limit
        {
            self.enabled = false;
            self.overcurrent = true;
            self.shared
                .overcurrent_trips
                .fetch_add(1, Ordering::Relaxed);
            self.send(&Message::Fault(FaultReport {
                code: fault_code::OVERCURRENT,
                detail: (amps * 1000.0) as u32,
            }));
            (self.on_event)(SimEvent::Overcurrent { amps });
        }
    }

    fn receive(&mut self) {
        let mut buf = [0u8; 512];
        loop {
            let n = match fdio::read(self.pty.fd(), &mut buf) {
                Io::Ready(n) => n,
                Io::WouldBlock | Io::HangUp => return,
            };
            let (flipped, _) = self.wire.flip(&mut buf[..n]);
            self.shared
                .bytes_flipped_down
                .fetch_add(flipped as u64, Ordering::Relaxed);
            for &byte in &buf[..n] {
                match self.decoder.push(byte) {
                    Some(Ok(message)) => self.handle(message),
                    Some(Err(_)) => {
                        self.shared.rejected_frames.fetch_add(1, Ordering::Relaxed);
                    }
                    None => {}
                }
            }
        }
    }

    fn handle(&mut self, message: Message) {
        match message {
            Message::HostHello(h) => {
                let watchdog_ms = h.watchdog_ms.clamp(1, self.config.watchdog_max_ms.max(1));
                self.send(&Message::BoardHello(BoardHello {
                    protocol_version: self.config.protocol_version,
                    board_id: self.config.board_id,
                    sample_rate_hz: self.config.rate_hz,
                    channels: CELL_COUNT as u8,
                    pwm_max: self.config.pwm_max,
                    watchdog_ms,
                }));
                if h.protocol_version != self.config.protocol_version {
                    self.send(&Message::Fault(FaultReport {
                        code: fault_code::VERSION,
                        detail: u32::from(h.protocol_version),
                    }));
                    self.session = false;
                    (self.on_event)(SimEvent::VersionRefused {
                        host_version: h.protocol_version,
                    });
                    return;
                }
                // A new host: the output stays as it is (off, or latched),
                // and the counter starts afresh.
                self.session = true;
                self.plant_running = true;
                self.seq = 0;
                self.delivered_one = false;
                self.shared.samples_lost.store(0, Ordering::Relaxed);
                self.watchdog_ticks =
                    (u64::from(watchdog_ms) * u64::from(self.config.rate_hz)).div_ceil(1000);
                self.last_command_tick = self.tick;
                self.shared.sessions.fetch_add(1, Ordering::Relaxed);
                (self.on_event)(SimEvent::Session {
                    host_version: h.protocol_version,
                    watchdog_ms,
                });
            }
            Message::Command(c) => {
                self.shared.commands.fetch_add(1, Ordering::Relaxed);
                if let Some((seq, sent)) = self.awaiting
                    && seq == c.answers_seq
                {
                    self.awaiting = None;
                    self.shared.record_answer(sent.elapsed());
                }
                self.last_command_tick = self.tick;
                let duty = c
                    .duty
                    .clamp(-(self.config.pwm_max as i16), self.config.pwm_max as i16);
                if c.enable && !self.latched && !self.overcurrent {
                    if !self.enabled {
                        (self.on_event)(SimEvent::OutputEnabled);
                    }
                    self.enabled = true;
                    self.duty = duty;
                } else if !c.enable {
                    if self.enabled {
                        (self.on_event)(SimEvent::OutputDisabled);
                    }
                    self.enabled = false;
                    self.duty = 0;
                }
            }
            Message::ClearFault => {
                if self.latched || self.overcurrent {
                    self.latched = false;
                    self.overcurrent = false;
                    (self.on_event)(SimEvent::FaultCleared);
                }
            }
            // Board-to-host kinds from a host: ignored.
            Message::BoardHello(_) | Message::Sample(_) | Message::Fault(_) => {}
        }
    }

    /// Takes a sample and sends it (or not: stall, drop, full port).
    fn sample(&mut self) {
        let encoder = self.rig.read_counts();
        let mut adc = [0i32; CELL_COUNT];
        let cells = self.rig.read_raw(&mut adc);
        let failed = match (&encoder, &cells) {
            (Err(_), _) => Some(fault_code::ENCODER),
            (_, Err(_)) => Some(fault_code::ADC),
            _ => None,
        };
        if let Some(code) = failed
            && !self.sensor_failed
        {
            self.send(&Message::Fault(FaultReport { code, detail: 0 }));
        }
        self.sensor_failed = failed.is_some();
        let rail = 1i64 << (self.config.mock.cells.adc_bits - 1);
        let mut bits = 0;
        for (bit, on) in [
            (status::OUTPUT_ENABLED, self.enabled),
            (status::WATCHDOG_TRIPPED, self.latched),
            (status::OVERCURRENT, self.overcurrent),
            (
                status::ADC_OVERRANGE,
                adc.iter()
                    .any(|&a| i64::from(a) >= rail - 1 || i64::from(a) <= -rail),
            ),
            (status::SAMPLES_DROPPED, self.unsent_since_last),
        ] {
            if on {
                bits |= bit;
            }
        }
        let sample = Sample {
            seq: self.seq,
            // The board counts its own periods as nominal ones.
            timestamp_us: (self.tick * 1_000_000 / u64::from(self.config.rate_hz)) as u32,
            encoder: encoder.unwrap_or(0),
            adc,
            status: bits,
        };
        self.seq = self.seq.wrapping_add(1);
        let stall = self.shared.stall_samples.swap(0, Ordering::Relaxed);
        if stall > 0 {
            self.stall_left = stall;
            (self.on_event)(SimEvent::StallBegins { samples: stall });
        }
        if self.stall_left > 0 {
            self.stall_left -= 1;
            self.lost();
            if self.stall_left == 0 {
                (self.on_event)(SimEvent::StallEnds);
            }
            return;
        }
        let mut garbage = [0u8; 48];
        let n = self.wire.garbage(self.period.as_secs_f64(), &mut garbage);
        if n > 0 && fdio::write(self.pty.fd(), &garbage[..n]) == Io::Ready(n) {
            self.shared.garbage_bursts.fetch_add(1, Ordering::Relaxed);
            // The burst ends in a delimiter: no merge across it.
            self.merge_next = false;
        }
        if self.wire.drop_frame() {
            self.lost();
            return;
        }
        match self.send(&Message::Sample(sample)) {
            Delivery::Intact => {
                self.awaiting = Some((sample.seq, Instant::now()));
                self.delivered_one = true;
                self.unsent_since_last = false;
                self.shared.samples_sent.fetch_add(1, Ordering::Relaxed);
            }
            Delivery::Corrupted => {
                self.shared.samples_sent.fetch_add(1, Ordering::Relaxed);
                self.lost();
            }
            Delivery::Unsent => {
                self.unsent_since_last = true;
                self.lost();
            }
        }
    }

    fn lost(&mut self) {
        if self.delivered_one {
            self.shared.samples_lost.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Encodes, passes the frame through the wire's flips, writes it.
    fn send(&mut self, message: &Message) -> Delivery {
        let mut frame = [0u8; MAX_ENCODED];
        let Ok(n) = encode(message, &mut frame) else {
            return Delivery::Unsent;
        };
        let (flipped, delimiter) = self.wire.flip(&mut frame[..n]);
        self.shared
            .bytes_flipped_up
            .fetch_add(flipped as u64, Ordering::Relaxed);
        let merged = std::mem::replace(&mut self.merge_next, false);
        match self.writer.send(self.pty.fd(), &frame[..n]) {
            Io::Ready(k) if k == n => {
                self.merge_next = delimiter;
                if flipped > 0 || merged {
                    Delivery::Corrupted
                } else {
                    Delivery::Intact
                }
            }
            _ => Delivery::Unsent,
        }
    }
}

/// What became of a frame.
enum Delivery {
    Intact,
    Corrupted,
    Unsent,
}
