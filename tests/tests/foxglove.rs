//! `daq-foxglove` against `daqd`, read by an independent client of the
//! Foxglove WebSocket protocol: the official JavaScript client
//! `@foxglove/ws-protocol` (tests/foxglove/client.mjs, installed in that
//! folder by `npm ci --prefix tests/foxglove`). The client advertises
//! nothing of its own; it subscribes to every channel the bridge
//! advertises and decodes every message by the schema advertised with it.
//!
//! CI installs the client (`.ci/run`); anywhere, a missing node or package
//! fails these tests with the command that installs it.
//! The binaries come from the target directory (`cargo test --workspace`
//! builds them; alone: `cargo build -p daq -p tools --bins`).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};

use daq_record::schema;
use serde_json::Value;
use tests::{unique_prefix, workspace_binary};

/// Ends a child process however the test ends (SIGTERM first: a daqd
/// then removes its stop socket).
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        tests::end_child(&mut self.0);
    }
}

/// The bridge's standard error, in a file named after the test's prefix:
/// removed when the test passes, kept for reading when it fails.
struct BridgeLog(PathBuf);

impl BridgeLog {
    fn new(prefix: &str) -> Self {
        Self(std::env::temp_dir().join(format!("{}-bridge.log", prefix.trim_end_matches('/'))))
    }
}

impl std::ops::Deref for BridgeLog {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl AsRef<std::path::Path> for BridgeLog {
    fn as_ref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for BridgeLog {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_file(&self.0);
        }
    }
}

/// The client's folder.
fn client_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("foxglove")
}

/// Node and the client's packages must be here: a test without them fails
/// saying what is missing and how to install it, never passes unrun.
fn require_client() {
    let modules = client_dir().join("node_modules");
    let missing = match Command::new("node").arg("--version").output() {
        Err(e) => Some(format!("node cannot be run ({e})")),
        Ok(_) => ["@foxglove/ws-protocol", "ws", "protobufjs"]
            .iter()
            .find(|p| !modules.join(p).join("package.json").exists())
            .map(|p| format!("{p} is not installed in {}", modules.display())),
    };
    if let Some(what) = missing {
        panic!(
            "{what}: this test reads daq-foxglove with the official client; install it with `npm ci --prefix tests/foxglove` (.ci/run does)"
        );
    }
}

/// `daqd` on the mock in real time (armed at start, balancing after the
/// 0.2 s ramp) on `prefix`.
fn daemon(prefix: &str) -> KillOnDrop {
    KillOnDrop(
        Command::new(workspace_binary("daqd"))
            .args(["--ipc-prefix", prefix, "--duration", "120", "--quiet"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("daqd starts"),
    )
}

/// `daq-foxglove` on a free port with `args`, its standard error kept in
/// `log`; returns it and the port it printed.
fn bridge(prefix: &str, args: &[&str], log: &std::path::Path) -> (KillOnDrop, u16) {
    let mut child = KillOnDrop(
        Command::new(workspace_binary("daq-foxglove"))
            .args(["--ipc-prefix", prefix, "--port", "0", "--duration", "120"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).expect("log file"))
            .spawn()
            .expect("daq-foxglove starts"),
    );
    let stdout = child.0.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout).read_line(&mut line).expect("a line");
    // "daq-foxglove: serving ws://127.0.0.1:PORT (commands ...)", or
    // ws://[::1]:PORT
    let port = line
        .split(' ')
        .find_map(|word| word.strip_prefix("ws://"))
        .and_then(|address| address.rsplit(':').next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| {
            panic!(
                "no port in {line:?}: {}",
                std::fs::read_to_string(log).unwrap_or_default()
            )
        });
    (child, port)
}

/// Runs the client against `port` for `seconds` of state, then `call` (if
/// any) and `extra`'s requests; its summary.
fn client(port: u16, seconds: u32, call: Option<&str>, extra: &[&str]) -> Value {
    let out = Command::new("node")
        .arg("client.mjs")
        .args(["--url", &format!("ws://127.0.0.1:{port}")])
        .args(["--seconds", &seconds.to_string()])
        .args(call.into_iter().flat_map(|c| ["--call", c]))
        .args(extra)
        .current_dir(client_dir())
        .output()
        .expect("node runs");
    assert!(
        out.status.success(),
        "client: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "client's summary: {e}: {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// The bridge's standard error so far.
fn bridge_log(log: &std::path::Path) -> String {
    std::fs::read_to_string(log).unwrap_or_default()
}

fn number(v: &Value) -> f64 {
    v.as_f64()
        .or_else(|| v.as_str().and_then(|s| s.parse().ok()))
        .expect("a number")
}

/// The state ticks' own rate as the client received them, Hz.
fn received_rate(state: &Value) -> f64 {
    let span_ns = number(&state["lastTimeNs"]) - number(&state["firstTimeNs"]);
    (number(&state["count"]) - 1.0) / (span_ns * 1e-9)
}

fn channel<'a>(summary: &'a Value, topic: &str) -> &'a Value {
    summary["channels"]
        .as_array()
        .and_then(|cs| cs.iter().find(|c| c["topic"] == topic))
        .unwrap_or_else(|| panic!("{topic} is not advertised: {}", summary["channels"]))
}

#[test]
fn every_channel_with_the_recorders_schema_every_tick_at_full_rate_a_disarm_and_the_gains() {
    require_client();
    let prefix = unique_prefix("foxglove-full");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (_bridge, port) = bridge(&prefix, &["--allow-commands"], &log);
    let summary = client(
        port,
        10,
        Some("disarm"),
        &["--set", "joint.kp=0.05,joint.kp=5"],
    );
    let bridge_log = std::fs::read_to_string(&log).unwrap_or_default();
    println!("bridge: {bridge_log}");
    assert_eq!(summary["errors"], Value::Array(vec![]), "{summary}");

    // Every channel with its schema: the recorder's own, byte for byte.
    for c in [
        schema::STATE,
        schema::HEALTH,
        schema::EVENTS,
        schema::CONFIG,
    ] {
        let advertised = channel(&summary, c.topic);
        assert_eq!(advertised["encoding"], "json", "{advertised}");
        assert_eq!(advertised["schemaEncoding"], "jsonschema", "{advertised}");
        assert_eq!(advertised["schemaName"], c.name, "{advertised}");
        assert_eq!(
            advertised["schema"].as_str().map(str::as_bytes),
            Some((c.schema)().as_slice()),
            "{} is not the recorder's schema",
            c.topic
        );
    }
    let log_channel = channel(&summary, "rig/log");
    assert_eq!(log_channel["schemaName"], "foxglove.Log");
    assert_eq!(log_channel["schemaEncoding"], "protobuf");
    assert_eq!(channel(&summary, "daq-foxglove/stats")["encoding"], "json");
    for topic in [
        "rig/state",
        "rig/health",
        "rig/events",
        "rig/config",
        "rig/log",
        "daq-foxglove/stats",
    ] {
        assert!(
            summary["topics"][topic].as_u64().is_some_and(|n| n > 0),
            "nothing received on {topic}: {}",
            summary["topics"]
        );
    }
    let toml = summary["config"]["toml"]
        .as_str()
        .expect("the config's TOML");
    daq::Config::from_toml_str(toml).expect("the announced configuration parses");

    // Every tick, in order, over 10 s.
    let state = &summary["state"];
    let span = number(&state["lastSeq"]) - number(&state["firstSeq"]) + 1.0;
    let fraction = number(&state["count"]) / span;
    println!(
        "state: {} of {span} ticks ({:.3} %), {:.1} Hz, latency {}",
        state["count"],
        fraction * 100.0,
        received_rate(state),
        state["latencyUs"]
    );
    assert_eq!(state["outOfOrder"], 0, "{state}");
    let seconds = (number(&state["lastTimeNs"]) - number(&state["firstTimeNs"])) * 1e-9;
    assert!(seconds >= 9.9, "10 s of the ticks' time: {state}");
    assert!(fraction >= 0.99, "{fraction} of the ticks: {state}");

    // The disarm went through: its answer, the state's, and the log's.
    let call = &summary["call"];
    assert_eq!(call["ok"], true, "{call}");
    assert_eq!(call["response"]["accepted"], true, "{call}");
    assert_eq!(call["response"]["state"], "disabled", "{call}");
    // The client may connect within the arming ramp's 0.2 s (CI's fresh
    // machine did, at tick 196): armed, then balancing, then disabled.
    let states: Vec<u64> = state["states"]
        .as_array()
        .expect("states")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert!(
        states == [2, 0] || states == [1, 2, 0],
        "balancing (after the ramp's end, if the client saw it), then disabled: {state}"
    );
    let logged: Vec<&str> = summary["log"]
        .as_array()
        .expect("log")
        .iter()
        .filter_map(|l| l["message"].as_str())
        .collect();
    assert!(
        logged.contains(&"state: balancing") && logged.contains(&"state: disabled"),
        "{logged:?}"
    );
    check_parameters(&summary);
}

/// The gains as parameters: the announced ones, a set within
/// `[control.bounds]` applied, one beyond them refused by the daemon (its
/// reason in an error status) and the value left as it was.
fn check_parameters(summary: &Value) {
    let names: Vec<&str> = summary["parameters"]
        .as_array()
        .unwrap_or_else(|| panic!("no parameters: {summary}"))
        .iter()
        .filter_map(|p| p["name"].as_str())
        .collect();
    assert_eq!(
        names,
        ["joint.kp", "joint.kv", "operational.kp", "operational.kv"]
    );
    let sets = summary["sets"].as_array().expect("sets");
    assert_eq!(sets.len(), 2, "{sets:?}");
    let value = |set: &Value| set["answer"][0]["value"].as_f64();
    assert_eq!(value(&sets[0]), Some(0.05), "{}", sets[0]);
    assert_eq!(sets[0]["statuses"], Value::Array(vec![]), "{}", sets[0]);
    assert_eq!(value(&sets[1]), Some(0.05), "unchanged: {}", sets[1]);
    let refusal = &sets[1]["statuses"][0];
    assert_eq!(refusal["level"], 2, "an error: {}", sets[1]);
    assert!(
        refusal["message"]
            .as_str()
            .is_some_and(|m| m.starts_with("refused by daqd: ")),
        "{}",
        sets[1]
    );
}

#[test]
fn a_decimated_state_keeps_its_rate_and_no_command_without_the_flag() {
    require_client();
    let prefix = unique_prefix("foxglove-slow");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (_bridge, port) = bridge(&prefix, &["--state-rate", "200"], &log);
    let summary = client(port, 5, Some("disarm"), &["--times"]);
    println!(
        "bridge: {}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    assert_eq!(summary["errors"], Value::Array(vec![]), "{summary}");
    let state = &summary["state"];
    let times: Vec<f64> = state["timesNs"]
        .as_array()
        .expect("times")
        .iter()
        .map(number)
        .collect();
    // The rate while the daemon ticked: a stall of the daemon's own loop
    // on this shared machine (no tick for more than two periods) is left
    // out of the span, and counted.
    let period_ns = 1e9 / 200.0;
    let (mut span_ns, mut intervals, mut stalls) = (0.0, 0.0, 0);
    for pair in times.windows(2) {
        let dt = pair[1] - pair[0];
        if dt > 2.0 * period_ns {
            stalls += 1;
        } else {
            span_ns += dt;
            intervals += 1.0;
        }
    }
    let rate = intervals / (span_ns * 1e-9);
    println!(
        "decimated state: {} messages, {rate:.3} Hz over {:.3} s, {stalls} stalls left out, {:.3} Hz overall",
        times.len(),
        span_ns * 1e-9,
        received_rate(state)
    );
    assert!(times.len() >= 900, "5 s at 200 Hz: {}", times.len());
    assert!(
        f64::from(stalls) <= intervals * 0.02,
        "{stalls} stalls in {intervals} intervals"
    );
    assert!((rate - 200.0).abs() <= 2.0, "asked 200 Hz, got {rate}");
    // What the bridge served of what it received: a fifth while the
    // daemon keeps its rate (a stall of its loop skips ticks, not slots,
    // so this is only printed; the rate above is the measure).
    let stats = &summary["lastStats"];
    let served = number(&stats["served_ticks"]) / number(&stats["received_ticks"]);
    println!("served {served:.4} of the ticks: {stats}");

    // No services, no parameters: a call is refused and nothing changed.
    let capabilities = summary["serverInfo"]["capabilities"]
        .as_array()
        .expect("capabilities");
    assert!(capabilities.is_empty(), "{capabilities:?}");
    assert_eq!(summary["services"], Value::Array(vec![]));
    let call = &summary["call"];
    assert_eq!(call["ok"], false, "{call}");
    assert!(
        call["message"].as_str().is_some_and(|m| !m.is_empty()),
        "{call}"
    );
    // Armed only if the client came within the ramp's 0.2 s.
    let states = &state["states"];
    assert!(
        *states == serde_json::json!([2]) || *states == serde_json::json!([1, 2]),
        "still balancing: {state}"
    );
}

#[test]
fn a_client_that_stops_reading_costs_the_bridge_and_the_other_clients_nothing() {
    require_client();
    let prefix = unique_prefix("foxglove-stall");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (_bridge, port) = bridge(&prefix, &[], &log);
    // One client stops reading from 1 s to 7 s; the other reads throughout.
    let stalled = std::thread::spawn(move || client(port, 10, None, &["--stall", "6"]));
    let reader = client(port, 10, None, &[]);
    let stalled = stalled.join().expect("the stalled client");
    let state = &reader["state"];
    let span = number(&state["lastSeq"]) - number(&state["firstSeq"]) + 1.0;
    let fraction = number(&state["count"]) / span;
    let s = &stalled["state"];
    println!(
        "reader: {fraction:.4} of {span} ticks; stalled client: {} received, {} missed (it counts them from seq); bridge: {}",
        s["count"], s["missing"], reader["lastStats"]
    );
    assert_eq!(state["outOfOrder"], 0, "{state}");
    assert!(fraction >= 0.99, "the reader got {fraction}: {state}");
    assert_eq!(s["outOfOrder"], 0, "{s}");
    // Nothing was lost before the server's per-client outboxes.
    let stats = &reader["lastStats"];
    assert_eq!(stats["dropped_by_ring"], 0, "{stats}");
    assert!(
        number(&stats["missed_by_subscriber"]) <= 0.01 * number(&stats["received_ticks"]),
        "{stats}"
    );
}

#[test]
fn bad_arguments_are_refused_with_one_line_naming_the_flag() {
    for (args, flag) in [
        (&["--state-rate", "0"][..], "--state-rate"),
        (&["--state-rate", "nan"][..], "--state-rate"),
        (&["--duration", "0"][..], "--duration"),
        (&["--bind", "localhost:80"][..], "--bind"),
        (&["--port", "70000"][..], "--port"),
        (&["--client-backlog", "0"][..], "--client-backlog"),
        (&["--client-backlog", "1000000"][..], "--client-backlog"),
    ] {
        let out = Command::new(workspace_binary("daq-foxglove"))
            .args(args)
            .output()
            .expect("daq-foxglove runs");
        let text = String::from_utf8_lossy(&out.stderr);
        println!("{args:?}: {text}");
        assert_eq!(out.status.code(), Some(2), "{args:?}: {text}");
        assert!(text.contains(flag), "{args:?}: {text}");
        assert!(!text.contains("panicked"), "{args:?}: {text}");
    }
}

#[test]
fn the_layout_shows_only_fields_and_topics_the_bridge_serves() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/foxglove-layout.json");
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let schemas = [
        (schema::STATE.topic, schema::tick_state()),
        (schema::HEALTH.topic, schema::health()),
    ];
    let panels = layout["configById"].as_object().expect("panels");
    let mut checked = 0;
    for (id, panel) in panels {
        if let Some(topic) = panel["topicToRender"].as_str() {
            assert_eq!(topic, "rig/log", "{id}");
        }
        let paths = panel["paths"].as_array().into_iter().flatten();
        for value in paths
            .chain(std::iter::once(&panel["xAxisPath"]))
            .filter_map(|p| p["value"].as_str())
        {
            // "rig/state".field
            let (topic, field) = value
                .strip_prefix('"')
                .and_then(|v| v.split_once("\"."))
                .unwrap_or_else(|| panic!("{id}: {value}"));
            let field = field.split('[').next().unwrap_or(field);
            let (_, schema) = schemas
                .iter()
                .find(|(t, _)| *t == topic)
                .unwrap_or_else(|| panic!("{id}: the bridge serves no {topic}"));
            let schema: Value = serde_json::from_slice(schema).unwrap();
            assert!(
                schema["properties"].get(field).is_some(),
                "{id}: {topic} has no {field}"
            );
            checked += 1;
        }
    }
    assert!(checked >= 7, "{checked} paths");
}

/// The disarm's answer and what the state said after it: accepted, and
/// the daemon disabled.
fn check_disarmed(summary: &Value) {
    let call = &summary["call"];
    assert_eq!(call["ok"], true, "{call}");
    assert_eq!(call["response"]["accepted"], true, "{call}");
    assert_eq!(call["response"]["state"], "disabled", "{call}");
    let states = summary["state"]["states"].as_array().expect("states");
    assert_eq!(
        states.last(),
        Some(&Value::from(0)),
        "disabled after: {}",
        summary["state"]
    );
}

#[test]
fn a_disarm_behind_a_flood_of_calls_on_the_same_connection_is_accepted() {
    require_client();
    let prefix = unique_prefix("foxglove-flood");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (_bridge, port) = bridge(&prefix, &["--allow-commands"], &log);
    // 200 controller calls, then a disarm, back to back on one connection.
    let summary = client(port, 2, Some("disarm"), &["--flood", "200"]);
    let flood = &summary["flood"];
    println!("flood: {flood}; disarm: {}", summary["call"]);
    assert_eq!(summary["errors"], Value::Array(vec![]), "{summary}");
    check_disarmed(&summary);
    // The bridge answered what it would not hold with its own reason, not
    // the SDK's refusal.
    assert_eq!(flood["sent"], 200, "{flood}");
    let failures = flood["failures"].as_object().expect("failures");
    assert!(
        failures.keys().all(|m| m.starts_with("busy: ")),
        "{flood}: {}",
        bridge_log(&log)
    );
}

#[test]
fn a_disarm_is_accepted_whatever_its_body_or_encoding() {
    require_client();
    let prefix = unique_prefix("foxglove-body");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (_bridge, port) = bridge(&prefix, &["--allow-commands"], &log);
    for (body, encoding) in [
        (r#"{"extra":1}"#, "json"),
        ("null", "json"),
        ("[]", "json"),
        ("not JSON at all", "json"),
        ("\u{1}\u{2}", "cbor"),
        ("{}", "protobuf"),
    ] {
        let summary = client(
            port,
            1,
            Some("disarm"),
            &["--request", body, "--encoding", encoding],
        );
        println!("disarm {body:?} in {encoding}: {}", summary["call"]);
        assert_eq!(summary["errors"], Value::Array(vec![]), "{summary}");
        check_disarmed(&summary);
    }
}

#[test]
fn a_state_rate_at_the_loop_rate_serves_every_tick() {
    require_client();
    let prefix = unique_prefix("foxglove-rate");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    for rate in ["1000", "2000"] {
        let (bridge_child, port) = bridge(&prefix, &["--state-rate", rate], &log);
        let summary = client(port, 4, None, &[]);
        drop(bridge_child);
        let stats = &summary["lastStats"];
        let state = &summary["state"];
        println!(
            "--state-rate {rate}: {stats}; the client got {} with {} missing",
            state["count"], state["missing"]
        );
        assert_eq!(summary["errors"], Value::Array(vec![]), "{summary}");
        assert!(number(&stats["served_ticks"]) > 0.0, "{stats}");
        assert_eq!(stats["decimated_ticks"], 0, "--state-rate {rate}: {stats}");
        assert!(
            bridge_log(&log).contains("every tick goes out"),
            "{}",
            bridge_log(&log)
        );
    }
}

#[test]
fn an_ipv6_address_is_printed_in_brackets() {
    let prefix = unique_prefix("foxglove-v6");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let mut child = KillOnDrop(
        Command::new(workspace_binary("daq-foxglove"))
            .args(["--ipc-prefix", &prefix, "--port", "0", "--duration", "30"])
            .args(["--bind", "::1"])
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&log).expect("log file"))
            .spawn()
            .expect("daq-foxglove starts"),
    );
    let mut line = String::new();
    BufReader::new(child.0.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("a line");
    println!("{line}{}", bridge_log(&log));
    // A machine without an IPv6 loopback gets the refusal that names the
    // flags, and an exit that is not 0: that is what is checked there.
    if bridge_log(&log).contains("cannot listen there") {
        println!("no IPv6 loopback here: the refusal is checked instead");
        assert!(
            bridge_log(&log).contains("--bind ::1 --port 0: cannot listen there"),
            "{}",
            bridge_log(&log)
        );
        assert_ne!(child.0.wait().expect("it exits").code(), Some(0));
    } else {
        assert!(line.contains("serving ws://[::1]:"), "{line}");
    }
}

#[test]
fn a_gain_set_from_foxglove_keeps_the_other_gain_daqctl_set() {
    require_client();
    let prefix = unique_prefix("foxglove-gains");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (_bridge, port) = bridge(&prefix, &["--allow-commands"], &log);
    // daqctl sets both joint gains; Foxglove then sets kv alone.
    let mut daqctl = None;
    for _ in 0..100 {
        let out = Command::new(workspace_binary("daqctl"))
            .args(["--ipc-prefix", &prefix, "gains", "joint", "0.06", "0.004"])
            .output()
            .expect("daqctl runs");
        if out.status.success() {
            daqctl = Some(out);
            break;
        }
        // The daemon serves commands once its loop runs.
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    let daqctl = daqctl.expect("daqctl gains accepted");
    println!("daqctl: {}", String::from_utf8_lossy(&daqctl.stdout));
    let summary = client(
        port,
        1,
        Some("controller"),
        &[
            "--request",
            r#"{"mode":"joint"}"#,
            "--set",
            "joint.kv=0.005",
        ],
    );
    println!(
        "parameters: {}; sets: {}",
        summary["parameters"], summary["sets"]
    );
    assert_eq!(summary["errors"], Value::Array(vec![]), "{summary}");
    let parameter = |name: &str| {
        summary["parameters"]
            .as_array()
            .and_then(|ps| ps.iter().find(|p| p["name"] == name))
            .and_then(|p| p["value"].as_f64())
    };
    // The bridge saw daqctl's gains.
    assert_eq!(
        parameter("joint.kp"),
        Some(0.06),
        "{}",
        summary["parameters"]
    );
    assert_eq!(
        parameter("joint.kv"),
        Some(0.004),
        "{}",
        summary["parameters"]
    );
    let set = &summary["sets"][0];
    assert_eq!(set["statuses"], Value::Array(vec![]), "{set}");
    assert_eq!(set["answer"][0]["value"].as_f64(), Some(0.005), "{set}");
    // The daemon's configuration after the set: daqctl's kp kept.
    let config = daq::Config::from_toml_str(
        summary["config"]["toml"]
            .as_str()
            .expect("the config's TOML"),
    )
    .expect("the announced configuration parses");
    let joint = &config.control.joint;
    assert_eq!((joint.kp, joint.kv), (0.06, 0.005), "{}", summary["config"]);
}

#[test]
fn a_flood_of_subscriptions_is_summarised_in_the_bridges_log() {
    require_client();
    let prefix = unique_prefix("foxglove-churn");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (bridge_child, port) = bridge(&prefix, &[], &log);
    let started = std::time::Instant::now();
    let summary = client(port, 2, None, &["--churn", "5000"]);
    println!(
        "statuses: {} errors: {}",
        summary["statuses"].as_array().map_or(0, Vec::len),
        summary["errors"]
    );
    // The bridge's last summaries, at most a second later, then its end.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let seconds = started.elapsed().as_secs_f64();
    drop(bridge_child);
    assert_eq!(summary["errors"], Value::Array(vec![]), "{summary}");
    let text = bridge_log(&log);
    let lines: Vec<&str> = text.lines().filter(|l| l.contains("subscri")).collect();
    println!(
        "5000 subscribe/unsubscribe pairs over {seconds:.1} s: {} lines:\n{}",
        lines.len(),
        lines.join("\n")
    );
    // At most one line a second of each kind (and the first of each).
    assert!(
        lines.len() as f64 <= 2.0 * (seconds + 2.0),
        "{} lines in {seconds} s",
        lines.len()
    );
    // Every one of them counted.
    let counted = |kind: &str| -> u64 {
        lines
            .iter()
            .filter(|l| l.contains(kind))
            .map(|l| {
                l.trim_start_matches("daq-foxglove: ")
                    .split(' ')
                    .next()
                    .and_then(|n| n.parse().ok())
                    .unwrap_or(1)
            })
            .sum()
    };
    assert!(counted("unsubscri") >= 5000, "{lines:?}");
}

/// A client of the Foxglove protocol on a bare TCP socket: it upgrades,
/// reads the bridge's advertisements, subscribes to every channel, and
/// then never reads again.
fn never_reading_client(port: u16) -> std::net::TcpStream {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).expect("connects");
    write!(
        s,
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    )
    .unwrap();
    let mut buf = Vec::new();
    let mut chunk = [0u8; 65536];
    let mut fill = |s: &mut std::net::TcpStream, buf: &mut Vec<u8>| match s.read(&mut chunk) {
        Ok(0) => panic!("the bridge closed the connection during the handshake"),
        Ok(n) => {
            buf.extend_from_slice(&chunk[..n]);
            true
        }
        Err(_) => false, // the read timeout: nothing more came
    };
    while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
        fill(&mut s, &mut buf);
    }
    let end = buf.windows(4).position(|w| w == b"\r\n\r\n").unwrap() + 4;
    assert!(
        buf.starts_with(b"HTTP/1.1 101"),
        "{}",
        String::from_utf8_lossy(&buf[..end])
    );
    buf.drain(..end);
    // Server frames (unmasked): the advertisements first; after the first,
    // whatever else comes within half a second.
    let mut channels = Vec::new();
    loop {
        let frame = (buf.len() >= 2).then(|| {
            let (len, at): (usize, usize) = match buf[1] & 0x7f {
                126 if buf.len() >= 4 => (u16::from_be_bytes([buf[2], buf[3]]) as usize, 4),
                127 if buf.len() >= 10 => (
                    u64::from_be_bytes(buf[2..10].try_into().unwrap()) as usize,
                    10,
                ),
                n if n < 126 => (n as usize, 2),
                _ => (usize::MAX, 0),
            };
            (buf.len() >= at.saturating_add(len)).then_some((buf[0] & 0x0f, at, len))
        });
        match frame.flatten() {
            Some((op, at, len)) => {
                if op == 1 {
                    let msg: Value = serde_json::from_slice(&buf[at..at + len]).unwrap();
                    if msg["op"] == "advertise" {
                        let ids = msg["channels"].as_array().unwrap().iter();
                        channels.extend(ids.map(|c| c["id"].as_u64().unwrap()));
                        s.set_read_timeout(Some(std::time::Duration::from_millis(500)))
                            .unwrap();
                    }
                }
                buf.drain(..at + len);
            }
            None => {
                if !fill(&mut s, &mut buf) {
                    break;
                }
            }
        }
    }
    assert!(!channels.is_empty(), "no channel advertised");
    let subscriptions: Vec<Value> = channels
        .iter()
        .enumerate()
        .map(|(i, c)| serde_json::json!({"id": i + 1, "channelId": c}))
        .collect();
    let text = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions}).to_string();
    // A client frame: text, masked (with a zero mask: the payload as is).
    let mut frame = vec![0x81u8];
    match text.len() {
        n if n < 126 => frame.push(0x80 | n as u8),
        n => {
            frame.push(0x80 | 126);
            frame.extend_from_slice(&(n as u16).to_be_bytes());
        }
    }
    frame.extend_from_slice(&[0, 0, 0, 0]);
    frame.extend_from_slice(text.as_bytes());
    s.write_all(&frame).unwrap();
    s
}

/// The TCP state of `s` (TCP_INFO's first byte: 1 is established).
fn tcp_state(s: &std::net::TcpStream) -> u8 {
    use std::os::fd::AsRawFd;
    let mut info = [0u8; 256];
    let mut len = info.len() as libc::socklen_t;
    // SAFETY: getsockopt(2) writes at most `len` bytes into `info`.
    let asked = unsafe {
        libc::getsockopt(
            s.as_raw_fd(),
            libc::IPPROTO_TCP,
            libc::TCP_INFO,
            info.as_mut_ptr().cast(),
            &raw mut len,
        )
    };
    assert_eq!(asked, 0, "TCP_INFO");
    info[0]
}

#[test]
fn a_client_that_never_reads_is_closed_and_its_outbox_freed() {
    let prefix = unique_prefix("foxglove-idle");
    let log = BridgeLog::new(&prefix);
    let _daemon = daemon(&prefix);
    let (_bridge, port) = bridge(&prefix, &[], &log);
    let idle = never_reading_client(port);
    let me = idle.local_addr().unwrap().to_string();
    // Its outbox fills in a second, its socket buffers soon after; the
    // bridge closes it once it has acknowledged nothing for STALL_LIMIT
    // (10 s). Looked at every half second; the bridge's own --duration
    // (120 s) is the guard against waiting for ever.
    let closed = (0..240).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(500));
        tcp_state(&idle) != 1
    });
    let said = bridge_log(&log);
    assert!(closed, "still connected after 120 s: {said}");
    assert!(
        said.contains(&format!(
            "closed the connection of {me}: it read nothing for 10 s"
        )),
        "{said}"
    );
}
