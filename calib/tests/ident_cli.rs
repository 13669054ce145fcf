//! `daq-ident` on the command line: its help opens with its own job, and
//! bad input (no such file, not a record, a record without excitation, an
//! output that exists, an unknown combination to keep, an undetermined
//! combination) is refused with one line naming it and a non-zero exit; a
//! record without valid cells gives no torque scale; a record with skipped
//! deadlines is identified, the segments left out said.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use calib::ident::compare::off_nominal_plant;
use calib::ident::lumped::Lumped;
use calib::ident::run::{excitation_config, record_run};
use calib::ident::{data, fit, scale};

fn ident(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_daq-ident"))
        .args(args)
        .output()
        .unwrap()
}

fn temp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("daq-ident-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_file(&p);
    p
}

/// `daq-ident RECORD -o OUT --keep damping [--config CONFIG]`.
fn ident_kept(record: &Path, out: &Path, config: Option<&PathBuf>) -> Output {
    let mut args = vec![
        record.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--keep".as_ref(),
        "damping".as_ref(),
    ];
    if let Some(c) = config {
        args.extend(["--config".as_ref(), c.as_os_str()]);
    }
    ident(&args)
}

/// An 8 s excitation run of the off-nominal mock (its `seed`), recorded
/// in lockstep to the temporary `name` on a prefix of the `test`'s own.
fn excitation_record(name: &str, seed: u64, test: &str) -> PathBuf {
    let path = temp(name);
    let mut config = excitation_config(
        off_nominal_plant(),
        seed,
        &format!("ident-cli-{test}-{}/", std::process::id()),
    );
    config.excitation.duration_s = 8.0;
    record_run(config, &path).unwrap();
    path
}

fn one_line_refusal(out: &Output, code: i32) -> String {
    assert_eq!(out.status.code(), Some(code));
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    err
}

#[test]
fn its_help_opens_with_its_own_job() {
    let out = ident(&["--help".as_ref()]);
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    assert!(
        help.starts_with("Identifies the rig's own model (Eq. 12: motor, friction and body)"),
        "{help}"
    );
}

#[test]
fn bad_input_is_refused_by_name() {
    let missing = temp("missing.mcap");
    let err = one_line_refusal(&ident(&[missing.as_os_str()]), 1);
    assert!(
        err.starts_with(&format!("daq-ident: {}: cannot read", missing.display())),
        "{err}"
    );
    let text = temp("text.mcap");
    std::fs::write(&text, "not a record\n").unwrap();
    let err = one_line_refusal(&ident(&[text.as_os_str()]), 1);
    assert!(
        err.contains(&format!("{}: not an MCAP file", text.display())),
        "{err}"
    );
    let _ = std::fs::remove_file(&text);
    // A record of the rig balancing without the excitation.
    let record = temp("still.mcap");
    let mut config = excitation_config(
        off_nominal_plant(),
        1,
        &format!("ident-cli-{}/", std::process::id()),
    );
    config.excitation.at_start = false;
    config.excitation.duration_s = 2.0;
    record_run(config, &record).unwrap();
    let model = temp("model.toml");
    let out = ident(&[record.as_os_str(), "-o".as_ref(), model.as_os_str()]);
    let err = one_line_refusal(&out, 1);
    assert!(
        err.starts_with(&format!(
            "daq-ident: {}: no excited tick (TickState flag 256, EXCITED)",
            record.display()
        )),
        "{err}"
    );
    assert!(!model.exists(), "nothing written after a refusal");
    std::fs::write(&model, "# mine\n").unwrap();
    let err = one_line_refusal(
        &ident(&[record.as_os_str(), "-o".as_ref(), model.as_os_str()]),
        1,
    );
    assert_eq!(
        err.trim_end(),
        format!(
            "daq-ident: {}: exists: the model is never written over a file (name another)",
            model.display()
        )
    );
    assert_eq!(std::fs::read_to_string(&model).unwrap(), "# mine\n");
    let out = ident(&[record.as_os_str(), "--keep".as_ref(), "mass".as_ref()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("invalid value 'mass' for '--keep"));
    for p in [record, model] {
        let _ = std::fs::remove_file(p);
    }
}

#[test]
fn an_excitation_record_gives_a_model_daqd_loads_and_the_undetermined_damping_is_refused() {
    let record = excitation_record("excited.mcap", 2, "ok");
    let model = temp("excited-model.toml");
    // The back EMF's damping moves the body less than a count per segment:
    // not determined, refused with the way out.
    let err = one_line_refusal(
        &ident(&[record.as_os_str(), "-o".as_ref(), model.as_os_str()]),
        1,
    );
    assert!(
        err.starts_with(&format!(
            "daq-ident: {}: the excitation does not determine kb + fv Ra/ka",
            record.display()
        )) && err.trim_end().ends_with("--keep damping"),
        "{err}"
    );
    assert!(!model.exists());
    let out = ident_kept(&record, &model, None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("kept as configured (--keep)"), "{stdout}");
    let text = std::fs::read_to_string(&model).unwrap();
    let loaded = daq::Config::from_toml_str(&text).unwrap().model;
    assert_ne!(loaded, daq_core::model::NominalModel::default());
    // The same record with the rig off the plate (no valid measured ZMP):
    // the cells give no torque scale, and say so.
    let mut recording = daq_record::read_recording(&record, false).unwrap();
    for t in &mut recording.states {
        t.flags &= !daq_ipc::flags::ZMP_MEASURED_VALID;
    }
    let data = data::excited_stretches(&recording, fit::SEGMENT_S).unwrap();
    let configured = Lumped::of_model(&data.config.model, 0.0024, 0.0);
    let fitted = fit::fit(&data, configured, [false, false, false, true]).unwrap();
    let e = scale::torque_scale(&data, &fitted, &data.config.model)
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "the measured ZMP is valid on only 0 of the 8000 excited ticks (the rig off the plate, or the cells unwired): the torque scale cannot come from the cells; --scale configured keeps model.m2 and model.l"
    );
    for p in [record, model] {
        let _ = std::fs::remove_file(p);
    }
}

/// A record with skipped deadlines (a timer-paced one's, made from a
/// lockstep record by taking out the loop's tick after each) is identified
/// on the command line, and the segments left out are said.
#[test]
fn a_record_with_skipped_deadlines_is_identified_saying_the_segments_left_out() {
    let whole = excitation_record("whole.mcap", 3, "skips");
    let recording = daq_record::read_recording(&whole, false).unwrap();
    let _ = std::fs::remove_file(&whole);
    let first = recording
        .states
        .iter()
        .position(|t| t.flags & daq_ipc::flags::EXCITED != 0)
        .unwrap();
    let skipped = [first + 1530, first + 4110, first + 6620];
    let record = temp("skips.mcap");
    let mut out = daq_record::Recorder::create(&record, daq_record::Split::default()).unwrap();
    out.set_metadata(recording.metadata.clone()).unwrap();
    let mut seq = 0;
    for (i, t) in recording.states.iter().enumerate() {
        if skipped.contains(&i) {
            continue;
        }
        seq += 1;
        out.state(&daq_ipc::TickState { seq, ..*t }).unwrap();
    }
    out.finish().unwrap();
    let model = temp("skips-model.toml");
    let run = ident_kept(&record, &model, None);
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    println!("{stdout}");
    assert!(
        stdout.contains(
            "3 segments left out: a skipped deadline or a gap inside (3 skipped deadlines, 0 gaps; the first after seq"
        ),
        "{stdout}"
    );
    assert!(daq::Config::from_toml_str(&std::fs::read_to_string(&model).unwrap()).is_ok());
    for p in [record, model] {
        let _ = std::fs::remove_file(p);
    }
}

/// A record without its `daqd` metadata (what `daq-log recover` saves from
/// a record whose data section is damaged) is refused with the way out,
/// and identified with `--config` naming the configuration it was taken
/// with: the same model as from the whole record. A record that carries
/// its own configuration refuses `--config`.
#[test]
fn a_record_without_its_configuration_is_identified_with_the_configuration_named() {
    let whole = excitation_record("with-config.mcap", 4, "config");
    let recording = daq_record::read_recording(&whole, false).unwrap();
    let bare = temp("without-config.mcap");
    let mut out = daq_record::Recorder::create(&bare, daq_record::Split::default()).unwrap();
    for t in &recording.states {
        out.state(t).unwrap();
    }
    out.finish().unwrap();
    let succeeds = |out: Output| {
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    let model = temp("without-config-model.toml");
    let err = one_line_refusal(&ident_kept(&bare, &model, None), 1);
    assert!(
        err.contains("no `daqd` metadata record")
            && err.trim_end().ends_with("(daq-ident --config FILE)"),
        "{err}"
    );
    let toml = temp("taken-with.toml");
    std::fs::write(&toml, &recording.metadata["config"]).unwrap();
    succeeds(ident_kept(&bare, &model, Some(&toml)));
    let from_whole = temp("with-config-model.toml");
    succeeds(ident_kept(&whole, &from_whole, None));
    // The same fragment but for its first line, which names the record.
    let body = |p: &PathBuf| {
        let text = std::fs::read_to_string(p).unwrap();
        text.split_once('\n').unwrap().1.to_owned()
    };
    assert_eq!(
        body(&model),
        body(&from_whole),
        "the same model from the bare copy and the whole record"
    );
    // The whole record's own configuration is never replaced.
    let other = temp("other-model.toml");
    let err = one_line_refusal(&ident_kept(&whole, &other, Some(&toml)), 1);
    assert_eq!(
        err.trim_end(),
        format!(
            "daq-ident: {}: carries the configuration it was taken with: --config is only for a record without one (a recovered copy)",
            whole.display()
        )
    );
    // A configuration of another run (its loop at 500 Hz, the record's
    // ticks 1 ms apart) is refused: it identified a wrong model (izz 7x).
    let at_500 = recording.metadata["config"].replace("rate_hz = 1000.0", "rate_hz = 500.0");
    assert_ne!(at_500, recording.metadata["config"]);
    std::fs::write(&toml, at_500).unwrap();
    let err = one_line_refusal(&ident_kept(&bare, &other, Some(&toml)), 1);
    assert!(
        err.contains(
            "the record's ticks come 1.000 ms apart, but its configuration's loop runs at 500 Hz: the configuration is not the one the record was taken with"
        ),
        "{err}"
    );
    // A bad configuration file is refused by its name and key.
    std::fs::write(&toml, "[model]\nra = -1\n").unwrap();
    let err = one_line_refusal(&ident_kept(&bare, &other, Some(&toml)), 1);
    assert!(
        err.starts_with(&format!("daq-ident: {}", toml.display())) && err.contains("model.ra"),
        "{err}"
    );
    assert!(!other.exists());
    for p in [whole, bare, model, from_whole, toml] {
        let _ = std::fs::remove_file(p);
    }
}

/// A record of the mock under its E2 load (the embedded default's) is
/// refused with the likely cause named: the fit takes the load for the
/// rig's own dynamics, and the way out is a run without it.
#[test]
fn a_record_of_the_mock_under_a_load_is_refused_naming_the_load() {
    let record = temp("loaded.mcap");
    let mut config = excitation_config(
        drivers::mock::PlantParams::default(),
        1,
        &format!("ident-cli-loaded-{}/", std::process::id()),
    );
    config.mock.disturbance = drivers::mock::DisturbanceConfig::E2;
    config.excitation.duration_s = 8.0;
    record_run(config, &record).unwrap();
    let model = temp("loaded-model.toml");
    let out = ident_kept(&record, &model, None);
    let err = one_line_refusal(&out, 1);
    assert!(
        err.starts_with(&format!(
            "daq-ident: {}: the likely cause: the record's mock ran the `e2` disturbance ([mock.disturbance]), which the fit takes for the rig's own dynamics: record the excitation without one (daqd --scenario none; docs/identification.md); the fit: the excitation does not determine",
            record.display()
        )),
        "{err}"
    );
    assert!(!model.exists());
    let _ = std::fs::remove_file(record);
}
