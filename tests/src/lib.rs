//! Workspace-level integration tests: the tests live in `tests/`; this
//! library holds what several of them share.

use daq::{Config, Lockstep, LockstepTick};

/// Runs `config` in lockstep for `seconds` and returns every tick.
pub fn run_lockstep(config: &Config, seconds: f64) -> Vec<LockstepTick> {
    let mut sim = Lockstep::new(config).expect("valid config");
    let mut ticks = Vec::with_capacity((seconds * config.loop_.rate_hz) as usize + 1);
    sim.run(seconds, |t| ticks.push(*t))
        .expect("the mock does not fail");
    ticks
}

/// Mean of `f` over the ticks at or after `from` seconds.
pub fn mean_after(ticks: &[LockstepTick], from: f64, f: impl Fn(&LockstepTick) -> f64) -> f64 {
    let tail: Vec<f64> = ticks.iter().filter(|t| t.time >= from).map(f).collect();
    tail.iter().sum::<f64>() / tail.len() as f64
}
