//! A lockstep tick as the daemon would have published it, so that
//! experiments are recorded, exported and plotted like daemon runs.

use daq::{Config, LockstepTick};
use daq_core::control::ControllerMode;
use daq_core::supervisor::State;
use daq_ipc::{IPC_VERSION, TickState, flags};

/// The `TickState` of lockstep tick `t` of a run of `config` (always
/// balancing, output on), with every flag the daemon would set
/// (docs/ipc.md, `TickState::flags`).
pub fn from_lockstep(t: &LockstepTick, config: &Config) -> TickState {
    let o = &t.out;
    let mut f = flags::OUTPUT_ENABLED | flags::TRUTH_VALID;
    if config.control.compensation {
        f |= flags::COMPENSATION;
    }
    if config.control.mode == ControllerMode::Operational {
        f |= flags::OPERATIONAL;
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_experiments_ticks_carry_its_controller_and_compensation_flags() {
        for (name, compensation, operational) in [
            ("e1", false, false),
            ("e2", true, false),
            ("e3", true, true),
        ] {
            let config = daq::experiment::find(name)
                .unwrap()
                .configure(&Config::default());
            let mut sim = daq::Lockstep::new(&config).unwrap();
            let mut first = None;
            sim.run(0.01, |t| {
                first.get_or_insert(from_lockstep(t, &config).flags);
            })
            .unwrap();
            let f = first.unwrap();
            assert_eq!(f & flags::COMPENSATION != 0, compensation, "{name}");
            assert_eq!(f & flags::OPERATIONAL != 0, operational, "{name}");
        }
    }
}
