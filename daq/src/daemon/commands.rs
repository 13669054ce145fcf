//! Commands: decoding and checking what arrives on the command service (on
//! the housekeeping thread), and applying it (on the loop's thread).
//!
//! What can be checked without the loop's state (unknown kinds, gains out of
//! bounds, bad names) is refused before it reaches the loop; what depends on
//! the state (arming needs the body upright) is decided in the tick. Reasons
//! are static strings, so the loop never formats or allocates. Nothing here
//! touches a file: a calibration file is named here and read elsewhere, off
//! the housekeeping thread (a FIFO or a slow disk must not hold it).

use std::path::PathBuf;

use crate::config::Config;
use crate::experiment::{Experiment, find};
use daq_core::calibration::CellCalibration;
use daq_core::check::readable;
use daq_core::control::ControllerMode;
use daq_ipc::{Command, IPC_VERSION, command_kind, command_text};

/// A checked command, ready for the loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// Arm.
    Arm,
    /// Disarm.
    Disarm,
    /// Clear a latched fault.
    ClearFault,
    /// Zero the encoder.
    ZeroEncoder,
    /// Choose the controller.
    SetController(ControllerMode),
    /// Compensation on or off.
    SetCompensation(bool),
    /// New gains for one controller.
    SetGains {
        /// Which controller.
        mode: ControllerMode,
        /// kp.
        kp: f64,
        /// kv.
        kv: f64,
    },
    /// Start a mock scenario (`None`: no disturbance).
    StartScenario(Option<Experiment>),
    /// A checked calibration and its hash, to put in force.
    SetCalibration(CellCalibration, u64),
    /// Mock: a test mass on the plate.
    PlaceMass(drivers::mock::PlateMass),
    /// Mock: every test mass off.
    ClearMasses,
    /// Mock: the rig on (true) or off the plate.
    RigOnPlate(bool),
    /// Mock: stand the fallen body up.
    StandUp,
    /// Start (true) or end (false) the identification excitation.
    Excite(bool),
}

impl Request {
    /// The [`command_kind`] this request came as (the `code` of the
    /// `COMMAND` event the loop publishes when it applies it).
    pub fn kind(&self) -> u32 {
        match self {
            Self::Arm => command_kind::ARM,
            Self::Disarm => command_kind::DISARM,
            Self::ClearFault => command_kind::CLEAR_FAULT,
            Self::ZeroEncoder => command_kind::ZERO_ENCODER,
            Self::SetController(_) => command_kind::SET_CONTROLLER,
            Self::SetCompensation(_) => command_kind::SET_COMPENSATION,
            Self::SetGains { .. } => command_kind::SET_GAINS,
            Self::StartScenario(_) => command_kind::START_SCENARIO,
            Self::SetCalibration(..) => command_kind::LOAD_CALIBRATION,
            Self::PlaceMass(_) => command_kind::PLACE_MASS,
            Self::ClearMasses => command_kind::CLEAR_MASSES,
            Self::StandUp => command_kind::STAND_UP,
            Self::RigOnPlate(_) => command_kind::RIG_ON_PLATE,
            Self::Excite(_) => command_kind::EXCITE,
        }
    }
}

/// A command that passed its checks.
#[derive(Debug, Clone, PartialEq)]
pub enum Checked {
    /// Ready for the loop.
    Ready(Request),
    /// A calibration file to read (off the housekeeping thread) and check
    /// before anything reaches the loop.
    ReadCalibration(PathBuf),
}

/// The loop's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Done, with what was done.
    Accepted(&'static str),
    /// Not done, with why.
    Refused(&'static str),
}

fn mode_of(a: f64) -> Result<ControllerMode, String> {
    match a {
        0.0 => Ok(ControllerMode::Joint),
        1.0 => Ok(ControllerMode::Operational),
        other => Err(format!(
            "controller must be 0 (joint) or 1 (operational), got {other}"
        )),
    }
}

fn within(name: &str, value: f64, [lo, hi]: [f64; 2]) -> Result<(), String> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(format!(
            "{name} = {} is outside its bounds [{}, {}] (config [control.bounds])",
            readable(value),
            readable(lo),
            readable(hi)
        ))
    }
}

/// Decodes and checks a command against the configuration; a refusal says
/// why.
pub fn check(command: &Command, config: &Config) -> Result<Checked, String> {
    if command.version != IPC_VERSION {
        return Err(format!(
            "payload version {} is not this daemon's {IPC_VERSION}",
            command.version
        ));
    }
    let b = &config.control.bounds;
    Ok(Checked::Ready(match command.kind {
        command_kind::ARM => Request::Arm,
        command_kind::DISARM => Request::Disarm,
        command_kind::CLEAR_FAULT => Request::ClearFault,
        command_kind::ZERO_ENCODER => Request::ZeroEncoder,
        command_kind::SET_CONTROLLER => Request::SetController(mode_of(command.a)?),
        command_kind::SET_COMPENSATION => match command.a {
            0.0 => Request::SetCompensation(false),
            1.0 => Request::SetCompensation(true),
            other => {
                return Err(format!(
                    "compensation must be 0 (off) or 1 (on), got {other}"
                ));
            }
        },
        command_kind::SET_GAINS => {
            let mode = mode_of(command.a)?;
            let (kp_bounds, kv_bounds) = match mode {
                ControllerMode::Joint => (b.joint_kp, b.joint_kv),
                ControllerMode::Operational => (b.operational_kp, b.operational_kv),
            };
            within("kp", command.b, kp_bounds)?;
            within("kv", command.c, kv_bounds)?;
            Request::SetGains {
                mode,
                kp: command.b,
                kv: command.c,
            }
        }
        command_kind::START_SCENARIO => {
            let name = command_text(command)?;
            match name.as_str() {
                "none" => Request::StartScenario(None),
                other => match find(other) {
                    Some(e) => Request::StartScenario(Some(e)),
                    None => {
                        return Err(format!(
                            "unknown scenario `{other}`: expected none, e1, e2 or e3"
                        ));
                    }
                },
            }
        }
        command_kind::LOAD_CALIBRATION => {
            let path = command_text(command)?;
            if path.is_empty() {
                return Err("load calibration: no file named".into());
            }
            if !path.starts_with('/') {
                return Err(format!(
                    "load calibration: `{path}` is not an absolute path (the daemon's working folder is not yours)"
                ));
            }
            return Ok(Checked::ReadCalibration(PathBuf::from(path)));
        }
        command_kind::PLACE_MASS => Request::PlaceMass(drivers::mock::PlateMass {
            kg: command.a,
            x: command.b,
            y: command.c,
        }),
        command_kind::CLEAR_MASSES => Request::ClearMasses,
        command_kind::STAND_UP => Request::StandUp,
        command_kind::RIG_ON_PLATE => match command.a {
            0.0 => Request::RigOnPlate(false),
            1.0 => Request::RigOnPlate(true),
            other => {
                return Err(format!(
                    "rig on plate must be 0 (off) or 1 (on), got {other}"
                ));
            }
        },
        command_kind::EXCITE => match command.a {
            0.0 => Request::Excite(false),
            1.0 => Request::Excite(true),
            other => {
                return Err(format!(
                    "excite must be 0 (end the excitation) or 1 (start it), got {other}"
                ));
            }
        },
        other => {
            return Err(format!(
                "unknown command kind {other}: expected 1 arm, 2 disarm, 3 clear-fault, 4 zero-encoder, \
                 5 controller, 6 compensation, 7 gains, 8 scenario, 9 calibration, 10 place mass, \
                 11 clear masses, 12 rig on plate, 13 stand up, 14 excite"
            ));
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_checked_command_keeps_its_kind_for_its_event() {
        let config = Config::default();
        let mut kinds = Vec::new();
        for kind in 1.. {
            let command = match kind {
                command_kind::SET_GAINS => Command::new(kind, 0.0, 0.05, 0.003),
                command_kind::START_SCENARIO => Command::with_text(kind, "e1").unwrap(),
                command_kind::LOAD_CALIBRATION => Command::with_text(kind, "/cal.toml").unwrap(),
                _ => Command::new(kind, 1.0, 0.0, 0.0),
            };
            match check(&command, &config) {
                Ok(Checked::Ready(request)) => kinds.push(request.kind()),
                // Read off the housekeeping thread, then put in force as a
                // calibration of that kind.
                Ok(Checked::ReadCalibration(_)) => {
                    kinds.push(Request::SetCalibration(CellCalibration::default(), 7).kind());
                }
                Err(e) if e.starts_with("unknown command kind") => break,
                Err(e) => panic!("kind {kind}: {e}"),
            }
        }
        assert!(kinds.len() >= 12, "{kinds:?}");
        assert_eq!(kinds, (1..=kinds.len() as u32).collect::<Vec<u32>>());
    }

    #[test]
    fn out_of_bounds_gains_and_unknown_kinds_are_refused_with_reasons() {
        let config = Config::default();
        let e = check(
            &Command::new(command_kind::SET_GAINS, 0.0, 5.0, 0.001),
            &config,
        )
        .unwrap_err();
        assert!(
            e.starts_with("kp = 5 is outside its bounds [0.005, 0.2]"),
            "{e}"
        );
        let e = check(
            &Command::new(command_kind::SET_GAINS, 0.0, 1e300, 0.001),
            &config,
        )
        .unwrap_err();
        assert!(e.starts_with("kp = 1e300 is outside"), "{e}");
        let e = check(&Command::new(99, 0.0, 0.0, 0.0), &config).unwrap_err();
        assert!(e.starts_with("unknown command kind 99"), "{e}");
        let e = check(
            &Command::with_text(command_kind::START_SCENARIO, "e9").unwrap(),
            &config,
        )
        .unwrap_err();
        assert!(e.contains("unknown scenario `e9`"), "{e}");
        assert_eq!(
            check(
                &Command::new(command_kind::SET_GAINS, 1.0, 40.0, 2.0),
                &config
            ),
            Ok(Checked::Ready(Request::SetGains {
                mode: ControllerMode::Operational,
                kp: 40.0,
                kv: 2.0
            }))
        );
        let e = check(
            &Command::with_text(command_kind::LOAD_CALIBRATION, "cal.toml").unwrap(),
            &config,
        )
        .unwrap_err();
        assert!(e.contains("not an absolute path"), "{e}");
    }
}
