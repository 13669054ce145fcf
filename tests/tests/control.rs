//! The control stack against the simulated plant: compensation removes a
//! constant lean, the operational law moves the centre of mass as a
//! second-order system, the voltage stays within its limit and the observer
//! sees what was really applied.

use daq::Config;
use daq_core::control::ControllerMode;
use daq_core::observer::DisturbanceObserver;
use daq_core::voltage::VoltageLaw;
use daq_core::{ControlStack, Reading};
use drivers::mock::{DisturbanceConfig, Drive, Plant, PlantParams, PlantState};
use tests::{mean_after, run_lockstep};

fn with_load(mode: ControllerMode, compensation: bool, torque_nm: f64) -> Config {
    let mut config = Config::default();
    config.control.mode = mode;
    config.control.compensation = compensation;
    config.mock.disturbance = DisturbanceConfig::Step {
        start_s: 0.5,
        torque_nm,
        end_s: f64::INFINITY,
    };
    config
}

#[test]
fn constant_load_leaves_no_steady_lean_with_the_observer_on() {
    for mode in [ControllerMode::Joint, ControllerMode::Operational] {
        for torque in [-0.006, 0.003, 0.008] {
            let ticks = run_lockstep(&with_load(mode, true, torque), 15.0);
            let lean = mean_after(&ticks, 14.0, |t| t.out.q).to_degrees();
            assert!(lean.abs() < 0.2, "{mode:?}, {torque} N m: lean {lean} deg");
            // And the estimate has converged on the true tau_p - fm.
            let err = mean_after(&ticks, 14.0, |t| t.out.tau_hat - t.truth.tau_fp);
            assert!(
                err.abs() < 0.05 * torque.abs(),
                "{mode:?}, {torque}: estimate off by {err}"
            );
        }
    }
}

#[test]
fn constant_load_leans_in_proportion_without_the_observer() {
    // Without compensation the joint PD settles where kp1 q balances the
    // load less what static friction takes: within fc / kp1 of tau / kp1.
    let config = with_load(ControllerMode::Joint, false, 0.008);
    let ticks = run_lockstep(&config, 15.0);
    let lean = mean_after(&ticks, 14.0, |t| t.out.q);
    let (kp, fc) = (config.control.joint.kp, config.mock.plant.fc);
    assert!(
        (lean - 0.008 / kp).abs() <= fc / kp + 2e-3,
        "lean {lean} rad"
    );
}

/// Eq. 23 on the true plant with exact state feedback: the centre of mass
/// `x_c = -l sin q` must follow `xc'' + kv2 xc' + kp2 xc = 0`.
#[test]
fn operational_controller_moves_the_centre_of_mass_as_its_second_order_law() {
    let mut config = Config::default();
    config.control.mode = ControllerMode::Operational;
    let params = PlantParams {
        fc: 0.0,
        fv: 0.0,
        ..PlantParams::default()
    };
    let q0 = 0.15;
    let mut plant = Plant::new(params, PlantState { q: q0, qd: 0.0 });
    let controller = daq_core::control::OperationalController::new(
        config.control.operational,
        config.model.inertia(),
    );
    let law = VoltageLaw::new(config.model, 24.0);
    let (kp, kv, l) = (30.0_f64, 1.0_f64, params.l);
    // Analytic solution of the underdamped law from xc(0) = -l sin q0, xc'(0) = 0.
    let x0 = -l * q0.sin();
    let zeta_w = kv / 2.0;
    let wd = (kp - zeta_w * zeta_w).sqrt();
    let xc = |t: f64| x0 * (-zeta_w * t).exp() * ((wd * t).cos() + zeta_w / wd * (wd * t).sin());
    let dt = 1e-4;
    let mut worst: f64 = 0.0;
    for k in 0..30_000 {
        let t = k as f64 * dt;
        let s = plant.state();
        worst = worst.max((-l * s.q.sin() - xc(t)).abs());
        let u = controller.command(s.q, s.qd).unwrap();
        let v = law.command(u, s.q, s.qd).volts;
        plant.advance(dt, Drive::Volts(v), |_| 0.0);
    }
    // Three seconds, five oscillations: the CoM stays within 1 % of the
    // initial offset from the law.
    assert!(
        worst < 0.01 * x0.abs(),
        "worst deviation {worst} m of {x0} m"
    );
}

#[test]
fn voltage_never_leaves_its_limit_even_under_an_overwhelming_load() {
    // 0.05 N m: close to the 0.06 N m the motor gives at 24 V.
    let config = with_load(ControllerMode::Joint, true, 0.05);
    let ticks = run_lockstep(&config, 5.0);
    let saturated = ticks.iter().filter(|t| t.out.voltage.saturated).count();
    assert!(saturated > 0, "the load should saturate the voltage");
    for t in &ticks {
        assert!(
            t.out.voltage.volts.abs() <= 24.0,
            "tick {}: {} V",
            t.tick,
            t.out.voltage.volts
        );
        assert!(t.truth.voltage.abs() <= 24.0);
    }
}

#[test]
fn observer_is_fed_the_input_that_was_applied_after_saturation() {
    let config = Config::default();
    let dt = config.loop_.period();
    let mut stack = ControlStack::new(&config);
    let inertia = config.model.inertia();
    let mut fed_applied = DisturbanceObserver::new(&config.observer, inertia, dt);
    let mut fed_requested = DisturbanceObserver::new(&config.observer, inertia, dt);
    let mut saturated = 0;
    let mut divergence: f64 = 0.0;
    // The body swept out to 40 degrees and back: the PD asks far more than 24 V.
    for k in 0..2000 {
        let deg = 40.0 * (std::f64::consts::PI * k as f64 / 2000.0).sin();
        let counts = (deg / 0.09) as i32;
        let out = stack.step(&Reading {
            counts,
            cells: [3500; 4],
        });
        let a = fed_applied.step(out.q);
        let r = fed_requested.step(out.q);
        assert!(
            (a - out.tau_hat).abs() <= 1e-12 * a.abs().max(1e-9),
            "tick {k}"
        );
        fed_applied.applied(out.voltage.u_applied);
        fed_requested.applied(out.u);
        saturated += usize::from(out.voltage.saturated);
        divergence = divergence.max((r - a).abs());
    }
    assert!(saturated > 100, "only {saturated} saturated ticks");
    assert!(
        divergence > 1e-3,
        "an observer fed the requested u would differ: {divergence}"
    );
}

#[test]
fn same_seed_same_run() {
    let config = with_load(ControllerMode::Operational, true, 0.004);
    let a = run_lockstep(&config, 2.0);
    let b = run_lockstep(&config, 2.0);
    assert_eq!(a, b);
}
