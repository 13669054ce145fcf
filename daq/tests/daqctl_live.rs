//! `daqctl echo`, `hz`, `events` and `watch` against a running daemon (the
//! mock in real time, balancing from the start), each on its own prefix.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use serde_json::Value;

/// Ends a child process however the test ends (SIGTERM first: a daqd
/// then removes its stop socket).
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        common::end_child(&mut self.0);
    }
}

fn daemon(prefix: &str) -> KillOnDrop {
    KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_daqd"))
            .args(["--duration", "120", "--quiet", "--ipc-prefix", prefix])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("daqd starts"),
    )
}

/// Waits until the daemon on `prefix` serves its stop socket (60 s hang
/// guard).
fn serving(prefix: &str) {
    let ipc = daq_ipc::IpcConfig {
        prefix: prefix.to_owned(),
        ..daq_ipc::IpcConfig::default()
    };
    let socket = daq_ipc::stop::socket_path(&ipc);
    let end = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !socket.exists() {
        assert!(
            std::time::Instant::now() < end,
            "hang guard: daqd never served {}",
            socket.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

fn daqctl(prefix: &str, args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", prefix])
        .args(args)
        .output()
        .expect("daqctl runs");
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    );
    eprintln!("daqctl {args:?}: {:?}\n{stdout}{stderr}", out.status.code());
    (out.status.code(), stdout, stderr)
}

fn prefix(test: &str) -> String {
    format!("ctl-live-{}-{test}/", std::process::id())
}

#[test]
fn echo_prints_every_tick_as_the_recorders_json_lines() {
    let p = prefix("echo");
    let _daemon = daemon(&p);
    serving(&p);
    let (code, out, err) = daqctl(&p, &["echo", "state", "--count", "200"]);
    assert_eq!(code, Some(0), "{err}");
    // The daemon serves: nothing is said of waiting.
    assert!(!err.contains("waiting for daqd"), "{err}");
    let ticks: Vec<Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(ticks.len(), 200);
    // The recorder's schema names every field a line has, and only those.
    let schema: Value = serde_json::from_slice(&daq_record::schema::tick_state()).unwrap();
    let required = schema["required"].as_array().unwrap();
    for t in &ticks {
        let keys = t.as_object().unwrap();
        assert_eq!(keys.len(), required.len(), "{t}");
        assert!(
            required
                .iter()
                .all(|k| keys.contains_key(k.as_str().unwrap()))
        );
    }
    let seqs: Vec<u64> = ticks.iter().map(|t| t["seq"].as_u64().unwrap()).collect();
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "consecutive ticks: {seqs:?}"
    );
    let (code, out, _) = daqctl(&p, &["echo", "config", "--count", "1"]);
    assert_eq!(code, Some(0));
    let config: Value = serde_json::from_str(out.trim()).unwrap();
    daq::Config::from_toml_str(config["toml"].as_str().unwrap()).expect("the TOML parses");
}

#[test]
fn hz_measures_the_loops_rate_over_its_window_and_counts_gaps() {
    let p = prefix("hz");
    let _daemon = daemon(&p);
    let (code, out, err) = daqctl(&p, &["hz", "state", "--duration", "3"]);
    assert_eq!(code, Some(0), "{err}");
    let last = out
        .lines()
        .rfind(|l| l.starts_with("average rate: "))
        .unwrap_or_else(|| panic!("no rate line: {out}"));
    let field = |name: &str| -> f64 {
        last.split(name)
            .nth(1)
            .and_then(|rest| rest.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {name} in {last}"))
    };
    let rate = field("average rate: ");
    // The daemon's loop runs at 1 kHz; a loaded machine skips a few ticks.
    assert!((rate - 1000.0).abs() <= 50.0, "{last}");
    assert!(field("window: ") >= 100.0, "{last}");
    assert!(field("missing: ").is_finite(), "{last}");
    let (code, _, err) = daqctl(&p, &["hz", "state", "--window", "0"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--window"), "{err}");
}

#[test]
fn events_follow_a_disarm_from_the_command_to_the_state_change() {
    let p = prefix("events");
    let _daemon = daemon(&p);
    let mut events = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_daqctl"))
            .args(["--ipc-prefix", &p, "events", "--duration", "30"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("daqctl events starts"),
    );
    let mut lines = BufReader::new(events.0.stdout.take().unwrap()).lines();
    let mut seen = Vec::new();
    // The latest events first: the daemon armed itself and balances.
    while !seen
        .iter()
        .any(|l: &String| l.ends_with("state: balancing"))
    {
        seen.push(lines.next().expect("an event line").unwrap());
    }
    let (code, _, _) = daqctl(&p, &["disarm"]);
    assert_eq!(code, Some(0));
    while !seen.iter().any(|l| l.ends_with("state: disabled")) {
        seen.push(lines.next().expect("an event line").unwrap());
    }
    let at = |text: &str| seen.iter().position(|l| l.ends_with(text)).unwrap();
    assert!(
        at("state: balancing") < at("command applied: disarm")
            && at("command applied: disarm") < at("state: disabled"),
        "{seen:#?}"
    );
    assert!(seen.iter().all(|l| l.starts_with("event ")), "{seen:#?}");
}

#[test]
fn watch_shows_each_chosen_field_on_its_line_and_refuses_one_the_state_lacks() {
    let p = prefix("watch");
    let _daemon = daemon(&p);
    let (code, out, err) = daqctl(&p, &["watch", "seq", "q", "state", "--duration", "1.5"]);
    assert_eq!(code, Some(0), "{err}");
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines.len() >= 6, "at least two refreshes: {out}");
    assert_eq!(lines.len() % 3, 0, "three lines a refresh: {out}");
    let mut seqs = Vec::new();
    for refresh in lines.chunks(3) {
        assert!(refresh[0].starts_with("seq "), "{refresh:?}");
        assert!(refresh[1].starts_with("q "), "{refresh:?}");
        assert!(
            ["state  1", "state  2"].contains(&refresh[2]),
            "armed or balancing: {refresh:?}"
        );
        seqs.push(refresh[0][3..].trim().parse::<u64>().unwrap());
        refresh[1][1..]
            .trim()
            .parse::<f64>()
            .expect("q is a number");
    }
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "live: {seqs:?}");
    let (code, _, err) = daqctl(&p, &["watch", "angle"]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("no field `angle`") && err.contains("qd"),
        "{err}"
    );
    let (code, _, err) = daqctl(&p, &["watch", "q", "--rate", "0"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--rate"), "{err}");
}

/// The announced configuration (rig/config: what a record's metadata and
/// a plot's title come from) follows the commands that change it: the
/// controller, the compensation and a scenario (its disturbance, its
/// controller and its compensation).
#[test]
fn the_announced_configuration_follows_controller_compensation_and_scenario_commands() {
    use daq_core::control::ControllerMode::{self, Joint, Operational};
    use drivers::mock::DisturbanceConfig::{self, E2, E3};
    use std::time::{Duration, Instant};
    let p = prefix("config");
    let _daemon = daemon(&p);
    // The controller, the compensation and the disturbance announced.
    let announced = || -> (ControllerMode, bool, DisturbanceConfig) {
        let (code, out, err) = daqctl(&p, &["echo", "config", "--count", "1"]);
        assert_eq!(code, Some(0), "{err}");
        let config: Value = serde_json::from_str(out.trim()).unwrap();
        let c =
            daq::Config::from_toml_str(config["toml"].as_str().unwrap()).expect("the TOML parses");
        (c.control.mode, c.control.compensation, c.mock.disturbance)
    };
    // The announcement goes out beside the command's reply: read until it
    // says what is expected (or 30 s pass and the test fails on it).
    let expect = |wanted: (ControllerMode, bool, DisturbanceConfig), why: &str| {
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let now = announced();
            if now == wanted || Instant::now() > deadline {
                assert_eq!(now, wanted, "{why}");
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    expect((Joint, true, E2), "the embedded default");
    // The configuration is announced before the command server is up.
    let deadline = Instant::now() + Duration::from_secs(30);
    while daqctl(&p, &["status"]).0 != Some(0) {
        assert!(Instant::now() < deadline, "no command server");
        std::thread::sleep(Duration::from_millis(50));
    }
    let command = |args: &[&str]| assert_eq!(daqctl(&p, args).0, Some(0), "{args:?}");
    command(&["controller", "operational"]);
    expect((Operational, true, E2), "controller operational");
    command(&["compensation", "off"]);
    expect((Operational, false, E2), "compensation off");
    command(&["controller", "joint"]);
    // E3: the operational controller, compensation on, the strike.
    command(&["scenario", "e3"]);
    expect((Operational, true, E3), "scenario e3");
    command(&["scenario", "none"]);
    expect(
        (Operational, true, DisturbanceConfig::None),
        "no scenario: the disturbance off, the rest kept",
    );
}

/// With no daemon on the prefix yet, a subscriber says where it waits (and
/// gets the ticks once one starts); with one running it says nothing of
/// waiting (the other test here).
#[test]
fn echo_before_the_daemon_says_where_it_waits_then_gets_the_ticks() {
    let p = prefix("before");
    let mut echo = KillOnDrop(
        Command::new(env!("CARGO_BIN_EXE_daqctl"))
            .args(["--ipc-prefix", &p, "echo", "state", "--count", "5"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("daqctl runs"),
    );
    let mut first = String::new();
    BufReader::new(echo.0.stderr.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    assert!(
        first.starts_with(&format!(
            "daqctl: waiting for daqd on prefix {p} (iceoryx2 root "
        )),
        "{first}"
    );
    let _daemon = daemon(&p);
    let lines = BufReader::new(echo.0.stdout.take().unwrap())
        .lines()
        .map_while(Result::ok)
        .count();
    assert_eq!(lines, 5);
    assert!(echo.0.wait().unwrap().success());
}
