//! The daemon through its iceoryx2 services: every tick arrives, in order,
//! with the values of the lockstep physics; the command service checks and
//! answers every command.

use std::time::{Duration, Instant};

use daq::config::PacingConfig;
use daq_core::supervisor::State;
use daq_ipc::{self as ipc, Command, Reply, command_kind, flags};
use drivers::mock::DisturbanceConfig;
use tests::{Daemon, assert_no_gap, daemon_config, run_and_collect, run_lockstep};

#[test]
fn lockstep_daemon_publishes_every_tick_with_the_lockstep_physics() {
    let mut config = daemon_config("physics");
    config.mock.disturbance = DisturbanceConfig::E2;
    let (states, summary) = run_and_collect(config.clone(), 5.0);
    // 5000 ticks, then the final sample that shows the output off.
    assert_eq!(states.len(), 5001);
    assert_no_gap(&states);
    assert_eq!(summary.ticks, 5000);
    assert_eq!(summary.publish_failures, 0);
    let expected = run_lockstep(&config, 5.0);
    for (s, e) in states.iter().zip(&expected) {
        assert_eq!(s.time_ns, e.tick * 1_000_000);
        assert_eq!(s.q, e.out.q, "tick {}", e.tick);
        assert_eq!(s.qd, e.out.qd, "tick {}", e.tick);
        assert_eq!(s.v_applied, e.out.voltage.volts, "tick {}", e.tick);
        assert_eq!(s.tau_hat, e.out.tau_hat, "tick {}", e.tick);
        assert_eq!(s.pxc, e.out.zmp_computed.x, "tick {}", e.tick);
        assert_eq!(
            s.pxm.to_bits(),
            e.out.zmp_measured.x.to_bits(),
            "tick {}",
            e.tick
        );
        assert_eq!(s.cell_raw, e.reading.cells);
        assert_eq!(s.truth_q, e.truth.q);
        assert_eq!(State::from_code(s.state), Some(State::Balancing));
        assert_ne!(s.flags & flags::OUTPUT_ENABLED, 0);
    }
    let last = states.last().unwrap();
    assert_eq!(
        last.flags & flags::OUTPUT_ENABLED,
        0,
        "the last sample shows the output off"
    );
    assert_eq!(last.v_applied, 0.0);
    assert!(summary.output_off);
}

/// A subscriber is counted when it opens its port but receives only once
/// it has attached to the publisher's connection (at its first
/// `receive`). A lockstep daemon that waited for it fills its buffer before
/// then; iceoryx2 drops what does not fit for a receiver not yet attached
/// (a dead one looks the same), so the publisher sends again what reached
/// no one. This subscriber sleeps 1.5 s, long past its 1024-sample buffer,
/// before it reads at all.
#[test]
fn a_lockstep_subscriber_that_reads_late_still_gets_every_tick() {
    let mut config = daemon_config("late-reader");
    config.ipc.state_buffer = 1024;
    let node = ipc::node(&config.ipc, "late_reader").unwrap();
    let subscriber = ipc::open_state_subscriber(&node, &config.ipc, 1024).unwrap();
    let daemon = Daemon::start(config, 3.0);
    std::thread::sleep(Duration::from_millis(1500));
    let (states, summary) = daemon.collect(&subscriber);
    assert_eq!(states.len(), 3001, "every tick and the final sample");
    assert_no_gap(&states);
    assert_eq!(summary.publish_failures, 0);
}

fn ask(client: &ipc::CommandClient, command: Command) -> Reply {
    ipc::request(client, command, Duration::from_secs(2)).expect("the daemon answers")
}

#[test]
fn command_service_refuses_with_reasons_and_arms_and_disarms() {
    let mut config = daemon_config("commands");
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 0;
    // A shared test machine may stall a normal-priority thread: that is not
    // what this test is about.
    config.supervisor.timing_fault_ticks = 50;
    let ipc_config = config.ipc.clone();
    let daemon = Daemon::start(config, 30.0);
    let node = ipc::node(&ipc_config, "test_client").unwrap();
    let client = ipc::command_client(&node, &ipc_config).unwrap();
    // Wait for the server.
    let deadline = Instant::now() + Duration::from_secs(10);
    let first = loop {
        match ipc::request(
            &client,
            Command::new(command_kind::CLEAR_FAULT, 0.0, 0.0, 0.0),
            Duration::from_millis(200),
        ) {
            Ok(reply) => break reply,
            Err(e) if Instant::now() > deadline => panic!("no daemon: {e}"),
            Err(_) => {}
        }
    };
    assert_eq!(
        (first.accepted, first.reason().as_str()),
        (0, "no fault is latched"),
        "faults {:#x}",
        first.faults
    );

    let r = ask(
        &client,
        Command::new(command_kind::SET_GAINS, 0.0, 0.5, 0.001),
    );
    assert_eq!(r.accepted, 0);
    assert!(
        r.reason()
            .starts_with("kp = 0.5 is outside its bounds [0.005, 0.2]"),
        "{}",
        r.reason()
    );
    assert_eq!(
        State::from_code(r.state),
        Some(State::Balancing),
        "a refusal reports the state"
    );
    let r = ask(
        &client,
        Command::new(command_kind::SET_GAINS, 1.0, 40.0, 50.0),
    );
    assert_eq!(r.accepted, 0);
    assert!(
        r.reason().starts_with("kv = 50 is outside"),
        "{}",
        r.reason()
    );
    let r = ask(&client, Command::new(42, 0.0, 0.0, 0.0));
    assert_eq!(r.accepted, 0);
    assert!(
        r.reason().starts_with("unknown command kind 42"),
        "{}",
        r.reason()
    );
    let r = ask(
        &client,
        Command::with_text(command_kind::START_SCENARIO, "e7").expect("a short name"),
    );
    assert!(
        r.reason().contains("unknown scenario `e7`"),
        "{}",
        r.reason()
    );
    let r = ask(
        &client,
        Command::new(command_kind::ZERO_ENCODER, 0.0, 0.0, 0.0),
    );
    assert_eq!(
        (r.accepted, r.reason().as_str()),
        (0, "zeroing is allowed only while disabled")
    );
    let r = ask(
        &client,
        Command::new(command_kind::SET_GAINS, 0.0, 0.05, 0.003),
    );
    assert_eq!((r.accepted, r.reason().as_str()), (1, "gains set"));

    let r = ask(&client, Command::new(command_kind::DISARM, 0.0, 0.0, 0.0));
    assert_eq!(r.accepted, 1);
    assert_eq!(State::from_code(r.state), Some(State::Disabled));
    let r = ask(&client, Command::new(command_kind::ARM, 0.0, 0.0, 0.0));
    assert_eq!((r.accepted, r.reason().as_str()), (1, "armed"));
    assert!(matches!(
        State::from_code(r.state),
        Some(State::Armed | State::Balancing)
    ));
    let r = ask(&client, Command::new(command_kind::ARM, 0.0, 0.0, 0.0));
    assert_eq!((r.accepted, r.reason().as_str()), (0, "already armed"));
    daemon.stop();
    let summary = daemon.join();
    assert_eq!(summary.stopped_by, "signal");
    assert!(summary.output_off);
}
