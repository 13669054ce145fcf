//! `daq-log record` names the file it writes: with `--keep-total` alone
//! the record is split-named (`stem-0000.mcap`), and the start message says
//! that name, not the one given.

use std::path::PathBuf;
use std::process::Command;

#[test]
fn keep_total_without_a_split_names_the_file_it_writes() {
    let dir = std::env::temp_dir().join(format!("daq-log-naming-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let given: PathBuf = dir.join("z.mcap");
    let written = dir.join("z-0000.mcap");
    // No daemon on this prefix: it records nothing and says so (exit 1),
    // but first says where it records.
    let prefix = format!("naming-{}/", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_daq-log"))
        .args(["record", "--keep-total", "10G", "--duration", "1s"])
        .args(["--ipc-prefix", &prefix])
        .arg(&given)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(
        stderr.contains(&format!(
            "daq-log: recording {prefix} to {}\n",
            written.display()
        )),
        "the start message names another file than the one written: {stderr}"
    );
    assert!(!given.exists(), "z.mcap was written");
    let _ = std::fs::remove_dir_all(&dir);
}
