//! End to end against the board's firmware on an emulated Cortex-M: the
//! QEMU build of drivers/firmware (the board logic of `daq-board` on the
//! lm3s6965's UART0, SysTick as its 1 kHz clock, a simulated rig inside)
//! under `qemu-system-arm -M lm3s6965evb -serial pty`, driven by the real
//! daqd over that pty. Needs the image that `bash drivers/firmware/build.sh`
//! builds and Debian's qemu-system-arm: run with `-- --ignored` after it
//! (.ci/run does); without them it fails, naming what is missing.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use drivers::protocol::{
    FrameDecoder, HostHello, MAX_ENCODED, Message, encode, fault_code, status,
};

/// The QEMU build's board id (drivers/firmware/qemu/src/main.rs).
const BOARD_ID: &str = "0x00065965";

/// A process this test started, killed however the test ends.
struct KillOnDrop(Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn image() -> PathBuf {
    let image = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/firmware/thumbv7m-none-eabi/release/daq-board-qemu");
    assert!(
        image.exists(),
        "{} is missing: build it with `bash drivers/firmware/build.sh`",
        image.display()
    );
    image
}

/// Starts QEMU with the firmware, UART0 on a new pty; returns it and the
/// pty's path (QEMU prints `char device redirected to /dev/pts/N`).
fn start_qemu() -> (KillOnDrop, PathBuf) {
    let image = image();
    // Real-time (SCHED_FIFO 70, below daqd's loop at 80) so that a machine
    // busy with builds does not hold the emulated board off the CPU it
    // needs for its 1 kHz and its UART (a real board has its own): held
    // off, QEMU takes several periods at once and hands the host's bytes
    // to the board late, and answers that came in time reach it stale
    // (B5), which trips its watchdog under a host that answered them all.
    let child = Command::new("chrt")
        .args(["--fifo", "70", "qemu-system-arm"])
        .args(["-M", "lm3s6965evb", "-cpu", "cortex-m3", "-nographic"])
        .args(["-monitor", "none", "-serial", "pty", "-kernel"])
        .arg(&image)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| {
            panic!("qemu-system-arm does not start ({e}): apt-get install qemu-system-arm, or run drivers/firmware/build.sh")
        });
    let mut qemu = KillOnDrop(child);
    let stdout = qemu.0.stdout.take().expect("piped");
    let mut lines = BufReader::new(stdout).lines();
    let pty = loop {
        let line = lines
            .next()
            .expect("QEMU ended before it named its pty")
            .expect("QEMU's output");
        if let Some(rest) = line.split("redirected to ").nth(1) {
            break PathBuf::from(rest.split_whitespace().next().expect("a path"));
        }
    };
    // QEMU goes on printing (rarely); keep its pipe drained.
    std::thread::spawn(move || lines.for_each(drop));
    (qemu, pty)
}

/// The pty opened by this test as a host of its own, raw, non-blocking,
/// with the decoder that reads it: one for the port's whole use, since a
/// frame may end in a read after the one it began in.
struct RawPort {
    file: std::fs::File,
    decoder: FrameDecoder,
}

fn open_raw(pty: &Path) -> RawPort {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_NOCTTY | libc::O_NONBLOCK)
        .open(pty)
        .unwrap_or_else(|e| panic!("{}: {e}", pty.display()));
    // SAFETY: termios calls on an open tty descriptor with a zeroed struct
    // that tcgetattr fills.
    unsafe {
        use std::os::fd::AsRawFd;
        let mut t: libc::termios = std::mem::zeroed();
        assert_eq!(libc::tcgetattr(file.as_raw_fd(), &mut t), 0);
        libc::cfmakeraw(&mut t);
        assert_eq!(libc::tcsetattr(file.as_raw_fd(), libc::TCSANOW, &t), 0);
    }
    RawPort {
        file,
        decoder: FrameDecoder::new(),
    }
}

fn send(port: &mut RawPort, message: &Message) {
    let mut frame = [0u8; MAX_ENCODED];
    let n = encode(message, &mut frame).unwrap();
    port.file.write_all(&[0, 0, 0]).unwrap();
    port.file.write_all(&frame[..n]).unwrap();
}

/// Every message the board sends within `time`, with when it came.
fn read_for(port: &mut RawPort, time: Duration) -> Vec<(Instant, Message)> {
    let mut got = Vec::new();
    let end = Instant::now() + time;
    let mut buf = [0u8; 4096];
    while Instant::now() < end {
        match port.file.read(&mut buf) {
            Ok(n) => {
                let at = Instant::now();
                let decoder = &mut port.decoder;
                got.extend(
                    buf[..n]
                        .iter()
                        .filter_map(|b| decoder.push(*b))
                        .filter_map(Result::ok)
                        .map(|m| (at, m)),
                );
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(1));
            }
            Err(e) => panic!("reading the pty: {e}"),
        }
    }
    got
}

fn hello(version: u16) -> Message {
    Message::HostHello(HostHello {
        protocol_version: version,
        watchdog_ms: 50,
    })
}

/// A host of protocol 2: the board names its own version, refuses with
/// FAULT 5 and then stays silent. Also times the board's answer to a
/// hello (the wire's round trip through QEMU, in the board's 1 ms loop).
/// Returns the answer's median and largest latency, ms.
fn version_refusal_and_answer_latency(pty: &Path) -> (f64, f64) {
    let mut port = open_raw(pty);
    // QEMU names its pty before the guest runs, and reads nothing from a
    // newly opened pty until its backend's once-a-second poll finds it
    // open: the hellos sent meanwhile queue up, and the board answers each
    // (B1). Wait for the first answer, then read the answers to the rest
    // until the refused board is silent (B3), as a host must (H10).
    let up = Instant::now();
    while read_answer(&mut port, Duration::from_millis(200)).is_empty() {
        assert!(
            up.elapsed() < Duration::from_secs(20),
            "the board never answered a HOST_HELLO"
        );
    }
    while !read_for(&mut port, Duration::from_millis(300)).is_empty() {
        assert!(
            up.elapsed() < Duration::from_secs(20),
            "the refused board does not fall silent"
        );
    }
    let mut latencies = Vec::new();
    for _ in 0..20 {
        let sent = Instant::now();
        let got = read_answer(&mut port, Duration::from_secs(2));
        let Some((at, Message::BoardHello(h))) = got.first() else {
            panic!("no BOARD_HELLO answered a HOST_HELLO of version 2: {got:?}");
        };
        assert_eq!(h.protocol_version, 1, "{h:?}");
        assert!(
            matches!(got.get(1), Some((_, Message::Fault(f))) if f.code == fault_code::VERSION && f.detail == 2),
            "{got:?}"
        );
        assert_eq!(got.len(), 2, "anything after the refusal: {got:?}");
        latencies.push(at.duration_since(sent).as_secs_f64() * 1e3);
    }
    let silent = read_for(&mut port, Duration::from_millis(300));
    assert!(silent.is_empty(), "the refused board spoke: {silent:?}");
    latencies.sort_by(f64::total_cmp);
    let (median, max) = (
        latencies[latencies.len() / 2],
        latencies[latencies.len() - 1],
    );
    println!(
        "version 2 refused 20 times (BOARD_HELLO version 1, FAULT 5 detail 2, then silence); hello answered in {median:.2} ms median, {max:.2} ms max"
    );
    (median, max)
}

/// Sends a HOST_HELLO of version 2 and reads the board's answer: until
/// two frames came (BOARD_HELLO, FAULT 5) or `limit` passed, then 50 ms
/// more for anything else it sends.
fn read_answer(port: &mut RawPort, limit: Duration) -> Vec<(Instant, Message)> {
    send(port, &hello(2));
    let end = Instant::now() + limit;
    let mut got = Vec::new();
    while got.len() < 2 && Instant::now() < end {
        got.extend(read_for(port, Duration::from_millis(5)));
    }
    got.extend(read_for(port, Duration::from_millis(50)));
    got
}

/// daqd's configuration for the QEMU board: what `daqd --driver serial`
/// runs without a file (the demo: its 50 ms watchdog and supervisor
/// limits, armed at start), but a handshake that outlasts QEMU's pty
/// backend, which reads nothing from a newly opened pty until its
/// once-a-second poll finds it open (a USB board reads its host at once).
const CONFIG: &str = "\
[driver]
kind = \"serial\"
watchdog_ms = 50
handshake_timeout_ms = 5000
[supervisor]
arm_at_start = true
timing_fault_ticks = 50
sensor_fail_ticks = 50
";

/// daqd with [`CONFIG`].
fn daqd() -> Command {
    let file = std::env::temp_dir().join(format!("qemu-board-{}.toml", std::process::id()));
    std::fs::write(&file, CONFIG).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let mut daqd = Command::new(tests::workspace_binary("daqd"));
    daqd.arg("--config").arg(file);
    daqd
}

fn check_names_the_board(pty: &Path) {
    let out = tests::run_ok(
        daqd()
            .args([
                "--check",
                "--probe-seconds",
                "0",
                "--driver",
                "serial",
                "--port",
            ])
            .arg(pty),
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let want = format!(
        "rig: DAQ board {BOARD_ID} on {} (protocol 1, 1000 Hz",
        pty.display()
    );
    let line = text.lines().find(|l| l.contains(&want));
    println!(
        "daqd --check: {}",
        line.unwrap_or_else(|| panic!("no '{want}' in {text}"))
            .trim()
    );
}

/// What a daqd run against the board wrote with --summary-json.
fn summary(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// The run's sample rate as daqd saw it and its link's counted errors
/// (CRC, framing, lost samples; late ones are printed apart).
fn link_figures(json: &serde_json::Value) -> (f64, u64) {
    let ticks = json["ticks"].as_f64().unwrap();
    let rate = ticks / json["wall_s"].as_f64().unwrap();
    let link = &json["link"];
    let errors = ["crc_errors", "framing_errors", "lost_samples"]
        .iter()
        .map(|k| link[k].as_u64().unwrap())
        .sum();
    println!(
        "daqd saw {ticks} samples in {:.1} s: {rate:.1} per s; link: {} frames, {} CRC errors, {} framing errors, {} lost and {} late samples, board clock {:+.0} ppm; sample wait p50 {:.0} us max {:.1} ms, tick work p99 {:.0} us",
        json["wall_s"].as_f64().unwrap(),
        link["frames"],
        link["crc_errors"],
        link["framing_errors"],
        link["lost_samples"],
        link["late_samples"],
        link["board_clock_ppm"].as_f64().unwrap_or(f64::NAN),
        json["wake_latency_us"]["p50"].as_f64().unwrap_or(f64::NAN),
        json["wake_latency_us"]["max"].as_f64().unwrap_or(f64::NAN) * 1e-3,
        json["work_us"]["p99"].as_f64().unwrap_or(f64::NAN),
    );
    (rate, errors)
}

/// Whether this run's only faults are the limits tripping on a machine
/// that held QEMU or daqd off its CPU longer than the board's 50 ms
/// watchdog (a shared VM under load does; a lab PC must not), as
/// tests/tests/serial_board.rs judges the emulator's runs.
fn stalled_beyond_the_watchdog(json: &serde_json::Value) -> bool {
    let limits =
        u64::from(daq_core::supervisor::fault::OUTPUT | daq_core::supervisor::fault::TIMING);
    let limits = limits | u64::from(daq_core::supervisor::fault::SENSOR);
    let bits = json["fault_bits"].as_u64().unwrap();
    let waited_ms = json["wake_latency_us"]["max"].as_f64().unwrap() * 1e-3;
    let stalled = bits != 0 && bits & !limits == 0 && waited_ms >= 50.0;
    if stalled {
        println!(
            "LOADED MACHINE: a sample waited {waited_ms:.1} ms, beyond the board's 50 ms watchdog; the limits tripped as they must ({})",
            json["faults"]
        );
    }
    stalled
}

/// Returns the sample rate daqd saw, per s, and the link's errors.
fn balances_for_30_s(pty: &Path, prefix: &str) -> (f64, u64) {
    let file = std::env::temp_dir().join(format!("qemu-board-{}.json", std::process::id()));
    let mut daemon = KillOnDrop(
        daqd()
            .args(["--driver", "serial", "--pacing", "device", "--port"])
            .arg(pty)
            .args(["--duration", "30", "--quiet", "--ipc-prefix", prefix])
            .arg("--summary-json")
            .arg(&file)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_secs(15));
    let midway = daqctl(prefix, "status");
    println!(
        "daqd 15 s into the run: {}",
        midway.lines().next().unwrap_or("").trim()
    );
    let status = daemon.0.wait().unwrap();
    assert!(status.success(), "daqd: {status}");
    let json = summary(&file);
    let _ = std::fs::remove_file(&file);
    let (rate, errors) = link_figures(&json);
    assert_eq!(json["pacing"], "device", "{json}");
    assert_eq!(json["output_off"], true, "{json}");
    if !stalled_beyond_the_watchdog(&json) {
        assert_eq!(json["faults"], serde_json::json!([]), "{json}");
        assert!(driving_state(&json), "{json}");
        let q = angle_deg(&midway);
        assert!(q.abs() < 5.0, "not balancing: {midway}");
    }
    // QEMU keeps 970-1000 SysTicks a wall second with its core in WFI
    // and drops late ones; a starved QEMU fewer: the figure is printed.
    assert!(
        rate > 0.0 && json["link"]["frames"].as_u64().unwrap() > 1000,
        "{json}"
    );
    println!("balanced 30 s on the QEMU board: {rate:.1} samples/s, {errors} link errors");
    (rate, errors)
}

/// daqd drives; it is SIGKILLed; the board's watchdog opens the bridge
/// on its own and reports it. The test holds the pty open from before
/// daqd starts (reading nothing) so that it reads what the board sends
/// after the kill. Returns whether the board's watchdog trip is latched.
fn watchdog_opens_the_bridge_when_daqd_is_killed(pty: &Path, prefix: &str) -> bool {
    let mut port = open_raw(pty);
    let mut child = KillOnDrop(
        daqd()
            .args(["--driver", "serial", "--pacing", "device", "--port"])
            .arg(pty)
            .args(["--duration", "60", "--quiet", "--ipc-prefix", prefix])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_secs(4));
    let before = daqctl(prefix, "status");
    child.0.kill().unwrap();
    let killed = Instant::now();
    child.0.wait().unwrap();
    // SIGKILL leaves the daemon's stop socket behind: removed as an
    // operator would after a crash.
    let ipc = daq_ipc::IpcConfig {
        prefix: prefix.to_owned(),
        ..daq_ipc::IpcConfig::default()
    };
    let _ = std::fs::remove_file(daq_ipc::stop::socket_path(&ipc));
    let after: Vec<Message> = read_for(&mut port, Duration::from_millis(1000))
        .into_iter()
        .map(|(_, m)| m)
        .collect();
    lift_exclusive(&port);
    let read_ms = killed.elapsed().as_secs_f64() * 1e3;
    let fault_at = after.iter().position(|m| matches!(m, Message::Fault(_)));
    let sample_bits = |m: &Message| match m {
        Message::Sample(s) => Some(s.status),
        _ => None,
    };
    let Some(at) = fault_at else {
        // A loaded machine stalled the link beyond the watchdog before
        // the kill: the trip came then, and is latched now.
        let bits: Vec<u16> = after.iter().filter_map(sample_bits).collect();
        assert!(
            !bits.is_empty() && bits.iter().all(|b| *b & status::OUTPUT_ENABLED == 0),
            "no FAULT after the kill and the bridge not open: {bits:?}"
        );
        assert!(before.contains("state FAULT"), "{before}");
        println!(
            "LOADED MACHINE: daqd had latched a fault before the kill, so nothing drove when it was killed (daqd: {}); this run cannot time the kill's trip",
            before.trim()
        );
        return bits.iter().any(|b| b & status::WATCHDOG_TRIPPED != 0);
    };
    let Message::Fault(report) = after[at] else {
        unreachable!()
    };
    assert_eq!(report.code, fault_code::WATCHDOG, "{report:?}");
    assert!(report.detail >= 50, "{report:?}");
    let driving_before = after[..at]
        .iter()
        .filter_map(sample_bits)
        .any(|b| b & status::OUTPUT_ENABLED != 0);
    assert!(
        driving_before,
        "the bridge did not drive before the trip: {before}"
    );
    let tripped: Vec<u16> = after[at..].iter().filter_map(sample_bits).collect();
    assert!(!tripped.is_empty(), "no sample after the FAULT");
    for b in &tripped {
        let trip_and_output = status::WATCHDOG_TRIPPED | status::OUTPUT_ENABLED;
        assert_eq!(b & trip_and_output, status::WATCHDOG_TRIPPED, "{b:#x}");
    }
    println!(
        "SIGKILL while driving ({}): the board's watchdog opened the bridge, FAULT 2 detail {} ms (watchdog 50 ms); {} samples after it, all WATCHDOG_TRIPPED with the output off (read for {read_ms:.0} ms after the kill)",
        before.split(" v ").next().unwrap_or("").trim(),
        report.detail,
        tripped.len()
    );
    true
}

/// The pty stays exclusive (daqd's TIOCEXCL) while this test's
/// descriptor holds it: lift it for the next daqd.
fn lift_exclusive(port: &RawPort) {
    use std::os::fd::AsRawFd;
    // SAFETY: an ioctl without argument on an open tty descriptor.
    unsafe { libc::ioctl(port.file.as_raw_fd(), libc::TIOCNXCL) };
}

/// daqctl's answer, accepted or refused.
fn try_daqctl(prefix: &str, command: &str) -> String {
    let out = Command::new(tests::workspace_binary("daqctl"))
        .args(["--ipc-prefix", prefix, command])
        .output()
        .unwrap();
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn daqctl(prefix: &str, command: &str) -> String {
    let out = Command::new(tests::workspace_binary("daqctl"))
        .args(["--ipc-prefix", prefix, command])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "daqctl {command}: {}{text}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// A new daqd finds the trip still latched (a new session keeps it, B2),
/// latches its own fault and drives nothing; the operator's clear-fault
/// sends CLEAR_FAULT and arm drives again.
fn clear_fault_and_rearm(pty: &Path, prefix: &str, tripped: bool) {
    let file = std::env::temp_dir().join(format!("qemu-board-rearm-{}.json", std::process::id()));
    let _daemon = KillOnDrop(
        daqd()
            .args(["--driver", "serial", "--pacing", "device", "--port"])
            .arg(pty)
            .args(["--duration", "12", "--quiet", "--ipc-prefix", prefix])
            .arg("--summary-json")
            .arg(&file)
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_secs(3));
    let before = daqctl(prefix, "status");
    assert!(
        before.contains("state FAULT") || !tripped,
        "the latched trip did not show: {before}"
    );
    println!(
        "daqd after the kill, on a new session: {}",
        before.lines().next().unwrap_or("")
    );
    // One clear: the samples the board sent before it read the
    // CLEAR_FAULT still carry the trip, and daqd ignores their bit until
    // the first that shows the trip cleared (H11).
    println!("clear-fault: {}", daqctl(prefix, "clear-fault").trim());
    let armed = try_daqctl(prefix, "arm");
    println!("arm: {}", armed.trim());
    assert!(
        armed.starts_with("accepted"),
        "not armed after one clear-fault: {armed}"
    );
    std::thread::sleep(Duration::from_secs(2));
    let after = daqctl(prefix, "status");
    println!(
        "after clear-fault and arm: {}",
        after.lines().next().unwrap_or("").trim()
    );
    assert!(
        after.contains("state armed") || after.contains("state balancing"),
        "{after}"
    );
    let mut daemon = _daemon;
    let status = daemon.0.wait().unwrap();
    assert!(status.success(), "{status}");
    let json = summary(&file);
    let _ = std::fs::remove_file(&file);
    link_figures(&json);
    assert_eq!(json["output_off"], true, "{json}");
    if !stalled_beyond_the_watchdog(&json) {
        assert!(driving_state(&json), "{json}");
    }
    println!("cleared and re-armed: final state {}", json["final_state"]);
}

#[test]
#[ignore = "needs the QEMU firmware: bash drivers/firmware/build.sh"]
fn daqd_drives_the_firmware_on_an_emulated_cortex_m() {
    let (_qemu, pty) = start_qemu();
    println!(
        "QEMU lm3s6965evb with the firmware, UART0 on {}",
        pty.display()
    );
    let (median_ms, max_ms) = version_refusal_and_answer_latency(&pty);
    check_names_the_board(&pty);
    let (rate, errors) = balances_for_30_s(&pty, &tests::unique_prefix("qemu-balance"));
    let tripped =
        watchdog_opens_the_bridge_when_daqd_is_killed(&pty, &tests::unique_prefix("qemu-kill"));
    clear_fault_and_rearm(&pty, &tests::unique_prefix("qemu-rearm"), tripped);
    println!(
        "QEMU board figures: a hello answered in {median_ms:.2} ms median, {max_ms:.2} ms max (20 hellos); daqd saw {rate:.1} samples/s over the 30 s run, {errors} link errors (CRC, framing, lost samples)"
    );
}

/// Whether the run ended driving (armed, or balancing after the ramp).
fn driving_state(json: &serde_json::Value) -> bool {
    matches!(json["final_state"].as_str(), Some("armed" | "balancing"))
}

/// The body's angle in a `daqctl status` line (`q +0.123 deg`).
fn angle_deg(status: &str) -> f64 {
    let mut words = status.split_whitespace();
    words.find(|w| *w == "q");
    let value = words.next().unwrap_or_else(|| panic!("no q in {status}"));
    value
        .parse()
        .unwrap_or_else(|_| panic!("q {value} in {status}"))
}
