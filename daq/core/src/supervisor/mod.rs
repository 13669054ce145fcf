//! The safety supervisor: when the motor may be driven, and when it must
//! not.
//!
//! ```text
//! disabled --arm (|q| small)--> armed --ramp done--> balancing
//!     ^                           |                      |
//!     +-------- disarm -----------+----------------------+
//! any state --trip--> fault (latched: output off until an explicit clear,
//!                            which returns to disabled; never re-arms itself)
//! ```
//!
//! Every trip is named by a bit, the output is off in the tick that detects
//! it, and the trip stays latched. The supervisor holds no clock and does
//! no I/O: it is told each tick what happened.

pub mod cause;
pub mod fault;
mod limits;
pub mod warning;

pub use cause::TripCause;
pub use limits::{SIMULATED_TIMING_MAX_S, SupervisorConfig, ZmpAction};

/// Supervisor states, as published (`TickState::state`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum State {
    /// Output off; waiting for an arm command.
    Disabled = 0,
    /// Output on, command ramping in.
    Armed = 1,
    /// Output on, full command.
    Balancing = 2,
    /// Latched fault: output off until cleared.
    Fault = 3,
}

impl State {
    /// Lower-case name for status lines.
    pub const fn as_str(self) -> &'static str {
        match self {
            State::Disabled => "disabled",
            State::Armed => "armed",
            State::Balancing => "balancing",
            State::Fault => "FAULT",
        }
    }

    /// The state with this published code.
    pub fn from_code(code: u32) -> Option<Self> {
        [
            State::Disabled,
            State::Armed,
            State::Balancing,
            State::Fault,
        ]
        .into_iter()
        .find(|s| *s as u32 == code)
    }

    /// Whether the output may drive the motor in this state.
    pub const fn drives(self) -> bool {
        matches!(self, State::Armed | State::Balancing)
    }
}

/// What happened this tick, as the supervisor needs to know it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// Angle, rad.
    pub q: f64,
    /// Rate, rad/s.
    pub qd: f64,
    /// The commanded voltage and the other computed values: any non-finite
    /// one trips.
    pub values_finite: bool,
    /// Whether every sensor read this tick.
    pub sensors_ok: bool,
    /// Deadlines missed in a row: overruns, skipped ticks, missing device
    /// samples.
    pub consecutive_overruns: u32,
    /// Measured ZMP x, m, when valid.
    pub zmp_x: Option<f64>,
    /// Whether the controller refused this tick.
    pub control_refused: bool,
    /// This tick's wake-up latency, ns.
    pub stall_ns: u64,
    /// This tick's sequence number.
    pub seq: u64,
}

/// Why an arm request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ArmRefusal {
    /// A fault is latched: clear it first.
    #[error("a fault is latched: clear it first")]
    Faulted,
    /// Already armed or balancing.
    #[error("already armed")]
    AlreadyArmed,
    /// The body is not near upright.
    #[error("the body is not upright (|q| beyond the arm window)")]
    NotUpright,
}

/// The supervisor's verdict for this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The state after this tick's checks.
    pub state: State,
    /// Faults that tripped in this very tick.
    pub tripped: u32,
    /// Factor on the command (the arm ramp), 0 to 1.
    pub scale: f64,
}

/// The supervisor.
#[derive(Debug, Clone)]
pub struct Supervisor {
    config: SupervisorConfig,
    half_base: f64,
    dt: f64,
    state: State,
    faults: u32,
    warnings: u32,
    sensor_fails: u32,
    zmp_outside: u32,
    ramp: f64,
    /// The longest stall (a late wake or a long tick) in the current run of missed deadlines, ns.
    longest_stall_ns: u64,
    /// Why the latched fault tripped.
    cause: TripCause,
}

impl Supervisor {
    /// A supervisor in `disabled`, for a support polygon of +-`half_base`
    /// metres and a tick of `dt` seconds.
    pub fn new(config: SupervisorConfig, half_base: f64, dt: f64) -> Self {
        Self {
            config,
            half_base,
            dt,
            state: State::Disabled,
            faults: 0,
            warnings: 0,
            sensor_fails: 0,
            zmp_outside: 0,
            ramp: 0.0,
            longest_stall_ns: 0,
            cause: TripCause::default(),
        }
    }

    /// Why the latched fault tripped: the bits of the tick that latched it
    /// and its figures (bits 0 when none is latched).
    pub fn cause(&self) -> TripCause {
        self.cause
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The latched fault bits.
    pub fn faults(&self) -> u32 {
        self.faults
    }

    /// This tick's warning bits.
    pub fn warnings(&self) -> u32 {
        self.warnings
    }

    /// The configuration.
    pub fn config(&self) -> &SupervisorConfig {
        &self.config
    }

    /// Operator asks to arm at angle `q`.
    pub fn arm(&mut self, q: f64) -> Result<(), ArmRefusal> {
        match self.state {
            State::Fault => Err(ArmRefusal::Faulted),
            State::Armed | State::Balancing => Err(ArmRefusal::AlreadyArmed),
            State::Disabled
                if q.abs() > self.config.arm_window_deg.to_radians() || !q.is_finite() =>
            {
                Err(ArmRefusal::NotUpright)
            }
            State::Disabled => {
                self.state = State::Armed;
                self.ramp = 0.0;
                Ok(())
            }
        }
    }

    /// Operator asks to disarm: output off, no fault.
    pub fn disarm(&mut self) {
        if self.state != State::Fault {
            self.state = State::Disabled;
        }
    }

    /// Operator clears a latched fault: back to disabled (never armed).
    /// Returns whether there was a fault to clear.
    pub fn clear_fault(&mut self) -> bool {
        let had = self.state == State::Fault;
        if had {
            self.state = State::Disabled;
            self.faults = 0;
            self.sensor_fails = 0;
            self.zmp_outside = 0;
            self.cause = TripCause::default();
        }
        had
    }

    /// Latches `bits` and switches to fault.
    /// A trip from outside the checks, in the tick numbered `seq`: a
    /// fault the board reported of itself (`board`, its classes), or a
    /// voltage the driver could not set (`board` empty).
    pub fn trip_external(&mut self, bits: u32, board: drivers::BoardFaults, seq: u64) {
        if self.faults == 0 {
            self.cause = TripCause {
                bits,
                tick_seq: seq,
                board: board.bits(),
                ..TripCause::default()
            };
        }
        self.trip(bits);
    }

    fn trip(&mut self, bits: u32) {
        self.faults |= bits;
        self.state = State::Fault;
    }

    /// This tick's checks. The caller must keep the output off unless the
    /// returned state drives ([`State::drives`]).
    pub fn check(&mut self, o: &Observation) -> Verdict {
        let c = self.config;
        let mut trip = 0;
        self.warnings = 0;
        if !o.values_finite || !o.q.is_finite() || !o.qd.is_finite() {
            trip |= fault::NON_FINITE;
        }
        if o.q.abs() > c.q_limit_deg.to_radians() {
            trip |= fault::ANGLE;
        }
        if o.qd.abs() > c.qd_limit {
            trip |= fault::RATE;
        }
        if o.sensors_ok {
            self.sensor_fails = 0;
        } else {
            self.sensor_fails += 1;
            self.warnings |= warning::SENSOR;
            if self.sensor_fails >= c.sensor_fail_ticks {
                trip |= fault::SENSOR;
            }
        }
        if o.consecutive_overruns > 0 {
            self.warnings |= warning::OVERRUN;
            // Missed deadlines span at least their periods (device
            // pacing's missing samples come with no late wake).
            let spanned = (f64::from(o.consecutive_overruns) * self.dt * 1e9) as u64;
            self.longest_stall_ns = self.longest_stall_ns.max(o.stall_ns).max(spanned);
        } else {
            self.longest_stall_ns = 0;
        }
        if o.consecutive_overruns >= c.timing_fault_ticks {
            trip |= fault::TIMING;
        }
        let outside = o.zmp_x.is_some_and(|x| x.abs() > self.half_base);
        self.zmp_outside = if outside { self.zmp_outside + 1 } else { 0 };
        if self.zmp_outside >= c.zmp_ticks {
            match c.zmp_action {
                ZmpAction::Trip => trip |= fault::ZMP,
                ZmpAction::Warn => self.warnings |= warning::ZMP,
                ZmpAction::Off => {}
            }
        }
        if o.control_refused && self.state.drives() {
            trip |= fault::CONTROL;
        }
        // Limits trip only while driving: a body lying on its stop with the
        // output off is no fault, but failing sensors and timing are.
        let driving_only = fault::ANGLE | fault::RATE | fault::ZMP | fault::CONTROL;
        if !self.state.drives() {
            trip &= !driving_only;
        }
        let tripped = trip & !self.faults;
        if trip != 0 {
            let first = self.faults == 0;
            self.trip(trip);
            if first {
                self.cause = TripCause {
                    bits: trip,
                    tick_seq: o.seq,
                    q: o.q,
                    qd: o.qd,
                    misses: o.consecutive_overruns,
                    sensor_fails: self.sensor_fails,
                    zmp_ticks: self.zmp_outside,
                    longest_stall_ns: self.longest_stall_ns,
                    board: 0,
                };
            }
        }
        let scale = match self.state {
            State::Armed => {
                self.ramp += if c.ramp_s > 0.0 {
                    self.dt / c.ramp_s
                } else {
                    1.0
                };
                if self.ramp >= 1.0 {
                    self.state = State::Balancing;
                    1.0
                } else {
                    self.ramp
                }
            }
            State::Balancing => 1.0,
            State::Disabled | State::Fault => 0.0,
        };
        Verdict {
            state: self.state,
            tripped,
            scale,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_timing_trip_records_the_time_its_missed_deadlines_span() {
        // Device pacing: 5 samples missing, each a timeout tick woken on
        // time; the stall is their 5 ms, not the 1.1 ms of one late wake.
        let mut s = Supervisor::new(SupervisorConfig::default(), 0.0185, 1e-3);
        let v = s.check(&Observation {
            consecutive_overruns: 5,
            stall_ns: 1_100_000,
            seq: 42,
            ..calm()
        });
        assert_eq!(v.tripped, fault::TIMING);
        let cause = s.cause();
        assert_eq!((cause.misses, cause.tick_seq), (5, 42));
        assert_eq!(cause.longest_stall_ns, 5_000_000);
    }

    fn calm() -> Observation {
        Observation {
            q: 0.0,
            qd: 0.0,
            values_finite: true,
            sensors_ok: true,
            consecutive_overruns: 0,
            zmp_x: Some(0.0),
            control_refused: false,
            stall_ns: 0,
            seq: 0,
        }
    }

    fn balancing() -> Supervisor {
        let mut s = Supervisor::new(
            SupervisorConfig {
                ramp_s: 0.0,
                ..SupervisorConfig::default()
            },
            0.0185,
            1e-3,
        );
        s.arm(0.0).unwrap();
        assert_eq!(s.check(&calm()).state, State::Balancing);
        s
    }

    #[test]
    fn every_trip_latches_in_the_tick_it_is_seen() {
        type Spoil = fn(&mut Observation);
        let cases: [(u32, Spoil); 6] = [
            (fault::ANGLE, |o| o.q = 0.6),
            (fault::RATE, |o| o.qd = -25.0),
            (fault::NON_FINITE, |o| o.values_finite = false),
            (fault::NON_FINITE, |o| o.qd = f64::NAN),
            (fault::TIMING, |o| o.consecutive_overruns = 5),
            (fault::CONTROL, |o| o.control_refused = true),
        ];
        for (bit, spoil) in cases {
            let mut s = balancing();
            let mut o = calm();
            spoil(&mut o);
            let v = s.check(&o);
            assert_eq!(
                (v.state, v.tripped & bit, v.scale),
                (State::Fault, bit, 0.0)
            );
            // Latched: calm ticks do not bring it back.
            for _ in 0..100 {
                assert_eq!(s.check(&calm()).state, State::Fault);
            }
            assert_eq!(s.arm(0.0), Err(ArmRefusal::Faulted));
            assert!(s.clear_fault());
            assert_eq!(
                s.check(&calm()).state,
                State::Disabled,
                "clearing never re-arms"
            );
        }
    }

    #[test]
    fn every_board_fault_class_maps_to_one_supervisor_fault() {
        use drivers::BoardFaults as B;
        use drivers::protocol::{fault_code, status};
        for (code, bit) in [
            (fault_code::OVERCURRENT, fault::OUTPUT),
            (fault_code::WATCHDOG, fault::OUTPUT),
            (fault_code::ADC, fault::SENSOR),
            (fault_code::ENCODER, fault::SENSOR),
            (fault_code::VERSION, fault::BOARD),
            (0, fault::BOARD),
            (77, fault::BOARD),
            (u16::MAX, fault::BOARD),
        ] {
            assert_eq!(
                fault::from_board(B::from_fault_code(code)),
                bit,
                "code {code}"
            );
        }
        for (bits, fault) in [
            (status::OVERCURRENT, fault::OUTPUT),
            (status::WATCHDOG_TRIPPED, fault::OUTPUT),
            (status::OUTPUT_ENABLED, 0),
            (status::ADC_OVERRANGE, 0),
            (status::SAMPLES_DROPPED, 0),
            (0xffe0, 0),
        ] {
            assert_eq!(
                fault::from_board(B::from_status(bits)),
                fault,
                "status {bits:#x}"
            );
        }
        assert_eq!(fault::from_board(B::NONE), 0);
        assert_eq!(fault::describe(fault::BOARD), "board fault");
    }

    #[test]
    fn sensor_and_zmp_trips_wait_for_their_tick_counts() {
        let mut s = balancing();
        let bad = Observation {
            sensors_ok: false,
            ..calm()
        };
        for _ in 0..4 {
            assert_eq!(s.check(&bad).state, State::Balancing);
        }
        assert_eq!(s.check(&bad).tripped, fault::SENSOR);
        let mut s = balancing();
        let out = Observation {
            zmp_x: Some(0.02),
            ..calm()
        };
        for _ in 0..49 {
            assert_eq!(s.check(&out).state, State::Balancing);
        }
        assert_eq!(s.check(&out).tripped, fault::ZMP);
    }

    #[test]
    fn arming_needs_upright_and_ramps_in() {
        let mut s = Supervisor::new(SupervisorConfig::default(), 0.0185, 1e-3);
        assert_eq!(s.arm(0.1), Err(ArmRefusal::NotUpright));
        s.arm(0.01).unwrap();
        let first = s.check(&calm());
        assert_eq!(first.state, State::Armed);
        assert!((first.scale - 0.005).abs() < 1e-12);
        for _ in 0..199 {
            s.check(&calm());
        }
        assert_eq!(s.check(&calm()).state, State::Balancing);
        s.disarm();
        assert_eq!(s.check(&calm()).state, State::Disabled);
    }

    #[test]
    fn limits_do_not_trip_with_the_output_off_but_sensors_do() {
        let mut s = Supervisor::new(SupervisorConfig::default(), 0.0185, 1e-3);
        let lying = Observation { q: 1.5, ..calm() };
        assert_eq!(s.check(&lying).state, State::Disabled);
        let bad = Observation {
            sensors_ok: false,
            ..calm()
        };
        for _ in 0..5 {
            s.check(&bad);
        }
        assert_eq!(s.state(), State::Fault);
        assert_eq!(fault::describe(s.faults()), "sensor failure");
    }
}
