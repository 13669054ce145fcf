//! One rule for defaults, the same with or without a file: every key a
//! file does not set follows the rig it drives (`daqd --print-config`
//! shows the values), and a file's mistakes are named by their section.

use std::path::PathBuf;
use std::process::Command;

fn daqd() -> Command {
    Command::new(env!("CARGO_BIN_EXE_daqd"))
}

fn temp(name: &str, text: &str) -> PathBuf {
    let path = std::env::temp_dir().join(format!("daqd-defaults-{}-{name}", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

/// `daqd --print-config` with `args`: the printed configuration, parsed.
fn printed(args: &[&std::ffi::OsStr]) -> toml::Table {
    let out = daqd().args(args).arg("--print-config").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    toml::from_str(&text).unwrap()
}

/// The supervisor's rig-dependent values: (arm_at_start, timing_fault_ticks, sensor_fail_ticks).
fn limits(config: &toml::Table) -> (bool, i64, i64) {
    let s = &config["supervisor"];
    (
        s["arm_at_start"].as_bool().unwrap(),
        s["timing_fault_ticks"].as_integer().unwrap(),
        s["sensor_fail_ticks"].as_integer().unwrap(),
    )
}

#[test]
fn a_one_line_file_of_the_mock_gets_the_same_limits_as_no_file() {
    let without = printed(&[]);
    assert_eq!(limits(&without), (true, 500, 50));
    let one = temp("one.toml", "[mock.disturbance]\nkind = \"none\"\n");
    let with = printed(&["--config".as_ref(), one.as_os_str()]);
    assert_eq!(limits(&with), limits(&without));
    assert_eq!(with["mock"]["disturbance"]["kind"].as_str(), Some("none"));
    // An empty file is the embedded default but for its E2 load.
    let empty = temp("empty.toml", "");
    let mut with = printed(&["--config".as_ref(), empty.as_os_str()]);
    let mut without = without;
    with["mock"].as_table_mut().unwrap().remove("disturbance");
    without["mock"]
        .as_table_mut()
        .unwrap()
        .remove("disturbance");
    assert_eq!(with, without);
    // The limits are times: at 100 Hz the same half second and 50 ms.
    let slow = temp(
        "slow.toml",
        "[loop]\nrate_hz = 100\n[estimator]\nvelocity_cutoff_hz = 20\n[supervisor]\nzmp_ticks = 10\n",
    );
    assert_eq!(
        limits(&printed(&["--config".as_ref(), slow.as_os_str()])),
        (true, 50, 5)
    );
    for f in [one, empty, slow] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn a_serial_board_gets_the_labs_limits_and_device_pacing_with_or_without_the_driver_flag() {
    let serial = temp("serial.toml", "[driver]\nkind = \"serial\"\n");
    let c = printed(&["--config".as_ref(), serial.as_os_str()]);
    assert_eq!(limits(&c), (false, 5, 5));
    assert_eq!(c["loop"]["pacing"].as_str(), Some("device"));
    // A file of the mock given `--driver serial` is a file of the board.
    let mock = temp("mock.toml", "[control]\nmode = \"joint\"\n");
    let c = printed(&[
        "--config".as_ref(),
        mock.as_os_str(),
        "--driver".as_ref(),
        "serial".as_ref(),
    ]);
    assert_eq!(limits(&c), (false, 5, 5));
    assert_eq!(c["loop"]["pacing"].as_str(), Some("device"));
    // What the file sets stays as it is.
    let set = temp(
        "set.toml",
        "[driver]\nkind = \"serial\"\n[supervisor]\narm_at_start = true\ntiming_fault_ticks = 20\n",
    );
    assert_eq!(
        limits(&printed(&["--config".as_ref(), set.as_os_str()])),
        (true, 20, 5)
    );
    // A flag wins over the file: `--pacing device` over its `timer`.
    let timer = temp(
        "timer.toml",
        "[loop]\npacing = \"timer\"\n[driver]\nkind = \"serial\"\n",
    );
    let c = printed(&[
        "--config".as_ref(),
        timer.as_os_str(),
        "--pacing".as_ref(),
        "device".as_ref(),
    ]);
    assert_eq!(c["loop"]["pacing"].as_str(), Some("device"));
    for f in [serial, mock, set, timer] {
        let _ = std::fs::remove_file(f);
    }
}

/// Without a file, `--driver serial` is the demo against daq-board-sim:
/// the 50 ms limits and watchdog of docs/configuration.md's one exception,
/// but a board is never armed at start, file or no file: an operator arms.
#[test]
fn a_serial_board_without_a_file_is_not_armed_at_start() {
    let c = printed(&["--driver".as_ref(), "serial".as_ref()]);
    assert_eq!(limits(&c), (false, 50, 50));
    assert_eq!(c["driver"]["watchdog_ms"].as_integer(), Some(50));
    assert_eq!(c["loop"]["pacing"].as_str(), Some("device"));
    // A flag is checked as the file's value would be.
    let out = daqd()
        .args(["--driver", "serial", "--pacing", "timer", "--print-config"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("loop.pacing: expected \"device\""), "{err}");
}

#[test]
fn the_excitations_default_amplitude_follows_v_max() {
    let low = temp("vmax.toml", "[control]\nv_max = 2.8\n");
    let c = printed(&["--config".as_ref(), low.as_os_str()]);
    assert_eq!(c["excitation"]["amplitude_v"].as_float(), Some(0.35));
    assert_eq!(
        printed(&[])["excitation"]["amplitude_v"].as_float(),
        Some(3.0)
    );
    // Set beyond a quarter of v_max, it is still refused, by its key.
    let set = temp(
        "vmax-set.toml",
        "[control]\nv_max = 2.8\n[excitation]\namplitude_v = 3\n",
    );
    let out = daqd()
        .arg("--config")
        .arg(&set)
        .arg("--print-config")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("excitation.amplitude_v: expected a voltage above 0 and at most 0.7 V"),
        "{err}"
    );
    for f in [low, set] {
        let _ = std::fs::remove_file(f);
    }
}

#[test]
fn a_section_written_as_an_array_of_tables_is_named() {
    for (text, line, name) in [
        ("[[loop]]\n", 1, "loop"),
        (
            "[control]\nmode = \"joint\"\n[[supervisor]]\nramp_s = 0.1\n",
            3,
            "supervisor",
        ),
        (
            "[[mock.disturbance]]\nkind = \"none\"\n",
            1,
            "mock.disturbance",
        ),
    ] {
        let file = temp("array.toml", text);
        let out = daqd()
            .arg("--config")
            .arg(&file)
            .arg("--check")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {err}");
        assert_eq!(
            err.trim_end(),
            format!(
                "daqd: {}: line {line}: [[{name}]]: {name} is a table, written [{name}], not an array of tables",
                file.display()
            ),
            "{text}"
        );
        let _ = std::fs::remove_file(file);
    }
}

#[test]
fn a_prefix_too_long_for_the_stop_socket_names_the_bound_under_its_root() {
    // Under this user's default root /tmp/iceoryx2-<uid> (docs/ipc.md N1):
    // 107 - its length - 10 bytes; one more is refused.
    let root = daq_ipc::root::default_root();
    let room = 107 - root.as_os_str().len() - 10;
    let prefix = format!("{}/", "p".repeat(room));
    let out = daqd()
        .args(["--check", "--probe-seconds", "0", "--ipc-prefix", &prefix])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--ipc-prefix: ipc.prefix: expected a root and prefix short enough for the stop socket's path, at most 107 bytes")
            && err.contains(&format!(
                ": under the root {} a prefix has at most {room} bytes, its trailing / included",
                root.display()
            )),
        "{err}"
    );
    let fits = format!("{}/", "p".repeat(room - 1));
    let out = daqd()
        .args(["--print-config", "--ipc-prefix", &fits])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Two users on one machine: `--ipc-root` gives daqd (and daqctl) a root
/// of one's own without a configuration file.
#[test]
fn ipc_root_on_the_command_line_sets_the_root_and_a_relative_one_is_refused() {
    let root = std::env::temp_dir().join(format!("daqd-root-{}", std::process::id()));
    let c = printed(&["--ipc-root".as_ref(), root.as_os_str()]);
    assert_eq!(c["ipc"]["root"].as_str(), root.to_str());
    let out = daqd()
        .args(["--print-config", "--ipc-root", "relative/root"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--ipc-root: ipc.root: expected an absolute folder"),
        "{err}"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-root", "relative/root", "status"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("daqctl: --ipc-root: ipc.root: expected an absolute folder"),
        "{err}"
    );
}
