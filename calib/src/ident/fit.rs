//! The fit: an output-error fit of Eq. 12 by simulation, over short
//! segments each started from its own fitted state, by Levenberg-Marquardt.
//!
//! Why output error, and not least squares on the equation: the record is
//! closed-loop, and the equation's regressors (`qdd`, `qd` from the
//! quantised angle) carry the encoder's error, which the controller feeds
//! back into the very voltage they are regressed against; least squares is
//! then biased (errors in the variables, correlated with the output).
//! Output error compares the *measured angle* with the angle simulated from
//! the recorded voltage: its residual is the encoder's error alone, and the
//! simulated angle at a tick depends only on earlier voltages, which that
//! error does not reach yet, so the fit is consistent in closed loop. The
//! open loop is unstable (a pole near 6 rad/s), so the simulation runs over
//! segments of [`SEGMENT_S`], each from an initial angle and rate fitted
//! with the parameters; the least-squares fit of the filtered equation only
//! gives the start.
//!
//! The fit moves in the acceleration form of Eq. 12 ([`Lumped::to_rates`]),
//! in which the model is linear in three of the four.
//!
//! Uncertainty: the parameters' covariance from the Jacobian, with the
//! residuals' own scatter per segment (a cluster-robust sandwich: the
//! quantisation error of a slowly moving angle is correlated from tick to
//! tick, which the plain `sigma^2 (J^T J)^-1` would take for independent
//! noise and understate).

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};

use super::data::Excited;
use super::filter::{LowPass, derivative};
use super::lumped::{Lumped, NAMES};
use super::simulate::{simulate, simulate_sensitivity};

/// Each segment's length, s: the unstable pole (about 6 rad/s) grows an
/// initial error about 5 times over it, and 20 bits of the default sequence
/// fit in it.
pub const SEGMENT_S: f64 = 0.25;

/// The cut-off of the zero-phase filter for the starting fit and the
/// segments' first states, Hz: above the body's motion under the default
/// excitation's 25 Hz bits' main power, below the quantisation's.
pub const FILTER_HZ: f64 = 20.0;

/// The largest relative standard uncertainty of a determined parameter: a
/// parameter known worse than this is refused, not written.
pub const MAX_RELATIVE_SIGMA: f64 = 0.1;

const MAX_ITERATIONS: usize = 40;

/// Why a fit was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// The normal equations are singular: the data determine no unique set.
    #[error(
        "the excitation does not determine the parameters: the fit's normal matrix is singular (the body hardly moved: raise [excitation] amplitude_v)"
    )]
    Singular,
    /// One parameter's uncertainty is too large.
    #[error(
        "the excitation does not determine {name}: {value:.4e} {unit} with a standard uncertainty of {sigma:.2e} ({:.0} % of it, at most {:.0} % is accepted); raise [excitation] amplitude_v or duration_s, or hold it at the configured model's value with --keep {key}", 100.0 * sigma / value.abs(), 100.0 * MAX_RELATIVE_SIGMA
    )]
    Undetermined {
        /// The combination.
        name: &'static str,
        /// Its name for `--keep`.
        key: &'static str,
        /// Its unit.
        unit: &'static str,
        /// Its estimate.
        value: f64,
        /// Its standard uncertainty.
        sigma: f64,
    },
    /// The fit left the physical region.
    #[error(
        "the fit did not converge to a physical model ({0}): the record is not of this rig's Eq. 12, or too little of it moves"
    )]
    NotPhysical(&'static str),
}

/// The fitted combinations with their uncertainties and the fit's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The estimate.
    pub lumped: Lumped,
    /// Covariance of [`Lumped::to_array`] (cluster-robust), a kept
    /// combination's assumed uncertainty ([`KEPT_RELATIVE_SIGMA`]) and what
    /// it moves the others by included.
    pub covariance: Matrix4<f64>,
    /// Standard uncertainties from the data alone (a kept combination
    /// taken as exact; 0 for it), in the order of [`NAMES`].
    pub sigma: [f64; 4],
    /// Standard uncertainties from [`Self::covariance`]: a kept
    /// combination's assumed uncertainty included.
    pub sigma_with_kept: [f64; 4],
    /// The same from `sigma^2 (J^T J)^-1` alone (independent residuals).
    pub sigma_independent: [f64; 4],
    /// Where the fit started.
    pub start: Lumped,
    /// The combinations held at the start's value, not fitted.
    pub kept: Kept,
    /// RMS residual of the angle, rad.
    pub rms_rad: f64,
    /// Residuals used.
    pub residuals: usize,
    /// The segments, each with its fitted first state.
    pub segments: Vec<Segment>,
    /// Levenberg-Marquardt iterations.
    pub iterations: usize,
}

/// One segment of the fit: where it lies and its first state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Its stretch, an index into [`Excited::stretches`].
    pub stretch: usize,
    /// Its first tick within the stretch.
    pub start: usize,
    /// Its ticks.
    pub len: usize,
    offset: usize,
    /// The fitted angle (rad) and rate (rad/s) at its first tick.
    pub x0: [f64; 2],
}

struct Problem<'a> {
    data: &'a Excited,
    segments: Vec<Segment>,
    n: usize,
}

impl Problem<'_> {
    fn residuals_of(&self, p: &Lumped, x0: [f64; 2], s: &Segment, out: &mut [f64]) {
        let st = &self.data.stretches[s.stretch];
        let (q, v) = (
            &st.q[s.start..s.start + s.len],
            &st.v[s.start..s.start + s.len],
        );
        simulate(p, x0, v, self.data.dt, out);
        for (r, q) in out.iter_mut().zip(q) {
            *r -= q;
        }
    }

    fn residuals(&self, p: &Lumped, x0: &[[f64; 2]], out: &mut [f64]) -> f64 {
        for (s, x) in self.segments.iter().zip(x0) {
            self.residuals_of(p, *x, s, &mut out[s.offset..s.offset + s.len]);
        }
        out.iter().map(|r| r * r).sum()
    }
}

/// The segments of every stretch, and the filtered angle and rate at each
/// one's first tick.
fn segments(data: &Excited, segment_s: f64) -> (Vec<Segment>, Vec<[f64; 2]>, usize) {
    let len = (segment_s / data.dt).round() as usize;
    let filter = LowPass::new(FILTER_HZ, 1.0 / data.dt);
    let (mut segs, mut x0, mut offset) = (Vec::new(), Vec::new(), 0);
    for (i, st) in data.stretches.iter().enumerate() {
        let q = filter.zero_phase(&st.q);
        let qd = derivative(&q, data.dt);
        for start in (0..st.q.len() / len).map(|k| k * len) {
            segs.push(Segment {
                stretch: i,
                start,
                len,
                offset,
                x0: [q[start], qd[start]],
            });
            x0.push([q[start], qd[start]]);
            offset += len;
        }
    }
    (segs, x0, offset)
}

/// Least squares on Eq. 12 with every term through the same zero-phase
/// filter: the start of the output-error fit (biased, see the module).
pub fn equation_error(data: &Excited) -> Option<Lumped> {
    let filter = LowPass::new(FILTER_HZ, 1.0 / data.dt);
    let (mut a, mut b) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros());
    for st in &data.stretches {
        let qf = filter.zero_phase(&st.q);
        let qd = derivative(&qf, data.dt);
        let qdd = derivative(&qd, data.dt);
        let sin: Vec<f64> = st.q.iter().map(|q| q.sin()).collect();
        let sign: Vec<f64> = qd.iter().map(|w| w.signum()).collect();
        // The voltage between the ticks around each: the same instant as
        // the central differences.
        let v: Vec<f64> = (0..st.v.len())
            .map(|k| 0.5 * (st.v[k.saturating_sub(1)] + st.v[k]))
            .collect();
        let (sin, sign, v) = (
            filter.zero_phase(&sin),
            filter.zero_phase(&sign),
            filter.zero_phase(&v),
        );
        // The ends carry the filter's edges: left out.
        let edge = 50.min(st.q.len() / 4);
        for k in edge..st.q.len() - edge {
            let phi = Vector4::new(qdd[k], -sin[k], sign[k], qd[k]);
            a += phi * phi.transpose();
            b += phi * v[k];
        }
    }
    let x = a.try_inverse()? * b;
    let l = Lumped::from_array([x[0], x[1], x[2], x[3]]);
    (l.inertia > 0.0 && l.gravity > 0.0).then_some(l)
}

/// Per segment: `A = Jl^T Jl` (2x2), `B = Jl^T Jg` (2x4), `Jl^T r`, and its
/// share of `Jg^T Jg` and `Jg^T r`.
struct Normal {
    a: Vec<Matrix2<f64>>,
    b: Vec<nalgebra::Matrix2x4<f64>>,
    gl: Vec<Vector2<f64>>,
    c: Vec<Matrix4<f64>>,
    gg: Vec<Vector4<f64>>,
}

fn normal(problem: &Problem, p: &Lumped, x0: &[[f64; 2]], r: &[f64]) -> Normal {
    let n = problem.n;
    let mut jg = vec![[0.0; 4]; n];
    let mut jl = vec![[0.0; 2]; n];
    let mut q = vec![0.0; n];
    let mut sens = vec![[0.0; 6]; n];
    for (s, x) in problem.segments.iter().zip(x0) {
        let st = &problem.data.stretches[s.stretch];
        let range = s.offset..s.offset + s.len;
        simulate_sensitivity(
            p,
            *x,
            &st.v[s.start..s.start + s.len],
            problem.data.dt,
            &mut q[range.clone()],
            &mut sens[range.clone()],
        );
        for k in range {
            let d = sens[k];
            jg[k] = [d[0], d[1], d[2], d[3]];
            jl[k] = [d[4], d[5]];
        }
    }
    let mut out = Normal {
        a: Vec::new(),
        b: Vec::new(),
        gl: Vec::new(),
        c: Vec::new(),
        gg: Vec::new(),
    };
    for s in &problem.segments {
        let (mut a, mut b, mut gl) = (
            Matrix2::zeros(),
            nalgebra::Matrix2x4::zeros(),
            Vector2::zeros(),
        );
        let (mut c, mut gg) = (Matrix4::zeros(), Vector4::zeros());
        for k in s.offset..s.offset + s.len {
            let l = Vector2::new(jl[k][0], jl[k][1]);
            let g = Vector4::new(jg[k][0], jg[k][1], jg[k][2], jg[k][3]);
            a += l * l.transpose();
            b += l * g.transpose();
            gl += l * r[k];
            c += g * g.transpose();
            gg += g * r[k];
        }
        out.a.push(a);
        out.b.push(b);
        out.gl.push(gl);
        out.c.push(c);
        out.gg.push(gg);
    }
    out
}

/// The reduced system, its right-hand side and each segment's `A^-1`.
type Reduced = (Matrix4<f64>, Vector4<f64>, Vec<Matrix2<f64>>);

/// The reduced (Schur) system for the four parameters with damping
/// `lambda`, and each segment's `A^-1` (damped alike); a kept parameter's
/// row and column are the identity's, so that it does not move.
fn reduced(nm: &Normal, lambda: f64, kept: Kept) -> Option<Reduced> {
    let mut s = Matrix4::zeros();
    let mut rhs = Vector4::zeros();
    let mut inverses = Vec::with_capacity(nm.a.len());
    for i in 0..nm.a.len() {
        let a = nm.a[i] + Matrix2::from_diagonal(&nm.a[i].diagonal()) * lambda;
        let ai = a.try_inverse()?;
        s += nm.c[i] - nm.b[i].transpose() * ai * nm.b[i];
        rhs += nm.gg[i] - nm.b[i].transpose() * ai * nm.gl[i];
        inverses.push(ai);
    }
    let c: Matrix4<f64> = nm.c.iter().sum();
    s += Matrix4::from_diagonal(&c.diagonal()) * lambda;
    for (i, _) in kept.iter().enumerate().filter(|(_, k)| **k) {
        s.row_mut(i).fill(0.0);
        s.column_mut(i).fill(0.0);
        s[(i, i)] = 1.0;
        rhs[i] = 0.0;
    }
    Some((s, rhs, inverses))
}

/// Which combinations (in the order of [`NAMES`]) are held at their
/// starting value instead of fitted.
pub type Kept = [bool; 4];

/// How well a kept combination is taken to be known, relative: a
/// datasheet's back-EMF constant, or a model from an earlier rig, to 30 %.
pub const KEPT_RELATIVE_SIGMA: f64 = 0.3;

/// Each combination's name for `daq-ident --keep`, in the order of
/// [`NAMES`].
pub const KEEP_NAMES: [&str; 4] = ["inertia", "gravity", "coulomb", "damping"];

/// The segment lengths the fit runs through, s: short segments first (each
/// nearly linear in the parameters, so the minimum is found from a start
/// far off), then [`SEGMENT_S`], warm-started.
const CONTINUATION_S: [f64; 2] = [0.1, SEGMENT_S];

/// Fits the combinations to `data` from the configured model's
/// combinations (`configured`), holding the `kept` ones at their values,
/// and refuses what the data do not determine. Where that fit's residual
/// stays above twice the encoder's quantisation (a local minimum: friction
/// and damping can trade places far from the truth), it starts again from
/// the filtered equation's least squares and keeps the better of the two.
pub fn fit(data: &Excited, configured: Lumped, kept: Kept) -> Result<Fit, FitError> {
    let floor = data.count_rad / 12f64.sqrt();
    let first = fit_from(data, configured, kept);
    if matches!(&first, Ok(f) if f.rms_rad <= 2.0 * floor) {
        return first;
    }
    let Some(ls) = equation_error(data) else {
        return first;
    };
    let (c, l) = (configured.to_array(), ls.to_array());
    let ls = Lumped::from_array(std::array::from_fn(|i| if kept[i] { c[i] } else { l[i] }));
    match (first, fit_from(data, ls, kept)) {
        (Ok(a), Ok(b)) => Ok(if b.rms_rad < a.rms_rad { b } else { a }),
        (Ok(a), Err(_)) | (Err(_), Ok(a)) => Ok(a),
        (Err(e), Err(_)) => Err(e),
    }
}

/// Levenberg-Marquardt over `problem` from `p` and `x0`: the parameters,
/// the initial states, the residuals, the cost and the iterations.
fn minimise(
    problem: &Problem,
    mut p: Lumped,
    mut x0: Vec<[f64; 2]>,
    kept: Kept,
) -> (Lumped, Vec<[f64; 2]>, Vec<f64>, f64, usize) {
    let n = problem.n;
    let mut r = vec![0.0; n];
    let mut cost = problem.residuals(&p, &x0, &mut r);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut trial_r = vec![0.0; n];
    for _ in 0..MAX_ITERATIONS {
        iterations += 1;
        let nm = normal(problem, &p, &x0, &r);
        let mut improved = None;
        for _ in 0..12 {
            let step = reduced(&nm, lambda, kept)
                .and_then(|(s, rhs, inv)| s.try_inverse().map(|si| (-(si * rhs), inv)));
            let Some((dg, inverses)) = step else {
                lambda *= 10.0;
                continue;
            };
            let rates = p.to_rates();
            let next = Lumped::from_rates(std::array::from_fn(|i| rates[i] + dg[i]));
            let next_x0: Vec<[f64; 2]> = x0
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let dl = inverses[i] * (-nm.gl[i] - nm.b[i] * dg);
                    [x[0] + dl[0], x[1] + dl[1]]
                })
                .collect();
            if next.inertia <= 0.0 || next.gravity <= 0.0 || next.coulomb < 0.0 {
                lambda *= 10.0;
                continue;
            }
            let c = problem.residuals(&next, &next_x0, &mut trial_r);
            if c.is_finite() && c < cost {
                improved = Some((next, next_x0, c));
                lambda = (lambda / 3.0).max(1e-12);
                break;
            }
            lambda *= 5.0;
        }
        let Some((next, next_x0, c)) = improved else {
            break;
        };
        let gain = (cost - c) / cost;
        (p, x0, cost) = (next, next_x0, c);
        std::mem::swap(&mut r, &mut trial_r);
        if gain < 1e-8 {
            break;
        }
    }
    (p, x0, r, cost, iterations)
}

/// The output-error fit from `start`, the `kept` combinations held.
pub fn fit_from(data: &Excited, start: Lumped, kept: Kept) -> Result<Fit, FitError> {
    let mut p = start;
    let mut iterations = 0;
    let mut last = None;
    for segment_s in CONTINUATION_S {
        let (segments, x0, n) = segments(data, segment_s);
        let problem = Problem { data, segments, n };
        let (fitted, x0, r, cost, its) = minimise(&problem, p, x0, kept);
        p = fitted;
        iterations += its;
        last = Some((problem, x0, r, cost));
    }
    let (problem, x0, r, cost) = last.ok_or(FitError::Singular)?;
    if !(p.inertia > 0.0 && p.gravity > 0.0) {
        return Err(FitError::NotPhysical(
            "I Ra/ka and m2 g l Ra/ka must be above 0",
        ));
    }
    let n = problem.n;
    // The covariance at the solution, undamped.
    let nm = normal(&problem, &p, &x0, &r);
    let (s, _, inverses) = reduced(&nm, 0.0, kept).ok_or(FitError::Singular)?;
    let si = s.try_inverse().ok_or(FitError::Singular)?;
    let free = kept.iter().filter(|k| !**k).count();
    let dof = n.saturating_sub(free + 2 * problem.segments.len()).max(1);
    let variance = cost / dof as f64;
    let mut independent = si * variance;
    let groups = problem.segments.len();
    let mut meat = Matrix4::zeros();
    for (i, inverse) in inverses.iter().enumerate() {
        let mut g = nm.gg[i] - nm.b[i].transpose() * inverse * nm.gl[i];
        for (j, _) in kept.iter().enumerate().filter(|(_, k)| **k) {
            g[j] = 0.0;
        }
        meat += g * g.transpose();
    }
    meat *= groups as f64 / (groups.max(2) - 1) as f64;
    // From the fit's form to the combinations, to first order.
    let rates = p.to_rates();
    let map = Matrix4::new(
        -1.0 / (rates[0] * rates[0]),
        0.0,
        0.0,
        0.0,
        -rates[1] / (rates[0] * rates[0]),
        1.0 / rates[0],
        0.0,
        0.0,
        -rates[2] / (rates[0] * rates[0]),
        0.0,
        1.0 / rates[0],
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let mut statistical = si * meat * si;
    // A kept combination is known only to KEPT_RELATIVE_SIGMA: what that
    // moves the others by (through the full normal matrix, d theta_free /
    // d theta_kept = -S_ff^-1 S_fk) joins their covariance.
    let mut with_kept = statistical;
    if kept.iter().any(|k| *k) {
        let (full, _, _) = reduced(&nm, 0.0, [false; 4]).ok_or(FitError::Singular)?;
        for k in (0..4).filter(|k| kept[*k]) {
            let mut column = full.column(k).into_owned();
            for j in (0..4).filter(|j| kept[*j]) {
                column[j] = 0.0;
            }
            let mut shift = -(si * column);
            shift[k] = 1.0;
            let prior = KEPT_RELATIVE_SIGMA * rates[k].abs();
            with_kept += shift * shift.transpose() * (prior * prior);
        }
    }
    for (j, _) in kept.iter().enumerate().filter(|(_, k)| **k) {
        statistical[(j, j)] = 0.0;
        independent[(j, j)] = 0.0;
    }
    let covariance = map * with_kept * map.transpose();
    let statistical = map * statistical * map.transpose();
    independent = map * independent * map.transpose();
    let sigma = std::array::from_fn(|i| statistical[(i, i)].max(0.0).sqrt());
    let sigma_with_kept = std::array::from_fn(|i| covariance[(i, i)].max(0.0).sqrt());
    let sigma_independent = std::array::from_fn(|i| independent[(i, i)].max(0.0).sqrt());
    let values = p.to_array();
    for i in (0..4).filter(|i| !kept[*i]) {
        if !sigma[i].is_finite() || sigma[i] > MAX_RELATIVE_SIGMA * values[i].abs() {
            return Err(FitError::Undetermined {
                name: NAMES[i].0,
                key: KEEP_NAMES[i],
                unit: NAMES[i].1,
                value: values[i],
                sigma: sigma[i],
            });
        }
    }
    Ok(Fit {
        lumped: p,
        covariance,
        sigma,
        sigma_with_kept,
        sigma_independent,
        start,
        kept,
        rms_rad: (cost / n as f64).sqrt(),
        residuals: n,
        segments: problem
            .segments
            .iter()
            .zip(&x0)
            .map(|(s, x)| Segment { x0: *x, ..*s })
            .collect(),
        iterations,
    })
}
