//! `--ipc-root` and `--ipc-prefix` in every program that talks IPC, one
//! definition (`daq::cli::IpcFlags`, docs/command-line.md): a root daqd
//! would refuse is refused alike, exit 2 and one line naming the flag, and
//! the flag wins over the configuration file's `[ipc] root`.

use std::process::Command;

use tests::workspace_binary;

/// Each program that talks IPC, and the arguments it runs with here.
const PROGRAMS: [(&str, &[&str]); 7] = [
    ("daqd", &["--check", "--probe-seconds", "0"]),
    ("daqctl", &["--timeout", "0.3", "status"]),
    (
        "daq-log",
        &["record", "/nonexistent/never.mcap", "--duration", "1"],
    ),
    ("daq-monitor", &["--duration", "0.3"]),
    ("daq-replay", &["/nonexistent/never.mcap"]),
    ("daq-foxglove", &["--duration", "0.2", "--port", "0"]),
    ("daq-calib", &[]),
];

fn run(bin: &str, args: &[&str], flags: &[&str]) -> (Option<i32>, String) {
    let mut command = Command::new(workspace_binary(bin));
    // daq-log takes its flags after its subcommand.
    if bin == "daq-log" {
        command.arg(args[0]).args(flags).args(&args[1..]);
    } else {
        command.args(flags).args(args);
    }
    let out = command.output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_root_daqd_refuses_is_refused_by_every_program_naming_the_flag() {
    let long = format!("/{}", "r".repeat(100));
    let file = std::env::temp_dir().join(format!("ipc-flags-file-{}", std::process::id()));
    std::fs::write(&file, "a user's file\n").unwrap();
    let file = file.display().to_string();
    for (bin, args) in PROGRAMS {
        for (root, why) in [
            ("relative/root", "ipc.root: expected an absolute folder"),
            (long.as_str(), "short enough for the stop socket's path"),
            (file.as_str(), "exists and is not a folder"),
        ] {
            let (code, err) = run(bin, args, &["--ipc-root", root]);
            assert_eq!(code, Some(2), "{bin} --ipc-root {root}: {err}");
            assert_eq!(err.lines().count(), 1, "{bin}: {err}");
            assert!(
                err.starts_with(&format!("{bin}: --ipc-root: ")) && err.contains(why),
                "{bin} --ipc-root {root}: {err}"
            );
        }
        let (code, err) = run(bin, args, &["--ipc-prefix", "no spaces"]);
        assert_eq!(code, Some(2), "{bin}: {err}");
        assert!(
            err.starts_with(&format!("{bin}: --ipc-prefix: ipc.prefix: ")),
            "{bin}: {err}"
        );
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "a user's file\n");
    let _ = std::fs::remove_file(&file);
}

#[test]
fn the_flag_wins_over_the_configuration_files_root() {
    let pid = std::process::id();
    let file = std::env::temp_dir().join(format!("ipc-flags-{pid}.toml"));
    let from_file = format!("/tmp/daq-root-file-{pid}");
    let from_flag = format!("/tmp/daq-root-flag-{pid}");
    std::fs::write(&file, format!("[ipc]\nroot = \"{from_file}\"\n")).unwrap();
    let config = file.display().to_string();
    let record = std::env::temp_dir().join(format!("ipc-flags-{pid}.mcap"));
    let record = record.display().to_string();
    // Each says where it waits (or finds no daemon) before it gives up.
    for (bin, args) in [
        ("daqctl", &["--timeout", "1", "status"][..]),
        ("daq-log", &["record", &record, "--duration", "1"][..]),
    ] {
        let flags = ["--config", &config, "--ipc-root", &from_flag];
        let (_, err) = run(bin, args, &flags);
        assert!(
            err.contains(&format!("iceoryx2 root {from_flag}")) && !err.contains(&from_file),
            "{bin}: {err}"
        );
    }
    let _ = std::fs::remove_file(&file);
    let _ = std::fs::remove_file(&record);
    for root in [from_file, from_flag] {
        let _ = std::fs::remove_dir_all(root);
    }
}
