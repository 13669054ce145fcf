//! daq-ident against the simulated rig with a truth that is neither Table
//! 1's nor any one multiple of it: the identified combinations within
//! their tolerance, their stated uncertainties consistent with the errors
//! over several excitation seeds, the written `[model]` loaded as daqd
//! loads its configuration, and the refusals (no excitation, too short).
//!
//! Each run is the daemon itself in lockstep (`daqd --pacing lockstep
//! --record`), so the record is the one an operator's run gives.

use std::path::PathBuf;

use calib::ident::compare::DAMPING_KEPT;
use calib::ident::lumped::{Lumped, NAMES};
use calib::ident::run::{excitation_config, record_run};
use calib::ident::{TorqueScale, data, fit, fragment, identify};
use drivers::mock::PlantParams;

/// The test's truth: every parameter of Eq. 12 moved, none by the same
/// factor (m2 -13 %, Izz +21 %, l +13 %, Ra -18 %, ka +17 %, kb -24 %,
/// fc +26 %, fv +30 %, m1 +10 %).
fn truth() -> PlantParams {
    let t = PlantParams::default();
    PlantParams {
        m1: t.m1 * 1.10,
        m2: t.m2 * 0.87,
        izz: t.izz * 1.21,
        l: t.l * 1.13,
        ra: t.ra * 0.82,
        ka: t.ka * 1.17,
        kb: t.kb * 0.76,
        fc: t.fc * 1.26,
        fv: t.fv * 1.30,
        ..t
    }
}

fn temp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("daq-ident-{}-{name}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&p);
    p
}

fn prefix(name: &str) -> String {
    format!("ident-{}-{name}/", std::process::id())
}

/// Each run's excitation, s (the default 20 s takes twice as long and
/// gives uncertainties 1.3 times smaller).
const EXCITATION_S: f64 = 12.0;

/// The tolerance on each identified combination, relative: the fit's
/// residual is the encoder's quantisation (0.45 mrad RMS, a count over
/// root 12), which over 12 s of the default excitation leaves a standard
/// uncertainty of 0.06-0.3 % on each (stated by the fit, checked against
/// the errors below); holding the back EMF's damping, which the
/// excitation does not determine, at a value 30 % off moves the Coulomb
/// friction's by about 0.5 %. 2 % is four times that, and within the 5 %
/// the lumped parameters are expected to.
const TOLERANCE: f64 = 0.02;

/// Identifies an excitation record of `truth` with seed `seed`, the
/// configured model Table 1's but for its `kb` (what the damping is kept
/// at); returns each combination's error and its two stated
/// uncertainties, relative.
fn identified(truth: PlantParams, seed: u64, kb: f64) -> Vec<(f64, f64, f64)> {
    let name = format!("seed{seed}-{kb}");
    let path = temp(&name);
    let mut config = excitation_config(truth, seed, &prefix(&name));
    config.model.kb = kb;
    config.excitation.duration_s = EXCITATION_S;
    record_run(config, &path).unwrap();
    let id = identify(&path, DAMPING_KEPT, TorqueScale::Cells).unwrap();
    let _ = std::fs::remove_file(&path);
    let (got, expected) = (
        id.fit.lumped.to_array(),
        Lumped::of_plant(&truth).to_array(),
    );
    // The torque scale from the cells: as good as their calibration (the
    // configuration's nominal gains, the mock's true ones 0.6-1.2 % off).
    let scale = id.identified.scale.expect("the cells' scale").gain;
    let scale_error = scale / (truth.ka / truth.ra) - 1.0;
    println!(
        "seed {seed}: ka/Ra from the cells {:+.3} %",
        100.0 * scale_error
    );
    assert!(
        scale_error.abs() < TOLERANCE,
        "ka/Ra off by {:.2} %",
        100.0 * scale_error
    );
    // The fragment is a configuration daqd loads, and its model gives back
    // the identified combinations (the damping as kept).
    let text = fragment::fragment("test", &id.fit, &id.identified);
    let loaded = daq::Config::from_toml_str(&text).unwrap().model;
    assert_eq!(loaded, id.identified.model);
    let again = Lumped::of_model(&loaded, id.identified.derived[3].value, 0.0).to_array();
    for i in 0..4 {
        assert!(
            (again[i] - got[i]).abs() < 1e-9 * got[i].abs(),
            "{}: {} against {}",
            NAMES[i].0,
            again[i],
            got[i]
        );
    }
    (0..3)
        .map(|i| {
            let e = (got[i] - expected[i]) / expected[i];
            let (s, t) = (id.fit.sigma[i] / expected[i], id.fit.sigma_with_kept[i] / expected[i]);
            println!(
                "seed {seed}, kb kept at {kb}: {:<14} {:+.3} % (stated sigma {:.3} % from the data, {:.3} % with the kept damping's 30 %)",
                NAMES[i].0,
                100.0 * e,
                100.0 * s,
                100.0 * t
            );
            assert!(
                e.abs() < TOLERANCE,
                "seed {seed}: {} off by {:.2} %",
                NAMES[i].0,
                100.0 * e
            );
            (e, s, t)
        })
        .collect()
}

#[test]
fn an_off_nominal_rig_is_identified_within_tolerance_and_its_uncertainties_hold_over_seeds() {
    let truth = truth();
    // The damping kept at its true value: the data's own uncertainty is
    // what the errors must show.
    let exact = Lumped::of_plant(&truth).damping;
    let mut z = Vec::new();
    for seed in 1..=4 {
        z.extend(identified(truth, seed, exact).iter().map(|(e, s, _)| e / s));
    }
    let rms = (z.iter().map(|z| z * z).sum::<f64>() / z.len() as f64).sqrt();
    let worst = z.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    println!(
        "errors/sigma over {} draws: RMS {rms:.2}, worst {worst:.2}",
        z.len()
    );
    // Stated uncertainties that describe the errors: their root mean
    // square near 1 (0.5 to 2 over 12 draws), none beyond 3.5 sigma.
    assert!((0.5..2.0).contains(&rms), "RMS of errors/sigma {rms}");
    assert!(worst < 3.5, "worst {worst} sigma");
    // Kept at Table 1's kb (30 % above the truth's kb + fv Ra/ka): the errors grow, and
    // the uncertainty with the kept damping's 30 % covers them.
    for (e, _, t) in identified(truth, 5, daq_core::model::NominalModel::default().kb) {
        assert!(
            e.abs() < 2.0 * t,
            "{:.3} % against {:.3} %",
            100.0 * e,
            100.0 * t
        );
    }
}

#[test]
fn a_record_without_excitation_or_too_short_a_one_is_refused_by_name() {
    let truth = truth();
    let path = temp("none");
    let mut config = excitation_config(truth, 1, &prefix("none"));
    config.excitation.at_start = false;
    config.excitation.duration_s = 2.0;
    record_run(config, &path).unwrap();
    let e = identify(&path, DAMPING_KEPT, TorqueScale::Cells)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!(
            "{}: no excited tick (TickState flag 256",
            path.display()
        )),
        "{e}"
    );
    let _ = std::fs::remove_file(&path);
    let short = temp("short");
    let mut config = excitation_config(truth, 1, &prefix("short"));
    config.excitation.duration_s = 3.0;
    record_run(config, &short).unwrap();
    let e = identify(&short, DAMPING_KEPT, TorqueScale::Cells)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with(&format!(
            "{}: too short: 3000 usable excited ticks (3.00 s)",
            short.display()
        )),
        "{e}"
    );
    let _ = std::fs::remove_file(&short);
}

/// A timer-paced record on a machine that is not real-time has a few
/// skipped deadlines: each ends a stretch (the voltage before it was held
/// longer than a period), the segments holding one are left out and
/// counted, and the rest is identified as a whole record would be.
#[test]
fn a_record_with_a_few_skipped_deadlines_is_identified_with_the_left_out_segments_counted() {
    let truth = truth();
    let path = temp("skips");
    let mut config = excitation_config(truth, 4, &prefix("skips"));
    config.excitation.duration_s = 8.0;
    record_run(config, &path).unwrap();
    let mut recording = daq_record::read_recording(&path, false).unwrap();
    let _ = std::fs::remove_file(&path);
    // Five deadlines skipped inside the excitation: the loop's tick after
    // each is missing from the record, and its seq with it (the state
    // goes out once per executed tick), as in a timer-paced record.
    let first = recording
        .states
        .iter()
        .position(|t| t.flags & daq_ipc::flags::EXCITED != 0)
        .unwrap();
    for k in [1130, 2377, 3901, 5260, 6718].into_iter().rev() {
        recording.states.remove(first + k);
    }
    for (i, t) in recording.states.iter_mut().enumerate() {
        t.seq = i as u64 + 1;
    }
    let data = data::excited_stretches(&recording, fit::SEGMENT_S).unwrap();
    assert_eq!(data.breaks.len(), 5);
    assert!(
        data.breaks
            .iter()
            .all(|b| matches!(b, data::Break::Skipped { from, to, .. } if to - from == 2))
    );
    let left_out = data.left_out().unwrap();
    println!("{left_out}; {} usable excited ticks", data.ticks());
    assert!(
        left_out.starts_with(
            "5 segments left out: a skipped deadline or a gap inside (5 skipped deadlines, 0 gaps"
        ),
        "{left_out}"
    );
    assert_eq!(data.stretches.len(), 6);
    let configured = Lumped::of_model(&data.config.model, PlantParams::default().fc, 0.0);
    let fitted = fit::fit(&data, configured, DAMPING_KEPT).unwrap();
    let (got, expected) = (
        fitted.lumped.to_array(),
        Lumped::of_plant(&truth).to_array(),
    );
    for i in 0..3 {
        let e = (got[i] - expected[i]) / expected[i];
        println!(
            "with 5 skipped deadlines: {:<14} {:+.3} %",
            NAMES[i].0,
            100.0 * e
        );
        assert!(
            e.abs() < TOLERANCE,
            "{} off by {:.2} %",
            NAMES[i].0,
            100.0 * e
        );
    }
}

/// `[excitation] amplitude_v = 6, bit_ticks = 200` trips the angle limit
/// about a second in: the refusal names the fault and a smaller amplitude
/// or shorter bits, not a longer duration.
#[test]
fn an_excitation_ended_by_a_fault_is_refused_naming_the_fault_and_what_to_change() {
    let truth = truth();
    let path = temp("fault");
    let mut config = excitation_config(truth, 1, &prefix("fault"));
    config.excitation.amplitude_v = 6.0;
    config.excitation.bit_ticks = 200;
    config.excitation.duration_s = 20.0;
    let run = record_run(config, &path).unwrap_err();
    assert!(run.contains("angle limit"), "{run}");
    let e = identify(&path, DAMPING_KEPT, TorqueScale::Cells)
        .unwrap_err()
        .to_string();
    let _ = std::fs::remove_file(&path);
    println!("{e}");
    assert!(
        e.contains("of its 20 s (last excited tick seq")
            && e.contains("by a fault: angle limit latched; a smaller [excitation] amplitude_v (now 6 V) or shorter bits (bit_ticks, now 200)"),
        "{e}"
    );
    assert!(!e.contains("duration_s"), "{e}");
}
