//! The board's firmware, emulated: session, watchdog, current limit,
//! sensor and injected fault reports, plant, and the sample stream through
//! the wire's faults.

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

/// The firmware's state, on the emulator's thread.
pub(super) struct Board<F> {
    config: BoardSimConfig,
    rig: MockRig,
    pty: pty::Pty,
    shared: Arc<Shared>,
    on_event: F,
    wire: wire::Wire,
    decoder: FrameDecoder,
    writer: FrameWriter,
    period: Duration,
    /// When the board's timer started: its timestamps are real time as its
    /// crystal counts it, whenever the firmware gets to take the sample.
    started: Instant,
    /// Samples taken (the board's counter since start).
    tick: u64,
    session: bool,
    plant_running: bool,
    seq: u32,
    /// The newest sample taken this session (sent or not): what a COMMAND
    /// must answer, or one of the few before it, to feed the watchdog.
    newest: Option<u32>,
    /// Losses count from the first intact sample of a session.
    delivered_one: bool,
    /// The last frame's delimiter was flipped: the next frame merges with it.
    merge_next: bool,
    unsent_since_last: bool,
    watchdog_ticks: u64,
    /// The last COMMAND that fed the watchdog (or the session's start).
    last_fed_tick: u64,
    /// The watchdog expired and no COMMAND has fed it since: reported
    /// once per silence.
    watchdog_expired: bool,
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

impl<F: FnMut(SimEvent)> Board<F> {
    pub(super) fn new(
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
            started: Instant::now(),
            tick: 0,
            session: false,
            seq: 0,
            newest: None,
            delivered_one: false,
            merge_next: false,
            unsent_since_last: false,
            watchdog_ticks: 5,
            last_fed_tick: 0,
            watchdog_expired: false,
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

    /// One sample period: commands in, injected faults, watchdog, plant,
    /// sample out.
    fn step(&mut self) {
        self.receive();
        self.apply_injected();
        // The watchdog counts from the session's start: every sample wants
        // its answer, whether or not the output drives.
        if self.session
            && !self.watchdog_expired
            && self.tick - self.last_fed_tick > self.watchdog_ticks
        {
            self.watchdog_expired = true;
            let since_ms =
                ((self.tick - self.last_fed_tick) * 1000 / u64::from(self.config.rate_hz)) as u32;
            if self.enabled {
                self.enabled = false;
                self.latched = true;
                self.shared.watchdog_trips.fetch_add(1, Ordering::Relaxed);
                (self.on_event)(SimEvent::WatchdogTripped { since_ms });
            } else {
                // Nothing drives: nothing to keep off, only to report.
                self.shared
                    .watchdog_idle_expiries
                    .fetch_add(1, Ordering::Relaxed);
                (self.on_event)(SimEvent::WatchdogExpired { since_ms });
            }
            self.report(fault_code::WATCHDOG, since_ms);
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
                self.overcurrent = true;
            }
            if fault.status & status::WATCHDOG_TRIPPED != 0 {
                self.enabled = false;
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
            self.overcurrent = true;
            self.shared
                .overcurrent_trips
                .fetch_add(1, Ordering::Relaxed);
            self.report(fault_code::OVERCURRENT, (amps * 1000.0) as u32);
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
                    self.report(fault_code::VERSION, u32::from(h.protocol_version));
                    self.session = false;
                    (self.on_event)(SimEvent::VersionRefused {
                        host_version: h.protocol_version,
                    });
                    return;
                }
                // A new host: the output stays as it is (off, or latched),
                // and the counter and the watchdog start afresh.
                self.session = true;
                self.plant_running = true;
                self.seq = 0;
                self.newest = None;
                self.delivered_one = false;
                self.shared.samples_lost.store(0, Ordering::Relaxed);
                self.shared.samples_lost_seen.store(0, Ordering::Relaxed);
                self.pending_lost.clear();
                self.watchdog_ticks =
                    (u64::from(watchdog_ms) * u64::from(self.config.rate_hz)).div_ceil(1000);
                self.last_fed_tick = self.tick;
                self.watchdog_expired = false;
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
                // Only an answer to one of the last few samples feeds the
                // watchdog or drives; any COMMAND may open the bridge.
                let fresh = feeds_watchdog(self.newest, c.answers_seq);
                if fresh {
                    self.last_fed_tick = self.tick;
                    self.watchdog_expired = false;
                } else {
                    self.shared.stale_commands.fetch_add(1, Ordering::Relaxed);
                }
                let duty = c
                    .duty
                    .clamp(-(self.config.pwm_max as i16), self.config.pwm_max as i16);
                if c.enable && fresh && !self.latched && !self.overcurrent {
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
                // A sensor that is still failing is reported again at once.
                self.sensor_failed = false;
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
        let sample = Sample {
            seq: self.seq,
            // The board's timer, in its crystal's microseconds.
            timestamp_us: (self.started.elapsed().as_secs_f64() * 1e6
                / (1.0 + self.config.clock_ppm * 1e-6)) as u64 as u32,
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
        if n > 0 && fdio::write(self.pty.fd(), &garbage[..n]) == Io::Ready(n) {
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
