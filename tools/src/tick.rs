//! A lockstep tick as the daemon would have published it, so that
//! experiments are recorded, exported and plotted like daemon runs.

use daq::LockstepTick;
use daq::ipc::{IPC_VERSION, TickState, flags};
use daq::supervisor::State;

/// The `TickState` of lockstep tick `t` (always balancing, output on).
pub fn from_lockstep(t: &LockstepTick) -> TickState {
    let o = &t.out;
    let mut f = flags::OUTPUT_ENABLED | flags::TRUTH_VALID;
    if o.voltage.saturated {
        f |= flags::SATURATED;
    }
    if o.zmp_measured.valid {
        f |= flags::ZMP_MEASURED_VALID;
    }
    TickState {
        version: IPC_VERSION,
        state: State::Balancing as u32,
        seq: t.tick + 1,
        time_ns: (t.time * 1e9).round() as u64,
        tick: t.tick,
        counts: i64::from(t.reading.counts),
        q: o.q,
        qd: o.qd,
        u: o.u,
        tau_hat: o.tau_hat,
        v_cmd: o.voltage.requested,
        v_applied: o.voltage.volts,
        pxc: o.zmp_computed.x,
        pxm: o.zmp_measured.x,
        pym: o.zmp_measured.y,
        cell_force: o.zmp_measured.forces,
        cell_raw: t.reading.cells,
        flags: f,
        truth_q: t.truth.q,
        truth_qd: t.truth.qd,
        truth_tau_p: t.truth.forces.tau_p,
        truth_zmp: t.truth.forces.zmp_x,
        ..TickState::default()
    }
}
