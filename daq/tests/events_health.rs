//! docs/ipc.md's rules for the events and the health reports, against the
//! daemon's own task and publisher: a `COMMAND` event for every command
//! applied (E3), the fault event on a clear (E2), the stop codes (E4), the
//! raw count after zero-encoder (C3), health by the loop's clock (H1) and
//! its tick count against its histogram (H2).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread;
use std::time::Duration;

use daq::Config;
use daq::config::PacingConfig;
use daq::daemon::commands::{Outcome, Request};
use daq::daemon::task::{RigTask, Shared, TaskOutput, TaskParts};
use daq::daemon::{build_rig, executor_config, relay};
use daq_core::control::ControllerMode;
use daq_core::supervisor::fault;
use daq_ipc::{
    self as ipc, Event, Health, IpcConfig, TickState, command_kind, event_kind, stop_code,
};
use drivers::mock::FaultConfig;
use rt_loop::{Flow, LoopStats, Periodic, TickInfo};

/// What the test does at a tick (counted from 0, before the task's tick).
#[derive(Debug, Clone)]
enum Action {
    /// A command, as the housekeeping thread queues it.
    Command(Request),
    /// A disarm on the stop socket, as its thread counts it.
    StopSocketDisarm,
    /// The stop flag, as SIGTERM sets it.
    Stop,
    /// A bug in the loop.
    Panic,
}

/// The daemon's task, driven by a script.
struct Scripted {
    task: RigTask,
    shared: Arc<Shared>,
    script: Vec<(u64, Action)>,
    ticks: u64,
    /// Each command's tick and outcome.
    outcomes: Vec<(u64, Outcome)>,
}

impl Periodic for Scripted {
    type Output = (TaskOutput, Vec<(u64, Outcome)>);

    fn tick(&mut self, info: &TickInfo, stats: &LoopStats) -> Flow {
        for (at, action) in &self.script {
            if *at != self.ticks {
                continue;
            }
            match action {
                Action::Command(request) => {
                    assert!(self.shared.commands.push((*at, request.clone())).is_ok());
                }
                Action::StopSocketDisarm => {
                    self.shared.disarm_requests.fetch_add(1, Ordering::AcqRel);
                }
                Action::Stop => self.shared.stop.store(true, Ordering::Relaxed),
                Action::Panic => panic!("a bug in the loop (the test's)"),
            }
        }
        self.ticks += 1;
        let flow = self.task.tick(info, stats);
        while let Some((token, outcome, _, _)) = self.shared.outcomes.pop() {
            self.outcomes.push((token, outcome));
        }
        flow
    }

    fn wait_for_sample(&mut self, timeout_ns: u64) -> rt_loop::DeviceWait {
        self.task.wait_for_sample(timeout_ns)
    }

    fn finish(self, stats: &LoopStats) -> Self::Output {
        (self.task.finish(stats), self.outcomes)
    }
}

/// What a subscriber to every service received during a run.
#[derive(Debug, Default)]
struct Seen {
    states: Vec<TickState>,
    events: Vec<Event>,
    health: Vec<Health>,
}

/// Subscribes to state, events and health (on its own thread, reading as
/// they come), then says it is ready; reads until `done` is set, then once
/// more.
fn subscribe(config: IpcConfig, ready: mpsc::Sender<()>, done: Arc<AtomicBool>) -> Seen {
    let node = ipc::node(&config, "events_health_test").unwrap();
    let events = ipc::open_events_subscriber(&node, &config).unwrap();
    let health = ipc::open_health_subscriber(&node, &config).unwrap();
    let state = ipc::open_state_subscriber(&node, &config, config.state_buffer).unwrap();
    ready.send(()).unwrap();
    let mut seen = Seen::default();
    loop {
        let last_round = done.load(Ordering::Acquire);
        while let Some(s) = state.receive().unwrap() {
            seen.states.push(*s.payload());
        }
        while let Some(e) = events.receive().unwrap() {
            seen.events.push(*e.payload());
        }
        while let Some(h) = health.receive().unwrap() {
            seen.health.push(*h.payload());
        }
        if last_round {
            return seen;
        }
        thread::sleep(Duration::from_millis(1));
    }
}

/// The result of one scripted run: what the subscriber saw, and the task's
/// output with each command's outcome (none when the loop panicked).
struct Run {
    seen: Seen,
    output: Option<(TaskOutput, Vec<(u64, Outcome)>)>,
}

/// Runs the daemon's task on `config` for `seconds` with `script`, and a
/// subscriber on every service. In lockstep the publisher is lossless (the
/// subscriber is waited for), as with `daqd --wait-for-subscribers 1`.
fn run(config: &Config, seconds: f64, script: Vec<(u64, Action)>) -> Run {
    let done = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = mpsc::channel();
    let reader = {
        let (ipc, done) = (config.ipc.clone(), Arc::clone(&done));
        thread::spawn(move || subscribe(ipc, ready_tx, done))
    };
    ready_rx.recv().unwrap();
    let lockstep = config.loop_.pacing == PacingConfig::Lockstep;
    let (relay, publisher) =
        relay::start(&config.ipc, usize::from(lockstep), None, lockstep).unwrap();
    let shared = Arc::new(Shared::new());
    let task = RigTask::new(
        TaskParts {
            rig: build_rig(config).unwrap(),
            config: config.clone(),
            relay,
            shared: Arc::clone(&shared),
            duration_s: Some(seconds),
            calibration_hash: 0,
            recorder_failure: None,
        },
        0,
    );
    let scripted = Scripted {
        task,
        shared,
        script,
        ticks: 0,
        outcomes: Vec::new(),
    };
    let executor = executor_config(config);
    let output = thread::spawn(move || rt_loop::run(&executor, scripted).output)
        .join()
        .ok();
    let report = publisher.finish();
    done.store(true, Ordering::Release);
    let seen = reader.join().unwrap();
    eprintln!(
        "publisher: {report:?}; seen {} ticks, {} events, {} health reports",
        seen.states.len(),
        seen.events.len(),
        seen.health.len()
    );
    Run { seen, output }
}

fn config(test: &str, pacing: PacingConfig) -> Config {
    let mut c = Config::default();
    c.loop_.pacing = pacing;
    c.loop_.priority = 0;
    c.loop_.lock_memory = false;
    c.supervisor.ramp_s = 0.0;
    c.ipc.prefix = format!("test-{}-{test}/", std::process::id());
    c.ipc.state_buffer = 32_768;
    c
}

/// Every tick from 1 on, in order.
fn assert_no_gap(states: &[TickState]) {
    assert!(!states.is_empty(), "no ticks received");
    for (i, s) in states.iter().enumerate() {
        assert_eq!(s.seq, i as u64 + 1, "a gap before tick {i}");
    }
}

/// E2, E6: a fault event's code is the bits newly latched, 0 when bits
/// were only cleared; events are numbered from 1 without a gap.
fn assert_fault_events_follow_the_bits(events: &[Event]) {
    let mut latched = 0;
    for (i, e) in events.iter().enumerate() {
        assert_eq!(e.seq, i as u64 + 1, "event numbers: {events:#?}");
        if e.kind == event_kind::FAULT {
            assert_eq!(e.code, e.faults & !latched, "{e:?} after {latched:#x}");
            if e.code == 0 {
                assert_ne!(latched & !e.faults, 0, "code 0 clears bits: {e:?}");
            }
            latched = e.faults;
        }
    }
}

/// H1, H2: each report goes with the tick that completes a second of the
/// loop's clock, carries its time, and counts the ticks its histogram
/// counts.
fn assert_health_by_the_clock(seen: &Seen, period_ns: u64) {
    let start = seen.states[0].time_ns;
    assert!(!seen.health.is_empty(), "no health report");
    for (k, h) in seen.health.iter().enumerate() {
        let k = k as u64 + 1;
        assert_eq!(h.seq, k);
        // H2: the tick with the report's time is the report's tick count.
        let tick = seen.states[h.ticks as usize - 1];
        assert_eq!(tick.time_ns, h.time_ns, "report {k}: {h:?}");
        let measured: u64 = h.wake_log2_us.iter().sum();
        assert_eq!(measured, h.ticks - h.missing_samples, "report {k}");
        // H1: it completes second k; the tick before did not.
        let before = seen.states[h.ticks as usize - 2];
        eprintln!(
            "report {k}: tick seq {} at {:.6} s (the one before at {:.6} s), {} skipped",
            h.ticks,
            (h.time_ns - start) as f64 * 1e-9,
            (before.time_ns - start) as f64 * 1e-9,
            h.skipped
        );
        assert!(h.time_ns + period_ns - start >= k * 1_000_000_000, "{h:?}");
        assert!(
            before.time_ns + period_ns - start < k * 1_000_000_000,
            "{h:?}"
        );
    }
}

/// E3, E2, E4, H1/H2 in lockstep: every accepted command (the stop
/// socket's disarm too) has its event, refused ones none; the clear's fault
/// event carries code 0; the run ends with the stop event of code 2.
#[test]
fn every_applied_command_publishes_its_event_a_clear_says_code_0_and_the_end_code_2() {
    let mut config = config("events", PacingConfig::Lockstep);
    config.supervisor.arm_at_start = true;
    // The encoder fails for 0.1 s at 1 s: a sensor fault, cleared at 1.15 s
    // once it reads again (the body barely moved without its output).
    config.mock.fault = FaultConfig::EncoderDropout {
        start_s: 1.0,
        duration_s: 0.1,
    };
    let script = vec![
        (
            100,
            Action::Command(Request::SetGains {
                mode: ControllerMode::Joint,
                kp: 0.05,
                kv: 0.003,
            }),
        ),
        // Already balancing: refused.
        (200, Action::Command(Request::Arm)),
        (300, Action::Command(Request::SetCompensation(false))),
        (1150, Action::Command(Request::ClearFault)),
        // No fault latched any more: refused.
        (1200, Action::Command(Request::ClearFault)),
        (1300, Action::StopSocketDisarm),
    ];
    let Run { seen, output } = run(&config, 2.0, script);
    let (output, outcomes) = output.expect("the loop ran to its end");
    eprintln!("outcomes: {outcomes:?}");
    assert_no_gap(&seen.states);
    assert_eq!(seen.states.len(), 2001, "2000 ticks and the output-off one");
    // The commands: accepted ones have their event, with the seq of the
    // tick they were queued before (its index + 1).
    let accepted = [
        (101, command_kind::SET_GAINS),
        (301, command_kind::SET_COMPENSATION),
        (1151, command_kind::CLEAR_FAULT),
        (1301, command_kind::DISARM),
    ];
    let refused: Vec<u64> = outcomes
        .iter()
        .filter(|(_, o)| matches!(o, Outcome::Refused(_)))
        .map(|(at, _)| *at)
        .collect();
    assert_eq!(refused, [200, 1200], "{outcomes:?}");
    let commands: Vec<(u64, u32)> = seen
        .events
        .iter()
        .filter(|e| e.kind == event_kind::COMMAND)
        .map(|e| (e.tick_seq, e.code))
        .collect();
    assert_eq!(commands, accepted, "{:#?}", seen.events);
    // The fault and its clear.
    assert_fault_events_follow_the_bits(&seen.events);
    let faults: Vec<&Event> = seen
        .events
        .iter()
        .filter(|e| e.kind == event_kind::FAULT)
        .collect();
    assert!(
        faults.first().is_some_and(|e| e.code & fault::SENSOR != 0),
        "{faults:#?}"
    );
    let clear = faults
        .iter()
        .find(|e| e.code == 0)
        .expect("a clear's event");
    assert_eq!((clear.tick_seq, clear.faults), (1151, 0), "{clear:?}");
    // The stop: last, after the last tick, by duration.
    let last = seen.states.last().unwrap();
    let stop = seen.events.last().unwrap();
    assert_eq!(stop.kind, event_kind::STOP);
    assert_eq!((stop.code, stop.tick_seq), (stop_code::DURATION, last.seq));
    assert_eq!(
        seen.events
            .iter()
            .filter(|e| e.kind == event_kind::STOP)
            .count(),
        1
    );
    assert!(output.output_off);
    // Health at ticks 1000 and 2000 of virtual time.
    assert_health_by_the_clock(&seen, config.loop_.period_ns());
    let reported: Vec<u64> = seen.health.iter().map(|h| h.ticks).collect();
    assert_eq!(reported, [1000, 2000]);
}

/// C3: zero-encoder moves `q` only; `counts` stays the raw count.
#[test]
fn zero_encoder_moves_the_angle_and_leaves_the_raw_count() {
    let mut config = config("zero", PacingConfig::Lockstep);
    config.supervisor.arm_at_start = false;
    // Disabled, the body starts leaning 3 degrees (and falls).
    config.mock.q0_deg = 3.0;
    let script = vec![(50, Action::Command(Request::ZeroEncoder))];
    let Run { seen, output } = run(&config, 0.2, script);
    let (_, outcomes) = output.expect("the loop ran to its end");
    assert!(
        matches!(outcomes[..], [(50, Outcome::Accepted(_))]),
        "{outcomes:?}"
    );
    assert_no_gap(&seen.states);
    let rad = std::f64::consts::TAU / 4000.0;
    // Applied in tick 51 (after its step): q is measured from that tick's
    // count from tick 52 on.
    let zero = seen.states[50].counts;
    eprintln!(
        "counts at the zero {zero}, q before {:.4} rad, after {:.4} rad",
        seen.states[50].q, seen.states[51].q
    );
    assert_ne!(
        zero, 0,
        "the body leaned: a raw count of 0 would prove nothing"
    );
    for s in &seen.states[..51] {
        assert_eq!(s.q, s.counts as f64 * rad, "tick {}", s.seq);
    }
    for s in &seen.states[51..] {
        assert_eq!(s.q, (s.counts - zero) as f64 * rad, "tick {}", s.seq);
    }
    // The count runs on from where it was, raw.
    let step = (seen.states[51].counts - seen.states[49].counts).abs();
    assert!(step < zero.abs(), "counts jumped by {step}");
    let event = seen
        .events
        .iter()
        .find(|e| e.kind == event_kind::COMMAND)
        .expect("its event");
    assert_eq!(
        (event.code, event.tick_seq),
        (command_kind::ZERO_ENCODER, 51)
    );
}

/// H1, H2, E4 in timer pacing: a 400 ms stall skips deadlines, and the
/// reports still come with the ticks that complete each second of wall
/// time (after fewer than 1000 ticks); the stop flag ends the run with
/// code 1.
#[test]
fn health_goes_by_the_clock_through_skipped_deadlines_and_a_signal_stops_with_code_1() {
    let mut config = config("health", PacingConfig::Timer);
    config.supervisor.arm_at_start = false;
    config.mock.fault = FaultConfig::Stall {
        start_s: 0.3,
        duration_ms: 400.0,
    };
    let script = vec![(1900, Action::Stop)];
    let Run { seen, output } = run(&config, 10.0, script);
    output.expect("the loop ran to its end");
    assert_no_gap(&seen.states);
    assert_health_by_the_clock(&seen, config.loop_.period_ns());
    // 1900 ticks over at least 2.3 s of wall time: two reports, the
    // first after the stall's skipped deadlines.
    assert!(seen.health.len() >= 2, "{:#?}", seen.health);
    let first = &seen.health[0];
    assert!(first.skipped >= 300, "{first:?}");
    assert!(first.ticks < 1000, "{first:?}");
    let stop = seen.events.last().unwrap();
    assert_eq!(stop.kind, event_kind::STOP);
    assert_eq!(
        (stop.code, stop.tick_seq),
        (stop_code::SIGNAL, seen.states.last().unwrap().seq)
    );
}

/// E4: a loop that fails (panics) still ends with the output-off sample
/// and the stop event of code 3.
#[test]
fn a_loop_that_fails_ends_with_the_output_off_and_the_stop_event_of_code_3() {
    let mut config = config("panic", PacingConfig::Lockstep);
    config.supervisor.arm_at_start = true;
    let Run { seen, output } = run(&config, 5.0, vec![(500, Action::Panic)]);
    assert!(output.is_none(), "the loop panicked");
    assert_no_gap(&seen.states);
    let last = seen.states.last().unwrap();
    assert_eq!(last.seq, 501, "500 ticks and the output-off one");
    assert_eq!(last.flags & ipc::flags::OUTPUT_ENABLED, 0);
    assert_eq!(last.v_applied, 0.0);
    assert_ne!(
        seen.states[499].flags & ipc::flags::OUTPUT_ENABLED,
        0,
        "it drove before"
    );
    let stop = seen.events.last().unwrap();
    assert_eq!(stop.kind, event_kind::STOP);
    assert_eq!((stop.code, stop.tick_seq), (stop_code::ERROR, 501));
}
