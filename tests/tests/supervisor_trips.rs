//! Every supervisor trip on the daemon, each provoked by a mock fault
//! scenario and watched through a real iceoryx2 subscriber: the applied
//! voltage is zero in the very tick the fault is detected, the output is
//! off, and the fault stays latched for the rest of the run.
//!
//! (The non-finite trip has no mock path, since every sensor delivers
//! integers; the supervisor's unit tests cover it.)

use daq::Config;
use daq::config::PacingConfig;
use daq_core::control::ControllerMode;
use daq_core::supervisor::{State, fault};
use daq_ipc::flags;
use drivers::mock::{DisturbanceConfig, FaultConfig};
use tests::{assert_no_gap, daemon_config, run_and_collect};

fn assert_trip(name: &str, bit: u32, duration_s: f64, configure: impl FnOnce(&mut Config)) {
    let mut config = daemon_config(name);
    configure(&mut config);
    let (states, summary) = run_and_collect(config, duration_s);
    assert_no_gap(&states);
    let first = states
        .iter()
        .position(|s| s.faults != 0)
        .unwrap_or_else(|| panic!("{name}: no fault in {} samples", states.len()));
    let at = &states[first];
    assert_ne!(
        at.faults & bit,
        0,
        "{name}: tripped {} instead",
        fault::describe(at.faults)
    );
    assert!(first > 100, "{name}: tripped too early, at sample {first}");
    assert_ne!(
        states[first - 1].flags & flags::OUTPUT_ENABLED,
        0,
        "{name}: was driving before"
    );
    for s in &states[first..] {
        assert_eq!(
            State::from_code(s.state),
            Some(State::Fault),
            "{name}: latched at seq {}",
            s.seq
        );
        assert_eq!(s.v_applied, 0.0, "{name}: voltage at seq {}", s.seq);
        assert_eq!(
            s.flags & flags::OUTPUT_ENABLED,
            0,
            "{name}: output at seq {}",
            s.seq
        );
        assert_ne!(s.faults & bit, 0);
    }
    assert_ne!(summary.fault_bits & bit, 0);
    assert!(summary.output_off);
}

#[test]
fn angle_limit_trips_when_a_push_overwhelms_the_motor() {
    assert_trip("angle", fault::ANGLE, 3.0, |c| {
        c.mock.disturbance = DisturbanceConfig::Step {
            start_s: 1.0,
            torque_nm: 0.2,
            end_s: f64::INFINITY,
        };
    });
}

#[test]
fn rate_limit_trips_on_an_encoder_glitch() {
    assert_trip("rate", fault::RATE, 3.0, |c| {
        c.mock.fault = FaultConfig::EncoderGlitch {
            start_s: 1.0,
            counts: 100,
        };
    });
}

#[test]
fn sensor_failure_trips_after_its_tick_count() {
    assert_trip("sensor", fault::SENSOR, 3.0, |c| {
        c.mock.fault = FaultConfig::EncoderDropout {
            start_s: 1.0,
            duration_s: 0.5,
        };
    });
}

#[test]
fn output_failure_trips_when_the_bridge_refuses() {
    assert_trip("output", fault::OUTPUT, 3.0, |c| {
        c.mock.fault = FaultConfig::OutputRefusal { start_s: 1.0 };
    });
}

#[test]
fn zmp_outside_the_support_polygon_trips_after_its_tick_count() {
    assert_trip("zmp", fault::ZMP, 3.0, |c| {
        c.mock.fault = FaultConfig::CellStuck {
            start_s: 1.0,
            cell: 0,
            counts: 30_000,
        };
    });
}

#[test]
fn controller_out_of_its_domain_trips() {
    assert_trip("domain", fault::CONTROL, 3.0, |c| {
        c.control.mode = ControllerMode::Operational;
        c.control.operational.q_limit_deg = 10.0;
        c.supervisor.q_limit_deg = 60.0;
        c.mock.disturbance = DisturbanceConfig::Step {
            start_s: 1.0,
            torque_nm: 0.2,
            end_s: f64::INFINITY,
        };
    });
}

#[test]
fn timing_fault_trips_when_the_device_stalls() {
    assert_trip("timing", fault::TIMING, 2.0, |c| {
        c.loop_.pacing = PacingConfig::Timer;
        // Real time where the machine grants it, so that only the stall
        // counts; a deadline run of 20 missed ticks is the fault.
        c.loop_.priority = 80;
        c.supervisor.timing_fault_ticks = 20;
        c.mock.fault = FaultConfig::Stall {
            start_s: 1.0,
            duration_ms: 100.0,
        };
    });
}
