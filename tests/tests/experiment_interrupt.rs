//! SIGINT (and SIGTERM) to daq-experiment, at moments from its start to
//! its end, never leaves an empty or truncated file under a name the user
//! reads: every file is whole (a PNG to its IEND chunk, a record the
//! reader accepts, a CSV row for each of its ticks) or absent, no partial
//! file is left beside them, and the exit is 130 (143 for SIGTERM) naming
//! what was kept. The moments are found, not timed: the delay grows until
//! a signal lands after the scenario's run, then is halved between the
//! last landing in the run and the first after the figure until one lands
//! while the figure is drawn.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use daq_record::read_recording;

/// A PNG's signature, and its last chunk (IEND, empty, with its CRC).
const PNG_START: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];
const PNG_END: [u8; 12] = [0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xae, 0x42, 0x60, 0x82];

fn out_dir(n: usize) -> PathBuf {
    std::env::temp_dir().join(format!("experiment-int-{}-{n}", std::process::id()))
}

/// daq-experiment e1 into `dir`, sent `signal` after `delay`.
fn interrupted(dir: &Path, delay: Duration, signal: i32) -> Output {
    let _ = std::fs::remove_dir_all(dir);
    let child = Command::new(tests::workspace_binary("daq-experiment"))
        .arg("e1")
        .arg("--out")
        .arg(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("daq-experiment starts");
    std::thread::sleep(delay);
    // SAFETY: kill(2) on our own child's pid, not yet waited for.
    unsafe { libc::kill(child.id() as i32, signal) };
    child.wait_with_output().expect("daq-experiment ends")
}

/// Every file in `dir` is whole: none empty, none partial; a PNG ends with
/// its IEND chunk, a record is read without error, a CSV has a row for
/// each of its record's ticks, a summary parses. Returns the names.
fn assert_all_whole(dir: &Path, stderr: &str) -> Vec<String> {
    let mut names = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return names;
    };
    for entry in entries {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&path).unwrap();
        assert!(
            !name.starts_with('.'),
            "a partial file left: {name} ({stderr})"
        );
        assert!(!bytes.is_empty(), "{name} is empty ({stderr})");
        match path.extension().and_then(|e| e.to_str()) {
            Some("png") => assert!(
                bytes.starts_with(&PNG_START) && bytes.ends_with(&PNG_END),
                "{name}: no IEND at its end, {} bytes ({stderr})",
                bytes.len()
            ),
            Some("mcap") => {
                let rec = read_recording(&path, false)
                    .unwrap_or_else(|e| panic!("{name}: refused by the reader: {e} ({stderr})"));
                let csv = std::fs::read_to_string(path.with_extension("csv")).unwrap();
                assert!(csv.ends_with('\n'), "the CSV's last row is whole");
                assert_eq!(csv.lines().count(), rec.states.len() + 1, "a row a tick");
            }
            Some("json") => {
                serde_json::from_slice::<serde_json::Value>(&bytes)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            _ => {}
        }
        names.push(name);
    }
    names.sort();
    if names.iter().any(|n| n == "e1.csv") {
        assert!(names.iter().any(|n| n == "e1.mcap"), "{names:?}");
    }
    names
}

/// Where a signal landed, from the exit and the line daq-experiment says.
#[derive(Debug, PartialEq)]
enum Landed {
    /// Before the handler was installed: killed, nothing written.
    BeforeStart,
    /// During the run: its partial files removed.
    Run,
    /// Between the run and its figure.
    AfterRun,
    /// While the figure was drawn: finished.
    Figure,
    /// After the figure, or after the end.
    Later,
}

fn landed(out: &Output, code: i32, files: &[String]) -> Landed {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let Some(rc) = out.status.code() else {
        assert!(files.is_empty(), "killed before it began: {files:?}");
        return Landed::BeforeStart;
    };
    if rc == 0 || rc == 1 {
        return Landed::Later;
    }
    assert_eq!(rc, code, "the documented exit code: {stderr}");
    let line = stderr.lines().last().unwrap_or_default();
    let kept = line.split("; kept ").nth(1).expect("says what it kept");
    let said: Vec<&str> = if kept == "nothing" {
        Vec::new()
    } else {
        kept.split(", ").collect()
    };
    let mut said: Vec<String> = said
        .iter()
        .map(|p| {
            Path::new(p)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    said.sort();
    assert_eq!(said, files, "what it says it kept is what is there: {line}");
    if line.contains("while running e1") {
        Landed::Run
    } else if line.contains("CSV and record: finished") {
        Landed::AfterRun
    } else if line.contains("while drawing") && line.contains("e1.png: finished it") {
        Landed::Figure
    } else {
        Landed::Later
    }
}

#[test]
fn an_interrupt_at_any_moment_leaves_whole_files_or_none() {
    let mut lo = Duration::ZERO;
    let mut hi: Option<Duration> = None;
    let mut seen = Vec::new();
    for n in 0..40 {
        let delay = match hi {
            None if lo.is_zero() => Duration::from_millis(20),
            None => lo * 2,
            Some(hi) => (lo + hi) / 2,
        };
        let dir = out_dir(n);
        let out = interrupted(&dir, delay, libc::SIGINT);
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        let files = assert_all_whole(&dir, &stderr);
        let at = landed(&out, 130, &files);
        println!("SIGINT at {delay:?}: {at:?}, kept {files:?}");
        let _ = std::fs::remove_dir_all(&dir);
        match at {
            Landed::BeforeStart | Landed::Run | Landed::AfterRun => lo = delay,
            Landed::Later => hi = Some(delay),
            Landed::Figure => {}
        }
        if !seen.contains(&at) {
            seen.push(at);
        }
        if seen.contains(&Landed::Run) && seen.contains(&Landed::Figure) {
            // The same moment, SIGTERM: the same files, its own code.
            let dir = out_dir(99);
            let out = interrupted(&dir, delay, libc::SIGTERM);
            let files = assert_all_whole(&dir, &String::from_utf8_lossy(&out.stderr));
            landed(&out, 143, &files);
            let _ = std::fs::remove_dir_all(&dir);
            return;
        }
    }
    panic!("no signal landed both during the run and during the figure: {seen:?}");
}
