//! The board's firmware, emulated: session, watchdog, current limit,
//! sensor and injected fault reports, plant, and the sample stream through
//! the wire's faults. It talks through a [`Port`]: the pty with the
//! board's own clock ([`Board::run`]), or bytes in memory with periods
//! stepped by the caller (`Firmware`), so that the rules of
//! `docs/protocol.md` can be checked frame by frame without a clock.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use super::counters::Shared;
use super::{BoardSimConfig, InjectedFault, SimEvent, pty, wire};
use crate::fdio::{self, FrameWriter, Io};
use crate::mock::MockRig;
use crate::protocol::{
    BoardHello, FaultReport, FrameDecoder, MAX_ENCODED, Message, Sample, encode, fault_code,
    feeds_watchdog, status,
};
use crate::{CELL_COUNT, Encoder, LoadCells, VoltageOutput};

/// The board's end of the wire, non-blocking.
pub(super) trait Port {
    /// Reads what the host sent.
    fn read(&mut self, buf: &mut [u8]) -> Io;
    /// Writes one encoded frame (delimiter included).
    fn send_frame(&mut self, frame: &[u8]) -> Io;
    /// Writes raw bytes (garbage between frames).
    fn write(&mut self, bytes: &[u8]) -> Io;
}

/// The pty, with a writer that keeps a frame cut short from spoiling the
/// next.
pub(super) struct PtyPort {
    pub(super) pty: pty::Pty,
    writer: FrameWriter,
}

impl PtyPort {
    pub(super) fn new(pty: pty::Pty) -> Self {
        Self {
            pty,
            writer: FrameWriter::default(),
        }
    }
}

impl Port for PtyPort {
    fn read(&mut self, buf: &mut [u8]) -> Io {
        fdio::read(self.pty.fd(), buf)
    }
    fn send_frame(&mut self, frame: &[u8]) -> Io {
        self.writer.send(self.pty.fd(), frame)
    }
    fn write(&mut self, bytes: &[u8]) -> Io {
        fdio::write(self.pty.fd(), bytes)
    }
}

/// Bytes in memory: what the host sent, not yet read, and what the board
/// wrote, not yet taken.
#[derive(Debug, Default)]
pub(super) struct MemoryPort {
    pub(super) from_host: VecDeque<u8>,
    pub(super) to_host: Vec<u8>,
}

impl Port for MemoryPort {
    fn read(&mut self, buf: &mut [u8]) -> Io {
        if self.from_host.is_empty() {
            return Io::WouldBlock;
        }
        let n = buf.len().min(self.from_host.len());
        for (b, byte) in buf.iter_mut().zip(self.from_host.drain(..n)) {
            *b = byte;
        }
        Io::Ready(n)
    }
    fn send_frame(&mut self, frame: &[u8]) -> Io {
        self.write(frame)
    }
    fn write(&mut self, bytes: &[u8]) -> Io {
        self.to_host.extend_from_slice(bytes);
        Io::Ready(bytes.len())
    }
}

/// Where a sample's timestamp comes from.
#[derive(Debug, Clone, Copy)]
pub(super) enum Clock {
    /// Real time since the board's timer started, as its crystal counts
    /// it, whenever the firmware gets to take the sample.
    Real(Instant),
    /// The periods stepped so far, at the nominal period.
    Stepped,
}

/// The firmware's state, on the emulator's thread.
pub(super) struct Board<P, F> {
    config: BoardSimConfig,
    rig: MockRig,
    pub(super) port: P,
    shared: Arc<Shared>,
    on_event: F,
    wire: wire::Wire,
    decoder: FrameDecoder,
    period: Duration,
    clock: Clock,
    /// Samples taken (the board's counter since start).
    tick: u64,
    session: bool,
    /// The operator's hand holds the body at rest, upright, until the
    /// bridge first drives in a session.
    held: bool,
    seq: u32,
    /// The newest sample taken this session (sent or not): what a COMMAND
    /// must answer, or one of the few before it, to feed the watchdog.
    newest: Option<u32>,
    /// Losses count from the first intact sample of a session.
    delivered_one: bool,
    /// The last frame's delimiter was flipped: the next frame merges with it.
    merge_next: bool,
    unsent_since_last: bool,
    /// The watchdog time applied, in sample periods (at least one).
    watchdog_ticks: u64,
    /// The board's tick when the last COMMAND that fed the watchdog came.
    last_fed_tick: u64,
    enabled: bool,
    duty: i16,
    /// The watchdog's latch.
    latched: bool,
    /// The current limit's latch.
    overcurrent: bool,
    peak_current: f64,
    stall_left: u64,
    sensor_failed: bool,
    /// When a sensor failure was last reported.
    sensor_reported_tick: u64,
    /// Status bits to show in the next sample only (injected).
    pulse_status: u16,
    /// The last intact sample, and when it was written, until answered.
    awaiting: Option<(u32, Instant)>,
    /// Lost samples no answer has yet passed.
    pending_lost: VecDeque<u32>,
}

/// Lost samples remembered until an answer passes them.
const PENDING_LOST_MAX: usize = 65_536;

/// The shortest watchdog the emulated board applies, ms: a request below
/// it (0 included) is clamped up to it.
pub(super) const WATCHDOG_MIN_MS: u16 = 1;

impl<F: FnMut(SimEvent)> Board<PtyPort, F> {
    /// The board's clock: reads commands as they come, and takes a sample
    /// each period until the handle hangs up.
    pub(super) fn run(mut self) {
        let mut next = Instant::now() + self.period;
        while !self.shared.hang_up.load(Ordering::Relaxed) {
            // Commands are read as they come (as a UART interrupt would),
            // so that each answer's time is known to the microsecond.
            loop {
                let now = Instant::now();
                if now >= next {
                    break;
                }
                if fdio::wait_readable(self.port.pty.fd(), next - now) == Io::Ready(1) {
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
}

impl<P: Port, F: FnMut(SimEvent)> Board<P, F> {
    pub(super) fn new(
        config: BoardSimConfig,
        rig: MockRig,
        port: P,
        clock: Clock,
        shared: Arc<Shared>,
        on_event: F,
    ) -> Self {
        let nominal_ns = 1_000_000_000 / u64::from(config.rate_hz);
        let period =
            Duration::from_nanos((nominal_ns as f64 * (1.0 + config.clock_ppm * 1e-6)) as u64);
        Self {
            wire: wire::Wire::new(config.wire),
            held: true,
            config,
            rig,
            port,
            shared,
            on_event,
            decoder: FrameDecoder::new(),
            period,
            clock,
            tick: 0,
            session: false,
            seq: 0,
            newest: None,
            delivered_one: false,
            merge_next: false,
            unsent_since_last: false,
            watchdog_ticks: 5,
            last_fed_tick: 0,
            enabled: false,
            duty: 0,
            latched: false,
            overcurrent: false,
            peak_current: 0.0,
            stall_left: 0,
            sensor_failed: false,
            sensor_reported_tick: 0,
            pulse_status: 0,
            awaiting: None,
            pending_lost: VecDeque::with_capacity(1024),
        }
    }

    /// One sample period: commands in, injected faults, watchdog, plant,
    /// sample out.
    pub(super) fn step(&mut self) {
        self.receive();
        self.apply_injected();
        // The watchdog runs only while the bridge drives (docs/protocol.md,
        // "Watchdog"): from the COMMAND that enabled it, restarted by each
        // that feeds it. A sample instant `watchdog_ticks` periods after the
        // last feeding COMMAND's period is at least `watchdog_ms` after it,
        // and less than one period more.
        if self.enabled && self.tick - self.last_fed_tick >= self.watchdog_ticks {
            let since_ms =
                ((self.tick - self.last_fed_tick) * 1000 / u64::from(self.config.rate_hz)) as u32;
            self.enabled = false;
            self.duty = 0;
            self.latched = true;
            self.shared.watchdog_trips.fetch_add(1, Ordering::Relaxed);
            (self.on_event)(SimEvent::WatchdogTripped { since_ms });
            self.report(fault_code::WATCHDOG, since_ms);
        }
        if !self.held {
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

    /// Sends a FAULT report.
    fn report(&mut self, code: u16, detail: u32) {
        self.shared.fault_reports.fetch_add(1, Ordering::Relaxed);
        self.send(&Message::Fault(FaultReport { code, detail }));
    }

    /// Faults injected since the last period, as the firmware would act on
    /// them (`InjectedFault`).
    fn apply_injected(&mut self) {
        let injected: Vec<InjectedFault> = match self.shared.injected.try_lock() {
            Ok(mut queue) => std::mem::take(&mut *queue),
            Err(_) => return,
        };
        for fault in injected {
            if fault.status & status::OVERCURRENT != 0 {
                self.enabled = false;
                self.duty = 0;
                self.overcurrent = true;
            }
            if fault.status & status::WATCHDOG_TRIPPED != 0 {
                self.enabled = false;
                self.duty = 0;
                self.latched = true;
            }
            self.pulse_status |= fault.status & !status::TRIPS;
            if let Some((code, detail)) = fault.report {
                self.report(code, detail);
            }
            (self.on_event)(SimEvent::FaultInjected {
                code: fault.report.map(|(code, _)| code),
                status: fault.status,
            });
        }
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
            self.duty = 0;
            self.overcurrent = true;
            self.shared
                .overcurrent_trips
                .fetch_add(1, Ordering::Relaxed);
            self.report(fault_code::OVERCURRENT, (amps * 1000.0) as u32);
            (self.on_event)(SimEvent::Overcurrent { amps });
        }
    }

    pub(super) fn receive(&mut self) {
        let mut buf = [0u8; 512];
        loop {
            let n = match self.port.read(&mut buf) {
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
                let watchdog_ms = h.watchdog_ms.clamp(
                    WATCHDOG_MIN_MS,
                    self.config.watchdog_max_ms.max(WATCHDOG_MIN_MS),
                );
                self.send(&Message::BoardHello(BoardHello {
                    protocol_version: self.config.protocol_version,
                    board_id: self.config.board_id,
                    sample_rate_hz: self.config.rate_hz,
                    channels: CELL_COUNT as u8,
                    pwm_max: self.config.pwm_max,
                    watchdog_ms,
                }));
                // Any HOST_HELLO ends the session before it: the bridge
                // opens (a new host starts from rest) and no COMMAND of the
                // old session answers a sample any more. Latched trips stay.
                self.open_bridge();
                self.session = false;
                self.newest = None;
                self.awaiting = None;
                if h.protocol_version != self.config.protocol_version {
                    self.report(fault_code::VERSION, u32::from(h.protocol_version));
                    (self.on_event)(SimEvent::VersionRefused {
                        host_version: h.protocol_version,
                    });
                    return;
                }
                self.session = true;
                self.seq = 0;
                self.delivered_one = false;
                self.shared.samples_lost.store(0, Ordering::Relaxed);
                self.shared.samples_lost_seen.store(0, Ordering::Relaxed);
                self.pending_lost.clear();
                self.watchdog_ticks = (u64::from(watchdog_ms) * u64::from(self.config.rate_hz))
                    .div_ceil(1000)
                    .max(1);
                // The emulator's operator stands the body back up for the
                // new run and holds it until the bridge drives (with the
                // bridge open, the rig cannot refuse).
                let _ = self.rig.disable();
                let _ = self.rig.stand_up();
                self.held = true;
                self.shared.sessions.fetch_add(1, Ordering::Relaxed);
                (self.on_event)(SimEvent::Session {
                    host_version: h.protocol_version,
                    watchdog_ms,
                });
            }
            Message::Command(c) => {
                self.shared.commands.fetch_add(1, Ordering::Relaxed);
                // The host answers a sample it received: it has seen the
                // gap of every lost one before it.
                while let Some(&seq) = self.pending_lost.front()
                    && (c.answers_seq.wrapping_sub(seq) as i32) > 0
                {
                    self.pending_lost.pop_front();
                    self.shared
                        .samples_lost_seen
                        .fetch_add(1, Ordering::Relaxed);
                }
                if let Some((seq, sent)) = self.awaiting
                    && seq == c.answers_seq
                {
                    self.awaiting = None;
                    self.shared.record_answer(sent.elapsed());
                }
                // Only an answer to one of the last few samples of this
                // session feeds the watchdog or drives; any COMMAND opens
                // the bridge with `enable = 0`.
                let fresh = self.session && feeds_watchdog(self.newest, c.answers_seq);
                if fresh {
                    self.last_fed_tick = self.tick;
                } else {
                    self.shared.stale_commands.fetch_add(1, Ordering::Relaxed);
                }
                // Out of range is clamped: the sign is the direction.
                let full = self.config.pwm_max as i16;
                let duty = c.duty.clamp(-full, full);
                if c.enable && fresh && !self.latched && !self.overcurrent {
                    if !self.enabled {
                        (self.on_event)(SimEvent::OutputEnabled);
                    }
                    self.enabled = true;
                    self.held = false;
                    self.duty = duty;
                } else if !c.enable {
                    self.open_bridge();
                }
            }
            Message::ClearFault => {
                if self.latched || self.overcurrent {
                    self.latched = false;
                    self.overcurrent = false;
                    (self.on_event)(SimEvent::FaultCleared);
                }
                // A sensor that is still failing is reported again at once.
                self.sensor_failed = false;
                // The emulator's operator, asked to clear, first stands a
                // fallen body back up (as at a session's start) and holds
                // it until the bridge drives, so that clear-fault then arm
                // recovers without a new emulator. Not a protocol rule: a
                // real board has no hands.
                if !self.enabled {
                    let _ = self.rig.stand_up();
                    self.held = true;
                }
            }
            // Board-to-host kinds from a host: ignored.
            Message::BoardHello(_) | Message::Sample(_) | Message::Fault(_) => {}
        }
    }

    /// Opens the bridge (on command, or for a new session).
    fn open_bridge(&mut self) {
        if self.enabled {
            (self.on_event)(SimEvent::OutputDisabled);
        }
        self.enabled = false;
        self.duty = 0;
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
        // Reported when it begins, and again every 100 ms while it lasts (a
        // report the wire lost is not the last word).
        if let Some(code) = failed
            && (!self.sensor_failed
                || self.tick - self.sensor_reported_tick >= u64::from(self.config.rate_hz) / 10)
        {
            self.report(code, 0);
            self.sensor_reported_tick = self.tick;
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
        bits |= std::mem::take(&mut self.pulse_status);
        let renumber = self.shared.renumber.swap(u64::MAX, Ordering::Relaxed);
        if let Ok(seq) = u32::try_from(renumber) {
            self.seq = seq;
        }
        let sample = Sample {
            seq: self.seq,
            timestamp_us: self.timestamp_us(),
            encoder: encoder.unwrap_or(0),
            adc,
            status: bits,
        };
        self.newest = Some(self.seq);
        self.seq = self.seq.wrapping_add(1);
        let stall = self.shared.stall_samples.swap(0, Ordering::Relaxed);
        if stall > 0 {
            self.stall_left = stall;
            (self.on_event)(SimEvent::StallBegins { samples: stall });
        }
        if self.stall_left > 0 {
            self.stall_left -= 1;
            self.lost(sample.seq);
            if self.stall_left == 0 {
                (self.on_event)(SimEvent::StallEnds);
            }
            return;
        }
        let mut garbage = [0u8; 48];
        let n = self.wire.garbage(self.period.as_secs_f64(), &mut garbage);
        if n > 0 && self.port.write(&garbage[..n]) == Io::Ready(n) {
            self.shared.garbage_bursts.fetch_add(1, Ordering::Relaxed);
            // The burst ends in a delimiter: no merge across it.
            self.merge_next = false;
        }
        if self.wire.drop_frame() {
            self.lost(sample.seq);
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
                self.lost(sample.seq);
            }
            Delivery::Unsent => {
                self.unsent_since_last = true;
                self.lost(sample.seq);
            }
        }
    }

    /// The board's timer at this sample, us (wraps).
    fn timestamp_us(&self) -> u32 {
        match self.clock {
            // In its crystal's microseconds.
            Clock::Real(started) => {
                (started.elapsed().as_secs_f64() * 1e6 / (1.0 + self.config.clock_ppm * 1e-6))
                    as u64 as u32
            }
            Clock::Stepped => (self.tick * 1_000_000 / u64::from(self.config.rate_hz)) as u32,
        }
    }

    fn lost(&mut self, seq: u32) {
        if self.delivered_one {
            self.shared.samples_lost.fetch_add(1, Ordering::Relaxed);
            if self.pending_lost.len() == PENDING_LOST_MAX {
                self.pending_lost.pop_front();
            }
            self.pending_lost.push_back(seq);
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
        match self.port.send_frame(&frame[..n]) {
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
