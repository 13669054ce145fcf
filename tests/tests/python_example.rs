//! The shipped Python example reads the live state through the official
//! iceoryx2 Python bindings, which proves `docs/ipc.md`'s layout from
//! outside this project's code. CI installs the bindings
//! (`pip install iceoryx2==0.10.0`) and sets `DAQ_REQUIRE_PYTHON=1`; without
//! them elsewhere the test says so and passes.

use std::process::Command;

use daq::config::PacingConfig;
use tests::{Daemon, daemon_config};

fn bindings_present() -> bool {
    tests::python_has("iceoryx2", "iceoryx2==0.10.0")
}

#[test]
fn python_example_prints_the_live_state_without_loss() {
    if !bindings_present() {
        return;
    }
    let mut config = daemon_config("python");
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 0;
    config.supervisor.timing_fault_ticks = 50;
    let prefix = config.ipc.prefix.clone();
    let daemon = Daemon::start(config, 20.0);
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/python/live_state.py"
    );
    let out = Command::new("python3")
        .args([script, "--prefix", &prefix, "--count", "5", "--every", "50"])
        .output()
        .expect("python3 runs");
    daemon.stop();
    let summary = daemon.join();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 5, "{text}");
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

#[test]
fn python_example_started_before_the_daemon_waits_for_it_and_does_not_stop_it() {
    if !bindings_present() {
        return;
    }
    let mut config = daemon_config("python-first");
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 0;
    config.supervisor.timing_fault_ticks = 50;
    let prefix = config.ipc.prefix.clone();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/python/live_state.py"
    );
    let child = Command::new("python3")
        .args([
            script,
            "--ipc-prefix",
            &prefix,
            "--count",
            "3",
            "--every",
            "50",
        ])
        .args(["--timeout", "60"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("python3 runs");
    // It is waiting (it must not create the service) when the daemon starts.
    std::thread::sleep(std::time::Duration::from_secs(2));
    let daemon = Daemon::start(config, 20.0);
    let out = child.wait_with_output().unwrap();
    daemon.stop();
    let summary = daemon.join();
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}\n{err}");
    assert!(err.contains("waiting for daqd"), "{err}");
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(summary.published > 0);
}
