//! The board's state and what its firmware may ask of it.

use super::config::{BoardConfig, ConfigError};
use super::hal::{Event, HBridge, Outbox};
use crate::protocol::{
    FaultReport, FrameDecoder, MAX_ENCODED, Message, encode, fault_code, status,
};

/// The board's side of docs/protocol.md, on no particular MCU: fed the
/// host's bytes as they come ([`Board::on_bytes`]) and stepped once per
/// sample period by its caller's timer ([`Board::period`]). It reaches the
/// hardware only through [`Hal`](super::Hal) and the wire only through
/// [`Outbox`]; it allocates nothing, blocks on nothing, and panics on no
/// input.
#[derive(Debug, Clone)]
pub struct Board {
    pub(super) config: BoardConfig,
    pub(super) decoder: FrameDecoder,
    /// Sample periods stepped since power-up.
    pub(super) periods: u64,
    /// A session of the board's version is open (B2).
    pub(super) session: bool,
    /// The `seq` the next sample takes.
    pub(super) seq: u32,
    /// The newest sample numbered this session (sent or not, B5).
    pub(super) newest: Option<u32>,
    /// The watchdog applied this session, ms and sample periods (B9).
    pub(super) watchdog_ms: u16,
    pub(super) watchdog_periods: u64,
    /// `periods` when the last fresh COMMAND came (B6).
    pub(super) last_fed: u64,
    /// The bridge drives, at `duty`.
    pub(super) driving: bool,
    pub(super) duty: i16,
    /// Latched trips: `status::OVERCURRENT | status::WATCHDOG_TRIPPED` (B7).
    pub(super) trips: u16,
    /// The sensor failure (FAULT 3 or 4) reported, and when, in periods.
    pub(super) sensor_reported: Option<(u16, u64)>,
    /// Status bits for the next sample only ([`Board::inject`]).
    pub(super) pulse_status: u16,
    /// A sample could not be sent since the last one that was.
    pub(super) unsent: bool,
}

impl Board {
    /// The board at power-up: no session, the bridge open, nothing latched.
    /// Fails, naming the field, on a configuration out of range.
    pub fn new(config: BoardConfig) -> Result<Self, ConfigError> {
        config.check()?;
        Ok(Self {
            config,
            decoder: FrameDecoder::new(),
            periods: 0,
            session: false,
            seq: 0,
            newest: None,
            watchdog_ms: config.watchdog_min_ms,
            watchdog_periods: config.watchdog_periods(config.watchdog_min_ms),
            last_fed: 0,
            driving: false,
            duty: 0,
            trips: 0,
            sensor_reported: None,
            pulse_status: 0,
            unsent: false,
        })
    }

    /// The configuration it runs.
    pub fn config(&self) -> &BoardConfig {
        &self.config
    }

    /// A session is open: it samples each period.
    pub fn in_session(&self) -> bool {
        self.session
    }

    /// The bridge drives (`Some(duty)`) or is open (`None`).
    pub fn output(&self) -> Option<i16> {
        self.driving.then_some(self.duty)
    }

    /// The latched trips, as status bits (`OVERCURRENT`, `WATCHDOG_TRIPPED`).
    pub fn trips(&self) -> u16 {
        self.trips
    }

    /// The watchdog applied in this (or the last) session, ms.
    pub fn watchdog_ms(&self) -> u16 {
        self.watchdog_ms
    }

    /// Sample periods stepped since power-up.
    pub fn periods(&self) -> u64 {
        self.periods
    }

    /// An overcurrent trip (B8), for a hardware comparator's interrupt (the
    /// board logic calls it too, from its once-a-period check): opens the
    /// bridge, latches `OVERCURRENT` and reports FAULT 1 with the current.
    /// Nothing while the bridge is open or the trip already latched.
    pub fn trip_overcurrent(
        &mut self,
        current_ma: u32,
        bridge: &mut impl HBridge,
        out: &mut impl Outbox,
    ) {
        if !self.driving || self.trips & status::OVERCURRENT != 0 {
            return;
        }
        self.stop_driving(bridge);
        self.trips |= status::OVERCURRENT;
        self.report(fault_code::OVERCURRENT, current_ma, out);
        out.event(Event::Overcurrent { current_ma });
    }

    /// A fault found outside the board logic, acted on as the board acts
    /// on its own (for emulators and tests, or a check of the firmware's
    /// own): `report` is sent as it is; the trip bits of `bits` open the
    /// bridge and latch until CLEAR_FAULT, without a report of their own;
    /// any other bit shows in the next sample only.
    pub fn inject(
        &mut self,
        report: Option<FaultReport>,
        bits: u16,
        bridge: &mut impl HBridge,
        out: &mut impl Outbox,
    ) {
        if bits & status::TRIPS != 0 {
            self.stop_driving(bridge);
            self.trips |= bits & status::TRIPS;
        }
        self.pulse_status |= bits & !status::TRIPS;
        if let Some(r) = report {
            self.report(r.code, r.detail, out);
        }
    }

    /// Numbers the next sample `seq` without a hello: breaks B4 on purpose
    /// (a board that reset, or whose counter jumped), for testing a host's
    /// H9. A firmware has no use for it.
    pub fn renumber(&mut self, seq: u32) {
        self.seq = seq;
    }

    /// Opens the bridge on a command or a hello.
    pub(super) fn open_bridge(&mut self, bridge: &mut impl HBridge, out: &mut impl Outbox) {
        if self.driving {
            out.event(Event::OutputDisabled);
        }
        self.stop_driving(bridge);
    }

    /// Opens the bridge for a trip (whose own event says so).
    pub(super) fn stop_driving(&mut self, bridge: &mut impl HBridge) {
        bridge.open();
        self.driving = false;
        self.duty = 0;
    }

    /// Sends a FAULT report.
    pub(super) fn report(&mut self, code: u16, detail: u32, out: &mut impl Outbox) {
        self.send(&Message::Fault(FaultReport { code, detail }), out);
    }

    /// Encodes and sends one frame; false if it could not go whole.
    pub(super) fn send(&mut self, message: &Message, out: &mut impl Outbox) -> bool {
        let mut frame = [0u8; MAX_ENCODED];
        match encode(message, &mut frame) {
            Ok(n) => out.send(message, &frame[..n]),
            Err(_) => false,
        }
    }
}
