//! `daq-calib` against a running daemon on the mock rig: what it refuses,
//! when, and what it leaves behind.

mod common;

use common::{Daemon, config, stderr};
use std::time::{Duration, Instant};

#[test]
fn a_bad_plan_is_refused_before_the_first_sample() {
    let daemon = Daemon::start(config("early", false));
    let out = daemon.path("cal.toml");
    for (placements, reason) in [
        (
            vec![(200.0, 30.0, 30.0)],
            "plan refused: 1 placement(s): at least two",
        ),
        (
            vec![(200.0, 10.0, 0.0), (500.0, 10.0, 0.0), (100.0, 10.0, 0.0)],
            "plan refused: the placements cannot determine the four gains (all 3 placements are at one point, (10.0, 0.0) mm)",
        ),
        (
            vec![
                (200.0, 30.0, 30.0),
                (200.0, -30.0, 30.0),
                (1200.0, 30.0, 30.0),
                (500.0, 0.0, 0.0),
            ],
            "plan refused: placement 3: cell 0 would read about",
        ),
    ] {
        let plan = daemon.plan("samples = 200\nmock = true", &placements);
        let result = daemon.calib(&plan, &out, &[]);
        let err = stderr(&result);
        assert_eq!(result.status.code(), Some(1), "{err}");
        assert!(!err.contains("tare"), "refused before the tare: {err}");
        let last = err.lines().last().unwrap_or_default();
        assert!(last.starts_with(&format!("daq-calib: {reason}")), "{err}");
        assert!(!out.exists(), "nothing written");
    }
}

/// The default placements, the first 400 g near cell 0.
const NEAR_CELL_0_FIRST: [(f64, f64, f64); 6] = [
    (400.0, 30.0, 30.0),
    (200.0, -30.0, 30.0),
    (200.0, -30.0, -30.0),
    (200.0, 30.0, -30.0),
    (500.0, 0.0, 0.0),
    (300.0, 15.0, -5.0),
];

#[test]
fn a_cell_saturated_in_a_placement_is_refused_naming_cell_placement_and_reading() {
    // Cell 0 is three times as sensitive as the calibration in force says:
    // the plan check predicts 12 000 counts for 400 g near it, it reads
    // its rail.
    let mut c = config("saturated", false);
    c.mock.cells.gain[0] = 0.35 * drivers::mock::NOMINAL_GAIN_N_PER_COUNT;
    let daemon = Daemon::start(c);
    let before = plate_force(&daemon);
    let out = daemon.path("cal.toml");
    let plan = daemon.plan("samples = 200\nmock = true", &NEAR_CELL_0_FIRST);
    let result = daemon.calib(&plan, &out, &["--load"]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains(
            "daq-calib: placement 1 (400 g at (+30, +30) mm) refused: cell 0 is saturated: it reads 32767 to 32767 counts"
        ),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    let (_, _, _, last) = daemon.ticks(10);
    assert_eq!(last.calibration_hash, 0, "nothing loaded");
    assert!(
        err.contains("daq-calib: undone on the mock: masses cleared, rig back on the plate"),
        "{err}"
    );
    assert_plate_as_it_was(&daemon, before);
}

/// The cells' total force with the plate as the test found it (the rig on
/// it, no mass), N.
fn plate_force(daemon: &Daemon) -> f64 {
    daemon.ticks(200).2
}

/// The rig back on the plate and nothing else on it: a valid measured ZMP
/// and the cells' total force as it was at the start (`before`), within
/// 1 %.
fn assert_plate_as_it_was(daemon: &Daemon, before: f64) {
    let (x, y, force, _) = daemon.ticks(200);
    assert!(x.is_finite() && y.is_finite(), "measured ZMP ({x}, {y})");
    assert!(
        ((force - before) / before).abs() < 0.01,
        "total force {force:.3} N, {before:.3} N before"
    );
}

#[test]
fn an_interrupt_on_the_mock_undoes_the_plate() {
    let daemon = Daemon::start(config("interrupt", false));
    let before = plate_force(&daemon);
    let out = daemon.path("cal.toml");
    let plan = daemon.plan("samples = 3000\nmock = true", &NEAR_CELL_0_FIRST);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_daq-calib"))
        .arg("--plan")
        .arg(&plan)
        .arg("-o")
        .arg(&out)
        .args(["--ipc-prefix", &daemon.config.ipc.prefix])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(child.stderr.take().unwrap()));
    let mut err = String::new();
    // Interrupted while the first mass lies on the lifted plate.
    for line in lines.by_ref() {
        let line = line.unwrap();
        err.push_str(&line);
        err.push('\n');
        if line.contains("placement 1 of 6") {
            break;
        }
    }
    let kill = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    for line in lines {
        err.push_str(&line.unwrap());
        err.push('\n');
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(
        err.contains("daq-calib: interrupted (SIGINT or SIGTERM)"),
        "{err}"
    );
    assert!(
        err.contains("undone on the mock: masses cleared, rig back on the plate"),
        "{err}"
    );
    assert!(!out.exists());
    assert_plate_as_it_was(&daemon, before);
}

/// The true gains of the mock's cells in the tests that calibrate it:
/// non-nominal, up to 3 % off.
fn true_gains() -> [f64; 4] {
    let g = drivers::mock::NOMINAL_GAIN_N_PER_COUNT;
    [g * 1.03, g * 0.97, g * 1.02, g * 0.985]
}

fn calibrated_mock(test: &str, armed: bool) -> daq::Config {
    let mut c = config(test, armed);
    c.mock.cells.gain = true_gains();
    c.mock.cells.mount_x = 0.002;
    c.mock.cells.mount_y = -0.001;
    c
}

#[test]
fn a_balancing_mock_is_disarmed_before_the_rig_is_lifted_and_verified_balancing() {
    let daemon = Daemon::start(calibrated_mock("driving", true));
    let (_, _, _, before) = daemon.ticks(10);
    assert_eq!(before.state, 2, "the daemon balances at the start");
    let out = daemon.path("cal.toml");
    let plan = daemon.plan("samples = 300\nmock = true", &NEAR_CELL_0_FIRST);
    let result = daemon.calib(&plan, &out, &[]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(0), "{err}");
    assert!(
        err.contains(
            "the daemon was driving the motor (balancing): disarmed it before lifting the rig"
        ),
        "{err}"
    );
    let (cal, _) = daq::calibration_file::CalibrationFile::load(&out).unwrap();
    eprintln!(
        "gain errors {:.3?} %, stated {:.3?} %; mount error ({:+.3}, {:+.3}) mm, stated +-({:.3}, {:.3}) mm",
        (0..4)
            .map(|i| 100.0 * (cal.cells.gain[i] - true_gains()[i]) / true_gains()[i])
            .collect::<Vec<_>>(),
        (0..4)
            .map(|i| 100.0 * cal.cells.gain_std[i] / cal.cells.gain[i])
            .collect::<Vec<_>>(),
        (cal.mount.x - 0.002) * 1e3,
        (cal.mount.y + 0.001) * 1e3,
        cal.mount.x_std * 1e3,
        cal.mount.y_std * 1e3
    );
    for (i, (g, t)) in cal.cells.gain.iter().zip(true_gains()).enumerate() {
        assert!(((g - t) / t).abs() < 0.005, "cell {i}: {g:e} vs {t:e}");
    }
    // The body did not fall: the mount is the true one, not a fallen
    // body's centre of pressure.
    assert!(
        (cal.mount.x - 0.002).abs() < 0.3e-3 && (cal.mount.y + 0.001).abs() < 0.3e-3,
        "{:?}",
        cal.mount
    );
    assert!(
        cal.mount.x_std > 0.0 && cal.mount.y_std > 0.0 && cal.mount.x_std < 1e-3,
        "the mount's uncertainty is in the file: {:?}",
        cal.mount
    );
    for i in 0..4 {
        assert!(cal.cells.gain_std[i] > 0.0 && cal.cells.offset_std[i] > 0.0);
    }
    let (_, _, _, after) = daemon.ticks(10);
    assert_eq!(
        (after.state, after.faults),
        (2, 0),
        "balancing again, no fault"
    );
}

#[test]
fn the_plate_is_not_touched_while_a_real_rig_is_driven() {
    let daemon = Daemon::start(config("driven", true));
    let out = daemon.path("cal.toml");
    let plan = daemon.plan("samples = 100\nmock = false", &NEAR_CELL_0_FIRST);
    let result = daemon.calib(&plan, &out, &[]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains("daq-calib: tare refused: the daemon drives the motor (state balancing): disarm it first"),
        "{err}"
    );
    assert!(!out.exists());
    let (_, _, _, after) = daemon.ticks(10);
    assert_eq!(after.state, 2, "left as it was");
}

#[test]
fn a_weight_check_outside_the_tolerance_fails_unless_the_risk_is_named() {
    // The simulated rig is 6 % heavier than the daemon's model says.
    let mut c = calibrated_mock("weight", false);
    c.mock.plant.m1 *= 1.06;
    c.mock.plant.m2 *= 1.06;
    let daemon = Daemon::start(c);
    let out = daemon.path("cal.toml");
    let plan = daemon.plan("samples = 200\nmock = true", &NEAR_CELL_0_FIRST);
    let result = daemon.calib(&plan, &out, &["--load"]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains("daq-calib: weight check failed: the rig weighs"),
        "{err}"
    );
    assert!(err.contains("beyond weight_tolerance_pct = 1"), "{err}");
    assert!(err.contains("nothing written or loaded"), "{err}");
    assert!(!out.exists());
    let (_, _, _, last) = daemon.ticks(10);
    assert_eq!(last.calibration_hash, 0, "nothing loaded");
    let result = daemon.calib(&plan, &out, &["--accept-weight-error"]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(0), "{err}");
    assert!(err.contains("WARNING: weight check failed"), "{err}");
    assert!(out.exists());
}

#[test]
fn without_a_verification_the_mock_s_rig_is_put_back_on_the_plate() {
    let daemon = Daemon::start(calibrated_mock("noverify", false));
    let before = plate_force(&daemon);
    let out = daemon.path("cal.toml");
    let plan = daemon.plan(
        "samples = 200\nmock = true\nverify = false",
        &NEAR_CELL_0_FIRST,
    );
    let result = daemon.calib(&plan, &out, &[]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(0), "{err}");
    assert!(err.contains("put the rig back on the plate"), "{err}");
    assert!(out.exists());
    assert_plate_as_it_was(&daemon, before);
}

/// The tester's case: a mock whose body has fallen and lies at rest; the verification stands it up, and the jump from lying to
/// upright spikes the estimator's filtered rate past the rate limit. The
/// arm waits for the published state to show the body at rest upright
/// (100 ms of the ticks' clock), so the verification balances and passes.
#[test]
fn the_verification_arms_a_fallen_mock_only_once_it_is_at_rest_after_the_stand_up() {
    // Balancing at start, an excitation too strong for it trips the angle
    // limit about a second in (docs/identification.md), and the body,
    // unpowered, falls and lies at rest: the verification clears the fault
    // and stands it up.
    let mut c = calibrated_mock("fallen", true);
    c.excitation.at_start = true;
    c.excitation.amplitude_v = 6.0;
    c.excitation.bit_ticks = 200;
    let daemon = Daemon::start(c);
    // Wait (at most 20 s) until the body lies at rest.
    let deadline = Instant::now() + Duration::from_secs(20);
    let lying = loop {
        let (_, _, _, t) = daemon.ticks(50);
        if t.q.abs() > 20f64.to_radians() && t.qd.abs() < 0.05 {
            break t;
        }
        assert!(Instant::now() < deadline, "the body did not fall: {t:?}");
    };
    eprintln!(
        "lying at q = {:.1} deg before the calibration",
        lying.q.to_degrees()
    );
    let out = daemon.path("cal.toml");
    let plan = daemon.plan("samples = 200\nmock = true", &NEAR_CELL_0_FIRST);
    let result = daemon.calib(&plan, &out, &[]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(0), "{err}");
    assert!(
        err.contains("stood the simulated body up and armed it to balance for the verification"),
        "{err}"
    );
    assert!(!err.contains("rate limit"), "{err}");
    assert!(out.exists());
}

/// Interactive, standard input at its end: no answer is never an Enter.
/// The calibration stops at the prompt it reached, names it, writes
/// nothing, and leaves the daemon as it was.
#[test]
fn end_of_input_at_a_prompt_stops_the_calibration_naming_the_prompt() {
    let daemon = Daemon::start(config("eof", false));
    let before = plate_force(&daemon);
    let out = daemon.path("inter.toml");
    let interactive = |input: &'static str| {
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_daq-calib"))
            .arg("-o")
            .arg(&out)
            .args(["--ipc-prefix", &daemon.config.ipc.prefix])
            .stdin(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        std::io::Write::write_all(&mut stdin, input.as_bytes()).unwrap();
        drop(stdin);
        child.wait_with_output().unwrap()
    };
    // Nothing at all: the tare's prompt.
    let result = interactive("");
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert_eq!(
        err.lines().last().unwrap_or_default(),
        "daq-calib: no answer: standard input ended at the prompt for step 1, the tare (run with --plan FILE to calibrate without prompts)",
        "{err}"
    );
    assert!(!err.contains("tare: mean"), "nothing measured: {err}");
    assert!(
        !err.contains("undone") && !err.contains("abandoned"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written");
    // One Enter: the tare is taken, the first placement's prompt has no
    // answer; the operator is told to undo the plate.
    let result = interactive("\n");
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(err.contains("daq-calib: tare: mean"), "{err}");
    assert!(
        err.contains("calibration abandoned: take every test mass off the plate"),
        "{err}"
    );
    assert_eq!(
        err.lines().last().unwrap_or_default(),
        "daq-calib: no answer: standard input ended at the prompt for step 2, placement 1 of 6 (run with --plan FILE to calibrate without prompts)",
        "{err}"
    );
    assert!(!err.contains("placements cannot determine"), "{err}");
    assert!(!out.exists(), "nothing written");
    let (_, _, _, after) = daemon.ticks(10);
    assert_eq!((after.state, after.faults), (0, 0), "disarmed as it was");
    assert_plate_as_it_was(&daemon, before);
}

/// Against a replayed record (ticks published, no command served): a plan
/// that needs commands is refused at its start in one line, before any
/// step, and nothing claims an undo or a refusal that did not happen.
#[test]
fn against_a_replay_a_plan_that_needs_commands_is_refused_at_its_start() {
    let replay = common::Replay::start("replay", 2);
    let dir = std::env::temp_dir().join(format!("daq-calib-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("cal.toml");
    let plan = |head: &str| {
        let path = dir.join("plan.toml");
        let mut text = format!("{head}\n");
        for (m, x, y) in NEAR_CELL_0_FIRST {
            text.push_str(&format!(
                "[[placement]]\nmass_g = {m}\nx_mm = {x}\ny_mm = {y}\n"
            ));
        }
        std::fs::write(&path, text).unwrap();
        path
    };
    let prefix = daq_ipc::IpcConfig {
        prefix: replay.config.ipc.prefix.clone(),
        ..daq_ipc::IpcConfig::default()
    }
    .prefix_dir();
    let nothing = format!(
        "daq-calib: nothing serves commands on prefix {prefix} (a daq-replay, or no daqd running)"
    );
    let mock = plan("samples = 100\nmock = true");
    for (extra, why) in [
        (
            vec![],
            "the plan's mock = true lifts the rig and places the masses by command",
        ),
        (vec!["--load"], "the plan's mock = true"),
    ] {
        let mut args = vec![std::ffi::OsStr::new("--plan"), mock.as_os_str()];
        args.extend([std::ffi::OsStr::new("-o"), out.as_os_str()]);
        args.extend(extra.iter().map(std::ffi::OsStr::new));
        let result = replay.calib(&args);
        let err = stderr(&result);
        assert_eq!(result.status.code(), Some(1), "{err}");
        let last = err.lines().last().unwrap_or_default();
        assert!(last.starts_with(&format!("{nothing}: {why}")), "{err}");
        for false_claim in ["undone", "the daemon refused", "disarm", "tare"] {
            assert!(!err.contains(false_claim), "{false_claim}: {err}");
        }
        assert!(!out.exists());
    }
    let real = plan("samples = 100\nmock = false");
    let result = replay.calib(&[
        "--plan".as_ref(),
        real.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--load".as_ref(),
    ]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.lines().last().unwrap_or_default().starts_with(&format!(
            "{nothing}: --load needs the daemon to load the file"
        )),
        "{err}"
    );
    // Without --load the steps need no command: the replayed state is read,
    // and its balancing rig refuses the tare, saying what it is.
    let result = replay.calib(&[
        "--plan".as_ref(),
        real.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!(
            "{nothing}: the steps need none, the cells are read as published"
        )),
        "{err}"
    );
    assert!(
        err.contains("tare refused: the daemon drives the motor (state balancing)")
            && err.contains("a replayed record shows the recorded rig driven here"),
        "{err}"
    );
    for false_claim in ["undone", "the daemon refused"] {
        assert!(!err.contains(false_claim), "{false_claim}: {err}");
    }
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// The plans shipped under examples/calibration.
fn shipped_plan(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/calibration")
        .join(name)
}

#[test]
fn the_shipped_mock_plan_calibrates_the_mock_end_to_end() {
    let daemon = Daemon::start(config("shipped", false));
    let out = daemon.path("cal.toml");
    let result = daemon.calib(&shipped_plan("mock-plan.toml"), &out, &["--load"]);
    let err = stderr(&result);
    assert!(result.status.success(), "{err}");
    let (cal, _) = daq::calibration_file::CalibrationFile::load(&out).unwrap();
    for (i, g) in cal.cells.gain.iter().enumerate() {
        let truth = daemon.config.mock.cells.gain[i];
        let off = (g - truth) / truth;
        assert!(
            off.abs() < 0.01,
            "cell {i}: gain {g} against the mock's {truth}: {err}"
        );
    }
}

#[test]
fn the_shipped_lab_plan_is_a_valid_plan_with_the_interactive_placements() {
    let plan = calib::plan::Plan::load(&shipped_plan("lab-plan.toml")).unwrap();
    assert!(!plan.mock);
    assert_eq!(plan.placements, calib::plan::Plan::default_placements());
}

#[test]
fn an_answer_on_a_piped_stdin_ends_the_prompt_line() {
    use std::io::Write;
    let daemon = Daemon::start(config("piped", false));
    let out = daemon.path("cal.toml");
    // One Enter, then the end of input: the first prompt is answered, the
    // second refused.
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_daq-calib"))
        .arg("-o")
        .arg(&out)
        .args(["--ipc-prefix", &daemon.config.ipc.prefix])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(b"\n").unwrap();
    let result = child.wait_with_output().unwrap();
    let err = stderr(&result);
    assert_eq!(result.status.code(), Some(1), "{err}");
    assert!(err.contains("no answer: standard input ended"), "{err}");
    assert!(err.matches("then press Enter").count() >= 2, "{err}");
    assert!(
        !err.contains("then press Enter daq-calib:"),
        "an answered prompt and the next message on one line: {err}"
    );
}
