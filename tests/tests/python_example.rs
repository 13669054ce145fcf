//! `docs/ipc.md` from Python: the shipped example (on the balance_rig
//! package) reads the live state whether it starts before or after the
//! daemon, and the doc's own conformance programs (a minimal subscriber
//! and a minimal command client, through the official iceoryx2 Python
//! bindings), taken from the page as they stand, run against the daemon.
//!
//! CI installs the bindings (`pip install iceoryx2==0.10.0`, `.ci/run`)
//! and the package (`tools/python/ci.sh install`); anywhere, a missing
//! python3 or package fails these tests with the command that installs it.

use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use daq::config::PacingConfig;
use daq_ipc::{self as ipc, event_kind};
use tests::{Daemon, daemon_config};

/// What python3 prints running `probe` (from the temporary folder, so that
/// an import finds the installed package, not a source folder), or why it
/// could not: python3 missing, or `module` not importable.
fn python_probe(probe: &str, module: &str) -> Result<String, String> {
    let out = Command::new("python3")
        .args(["-c", probe])
        .current_dir(std::env::temp_dir())
        .output()
        .map_err(|e| format!("python3 cannot be run ({e})"))?;
    if !out.status.success() {
        return Err(format!(
            "python3 cannot import {module} ({})",
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

/// python3 with the iceoryx2 0.10 bindings must be here: a test without
/// them fails saying what is missing and how to install it, never passes
/// unrun.
fn require_python() {
    let probe = "import importlib.metadata as m, iceoryx2; print(m.version('iceoryx2'))";
    let missing = match python_probe(probe, "iceoryx2") {
        Err(why) => Some(why),
        Ok(version) => {
            (!version.starts_with("0.10.")).then(|| format!("iceoryx2 {version} is installed"))
        }
    };
    if let Some(why) = missing {
        panic!(
            "{why}: these tests need python3 with `pip install iceoryx2==0.10.0` (.ci/run installs it)"
        );
    }
}

/// Fails, with the command that installs it, unless python3 has the
/// balance_rig package the example runs on (`pip install ./tools/python`;
/// `.ci/run` installs it before the tests).
fn require_package() {
    if let Err(why) = python_probe("import balance_rig", "balance_rig") {
        panic!("{why}: the example needs `pip install ./tools/python` (.ci/run installs it)");
    }
}

const EXAMPLE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../examples/python/live_state.py"
);

/// A daemon in timer pacing, as a lab runs it, tolerant of a loaded test
/// machine.
fn timer_config(test: &str) -> daq::Config {
    let mut config = daemon_config(test);
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 0;
    config.supervisor.timing_fault_ticks = 50;
    config
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn python_example_started_after_the_daemon_prints_the_live_state_without_loss() {
    require_package();
    let config = timer_config("python");
    let prefix = config.ipc.prefix.clone();
    let daemon = Daemon::start(config, 20.0);
    let out = Command::new("python3")
        .args([
            EXAMPLE, "--prefix", &prefix, "--count", "5", "--every", "50",
        ])
        .output()
        .expect("python3 runs");
    daemon.stop();
    let summary = daemon.join();
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 5, "{stdout}");
    for line in lines {
        assert!(
            line.contains("balancing") && line.ends_with("lost 0"),
            "{line}"
        );
        let seq: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
        assert_eq!(seq % 50, 0);
        assert!(seq <= summary.published);
    }
}

/// `--count N` prints N lines, also when a wake-up finds a burst of ticks
/// (every tick printed, ten or so a wake-up: it printed the whole burst).
#[test]
fn python_example_prints_exactly_its_count_from_a_burst() {
    require_package();
    let config = timer_config("python-count");
    let prefix = config.ipc.prefix.clone();
    let daemon = Daemon::start(config, 20.0);
    let out = Command::new("python3")
        .args([EXAMPLE, "--prefix", &prefix, "--count", "3", "--every", "1"])
        .output()
        .expect("python3 runs");
    daemon.stop();
    daemon.join();
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let seqs: Vec<u64> = stdout
        .lines()
        .map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(seqs.len(), 3, "{stdout}");
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "{stdout}");
    // Bad arguments: exit 2 and the flag named (a negative count printed
    // nothing and exited 0; a prefix daqd refuses waited for ever).
    for (args, flag) in [
        (&["--count", "-1"][..], "--count"),
        (&["--ipc-prefix", "/abs"][..], "--ipc-prefix"),
        (&["--every", "0"][..], "--every"),
    ] {
        let out = Command::new("python3")
            .arg(EXAMPLE)
            .args(args)
            .output()
            .expect("python3 runs");
        let (_, stderr) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        let last = stderr.lines().last().unwrap_or_default();
        assert!(
            last.starts_with(&format!("live_state.py: error: {flag}: expected")),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn python_example_started_before_the_daemon_waits_for_it_and_does_not_stop_it() {
    require_package();
    let config = timer_config("python-first");
    let prefix = config.ipc.prefix.clone();
    let child = Command::new("python3")
        .args([EXAMPLE, "--ipc-prefix", &prefix, "--count", "3"])
        .args(["--every", "50", "--timeout", "60"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    // It is waiting (it must not create the service) when the daemon
    // starts: the daemon would refuse a service with the example's settings.
    std::thread::sleep(Duration::from_secs(2));
    let daemon = Daemon::start(config, 20.0);
    let out = child.wait_with_output().unwrap();
    daemon.stop();
    let summary = daemon.join();
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stderr.contains(&format!("waiting for daqd on {prefix}state")),
        "{stderr}"
    );
    assert_eq!(stdout.lines().count(), 3, "{stdout}");
    assert!(stdout.lines().all(|l| l.ends_with("lost 0")), "{stdout}");
    assert!(summary.published > 0);
}

/// The first Python block after `heading` in docs/ipc.md.
fn doc_program(heading: &str) -> String {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/ipc.md"))
        .expect("docs/ipc.md");
    let section = &doc[doc
        .find(heading)
        .unwrap_or_else(|| panic!("docs/ipc.md has no `{heading}`"))..];
    let start = section.find("```python\n").expect("a Python block") + "```python\n".len();
    section[start..start + section[start..].find("```").unwrap()].to_owned()
}

/// docs/ipc.md's minimal subscriber, started before a lockstep daemon
/// that waits for it, gets every tick from 1 to the output-off one and the
/// stop event.
#[test]
fn the_doc_subscriber_gets_every_tick_in_order_and_the_stop() {
    require_python();
    let program = doc_program("#### A minimal subscriber");
    let config = daemon_config("doc-subscriber");
    let child = Command::new("python3")
        .args(["-c", &program])
        .env("DAQ_IPC_PREFIX", &config.ipc.prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    // 2 s of lockstep: the daemon waits for this one subscriber (D2).
    let daemon = Daemon::start(config, 2.0);
    let out = child.wait_with_output().unwrap();
    let summary = daemon.join();
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let ticks: Vec<Vec<u64>> = stdout
        .lines()
        .filter_map(|l| l.strip_prefix("tick "))
        .map(|l| l.split(' ').map(|f| f.parse().unwrap()).collect())
        .collect();
    let last_line = stdout.lines().last().unwrap_or("");
    eprintln!(
        "the doc's subscriber printed {} ticks, first {:?}, last {:?}; `{last_line}`; the daemon ran {} ticks",
        ticks.len(),
        ticks.first(),
        ticks.last(),
        summary.ticks
    );
    assert_eq!(summary.ticks, 2000);
    for (i, t) in ticks.iter().enumerate() {
        assert_eq!(t[0], i as u64 + 1, "a gap or a repeat before tick {i}");
        // Time runs on (the output-off sample repeats its tick's time).
        if i > 0 {
            assert!(t[1] >= ticks[i - 1][1], "time went back: {t:?}");
        }
    }
    assert_eq!(ticks.len(), 2001, "2000 ticks and the output-off one");
    let last = ticks.last().unwrap();
    assert_eq!(
        last[3] & u64::from(ipc::flags::OUTPUT_ENABLED),
        0,
        "{last:?}"
    );
    assert_eq!(last_line, "stop 2 last 2001 lost 0");
}

/// Runs the doc's command client with `args` against the daemon of
/// `config`; its output line and exit code.
fn doc_command(program: &str, config: &daq::Config, args: &[&str]) -> (String, Option<i32>) {
    let out = Command::new("python3")
        .args(["-c", program])
        .args(args)
        .env("DAQ_IPC_PREFIX", &config.ipc.prefix)
        .env("DAQ_IPC_ROOT", &config.ipc.root)
        .output()
        .expect("python3 runs");
    let (stdout, stderr) = text(&out);
    eprintln!("command.py {} -> {stdout}{stderr}", args.join(" "));
    (stdout.trim().to_owned(), out.status.code())
}

/// docs/ipc.md's minimal command client, on an iceoryx2 root of its own
/// (N2): its commands are accepted or refused with the daemon's reasons,
/// and each accepted one shows as a COMMAND event (E3).
#[test]
fn the_doc_command_client_is_answered_and_its_commands_show_as_events() {
    require_python();
    let program = doc_program("#### A minimal command client");
    assert!(
        program.contains(&format!("IPC_VERSION = {}\n", ipc::IPC_VERSION)),
        "docs/ipc.md's command client does not send this daemon's IPC_VERSION {}",
        ipc::IPC_VERSION
    );
    let mut config = timer_config("doc-command");
    let root = std::env::temp_dir().join(format!("daq-doc-root-{}", std::process::id()));
    config.ipc.root = root.display().to_string();
    let node = ipc::node(&config.ipc, "doc_command_test").unwrap();
    let events = ipc::open_events_subscriber(&node, &config.ipc).unwrap();
    let daemon = Daemon::start(config.clone(), 60.0);
    let gains = doc_command(&program, &config, &["gains", "0", "0.05", "0.003"]);
    let refused = doc_command(&program, &config, &["gains", "0", "5", "0.003"]);
    let disarm = doc_command(&program, &config, &["disarm"]);
    // The events of the accepted ones, as they come.
    let mut commands = Vec::new();
    let give_up = Instant::now() + Duration::from_secs(30);
    while commands.len() < 2 && Instant::now() < give_up {
        while let Some(e) = events.receive().unwrap() {
            if e.payload().kind == event_kind::COMMAND {
                commands.push(e.payload().code);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    daemon.stop();
    daemon.join();
    drop((events, node));
    let _ = std::fs::remove_dir_all(&root);
    assert_eq!(gains.1, Some(0), "{gains:?}");
    assert!(
        gains.0.starts_with("accepted ") && gains.0.ends_with(" gains set"),
        "{gains:?}"
    );
    assert_eq!(refused.1, Some(1), "{refused:?}");
    assert!(
        refused.0.starts_with("refused ")
            && refused
                .0
                .ends_with("kp = 5 is outside its bounds [0.005, 0.2] (config [control.bounds])"),
        "{refused:?}"
    );
    assert_eq!(disarm.1, Some(0), "{disarm:?}");
    assert!(
        disarm.0.starts_with("accepted ") && disarm.0.ends_with(" disarmed: output off"),
        "{disarm:?}"
    );
    assert_eq!(
        commands,
        [ipc::command_kind::SET_GAINS, ipc::command_kind::DISARM]
    );
}
