//! Soak: the daemon on the mock rig, timer pacing at 1 kHz on the real
//! clock, watched through a real subscriber: no fault, and every sample
//! arrives. The short soak runs by default (about 30 s); the long one runs
//! with `DAQ_SOAK_SECONDS=3600 cargo test --release -p tests --test soak --
//! --ignored --nocapture`.

use daq::config::PacingConfig;
use daq::daemon::RunSummary;
use tests::{assert_no_gap, daemon_config, run_and_collect};

fn soak(name: &str, seconds: f64) -> RunSummary {
    let mut config = daemon_config(name);
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 80;
    config.ipc.state_buffer = 8192;
    config.mock.disturbance = drivers::mock::DisturbanceConfig::E2;
    // CI runs on shared virtual machines whose hypervisor stalls every CPU
    // now and then: bench/soak.sh measured a 21 ms stall seen by daqd and
    // by cyclictest on the other CPU at the same moment. The lab default
    // (5 missed deadlines) would latch a timing fault for it; here the
    // threshold is the most the configuration allows, 50 ms, so that this
    // test says whether the daemon keeps time and every sample, not
    // whether the hypervisor did.
    config.supervisor.timing_fault_ticks = 50;
    let (states, summary) = run_and_collect(config, seconds);
    assert_no_gap(&states);
    let ticks = (seconds * 1000.0).round() as u64;
    assert_eq!(
        states.len() as u64,
        ticks + 1,
        "every tick and the final sample"
    );
    assert!(summary.faults.is_empty(), "faults: {:?}", summary.faults);
    assert!(states.iter().all(|s| s.faults == 0));
    assert!(summary.output_off);
    assert_eq!(summary.publish_failures, 0);
    println!(
        "soak {seconds} s: {} samples, 0 gaps; SCHED_FIFO {}\n{}",
        states.len(),
        summary.rt.fifo,
        summary.to_text()
    );
    summary
}

#[test]
fn short_real_time_soak_keeps_every_sample_without_a_fault() {
    soak("soak", 30.0);
}

#[test]
#[ignore = "an hour by default: set DAQ_SOAK_SECONDS and run with --ignored"]
fn long_real_time_soak() {
    let seconds = std::env::var("DAQ_SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3600.0);
    soak("long-soak", seconds);
}
