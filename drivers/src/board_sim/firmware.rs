//! The emulated board: the board logic of docs/protocol.md
//! (`crate::board`, the code a firmware runs) with the simulated rig as
//! its hardware ([`Plant`]) and the pty, or bytes in memory, as its wire
//! ([`Uplink`]), plus what only an emulator does: its clock on a thread,
//! the wire's faults, injected faults and the operator's hand on the body.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use super::counters::Shared;
use super::plant::{Plant, TimeBase};
use super::port::{Port, PtyPort};
use super::uplink::Uplink;
use super::{BoardSimConfig, InjectedFault, SimEvent, wire};
use crate::board::{Board as Logic, BoardConfig};
use crate::fdio::{self, Io};
use crate::mock::MockRig;
use crate::protocol::FaultReport;

/// The shortest watchdog the emulated board applies, ms: a request below
/// it (0 included) is clamped up to it.
pub(super) const WATCHDOG_MIN_MS: u16 = 1;

/// The board logic's settings for the emulator's configuration.
pub(super) fn logic_config(config: &BoardSimConfig) -> BoardConfig {
    BoardConfig {
        board_id: config.board_id,
        sample_rate_hz: config.rate_hz,
        pwm_max: config.pwm_max,
        protocol_version: config.protocol_version,
        watchdog_min_ms: WATCHDOG_MIN_MS,
        watchdog_max_ms: config.watchdog_max_ms.max(WATCHDOG_MIN_MS),
        current_limit_ma: config.current_limit_a.map(|a| (a * 1000.0) as u32),
        adc_bits: config.mock.cells.adc_bits as u8,
    }
}

/// The emulated board, on the emulator's thread.
pub(super) struct Board<P, F> {
    logic: Logic,
    plant: Plant,
    pub(super) uplink: Uplink<P, F>,
    period: Duration,
}

impl<F: FnMut(SimEvent)> Board<PtyPort, F> {
    /// The board's clock: reads commands as they come, and takes a sample
    /// each period until the handle hangs up.
    pub(super) fn run(mut self) {
        let mut next = Instant::now() + self.period;
        while !self.uplink.shared.hang_up.load(Ordering::Relaxed) {
            // Commands are read as they come (as a UART interrupt would),
            // so that each answer's time is known to the microsecond.
            loop {
                let now = Instant::now();
                if now >= next {
                    break;
                }
                if fdio::wait_readable(self.uplink.port.pty.fd(), next - now) == Io::Ready(1) {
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
        self.plant.stand_down();
        self.uplink
            .shared
            .output_enabled
            .store(false, Ordering::Relaxed);
    }
}

impl<P: Port, F: FnMut(SimEvent)> Board<P, F> {
    /// `config` must have passed `validate` (as `rig` was built by it).
    pub(super) fn new(
        config: BoardSimConfig,
        rig: MockRig,
        port: P,
        time: TimeBase,
        shared: Arc<Shared>,
        on_event: F,
    ) -> Result<Self, String> {
        let logic = Logic::new(logic_config(&config)).map_err(|e| e.to_string())?;
        let nominal_ns = 1_000_000_000 / u64::from(config.rate_hz);
        let period =
            Duration::from_nanos((nominal_ns as f64 * (1.0 + config.clock_ppm * 1e-6)) as u64);
        let wire = wire::Wire::new(config.wire);
        Ok(Self {
            logic,
            plant: Plant::new(rig, &config, time),
            uplink: Uplink::new(port, wire, shared, on_event, period.as_secs_f64()),
            period,
        })
    }

    /// One sample period: commands in, injected faults, the plant under
    /// the bridge's output, then the board logic's sample instant
    /// (watchdog, current limit, sample out).
    pub(super) fn step(&mut self) {
        self.receive();
        self.apply_injected();
        self.plant.advance(self.period.as_nanos() as u64);
        if !self.plant.held {
            self.uplink.shared.peak_current(self.plant.amps());
        }
        let renumber = self
            .uplink
            .shared
            .renumber
            .swap(u64::MAX, Ordering::Relaxed);
        if let Ok(seq) = u32::try_from(renumber) {
            self.logic.renumber(seq);
        }
        self.logic.period(&mut self.plant, &mut self.uplink);
        let s = &self.uplink.shared;
        s.output_enabled
            .store(self.logic.output().is_some(), Ordering::Relaxed);
        s.latched.store(self.logic.trips() != 0, Ordering::Relaxed);
        s.time_s
            .store(self.plant.rig.time().to_bits(), Ordering::Relaxed);
        s.q_rad.store(
            self.plant.rig.plant().state().q.to_bits(),
            Ordering::Relaxed,
        );
    }

    /// Faults injected since the last period, acted on as the board logic
    /// acts on its own (`InjectedFault`).
    fn apply_injected(&mut self) {
        let injected: Vec<InjectedFault> = match self.uplink.shared.injected.try_lock() {
            Ok(mut queue) => std::mem::take(&mut *queue),
            Err(_) => return,
        };
        for fault in injected {
            let report = fault
                .report
                .map(|(code, detail)| FaultReport { code, detail });
            self.logic
                .inject(report, fault.status, &mut self.plant, &mut self.uplink);
            (self.uplink.on_event)(SimEvent::FaultInjected {
                code: fault.report.map(|(code, _)| code),
                status: fault.status,
            });
        }
    }

    /// What the host sent, through the wire's flips, into the board logic.
    pub(super) fn receive(&mut self) {
        let mut buf = [0u8; 512];
        loop {
            let n = match self.uplink.port.read(&mut buf) {
                Io::Ready(n) => n,
                Io::WouldBlock | Io::HangUp => return,
            };
            let (flipped, _) = self.uplink.wire.flip(&mut buf[..n]);
            self.uplink
                .shared
                .bytes_flipped_down
                .fetch_add(flipped as u64, Ordering::Relaxed);
            // A byte at a time, so that the operator acts between frames.
            for byte in buf[..n].chunks(1) {
                self.logic.on_bytes(byte, &mut self.plant, &mut self.uplink);
                self.operator();
            }
        }
    }

    /// The emulator's operator, who is no protocol rule (a real board has
    /// no hands): at each session, and at a CLEAR_FAULT with the bridge
    /// open, they stand a fallen body back up at rest and hold it until
    /// the bridge drives, so that a reconnecting daemon, or clear-fault
    /// then arm, recovers without a new emulator.
    fn operator(&mut self) {
        let session = std::mem::take(&mut self.uplink.session_began);
        let clear = std::mem::take(&mut self.uplink.clear_fault);
        if session || (clear && self.logic.output().is_none()) {
            self.plant.stand_up();
        }
    }
}
