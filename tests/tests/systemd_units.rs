//! The systemd units: `systemd-analyze verify` accepts them (with the
//! binaries this build made in place of /usr/local/bin), and
//! `systemd-analyze security --offline=yes` rates `daqd.service` at most 2.0.

use std::path::PathBuf;
use std::process::Command;

fn staged_units() -> PathBuf {
    // The units name /usr/local/bin; stage them with this build's binaries.
    tests::workspace_binary("daq-log");
    let bin = tests::workspace_binary("daqd")
        .parent()
        .expect("the target directory")
        .to_path_buf();
    let dir = std::env::temp_dir().join(format!("daq-units-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/../systemd");
    for unit in ["daqd.service", "daq-log.service"] {
        let text = std::fs::read_to_string(format!("{src}/{unit}")).unwrap();
        let text = text.replace("/usr/local/bin/", &format!("{}/", bin.display()));
        std::fs::write(dir.join(unit), text).unwrap();
    }
    dir
}

fn analyze(args: &[&str]) -> (bool, String) {
    let out = Command::new("systemd-analyze")
        .args(args)
        .output()
        .expect("systemd-analyze (Debian's systemd package) is needed for this test");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[test]
fn daqd_service_may_open_the_cpu_latency_qos_and_the_udev_rule_lets_it() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../systemd");
    let unit = std::fs::read_to_string(format!("{dir}/daqd.service")).unwrap();
    let allowed: Vec<&str> = unit
        .lines()
        .filter_map(|l| l.strip_prefix("DeviceAllow="))
        .collect();
    println!("DeviceAllow: {allowed:?}");
    assert!(unit.contains("\nDevicePolicy=closed\n"), "{unit}");
    assert!(allowed.contains(&"/dev/cpu_dma_latency rw"), "{allowed:?}");
    let rules = std::fs::read_to_string(format!("{dir}/99-daq-board.rules")).unwrap();
    let rule = rules
        .lines()
        .find(|l| l.contains("KERNEL==\"cpu_dma_latency\""))
        .unwrap_or_else(|| panic!("no udev rule for cpu_dma_latency: {rules}"));
    assert!(
        rule.contains("GROUP=\"daqd\"") && rule.contains("MODE=\"0660\""),
        "{rule}"
    );
}

#[test]
fn units_verify_and_daqd_service_exposure_is_at_most_two() {
    let dir = staged_units();
    let daqd = dir.join("daqd.service");
    let log = dir.join("daq-log.service");
    let (ok, text) = analyze(&["verify", daqd.to_str().unwrap(), log.to_str().unwrap()]);
    assert!(
        ok && text.trim().is_empty(),
        "systemd-analyze verify: {text}"
    );
    for (unit, limit) in [(&daqd, 2.0), (&log, 2.0)] {
        let (_, text) = analyze(&["security", "--offline=yes", unit.to_str().unwrap()]);
        let line = text
            .lines()
            .find(|l| l.contains("Overall exposure level"))
            .unwrap_or_else(|| panic!("{text}"));
        let score: f64 = line
            .split(':')
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        println!("{}: exposure {score}", unit.display());
        assert!(score <= limit, "{line}");
    }
    let _ = std::fs::remove_dir_all(dir);
}
