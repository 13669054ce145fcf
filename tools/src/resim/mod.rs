//! Re-simulation: a record's per-tick inputs stepped through the daemon's
//! own tick ([`daq::tick::TickCore`]: the control stack, the supervisor and
//! the excitation) with a [`rig::ReplayRig`] in place of the rig. With the
//! record's own configuration every tick's outputs come out bit for bit
//! (or the first tick and field that differ are named); with another, the
//! same recorded sensors show what that configuration would have computed
//! (open loop: the sensors do not answer the new output).

mod compare;
mod inputs;
mod rig;

use daq::daemon::commands::Request;
use daq::tick::TickCore;
use daq::tick::TickInfo;
use daq_core::control::ControllerMode;
use daq_core::supervisor::warning;
use daq_ipc::{TickState, command_kind, flags};

pub use compare::{Difference, first_difference};
pub use inputs::{Inputs, ResimError, gather};
pub use rig::{Played, ReplayRig};

/// Steps `inputs` through the tick; `faithful` plays the driver's applied
/// voltage back (the record's own configuration). Returns the ticks as
/// the tick computed them, one per recorded tick.
pub fn resimulate(inputs: &Inputs, faithful: bool) -> Vec<TickState> {
    let hash = inputs.ticks.first().map_or(0, |t| t.calibration_hash);
    let mut core = TickCore::new(inputs.config.clone(), inputs.start, hash);
    let mut rig = ReplayRig::new(faithful);
    let mut streak = 0u32;
    let mut out = Vec::with_capacity(inputs.ticks.len());
    for recorded in &inputs.ticks {
        let seq = recorded.seq;
        rig.load(Played {
            tick: *recorded,
            board: inputs.board.get(&seq).copied().unwrap_or_default(),
            write_fails: inputs.write_fails.contains(&seq),
        });
        // A tick that skipped deadlines follows one that overran; the
        // executor counts the overruns in a row the same way.
        streak = if recorded.skipped > 0 { streak + 1 } else { 0 };
        // A missing device sample is carried by the one trace it leaves:
        // the overrun warning of a tick that skipped nothing.
        let sample_missing = recorded.warnings & warning::OVERRUN != 0 && recorded.skipped == 0;
        let info = TickInfo {
            index: recorded.tick,
            deadline_ns: recorded.time_ns,
            latency_ns: u64::from(recorded.wake_latency_ns),
            skipped: u64::from(recorded.skipped),
            consecutive_overruns: streak,
            sample_missing,
            last_work_ns: u64::from(recorded.work_ns),
        };
        let (sensors_ok, _) = core.read(&mut rig);
        core.board_faults(&rig);
        let mut pending = core.step(sensors_ok);
        for &kind in inputs.commands.get(&seq).map_or(&[][..], Vec::as_slice) {
            for request in requests(kind, recorded, &core) {
                let _ = core.command(&mut rig, request, &pending);
            }
        }
        let verdict = core.supervise(&info, &pending);
        let written = core.write(&mut rig, verdict, &mut pending);
        let recorder_failed = recorded.flags & flags::RECORDER_FAILED != 0;
        let state = core.state(
            &rig,
            &info,
            recorded.time_ns,
            &pending,
            written,
            recorder_failed,
        );
        out.push(state);
    }
    out
}

/// The requests an applied command of `kind` made, its parameters read
/// back from the tick it took effect in (`recorded`: its flags after it)
/// and the tick's own state (`core`). The simulated rig's own commands
/// (masses, lifting, standing up) acted on the rig only, whose sensors the
/// record already holds: none.
fn requests(kind: u32, recorded: &TickState, core: &TickCore) -> Vec<Request> {
    let compensation = recorded.flags & flags::COMPENSATION != 0;
    let mode = if recorded.flags & flags::OPERATIONAL != 0 {
        ControllerMode::Operational
    } else {
        ControllerMode::Joint
    };
    match kind {
        command_kind::ARM => vec![Request::Arm],
        command_kind::DISARM => vec![Request::Disarm],
        command_kind::CLEAR_FAULT => vec![Request::ClearFault],
        command_kind::ZERO_ENCODER => vec![Request::ZeroEncoder],
        command_kind::SET_CONTROLLER => vec![Request::SetController(mode)],
        command_kind::SET_COMPENSATION => vec![Request::SetCompensation(compensation)],
        // A scenario sets the controller and the compensation it names
        // (the disturbance is the rig's).
        command_kind::START_SCENARIO if core.stack().controller().mode() != mode => vec![
            Request::SetController(mode),
            Request::SetCompensation(compensation),
        ],
        command_kind::START_SCENARIO => vec![Request::SetCompensation(compensation)],
        // Accepted only to start one when none runs, or to end one that does.
        command_kind::EXCITE => vec![Request::Excite(!core.excitation_running())],
        _ => Vec::new(),
    }
}
