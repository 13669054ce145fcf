//! `daq-calib` refuses bad plans and bad calibration files with one line
//! that names the file and the key, and a non-zero exit.

use std::process::Command;

fn temp(name: &str, text: &str) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("daq-calib-cli-{}-{name}", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

fn refused(plan: &std::path::Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_daq-calib"))
        .arg("--plan")
        .arg(plan)
        .args([
            "--ipc-prefix",
            &format!("calib-cli-{}/", std::process::id()),
        ])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    err
}

#[test]
fn plans_with_an_unknown_key_or_a_zero_mass_are_refused_by_name() {
    let unknown = temp(
        "unknown.toml",
        "samples = 10\nmock = true\nhurry = 1\n[[placement]]\nmass_g = 200\nx_mm = 1\ny_mm = 2\n",
    );
    let err = refused(&unknown);
    assert!(
        err.contains(&format!(
            "{}: line 3, column 1: unknown field `hurry`",
            unknown.display()
        )),
        "{err}"
    );
    let zero = temp(
        "zero.toml",
        "samples = 10\n[[placement]]\nmass_g = 0\nx_mm = 1\ny_mm = 2\n",
    );
    let err = refused(&zero);
    assert!(
        err.contains(&format!(
            "{}: placement 1: mass_g = 0: expected a mass > 0 g",
            zero.display()
        )),
        "{err}"
    );
    let err = refused(std::path::Path::new("/nonexistent/plan.toml"));
    assert!(err.contains("/nonexistent/plan.toml: cannot read"), "{err}");
    for p in [unknown, zero] {
        let _ = std::fs::remove_file(p);
    }
}
