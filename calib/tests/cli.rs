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

/// `-o` is checked before anything is touched or measured (no daemon
/// runs on this prefix: the refusal comes first).
#[test]
fn an_output_that_cannot_be_written_is_refused_before_the_calibration() {
    let dir = std::env::temp_dir().join(format!("daq-calib-cli-out-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plan = temp(
        "out-plan.toml",
        "samples = 10\nmock = true\n[[placement]]\nmass_g = 200\nx_mm = 30\ny_mm = 30\n[[placement]]\nmass_g = 200\nx_mm = -30\ny_mm = -30\n",
    );
    let refused_output = |out: &std::path::Path| {
        let result = Command::new(env!("CARGO_BIN_EXE_daq-calib"))
            .arg("--plan")
            .arg(&plan)
            .arg("-o")
            .arg(out)
            .args([
                "--ipc-prefix",
                &format!("calib-cli-out-{}/", std::process::id()),
            ])
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap();
        assert_eq!(result.status.code(), Some(1));
        let err = String::from_utf8_lossy(&result.stderr).into_owned();
        assert_eq!(err.lines().count(), 1, "one line: {err}");
        err
    };
    let missing = dir.join("no-such-folder/cal.toml");
    let err = refused_output(&missing);
    assert!(
        err.starts_with(&format!(
            "daq-calib: -o {}: the folder {} cannot be used (",
            missing.display(),
            dir.join("no-such-folder").display()
        )) && err
            .trim_end()
            .ends_with("expected the file in an existing folder"),
        "{err}"
    );
    let existing = dir.join("cal.toml");
    std::fs::write(&existing, "kept").unwrap();
    let err = refused_output(&existing);
    assert_eq!(
        err.trim_end(),
        format!(
            "daq-calib: -o {}: a file of that name exists: expected a new file (remove it or name another)",
            existing.display()
        )
    );
    assert_eq!(std::fs::read_to_string(&existing).unwrap(), "kept");
    let err = refused_output(&existing.join("cal.toml"));
    assert!(
        err.contains(" is not a folder: expected the file in an existing folder"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(plan);
}
