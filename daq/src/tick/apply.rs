//! The operator's commands, applied in the tick between the step and the
//! supervision (the simulated rig's own commands: `simulated.rs`).

use drivers::Rig;

use super::simulated::{clear_masses, place_mass, rig_on_plate};
use super::{COMMANDS_PER_TICK, Pending, TickCore};
use crate::daemon::commands::{Outcome, Request};
use daq_core::control::ControllerMode;
use daq_core::supervisor::{ArmRefusal, State};
use daq_ipc::command_kind;

impl TickCore {
    /// Applies `request` in this tick; an accepted one is counted in
    /// [`TickCore::applied`] for its event. At most [`COMMANDS_PER_TICK`]
    /// are taken a tick (the caller stops there).
    pub fn command(&mut self, rig: &mut dyn Rig, request: Request, pending: &Pending) -> Outcome {
        let kind = request.kind();
        let outcome = self.apply(rig, request, pending);
        if let Outcome::Accepted(_) = outcome {
            self.note_applied(kind);
        }
        outcome
    }

    /// A disarm from the stop socket, after the commands so that it wins
    /// over an arm in the same tick.
    pub fn socket_disarm(&mut self) {
        self.supervisor.disarm();
        self.note_applied(command_kind::DISARM);
    }

    fn note_applied(&mut self, kind: u32) {
        if self.n_applied < COMMANDS_PER_TICK + 1 {
            self.applied[self.n_applied] = kind;
            self.n_applied += 1;
        }
    }

    /// Arms at angle `q`, the observer restarted there.
    pub(super) fn arm(&mut self, q: f64) -> Outcome {
        match self.supervisor.arm(q) {
            Ok(()) => {
                self.stack.reset_observer(q);
                Outcome::Accepted("armed")
            }
            Err(e) => Outcome::Refused(match e {
                ArmRefusal::Faulted => "a fault is latched: clear it first",
                ArmRefusal::AlreadyArmed => "already armed",
                ArmRefusal::NotUpright => {
                    "the body is not upright (beyond the arm window): hold it upright; the mock: stand-up, then arm"
                }
            }),
        }
    }

    fn apply(&mut self, rig: &mut dyn Rig, request: Request, pending: &Pending) -> Outcome {
        match request {
            Request::Arm => self.arm(pending.out.q),
            Request::Disarm => {
                self.supervisor.disarm();
                Outcome::Accepted("disarmed: output off")
            }
            Request::ClearFault => self.clear_fault(rig),
            Request::ZeroEncoder => {
                if self.supervisor.state() == State::Disabled {
                    self.stack.zero_encoder();
                    Outcome::Accepted("encoder zeroed here")
                } else {
                    Outcome::Refused("zeroing is allowed only while disabled")
                }
            }
            Request::SetController(mode) => {
                self.config.control.mode = mode;
                self.stack.select(&self.config.control, mode);
                Outcome::Accepted(match mode {
                    ControllerMode::Joint => "joint controller",
                    ControllerMode::Operational => "operational controller",
                })
            }
            Request::SetCompensation(on) => {
                self.stack.set_compensation(on);
                Outcome::Accepted(if on {
                    "compensation on"
                } else {
                    "compensation off"
                })
            }
            Request::SetGains { mode, kp, kv } => self.set_gains(mode, kp, kv),
            Request::SetCalibration(calibration, hash) => {
                self.stack.set_calibration(calibration);
                self.calibration_hash = hash;
                Outcome::Accepted("calibration in force")
            }
            Request::Excite(on) => self.excite(on),
            Request::StartScenario(experiment) => self.scenario(rig, experiment),
            Request::PlaceMass(mass) => place_mass(rig, mass),
            Request::ClearMasses => clear_masses(rig),
            Request::RigOnPlate(on) => rig_on_plate(rig, on),
            Request::StandUp => self.stand_up(rig),
        }
    }

    fn clear_fault(&mut self, rig: &mut dyn Rig) -> Outcome {
        if !self.supervisor.clear_fault() {
            return Outcome::Refused("no fault is latched");
        }
        // The board's own latch goes with the operator's clear, never
        // without it.
        if rig.clear_fault().is_err() {
            return Outcome::Accepted(
                "fault cleared here, but the board could not be told (no link): a board trip stays until cleared again",
            );
        }
        Outcome::Accepted("fault cleared: disabled, arm to drive again")
    }

    fn set_gains(&mut self, mode: ControllerMode, kp: f64, kv: f64) -> Outcome {
        match mode {
            ControllerMode::Joint => {
                self.config.control.joint.kp = kp;
                self.config.control.joint.kv = kv;
            }
            ControllerMode::Operational => {
                self.config.control.operational.kp = kp;
                self.config.control.operational.kv = kv;
            }
        }
        if self.stack.controller().mode() == mode {
            self.stack.select(&self.config.control, mode);
        }
        Outcome::Accepted("gains set")
    }

    fn excite(&mut self, on: bool) -> Outcome {
        if !on {
            return if self.excitation.running() {
                self.excitation.stop();
                Outcome::Accepted("excitation ended")
            } else {
                Outcome::Refused("no excitation runs")
            };
        }
        if self.supervisor.state() != State::Balancing {
            Outcome::Refused("the excitation runs only while the rig balances: arm first")
        } else if self.excitation.running() {
            Outcome::Refused("the excitation already runs")
        } else {
            self.excitation.start();
            Outcome::Accepted(
                "excitation started: the [excitation] sequence on the voltage for its duration_s",
            )
        }
    }
}
