//! End to end: the daemon on the mock rig whose cells have non-nominal true
//! gains, offsets and mount point; `daq-calib --plan` calibrates them
//! through the daemon's services and has the daemon load the result; then
//! a known mass on the plate is where the measured ZMP says it is.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use daq::calibration_file::CalibrationFile;
use daq::config::PacingConfig;
use daq_ipc::{self as ipc, command_kind};
use drivers::mock::NOMINAL_GAIN_N_PER_COUNT;
use tests::{Daemon, daemon_config};

fn daq_calib() -> PathBuf {
    tests::workspace_binary("daq-calib")
}

#[test]
fn daq_calib_recovers_the_true_gains_offsets_and_mount_and_the_zmp_follows() {
    let mut config = daemon_config("calibration");
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 0;
    config.supervisor.timing_fault_ticks = 50;
    let g = NOMINAL_GAIN_N_PER_COUNT;
    let true_gain = [g * 1.03, g * 0.97, g * 1.02, g * 0.985];
    let true_offset = [412.0, -287.0, 153.0, -96.0];
    config.mock.cells.gain = true_gain;
    config.mock.cells.offset = true_offset;
    config.mock.cells.mount_x = 0.002;
    config.mock.cells.mount_y = -0.001;
    let noise = config.mock.cells.noise;
    let ipc_config = config.ipc.clone();
    let daemon = Daemon::start(config, 120.0);

    let dir = std::env::temp_dir().join(format!("daq-calibration-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plan = dir.join("plan.toml");
    let mut text = String::from("samples = 500\nmock = true\nverify = true\n");
    for (m, x, y) in [
        (200, 30, 30),
        (200, -30, 30),
        (200, -30, -30),
        (200, 30, -30),
        (500, 0, 0),
        (300, 15, -5),
    ] {
        text.push_str(&format!(
            "[[placement]]\nmass_g = {m}\nx_mm = {x}\ny_mm = {y}\n"
        ));
    }
    std::fs::write(&plan, text).unwrap();
    let output = dir.join("calibration.toml");
    std::thread::sleep(Duration::from_millis(500));
    tests::run_ok(
        Command::new(daq_calib())
            .arg("--plan")
            .arg(&plan)
            .arg("-o")
            .arg(&output)
            .args(["--load", "--ipc-prefix", &ipc_config.prefix]),
    );
    let (cal, hash) = CalibrationFile::load(&output).unwrap();
    for i in 0..4 {
        let err = (cal.cells.gain[i] - true_gain[i]) / true_gain[i];
        assert!(
            err.abs() < 0.005,
            "cell {i}: gain off by {:.3} %",
            100.0 * err
        );
        let off = cal.cells.offset[i] - true_offset[i];
        assert!(
            off.abs() < noise,
            "cell {i}: offset off by {off:.1} counts (noise {noise})"
        );
    }
    assert!(
        (cal.mount.x - 0.002).abs() < 0.5e-3 && (cal.mount.y + 0.001).abs() < 0.5e-3,
        "{:?}",
        cal.mount
    );

    // The daemon has it in force: a known mass on the empty plate is where
    // the measured ZMP says (in the rig's frame: plate position - mount).
    let node = ipc::node(&ipc_config, "calibration_test").unwrap();
    let client = ipc::command_client(&node, &ipc_config).unwrap();
    let ask = |c| ipc::request(&client, c, Duration::from_secs(2)).unwrap();
    assert_eq!(
        ask(ipc::Command::new(command_kind::RIG_ON_PLATE, 0.0, 0.0, 0.0)).accepted,
        1
    );
    assert_eq!(
        ask(ipc::Command::new(
            command_kind::PLACE_MASS,
            0.4,
            0.020,
            -0.010
        ))
        .accepted,
        1
    );
    let subscriber = ipc::open_state_subscriber(&node, &ipc_config, 1024).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    while let Ok(Some(_)) = subscriber.receive() {}
    let (mut x, mut y, mut n) = (0.0, 0.0, 0);
    let deadline = Instant::now() + Duration::from_secs(10);
    while n < 500 && Instant::now() < deadline {
        while let Ok(Some(s)) = subscriber.receive() {
            let s = s.payload();
            assert_eq!(
                s.calibration_hash, hash,
                "the loaded calibration is in force"
            );
            x += s.pxm;
            y += s.pym;
            n += 1;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(n >= 500, "{n} samples");
    let (x, y) = (x / n as f64, y / n as f64);
    let (ex, ey) = (0.020 - 0.002, -0.010 + 0.001);
    assert!(
        (x - ex).hypot(y - ey) < 1e-3,
        "measured ZMP ({:.2}, {:.2}) mm, true ({:.2}, {:.2}) mm",
        x * 1e3,
        y * 1e3,
        ex * 1e3,
        ey * 1e3
    );
    daemon.stop();
    daemon.join();
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_daemon_refuses_a_bad_calibration_and_keeps_the_one_in_force() {
    let mut config = daemon_config("badcal");
    config.loop_.pacing = PacingConfig::Timer;
    config.loop_.priority = 0;
    config.supervisor.timing_fault_ticks = 50;
    let ipc_config = config.ipc.clone();
    let daemon = Daemon::start(config, 60.0);
    let bad = std::env::temp_dir().join(format!("daq-badcal-{}.toml", std::process::id()));
    std::fs::write(
        &bad,
        "version = 1\ndate = \"x\"\n[cells]\nx = [0.04, -0.04, -0.04, 0.04]\ny = [0.04, 0.04, -0.04, -0.04]\n\
         gain = [2e-4, -2e-4, 2e-4, 2e-4]\noffset = [0, 0, 0, 0]\n",
    )
    .unwrap();
    let node = ipc::node(&ipc_config, "badcal_test").unwrap();
    let client = ipc::command_client(&node, &ipc_config).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let reply = loop {
        match ipc::request(
            &client,
            ipc::Command::with_text(command_kind::LOAD_CALIBRATION, &bad.display().to_string())
                .expect("a short path"),
            Duration::from_millis(300),
        ) {
            Ok(r) => break r,
            Err(e) if Instant::now() > deadline => panic!("{e}"),
            Err(_) => {}
        }
    };
    assert_eq!(reply.accepted, 0);
    assert_eq!(
        reply.reason(),
        format!(
            "{}: cells.gain[1] = -0.0002: expected a gain > 0 (N per count)",
            bad.display()
        )
    );
    let subscriber = ipc::open_state_subscriber(&node, &ipc_config, 16).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    let s = loop {
        if let Some(s) = subscriber.receive().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "no sample within 10 s");
        std::thread::sleep(Duration::from_millis(2));
    };
    assert_eq!(
        s.payload().calibration_hash,
        0,
        "the defaults stay in force"
    );
    daemon.stop();
    daemon.join();
    let _ = std::fs::remove_file(bad);
}
