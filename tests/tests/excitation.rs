//! The identification excitation in the running daemon (docs/ipc.md C4):
//! refused unless the rig balances, added to Eq. 14's voltage with its
//! amplitude on exactly the ticks flagged `EXCITED`, ended by a disarm and
//! not restarted by the next arm, the supervisor's limits in force.

use std::thread;
use std::time::{Duration, Instant};

use daq::config::PacingConfig;
use daq_ipc::{self as ipc, Command, Reply, command_kind, flags};
use tests::{Daemon, daemon_config};

fn ask(client: &ipc::CommandClient, kind: u32, a: f64) -> Reply {
    ipc::request(
        client,
        Command::new(kind, a, 0.0, 0.0),
        Duration::from_secs(2),
    )
    .expect("the daemon answers")
}

#[test]
fn the_excitation_runs_only_while_balancing_flagged_and_a_disarm_ends_it() {
    let mut config = daemon_config("excite");
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 0;
    // A shared test machine may stall a normal-priority thread: that is not
    // what this test is about.
    config.supervisor.timing_fault_ticks = 500;
    let amplitude = config.excitation.amplitude_v;
    let ipc_config = config.ipc.clone();
    let node = ipc::node(&ipc_config, "excite_sub").unwrap();
    let subscriber = ipc::open_state_subscriber(&node, &ipc_config, ipc_config.state_buffer)
        .expect("subscriber");
    let daemon = Daemon::start(config, 6.0);
    let commands = thread::spawn(move || {
        let node = ipc::node(&ipc_config, "excite_client").unwrap();
        let client = ipc::command_client(&node, &ipc_config).unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        while ipc::request(
            &client,
            Command::new(command_kind::CLEAR_FAULT, 0.0, 0.0, 0.0),
            Duration::from_millis(200),
        )
        .is_err()
        {
            assert!(Instant::now() < deadline, "no daemon");
        }
        let mut replies = vec![ask(&client, command_kind::DISARM, 0.0)];
        replies.push(ask(&client, command_kind::EXCITE, 1.0));
        replies.push(ask(&client, command_kind::EXCITE, 0.0));
        replies.push(ask(&client, command_kind::ARM, 0.0));
        thread::sleep(Duration::from_millis(300));
        replies.push(ask(&client, command_kind::EXCITE, 1.0));
        replies.push(ask(&client, command_kind::EXCITE, 1.0));
        thread::sleep(Duration::from_millis(1000));
        replies.push(ask(&client, command_kind::DISARM, 0.0));
        replies.push(ask(&client, command_kind::ARM, 0.0));
        thread::sleep(Duration::from_millis(500));
        replies
    });
    let (states, summary) = daemon.collect(&subscriber);
    let replies: Vec<(u32, String)> = commands
        .join()
        .unwrap()
        .iter()
        .map(|r| (r.accepted, r.reason()))
        .collect();
    assert_eq!(
        replies,
        [
            (1, "disarmed: output off".to_owned()),
            (
                0,
                "the excitation runs only while the rig balances: arm first".to_owned()
            ),
            (0, "no excitation runs".to_owned()),
            (1, "armed".to_owned()),
            (
                1,
                "excitation started: the [excitation] sequence on the voltage for its duration_s"
                    .to_owned()
            ),
            (0, "the excitation already runs".to_owned()),
            (1, "disarmed: output off".to_owned()),
            (1, "armed".to_owned()),
        ]
    );
    assert_eq!(summary.fault_bits, 0, "{:?}", summary.faults);
    let excited: Vec<_> = states
        .iter()
        .filter(|t| t.flags & flags::EXCITED != 0)
        .collect();
    // About the second between the start and the disarm, in one stretch.
    println!("{} excited ticks of {}", excited.len(), states.len());
    assert!(excited.len() > 500, "{} excited ticks", excited.len());
    let (first, last) = (excited[0].seq, excited[excited.len() - 1].seq);
    assert_eq!(last - first + 1, excited.len() as u64, "one stretch");
    for t in &excited {
        assert_ne!(t.flags & flags::OUTPUT_ENABLED, 0);
        if t.flags & flags::SATURATED == 0 {
            let added = (t.v_applied - t.v_cmd).abs();
            assert!(
                (added - amplitude).abs() < 1e-9,
                "seq {}: {added} V added",
                t.seq
            );
        }
    }
    // Elsewhere the voltage is Eq. 14's own, and nothing restarted the
    // excitation after the disarm and the new arm.
    for t in states.iter().filter(|t| t.flags & flags::EXCITED == 0) {
        if t.flags & flags::OUTPUT_ENABLED != 0 && t.flags & flags::SATURATED == 0 {
            assert_eq!(t.v_applied, t.v_cmd, "seq {}", t.seq);
        }
    }
    let after = states.iter().filter(|t| t.seq > last).count();
    assert!(after > 500, "{after} ticks after the excitation");
}
