//! Damaged records and files that are not records: every reader verifies
//! (a chunk whose CRC fails is named, never read as data), `daq-log recover`
//! keeps every intact chunk around a damaged one without ever allocating
//! more than the file holds, and a FIFO, a device or a folder is refused at
//! once.

// The daemon's tests' helpers: the small tmpfs to fill.
#[path = "../../daq/tests/common/mod.rs"]
mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use daq_ipc::{Health, TickState};
use daq_record::{Recorder, Split};

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("daq-damaged-{}-{name}", std::process::id()))
}

/// A record of several chunks: 60 s of ticks at 1 kHz with values that
/// vary, so that the writer's 4 MiB chunks fill up (8 or so), a health
/// report every second and the `daqd` metadata.
fn record(name: &str) -> PathBuf {
    let path = temp(name);
    let _ = std::fs::remove_file(&path);
    let mut recorder = Recorder::create(&path, Split::default()).unwrap();
    recorder
        .set_metadata(BTreeMap::from([
            ("daemon_version".to_owned(), "test".to_owned()),
            ("config".to_owned(), "[control]\n".to_owned()),
        ]))
        .unwrap();
    for seq in 1..=60_000u64 {
        let t = seq as f64 * 1e-3;
        recorder
            .state(&TickState {
                seq,
                time_ns: seq * 1_000_000,
                tick: seq,
                counts: (4000.0 * (0.7 * t).sin()) as i64,
                q: 0.1 * (6.0 * t).sin(),
                qd: 0.6 * (6.0 * t).cos(),
                u: 0.05 * (3.0 * t).sin(),
                tau_hat: 0.01 * (2.0 * t).cos(),
                v_cmd: -2.0 * (6.0 * t).sin(),
                v_applied: -2.0 * (6.0 * t).sin(),
                pxc: 0.003 * (6.0 * t).cos(),
                pxm: 0.004 * (6.1 * t).cos(),
                pym: 0.001 * (5.0 * t).sin(),
                cell_force: [1.0 + t.sin(), 2.0 + t.cos(), 3.0 - t.sin(), 4.0 - t.cos()],
                cell_raw: [seq as i32, -(seq as i32), 7 * seq as i32, 11],
                wake_latency_ns: (seq * 7919 % 50_000) as u32,
                work_ns: (seq * 104_729 % 90_000) as u32,
                ..TickState::default()
            })
            .unwrap();
        if seq % 1000 == 0 {
            recorder
                .health(&Health {
                    time_ns: seq * 1_000_000,
                    ..Health::default()
                })
                .unwrap();
        }
    }
    recorder.finish().unwrap();
    path
}

/// Each chunk of a whole record: (offset, length, messages), from its
/// summary.
fn chunks(bytes: &[u8]) -> Vec<(usize, usize, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("a summary");
    summary
        .chunk_indexes
        .iter()
        .map(|index| {
            let messages = summary.stream_chunk(bytes, index).unwrap().count();
            (
                index.chunk_start_offset as usize,
                index.chunk_length as usize,
                messages,
            )
        })
        .collect()
}

/// Where the compressed data of the chunk at `offset` starts.
fn chunk_data(bytes: &[u8], offset: usize) -> usize {
    // opcode, length, start, end, uncompressed size, CRC, compression string,
    // compressed size.
    let name = u32::from_le_bytes(bytes[offset + 37..offset + 41].try_into().unwrap()) as usize;
    offset + 41 + name + 8
}

/// Runs a tool to its end. A tool that opens a FIFO among its arguments to
/// read it (and so would wait there for a writer forever) fails the test:
/// while it runs, the FIFO is probed with a non-blocking open for writing,
/// which succeeds exactly when a reader has it open.
fn run(exe: &str, args: &[&std::ffi::OsStr]) -> Output {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    let fifos: Vec<&Path> = args
        .iter()
        .map(Path::new)
        .filter(|p| std::fs::metadata(p).is_ok_and(|m| m.file_type().is_fifo()))
        .collect();
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        for fifo in &fifos {
            let writer = std::fs::OpenOptions::new()
                .write(true)
                .custom_flags(libc::O_NONBLOCK)
                .open(fifo);
            if writer.is_ok() {
                drop(writer);
                let _ = child.kill();
                let out = child.wait_with_output().unwrap();
                panic!(
                    "{exe} {args:?} opened the FIFO {} to read it: {}",
                    fifo.display(),
                    String::from_utf8_lossy(&out.stderr)
                );
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn daq_log(args: &[&std::ffi::OsStr]) -> Output {
    run(env!("CARGO_BIN_EXE_daq-log"), args)
}

fn os(s: &str) -> &std::ffi::OsStr {
    std::ffi::OsStr::new(s)
}

/// Messages of a record read by the mcap crate with CRC checks, or the
/// first error.
fn verified_messages(path: &Path) -> Result<usize, String> {
    let bytes = std::fs::read(path).unwrap();
    let stream = mcap::MessageStream::new_with_options(
        &bytes,
        enumset::EnumSet::only(mcap::read::Options::ValidateChunkCrcs),
    )
    .map_err(|e| e.to_string())?;
    let mut n = 0;
    for m in stream {
        m.map_err(|e| e.to_string())?;
        n += 1;
    }
    Ok(n)
}

/// The records of the chunk at `bytes[start..start + len]`, decompressed
/// without a CRC check (and with no record longer than the file).
fn unchecked_records(bytes: &[u8], start: usize, len: usize) -> Result<Vec<Vec<u8>>, String> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(bytes.len()),
    );
    let mut input = &bytes[start..start + len];
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(n) => {
                let n = n.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            LinearReadEvent::Record { data, .. } => records.push(data.to_vec()),
        }
    }
    Ok(records)
}

/// A copy of `bytes` with one bit flipped in chunk 2's compressed data,
/// where the decompressor does not notice: the chunk decodes, to other
/// values, and only its CRC tells (the damage the issue saw exported).
fn flip_a_bit_silently(bytes: &[u8], chunk: (usize, usize, usize)) -> (Vec<u8>, usize) {
    let (start, len, _) = chunk;
    let data = chunk_data(bytes, start);
    let plain = unchecked_records(bytes, start, len).unwrap();
    for at in (data + (start + len - data) / 2..start + len).step_by(97) {
        let mut damaged = bytes.to_vec();
        damaged[at] ^= 0x10;
        if let Ok(read) = unchecked_records(&damaged, start, len)
            && read.len() == plain.len()
            && read != plain
        {
            return (damaged, at);
        }
    }
    panic!("no bit of chunk 2 flips silently");
}

#[test]
fn a_flipped_bit_in_a_chunk_is_refused_by_every_reader_and_named_by_info() {
    let path = record("flip.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let chunks = chunks(&bytes);
    assert!(chunks.len() >= 4, "several chunks: {}", chunks.len());
    let (damaged, at) = flip_a_bit_silently(&bytes, chunks[1]);
    let flipped = temp("flipped.mcap");
    let _ = std::fs::remove_file(&flipped);
    std::fs::write(&flipped, &damaged).unwrap();
    eprintln!(
        "flipped bit 4 of byte {at} in chunk 2 of {} (offset {}, {} bytes, {} messages)",
        chunks.len(),
        chunks[1].0,
        chunks[1].1,
        chunks[1].2
    );
    let named = format!("chunk 2 at offset {}", chunks[1].0);
    let tools = [
        ("daq-export", env!("CARGO_BIN_EXE_daq-export")),
        ("daq-plot", env!("CARGO_BIN_EXE_daq-plot")),
        ("daq-replay", env!("CARGO_BIN_EXE_daq-replay")),
    ];
    let csv = temp("flipped.csv");
    let png = temp("flipped.png");
    let prefix = format!("damaged-{}/", std::process::id());
    for (name, exe) in tools {
        let args: Vec<&std::ffi::OsStr> = match name {
            "daq-export" => vec![flipped.as_os_str(), os("-o"), csv.as_os_str()],
            "daq-plot" => vec![flipped.as_os_str(), os("-o"), png.as_os_str()],
            _ => vec![flipped.as_os_str(), os("--ipc-prefix"), os(&prefix)],
        };
        let out = run(exe, &args);
        let err = String::from_utf8_lossy(&out.stderr);
        eprintln!("{err}");
        assert_eq!(out.status.code(), Some(1), "{name} refuses: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
        assert!(
            err.starts_with(&format!("{name}: {}: damaged: ", flipped.display())),
            "{name}: {err}"
        );
        assert!(err.contains(&named), "{name} names the chunk: {err}");
        assert!(err.contains("CRC"), "{name} says why: {err}");
        assert!(err.contains("daq-log recover"), "{name}: {err}");
    }
    assert!(!csv.exists(), "no CSV of a damaged record");
    assert!(!png.exists(), "no figure of a damaged record");

    let out = daq_log(&[os("info"), flipped.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{text}{err}");
    assert_ne!(out.status.code(), Some(0), "info says damaged: {text}{err}");
    assert!(
        text.lines()
            .any(|l| l.contains("DAMAGED") && l.contains(&named) && l.contains("CRC")),
        "{text}"
    );
    assert!(err.contains("damaged"), "{err}");
    // The whole file is whole to info.
    let out = daq_log(&[os("info"), path.as_os_str()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for p in [path, flipped] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn recover_skips_a_zeroed_chunk_and_keeps_every_other() {
    let path = record("zeroed.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let chunks = chunks(&bytes);
    assert!(chunks.len() >= 4, "several chunks: {}", chunks.len());
    let total: usize = chunks.iter().map(|c| c.2).sum();
    // 256 zeroed bytes in the middle of a middle chunk.
    let mut damaged = bytes.clone();
    let middle = chunks.len() / 2;
    let (start, len, lost) = chunks[middle];
    let mid = start + len / 2;
    damaged[mid..mid + 256].fill(0);
    let input = temp("zeroed-in.mcap");
    let output = temp("zeroed-out.mcap");
    for p in [&input, &output] {
        let _ = std::fs::remove_file(p);
    }
    std::fs::write(&input, &damaged).unwrap();
    let out = daq_log(&[os("recover"), input.as_os_str(), output.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{text}{err}");
    assert!(out.status.success(), "{text}{err}");
    let kept = verified_messages(&output).expect("the output verifies");
    eprintln!(
        "{} chunks, {total} messages; chunk {} held {lost}; recover kept {kept}, skipped {}",
        chunks.len(),
        middle + 1,
        total - kept
    );
    assert_eq!(kept, total - lost, "every message of every intact chunk");
    assert!(
        text.contains(&format!(
            "chunk {} at offset {start} ({len} bytes",
            middle + 1
        )),
        "{text}"
    );
    assert!(text.contains(&format!("{lost} messages")), "{text}");
    // What was kept is the very data of the intact chunks; the metadata,
    // which only the data section's CRC (failed) covers, is left out.
    let whole = daq_record::read_recording(&path, false).unwrap();
    let saved = daq_record::read_recording(&output, false).unwrap();
    assert!(saved.metadata.is_empty(), "{:?}", saved.metadata);
    assert!(
        text.contains("not copied: 1 metadata record(s)") && text.contains("unverifiable"),
        "{text}"
    );
    let seqs: Vec<u64> = saved.states.iter().map(|s| s.seq).collect();
    let expected: Vec<u64> = whole
        .states
        .iter()
        .map(|s| s.seq)
        .filter(|s| seqs.binary_search(s).is_ok())
        .collect();
    assert_eq!(seqs, expected);
    for (a, b) in saved.states.iter().zip(
        whole
            .states
            .iter()
            .filter(|s| seqs.binary_search(&s.seq).is_ok()),
    ) {
        assert_eq!(a, b);
    }
    for p in [path, input, output] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn recover_on_garbage_length_fields_keeps_the_rest_and_allocates_nothing_wild() {
    let path = record("garbage.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let chunks = chunks(&bytes);
    assert!(chunks.len() >= 5, "several chunks: {}", chunks.len());
    let total: usize = chunks.iter().map(|c| c.2).sum();
    let mut damaged = bytes.clone();
    let put = |d: &mut Vec<u8>, at: usize, v: u64| d[at..at + 8].copy_from_slice(&v.to_le_bytes());
    // Lengths read from JSON text, as a reader out of step would: about
    // 3.5e18 bytes. Chunk 2: its record length; chunk 3: its uncompressed
    // and its compressed size; chunk 4: the length of its compression name,
    // and the message index after it claims more than any disk.
    let json = u64::from_le_bytes(*b"\"seq\":10");
    let (c2, c3, c4) = (chunks[1].0, chunks[2].0, chunks[3].0);
    put(&mut damaged, c2 + 1, json);
    put(&mut damaged, c3 + 25, json);
    let name = u32::from_le_bytes(bytes[c3 + 37..c3 + 41].try_into().unwrap()) as usize;
    put(&mut damaged, c3 + 41 + name, json);
    damaged[c4 + 37..c4 + 41].copy_from_slice(&0xfff0_0000u32.to_le_bytes());
    put(&mut damaged, c4 + chunks[3].1 + 1, u64::MAX - 4);
    let input = temp("garbage-in.mcap");
    let output = temp("garbage-out.mcap");
    for p in [&input, &output] {
        let _ = std::fs::remove_file(p);
    }
    std::fs::write(&input, &damaged).unwrap();
    let out = daq_log(&[os("recover"), input.as_os_str(), output.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{text}{err}");
    assert!(out.status.success(), "no abort, no panic: {text}{err}");
    let kept = verified_messages(&output).expect("the output verifies");
    let lost: usize = chunks[1..4].iter().map(|c| c.2).sum();
    eprintln!(
        "{} chunks, {total} messages; chunks 2-4 held {lost}; recover kept {kept}",
        chunks.len()
    );
    assert_eq!(kept, total - lost, "every message of the other chunks");
    for c in [c2, c3, c4] {
        assert!(text.contains(&format!("offset {c}")), "{c}: {text}");
    }
    // The readers refuse it, by name, without a panic or an abort.
    let out = daq_log(&[os("info"), input.as_os_str()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("damaged"), "{err}");
    let out = run(
        env!("CARGO_BIN_EXE_daq-export"),
        &[input.as_os_str(), os("-o"), temp("garbage.csv").as_os_str()],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("damaged"), "{err}");
    for p in [path, input, output] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn info_and_export_refuse_a_fifo_a_device_and_a_folder_without_reading_them() {
    let fifo = temp("fifo.mcap");
    let _ = std::fs::remove_file(&fifo);
    let c = std::ffi::CString::new(fifo.as_os_str().as_encoded_bytes()).unwrap();
    // SAFETY: a valid, NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let folder = temp("folder.mcap");
    std::fs::create_dir_all(&folder).unwrap();
    let cases = [
        (Path::new("/dev/zero"), "a character device"),
        (fifo.as_path(), "a FIFO"),
        (folder.as_path(), "a directory"),
    ];
    for (file, kind) in cases {
        let outs = [
            ("daq-log", daq_log(&[os("info"), file.as_os_str()])),
            (
                "daq-export",
                run(env!("CARGO_BIN_EXE_daq-export"), &[file.as_os_str()]),
            ),
        ];
        for (name, out) in outs {
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(1),
                "{name} {}: {err}",
                file.display()
            );
            assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
            assert!(
                err.starts_with(&format!(
                    "{name}: {}: not a regular file ({kind})",
                    file.display()
                )),
                "{name}: {err}"
            );
        }
    }
    let _ = std::fs::remove_file(fifo);
    let _ = std::fs::remove_dir(folder);
}

/// A record (`NAME.mcap`) and a copy of it (`NAME-in.mcap`) whose metadata
/// value daemon_version "test" became "tesT": every chunk stays intact, no
/// chunk CRC covers the metadata, only the data section's CRC fails; and
/// the output path `NAME-out.mcap` (none yet).
fn metadata_flipped(name: &str) -> (PathBuf, PathBuf, PathBuf) {
    let path = record(&format!("{name}.mcap"));
    let mut bytes = std::fs::read(&path).unwrap();
    let at = bytes
        .windows(8)
        .position(|w| w == b"\x04\0\0\0test")
        .expect("the metadata value")
        + 7;
    bytes[at] = b'T';
    let input = temp(&format!("{name}-in.mcap"));
    let output = temp(&format!("{name}-out.mcap"));
    for p in [&input, &output] {
        let _ = std::fs::remove_file(p);
    }
    std::fs::write(&input, &bytes).unwrap();
    (path, input, output)
}

#[test]
fn recover_does_not_re_sign_metadata_the_data_section_crc_no_longer_vouches_for() {
    let (path, input, output) = metadata_flipped("meta");
    let out = daq_log(&[os("info"), input.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(text.contains("DAMAGED: data section"), "{text}");
    assert!(
        text.contains("NOT READ: 1 metadata record(s)") && !text.contains("tesT"),
        "info shows no metadata it cannot verify: {text}"
    );
    let out = daq_log(&[os("recover"), input.as_os_str(), output.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("not copied: 1 metadata record(s)") && text.contains("unverifiable"),
        "{text}"
    );
    let saved = daq_record::read_recording(&output, false).unwrap();
    assert_eq!(saved.states.len(), 60_000, "every chunk is intact");
    assert!(
        saved.metadata.is_empty(),
        "the damaged metadata was copied under a fresh CRC: {:?}",
        saved.metadata
    );
    for p in [path, input, output] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
#[ignore = "needs root (a small tmpfs to fill): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_recover_plot_and_export_onto_a_full_disk_say_enospc_and_leave_no_partial_output() {
    let path = record("full.mcap");
    let disk = common::SmallTmpfs::mount("damaged-full-disk", "64k");
    let dir = disk.path();
    let saved = dir.join("saved.mcap");
    let out = daq_log(&[os("recover"), path.as_os_str(), saved.as_os_str()]);
    let recovered = saved.exists();
    let png = dir.join("run.png");
    let plot = run(
        env!("CARGO_BIN_EXE_daq-plot"),
        &[path.as_os_str(), os("-o"), png.as_os_str()],
    );
    let plotted = png.exists();
    let csv = dir.join("run.csv");
    let export = run(
        env!("CARGO_BIN_EXE_daq-export"),
        &[path.as_os_str(), os("-o"), csv.as_os_str()],
    );
    let exported = csv.exists();
    drop(disk);
    let _ = std::fs::remove_file(&path);
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{}{err}", String::from_utf8_lossy(&out.stdout));
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with(&format!("daq-log: {}: cannot write: ", saved.display())),
        "{err}"
    );
    assert!(err.contains("No space left on device"), "{err}");
    assert!(!recovered, "recover left its partial output");
    let err = String::from_utf8_lossy(&plot.stderr);
    eprintln!("{err}");
    assert_eq!(plot.status.code(), Some(1), "{err}");
    // As the system says it, not a dump of the encoder's error.
    assert_eq!(
        err.trim_end(),
        format!(
            "daq-plot: {}: cannot write the figure: No space left on device (os error 28)",
            png.display()
        )
    );
    assert!(!plotted, "daq-plot left its partial output");
    let err = String::from_utf8_lossy(&export.stderr);
    eprintln!("{err}");
    assert_eq!(export.status.code(), Some(1), "{err}");
    assert!(
        err.starts_with(&format!("daq-export: {}: cannot write: ", csv.display()))
            && err.contains("No space left on device"),
        "{err}"
    );
    assert!(!exported, "daq-export left its partial output");
}

#[test]
fn a_record_that_shrinks_under_a_reader_is_named_not_a_bus_error() {
    let path = record("shrink.mcap");
    let copy = temp("shrinking.mcap");
    let csv = temp("shrinking.csv");
    let saved = temp("shrinking-saved.mcap");
    let name = copy.display().to_string();
    let tools = [
        ("daq-log", "info", env!("CARGO_BIN_EXE_daq-log")),
        ("daq-log", "recover", env!("CARGO_BIN_EXE_daq-log")),
        ("daq-export", "", env!("CARGO_BIN_EXE_daq-export")),
    ];
    for (tool, what, exe) in tools {
        // The file is cut while the reader has it mapped (it is stopped
        // meanwhile); a reader that had already read it all finishes, so
        // a few tries.
        let mut caught = 0;
        for _ in 0..10 {
            for p in [&copy, &saved] {
                let _ = std::fs::remove_file(p);
            }
            std::fs::copy(&path, &copy).unwrap();
            let mut cmd = Command::new(exe);
            match what {
                "info" => cmd.arg("info").arg(&copy),
                "recover" => cmd.arg("recover").arg(&copy).arg(&saved),
                _ => cmd.arg(&copy).arg("-o").arg(&csv),
            };
            let mut child = cmd
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            let pid = child.id() as i32;
            let maps = format!("/proc/{pid}/maps");
            let mapped = loop {
                if std::fs::read_to_string(&maps).is_ok_and(|m| m.contains(&name)) {
                    break true;
                }
                if child.try_wait().unwrap().is_some() {
                    break false;
                }
                std::thread::yield_now();
            };
            if mapped {
                // SAFETY: kill(2) on our own child, not yet waited for.
                unsafe { libc::kill(pid, libc::SIGSTOP) };
                std::fs::OpenOptions::new()
                    .write(true)
                    .open(&copy)
                    .unwrap()
                    .set_len(4096)
                    .unwrap();
                // SAFETY: as above.
                unsafe { libc::kill(pid, libc::SIGCONT) };
            }
            let out = child.wait_with_output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            if out.status.success() {
                continue;
            }
            eprintln!("{tool} {what}: {:?}: {err}", out.status);
            assert_eq!(out.status.code(), Some(1), "{tool} {what}: {err}");
            assert_eq!(
                err,
                format!(
                    "{tool}: {name}: it shrank while being read (another process truncated or rewrote it); read it again once nothing writes it\n"
                )
            );
            assert!(!saved.exists(), "recover left its partial output");
            caught += 1;
            break;
        }
        assert_eq!(
            caught, 1,
            "{tool} {what} never caught reading the file as it shrank"
        );
    }
    for p in [path, copy, csv, saved] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn recover_on_a_failed_data_section_crc_says_no_data_was_skipped() {
    let (path, input, output) = metadata_flipped("crc-only");
    let out = daq_log(&[os("recover"), input.as_os_str(), output.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{text}");
    assert!(
        !text.contains("skipped data section") && !text.contains("damaged part(s) skipped"),
        "no data was skipped, yet the report says so: {text}"
    );
    assert!(
        text.contains(
            "no data was skipped: every chunk verified and all 60060 messages in them were copied"
        ),
        "{text}"
    );
    assert!(text.contains("not copied: 1 metadata record(s)"), "{text}");
    assert!(text.contains("failed its check: data section"), "{text}");
    for p in [path, input, output] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn recover_of_a_file_cut_before_its_first_chunk_refuses_and_writes_nothing() {
    let path = record("no-chunk.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let first = chunks(&bytes)[0].0;
    let input = temp("no-chunk-in.mcap");
    let output = temp("no-chunk-out.mcap");
    for p in [&input, &output] {
        let _ = std::fs::remove_file(p);
    }
    std::fs::write(&input, &bytes[..first]).unwrap();
    let out = daq_log(&[os("recover"), input.as_os_str(), output.as_os_str()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{}{stderr}", String::from_utf8_lossy(&out.stdout));
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "{}: nothing to recover: no intact chunk",
            input.display()
        )) && stderr.contains("no file was written"),
        "{stderr}"
    );
    assert!(!output.exists(), "a 0-tick record was written");
    for p in [path, input] {
        let _ = std::fs::remove_file(p);
    }
}

/// A record that fails on a full disk reports what its files hold, read
/// back from the failed file (a chunk completed before a write after it
/// failed is held, though no sync succeeded after it), and counts the
/// ticks received beyond it as lost: never "lacks at least 0".
#[test]
#[ignore = "needs root (a small tmpfs to fill): .ci/run runs it as root, cargo test -- --ignored as_root"]
fn as_root_a_record_that_fails_on_a_full_disk_reports_what_its_files_hold() {
    use std::io::Write;
    let disk = common::SmallTmpfs::mount("damaged-fail-held", "200k");
    let dir = disk.path();
    let mut found_beyond_the_sync = false;
    for free_kb in (24..=120u64).step_by(4) {
        // Fill the disk, then free `free_kb`.
        let filler_path = dir.join("filler");
        let mut filler = std::fs::File::create(&filler_path).unwrap();
        let block = vec![0xA5u8; 4096];
        while filler.write_all(&block).is_ok() {}
        let len = filler.metadata().unwrap().len();
        filler.set_len(len.saturating_sub(free_kb << 10)).unwrap();
        drop(filler);
        let base = dir.join(format!("rec{free_kb}.mcap"));
        let split = Split {
            size: Some(16 << 10),
            ..Split::default()
        };
        let mut recorder = Recorder::create(&base, split).unwrap();
        let mut received = 0u64;
        let mut error = None;
        for seq in 1..=200_000u64 {
            let x = seq as f64 * 1e-3;
            let tick = TickState {
                seq,
                time_ns: seq * 1_000_000,
                q: x.sin(),
                qd: x.cos(),
                u: (3.0 * x).sin(),
                ..TickState::default()
            };
            received += 1;
            if let Err(e) = recorder.state(&tick) {
                error = Some(e);
                break;
            }
        }
        let error = error.expect("the disk filled");
        let held = recorder.held(&error);
        let synced = recorder.synced().clone();
        drop(recorder);
        let mut in_files = Vec::new();
        for f in &held.files {
            if let Ok(rec) = daq_record::read_recording(f, true) {
                in_files.extend(rec.states.iter().map(|s| s.seq));
            }
        }
        eprintln!(
            "free {free_kb}k: held {} (last {:?}), synced {}, files hold {}, received {received}: {}",
            held.states,
            held.last_seq,
            synced.states,
            in_files.len(),
            held.coverage_text()
        );
        assert_eq!(held.states, in_files.len() as u64);
        assert_eq!(held.last_seq, in_files.last().copied());
        assert_eq!(held.lost_in_failure, received - held.states);
        assert_eq!(held.lost(), held.lost_in_failure);
        let lost = match received - held.states {
            0 => String::new(),
            n => format!("{n} received after it were lost with the file, and "),
        };
        assert!(
            held.coverage_text().contains(&format!(
                "every tick after seq {} ({lost}the daemon was still running when it failed",
                in_files.last().copied().unwrap_or(0),
            )),
            "{}",
            held.coverage_text()
        );
        found_beyond_the_sync |= held.states > synced.states;
        for f in &held.files {
            let _ = std::fs::remove_file(f);
        }
        let _ = std::fs::remove_file(&filler_path);
        if found_beyond_the_sync {
            break;
        }
    }
    drop(disk);
    assert!(
        found_beyond_the_sync,
        "no free size left a chunk completed after the last sync"
    );
}

/// A file cut before its first chunk ends holds nothing `recover` can
/// save: `info` says so, as `recover` does, rather than sending one to it.
#[test]
fn info_on_a_file_cut_before_its_first_chunk_says_there_is_nothing_to_recover() {
    let path = record("cut-first.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let first = chunks(&bytes)[0].0;
    let cut = temp("cut-first-cut.mcap");
    std::fs::write(&cut, &bytes[..first + 100]).unwrap();
    let out = daq_log(&[os("info"), cut.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{text}{err}");
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        text.contains("TRUNCATED: ") && text.contains("(nothing to recover: no intact chunk)"),
        "{text}"
    );
    assert!(!text.contains("makes a whole copy"), "{text}");
    assert!(err.contains("nothing to recover: no intact chunk"), "{err}");
    assert!(!err.contains("makes a whole copy"), "{err}");
    // And recover agrees.
    let saved = temp("cut-first-saved.mcap");
    let out = daq_log(&[os("recover"), cut.as_os_str(), saved.as_os_str()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nothing to recover: no intact chunk"), "{err}");
    for p in [&path, &cut, &saved] {
        let _ = std::fs::remove_file(p);
    }
}
