//! The tick's phases in the order they run: read, board faults, step,
//! (commands: `apply.rs`), supervise, write.

use drivers::{BoardFaults, DriverError, Rig};
use rt_loop::TickInfo;

use super::{Pending, Start, TickCore, Written};
use daq_core::supervisor::{Observation, State, Verdict, fault};

impl TickCore {
    /// Reads the encoder and the cells; a failed read keeps the last good
    /// value and is counted. Returns whether every sensor read, and the
    /// last error when one did not.
    pub fn read(&mut self, rig: &mut dyn Rig) -> (bool, Option<DriverError>) {
        let mut error = None;
        match rig.read_counts() {
            Ok(c) => self.reading.counts = c,
            Err(e) => error = Some(e),
        }
        let mut cells = self.reading.cells;
        match rig.read_raw(&mut cells) {
            Ok(()) => self.reading.cells = cells,
            Err(e) => error = Some(e),
        }
        if error.is_some() {
            self.sensor_errors += 1;
        }
        (error.is_none(), error)
    }

    /// A fault the board reported of itself (latched by the driver until
    /// clear-fault) trips now: the output is off in this very tick.
    pub fn board_faults(&mut self, rig: &dyn Rig) {
        let board = rig.board_faults();
        if !board.is_empty() {
            self.supervisor
                .trip_external(fault::from_board(board), board, self.seq + 1);
        }
    }

    /// Steps the control stack over this tick's readings; in the first
    /// tick, arms as [`Start`] says. The commands come after it.
    pub fn step(&mut self, sensors_ok: bool) -> Pending {
        self.n_applied = 0;
        let pending = Pending {
            out: self.stack.step(&self.reading),
            sensors_ok,
        };
        if self.seq == 0 {
            match self.start {
                Start::Configured if self.config.supervisor.arm_at_start => {
                    let _ = self.arm(pending.out.q);
                }
                Start::Configured => {}
                Start::Balancing => {
                    let _ = self.supervisor.arm(pending.out.q);
                }
            }
        }
        pending
    }

    /// The supervisor's checks over this tick.
    pub fn supervise(&mut self, info: &TickInfo, pending: &Pending) -> Verdict {
        let out = &pending.out;
        self.missing_streak = if info.sample_missing {
            self.missing_streak + 1
        } else {
            0
        };
        let finite = [
            out.u,
            out.tau_hat,
            out.voltage.volts,
            out.voltage.requested,
            out.zmp_computed.x,
        ]
        .iter()
        .all(|v| v.is_finite());
        let observation = Observation {
            q: out.q,
            qd: out.qd,
            values_finite: finite,
            sensors_ok: pending.sensors_ok,
            // Deadlines missed in a row: overruns, the ticks one overrun
            // skipped, or device samples that did not come.
            consecutive_overruns: info
                .consecutive_overruns
                .max(info.skipped.min(u64::from(u32::MAX)) as u32)
                .max(self.missing_streak),
            zmp_x: out.zmp_measured.valid.then_some(out.zmp_measured.x),
            control_refused: out.control_error.is_some(),
            stall_ns: info.latency_ns.max(info.last_work_ns),
            seq: self.seq + 1,
        };
        let verdict = self.supervisor.check(&observation);
        // The excitation: only while balancing (a fault, a disarm, the ramp
        // of a new arm end it, and nothing starts it again but a command or,
        // once, `at_start`), added to Eq. 14's voltage within the limit.
        if verdict.state == State::Balancing {
            if self.config.excitation.at_start && !self.excitation.ever_started() {
                self.excitation.start();
            }
        } else {
            self.excitation.stop();
        }
        verdict
    }

    /// Writes the voltage, or keeps the output off.
    pub fn write(&mut self, rig: &mut dyn Rig, verdict: Verdict, pending: &mut Pending) -> Written {
        let excite = self.excitation.volts();
        let out = &mut pending.out;
        if !verdict.state.drives() {
            let _ = rig.disable();
            self.stack.override_applied(out, None);
            return Written {
                enabled: false,
                excite,
            };
        }
        let v_max = self.config.control.v_max;
        let volts = (out.voltage.volts * verdict.scale + excite).clamp(-v_max, v_max);
        out.voltage.saturated |= excite != 0.0 && volts.abs() == v_max;
        match rig.set_voltage(volts) {
            Ok(applied) => {
                if applied != out.voltage.volts {
                    self.stack.override_applied(out, Some(applied));
                }
                Written {
                    enabled: true,
                    excite,
                }
            }
            Err(_) => {
                self.supervisor
                    .trip_external(fault::OUTPUT, BoardFaults::NONE, self.seq + 1);
                let _ = rig.disable();
                self.stack.override_applied(out, None);
                Written {
                    enabled: false,
                    excite,
                }
            }
        }
    }
}
