//! An excitation run on the simulated rig, recorded: the daemon itself (its
//! loop, supervisor and excitation, `daqd --pacing lockstep --record`) in
//! this process, so that the comparison and the tests identify from the
//! very record an operator's run gives.

use std::path::Path;

use daq::Config;
use daq::config::PacingConfig;
use daq::daemon::RunOptions;
use daq_record::{LogOptions, Split};
use drivers::mock::{DisturbanceConfig, PlantParams};

/// Seconds the rig balances before the excitation starts and after it ends.
pub const SETTLE_S: f64 = 1.0;

/// The configuration of an excitation run on a mock whose truth is
/// `plant`: lockstep, armed at start, the excitation started once on the
/// first balancing tick, no disturbance, on IPC prefix `prefix`.
pub fn excitation_config(plant: PlantParams, seed: u64, prefix: &str) -> Config {
    let mut c = Config::default();
    c.loop_.pacing = PacingConfig::Lockstep;
    c.loop_.lock_memory = false;
    c.supervisor.arm_at_start = true;
    c.mock.plant = plant;
    c.mock.seed = seed;
    c.mock.disturbance = DisturbanceConfig::None;
    c.excitation.at_start = true;
    c.excitation.seed = seed;
    c.ipc.prefix = prefix.to_owned();
    c
}

/// Runs `config` in lockstep for its excitation's duration and
/// [`SETTLE_S`] more, recording every tick to `path` (a new file).
pub fn record_run(config: Config, path: &Path) -> Result<(), String> {
    let buffer = config.ipc.state_buffer;
    let duration = config.excitation.duration_s + config.supervisor.ramp_s + SETTLE_S;
    let options = RunOptions {
        duration_s: Some(duration),
        status_lines: false,
        wait_for_subscribers: 0,
        stop: None,
        record: Some(LogOptions {
            path: path.to_path_buf(),
            split: Split::default(),
            buffer,
            duration: None,
        }),
        calibration: None,
    };
    let summary = daq::daemon::run(config, &options, |_| {}).map_err(|e| e.to_string())?;
    if summary.fault_bits != 0 {
        return Err(format!(
            "the excitation run latched a fault ({}): lower [excitation] amplitude_v",
            summary.faults.join(", ")
        ));
    }
    if let Some(e) = summary.record_error {
        return Err(format!("the record failed: {e}"));
    }
    Ok(())
}
