//! Every program's `--help` opens with its own job, not its crate's blurb
//! (clap takes `about` from the crate's description unless the program
//! names its own).
//!
//! The tools are built for this test; `daqd`, `daqctl`, `daq-calib` and
//! `daq-ident` belong to other crates and are looked for beside it, in the target
//! directory (`cargo test --workspace` builds them; alone:
//! `cargo build -p daq -p calib --bins`).

use std::path::PathBuf;
use std::process::Command;

/// The crates' descriptions: what a first line must not be.
const CRATE_BLURBS: [&str; 3] = [
    "Tools around the balance-rig daemon",
    "The balance rig's control stack",
    "Load-cell calibration of the balance rig: the least-squares solver",
];

/// A program of another crate of the workspace, beside this test's
/// directory of dependencies.
fn workspace_binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    let bin = exe
        .parent()
        .and_then(|deps| deps.parent())
        .expect("target/<profile>/deps")
        .join(name);
    assert!(
        bin.exists(),
        "{} is not built (cargo test --workspace builds it; alone: cargo build -p daq -p calib --bins)",
        bin.display()
    );
    bin
}

#[test]
fn every_programs_help_opens_with_its_own_job() {
    let programs: [(&str, PathBuf, &str); 12] = [
        (
            "daq-board-sim",
            env!("CARGO_BIN_EXE_daq-board-sim").into(),
            "Emulates the USB DAQ board on a pseudo-terminal",
        ),
        (
            "daq-experiment",
            env!("CARGO_BIN_EXE_daq-experiment").into(),
            "Plays the paper's experiments E1-E3",
        ),
        (
            "daq-export",
            env!("CARGO_BIN_EXE_daq-export").into(),
            "Exports a recording's ticks as CSV",
        ),
        (
            "daq-foxglove",
            env!("CARGO_BIN_EXE_daq-foxglove").into(),
            "Serves the running daemon live to Foxglove",
        ),
        (
            "daq-log",
            env!("CARGO_BIN_EXE_daq-log").into(),
            "Records the daemon's services to MCAP",
        ),
        (
            "daq-monitor",
            env!("CARGO_BIN_EXE_daq-monitor").into(),
            "Watches the running daemon live",
        ),
        (
            "daq-plot",
            env!("CARGO_BIN_EXE_daq-plot").into(),
            "Draws a recording like the paper's Figures 5-7",
        ),
        (
            "daq-replay",
            env!("CARGO_BIN_EXE_daq-replay").into(),
            "Republishes a recording on the daemon's IPC services",
        ),
        (
            "daq-calib",
            workspace_binary("daq-calib"),
            "Calibrates the four load cells",
        ),
        (
            "daq-ident",
            workspace_binary("daq-ident"),
            "Identifies the rig's own model",
        ),
        (
            "daqd",
            workspace_binary("daqd"),
            "data-acquisition and control daemon",
        ),
        (
            "daqctl",
            workspace_binary("daqctl"),
            "Sends one command to the running daqd",
        ),
    ];
    for (name, exe, job) in programs {
        for flag in ["--help", "-h"] {
            let out = Command::new(&exe).arg(flag).output().unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success(), "{name} {flag}: {text}");
            let first = text.lines().next().unwrap_or_default();
            println!("{name} {flag}: {first}");
            assert!(
                first.contains(job),
                "{name} {flag} opens with `{first}`, not its job `{job}`"
            );
            for blurb in CRATE_BLURBS {
                assert!(
                    !text.contains(blurb),
                    "{name} {flag} shows its crate's description `{blurb}`"
                );
            }
        }
    }
}
