//! `daqctl` as a newcomer meets it: a prefix given without its trailing
//! `/` names the same services, `status` waits for and prints the health
//! line, and negative numbers need no `--`.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn daqctl(prefix: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", prefix])
        .args(args)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprintln!("daqctl {args:?}: {:?}: {text}", out.status.code());
    (out.status.code(), text)
}

#[test]
fn a_prefix_without_its_slash_status_with_health_and_negative_numbers() {
    // No trailing slash: the services are `<prefix>/state`, ...
    let prefix = format!("ctl-{}", std::process::id());
    let mut child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .args(["--duration", "60", "--quiet", "--ipc-prefix", &prefix])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut with_slash = daq::Config::default().ipc;
    with_slash.prefix = format!("{prefix}/");
    let node = daq::ipc::node(&with_slash, "ctl_test").unwrap();
    let subscriber = daq::ipc::open_state_subscriber(&node, &with_slash, 16).unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while !matches!(subscriber.receive(), Ok(Some(_))) {
        assert!(Instant::now() < deadline, "nothing on {prefix}/state");
        std::thread::sleep(Duration::from_millis(10));
    }
    let (code, text) = daqctl(&prefix, &["status"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains(" pym ") && text.contains(" force "), "{text}");
    assert!(
        text.lines().any(|l| l.starts_with("ticks ")),
        "no health line: {text}"
    );
    let (code, text) = daqctl(&prefix, &["place-mass", "0.2", "-0.03", "0.03"]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.starts_with("accepted: mass placed"), "{text}");
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    assert!(child.wait().unwrap().success());
}
