//! `daqd` as a user runs it: SIGTERM switches the output off and exits 0;
//! bad configuration and bad arguments get one clear line and a non-zero
//! exit; `--print-config` and `--check` do what they say.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use daq::Config;
use daq::ipc::{self, flags};
use daq::supervisor::State;

fn daqd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_daqd"))
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daqd-cli-{}-{name}", std::process::id()))
}

#[test]
fn sigterm_switches_the_output_off_and_exits_zero() {
    let prefix = format!("cli-{}-term/", std::process::id());
    let summary = temp("term.json");
    let mut ipc_config = Config::default().ipc;
    ipc_config.prefix = prefix.clone();
    let node = ipc::node(&ipc_config, "cli_test").unwrap();
    let subscriber = ipc::open_state_subscriber(&node, &ipc_config, 1024).unwrap();
    let mut child = daqd()
        .args([
            "--quiet",
            "--duration",
            "60",
            "--ipc-prefix",
            &prefix,
            "--summary-json",
        ])
        .arg(&summary)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until it balances with the output driving the motor.
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut driving = false;
    while !driving {
        assert!(Instant::now() < deadline, "daqd never drove the output");
        while let Ok(Some(s)) = subscriber.receive() {
            driving |= s.flags & flags::OUTPUT_ENABLED != 0
                && State::from_code(s.state) == Some(State::Balancing);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let status = child.wait().unwrap();
    assert!(status.success(), "exit status {status}");
    let mut last = None;
    while let Ok(Some(s)) = subscriber.receive() {
        last = Some(*s.payload());
    }
    let last = last.expect("samples after the signal");
    assert_eq!(
        last.flags & flags::OUTPUT_ENABLED,
        0,
        "the last sample shows the output off"
    );
    assert_eq!(last.v_applied, 0.0);
    let json = std::fs::read_to_string(&summary).unwrap();
    assert!(json.contains("\"output_off\": true"), "{json}");
    assert!(json.contains("\"stopped_by\": \"signal\""), "{json}");
    let _ = std::fs::remove_file(summary);
}

fn run_with_config(name: &str, text: &str) -> (i32, String) {
    let path = temp(name);
    std::fs::write(&path, text).unwrap();
    let out = daqd()
        .arg("--config")
        .arg(&path)
        .arg("--check")
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_bad_config_names_the_file_and_the_key_and_exits_non_zero() {
    let (code, err) = run_with_config("unknown.toml", "[control.joint]\nkp = 0.04\nkp3 = 1\n");
    assert_eq!(code, 2);
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(
        err.contains("unknown.toml: line 3, column 1: unknown field `kp3`"),
        "{err}"
    );
    assert!(err.contains("(in [control.joint])"), "{err}");
    let (code, err) = run_with_config("range.toml", "[supervisor]\nq_limit_deg = 120\n");
    assert_eq!(code, 2);
    assert!(
        err.contains(
            "range.toml: supervisor.q_limit_deg: expected an angle above 0 and at most 80 degrees"
        ),
        "{err}"
    );
    let (code, err) = run_with_config("type.toml", "[loop]\npacing = \"sometimes\"\n");
    assert_eq!(code, 2);
    assert!(err.contains("type.toml: line 2"), "{err}");
    let out = daqd()
        .args(["--config", "/nonexistent/daqd.toml"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/daqd.toml: cannot read"));
}

#[test]
fn bad_arguments_are_refused_with_one_line() {
    for (args, expected) in [
        (
            vec!["--duration", "-3"],
            "--duration: expected a number of seconds > 0",
        ),
        (
            vec!["--scenario", "e9"],
            "--scenario: unknown scenario `e9`",
        ),
        (
            vec!["--port", "/dev/ttyACM0"],
            "--port: the rig is the mock; add --driver serial",
        ),
        (
            vec!["--driver", "serial", "--pacing", "timer"],
            "loop.pacing: expected \"device\" with [driver] kind = \"serial\"",
        ),
    ] {
        let out = daqd().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expected), "{args:?}: {err}");
    }
    let out = daqd().args(["--pacing", "sometimes"]).output().unwrap();
    assert_ne!(out.status.code(), Some(0));
    // A board that is not there: one line naming the port, exit 1.
    let out = daqd()
        .args(["--driver", "serial", "--port", "/dev/no-such-board"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(
        err.trim(),
        "daqd: /dev/no-such-board: cannot open the DAQ board's port: No such file or directory"
    );
}

#[test]
fn printed_config_is_valid_and_check_reports_real_time_capability() {
    let out = daqd()
        .args(["--print-config", "--scenario", "e3"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let config = Config::from_toml_str(&text).unwrap();
    assert_eq!(
        config.control.mode,
        daq::control::ControllerMode::Operational
    );
    assert_eq!(
        config.mock.disturbance,
        drivers::mock::DisturbanceConfig::E3
    );
    let out = daqd().arg("--check").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("configuration: valid"), "{text}");
    assert!(text.contains("SCHED_FIFO:"), "{text}");
    assert!(text.contains("mlockall:"), "{text}");
}
