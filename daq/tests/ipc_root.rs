//! The iceoryx2 root (docs/ipc.md, N2), tried with the `daqd` and `daqctl`
//! binaries: without a flag both take this user's `/tmp/iceoryx2-<uid>`,
//! and two daemons on the same prefix under two roots run side by side,
//! neither seeing the other (not their service files, not their segments
//! in /dev/shm, not their stop sockets).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// This user's default root, as docs/ipc.md N2 writes it.
fn documented_default_root() -> PathBuf {
    // SAFETY: geteuid cannot fail.
    PathBuf::from(format!("/tmp/iceoryx2-{}", unsafe { libc::geteuid() }))
}

fn daqd(root: Option<&Path>, prefix: &str) -> Child {
    let mut c = Command::new(env!("CARGO_BIN_EXE_daqd"));
    c.args(["--duration", "120", "--quiet", "--ipc-prefix", prefix]);
    if let Some(root) = root {
        c.arg("--ipc-root").arg(root);
    }
    c.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn daqctl(root: Option<&Path>, prefix: &str, args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_daqctl"));
    c.args(["--ipc-prefix", prefix]);
    if let Some(root) = root {
        c.arg("--ipc-root").arg(root);
    }
    c.args(args).output().unwrap()
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// `daqctl status` until the daemon answers (it may still be starting).
fn wait_for_status(root: Option<&Path>, prefix: &str, daemon: &mut Child) -> String {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let out = daqctl(root, prefix, &["--timeout", "2", "status"]);
        if out.status.success() {
            return text(&out);
        }
        if let Ok(Some(status)) = daemon.try_wait() {
            let mut err = String::new();
            if let Some(mut e) = daemon.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            panic!("daqd ended ({status}) before it answered: {err}");
        }
        assert!(
            Instant::now() < deadline,
            "daqd never answered: {}",
            text(&out)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// SIGTERM, as an operator stops it; its exit status.
fn stop(mut daemon: Child) -> std::process::ExitStatus {
    // SAFETY: kill(2) on our own child's pid, not yet reaped.
    unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) };
    daemon.wait().unwrap()
}

#[test]
fn without_a_flag_daqd_and_daqctl_meet_under_this_users_documented_root() {
    let prefix = format!("root-default-{}/", std::process::id());
    // Named before any daemon runs: the root a refusal names is the default.
    let out = daqctl(None, &prefix, &["--timeout", "1", "status"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    let root = documented_default_root();
    assert!(
        text(&out).contains(&format!("(iceoryx2 root {})", root.display())),
        "{}",
        text(&out)
    );
    let mut daemon = daqd(None, &prefix);
    let status = wait_for_status(None, &prefix, &mut daemon);
    assert!(status.contains("state "), "{status}");
    let socket = root.join(format!("{}stop.sock", prefix.replace('/', "_")));
    assert!(
        socket.exists(),
        "{} is not there while daqd runs",
        socket.display()
    );
    assert!(stop(daemon).success());
    assert!(!socket.exists(), "{} left behind", socket.display());
}

#[test]
fn two_daemons_on_one_prefix_under_two_roots_do_not_see_each_other() {
    let pid = std::process::id();
    let prefix = format!("root-two-{pid}/");
    let a = std::env::temp_dir().join(format!("daq-root-a-{pid}"));
    let b = std::env::temp_dir().join(format!("daq-root-b-{pid}"));
    let none = std::env::temp_dir().join(format!("daq-root-none-{pid}"));
    let mut first = daqd(Some(&a), &prefix);
    wait_for_status(Some(&a), &prefix, &mut first);
    // The same service names beside it: neither "already has its
    // publisher" nor a segment of the first root's in /dev/shm.
    let mut second = daqd(Some(&b), &prefix);
    wait_for_status(Some(&b), &prefix, &mut second);
    for root in [&a, &b] {
        let services = std::fs::read_dir(root.join("services")).unwrap().count();
        assert!(services > 0, "no service file in {}", root.display());
    }
    // A disarm under one root reaches its daemon alone.
    let out = daqctl(Some(&a), &prefix, &["disarm"]);
    assert!(out.status.success(), "{}", text(&out));
    let status_a = wait_for_status(Some(&a), &prefix, &mut first);
    assert!(status_a.contains("state disabled"), "{status_a}");
    let status_b = wait_for_status(Some(&b), &prefix, &mut second);
    assert!(
        !status_b.contains("state disabled"),
        "the other root's daemon was disarmed: {status_b}"
    );
    // A third root holds no daemon at all.
    let out = daqctl(Some(&none), &prefix, &["--timeout", "0.5", "status"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(stop(first).success());
    assert!(stop(second).success());
    for root in [&a, &b, &none] {
        let _ = std::fs::remove_dir_all(root);
    }
}
