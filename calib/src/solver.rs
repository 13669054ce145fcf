//! The calibration solver: per-cell gains from known masses at known
//! positions.
//!
//! With the tare offsets `o_i` (plate empty) fixed, each placement `k` of a
//! mass `m_k` at `(x_k, y_k)` gives three equations in the four gains `g_i`
//! (cell `i` at `(x_i, y_i)`, `d_ik = raw_ik - o_i`):
//!
//! ```text
//! sum_i g_i d_ik       = m_k g          (vertical force)
//! sum_i g_i d_ik x_i   = m_k g x_k      (moment about y)
//! sum_i g_i d_ik y_i   = m_k g y_k      (moment about x)
//! ```
//!
//! Stacked over the placements this is `A g = b`, solved by least squares
//! (SVD). The gains' covariance propagates the noise of the tare and of
//! every placement's readings through the solution (see [`solve`]), so
//! every gain comes with its standard uncertainty, and so does the mount
//! point the verification measures with them ([`mount`]). A plan
//! whose equations cannot fix all four gains (too few placements, all at
//! one point, or any layout whose equations are rank deficient) is refused
//! with the reason.

use nalgebra::{DMatrix, DVector};

/// Number of cells.
pub const CELLS: usize = 4;

/// A solution whose worst gain is more uncertain than this (relative) is
/// refused: the plan does not determine the gains.
pub const MAX_RELATIVE_UNCERTAINTY: f64 = 0.05;

/// Where the cells are, m, and the local gravity, m/s^2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// x of each cell.
    pub x: [f64; CELLS],
    /// y of each cell.
    pub y: [f64; CELLS],
    /// Gravity.
    pub g: f64,
}

/// Each cell's mean reading over a run of samples, and their spread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// Mean raw reading, counts.
    pub mean: [f64; CELLS],
    /// Standard deviation of the readings, counts.
    pub std: [f64; CELLS],
    /// Samples averaged.
    pub samples: usize,
}

/// The tare: the readings with the plate empty.
pub type Tare = Readings;

/// One placement: a known mass at a known position, and the cells' mean
/// readings while it lay there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Position on the plate, m.
    pub x: f64,
    /// Position on the plate, m.
    pub y: f64,
    /// Mean raw reading of each cell, counts.
    pub mean_raw: [f64; CELLS],
    /// Standard deviation of each cell's readings, counts.
    pub std_raw: [f64; CELLS],
    /// Samples averaged.
    pub samples: usize,
}

/// How well the calibration explains one placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residual {
    /// Calibrated total force minus the mass's weight, N.
    pub force_n: f64,
    /// Distance from the calibrated centre of pressure to the placement, mm.
    pub cop_error_mm: f64,
}

/// The solved calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Gain of each cell, N per count.
    pub gain: [f64; CELLS],
    /// Standard uncertainty of each gain, N per count.
    pub gain_std: [f64; CELLS],
    /// Offset of each cell (the tare), counts.
    pub offset: [f64; CELLS],
    /// Standard uncertainty of each offset (the tare's spread over the
    /// square root of its samples), counts.
    pub offset_std: [f64; CELLS],
    /// Per placement, in the plan's order.
    pub residuals: Vec<Residual>,
    /// The gains' derivatives by every input mean (the tare's four, then
    /// each placement's), scaled as the covariance is (see [`solve`]).
    jacobian: DMatrix<f64>,
    /// The variance of each input mean, counts^2.
    variances: Vec<f64>,
}

/// A reading within this fraction of full scale from an ADC rail is at or
/// near the rail: the cell may be clipping, its mean is not a measurement.
pub const RAIL_MARGIN: f64 = 0.05;

/// A plan whose predicted reading comes within this fraction of full
/// scale from a rail is refused before it is measured: room for a true
/// gain 10 % off the calibration in force and for the tare.
pub const PREDICTION_MARGIN: f64 = 0.10;

/// What a plan is checked against before its first sample: the plate's
/// geometry, the calibration in force (to predict each cell's reading)
/// and the ADC's resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Where the cells are, and gravity.
    pub geometry: Geometry,
    /// The gains in force, N per count.
    pub gain: [f64; CELLS],
    /// The offsets in force, counts.
    pub offset: [f64; CELLS],
    /// The ADC's resolution, bits (signed).
    pub adc_bits: u32,
}

/// The ADC's rails, counts: the lowest and the highest reading.
pub fn rails(adc_bits: u32) -> (i64, i64) {
    let half = 1i64 << (adc_bits.clamp(2, 62) - 1);
    (-half, half - 1)
}

/// How a rigid plate on four equal cells shares a load `w` at `(x, y)`:
/// the least-norm forces that balance the force and both moments (the
/// mock's model too); `None` for cells on one line.
pub fn share(geometry: &Geometry, w: f64, x: f64, y: f64) -> Option<[f64; CELLS]> {
    let a = nalgebra::Matrix3x4::from_rows(&[
        nalgebra::RowVector4::repeat(1.0),
        nalgebra::RowVector4::from(geometry.x),
        nalgebra::RowVector4::from(geometry.y),
    ]);
    let inverse = (a * a.transpose()).try_inverse()?;
    let f = a.transpose() * inverse * nalgebra::Vector3::new(w, w * x, w * y);
    Some([f[0], f[1], f[2], f[3]])
}

/// Checks a plan before anything is measured: at least two placements, not
/// all at one point, equations that determine the four gains, and no cell
/// predicted (from the calibration in force) to come within
/// [`PREDICTION_MARGIN`] of a rail. `placements`' readings are ignored.
pub fn check_plan(prediction: &Prediction, placements: &[Placement]) -> Result<(), SolveError> {
    check_values(placements)?;
    check_spread(placements)?;
    let geometry = &prediction.geometry;
    let (lo, hi) = rails(prediction.adc_bits);
    let limit = (1.0 - PREDICTION_MARGIN) * hi as f64;
    let mut loads = Vec::with_capacity(placements.len());
    for (k, p) in placements.iter().enumerate() {
        let f = share(geometry, p.mass_kg * geometry.g, p.x, p.y).ok_or_else(|| {
            SolveError::Degenerate {
                why: "the cells stand on one line".to_owned(),
            }
        })?;
        for (i, load) in f.iter().enumerate() {
            let counts = prediction.offset[i] + load / prediction.gain[i];
            if counts.abs() >= limit {
                return Err(SolveError::WouldSaturate {
                    index: k + 1,
                    cell: i,
                    counts,
                    rail: if counts < 0.0 { lo } else { hi },
                });
            }
        }
        loads.push(std::array::from_fn(|i| f[i] / prediction.gain[i]));
    }
    let (a, _) = equations(geometry, placements, &loads);
    let svd = a.svd(false, false);
    let s_max = svd.singular_values.max();
    if s_max.is_nan() || s_max <= 0.0 || svd.singular_values.min() < 1e-9 * s_max {
        return Err(SolveError::Degenerate {
            why: describe_layout(placements, &loads),
        });
    }
    Ok(())
}

/// Why a plan or its readings were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Fewer placements than the four gains need.
    #[error(
        "{0} placement(s): at least two, at two different positions, are needed to determine four gains"
    )]
    TooFew(usize),
    /// The placements cannot determine the gains.
    #[error(
        "the placements cannot determine the four gains ({why}): spread the masses over the plate, e.g. one near each cell"
    )]
    Degenerate {
        /// What is wrong with them.
        why: String,
    },
    /// A placement would drive a cell to its rail.
    #[error(
        "placement {index}: cell {cell} would read about {counts:.0} counts with the calibration in force, beyond {share:.0} % of the ADC's rail {rail}: use a lighter mass or place it farther from that cell",
        share = 100.0 * (1.0 - PREDICTION_MARGIN)
    )]
    WouldSaturate {
        /// 1-based placement number.
        index: usize,
        /// The cell, 0 to 3.
        cell: usize,
        /// Its predicted reading, counts.
        counts: f64,
        /// The rail it approaches, counts.
        rail: i64,
    },
    /// A placement's values are not usable.
    #[error("placement {index}: {problem}")]
    BadPlacement {
        /// 1-based placement number.
        index: usize,
        /// What is wrong.
        problem: String,
    },
}

/// What is wrong with a layout whose equations are rank deficient;
/// `loads` are each placement's cell readings above the tare.
fn describe_layout(placements: &[Placement], loads: &[[f64; CELLS]]) -> String {
    let first = placements[0];
    let same_point = placements
        .iter()
        .all(|p| (p.x - first.x).hypot(p.y - first.y) < 1e-6);
    if same_point {
        return format!(
            "all {} placements are at one point, ({:.1}, {:.1}) mm",
            placements.len(),
            first.x * 1e3,
            first.y * 1e3
        );
    }
    let most = loads.iter().flatten().fold(0.0_f64, |m, d| m.max(d.abs()));
    for i in 0..CELLS {
        if loads.iter().all(|d| d[i].abs() < 1e-3 * most) {
            return format!("cell {i} carries no load in any placement");
        }
    }
    "their equations are rank deficient".to_owned()
}

/// Every placement's mass, position and readings usable.
fn check_values(placements: &[Placement]) -> Result<(), SolveError> {
    for (k, p) in placements.iter().enumerate() {
        let bad = |problem: &str| SolveError::BadPlacement {
            index: k + 1,
            problem: problem.to_owned(),
        };
        if !(p.mass_kg.is_finite() && p.mass_kg > 0.0) {
            return Err(bad("the mass must be a finite number of kg > 0"));
        }
        if !p.x.is_finite() || !p.y.is_finite() || p.mean_raw.iter().any(|r| !r.is_finite()) {
            return Err(bad("position and readings must be finite"));
        }
    }
    Ok(())
}

/// At least two placements, not all at one point.
fn check_spread(placements: &[Placement]) -> Result<(), SolveError> {
    if placements.len() < 2 {
        return Err(SolveError::TooFew(placements.len()));
    }
    let first = placements[0];
    if placements
        .iter()
        .all(|p| (p.x - first.x).hypot(p.y - first.y) < 1e-6)
    {
        return Err(SolveError::Degenerate {
            why: describe_layout(placements, &[]),
        });
    }
    Ok(())
}

/// The stacked equations `A g = b` for readings `loads` (above the tare),
/// the moment rows scaled by the plate's size to the force rows' footing.
fn equations(
    geometry: &Geometry,
    placements: &[Placement],
    loads: &[[f64; CELLS]],
) -> (DMatrix<f64>, DVector<f64>) {
    let size = geometry
        .x
        .iter()
        .chain(&geometry.y)
        .fold(0.0_f64, |m, v| m.max(v.abs()))
        .max(1e-3);
    let rows = 3 * placements.len();
    let mut a = DMatrix::<f64>::zeros(rows, CELLS);
    let mut b = DVector::<f64>::zeros(rows);
    for (k, (p, d)) in placements.iter().zip(loads).enumerate() {
        let w = p.mass_kg * geometry.g;
        for i in 0..CELLS {
            a[(3 * k, i)] = d[i];
            a[(3 * k + 1, i)] = d[i] * geometry.x[i] / size;
            a[(3 * k + 2, i)] = d[i] * geometry.y[i] / size;
        }
        b[3 * k] = w;
        b[3 * k + 1] = w * p.x / size;
        b[3 * k + 2] = w * p.y / size;
    }
    (a, b)
}

/// The least-squares gains for the tare means `tare` and placement means
/// `means` (with `placements`' masses and positions), and the residual
/// `b - A g`; `None` for a rank-deficient system.
fn least_squares(
    geometry: &Geometry,
    placements: &[Placement],
    tare: &[f64; CELLS],
    means: &[[f64; CELLS]],
) -> Option<(DVector<f64>, DVector<f64>, DMatrix<f64>)> {
    let loads: Vec<[f64; CELLS]> = means
        .iter()
        .map(|m| std::array::from_fn(|i| m[i] - tare[i]))
        .collect();
    let (a, b) = equations(geometry, placements, &loads);
    let svd = a.clone().svd(true, true);
    let s_max = svd.singular_values.max();
    let s_min = svd.singular_values.min();
    if s_max.is_nan() || s_max <= 0.0 || s_min < 1e-9 * s_max {
        return None;
    }
    let g = svd.solve(&b, 1e-12 * s_max).ok()?;
    let residual = &b - &a * &g;
    Some((g, residual, a))
}

/// Step for the numerical derivatives, counts (the equations are smooth
/// in the readings: a count is a 1e-4 change of a placement's load).
const STEP_COUNTS: f64 = 0.5;

/// Solves the gains; see the module documentation.
///
/// The gains' covariance propagates the noise of every mean that went into
/// them (the tare's, shared by all placements, and each placement's: the
/// spread over the square root of the samples) through the solution, by
/// its derivatives; when the residuals are larger than that noise
/// explains (a model error: a mass off its mark, a plate not rigid), it is
/// scaled up by the ratio. Without stated spreads (one sample) the
/// residuals alone give it, `s^2 (A^T A)^-1`.
pub fn solve(
    geometry: &Geometry,
    tare: &Tare,
    placements: &[Placement],
) -> Result<Solution, SolveError> {
    check_values(placements)?;
    check_spread(placements)?;
    let loads: Vec<[f64; CELLS]> = placements
        .iter()
        .map(|p| std::array::from_fn(|i| p.mean_raw[i] - tare.mean[i]))
        .collect();
    let degenerate = || SolveError::Degenerate {
        why: describe_layout(placements, &loads),
    };
    let means: Vec<[f64; CELLS]> = placements.iter().map(|p| p.mean_raw).collect();
    let (g, residual, a) =
        least_squares(geometry, placements, &tare.mean, &means).ok_or_else(degenerate)?;
    // The inputs: the tare's four means, then each placement's four.
    let inputs = CELLS * (1 + placements.len());
    let variance = |std: f64, n: usize| std * std / n.max(1) as f64;
    let mut variances = Vec::with_capacity(inputs);
    variances.extend((0..CELLS).map(|i| variance(tare.std[i], tare.samples)));
    for p in placements {
        variances.extend((0..CELLS).map(|i| variance(p.std_raw[i], p.samples)));
    }
    let mut jacobian = DMatrix::<f64>::zeros(CELLS, inputs);
    let mut residual_jacobian = DMatrix::<f64>::zeros(residual.len(), inputs);
    for j in 0..inputs {
        let shifted = |h: f64| {
            let mut t = tare.mean;
            let mut m = means.clone();
            if j < CELLS {
                t[j] += h;
            } else {
                m[j / CELLS - 1][j % CELLS] += h;
            }
            least_squares(geometry, placements, &t, &m)
        };
        let (up, down) = (shifted(STEP_COUNTS), shifted(-STEP_COUNTS));
        let (Some((g_up, r_up, _)), Some((g_down, r_down, _))) = (up, down) else {
            return Err(degenerate());
        };
        jacobian.set_column(j, &((g_up - g_down) / (2.0 * STEP_COUNTS)));
        residual_jacobian.set_column(j, &((r_up - r_down) / (2.0 * STEP_COUNTS)));
    }
    let expected: f64 = (0..inputs)
        .map(|j| variances[j] * residual_jacobian.column(j).norm_squared())
        .sum();
    let observed = residual.norm_squared();
    let covariance = if expected > 0.0 {
        let scale = (observed / expected).max(1.0);
        jacobian *= scale.sqrt();
        let v = DMatrix::from_diagonal(&DVector::from_vec(variances.clone()));
        &jacobian * v * jacobian.transpose()
    } else {
        let dof = residual.len().saturating_sub(CELLS).max(1) as f64;
        let ata_inv = (a.transpose() * &a).try_inverse().ok_or_else(degenerate)?;
        jacobian.fill(0.0);
        ata_inv * (observed / dof)
    };
    let mut gain = [0.0; CELLS];
    let mut gain_std = [0.0; CELLS];
    for i in 0..CELLS {
        gain[i] = g[i];
        gain_std[i] = covariance[(i, i)].max(0.0).sqrt();
    }
    // Rounding in the readings can lift an exactly degenerate layout just
    // above the rank test; its gains then come with huge uncertainties.
    let worst = (0..CELLS)
        .map(|i| gain_std[i] / gain[i].abs())
        .fold(0.0_f64, f64::max);
    if worst.is_nan() || worst >= MAX_RELATIVE_UNCERTAINTY {
        return Err(SolveError::Degenerate {
            why: format!(
                "a gain comes out with {:.1} % uncertainty, beyond {:.0} %: the layout pins them down poorly",
                100.0 * worst,
                100.0 * MAX_RELATIVE_UNCERTAINTY
            ),
        });
    }
    let residuals = placements
        .iter()
        .map(|p| {
            let (total, cx, cy) = centre_of_pressure(geometry, &gain, &tare.mean, &p.mean_raw);
            Residual {
                force_n: total - p.mass_kg * geometry.g,
                cop_error_mm: (cx - p.x).hypot(cy - p.y) * 1e3,
            }
        })
        .collect();
    Ok(Solution {
        gain,
        gain_std,
        offset: tare.mean,
        offset_std: std::array::from_fn(|i| variances[i].sqrt()),
        residuals,
        jacobian,
        variances,
    })
}

/// The calibrated total force, N, and the centre of pressure (x, y), m, of
/// `raw` with `gain` and `offset`.
fn centre_of_pressure(
    geometry: &Geometry,
    gain: &[f64; CELLS],
    offset: &[f64; CELLS],
    raw: &[f64; CELLS],
) -> (f64, f64, f64) {
    let f: [f64; CELLS] = std::array::from_fn(|i| gain[i] * (raw[i] - offset[i]));
    let total: f64 = f.iter().sum();
    let x = (0..CELLS).map(|i| f[i] * geometry.x[i]).sum::<f64>() / total;
    let y = (0..CELLS).map(|i| f[i] * geometry.y[i]).sum::<f64>() / total;
    (total, x, y)
}

/// The rig on the plate, measured with a solution: its weight and where it
/// stands, with standard uncertainties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// The calibrated total force, N.
    pub force_n: f64,
    /// Standard uncertainty of the force, N.
    pub force_std_n: f64,
    /// Centre of pressure, x, m.
    pub x: f64,
    /// Centre of pressure, y, m.
    pub y: f64,
    /// Standard uncertainty of x, m.
    pub x_std: f64,
    /// Standard uncertainty of y, m.
    pub y_std: f64,
}

/// The rig's weight and mount point from the verification's readings,
/// with uncertainties that carry the gains' (the tare and every placement,
/// correlations included), the tare's as an offset, and the readings' own.
pub fn mount(geometry: &Geometry, solution: &Solution, readings: &Readings) -> Mount {
    let at = |g: &[f64; CELLS], o: &[f64; CELLS], r: &[f64; CELLS]| {
        let (f, x, y) = centre_of_pressure(geometry, g, o, r);
        [f, x, y]
    };
    let value = at(&solution.gain, &solution.offset, &readings.mean);
    // Derivatives of (force, x, y) by the gains, the offsets, the readings.
    let diff = |which: usize, i: usize| -> [f64; 3] {
        let h = if which == 0 {
            1e-6 * solution.gain[i].abs()
        } else {
            STEP_COUNTS
        };
        let eval = |sign: f64| {
            let (mut g, mut o, mut r) = (solution.gain, solution.offset, readings.mean);
            match which {
                0 => g[i] += sign * h,
                1 => o[i] += sign * h,
                _ => r[i] += sign * h,
            }
            at(&g, &o, &r)
        };
        let (up, down) = (eval(1.0), eval(-1.0));
        std::array::from_fn(|k| (up[k] - down[k]) / (2.0 * h))
    };
    let by_gain: Vec<[f64; 3]> = (0..CELLS).map(|i| diff(0, i)).collect();
    let mut var = [0.0; 3];
    for (j, v) in solution.variances.iter().enumerate() {
        for (k, var) in var.iter_mut().enumerate() {
            let mut d: f64 = (0..CELLS)
                .map(|i| by_gain[i][k] * solution.jacobian[(i, j)])
                .sum();
            if j < CELLS {
                d += diff(1, j)[k];
            }
            *var += d * d * v;
        }
    }
    let reading_var = |i: usize| readings.std[i].powi(2) / readings.samples.max(1) as f64;
    for i in 0..CELLS {
        let d = diff(2, i);
        for k in 0..3 {
            var[k] += d[k] * d[k] * reading_var(i);
        }
    }
    if solution.variances.is_empty() || solution.jacobian.iter().all(|v| *v == 0.0) {
        // Gains known from their residuals alone: their stated spread.
        for (i, d) in by_gain.iter().enumerate() {
            for k in 0..3 {
                var[k] += (d[k] * solution.gain_std[i]).powi(2);
            }
        }
    }
    Mount {
        force_n: value[0],
        force_std_n: var[0].sqrt(),
        x: value[1],
        y: value[2],
        x_std: var[1].sqrt(),
        y_std: var[2].sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use drivers::mock::{CellArray, CellsConfig};
    use rand::SeedableRng;

    /// A mock plate with non-nominal true gains and offsets.
    fn truth(noise: f64) -> CellArray {
        CellArray::new(CellsConfig {
            gain: [2.06e-4, 1.93e-4, 2.11e-4, 1.97e-4],
            offset: [412.0, -287.0, 153.0, -96.0],
            noise,
            ..CellsConfig::default()
        })
    }

    fn geometry(cells: &CellArray) -> Geometry {
        Geometry {
            x: cells.config().x,
            y: cells.config().y,
            g: 9.81,
        }
    }

    /// Mean of `n` readings of the true cells for a mass at (x, y)
    /// (`mass` 0: the empty plate); the cells' spread model takes the
    /// rig's mount as the origin, which is (0, 0) here.
    fn readings(
        cells: &CellArray,
        mass: f64,
        x: f64,
        y: f64,
        n: usize,
        seed: u64,
    ) -> ([f64; CELLS], [f64; CELLS]) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut sum = [0.0; CELLS];
        let mut sq = [0.0; CELLS];
        let on = cells.spread_at(mass * 9.81, x, y);
        for _ in 0..n {
            let raw = cells.read(&on, &mut rng);
            for i in 0..CELLS {
                sum[i] += f64::from(raw[i]);
                sq[i] += f64::from(raw[i]).powi(2);
            }
        }
        let mean = sum.map(|s| s / n as f64);
        let std = std::array::from_fn(|i| (sq[i] / n as f64 - mean[i] * mean[i]).max(0.0).sqrt());
        (mean, std)
    }

    fn plan() -> Vec<(f64, f64, f64)> {
        vec![
            (0.2, 0.03, 0.03),
            (0.2, -0.03, 0.03),
            (0.2, -0.03, -0.03),
            (0.2, 0.03, -0.03),
            (0.5, 0.0, 0.0),
            (0.2, 0.015, 0.0),
        ]
    }

    fn run(cells: &CellArray, samples: usize, seed: u64) -> Solution {
        let (mean, std) = readings(cells, 0.0, 0.0, 0.0, samples, seed);
        let tare = Tare { mean, std, samples };
        let placements: Vec<Placement> = plan()
            .iter()
            .enumerate()
            .map(|(k, &(m, x, y))| {
                let (mean_raw, std_raw) = readings(cells, m, x, y, samples, seed + 10 + k as u64);
                Placement {
                    mass_kg: m,
                    x,
                    y,
                    mean_raw,
                    std_raw,
                    samples,
                }
            })
            .collect();
        solve(&geometry(cells), &tare, &placements).unwrap()
    }

    #[test]
    fn exact_data_recovers_exact_gains() {
        let cells = truth(0.0);
        let s = run(&cells, 1, 1);
        for i in 0..CELLS {
            let g = cells.config().gain[i];
            // Exact but for the ADC's rounding of each reading.
            assert!(
                ((s.gain[i] - g) / g).abs() < 2e-4,
                "cell {i}: {} vs {g}",
                s.gain[i]
            );
        }
        assert_eq!(s.offset, [412.0, -287.0, 153.0, -96.0]);
        for r in &s.residuals {
            assert!(r.force_n.abs() < 1e-3 && r.cop_error_mm < 0.1, "{r:?}");
        }
    }

    #[test]
    fn noisy_data_gives_gains_whose_stated_uncertainty_covers_the_truth() {
        let cells = truth(80.0);
        let s = run(&cells, 400, 1);
        for i in 0..CELLS {
            let g = cells.config().gain[i];
            let err = (s.gain[i] - g).abs();
            assert!(s.gain_std[i] > 0.0);
            assert!(
                err <= 3.0 * s.gain_std[i],
                "cell {i}: error {err:e} vs 3 sigma {:e}",
                3.0 * s.gain_std[i]
            );
            assert!(err / g < 0.005, "cell {i}: {:.3} %", 100.0 * err / g);
        }
    }

    #[test]
    fn a_degenerate_plan_is_refused_with_the_reason() {
        let cells = truth(0.0);
        let (mean, std) = readings(&cells, 0.0, 0.0, 0.0, 1, 1);
        let tare = Tare {
            mean,
            std,
            samples: 1,
        };
        let at = |m: f64, x: f64, y: f64| Placement {
            mass_kg: m,
            x,
            y,
            mean_raw: readings(&cells, m, x, y, 1, 2).0,
            std_raw: [0.0; CELLS],
            samples: 1,
        };
        let same_point = [at(0.2, 0.01, 0.0), at(0.5, 0.01, 0.0), at(0.1, 0.01, 0.0)];
        let e = solve(&geometry(&cells), &tare, &same_point)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("all 3 placements are at one point, (10.0, 0.0) mm"),
            "{e}"
        );
        let e = solve(&geometry(&cells), &tare, &[at(0.2, 0.0, 0.0)])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("1 placement(s): at least two"), "{e}");
        let mut zero = at(0.2, 0.02, 0.02);
        zero.mass_kg = 0.0;
        let e = solve(&geometry(&cells), &tare, &[at(0.2, 0.0, 0.0), zero])
            .unwrap_err()
            .to_string();
        assert_eq!(e, "placement 2: the mass must be a finite number of kg > 0");
    }

    fn planned(points: &[(f64, f64, f64)]) -> Vec<Placement> {
        points
            .iter()
            .map(|&(m, x, y)| Placement {
                mass_kg: m,
                x,
                y,
                mean_raw: [0.0; CELLS],
                std_raw: [0.0; CELLS],
                samples: 0,
            })
            .collect()
    }

    fn nominal() -> Prediction {
        let cells = CellArray::new(CellsConfig::default());
        Prediction {
            geometry: geometry(&cells),
            gain: [drivers::mock::NOMINAL_GAIN_N_PER_COUNT; CELLS],
            offset: [0.0; CELLS],
            adc_bits: 16,
        }
    }

    #[test]
    fn a_plan_is_refused_before_it_is_measured_with_the_reason() {
        let p = nominal();
        let good = planned(&plan());
        check_plan(&p, &good).unwrap();
        let e = check_plan(&p, &planned(&[(0.2, 0.03, 0.03)]))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("1 placement(s): at least two"), "{e}");
        let e = check_plan(&p, &planned(&[(0.2, 0.01, 0.0), (0.5, 0.01, 0.0)]))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("all 2 placements are at one point, (10.0, 0.0) mm"),
            "{e}"
        );
        // On the line x + y = -40 mm cell 0, at (+40, +40) mm, carries
        // nothing: its gain is not determined.
        let e = check_plan(
            &p,
            &planned(&[(0.2, -0.04, 0.0), (0.2, 0.0, -0.04), (0.3, -0.02, -0.02)]),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("cell 0 carries no load in any placement"), "{e}");
        // 1200 g at (30, 30) mm: cell 0 takes 62.5 % of 11.8 N, about
        // 36 800 counts at the nominal gain, beyond the 16-bit rail.
        let mut heavy = plan();
        heavy[1] = (1.2, 0.03, 0.03);
        let e = check_plan(&p, &planned(&heavy)).unwrap_err().to_string();
        assert!(
            e.starts_with("placement 2: cell 0 would read about 36788 counts"),
            "{e}"
        );
        assert!(e.contains("the ADC's rail 32767"), "{e}");
    }

    /// Over many noise seeds with known truth, the fraction of true errors
    /// (each gain, and the mount point measured with the rig's weight on
    /// the plate) within two stated standard uncertainties.
    #[test]
    fn monte_carlo_two_sigma_coverage_is_95_percent() {
        let cells = truth(80.0);
        let g = geometry(&cells);
        let (samples, seeds) = (100, 300);
        let (mut gains_in, mut gains_all) = (0, 0);
        let (mut mount_in, mut mount_all) = (0, 0);
        let mut worst = 0.0_f64;
        for seed in 0..seeds {
            let s = run(&cells, samples, 1000 * seed);
            for i in 0..CELLS {
                let z = (s.gain[i] - cells.config().gain[i]) / s.gain_std[i];
                worst = worst.max(z.abs());
                gains_all += 1;
                gains_in += usize::from(z.abs() <= 2.0);
            }
            // The rig (0.28 kg) standing at the plate's centre.
            let (mean, std) = readings(&cells, 0.28, 0.0, 0.0, samples, 1000 * seed + 7);
            let m = mount(&g, &s, &Readings { mean, std, samples });
            for z in [m.x / m.x_std, m.y / m.y_std] {
                mount_all += 1;
                mount_in += usize::from(z.abs() <= 2.0);
            }
        }
        let gains = gains_in as f64 / gains_all as f64;
        let mounts = mount_in as f64 / mount_all as f64;
        eprintln!(
            "2-sigma coverage: gains {:.1} % of {gains_all}, mount {:.1} % of {mount_all}; largest gain error {worst:.2} sigma",
            100.0 * gains,
            100.0 * mounts
        );
        assert!(
            (0.92..=0.98).contains(&gains),
            "gains: {:.1} %",
            100.0 * gains
        );
        assert!(
            (0.92..=0.98).contains(&mounts),
            "mount: {:.1} %",
            100.0 * mounts
        );
    }

    #[test]
    fn the_tare_s_uncertainty_is_carried_into_the_gains() {
        // The same placements, a tare of one sample and of 10 000: the
        // noisier tare gives larger gain uncertainties.
        let cells = truth(80.0);
        let placements: Vec<Placement> = plan()
            .iter()
            .enumerate()
            .map(|(k, &(m, x, y))| {
                let (mean_raw, std_raw) = readings(&cells, m, x, y, 400, 20 + k as u64);
                Placement {
                    mass_kg: m,
                    x,
                    y,
                    mean_raw,
                    std_raw,
                    samples: 400,
                }
            })
            .collect();
        let (mean, std) = readings(&cells, 0.0, 0.0, 0.0, 400, 3);
        let with =
            |samples| solve(&geometry(&cells), &Tare { mean, std, samples }, &placements).unwrap();
        let (precise, rough) = (with(10_000), with(4));
        for i in 0..CELLS {
            assert!(
                rough.gain_std[i] > 2.0 * precise.gain_std[i],
                "cell {i}: {:e} vs {:e}",
                rough.gain_std[i],
                precise.gain_std[i]
            );
        }
        assert!(
            (rough.offset_std[0] - 40.0).abs() < 10.0,
            "{:?}",
            rough.offset_std
        );
    }
}
