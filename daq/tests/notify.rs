//! daqd under a stand-in systemd: `NOTIFY_SOCKET` points at a socket this
//! test owns. It must say READY once the loop runs, ping WATCHDOG at half
//! the watchdog interval while the loop is healthy, stop pinging while the
//! loop is stalled (a mock stall), and say STOPPING at the end.

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn ready_then_watchdog_pings_that_stop_while_the_loop_is_stalled() {
    let dir = std::env::temp_dir().join(format!("daqd-notify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let socket_path = dir.join("notify.sock");
    let _ = std::fs::remove_file(&socket_path);
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(50)))
        .unwrap();
    let config = dir.join("daqd.toml");
    std::fs::write(
        &config,
        format!(
            "[loop]\npacing = \"timer\"\n[supervisor]\narm_at_start = true\n[ipc]\nprefix = \"notify-{}/\"\n\
             [mock.fault]\nkind = \"stall\"\nstart_s = 2.0\nduration_ms = 2500.0\n",
            std::process::id()
        ),
    )
    .unwrap();
    let start = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_daqd"))
        .arg("--config")
        .arg(&config)
        .args(["--quiet", "--duration", "6"])
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", "400000")
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut messages: Vec<(f64, String)> = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        if let Ok(n) = socket.recv(&mut buf) {
            messages.push((
                start.elapsed().as_secs_f64(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
        if child.try_wait().unwrap().is_some() {
            while let Ok(n) = socket.recv(&mut buf) {
                messages.push((
                    start.elapsed().as_secs_f64(),
                    String::from_utf8_lossy(&buf[..n]).into_owned(),
                ));
            }
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "daqd did not stop"
        );
    }
    assert!(child.wait().unwrap().success());
    let _ = std::fs::remove_dir_all(&dir);

    let ready = messages
        .iter()
        .position(|(_, m)| m.contains("READY=1"))
        .expect("READY=1");
    let pings: Vec<f64> = messages
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    assert!(
        pings.iter().all(|t| *t >= messages[ready].0),
        "no ping before READY"
    );
    assert!(
        messages.iter().any(|(_, m)| m.starts_with("STATUS=")),
        "a status line"
    );
    assert!(
        messages.last().unwrap().1.contains("STOPPING=1"),
        "STOPPING at the end"
    );
    // The longest silence is the stall (2.5 s): no ping while stalled.
    let (gap_at, gap) = pings
        .windows(2)
        .enumerate()
        .map(|(i, w)| (i, w[1] - w[0]))
        .fold((0, 0.0), |best, g| if g.1 > best.1 { g } else { best });
    assert!(
        gap > 1.5,
        "pings went on while the loop was stalled (longest silence {gap:.2} s)"
    );
    // Before the stall the pings come at half the 400 ms interval.
    let mut before: Vec<f64> = pings[..=gap_at].windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        before.len() >= 3,
        "{} pings before the stall",
        before.len() + 1
    );
    before.sort_by(f64::total_cmp);
    let median = before[before.len() / 2];
    assert!(
        (0.1..=0.4).contains(&median),
        "median ping interval {median:.3} s, expected about 0.2 s"
    );
    // And they resume once the loop runs again.
    assert!(pings.len() > gap_at + 2, "pings resumed after the stall");
}
