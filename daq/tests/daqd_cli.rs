//! `daqd` as a user runs it: SIGTERM switches the output off and exits 0;
//! bad configuration and bad arguments get one clear line and a non-zero
//! exit; `--print-config` and `--check` do what they say.

mod common;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use daq::Config;
use daq_core::supervisor::State;
use daq_ipc::{self as ipc, flags};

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
    let deadline = Instant::now() + Duration::from_secs(60);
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
    assert!(json.contains("\"cpu_latency_held\": "), "{json}");
    let _ = std::fs::remove_file(summary);
}

/// A daqd that waits for subscribers at its start (`--wait-for-subscribers`)
/// says so, and a SIGTERM then stops it as at any other time: exit 0, the
/// output off (it had waited the whole 30 s, the signal held back, and
/// exited 1).
#[test]
fn sigterm_while_waiting_for_subscribers_stops_daqd_at_once() {
    use std::io::{BufRead, BufReader};
    let prefix = format!("cli-{}-waiting/", std::process::id());
    let summary = temp("waiting.json");
    let mut child = daqd()
        .args([
            "--pacing",
            "lockstep",
            "--wait-for-subscribers",
            "1",
            "--duration",
            "5",
            "--ipc-prefix",
            &prefix,
            "--summary-json",
        ])
        .arg(&summary)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().expect("a line").unwrap();
    assert_eq!(
        first,
        format!(
            "daqd: waiting for 1 subscriber(s) on {prefix}state (at most 30 s; the output is off, and the stop socket is served once they came)"
        )
    );
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = child.wait().unwrap();
    assert!(status.success(), "exit status {status}: {rest:#?}");
    assert!(
        rest.last()
            .is_some_and(|l| l.ends_with("output off; stopped by signal")),
        "{rest:#?}"
    );
    let json = std::fs::read_to_string(&summary).unwrap();
    assert!(json.contains("\"output_off\": true"), "{json}");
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
            "--duration: expected a number of seconds above 0",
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
        daq_core::control::ControllerMode::Operational
    );
    assert_eq!(
        config.mock.disturbance,
        drivers::mock::DisturbanceConfig::E3
    );
    // A CPU this process may use (not always CPU 0 in a cpuset).
    let mine = allowed_cpus(&std::fs::read_to_string("/proc/self/status").unwrap());
    let cpu = rt_loop::parse_cpu_list(&mine).unwrap()[0].to_string();
    let out = daqd()
        .args(["--check", "--cpu", &cpu, "--probe-seconds", "1"])
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    println!("{text}");
    assert!(out.status.success(), "{text}");
    assert!(text.contains("configuration: valid"), "{text}");
    assert!(text.contains("SCHED_FIFO:"), "{text}");
    assert!(text.contains("mlockall:"), "{text}");
    assert!(text.contains("CPU latency:"), "{text}");
    // What the machine can do: each fact, then the probe and its advice.
    assert!(
        text.contains(&format!("machine, for the loop's CPU {cpu}:")),
        "{text}"
    );
    for fact in [
        "preemption",
        "isolated CPU",
        "nohz_full",
        "governor",
        "SMT sibling",
        "RT throttling",
    ] {
        assert!(text.contains(&format!("\n  {fact} ")), "{fact}: {text}");
    }
    assert!(text.contains("wake-up latency over "), "{text}");
    assert!(text.contains("  verdict: "), "{text}");
    assert!(
        text.contains("recommended [supervisor] timing_fault_ticks = "),
        "{text}"
    );
    assert!(
        text.contains("recommended [driver] watchdog_ms = "),
        "{text}"
    );
}

#[test]
fn a_probe_time_out_of_range_is_refused() {
    // Under a second is too few ticks to judge from: refused like a day
    // and more, and a tiny one is named as given, not in 300 digits.
    for (bad, named) in [
        ("-1", "got -1.0"),
        ("nan", "got NaN"),
        ("1e9", "got 1000000000.0"),
        ("0.0001", "got 0.0001"),
        ("0.999", "got 0.999"),
        ("1e-300", "got 1e-300"),
    ] {
        let out = daqd()
            .args(["--check", &format!("--probe-seconds={bad}")])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{bad}: one line: {stderr}");
        assert!(
            stderr.starts_with("daqd: --probe-seconds: expected 0 (no probe) or 1 to 86400 s"),
            "{bad}: {stderr}"
        );
        assert!(stderr.trim_end().ends_with(named), "{bad}: {stderr}");
        assert!(stderr.len() < 200, "{bad}: {stderr}");
        assert!(out.stdout.is_empty(), "{bad}: no verdict");
    }
    let out = daqd()
        .args(["--check", "--probe-seconds", "0"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("latency probe: skipped (--probe-seconds 0)"),
        "{text}"
    );
    assert!(!text.contains("verdict"), "{text}");
}

/// A CPU this machine does not have online: the first one above the
/// online ones (or above the CPUs this process may use), and how the
/// refusal lists them.
fn an_offline_cpu() -> (usize, Option<String>) {
    let online = std::fs::read_to_string("/sys/devices/system/cpu/online")
        .ok()
        .map(|t| t.trim().to_owned());
    let list = online
        .clone()
        .unwrap_or_else(|| allowed_cpus(&std::fs::read_to_string("/proc/self/status").unwrap()));
    let cpus = rt_loop::parse_cpu_list(&list).unwrap();
    (cpus.iter().max().unwrap() + 1, online)
}

#[test]
fn a_cpu_that_is_not_online_is_refused_by_check_and_start() {
    let (cpu, online) = an_offline_cpu();
    assert!(cpu < 1024, "a machine of 1024 CPUs: no CPU to test with");
    let expected = match &online {
        Some(list) => format!("loop.cpu: CPU {cpu} is not online on this machine (online: {list})"),
        None => format!("loop.cpu: CPU {cpu} is not online on this machine (online, as far as"),
    };
    let cpu_arg = cpu.to_string();
    let prefix = format!("cli-{}-offline/", std::process::id());
    for args in [
        vec!["--check", "--cpu", &cpu_arg, "--probe-seconds", "0"],
        vec![
            "--cpu",
            &cpu_arg,
            "--quiet",
            "--duration",
            "1",
            "--ipc-prefix",
            &prefix,
        ],
    ] {
        let out = daqd().args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}{stdout}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: one line: {stderr}");
        assert!(
            stderr.starts_with(&format!("daqd: {expected}")),
            "{args:?}: {stderr}"
        );
        assert!(!stdout.contains("configuration: valid"), "{stdout}");
    }
    // From the file: the file is named; the configuration itself stays
    // valid (it may be meant for another machine).
    let path = temp("offline.toml");
    std::fs::write(&path, format!("[loop]\ncpu = {cpu}\n")).unwrap();
    let out = daqd()
        .arg("--config")
        .arg(&path)
        .args(["--check", "--probe-seconds", "0"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.starts_with(&format!("daqd: {}: {expected}", path.display())),
        "{stderr}"
    );
    let out = daqd()
        .arg("--config")
        .arg(&path)
        .arg("--print-config")
        .output()
        .unwrap();
    assert!(out.status.success());
    let _ = std::fs::remove_file(&path);
}

#[test]
fn require_rt_says_pinning_is_required_only_when_a_cpu_is_set() {
    let out = daqd().arg("--help").output().unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    let line = help
        .lines()
        .skip_while(|l| !l.contains("--require-rt"))
        .take(4)
        .collect::<Vec<_>>()
        .join(" ");
    assert!(!line.contains("pinning are all granted"), "{line}");
    assert!(
        line.contains("SCHED_FIFO, mlockall, the CPU latency QoS"),
        "{line}"
    );
    assert!(
        line.contains("the pinning only when a CPU is set"),
        "{line}"
    );
}

#[test]
fn check_does_not_create_the_iceoryx2_root() {
    let dir = temp("iceoryx2-root");
    std::fs::create_dir_all(&dir).unwrap();
    // Two levels missing, as /run/daqd/iceoryx2 before the unit ran.
    let root = dir.join("daqd/iceoryx2");
    let config = temp("iceoryx2-root.toml");
    std::fs::write(
        &config,
        format!("[ipc]\nroot = {:?}\n", root.display().to_string()),
    )
    .unwrap();
    let out = daqd()
        .arg("--config")
        .arg(&config)
        .args(["--check", "--probe-seconds", "0"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    println!("{text}");
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains(&format!(
            "iceoryx2: root {} does not exist yet: daqd creates it at start ({} exists and this user may write it); --check creates nothing",
            root.display(),
            dir.display()
        )),
        "{text}"
    );
    assert!(
        !dir.join("daqd").exists(),
        "--check created {}",
        root.display()
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&config);
}

/// Runs daqd with `args`, for at most `limit`: a run that outlives it is
/// killed and fails the test. The child's address space is capped at 4 GiB,
/// so that a daemon that did read /dev/zero fails on its own instead of
/// taking the machine's memory.
fn daqd_within(args: &[&std::ffi::OsStr], limit: Duration) -> (Option<i32>, String) {
    use std::os::unix::process::CommandExt;
    let mut command = daqd();
    command
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between
    // fork and exec.
    unsafe {
        command.pre_exec(|| {
            let cap = libc::rlimit {
                rlim_cur: 4 << 30,
                rlim_max: 4 << 30,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &cap) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    let mut child = command.spawn().unwrap();
    let deadline = Instant::now() + limit;
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "daqd {args:?} still ran after {limit:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// `--check`, then a start, of the configuration `text`: both must refuse it
/// with exit 2 and one line that contains every one of `expected`.
fn refused_by_check_and_start(name: &str, text: &str, expected: &[&str]) {
    let path = temp(name);
    std::fs::write(&path, text).unwrap();
    let prefix = format!("cli-{}-{name}/", std::process::id());
    let checks: [Vec<&std::ffi::OsStr>; 2] = [
        vec!["--config".as_ref(), path.as_os_str(), "--check".as_ref()],
        vec![
            "--config".as_ref(),
            path.as_os_str(),
            "--quiet".as_ref(),
            "--duration".as_ref(),
            "2".as_ref(),
            "--ipc-prefix".as_ref(),
            prefix.as_ref(),
        ],
    ];
    for args in checks {
        let (code, err) = daqd_within(&args, Duration::from_secs(20));
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: one line: {err}");
        assert!(
            err.starts_with(&format!("daqd: {}: ", path.display())),
            "{args:?}: {err}"
        );
        for e in expected {
            assert!(err.contains(e), "{args:?}: `{e}` in {err}");
        }
    }
    let _ = std::fs::remove_file(&path);
}

#[test]
fn a_gain_a_command_would_refuse_is_refused_by_check_and_start() {
    refused_by_check_and_start(
        "kp.toml",
        "[control.joint]\nkp = 1e300\n",
        &[
            "control.joint.kp: expected a gain within control.bounds.joint_kp = [0.005, 0.2] N m/rad",
            "got 1e300",
        ],
    );
}

#[test]
fn a_root_too_long_for_the_stop_socket_is_refused_by_check_and_start() {
    refused_by_check_and_start(
        "longroot.toml",
        &format!("[ipc]\nroot = \"/tmp/{}/\"\n", "r".repeat(100)),
        &[
            "ipc.root: expected a root and prefix short enough for the stop socket's path, at most 107 bytes",
        ],
    );
}

#[test]
fn tick_counts_and_ipc_buffers_are_bounded() {
    refused_by_check_and_start(
        "ticks.toml",
        "[supervisor]\nsensor_fail_ticks = 4294967295\n",
        &[
            "supervisor.sensor_fail_ticks: expected 1 to 50 ticks (50 ms at 1000 Hz",
            "got 4294967295",
        ],
    );
    // 8 subscribers x 1048576 samples of 276 B: a 2.3 GB locked segment.
    refused_by_check_and_start(
        "buffer.toml",
        "[ipc]\nstate_buffer = 1048576\n",
        &[
            "ipc.state_buffer: expected 1 to 32768 samples",
            "got 1048576",
        ],
    );
}

#[test]
fn a_bad_calibration_file_exits_2_from_check_and_start_and_nothing_blocks() {
    let dir = temp("calibration");
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("fifo.toml");
    let _ = std::fs::remove_file(&fifo);
    let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: mkfifo(3) on a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let negative = dir.join("negative.toml");
    std::fs::write(
        &negative,
        "version = 1\ndate = \"2026-12-13T05:10:00Z\"\n[cells]\nx = [0.04, -0.04, -0.04, 0.04]\n\
         y = [0.04, 0.04, -0.04, -0.04]\ngain = [2e-4, -2e-4, 2e-4, 2e-4]\noffset = [0, 0, 0, 0]\n",
    )
    .unwrap();
    let missing = dir.join("missing.toml");
    for (name, file, problem) in [
        (
            "missing",
            missing.clone(),
            "cannot read: No such file or directory",
        ),
        (
            "fifo",
            fifo.clone(),
            "cannot read: a FIFO, not a regular file",
        ),
        (
            "zero",
            PathBuf::from("/dev/zero"),
            "cannot read: a character device, not a regular file",
        ),
        (
            "negative",
            negative.clone(),
            "cells.gain[1] = -0.0002: expected a gain > 0 (N per count)",
        ),
    ] {
        refused_by_check_and_start(
            &format!("cal-{name}.toml"),
            &format!(
                "calibration_file = \"{}\"\n[loop]\nlock_memory = false\npriority = 0\n",
                file.display()
            ),
            &[&format!("calibration_file: {}: {problem}", file.display())],
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn waiting_for_more_subscribers_than_can_come_and_a_duration_past_a_year_are_refused() {
    for (args, key) in [
        (
            &["--pacing", "lockstep", "--wait-for-subscribers", "99"][..],
            "--wait-for-subscribers",
        ),
        (&["--duration", "1e300"][..], "--duration"),
    ] {
        let out = daqd().args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        eprintln!("{args:?}: {stderr}");
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(stderr.contains(key), "{stderr}");
    }
}

/// `Cpus_allowed_list` of a status file.
fn allowed_cpus(status: &str) -> String {
    status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .expect("Cpus_allowed_list")
        .trim()
        .to_owned()
}

#[test]
fn with_a_loop_cpu_every_other_thread_of_daqd_runs_off_it() {
    use std::io::BufRead;
    let mine = allowed_cpus(&std::fs::read_to_string("/proc/self/status").unwrap());
    let allowed = rt_loop::parse_cpu_list(&mine).unwrap();
    let loop_cpu = *allowed.last().unwrap();
    let record = temp("affinity.mcap");
    let mut child = daqd()
        .args([
            "--quiet",
            "--duration",
            "60",
            "--cpu",
            &loop_cpu.to_string(),
        ])
        .args(["--ipc-prefix", &format!("cli-{}-cpu/", std::process::id())])
        .arg("--record")
        .arg(&record)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Every thread is up once daqd names its stop socket.
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let mut start = Vec::new();
    for line in lines.by_ref() {
        let line = line.unwrap();
        start.push(line.clone());
        if line.contains("disarm on") {
            break;
        }
    }
    let mut threads = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{}/task", child.id())).unwrap() {
        let status = std::fs::read_to_string(task.unwrap().path().join("status")).unwrap();
        let name = status
            .lines()
            .next()
            .unwrap()
            .trim_start_matches("Name:")
            .trim()
            .to_owned();
        threads.push((name, allowed_cpus(&status)));
    }
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    std::thread::spawn(move || lines.for_each(drop));
    let status = child.wait().unwrap();
    let _ = std::fs::remove_file(&record);
    println!(
        "allowed {mine}, loop CPU {loop_cpu}; threads {threads:?}\n{}",
        start.join("\n")
    );
    assert!(status.success(), "{status}: {}", start.join("\n"));
    // The latency QoS is among the requests the start reports.
    assert!(
        start.iter().any(|l| l.starts_with("daqd: CPU latency:  ")),
        "{start:?}"
    );
    let names: Vec<&str> = threads.iter().map(|(n, _)| n.as_str()).collect();
    for expected in [
        "daqd",
        "daqd-rt",
        "daqd-publish",
        "daqd-stop",
        "daqd-console",
        "daq-record",
    ] {
        assert!(names.contains(&expected), "no thread {expected}: {names:?}");
    }
    for (name, cpus) in &threads {
        if name == "daqd-rt" {
            assert_eq!(cpus, &loop_cpu.to_string(), "{threads:?}");
        } else if allowed.len() > 1 {
            let cpus = rt_loop::parse_cpu_list(cpus).unwrap();
            assert!(
                !cpus.contains(&loop_cpu),
                "{name} may run on the loop's CPU: {threads:?}"
            );
            assert_eq!(cpus.len(), allowed.len() - 1, "{name}: {threads:?}");
        } else {
            // One CPU: nothing else to go to, and daqd says so.
            assert_eq!(cpus, &mine, "{threads:?}");
            assert!(
                start.iter().any(|l| l.contains("the only one")),
                "{start:?}"
            );
        }
    }
}

/// A loop stalled for 1.5 s (the mock's stall fault) is said to be
/// stalled while it is, and ticking again after.
#[test]
fn a_stalled_loop_is_said_to_be_stalled_while_it_is() {
    let config = std::env::temp_dir().join(format!("daqd-stall-{}.toml", std::process::id()));
    std::fs::write(
        &config,
        format!(
            "{}\n[mock.fault]\nkind = \"stall\"\nstart_s = 1.0\nduration_ms = 1500.0\n",
            daq::config::DEFAULT_TOML
        ),
    )
    .unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "4", "--quiet", "--ipc-prefix"])
        .arg(format!("stall-{}/", std::process::id()))
        .arg("--config")
        .arg(&config)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(out.status.success());
    let warned = stderr
        .lines()
        .position(|l| l.starts_with("daqd: WARNING: the loop has not ticked for "))
        .expect("a warning while stalled");
    let again = stderr
        .lines()
        .position(|l| l == "daqd: the loop ticks again")
        .expect("a word when it ticks again");
    assert!(warned < again);
    let _ = std::fs::remove_file(&config);
}

#[test]
fn check_refuses_an_existing_record_and_a_prefix_another_daqd_serves() {
    let path = temp("existing.mcap");
    std::fs::write(&path, "a colleague's record").unwrap();
    let record = ["--record".as_ref(), path.as_os_str()];
    for extra in [&["--check"][..], &["--duration", "1", "--quiet"][..]] {
        let args: Vec<&std::ffi::OsStr> = record
            .iter()
            .copied()
            .chain(extra.iter().map(|a| a.as_ref()))
            .collect();
        let (code, err) = daqd_within(&args, Duration::from_secs(20));
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains("exists: a record is never overwritten"),
            "{args:?}: {err}"
        );
    }
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        "a colleague's record"
    );
    let _ = std::fs::remove_file(&path);
    // A device is never to be removed: not a record in the way, not a file.
    let (code, err) = daqd_within(
        &[
            "--record".as_ref(),
            "/dev/null".as_ref(),
            "--check".as_ref(),
        ],
        Duration::from_secs(20),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("daqd: --record /dev/null: exists and is not a regular file: expected a new file (name another)"),
        "{err}"
    );
    // A record in a folder that does not exist: refused alike (it was
    // exit 1, once the run had begun).
    let nowhere = temp("no-such-folder").join("run.mcap");
    for extra in [&["--check"][..], &["--duration", "1", "--quiet"][..]] {
        let args: Vec<&std::ffi::OsStr> = ["--record".as_ref(), nowhere.as_os_str()]
            .into_iter()
            .chain(extra.iter().map(|a| a.as_ref()))
            .collect();
        let (code, err) = daqd_within(&args, Duration::from_secs(20));
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&format!(
                "daqd: --record {}: no folder {}: expected a new file in an existing folder",
                nowhere.display(),
                nowhere.parent().unwrap().display()
            )),
            "{args:?}: {err}"
        );
    }
    // A daemon running on the prefix: --check says the start would be
    // refused.
    let prefix = format!("cli-{}-busy/", std::process::id());
    let mut running = daqd()
        .args(["--duration", "60", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let socket = daq_ipc::stop::socket_path(&daq_ipc::IpcConfig {
        prefix: prefix.clone(),
        ..daq_ipc::IpcConfig::default()
    });
    let deadline = Instant::now() + Duration::from_secs(30);
    while std::os::unix::net::UnixStream::connect(&socket).is_err() {
        assert!(Instant::now() < deadline, "the first daqd never served");
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = daqd()
        .args(["--check", "--probe-seconds", "0", "--ipc-prefix", &prefix])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(text.contains("another daqd serves"), "{text}");
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(running.id() as i32, libc::SIGTERM) };
    assert!(running.wait().unwrap().success());
}

#[test]
fn check_into_a_closed_pipe_ends_quietly_and_a_running_daqd_outlives_its_closed_pipe() {
    // `daqd --check | head -1`: no panic (exit 101).
    common::ends_quietly_on_a_closed_pipe(daqd().args(["--check", "--probe-seconds", "0"]));
    // A running daemon whose status lines go into a pipe nobody reads any
    // more must not die of SIGPIPE (it would end with the output on): it
    // runs to its end and exits 0.
    let prefix = format!("cli-{}-pipe/", std::process::id());
    let mut child = daqd()
        .args(["--duration", "2", "--ipc-prefix", &prefix])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    drop(child.stderr.take());
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
}
