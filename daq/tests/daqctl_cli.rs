//! `daqctl` as a newcomer meets it: a prefix given without its trailing
//! `/` names the same services, `status` waits for and prints the health
//! line, and negative numbers need no `--`.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn daqctl(prefix: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", prefix])
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("daqctl {args:?}: {:?}: {text}", out.status.code());
    (out.status.code(), text)
}

#[test]
fn a_prefix_without_its_slash_status_with_health_and_negative_numbers() {
    // No trailing slash: the services are `<prefix>/state`, ...
    let prefix = format!("ctl-{}", std::process::id());
    let mut child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "60", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut with_slash = daq::Config::default().ipc;
    with_slash.prefix = format!("{prefix}/");
    let node = daq_ipc::node(&with_slash, "ctl_test").unwrap();
    let subscriber = daq_ipc::open_state_subscriber(&node, &with_slash, 16).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !matches!(subscriber.receive(), Ok(Some(_))) {
        assert!(Instant::now() < deadline, "nothing on {prefix}/state");
        std::thread::sleep(Duration::from_millis(10));
    }
    let (code, text) = daqctl(&prefix, &["status"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains(" pym ") && text.contains(" force "), "{text}");
    assert!(
        text.lines().any(|l| l.starts_with("ticks ")),
        "no health line: {text}"
    );
    let (code, text) = daqctl(&prefix, &["place-mass", "0.2", "-0.03", "0.03"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.starts_with("accepted: mass placed"), "{text}");
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert!(child.wait().unwrap().success());
}

/// What `daqctl status` printed, once it shows `want` (the body falls over
/// a second or two after the trip).
fn status_until(prefix: &str, want: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (code, text) = daqctl(prefix, &["status"]);
        if code == Some(0) && text.contains(want) {
            return text;
        }
        assert!(
            Instant::now() < deadline,
            "status never showed {want:?}: {text}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn a_timing_fault_explains_itself_and_the_fallen_body_stands_up_again() {
    let prefix = format!("ctl-fall-{}/", std::process::id());
    let config = std::env::temp_dir().join(format!("ctl-fall-{}.toml", std::process::id()));
    // The embedded default with the real rig's blind limit (50 ticks), the
    // device stalling for 300 ms at 1 s: far more deadlines in a row.
    std::fs::write(
        &config,
        format!(
            "{}\n[supervisor]\ntiming_fault_ticks = 50\n[mock.fault]\nkind = \"stall\"\nstart_s = 1.0\nduration_ms = 300.0\n",
            daq::config::DEFAULT_TOML
        ),
    )
    .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "120", "--ipc-prefix", &prefix])
        .arg("--config")
        .arg(&config)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let text = status_until(&prefix, "stand-up first");
    let why = text
        .lines()
        .find(|l| l.starts_with("fault at seq "))
        .unwrap_or_else(|| panic!("no cause line: {text}"));
    assert!(
        why.contains("timing fault: ")
            && why.contains(" deadlines missed in a row, the longest stall ")
            && why.ends_with(" ms; limit supervisor.timing_fault_ticks = 50"),
        "{why}"
    );
    // The figures: at least the limit missed, and a wake about as late as
    // the 300 ms stall (printed, not bounded above: the machine may add).
    let misses: u32 = why
        .split("timing fault: ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    let late_ms: f64 = why
        .split("the longest stall ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    eprintln!("judged: {misses} misses, a {late_ms} ms stall");
    assert!(misses >= 50 && late_ms >= 250.0, "{why}");
    // Out of the fault without a restart: clear, stand up, arm.
    assert_eq!(
        daqctl(&prefix, &["arm"]).0,
        Some(1),
        "arm with a fault latched"
    );
    assert_eq!(daqctl(&prefix, &["clear-fault"]).0, Some(0));
    let (code, text) = daqctl(&prefix, &["arm"]);
    assert!(code == Some(1) && text.contains("upright"), "{text}");
    let (code, text) = daqctl(&prefix, &["stand-up"]);
    assert!(
        code == Some(0) && text.contains("upright at rest"),
        "{text}"
    );
    let (code, text) = daqctl(&prefix, &["arm"]);
    assert!(
        code == Some(0) && text.starts_with("accepted: armed"),
        "{text}"
    );
    let text = status_until(&prefix, "state balancing");
    assert!(text.contains("faults none"), "{text}");
    // Standing up while driven is refused.
    let (code, text) = daqctl(&prefix, &["stand-up"]);
    assert!(code == Some(1) && text.contains("disarm first"), "{text}");
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    // The status line said the same, with the way out.
    assert!(
        stderr.lines().any(|l| l.contains(" FAULT (")
            && l.contains(" deadlines missed in a row, the longest stall ")
            && l.contains("-- output off; to go on: daqctl clear-fault, then daqctl arm")),
        "{stderr}"
    );
    assert!(
        stderr.contains("daqd: first fault at seq ")
            && stderr.contains(" deadlines missed in a row, the longest stall "),
        "the summary names the first fault's cause: {stderr}"
    );
    let _ = std::fs::remove_file(&config);
}

#[test]
fn a_timeout_beyond_an_hour_is_refused_and_a_closed_pipe_ends_quietly() {
    let (code, text) = daqctl("none/", &["--timeout", "1e308", "status"]);
    assert_eq!(code, Some(2), "{text}");
    assert!(
        text.contains("--timeout: expected seconds above 0 and at most 3600, got 1e308"),
        "{text}"
    );
    // Its output into a pipe closed at once: no panic (exit 101), as `|
    // head -1` meets it; SIGPIPE ends it as it ends any Unix tool.
    common::ends_quietly_on_a_closed_pipe(Command::new(env!("CARGO_BIN_EXE_daqctl")).arg("--help"));
}

#[test]
fn a_calibration_path_keeps_its_symbolic_link_and_a_non_utf8_one_is_refused_by_name() {
    use std::os::unix::ffi::OsStrExt;
    let prefix = format!("ctl-link-{}/", std::process::id());
    let mut child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "60", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // A file at the end of a path longer than a command's text, and a
    // short link to it: the link is what daqctl sends (its refusal had
    // advised the link, then resolved it back to the long path).
    let base = std::env::temp_dir().join(format!("ctl-link-{}", std::process::id()));
    let deep = base.join("d".repeat(100)).join("e".repeat(40));
    std::fs::create_dir_all(&deep).unwrap();
    let file = deep.join("calibration.toml");
    std::fs::write(&file, "not a calibration\n").unwrap();
    assert!(file.as_os_str().len() > 127);
    let link = base.join("cal.toml");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&file, &link).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let text = loop {
        let (code, text) = daqctl(&prefix, &["load-calibration", link.to_str().unwrap()]);
        if code != Some(2) || Instant::now() > deadline {
            break text;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(!text.contains("bytes long"), "{text}");
    assert!(text.contains(&link.display().to_string()), "{text}");
    // A reason longer than a reply holds (the path, the key, every field
    // expected) is given whole, not cut at 96 bytes.
    std::fs::write(&file, "[cells]\nbogus = 1\n").unwrap();
    let whole = daq::calibration_file::CalibrationFile::load(&link)
        .unwrap_err()
        .to_string();
    assert!(whole.len() > 96, "{whole}");
    let (code, text) = daqctl(&prefix, &["load-calibration", link.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.starts_with(&format!("refused: {whole} (state ")),
        "{text}\nnot the whole reason: {whole}"
    );
    // A name that is not UTF-8 is refused by daqctl, not changed into
    // another file's.
    let odd = base.join(std::ffi::OsStr::from_bytes(b"\xff.toml"));
    std::fs::write(&odd, "x").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", &prefix, "load-calibration"])
        .arg(&odd)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("the path is not UTF-8"), "{err}");
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert!(child.wait().unwrap().success());
    let _ = std::fs::remove_dir_all(&base);
}

/// The README's `daqd ... &` then a command at once: the command waits for
/// the daemon that is starting (its request, sent before the daemon
/// served, is sent again), and `status` on a daemon that answers at once
/// says nothing of waiting.
#[test]
fn a_command_right_after_daqd_starts_waits_for_it_and_status_is_quiet() {
    let prefix = format!("ctl-start-{}/", std::process::id());
    let mut child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "60", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let (code, text) = daqctl(&prefix, &["--timeout", "60", "controller", "joint"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.starts_with("accepted: "), "{text}");
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", &prefix, "status"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(!err.contains("waiting for daqd"), "{err}");
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert!(child.wait().unwrap().success());
}

/// `status` on a loop that stalls says so (from the stop socket), not "is
/// daqd running?".
#[test]
fn status_on_a_stalled_loop_says_that_the_loop_stalls() {
    let prefix = format!("ctl-stall-{}/", std::process::id());
    let config = std::env::temp_dir().join(format!("ctl-stall-{}.toml", std::process::id()));
    std::fs::write(
        &config,
        "[mock.fault]\nkind = \"stall\"\nstart_s = 1.0\nduration_ms = 10000.0\n",
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "60", "--quiet", "--ipc-prefix", &prefix])
        .arg("--config")
        .arg(&config)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let text = loop {
        let (_, text) = daqctl(&prefix, &["--timeout", "0.5", "status"]);
        if text.contains("the loop stalls") {
            break text;
        }
        assert!(Instant::now() < deadline, "never said to stall: {text}");
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(
        text.contains(
            "the loop stalls: daqd answers on its stop socket, but its loop has not ticked for "
        ) && !text.contains("is daqd running?"),
        "{text}"
    );
    // A command the stalled loop cannot answer says so too.
    let (code, text) = daqctl(&prefix, &["--timeout", "0.5", "arm"]);
    assert_eq!(code, Some(2), "{text}");
    assert!(
        text.contains("no reply within 0.5 s: the loop stalls: daqd answers on its stop socket"),
        "{text}"
    );
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let _ = child.wait();
    let _ = std::fs::remove_file(&config);
}

/// After a mock `encoder_glitch` the angle reads off the body's: the way
/// out `daqctl status` gives names `zero-encoder`.
#[test]
fn after_an_encoder_glitch_the_way_out_names_zero_encoder() {
    let prefix = format!("ctl-glitch-{}/", std::process::id());
    let config = std::env::temp_dir().join(format!("ctl-glitch-{}.toml", std::process::id()));
    // 400 counts: 36 deg, beyond the 30 deg angle limit.
    std::fs::write(
        &config,
        "[mock.fault]\nkind = \"encoder_glitch\"\nstart_s = 1.0\ncounts = 400\n",
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "120", "--quiet", "--ipc-prefix", &prefix])
        .arg("--config")
        .arg(&config)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let text = status_until(&prefix, "output off; to go on");
    assert!(
        text.contains(
            "if it then stands but the angle still reads off (an encoder glitch), daqctl zero-encoder before arm"
        ),
        "{text}"
    );
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert!(child.wait().unwrap().success());
    let _ = std::fs::remove_file(&config);
}
