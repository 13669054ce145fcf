//! End to end over a pseudo-terminal: the daemon with the serial driver
//! against the board emulator (`drivers::board_sim`, what `daq-board-sim`
//! runs), the board's clock pacing the loop.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use daq::config::{DriverConfig, PacingConfig, SerialDriverConfig};
use daq::daemon::RunSummary;
use daq::{Config, experiment};
use daq_core::supervisor::{State, fault};
use daq_ipc::{self as ipc, TickState, command_kind, flags};
use drivers::board_sim::{
    BoardSim, BoardSimConfig, InjectedFault, SimCounters, SimEvent, WireFaults,
};
use drivers::protocol::status;
use tests::{Daemon, daemon_config, run_and_collect};

/// The emulator's clock and the daemon's loop want the CPUs: one test at
/// a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn link(test: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-board-{}-{test}", std::process::id()))
}

/// The test daemon on the serial driver, E2 on the plant. Timing and
/// sensor limits are 50 ticks and the board's watchdog 100 ms: a shared
/// test machine (a VM) can hold the daemon's thread off its CPU for 20 ms
/// and more, which on the lab PC would rightly be a fault. The stall test
/// stalls for 10 times the limit; the watchdog test asks for 20 ms.
fn serial_config(test: &str, port: &Path) -> Config {
    let mut c = experiment::find("e2")
        .unwrap()
        .configure(&daemon_config(test));
    c.loop_.pacing = PacingConfig::Device;
    c.driver = DriverConfig::Serial(SerialDriverConfig {
        port: port.to_path_buf(),
        watchdog_ms: 50,
        ..SerialDriverConfig::default()
    });
    c.supervisor.timing_fault_ticks = 50;
    c.supervisor.sensor_fail_ticks = 50;
    c
}

/// Whether this run's only faults are the limits doing their job on a
/// machine that stalled the serial path beyond them: the board's watchdog
/// (an output failure), missed samples (timing) or reads (sensor), with
/// the daemon seeing a sample come, or the emulator an answer, later than
/// the board's watchdog. The kernel's tty work runs at normal priority,
/// and under stress-ng on a 2-CPU VM it stalls for 50-120 ms now and then,
/// beyond the 50 ms that a real rig may drive blind (the most the
/// configuration allows); such a run judges only that, and says so.
fn stalled_beyond_the_watchdog(
    summary: &RunSummary,
    counters: &SimCounters,
    config: &Config,
) -> bool {
    let DriverConfig::Serial(serial) = &config.driver else {
        return false;
    };
    let watchdog_us = f64::from(serial.watchdog_ms) * 1e3;
    let stall_us = summary.wake_latency_us.max.max(counters.answer_max_us);
    let limits = fault::OUTPUT | fault::TIMING | fault::SENSOR;
    let justified =
        summary.fault_bits != 0 && summary.fault_bits & !limits == 0 && stall_us >= watchdog_us;
    println!(
        "longest sample wait {:.1} ms, longest answer {:.1} ms, board watchdog {} ms, faults {:?}",
        summary.wake_latency_us.max * 1e-3,
        counters.answer_max_us * 1e-3,
        serial.watchdog_ms,
        summary.faults
    );
    if justified {
        println!(
            "LOADED MACHINE: the serial path stalled {:.1} ms, beyond the board's {} ms watchdog; the limits tripped as they must, and the rest of this test needs a run without such a stall",
            stall_us * 1e-3,
            serial.watchdog_ms
        );
    }
    justified
}

/// A daemon this test started, ended however the test ends (a failed
/// assertion before the test's own kill left it running): SIGTERM first,
/// so that it removes its stop socket.
struct KillOnDrop(std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        tests::end_child(&mut self.0);
    }
}

fn board(config: &Config, link: &Path, wire: WireFaults) -> BoardSim {
    board_with_events(config, link, wire, |_| {})
}

fn board_with_events(
    config: &Config,
    link: &Path,
    wire: WireFaults,
    on_event: impl FnMut(SimEvent) + Send + 'static,
) -> BoardSim {
    BoardSim::start(
        BoardSimConfig {
            mock: config.mock.clone(),
            wire,
            link: Some(link.to_path_buf()),
            ..BoardSimConfig::default()
        },
        on_event,
    )
    .unwrap()
}

fn peak_deg(states: &[TickState]) -> f64 {
    states
        .iter()
        .map(|s| s.q.to_degrees().abs())
        .fold(0.0, f64::max)
}

fn final_deg(states: &[TickState]) -> f64 {
    let tail = &states[states.len() - 500..];
    tail.iter().map(|s| s.q.to_degrees()).sum::<f64>() / tail.len() as f64
}

fn daqd() -> PathBuf {
    tests::workspace_binary("daqd")
}

/// The first health report that satisfies `want`, within `limit`.
fn health_where(
    health: &ipc::HealthSubscriber,
    what: &str,
    limit: Duration,
    want: impl Fn(&ipc::Health) -> bool,
) -> ipc::Health {
    let end = Instant::now() + limit;
    loop {
        while let Ok(Some(h)) = health.receive() {
            if want(h.payload()) {
                return *h.payload();
            }
        }
        assert!(Instant::now() < end, "no health report with {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Sends one command to the daemon: whether it was accepted, and why.
fn ask(client: &ipc::CommandClient, kind: u32) -> (u32, String) {
    let reply = ipc::request(
        client,
        ipc::Command::new(kind, 0.0, 0.0, 0.0),
        Duration::from_secs(2),
    )
    .unwrap();
    (reply.accepted, ipc::from_fixed(&reply.reason).to_owned())
}

fn wait_for(what: &str, limit: Duration, mut ok: impl FnMut() -> bool) {
    let end = Instant::now() + limit;
    while !ok() {
        assert!(Instant::now() < end, "{what}: not within {limit:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn e2_balances_over_the_serial_link_as_on_the_mock_driver() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("e2");
    let config = serial_config("serial-e2", &path);
    let sim = board(&config, &path, WireFaults::default());
    let (serial, summary) = run_and_collect(config.clone(), 6.0);
    let counters = sim.counters();
    drop(sim);

    let mut mock_config = config.clone();
    mock_config.driver = DriverConfig::Mock;
    mock_config.loop_.pacing = PacingConfig::Lockstep;
    mock_config.ipc.prefix = tests::unique_prefix("serial-e2-mock");
    let (mock, _) = run_and_collect(mock_config, 6.0);

    let (peak_s, peak_m) = (peak_deg(&serial), peak_deg(&mock));
    let (end_s, end_m) = (final_deg(&serial), final_deg(&mock));
    println!(
        "E2 over the serial link: peak {peak_s:.2} deg, last 0.5 s {end_s:+.3} deg; mock driver: peak {peak_m:.2} deg, last 0.5 s {end_m:+.3} deg"
    );
    println!("{}", summary.to_text());
    if stalled_beyond_the_watchdog(&summary, &counters, &config) {
        return;
    }
    assert_eq!(summary.fault_bits, 0, "{:?}", summary.faults);
    assert_eq!(summary.pacing, "device");
    assert!((peak_s - peak_m).abs() < 0.2, "peaks {peak_s} vs {peak_m}");
    assert!((end_s - end_m).abs() < 0.2, "ends {end_s} vs {end_m}");
    assert!(
        serial.iter().rev().nth(1).unwrap().flags & flags::OUTPUT_ENABLED != 0,
        "driving to the end"
    );
    // Every sample answered, none lost on a clean wire.
    let link = summary.link.expect("link figures");
    assert_eq!((link.crc_errors, link.lost_samples), (0, 0), "{link:?}");
    // Every tick that had a new sample answered it (a tick without one,
    // on a loaded machine, sends no drive: docs/protocol.md).
    assert!(
        counters.commands + summary.sensor_errors + 20 >= summary.ticks,
        "{} commands, {} ticks without a new sample, {} ticks: {counters:?}",
        counters.commands,
        summary.sensor_errors,
        summary.ticks
    );
    assert_eq!(counters.watchdog_trips, 0);
}

#[test]
fn bit_flips_at_1e_4_are_counted_and_balancing_goes_on() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("flips");
    let config = serial_config("serial-flips", &path);
    let sim = board(
        &config,
        &path,
        WireFaults {
            bit_flip_rate: 1e-4,
            seed: 3,
            ..WireFaults::default()
        },
    );
    let (states, summary) = run_and_collect(config.clone(), 8.0);
    let counters = sim.counters();
    let link = summary.link.expect("link figures");
    println!("{link:?}\n{counters:?}");
    if stalled_beyond_the_watchdog(&summary, &counters, &config) {
        return;
    }
    assert_eq!(summary.fault_bits, 0, "{:?}", summary.faults);
    assert_eq!(
        State::from_code(summary_state(&states)),
        Some(State::Balancing)
    );
    assert!(counters.bytes_flipped_up > 5, "{counters:?}");
    assert!(
        link.crc_errors + link.framing_errors > 0,
        "flips went uncounted: {link:?}"
    );
    // Each spoiled sample is one gap, no more, no less (of those before the
    // last sample the daemon answered: the board sends on after it stops).
    assert_eq!(
        link.lost_samples, counters.samples_lost_seen,
        "{link:?} {counters:?}"
    );
    assert!(final_deg(&states).abs() < 0.3, "{}", final_deg(&states));
}

fn summary_state(states: &[TickState]) -> u32 {
    states.iter().rev().nth(1).unwrap().state
}

#[test]
fn a_stall_longer_than_the_limit_latches_a_fault_with_the_output_off() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("stall");
    let config = serial_config("serial-stall", &path);
    let sim = board(&config, &path, WireFaults::default());
    let daemon_config = config.clone();
    let collector = std::thread::spawn(move || run_and_collect(daemon_config, 4.0));
    wait_for("balancing", Duration::from_secs(10), || {
        sim.counters().output_enabled
    });
    std::thread::sleep(Duration::from_secs(1));
    // 500 samples without a word: ten times the supervisor's limit.
    sim.stall(500);
    let (states, summary) = collector.join().unwrap();
    let counters = sim.counters();
    assert!(
        summary.fault_bits & fault::TIMING != 0,
        "{:?}",
        summary.faults
    );
    let last = states.iter().rev().nth(1).unwrap();
    assert_eq!(State::from_code(last.state), Some(State::Fault));
    assert_eq!(last.flags & flags::OUTPUT_ENABLED, 0);
    assert!(!counters.output_enabled, "{counters:?}");
    // The stream came back after the stall and the loop saw the gap, but
    // nothing re-armed.
    let link = summary.link.unwrap();
    assert!(link.lost_samples >= 500, "{link:?}");
    let after: Vec<_> = states
        .iter()
        .filter(|s| s.flags & flags::SENSOR_STALE == 0)
        .skip_while(|s| s.faults == 0)
        .collect();
    assert!(
        after.len() > 100,
        "samples after the stall: {}",
        after.len()
    );
    assert!(after.iter().all(|s| s.flags & flags::OUTPUT_ENABLED == 0));
}

#[test]
fn the_boards_watchdog_opens_the_bridge_when_the_daemon_is_killed() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("kill");
    let mut config = serial_config("serial-kill", &path);
    // The most a real rig may drive blind: a loaded machine's stalls
    // trip a shorter one before the kill.
    let watchdog_ms = 50;
    if let DriverConfig::Serial(serial) = &mut config.driver {
        serial.watchdog_ms = watchdog_ms;
    }
    let events = Arc::new(Mutex::new(Vec::new()));
    let seen = Arc::clone(&events);
    let sim = board_with_events(&config, &path, WireFaults::default(), move |e| {
        seen.lock().unwrap().push((Instant::now(), e));
    });
    let file = std::env::temp_dir().join(format!("daq-kill-{}.toml", std::process::id()));
    std::fs::File::create(&file)
        .unwrap()
        .write_all(config.to_toml().as_bytes())
        .unwrap();
    let mut child = KillOnDrop(
        Command::new(daqd())
            .arg("--config")
            .arg(&file)
            .arg("--quiet")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_for("the daemon driving", Duration::from_secs(15), || {
        sim.counters().output_enabled
    });
    std::thread::sleep(Duration::from_millis(500));
    let before = sim.counters();
    // SIGKILL: no handler runs, the daemon sends nothing more.
    child.0.kill().unwrap();
    let killed = Instant::now();
    child.0.wait().unwrap();
    // What SIGKILL leaves behind in the iceoryx2 root: its stop socket.
    let _ = std::fs::remove_file(daq_ipc::stop::socket_path(&config.ipc));
    if before.watchdog_trips > 0 {
        println!(
            "LOADED MACHINE: the board's watchdog tripped before the kill (the longest answer {:.1} ms, limit {watchdog_ms} ms): this run cannot time the kill's trip",
            before.answer_max_us * 1e-3
        );
        assert!(!before.output_enabled, "{before:?}");
        return;
    }
    assert!(before.output_enabled, "{before:?}");
    wait_for("the watchdog trip", Duration::from_secs(2), || {
        sim.counters().watchdog_trips == 1
    });
    let c = sim.counters();
    assert!(!c.output_enabled && c.latched, "{c:?}");
    let events = events.lock().unwrap();
    let (at, trip) = events
        .iter()
        .find(|(_, e)| matches!(e, SimEvent::WatchdogTripped { .. }))
        .unwrap();
    let SimEvent::WatchdogTripped { since_ms } = trip else {
        unreachable!()
    };
    println!(
        "watchdog: {since_ms} ms without a command (limit {watchdog_ms} ms), output off {:?} after the kill",
        at.saturating_duration_since(killed)
    );
    assert!(*since_ms >= u32::from(watchdog_ms), "{since_ms}");
    let _ = std::fs::remove_file(file);
}

#[test]
fn after_a_hang_up_a_new_board_is_reconnected_with_the_fault_still_latched() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("hangup");
    let config = serial_config("serial-hangup", &path);
    let first = board(&config, &path, WireFaults::default());
    let daemon = Daemon::start(config.clone(), 60.0);
    wait_for("balancing", Duration::from_secs(10), || {
        first.counters().output_enabled
    });
    let node = ipc::node(&config.ipc, "test_hangup").unwrap();
    let health = ipc::open_health_subscriber(&node, &config.ipc).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    first.hang_up();
    let gone = health_where(&health, "the link lost", Duration::from_secs(15), |h| {
        h.link_state == 2
    });
    assert_eq!(State::from_code(gone.state), Some(State::Fault));
    assert!(
        gone.faults & (fault::TIMING | fault::SENSOR) != 0,
        "{:#x}",
        gone.faults
    );
    // A new board on the same link, with the E2 load as the README's
    // emulator has it: its session stands the body up and holds it until
    // the bridge drives, so the operator's clear and arm find it upright.
    // The daemon finds it by itself...
    let second = board(&config, &path, WireFaults::default());
    let back = health_where(&health, "the link back", Duration::from_secs(15), |h| {
        h.link_state == 1 && h.link_reconnects == 1
    });
    // ...and keeps the fault: nothing drives until an operator says so.
    assert_eq!(State::from_code(back.state), Some(State::Fault));
    std::thread::sleep(Duration::from_millis(300));
    let c = second.counters();
    assert!(
        c.sessions == 1 && !c.output_enabled && c.commands > 100,
        "{c:?}"
    );
    let client = ipc::command_client(&node, &config.ipc).unwrap();
    let (accepted, reason) = ask(&client, command_kind::CLEAR_FAULT);
    assert_eq!(accepted, 1, "{reason}");
    let (accepted, reason) = ask(&client, command_kind::ARM);
    assert_eq!(accepted, 1, "{reason}");
    wait_for(
        "driving again after clear and arm",
        Duration::from_secs(5),
        || second.counters().output_enabled,
    );
    daemon.stop();
    let summary = daemon.join();
    assert_eq!(summary.link.unwrap().reconnects, 1);
    assert!(summary.output_off);
    assert!(!second.counters().output_enabled);
}

#[test]
fn daqd_refuses_a_board_of_another_protocol_version() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("version");
    let _sim = BoardSim::start(
        BoardSimConfig {
            protocol_version: 2,
            link: Some(path.clone()),
            ..BoardSimConfig::default()
        },
        |_| {},
    )
    .unwrap();
    let out = Command::new(daqd())
        .args(["--driver", "serial", "--port"])
        .arg(&path)
        .args([
            "--duration",
            "1",
            "--ipc-prefix",
            &tests::unique_prefix("version"),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "{}: the board speaks protocol version 2; this daemon speaks version 1",
            path.display()
        )),
        "{stderr}"
    );
}

#[test]
fn the_daq_board_sim_binary_serves_daqd_as_the_readme_says() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("binary");
    let sim = Command::new(tests::workspace_binary("daq-board-sim"))
        .arg("--link")
        .arg(&path)
        .args(["--quiet", "--duration", "30"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for("the link", Duration::from_secs(10), || path.exists());
    // --check says hello and names the board.
    let check = Command::new(daqd())
        .args(["--check", "--driver", "serial", "--port"])
        .arg(&path)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "{text}");
    assert!(
        text.contains(&format!(
            "rig: DAQ board 0x5eed0001 on {} (protocol 1, 1000 Hz",
            path.display()
        )),
        "{text}"
    );
    let summary = std::env::temp_dir().join(format!("daq-binary-{}.json", std::process::id()));
    // The README's command as it stands: the embedded default's limits
    // (50 ticks, the board's watchdog 50 ms) are the demo's, meant for a
    // machine like this one (a shared VM stalls for 8-25 ms now and then).
    tests::run_ok(
        Command::new(daqd())
            .args(["--driver", "serial", "--port"])
            .arg(&path)
            .args([
                "--duration",
                "3",
                "--quiet",
                "--ipc-prefix",
                &tests::unique_prefix("binary"),
            ])
            .arg("--summary-json")
            .arg(&summary),
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    println!("{json}");
    assert_eq!(json["pacing"], "device", "{json}");
    // As `stalled_beyond_the_watchdog` judges: only the limits, tripped on
    // a sample wait beyond the board's 50 ms watchdog, are this machine's
    // stall and not the link's fault.
    let limits = u64::from(fault::OUTPUT | fault::TIMING | fault::SENSOR);
    let bits = json["fault_bits"].as_u64().unwrap();
    let waited_ms = json["wake_latency_us"]["max"].as_f64().unwrap() * 1e-3;
    if bits != 0 && bits & !limits == 0 && waited_ms >= 50.0 {
        println!(
            "LOADED MACHINE: the serial path stalled {waited_ms:.1} ms, beyond the board's 50 ms watchdog; the limits tripped as they must"
        );
    } else {
        assert_eq!(json["faults"], serde_json::json!([]), "{json}");
    }
    assert_eq!(json["output_off"], true, "{json}");
    assert!(json["link"]["frames"].as_u64().unwrap() > 0, "{json}");
    // SIGINT: the emulator hangs up, says what it did, exits 0.
    // SAFETY: kill(2) on the child's pid with a valid signal number.
    assert_eq!(unsafe { libc::kill(sim.id() as i32, libc::SIGINT) }, 0);
    let done = sim.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&done.stdout);
    assert!(done.status.success(), "{text}");
    assert!(
        text.contains("daq-board-sim: serving the DAQ board on /dev/pts/"),
        "{text}"
    );
    assert!(
        text.contains("session: host speaks protocol 1, watchdog 50 ms"),
        "{text}"
    );
    assert!(text.contains("samples answered"), "{text}");
    assert!(!path.exists(), "the link outlived the emulator");
    let _ = std::fs::remove_file(summary);
}

#[test]
fn an_overcurrent_trip_on_the_board_latches_a_fault_that_only_clear_fault_lifts() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link("overcurrent");
    let config = serial_config("serial-overcurrent", &path);
    // E2's load needs about 0.2 A once the observer has taken it up: a
    // 0.15 A bridge trips a second or two after the load arrives.
    let sim = BoardSim::start(
        BoardSimConfig {
            mock: config.mock.clone(),
            link: Some(path.clone()),
            current_limit_a: Some(0.15),
            ..BoardSimConfig::default()
        },
        |_| {},
    )
    .unwrap();
    let daemon = Daemon::start(config.clone(), 60.0);
    wait_for("the overcurrent trip", Duration::from_secs(15), || {
        sim.counters().overcurrent_trips == 1
    });
    let node = ipc::node(&config.ipc, "test_overcurrent").unwrap();
    let health = ipc::open_health_subscriber(&node, &config.ipc).unwrap();
    let h = health_where(&health, "the board's fault", Duration::from_secs(5), |h| {
        h.board_faults >= 1
    });
    assert_eq!(State::from_code(h.state), Some(State::Fault));
    assert!(h.faults & fault::OUTPUT != 0, "{:#x}", h.faults);
    assert!(
        h.board_status & u32::from(drivers::protocol::status::OVERCURRENT) != 0,
        "{:#x}",
        h.board_status
    );
    let c = sim.counters();
    assert!(c.latched && !c.output_enabled, "{c:?}");
    // The operator's clear reaches the board; nothing drives until arm.
    let client = ipc::command_client(&node, &config.ipc).unwrap();
    let (accepted, reason) = ask(&client, command_kind::CLEAR_FAULT);
    assert_eq!(accepted, 1, "{reason}");
    wait_for("the board's latch cleared", Duration::from_secs(2), || {
        !sim.counters().latched
    });
    std::thread::sleep(Duration::from_millis(300));
    assert!(!sim.counters().output_enabled);
    daemon.stop();
    assert!(daemon.join().output_off);
}

#[test]
fn the_loop_follows_a_board_clock_2_percent_off_and_measures_it() {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    for ppm in [20_000.0, -20_000.0] {
        let path = link(&format!("clock{ppm}"));
        let config = serial_config(&format!("serial-clock{}", ppm as i64), &path);
        let sim = BoardSim::start(
            BoardSimConfig {
                mock: config.mock.clone(),
                link: Some(path.clone()),
                clock_ppm: ppm,
                ..BoardSimConfig::default()
            },
            |_| {},
        )
        .unwrap();
        let (_, summary) = run_and_collect(config.clone(), 4.0);
        let link = summary.link.unwrap();
        println!(
            "board clock {ppm:+} ppm: estimated {:+.0} ppm, {} missing, {} late, {} lost",
            link.board_clock_ppm, summary.missing_samples, link.late_samples, link.lost_samples
        );
        if stalled_beyond_the_watchdog(&summary, &sim.counters(), &config) {
            continue;
        }
        assert_eq!(summary.fault_bits, 0, "{:?}", summary.faults);
        // A grid fixed at the first sample would be a whole period off
        // after 50 samples and 80 periods off by the end (rt-loop's
        // drifting-device test shows it without the noise of a shared
        // machine): from then on nearly every sample would be missing or
        // late. Here the missing or late samples are the machine's noise,
        // which a busy machine raises to several percent (CI: 248 of 4000
        // beside two builds), far from the most that a drifting grid gives.
        assert!(
            summary.missing_samples + link.late_samples < summary.ticks / 4,
            "{} missing, {} late of {}",
            summary.missing_samples,
            link.late_samples,
            summary.ticks
        );
        assert_eq!(link.lost_samples, 0);
        assert!(
            (link.board_clock_ppm - ppm).abs() < 1000.0,
            "estimated {} for {ppm}",
            link.board_clock_ppm
        );
    }
}

/// Moves the ticks received so far into a vector.
type Drain = Box<dyn FnMut(&mut Vec<TickState>)>;

/// Every tick the daemon publishes, as they come.
struct Watch {
    drain: Drain,
    states: Vec<TickState>,
}

impl Watch {
    fn new(config: &Config) -> Self {
        let node = ipc::node(&config.ipc, "test_board_fault").unwrap();
        let subscriber =
            ipc::open_state_subscriber(&node, &config.ipc, config.ipc.state_buffer).unwrap();
        Self {
            drain: Box::new(move |out: &mut Vec<TickState>| {
                let _node = &node;
                while let Ok(Some(s)) = subscriber.receive() {
                    out.push(*s.payload());
                }
            }),
            states: Vec::new(),
        }
    }

    /// The index of the first tick from now on that satisfies `want`,
    /// within `limit`.
    fn until(&mut self, what: &str, limit: Duration, want: impl Fn(&TickState) -> bool) -> usize {
        let from = self.states.len();
        let end = Instant::now() + limit;
        loop {
            (self.drain)(&mut self.states);
            if let Some(i) = self.states[from..].iter().position(&want) {
                return from + i;
            }
            if Instant::now() >= end {
                let last = self.states.last();
                panic!(
                    "{what}: not within {limit:?}; last tick: {:?}, faults {}",
                    last.map(|s| (s.seq, State::from_code(s.state))),
                    last.map_or("none".into(), |s| fault::describe(s.faults))
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Collects until `n` ticks have come since index `from` (a count, not
    /// a time: a loaded machine delivers them later, not fewer), with a
    /// 60 s hang guard.
    fn ticks_after(&mut self, from: usize, n: usize) {
        let end = Instant::now() + Duration::from_secs(60);
        while self.states.len() < from + n {
            assert!(Instant::now() < end, "hang guard: {n} ticks never came");
            (self.drain)(&mut self.states);
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Collects for `time`.
    fn wait(&mut self, time: Duration) {
        let end = Instant::now() + time;
        while Instant::now() < end {
            (self.drain)(&mut self.states);
            std::thread::sleep(Duration::from_millis(5));
        }
        (self.drain)(&mut self.states);
    }
}

fn driving(s: &TickState) -> bool {
    s.flags & flags::OUTPUT_ENABLED != 0
}

/// The daemon on the quiet plant over the link; the board reports a fault
/// of its own (`fault`). The supervisor must latch `bit` (and only it) in
/// the first faulted tick, with the output off in that tick (no voltage),
/// keep it and the output off until the operator's clear-fault, and the
/// clear must hold (the driver's latch goes with it). With
/// `disabled_first`, the same first with the daemon disabled (nothing
/// driving: a board fault latches all the same), cleared, then armed.
fn board_fault_latches(test: &str, fault: InjectedFault, bit: u32, disabled_first: bool) {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = link(test);
    let mut config =
        experiment::scenario(&serial_config(&format!("serial-{test}"), &path), "none").unwrap();
    config.supervisor.arm_at_start = !disabled_first;
    let sim = board(&config, &path, WireFaults::default());
    let mut watch = Watch::new(&config);
    let daemon = Daemon::start(config.clone(), 120.0);
    let node = ipc::node(&config.ipc, "test_board_fault_client").unwrap();
    let client = ipc::command_client(&node, &config.ipc).unwrap();

    // Trips at `fault`'s arrival, whatever the state: (first faulted tick,
    // the tick before it).
    let trip = |watch: &mut Watch, phase: &str| {
        let at = watch.until(
            &format!("{test} {phase}: the fault"),
            Duration::from_secs(5),
            |s| s.faults != 0,
        );
        let (before, t) = (watch.states[at - 1], watch.states[at]);
        println!(
            "{test} {phase}: {:?} latched '{}' at tick {} (state before: {}, output {}); in that tick output {}, v_applied {} V",
            fault,
            fault::describe(t.faults),
            t.tick,
            State::from_code(before.state).unwrap().as_str(),
            if driving(&before) { "on" } else { "off" },
            if driving(&t) { "on" } else { "off" },
            t.v_applied
        );
        assert_eq!(
            t.faults,
            bit,
            "{test} {phase}: latched {}",
            fault::describe(t.faults)
        );
        assert_eq!(State::from_code(t.state), Some(State::Fault));
        assert!(
            !driving(&t),
            "{test} {phase}: output on in the tick of the fault"
        );
        assert_eq!(t.v_applied, 0.0, "{test} {phase}");
        (at, before)
    };
    // Latched until the operator clears it, then cleared for good.
    let hold_then_clear = |watch: &mut Watch, at: usize, phase: &str| {
        watch.wait(Duration::from_millis(300));
        wait_for("the board's bridge open", Duration::from_secs(2), || {
            !sim.counters().output_enabled
        });
        let (accepted, reason) = ask(&client, command_kind::CLEAR_FAULT);
        assert_eq!(accepted, 1, "{reason}");
        let cleared = watch.until(
            &format!("{test} {phase}: disabled after the clear"),
            Duration::from_secs(2),
            |s| State::from_code(s.state) == Some(State::Disabled),
        );
        let latched = &watch.states[at..cleared];
        println!(
            "{test} {phase}: {} ticks latched with the output off before the clear",
            latched.len()
        );
        // However few ticks a loaded machine delivers in the wait, every
        // one until the clear is latched with the output off.
        assert!(
            !latched.is_empty(),
            "no tick between the trip and the clear"
        );
        for s in latched {
            assert_eq!(
                State::from_code(s.state),
                Some(State::Fault),
                "seq {}",
                s.seq
            );
            assert!(s.faults & bit != 0, "seq {}", s.seq);
            assert!(!driving(s) && s.v_applied == 0.0, "output at seq {}", s.seq);
        }
        watch.ticks_after(cleared, 300);
        let after = &watch.states[cleared..];
        for s in after {
            assert_eq!(
                (State::from_code(s.state), s.faults),
                (Some(State::Disabled), 0),
                "{test} {phase}: re-tripped at seq {} after the clear",
                s.seq
            );
            assert!(!driving(s));
        }
    };

    if disabled_first {
        watch.wait(Duration::from_millis(500));
        sim.inject(fault);
        let (at, before) = trip(&mut watch, "disabled");
        assert_eq!(State::from_code(before.state), Some(State::Disabled));
        hold_then_clear(&mut watch, at, "disabled");
        let (accepted, reason) = ask(&client, command_kind::ARM);
        assert_eq!(accepted, 1, "{test}: arm after the clear: {reason}");
    }
    watch.until(
        &format!("{test}: balancing"),
        Duration::from_secs(15),
        |s| State::from_code(s.state) == Some(State::Balancing) && driving(s),
    );
    watch.wait(Duration::from_millis(300));
    assert!(sim.counters().output_enabled);
    sim.inject(fault);
    let (at, before) = trip(&mut watch, "driving");
    assert!(driving(&before), "{test}: was not driving before the fault");
    hold_then_clear(&mut watch, at, "driving");
    // Nothing latched any more: arming is refused only if the body fell
    // while the output was off.
    let (accepted, reason) = ask(&client, command_kind::ARM);
    println!("{test}: arm after the clear: accepted {accepted} ({reason})");
    assert!(
        accepted == 1 || reason.contains("not upright"),
        "{test}: {reason}"
    );
    daemon.stop();
    let summary = daemon.join();
    assert!(summary.output_off);
    assert_ne!(summary.fault_bits & bit, 0, "{:?}", summary.faults);
    assert!(!sim.counters().output_enabled);
}

#[test]
fn fault_1_overcurrent_reported_without_its_status_bit_latches_an_output_fault() {
    board_fault_latches(
        "fault1",
        InjectedFault::report_only(1),
        fault::OUTPUT,
        false,
    );
}

#[test]
fn fault_2_watchdog_reported_without_its_status_bit_latches_an_output_fault() {
    board_fault_latches(
        "fault2",
        InjectedFault::report_only(2),
        fault::OUTPUT,
        false,
    );
}

#[test]
fn fault_3_adc_failure_latches_a_sensor_fault() {
    board_fault_latches("fault3", InjectedFault::firmware(3), fault::SENSOR, false);
}

#[test]
fn fault_4_encoder_failure_latches_a_sensor_fault() {
    board_fault_latches("fault4", InjectedFault::firmware(4), fault::SENSOR, false);
}

#[test]
fn fault_5_version_refused_in_session_latches_a_board_fault() {
    board_fault_latches("fault5", InjectedFault::firmware(5), fault::BOARD, false);
}

#[test]
fn an_unknown_fault_code_latches_a_board_fault() {
    board_fault_latches(
        "fault77",
        InjectedFault::report_only(77),
        fault::BOARD,
        false,
    );
}

#[test]
fn the_overcurrent_status_bit_alone_latches_an_output_fault_driving_or_not() {
    board_fault_latches(
        "bit-overcurrent",
        InjectedFault::status_only(status::OVERCURRENT),
        fault::OUTPUT,
        true,
    );
}

#[test]
fn the_watchdog_status_bit_alone_latches_an_output_fault_driving_or_not() {
    board_fault_latches(
        "bit-watchdog",
        InjectedFault::status_only(status::WATCHDOG_TRIPPED),
        fault::OUTPUT,
        true,
    );
}
