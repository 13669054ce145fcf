//! The paper's three experiments reproduce on the simulated rig.

use daq::Config;
use daq::experiment::{Summary, find};

fn run(name: &str) -> Summary {
    find(name).unwrap().run(&Config::default(), |_| {}).unwrap()
}

#[test]
fn e1_constant_load_without_compensation_leans_three_and_a_half_degrees() {
    let s = run("e1");
    assert!(
        (s.q_ss_deg - 3.5).abs() <= 0.5,
        "steady lean {} deg",
        s.q_ss_deg
    );
    assert!(
        s.zmp_inside_support,
        "p_xc max {} m, p_xm max {} m",
        s.pxc_max_m, s.pxm_max_m
    );
    assert!(s.pxc_max_m < s.support_half_m && s.pxm_max_m < s.support_half_m);
    // Measured-ZMP noise of about half a millimetre, as the paper reports.
    assert!(
        s.pxm_noise_m > 0.3e-3 && s.pxm_noise_m < 0.7e-3,
        "noise {} m",
        s.pxm_noise_m
    );
}

#[test]
fn e2_compensation_returns_upright_with_a_lower_peak() {
    let e1 = run("e1");
    let e2 = run("e2");
    assert!(e2.q_ss_deg.abs() < 0.2, "steady lean {} deg", e2.q_ss_deg);
    assert!(
        e2.q_max_deg < e1.q_max_deg,
        "peak {} vs E1's {}",
        e2.q_max_deg,
        e1.q_max_deg
    );
    assert!(e2.zmp_inside_support);
    // The two ZMPs differ more than in E1 (the paper's remark): at rest
    // upright the computed one is zero, the measured one carries the load.
    let gap = |s: &Summary| (s.pxc_ss_m - s.pxm_ss_m).abs();
    assert!(e2.pxc_ss_m.abs() < 1e-4, "p_xc ss {}", e2.pxc_ss_m);
    assert!(gap(&e2) > 1e-3, "gap {}", gap(&e2));
}

#[test]
fn e3_operational_controller_absorbs_the_strike() {
    let s = run("e3");
    assert!((s.q_max_deg - 9.5).abs() <= 1.5, "peak {} deg", s.q_max_deg);
    assert!(s.q_ss_deg.abs() < 0.2, "steady lean {} deg", s.q_ss_deg);
    assert!(
        s.zmp_inside_support,
        "p_xc max {} m, p_xm max {} m",
        s.pxc_max_m, s.pxm_max_m
    );
}

#[test]
fn every_check_the_report_shows_passes() {
    for e in daq::experiment::experiments() {
        let s = e.run(&Config::default(), |_| {}).unwrap();
        for c in e.checks(&s) {
            assert!(c.pass, "{}: {}", e.name, c.what);
        }
    }
}
