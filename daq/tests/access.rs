//! Who may watch and command, tried with the `daqd` and `daqctl` binaries
//! as different users: the daemon refuses an iceoryx2 root it cannot trust
//! and a service another process created with other settings; an outsider
//! is refused with a message that says permission; a member of the
//! daemon's group and root can disarm it through the stop socket.
//!
//! The tests that switch users need root: they are `#[ignore]`d with that
//! reason and named `as_root_...`; .ci/run runs them as root
//! (`cargo test --workspace -- --ignored as_root_`).

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use daq::Config;
use daq_ipc::{self as ipc, flags};

/// The unprivileged user the tests switch to.
const NOBODY: u32 = 65534;

/// Fails the test, naming why, unless it runs as root.
fn require_root() {
    // SAFETY: geteuid cannot fail.
    assert!(
        unsafe { libc::geteuid() } == 0,
        "switching users needs root: run this test as root (.ci/run does)"
    );
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("access-{}-{name}", std::process::id()))
}

/// Runs `command` as `uid` with primary group `gid` and exactly `groups`.
fn as_user<'a>(
    command: &'a mut Command,
    uid: u32,
    gid: u32,
    groups: &'static [u32],
) -> &'a mut Command {
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        command.pre_exec(move || {
            if libc::setgroups(groups.len(), groups.as_ptr()) != 0
                || libc::setgid(gid) != 0
                || libc::setuid(uid) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        })
    }
}

fn write_config(name: &str, root: &str, prefix: &str) -> PathBuf {
    let path = temp(name);
    std::fs::write(
        &path,
        format!(
            "[supervisor]\narm_at_start = true\ntiming_fault_ticks = 50\nsensor_fail_ticks = 50\n[ipc]\nroot = \"{root}\"\nprefix = \"{prefix}\"\n"
        ),
    )
    .unwrap();
    path
}

fn chown(path: &std::path::Path, uid: u32) {
    std::os::unix::fs::chown(path, Some(uid), Some(uid)).unwrap();
}

/// The folder of the copies [`runnable_by_all`] makes, removed when the
/// test process exits (the copies are the size of the binaries: 150 MB a
/// run had been left behind).
static BIN_DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

extern "C" fn remove_bin_dir() {
    if let Some(dir) = BIN_DIR.get() {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// A copy of `binary` that every user may run: the build's own folder may
/// sit where another user cannot reach it (a clone under /root).
fn runnable_by_all(binary: &str, name: &str) -> PathBuf {
    let dir = BIN_DIR.get_or_init(|| {
        // SAFETY: atexit(3) with a function that takes and returns nothing.
        unsafe { libc::atexit(remove_bin_dir) };
        temp("bin")
    });
    std::fs::create_dir_all(dir).unwrap();
    std::fs::set_permissions(dir, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let copy = dir.join(name);
    if !copy.exists() {
        let part = dir.join(format!("{name}.part-{:?}", std::thread::current().id()));
        // A hard link costs nothing; a copy where the folders are on two
        // file systems.
        if std::fs::hard_link(binary, &part).is_err() {
            std::fs::copy(binary, &part).unwrap();
        }
        std::fs::set_permissions(&part, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .unwrap();
        std::fs::rename(&part, &copy).unwrap();
    }
    copy
}

fn daqd() -> Command {
    Command::new(runnable_by_all(env!("CARGO_BIN_EXE_daqd"), "daqd"))
}

fn daqctl() -> Command {
    Command::new(runnable_by_all(env!("CARGO_BIN_EXE_daqctl"), "daqctl"))
}

/// Waits until the daemon of `config` publishes a tick that drives.
fn wait_driving(config: &daq_ipc::IpcConfig, child: &mut Child) {
    let node = ipc::node(config, "access_test").unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    let subscriber = loop {
        match ipc::open_state_subscriber(&node, config, 16) {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => panic!("{e}"),
        }
    };
    loop {
        while let Ok(Some(s)) = subscriber.receive() {
            if s.flags & flags::OUTPUT_ENABLED != 0 {
                return;
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("daqd ended: {status}");
        }
        assert!(Instant::now() < deadline, "daqd never drove the output");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn stop(mut child: Child) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert!(status.success(), "daqd: {status}");
}

fn output(command: &mut Command) -> (Option<i32>, String) {
    let out = command.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("{command:?}: {:?}: {text}", out.status.code());
    (out.status.code(), text)
}

#[test]
#[ignore = "needs root (switching users): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_a_root_another_user_owns_or_others_may_write_is_refused() {
    require_root();
    let root = temp("foreign-root");
    std::fs::create_dir_all(&root).unwrap();
    chown(&root, NOBODY);
    let config = write_config("foreign.toml", &root.display().to_string(), "foreign/");
    let (code, text) = output(
        daqd()
            .arg("--config")
            .arg(&config)
            .args(["--duration", "1"]),
    );
    assert_eq!(code, Some(1));
    assert!(text.contains("belongs to uid 65534"), "{text}");
    // --check says what the start would.
    let (code, text) = output(daqd().arg("--config").arg(&config).arg("--check"));
    assert_eq!(code, Some(1));
    assert!(text.contains("belongs to uid 65534"), "{text}");
    chown(&root, 0);
    std::fs::set_permissions(&root, std::os::unix::fs::PermissionsExt::from_mode(0o777)).unwrap();
    let (code, text) = output(
        daqd()
            .arg("--config")
            .arg(&config)
            .args(["--duration", "1"]),
    );
    assert_eq!(code, Some(1));
    assert!(text.contains("lets others write it"), "{text}");
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_file(&config);
}

#[test]
fn a_state_service_created_with_other_settings_is_refused() {
    use iceoryx2::prelude::ServiceName;
    let mut c = Config::default().ipc;
    c.prefix = format!("access-{}-fake/", std::process::id());
    let node = ipc::node(&c, "fake_publisher").unwrap();
    // A process that means to publish beside the daemon.
    let name = ServiceName::new(&ipc::service_name(&c, "state")).unwrap();
    let _fake = node
        .service_builder(&name)
        .publish_subscribe::<ipc::TickState>()
        .max_publishers(2)
        .max_subscribers(c.max_subscribers)
        .subscriber_max_buffer_size(c.state_buffer)
        .history_size(0)
        .enable_safe_overflow(false)
        .create()
        .unwrap();
    let (code, text) =
        output(daqd().args(["--duration", "1", "--quiet", "--ipc-prefix", &c.prefix]));
    assert_eq!(code, Some(1));
    assert!(
        text.contains("exists with settings that are not this daemon's"),
        "{text}"
    );
}

#[test]
#[ignore = "needs root (switching users): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_an_outsider_is_refused_with_permission_and_a_group_member_can_disarm() {
    require_root();
    let prefix = format!("access-{}-group/", std::process::id());
    let mut c = Config::default().ipc;
    c.prefix = prefix.clone();
    let mut child = daqd()
        .args(["--duration", "120", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_driving(&c, &mut child);
    // The daemon's root is root's own default (/tmp/iceoryx2-0), mode
    // 0750: another user names it (their own default is theirs).
    let daemon_root = ipc::root::root_dir(&c).display().to_string();
    let daqctl = || {
        let mut d = daqctl();
        d.args(["--ipc-root", &daemon_root]);
        d
    };
    let (code, text) = output(as_user(
        daqctl().args(["--ipc-prefix", &prefix, "status"]),
        NOBODY,
        NOBODY,
        &[],
    ));
    assert_eq!(code, Some(2));
    assert!(text.contains("permission denied"), "{text}");
    assert!(!text.contains("InternalError"), "{text}");
    let (code, text) = output(as_user(
        daqctl().args(["--ipc-prefix", &prefix, "disarm"]),
        NOBODY,
        NOBODY,
        &[],
    ));
    assert_eq!(code, Some(2));
    assert!(text.contains("permission denied"), "{text}");
    // A member of the daemon's group (root's group here) disarms it.
    let (code, text) = output(as_user(
        daqctl().args(["--ipc-prefix", &prefix, "disarm"]),
        NOBODY,
        NOBODY,
        &[0],
    ));
    assert_eq!(code, Some(0), "{text}");
    assert!(text.starts_with("accepted: disarmed"), "{text}");
    stop(child);
}

#[test]
#[ignore = "needs root (switching users): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_root_disarms_a_daemon_that_runs_as_another_user() {
    require_root();
    let root = temp("nobody-root");
    std::fs::create_dir_all(&root).unwrap();
    chown(&root, NOBODY);
    let config = write_config("nobody.toml", &root.display().to_string(), "nobody/");
    chown(&config, NOBODY);
    let mut child = as_user(
        daqd()
            .arg("--config")
            .arg(&config)
            .args(["--duration", "120", "--quiet"])
            .stderr(Stdio::null()),
        NOBODY,
        NOBODY,
        &[],
    )
    .spawn()
    .unwrap();
    // Ask until the loop runs (before, the answer is "not started yet").
    let deadline = Instant::now() + Duration::from_secs(60);
    let text = loop {
        let (code, text) = output(daqctl().arg("--config").arg(&config).arg("disarm"));
        if code == Some(0) {
            break text;
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("daqd ended: {status}");
        }
        assert!(
            Instant::now() < deadline,
            "root's disarm never accepted: {text}"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(text.starts_with("accepted: disarmed"), "{text}");
    stop(child);
    let _ = std::fs::remove_dir_all(&root);
    let _ = std::fs::remove_file(&config);
}
