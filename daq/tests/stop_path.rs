//! The operator's stop, tried against the `daqd` and `daqctl` binaries as a
//! lab meets them: SIGTERM switches the output off within two ticks and
//! daqd exits while its housekeeping is asked to read a FIFO or /dev/zero,
//! and while its terminal has stopped reading (Ctrl-S); a disarm goes
//! through with every command-client slot held; a path too long for the
//! command's field is refused, never cut.
//!
//! Each test counts ticks, not time: how many published ticks drove the
//! output after the signal was sent.

use std::os::fd::{FromRawFd, OwnedFd};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use daq::Config;
use daq_core::supervisor::State;
use daq_ipc::{self as ipc, TickState, command_kind, flags};

type StateSubscriber =
    iceoryx2::port::subscriber::Subscriber<iceoryx2::service::ipc::Service, TickState, ()>;

fn prefix(test: &str) -> String {
    format!("stop-{}-{test}/", std::process::id())
}

fn ipc_config(prefix: &str) -> daq_ipc::IpcConfig {
    let mut c = Config::default().ipc;
    c.prefix = prefix.to_owned();
    c
}

/// daqd on the embedded default (mock rig, timer pacing, armed at start).
fn daqd(prefix: &str, quiet: bool) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_daqd"));
    c.args(["--duration", "120", "--ipc-prefix", prefix]);
    if quiet {
        c.arg("--quiet");
    }
    c
}

fn driving(s: &TickState) -> bool {
    s.flags & flags::OUTPUT_ENABLED != 0
}

/// Reads ticks until one drives the output in `balancing`.
fn wait_until_driving(subscriber: &StateSubscriber, child: &mut Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        while let Ok(Some(s)) = subscriber.receive() {
            if driving(&s) && State::from_code(s.state) == Some(State::Balancing) {
                return;
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("daqd ended before it drove the output: {status}");
        }
        assert!(Instant::now() < deadline, "daqd never drove the output");
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// A quiet daqd on the embedded default on its own prefix, driving the
/// output, with a subscriber to its ticks.
struct Driving {
    prefix: String,
    config: daq_ipc::IpcConfig,
    node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    subscriber: StateSubscriber,
    child: Child,
}

fn driving_daqd(test: &str) -> Driving {
    let prefix = prefix(test);
    let config = ipc_config(&prefix);
    let node = ipc::node(&config, "stop_test").unwrap();
    let subscriber = ipc::open_state_subscriber(&node, &config, 1024).unwrap();
    let mut child = daqd(&prefix, true).stderr(Stdio::null()).spawn().unwrap();
    wait_until_driving(&subscriber, &mut child);
    Driving {
        prefix,
        config,
        node,
        subscriber,
        child,
    }
}

/// Sends SIGTERM, waits for daqd to exit, and counts the published ticks
/// that drove the output after the signal was sent. Returns that count
/// and whether daqd exited with success (it is killed if it has not
/// exited after a minute: then it ignored the signal).
fn terminate_and_count(child: &mut Child, subscriber: &StateSubscriber) -> (usize, bool, u64) {
    signal_and_count(libc::SIGTERM, child, subscriber)
}

/// [`terminate_and_count`] with another signal.
fn signal_and_count(
    signal: libc::c_int,
    child: &mut Child,
    subscriber: &StateSubscriber,
) -> (usize, bool, u64) {
    while let Ok(Some(_)) = subscriber.receive() {}
    let sent = rt_loop::monotonic_ns();
    // SAFETY: kill(2) on our own child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut driven_after = 0;
    let mut ticks_after = 0;
    let status = loop {
        while let Ok(Some(s)) = subscriber.receive() {
            if s.time_ns > sent {
                ticks_after += 1;
                driven_after += usize::from(driving(&s));
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            break Some(status);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    while let Ok(Some(s)) = subscriber.receive() {
        if s.time_ns > sent {
            ticks_after += 1;
            driven_after += usize::from(driving(&s));
        }
    }
    eprintln!(
        "after signal {signal}: {driven_after} ticks drove the output, {ticks_after} ticks published; exit {status:?}"
    );
    (
        driven_after,
        status.is_some_and(|s| s.success()),
        ticks_after,
    )
}

/// `daqctl disarm` on `prefix` succeeds: the loop applied it.
fn daqctl_disarms(prefix: &str) {
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", prefix, "disarm"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!(
        "daqctl disarm: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "daqctl disarm failed");
    assert!(stdout.starts_with("accepted: disarmed"), "{stdout}");
}

fn ask(client: &ipc::CommandClient, command: ipc::Command) -> ipc::Reply {
    ipc::request(client, command, Duration::from_secs(10)).expect("a reply")
}

#[test]
fn sigterm_stops_the_output_while_housekeeping_is_asked_to_read_a_fifo_and_dev_zero() {
    let Driving {
        prefix: _prefix,
        config,
        node,
        subscriber,
        mut child,
    } = driving_daqd("fifo");
    let fifo = std::env::temp_dir().join(format!("stop-{}-calibration.fifo", std::process::id()));
    let _ = std::fs::remove_file(&fifo);
    let c_path = std::ffi::CString::new(fifo.display().to_string()).unwrap();
    // SAFETY: mkfifo on a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0);
    let client = ipc::command_client(&node, &config).unwrap();
    // Nothing writes the FIFO: a reader that opened it would wait forever.
    for path in [fifo.display().to_string(), "/dev/zero".to_owned()] {
        let reply = ask(
            &client,
            ipc::Command::with_text(command_kind::LOAD_CALIBRATION, &path).unwrap(),
        );
        eprintln!("load-calibration {path}: {}", reply.reason());
        assert_eq!(reply.accepted, 0, "{path}: {}", reply.reason());
    }
    // The housekeeping thread still answers.
    let reply = ask(
        &client,
        ipc::Command::new(command_kind::SET_COMPENSATION, 1.0, 0.0, 0.0),
    );
    assert_eq!(reply.accepted, 1, "{}", reply.reason());
    let (driven_after, exited, ticks_after) = terminate_and_count(&mut child, &subscriber);
    let _ = std::fs::remove_file(&fifo);
    assert!(exited, "daqd did not exit on SIGTERM with success");
    assert!(
        ticks_after >= 1,
        "no tick after the signal said the output was off"
    );
    assert!(
        driven_after <= 2,
        "{driven_after} ticks drove the output after SIGTERM"
    );
}

/// A pseudo-terminal whose slave is daqd's terminal; the master is ours.
fn pty() -> (OwnedFd, OwnedFd) {
    // SAFETY: the posix_openpt family on a fresh master; every returned
    // descriptor is checked and owned once.
    unsafe {
        let master = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY);
        assert!(master >= 0, "posix_openpt");
        assert_eq!(libc::grantpt(master), 0);
        assert_eq!(libc::unlockpt(master), 0);
        let name = libc::ptsname(master);
        assert!(!name.is_null());
        let slave = libc::open(name, libc::O_RDWR | libc::O_NOCTTY);
        assert!(slave >= 0, "open the pty's slave");
        let mut tio: libc::termios = std::mem::zeroed();
        assert_eq!(libc::tcgetattr(slave, &mut tio), 0);
        tio.c_iflag |= libc::IXON;
        tio.c_lflag |= libc::ICANON;
        assert_eq!(libc::tcsetattr(slave, libc::TCSANOW, &tio), 0);
        (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave))
    }
}

#[test]
fn sigterm_stops_the_output_and_daqd_exits_while_its_terminal_is_stopped() {
    let prefix = prefix("xoff");
    let config = ipc_config(&prefix);
    let node = ipc::node(&config, "stop_test").unwrap();
    let subscriber = ipc::open_state_subscriber(&node, &config, 1024).unwrap();
    let (master, slave) = pty();
    // Ctrl-S before daqd writes its first line: the terminal takes nothing.
    // SAFETY: write(2) of one byte on our open master.
    let xoff = [0x13u8];
    assert_eq!(
        unsafe {
            libc::write(
                std::os::fd::AsRawFd::as_raw_fd(&master),
                xoff.as_ptr().cast(),
                1,
            )
        },
        1
    );
    std::thread::sleep(Duration::from_millis(100));
    let mut child = daqd(&prefix, false)
        .stdout(Stdio::from(slave.try_clone().unwrap()))
        .stderr(Stdio::from(slave))
        .spawn()
        .unwrap();
    wait_until_driving(&subscriber, &mut child);
    // Let status lines pile up against the stopped terminal.
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        while let Ok(Some(_)) = subscriber.receive() {}
        std::thread::sleep(Duration::from_millis(5));
    }
    let (driven_after, exited, _) = terminate_and_count(&mut child, &subscriber);
    drop(master);
    assert!(
        exited,
        "daqd did not exit on SIGTERM with its terminal stopped"
    );
    assert!(
        driven_after <= 2,
        "{driven_after} ticks drove the output after SIGTERM"
    );
}

#[test]
fn a_disarm_gets_through_with_every_command_client_slot_held() {
    let Driving {
        prefix,
        config,
        node,
        subscriber,
        mut child,
    } = driving_daqd("slots");
    // Hold every slot of the command service, and show that it is full.
    let held: Vec<_> = (0..config.max_clients)
        .map(|_| ipc::command_client(&node, &config).expect("a free slot"))
        .collect();
    let refused = ipc::command_client(&node, &config).map(|_| ()).unwrap_err();
    eprintln!("{} clients held; one more: {refused}", held.len());
    daqctl_disarms(&prefix);
    // The loop applied it before the answer: every tick after it is off.
    let answered = rt_loop::monotonic_ns();
    let mut seen = 0;
    let deadline = Instant::now() + Duration::from_secs(30);
    while seen < 100 {
        while let Ok(Some(s)) = subscriber.receive() {
            if s.time_ns > answered {
                assert!(
                    !driving(&s),
                    "tick {} drove the output after the disarm",
                    s.seq
                );
                assert_eq!(State::from_code(s.state), Some(State::Disabled));
                seen += 1;
            }
        }
        assert!(Instant::now() < deadline, "too few ticks after the disarm");
        std::thread::sleep(Duration::from_millis(2));
    }
    drop(held);
    let (driven_after, exited, _) = terminate_and_count(&mut child, &subscriber);
    assert!(exited);
    assert_eq!(driven_after, 0, "the rig drove again after the disarm");
}

#[test]
fn with_every_subscriber_slot_held_status_comes_from_the_stop_socket_and_a_disarm_gets_through() {
    let Driving {
        prefix,
        config,
        node,
        subscriber,
        mut child,
    } = driving_daqd("subscribers");
    // The test's own subscriber holds one slot; hold the rest of every
    // service's, and show that the state service is full.
    let mut held_state = Vec::new();
    while let Ok(s) = ipc::open_state_subscriber(&node, &config, 16) {
        held_state.push(s);
    }
    assert_eq!(held_state.len() + 1, config.max_subscribers);
    let held_health: Vec<_> = (0..config.max_subscribers)
        .map_while(|_| ipc::open_health_subscriber(&node, &config).ok())
        .collect();
    let held_events: Vec<_> = (0..config.max_subscribers)
        .map_while(|_| ipc::open_events_subscriber(&node, &config).ok())
        .collect();
    let held_config: Vec<_> = (0..config.max_subscribers)
        .map_while(|_| ipc::open_config_subscriber(&node, &config).ok())
        .collect();
    eprintln!(
        "held: state {} (+1), health {}, events {}, config {}",
        held_state.len(),
        held_health.len(),
        held_events.len(),
        held_config.len()
    );
    // The operator's status needs no slot: the stop socket gives the
    // state, and says why it came from there.
    let status = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", &prefix, "status"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&status.stdout);
    eprintln!(
        "daqctl status: {:?}: {text}{}",
        status.status.code(),
        String::from_utf8_lossy(&status.stderr)
    );
    assert_eq!(status.status.code(), Some(0), "{text}");
    assert!(
        text.starts_with("state balancing faults none (from the stop socket, the loop ticked ")
            && text.contains("subscriber slots ([ipc] max_subscribers) are taken"),
        "{text}"
    );
    // The operator's stop needs no slot either; the prefix without its
    // `/` is the same prefix (N1).
    let bare = prefix.trim_end_matches('/');
    let mut socket = std::os::unix::net::UnixStream::connect(ipc::stop::socket_path(&config))
        .expect("the stop socket");
    std::io::Write::write_all(&mut socket, format!("disarm {bare}\n").as_bytes()).unwrap();
    let mut answer = String::new();
    std::io::Read::read_to_string(&mut socket, &mut answer).unwrap();
    assert!(answer.starts_with("accepted disabled "), "{answer}");
    drop((held_state, held_health, held_events, held_config));
    let (_, exited, _) = terminate_and_count(&mut child, &subscriber);
    assert!(exited);
}

#[test]
fn a_path_too_long_for_the_command_is_refused_not_cut() {
    let long = format!("/tmp/{}/calibration.toml", "d".repeat(150));
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", "stop-nodaemon/", "load-calibration", &long])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    // canonicalize fails first on a path that does not exist; a long path
    // that exists is refused for its length.
    let dir = std::env::temp_dir().join(format!("stop-{}-{}", std::process::id(), "d".repeat(120)));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("calibration.toml");
    std::fs::write(&file, "").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", "stop-nodaemon/", "load-calibration"])
        .arg(&file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("a command's text holds at most 127 bytes"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_daemon_refuses_a_text_that_fills_its_field_and_marks_a_cut_reason() {
    let Driving {
        prefix: _prefix,
        config,
        node,
        subscriber,
        mut child,
    } = driving_daqd("text");
    let client = ipc::command_client(&node, &config).unwrap();
    // A client that fills the field (no terminating zero) is refused.
    let mut full = ipc::Command::new(command_kind::LOAD_CALIBRATION, 0.0, 0.0, 0.0);
    full.text = [b'/'; 128];
    let reply = ask(&client, full);
    assert_eq!(reply.accepted, 0);
    assert!(
        reply.reason().contains("may have been cut"),
        "{}",
        reply.reason()
    );
    // A refusal longer than the reply's field says it was cut.
    let missing = format!("/nonexistent/{}/c.toml", "x".repeat(100));
    let reply = ask(
        &client,
        ipc::Command::with_text(command_kind::LOAD_CALIBRATION, &missing).unwrap(),
    );
    eprintln!("reason: {}", reply.reason());
    assert_eq!(reply.accepted, 0);
    assert!(
        reply.reason().ends_with(ipc::CUT_MARK),
        "{}",
        reply.reason()
    );
    let (_, exited, _) = terminate_and_count(&mut child, &subscriber);
    assert!(exited);
}

#[test]
fn idle_and_dribbling_connections_to_the_stop_socket_do_not_delay_a_disarm() {
    use std::io::{Read, Write};
    use std::os::unix::net::UnixStream;
    let Driving {
        prefix,
        config,
        node: _node,
        subscriber,
        mut child,
    } = driving_daqd("idle");
    let path = ipc::stop::socket_path(&config);
    // More idle connections than the socket holds, and a few that dribble.
    let mut idle: Vec<UnixStream> = (0..300)
        .filter_map(|_| UnixStream::connect(&path).ok())
        .collect();
    for c in idle.iter_mut().take(5) {
        let _ = c.write_all(b"dis");
    }
    eprintln!("{} idle connections held", idle.len());
    daqctl_disarms(&prefix);
    drop(idle);
    // What is not a request line is refused with a line, not dropped.
    for request in [&b"\xff\xfe\n"[..], b"disarm", b"arm\n"] {
        let mut s = UnixStream::connect(&path).unwrap();
        s.write_all(request).unwrap();
        let mut answer = String::new();
        let _ = s.read_to_string(&mut answer);
        eprintln!("{request:?}: {answer}");
        assert!(answer.starts_with("refused "), "{request:?}: {answer:?}");
    }
    let (_, exited, _) = terminate_and_count(&mut child, &subscriber);
    assert!(exited);
}

#[test]
fn a_flood_of_connections_to_the_stop_socket_does_not_put_a_disarm_out() {
    use std::os::unix::net::UnixStream;
    use std::sync::atomic::{AtomicBool, Ordering};
    let Driving {
        prefix,
        config,
        node: _node,
        subscriber,
        mut child,
    } = driving_daqd("flood");
    let path = ipc::stop::socket_path(&config);
    // A client that connects as fast as it can and holds up to 900
    // connections (closing the oldest 300 when it has them all), as the
    // outside tester's did: a daemon that accepts every pending
    // connection before reading any puts out the disarm that waits among
    // them.
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let made = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let flooding = {
        let (stop, made) = (std::sync::Arc::clone(&stop), std::sync::Arc::clone(&made));
        let path = path.clone();
        std::thread::spawn(move || {
            let mut held = std::collections::VecDeque::new();
            while !stop.load(Ordering::Relaxed) {
                if let Ok(c) = UnixStream::connect(&path) {
                    held.push_back(c);
                    made.fetch_add(1, Ordering::Relaxed);
                }
                if held.len() >= 900 {
                    held.drain(..300);
                }
            }
        })
    };
    // The disarms go in once the flood is in full swing (1000 connections
    // made, whatever the machine's speed), and it goes on through them.
    let deadline = Instant::now() + Duration::from_secs(30);
    while made.load(Ordering::Relaxed) < 1000 {
        assert!(
            Instant::now() < deadline,
            "the flood made only {} connections in 30 s",
            made.load(Ordering::Relaxed)
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    let before = made.load(Ordering::Relaxed);
    let mut answers = Vec::new();
    for _ in 0..10 {
        let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
            .args(["--ipc-prefix", &prefix, "disarm"])
            .output()
            .unwrap();
        answers.push(format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let during = made.load(Ordering::Relaxed) - before;
    stop.store(true, Ordering::Relaxed);
    flooding.join().unwrap();
    let accepted = answers
        .iter()
        .filter(|a| a.starts_with("accepted: disarmed"))
        .count();
    eprintln!(
        "{before} flooding connections before the disarms, {during} during them; {accepted} of 10 disarms accepted: {answers:?}"
    );
    assert!(during > 0, "the flood stopped before the disarms");
    assert_eq!(accepted, 10, "{answers:?}");
    let (_, exited, _) = terminate_and_count(&mut child, &subscriber);
    assert!(exited);
}

#[test]
fn a_second_daqd_whose_prefix_maps_to_the_same_stop_socket_is_refused() {
    let Driving {
        prefix,
        config,
        node: _node,
        subscriber,
        mut child,
    } = driving_daqd("shared/x");
    // `stop-<pid>-shared/x/` and `stop-<pid>-shared_x/` are two prefixes
    // with one stop socket path.
    let twin = prefix.replace("shared/x/", "shared_x/");
    assert_ne!(twin, prefix);
    assert_eq!(
        ipc::stop::socket_path(&ipc_config(&twin)),
        ipc::stop::socket_path(&config)
    );
    let out = daqd(&twin, true).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("the twin: {:?}: {err}", out.status.code());
    assert!(!out.status.success());
    assert!(err.contains("another daqd serves it"), "{err}");
    // A disarm meant for the twin prefix, where nothing runs, is refused by
    // the daemon whose socket it reached, and its rig drives on (it was
    // taken, and daqctl said "accepted" for a rig that was not there).
    while let Ok(Some(_)) = subscriber.receive() {}
    let out = Command::new(env!("CARGO_BIN_EXE_daqctl"))
        .args(["--ipc-prefix", &twin, "disarm"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert_eq!(
        stdout.trim_end(),
        format!(
            "refused: this stop socket is the daqd's on prefix {prefix}, not {twin}: no daqd serves {twin}"
        )
    );
    let deadline = Instant::now() + Duration::from_secs(10);
    // Every sample since the refusal drives: 100 of them.
    let mut driving = 0;
    while driving < 100 {
        assert!(Instant::now() < deadline, "the rig stopped driving");
        while let Ok(Some(s)) = subscriber.receive() {
            assert_ne!(s.flags & ipc::flags::OUTPUT_ENABLED, 0, "disarmed");
            driving += 1;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // The first daemon's socket is still its own: a disarm reaches it.
    daqctl_disarms(&prefix);
    let (_, exited, _) = terminate_and_count(&mut child, &subscriber);
    assert!(exited);
}

#[test]
fn every_signal_that_would_end_daqd_stops_it_cleanly_with_the_output_off() {
    // Their default action ends the process without the output off (the
    // outside tester's SIGUSR1 did: exit 138, no last sample).
    for (name, signal) in [
        ("usr1", libc::SIGUSR1),
        ("quit", libc::SIGQUIT),
        ("xcpu", libc::SIGXCPU),
    ] {
        let Driving {
            subscriber,
            mut child,
            ..
        } = driving_daqd(&format!("signal-{name}"));
        let (driven_after, exited, ticks_after) = signal_and_count(signal, &mut child, &subscriber);
        assert!(exited, "SIG{name}: daqd did not exit 0");
        assert!(
            driven_after <= 2,
            "{driven_after} ticks drove after SIG{name}"
        );
        assert!(
            ticks_after > driven_after as u64,
            "SIG{name}: no last sample with the output off"
        );
    }
}

#[test]
fn a_closed_terminal_sighup_stops_daqd_cleanly_with_the_output_off() {
    let Driving {
        prefix: _prefix,
        config,
        node: _node,
        subscriber,
        mut child,
    } = driving_daqd("hup");
    let (driven_after, exited, ticks_after) =
        signal_and_count(libc::SIGHUP, &mut child, &subscriber);
    assert!(exited, "daqd did not stop cleanly on SIGHUP");
    assert!(ticks_after >= 1, "no last sample saying the output is off");
    assert!(driven_after <= 2, "{driven_after} ticks drove after SIGHUP");
    assert!(
        !ipc::stop::socket_path(&config).exists(),
        "stop socket left behind"
    );
}

#[test]
fn the_python_stop_socket_client_of_docs_ipc_md_disarms_the_daemon() {
    // The doc's own program, with this test's socket path in place of the
    // default one.
    let doc =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/ipc.md")).unwrap();
    let section = &doc[doc.find("## The stop socket").expect("the section")..];
    let start = section.find("```python\n").expect("a Python block") + "```python\n".len();
    let program = &section[start..start + section[start..].find("```").unwrap()];
    let prefix = prefix("doc");
    let config = ipc_config(&prefix);
    let path = ipc::stop::socket_path(&config);
    let program = program.replace(
        "f\"/tmp/iceoryx2-{os.geteuid()}/rig_stop.sock\"",
        &format!("{:?}", path.display().to_string()),
    );
    assert!(program.contains(&path.display().to_string()), "{program}");
    let node = ipc::node(&config, "stop_test").unwrap();
    let subscriber = ipc::open_state_subscriber(&node, &config, 1024).unwrap();
    let mut child = daqd(&prefix, true).stderr(Stdio::null()).spawn().unwrap();
    wait_until_driving(&subscriber, &mut child);
    let out = Command::new("python3")
        .args(["-c", &program])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!(
        "{program}\n-> {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success());
    assert_eq!(
        stdout.trim(),
        "accepted disabled 0x0",
        "as the doc's comment says"
    );
    let (driven_after, exited, _) = terminate_and_count(&mut child, &subscriber);
    assert!(exited);
    assert_eq!(driven_after, 0);
}
