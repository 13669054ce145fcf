//! Every program's every numeric flag with NaN, inf, -1, 0, 1e300, 1e-300,
//! 10^20 and a non-number, and every path it takes with an existing regular file,
//! a directory, a FIFO, /dev/null, a file in a missing folder and a 4 KiB
//! name: a value out of range is refused with exit 2 and one line naming
//! the flag, a path it cannot use with one line naming it (exit 1 or 2),
//! nothing panics, nothing waits for ever on a FIFO, and no file of the
//! user's is changed unless the table says the program replaces it.
//!
//! The table below is checked against each program's `--help`, so a flag
//! added to a program and not to the table fails the test. A program added
//! to the workspace gets its entry in [`PROGRAMS`] (daq-resim when it lands:
//! its `Program` goes beside daq-replay's).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// A whole number beyond u64 and beyond a year of seconds, written out
/// (a parser that reads `1e300`'s `e` as a unit still meets it).
const BIG: &str = "100000000000000000000";

/// The hostile numbers, each given as `--flag=VALUE`.
const NUMBERS: [&str; 8] = ["NaN", "inf", "-1", "0", "1e300", "1e-300", "abc", BIG];

/// The hostile paths.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Probe {
    /// An existing regular file of the user's ("keep me").
    Regular,
    /// An existing directory.
    Dir,
    /// A FIFO (opening it to write waits for a reader).
    Fifo,
    /// /dev/null.
    DevNull,
    /// A file in a folder that does not exist.
    MissingFolder,
    /// A name of 4 KiB (beyond NAME_MAX).
    Long,
}

const PROBES: [Probe; 6] = [
    Probe::Regular,
    Probe::Dir,
    Probe::Fifo,
    Probe::DevNull,
    Probe::MissingFolder,
    Probe::Long,
];

/// What a flag takes.
enum Kind {
    /// A number; `valid` lists the hostile numbers it takes (documented in
    /// its help), every other is refused with exit 2.
    Number { valid: &'static [&'static str] },
    /// A path; `accepts` lists the probes it takes (a program that writes
    /// there may replace an existing regular file only if it lists
    /// `Regular`); every other is refused.
    Path { accepts: &'static [Probe] },
    /// A name, a choice or an address: listed so that the table matches
    /// `--help`, probed elsewhere (their own tests).
    Other,
}

/// A flag (`--name`) or a positional argument (`<NAME>`) and what it takes.
struct Flag {
    name: &'static str,
    kind: Kind,
}

/// One program (or one subcommand of it) and how to run it briefly.
struct Program {
    bin: &'static str,
    /// The subcommand, if any.
    sub: Option<&'static str>,
    /// Arguments before the flag under test, in order: `<NAME>` stands for
    /// a positional argument's ordinary value (see [`ordinary`]).
    args: &'static [&'static str],
    /// Arguments that make an accepted run end soon (`--check`, a short
    /// `--duration`); one the flag under test sets is left out.
    quick: &'static [&'static str],
    flags: &'static [Flag],
}

const fn num(name: &'static str, valid: &'static [&'static str]) -> Flag {
    Flag {
        name,
        kind: Kind::Number { valid },
    }
}

const fn path(name: &'static str, accepts: &'static [Probe]) -> Flag {
    Flag {
        name,
        kind: Kind::Path { accepts },
    }
}

const fn other(name: &'static str) -> Flag {
    Flag {
        name,
        kind: Kind::Other,
    }
}

use Probe::{DevNull, Dir, MissingFolder, Regular};

/// Counts (usize, u64) take 0 and nothing else of the hostile numbers.
const COUNT: &[&str] = &["0"];
/// Seconds from 0 (0 and 1e-300 taken).
const FROM_ZERO: &[&str] = &["0", "1e-300"];
/// Seconds above 0 up to a year (1e-300 taken: it ends at once).
const ABOVE_ZERO: &[&str] = &["1e-300"];

/// The daemon's commands that take no value: their help is checked too.
const DAQCTL_PLAIN: [&str; 11] = [
    "arm",
    "disarm",
    "clear-fault",
    "zero-encoder",
    "clear-masses",
    "stand-up",
    "status",
    "controller",
    "compensation",
    "scenario",
    "rig-on-plate",
];

static PROGRAMS: &[Program] = &[
    Program {
        bin: "daqd",
        sub: None,
        args: &["--ipc-prefix={prefix}"],
        quick: &["--check"],
        flags: &[
            path("--config", &[]),
            other("--pacing"),
            other("--driver"),
            // Opened only by the run (--check says it cannot be opened).
            other("--port"),
            num("--duration", ABOVE_ZERO),
            other("--scenario"),
            other("--controller"),
            num("--cpu", COUNT),
            num("--probe-seconds", COUNT),
            other("--ipc-prefix"),
            // The root's checks (ownership, mode, a relative path) are
            // daq/tests/access.rs's.
            other("--ipc-root"),
            num("--wait-for-subscribers", COUNT),
        ],
    },
    Program {
        bin: "daqd",
        sub: None,
        args: &["--ipc-prefix={prefix}"],
        // The files it writes are checked by a run, not by --check.
        quick: &["--pacing=lockstep", "--duration=0.05", "-q"],
        flags: &[
            // A summary replaces the file of its name (documented).
            path("--summary-json", &[Regular, DevNull]),
            path("--record", &[]),
        ],
    },
    Program {
        bin: "daqctl",
        sub: Some("watch"),
        args: &["--timeout=0.3", "--ipc-prefix={prefix}", "watch", "q"],
        quick: &["--duration=0.2"],
        flags: &[
            num("--rate", &[]),
            num("--duration", ABOVE_ZERO),
            other("<FIELD>"),
        ],
    },
    Program {
        bin: "daqctl",
        sub: None,
        args: &["--ipc-prefix={prefix}"],
        quick: &["--timeout=0.3", "status"],
        flags: &[
            path("--config", &[]),
            other("--ipc-prefix"),
            other("--ipc-root"),
            num("--timeout", ABOVE_ZERO),
        ],
    },
    Program {
        bin: "daqctl",
        sub: Some("hz"),
        args: &["--timeout=0.3", "--ipc-prefix={prefix}", "hz", "state"],
        quick: &["--duration=0.2"],
        flags: &[
            num("--window", &[]),
            num("--duration", ABOVE_ZERO),
            other("<SERVICE>"),
        ],
    },
    Program {
        bin: "daqctl",
        sub: Some("echo"),
        args: &["--timeout=0.3", "--ipc-prefix={prefix}", "echo", "state"],
        quick: &["--duration=0.2"],
        flags: &[
            num("--count", COUNT),
            num("--duration", ABOVE_ZERO),
            other("<SERVICE>"),
        ],
    },
    Program {
        bin: "daqctl",
        sub: Some("events"),
        args: &["--timeout=0.3", "--ipc-prefix={prefix}", "events"],
        quick: &["--duration=0.2"],
        flags: &[num("--count", COUNT), num("--duration", ABOVE_ZERO)],
    },
    Program {
        bin: "daqctl",
        sub: Some("load-calibration"),
        args: &["--timeout=0.3", "--ipc-prefix={prefix}", "load-calibration"],
        quick: &[],
        // Sent to the daemon, which reads it (no daemon here: refused).
        flags: &[other("<FILE>")],
    },
    Program {
        bin: "daqctl",
        sub: Some("gains"),
        args: &[],
        quick: &[],
        // Positional numbers: the daemon's [control.bounds] judge them.
        flags: &[other("<MODE>"), other("<KP>"), other("<KV>")],
    },
    Program {
        bin: "daqctl",
        sub: Some("place-mass"),
        args: &[],
        quick: &[],
        flags: &[other("<KG>"), other("<X>"), other("<Y>")],
    },
    Program {
        bin: "daqctl",
        sub: Some("excite"),
        args: &[],
        quick: &[],
        flags: &[other("<ACTION>")],
    },
    Program {
        bin: "daq-log",
        sub: Some("record"),
        args: &["record", "<FILE>", "--ipc-prefix={prefix}"],
        quick: &["--duration=1"],
        flags: &[
            // A folder takes the split files; a record is never written
            // over a file.
            path("<FILE>", &[Dir]),
            num("--split-size", &[]),
            num("--split-time", &[]),
            num("--keep-total", &[]),
            num("--duration", &[]),
            path("--config", &[]),
            other("--ipc-prefix"),
            // The root's own checks: tools/tests/bad_input.rs, daq/tests/access.rs.
            other("--ipc-root"),
            // A report replaces the file of its name (documented).
            path("--report-json", &[Regular, DevNull]),
        ],
    },
    Program {
        bin: "daq-log",
        sub: Some("info"),
        args: &["info", "<FILE>"],
        quick: &[],
        flags: &[path("<FILE>", &[])],
    },
    Program {
        bin: "daq-log",
        sub: Some("recover"),
        args: &["recover", "<INPUT>", "<OUTPUT>"],
        quick: &[],
        flags: &[path("<INPUT>", &[]), path("<OUTPUT>", &[])],
    },
    Program {
        bin: "daq-export",
        sub: None,
        args: &["<FILE>"],
        quick: &[],
        flags: &[
            path("<FILE>", &[]),
            // The CSV replaces the file of its name (documented); /dev/null
            // counts the rows.
            path("--output", &[Regular, DevNull]),
            num("--from", &["0", "1e300", "1e-300", BIG]),
            num("--to", &["0", "1e300", "1e-300", BIG]),
        ],
    },
    Program {
        bin: "daq-plot",
        sub: None,
        args: &["<FILE>"],
        quick: &[],
        flags: &[path("<FILE>", &[]), path("--output", &[]), other("--title")],
    },
    Program {
        bin: "daq-replay",
        sub: None,
        args: &["<FILE>", "--ipc-prefix={prefix}"],
        quick: &[],
        flags: &[
            path("<FILE>", &[]),
            num("--speed", &["0"]),
            // Waits for subscribers that never come: killed.
            num("--wait-for-subscribers", COUNT),
            path("--config", &[]),
            other("--ipc-prefix"),
            // The root's own checks: tools/tests/bad_input.rs, daq/tests/access.rs.
            other("--ipc-root"),
        ],
    },
    Program {
        bin: "daq-foxglove",
        sub: None,
        args: &["--ipc-prefix={prefix}"],
        quick: &["--duration=0.2", "--port=0"],
        flags: &[
            path("--config", &[]),
            other("--ipc-prefix"),
            // The root's own checks: tools/tests/bad_input.rs, daq/tests/access.rs.
            other("--ipc-root"),
            other("--bind"),
            num("--port", COUNT),
            num("--state-rate", &[]),
            num("--duration", ABOVE_ZERO),
            num("--client-backlog", &[]),
        ],
    },
    Program {
        bin: "daq-monitor",
        sub: None,
        args: &["--ipc-prefix={prefix}"],
        // Not a terminal: an accepted run ends there.
        quick: &[],
        flags: &[
            path("--config", &[]),
            other("--ipc-prefix"),
            // The root's own checks: tools/tests/bad_input.rs, daq/tests/access.rs.
            other("--ipc-root"),
            num("--duration", ABOVE_ZERO),
        ],
    },
    Program {
        bin: "daq-experiment",
        sub: None,
        args: &[],
        quick: &[],
        flags: &[
            // A folder (made if missing) takes the records and figures.
            path("--out", &[Dir, MissingFolder]),
            path("--config", &[]),
            other("<SCENARIO>"),
        ],
    },
    Program {
        bin: "daq-board-sim",
        sub: None,
        args: &["-q", "--stall-at=5", "--stall-ms=100"],
        quick: &["--duration=0.2"],
        flags: &[
            path("--config", &[]),
            other("--scenario"),
            // The emulator's own row (the link never replaces a user's
            // file): tests of daq-board-sim --link.
            path("--link", &[]),
            num("--flip-rate", FROM_ZERO),
            num("--garbage-per-s", FROM_ZERO),
            num("--drop-rate", FROM_ZERO),
            num("--seed", COUNT),
            // Each with the other (clap requires both).
            num("--stall-at", FROM_ZERO),
            num("--stall-ms", &[]),
            num("--hangup-at", FROM_ZERO),
            // Another version emulates an incompatible board (documented).
            num("--protocol-version", COUNT),
            num("--current-limit", &["1e300", "1e-300", BIG]),
            num("--clock-ppm", &["-1", "0", "1e-300"]),
            // 0 is refused by the board's own check.
            num("--pwm-max", &[]),
            num("--duration", FROM_ZERO),
        ],
    },
    Program {
        bin: "daq-calib",
        sub: None,
        args: &["--ipc-prefix={prefix}"],
        quick: &[],
        flags: &[
            path("--output", &[]),
            path("--plan", &[]),
            path("--config", &[]),
            other("--ipc-prefix"),
            // The root's own checks: tools/tests/bad_input.rs, daq/tests/access.rs.
            other("--ipc-root"),
        ],
    },
    Program {
        bin: "daq-ident",
        sub: None,
        args: &["<RECORD>"],
        quick: &[],
        flags: &[
            path("<RECORD>", &[]),
            // Refused after the record is read (the test's record has no
            // excitation): named either way.
            other("--output"),
            other("--keep"),
            other("--scale"),
            // Only for a record without a configuration: refused first.
            other("--config"),
        ],
    },
    Program {
        bin: "daq-resim",
        sub: None,
        args: &["<RECORD>"],
        quick: &[],
        flags: &[
            path("<RECORD>", &[]),
            path("--config", &[]),
            path("--csv", &[]),
            path("--output", &[]),
        ],
    },
];

/// The flags a program's `--help` lists that take a value (`--name <V>`),
/// and its positional arguments (`<NAME>`).
fn help_flags(bin: &str, sub: Option<&str>) -> Vec<String> {
    let out = Command::new(tests::workspace_binary(bin))
        .args(sub)
        .arg("--help")
        .output()
        .expect("the program starts");
    let text = String::from_utf8_lossy(&out.stdout);
    let mut flags = Vec::new();
    for line in text.lines() {
        let t = line.trim_start();
        let indent = line.len() - t.len();
        if indent != 2 && indent != 6 {
            continue;
        }
        // A positional argument: `<NAME>`, or `[NAME]` when optional.
        if indent == 2 && (t.starts_with('<') || t.starts_with('[')) {
            let name = t[1..].split(['>', ']']).next().unwrap_or("");
            flags.push(format!("<{name}>"));
            continue;
        }
        let t = t
            .strip_prefix("-")
            .filter(|_| indent == 2)
            .map_or(t, |_| t.split_once(", ").map_or(t, |(_, long)| long));
        if let Some((name, rest)) = t.split_once(' ')
            && name.starts_with("--")
            && rest.starts_with('<')
        {
            flags.push(name.to_owned());
        }
    }
    flags
}

/// The subcommands a program's `--help` lists.
fn help_subcommands(bin: &str) -> Vec<String> {
    let out = Command::new(tests::workspace_binary(bin))
        .arg("--help")
        .output()
        .expect("the program starts");
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .filter(|c| *c != "help")
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_table_lists_every_flag_and_subcommand_of_every_program() {
    for p in PROGRAMS {
        let mut help = help_flags(p.bin, p.sub);
        // The flags of every entry of this program and subcommand.
        let mut table: Vec<String> = PROGRAMS
            .iter()
            .filter(|q| q.bin == p.bin && q.sub == p.sub)
            .flat_map(|q| q.flags.iter().map(|f| f.name.to_owned()))
            .collect();
        help.sort();
        table.sort();
        assert_eq!(
            table,
            help,
            "{} {}: the table's flags (left) against --help's (right)",
            p.bin,
            p.sub.unwrap_or("")
        );
    }
    for bin in ["daqctl", "daq-log"] {
        for sub in help_subcommands(bin) {
            let listed = PROGRAMS
                .iter()
                .any(|p| p.bin == bin && p.sub == Some(sub.as_str()));
            let plain = bin == "daqctl" && DAQCTL_PLAIN.contains(&sub.as_str());
            assert!(listed || plain, "{bin} {sub}: not in the table");
            if plain {
                assert!(
                    help_flags(bin, Some(&sub))
                        .iter()
                        .all(|f| !f.starts_with("--")),
                    "{bin} {sub} takes a value: give it a Program entry"
                );
            }
        }
    }
}

/// A folder of this test's own, with the probes and a short record in it.
struct Scene {
    dir: PathBuf,
    record: PathBuf,
}

fn scene() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("cli-hostile-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let record = dir.join("good.mcap");
        tests::run_ok(
            Command::new(tests::workspace_binary("daqd"))
                .args(["--pacing", "lockstep", "--duration", "0.2", "-q"])
                .arg(format!("--ipc-prefix=hostile-{}-rec/", std::process::id()))
                .arg("--record")
                .arg(&record),
        );
        Scene { dir, record }
    })
}

/// A path of the probe's kind, made afresh, in a folder of the run's own.
fn make_probe(probe: Probe, run_dir: &Path) -> PathBuf {
    match probe {
        Probe::Regular => {
            let p = run_dir.join("users.txt");
            std::fs::write(&p, "keep me\n").unwrap();
            p
        }
        Probe::Dir => {
            let p = run_dir.join("a-folder");
            std::fs::create_dir_all(&p).unwrap();
            p
        }
        Probe::Fifo => {
            let p = run_dir.join("a-fifo");
            let c = std::ffi::CString::new(p.to_str().unwrap()).unwrap();
            // SAFETY: mkfifo(3) with a valid NUL-terminated path.
            assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
            p
        }
        Probe::DevNull => PathBuf::from("/dev/null"),
        Probe::MissingFolder => run_dir.join("no-such-folder").join("x.out"),
        Probe::Long => run_dir.join("n".repeat(4096)),
    }
}

/// A positional argument's ordinary value, when it is not the one probed.
fn ordinary(p: &Program, name: &str, scene: &Scene, run_dir: &Path) -> String {
    match name {
        // What daq-log record writes: a new file.
        "<FILE>" if p.sub == Some("record") => run_dir.join("new.mcap").display().to_string(),
        "<FILE>" | "<INPUT>" | "<RECORD>" => scene.record.display().to_string(),
        "<OUTPUT>" => run_dir.join("out.mcap").display().to_string(),
        other => panic!("no ordinary value for {other}"),
    }
}

/// How one run ended.
struct Ending {
    /// The exit code, or None if it was still running and was killed.
    code: Option<i32>,
    stderr: String,
}

/// Runs `argv` in `run_dir`; a run the table expects to be accepted is
/// killed if it still runs after `grace` (what it does is not under test),
/// one expected to be refused is waited for until `hang` (a refusal that
/// never comes is a program waiting for ever: reported, not timed).
fn run(bin: &str, argv: &[String], run_dir: &Path, accepted: bool) -> Ending {
    let mut child: Child = Command::new(tests::workspace_binary(bin))
        .args(argv)
        .current_dir(run_dir)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the program starts");
    let limit = if accepted {
        Duration::from_secs(2)
    } else {
        Duration::from_secs(60)
    };
    let started = Instant::now();
    let code = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status.code().unwrap_or(-1));
        }
        if started.elapsed() > limit {
            // SAFETY: kill(2) of our own child, by its id.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            std::thread::sleep(Duration::from_millis(300));
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut stderr);
    }
    Ending { code, stderr }
}

/// The arguments for probing `flag` with `value` (a positional is put in
/// its place; an option goes after `args` as `--flag=value`).
fn argv(p: &Program, flag: &Flag, value: &str, scene: &Scene, run_dir: &Path) -> Vec<String> {
    static RUNS: AtomicUsize = AtomicUsize::new(0);
    let prefix = format!(
        "hostile-{}-{}/",
        std::process::id(),
        RUNS.fetch_add(1, Ordering::Relaxed)
    );
    let positional = flag.name.starts_with('<');
    let mut out: Vec<String> = p
        .args
        .iter()
        .filter(|a| !a.starts_with(&format!("{}=", flag.name)))
        .map(|a| match *a {
            a if a == flag.name => value.to_owned(),
            a if a.starts_with('<') => ordinary(p, a, scene, run_dir),
            a => a.replace("{prefix}", &prefix),
        })
        .collect();
    if !positional {
        out.push(format!("{}={value}", flag.name));
    }
    out.extend(
        p.quick
            .iter()
            .filter(|a| !a.starts_with(&format!("{}=", flag.name)))
            .map(|a| a.to_string()),
    );
    out
}

/// Requires a refusal: exit 2 (usage) or, for a path, 1; the first line
/// of standard error names `what`; nothing more than clap's hint after it.
fn assert_refused(ending: &Ending, what: &str, usage_only: bool, case: &str) {
    let e = &ending.stderr;
    assert!(!e.contains("panicked"), "{case}: a panic: {e}");
    let codes: &[i32] = if usage_only { &[2] } else { &[1, 2] };
    assert!(
        ending.code.is_some_and(|c| codes.contains(&c)),
        "{case}: expected a refusal (exit {codes:?}), got {:?}: {e}",
        ending.code
    );
    let lines: Vec<&str> = e.lines().filter(|l| !l.trim().is_empty()).collect();
    assert!(
        lines.first().is_some_and(|l| l.contains(what)),
        "{case}: the first line names {what}: {e}"
    );
    assert!(
        lines.len() == 1 || (lines.len() == 2 && lines[1].starts_with("For more information")),
        "{case}: one line: {e}"
    );
}

/// Requires an acceptance: no panic, no refusal naming `flag`.
fn assert_accepted(ending: &Ending, flag: &str, case: &str) {
    let e = &ending.stderr;
    assert!(!e.contains("panicked"), "{case}: a panic: {e}");
    assert_ne!(ending.code, Some(101), "{case}: {e}");
    let first = e.lines().next().unwrap_or("");
    assert!(
        !(ending.code == Some(2) && first.contains(flag)),
        "{case}: a documented value refused: {e}"
    );
}

/// Probes every flag of the programs named `bin`.
fn probe_program(bin: &str) {
    let scene = scene();
    for (i, p) in PROGRAMS.iter().filter(|p| p.bin == bin).enumerate() {
        for flag in p.flags {
            let run_dir = scene.dir.join(format!(
                "{bin}-{i}-{}",
                flag.name.trim_matches(['-', '<', '>'])
            ));
            std::fs::create_dir_all(&run_dir).unwrap();
            match &flag.kind {
                Kind::Number { valid } => probe_numbers(p, flag, valid, scene, &run_dir),
                Kind::Path { accepts } => probe_paths(p, flag, accepts, scene, &run_dir),
                Kind::Other => {}
            }
            let _ = std::fs::remove_dir_all(&run_dir);
        }
    }
}

fn probe_numbers(p: &Program, flag: &Flag, valid: &[&str], scene: &Scene, run_dir: &Path) {
    for value in NUMBERS {
        let argv = argv(p, flag, value, scene, run_dir);
        let case = format!("{} {}", p.bin, argv.join(" "));
        let accepted = valid.contains(&value);
        let ending = run(p.bin, &argv, run_dir, accepted);
        if accepted {
            assert_accepted(&ending, flag.name, &case);
        } else {
            // clap names `--flag <V>`; the programs' own checks `--flag:`.
            assert_refused(&ending, flag.name, true, &case);
        }
    }
}

fn probe_paths(p: &Program, flag: &Flag, accepts: &[Probe], scene: &Scene, run_dir: &Path) {
    for probe in PROBES {
        let case_dir = run_dir.join(format!("{probe:?}"));
        std::fs::create_dir_all(&case_dir).unwrap();
        let target = make_probe(probe, &case_dir);
        let value = target.display().to_string();
        let argv = argv(p, flag, &value, scene, &case_dir);
        let case = format!("{} {} [{probe:?}]", p.bin, argv.join(" ")).replace(&value, "PROBE");
        let accepted = accepts.contains(&probe);
        let ending = run(p.bin, &argv, &case_dir, accepted);
        if accepted {
            assert_accepted(&ending, flag.name, &case);
            continue;
        }
        // The message names the path (its last part: a long one is cut).
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().chars().take(64).collect::<String>())
            .unwrap_or_default();
        assert_refused(&ending, &name, false, &case);
        if probe == Probe::Regular {
            assert_eq!(
                std::fs::read_to_string(&target).unwrap(),
                "keep me\n",
                "{case}: the user's file changed"
            );
        }
        if probe == Probe::MissingFolder {
            assert!(
                !case_dir.join("no-such-folder").exists(),
                "{case}: the missing folder was made"
            );
        }
    }
}

#[test]
fn daqd_refuses_hostile_flags() {
    probe_program("daqd");
}

#[test]
fn daqctl_refuses_hostile_flags() {
    probe_program("daqctl");
}

#[test]
fn daq_log_refuses_hostile_flags() {
    probe_program("daq-log");
}

#[test]
fn daq_export_and_daq_plot_refuse_hostile_flags() {
    probe_program("daq-export");
    probe_program("daq-plot");
}

#[test]
fn daq_replay_refuses_hostile_flags() {
    probe_program("daq-replay");
}

#[test]
fn daq_foxglove_and_daq_monitor_refuse_hostile_flags() {
    probe_program("daq-foxglove");
    probe_program("daq-monitor");
}

#[test]
fn daq_experiment_refuses_hostile_flags() {
    probe_program("daq-experiment");
}

#[test]
fn daq_board_sim_refuses_hostile_flags() {
    probe_program("daq-board-sim");
}

#[test]
fn daq_calib_and_daq_ident_refuse_hostile_flags() {
    probe_program("daq-calib");
    probe_program("daq-ident");
}
