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
//! (SVD). The gains' covariance is `s^2 (A^T A)^-1` with `s^2` the residual
//! variance, so every gain comes with its standard uncertainty. A plan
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

/// The tare: each cell's mean reading with the plate empty, and its spread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tare {
    /// Mean raw reading, counts.
    pub mean: [f64; CELLS],
    /// Standard deviation of the readings, counts.
    pub std: [f64; CELLS],
    /// Samples averaged.
    pub samples: usize,
}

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
    /// Per placement, in the plan's order.
    pub residuals: Vec<Residual>,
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
    /// A placement's values are not usable.
    #[error("placement {index}: {problem}")]
    BadPlacement {
        /// 1-based placement number.
        index: usize,
        /// What is wrong.
        problem: String,
    },
}

fn describe_layout(placements: &[Placement]) -> String {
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
    "their equations are rank deficient".to_owned()
}

/// Solves the gains; see the module documentation.
pub fn solve(
    geometry: &Geometry,
    tare: &Tare,
    placements: &[Placement],
) -> Result<Solution, SolveError> {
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
    if placements.len() < 2 {
        return Err(SolveError::TooFew(placements.len()));
    }
    let first = placements[0];
    if placements
        .iter()
        .all(|p| (p.x - first.x).hypot(p.y - first.y) < 1e-6)
    {
        return Err(SolveError::Degenerate {
            why: describe_layout(placements),
        });
    }
    let rows = 3 * placements.len();
    let mut a = DMatrix::<f64>::zeros(rows, CELLS);
    let mut b = DVector::<f64>::zeros(rows);
    for (k, p) in placements.iter().enumerate() {
        let w = p.mass_kg * geometry.g;
        for i in 0..CELLS {
            let d = p.mean_raw[i] - tare.mean[i];
            a[(3 * k, i)] = d;
            a[(3 * k + 1, i)] = d * geometry.x[i];
            a[(3 * k + 2, i)] = d * geometry.y[i];
        }
        b[3 * k] = w;
        b[3 * k + 1] = w * p.x;
        b[3 * k + 2] = w * p.y;
    }
    // Equal footing for the force rows (N) and the moment rows (N m):
    // scale the moment rows by the plate's size.
    let size = geometry
        .x
        .iter()
        .chain(&geometry.y)
        .fold(0.0_f64, |m, v| m.max(v.abs()))
        .max(1e-3);
    for k in 0..placements.len() {
        for r in [3 * k + 1, 3 * k + 2] {
            for i in 0..CELLS {
                a[(r, i)] /= size;
            }
            b[r] /= size;
        }
    }
    let svd = a.clone().svd(true, true);
    let s_max = svd.singular_values.max();
    let s_min = svd.singular_values.min();
    if s_max.is_nan() || s_max <= 0.0 || s_min < 1e-9 * s_max {
        return Err(SolveError::Degenerate {
            why: describe_layout(placements),
        });
    }
    let g = svd
        .solve(&b, 1e-12 * s_max)
        .map_err(|e| SolveError::Degenerate { why: e.to_string() })?;
    let residual = &b - &a * &g;
    let dof = rows.saturating_sub(CELLS).max(1) as f64;
    let s2 = residual.norm_squared() / dof;
    let ata_inv = (a.transpose() * &a)
        .try_inverse()
        .ok_or_else(|| SolveError::Degenerate {
            why: describe_layout(placements),
        })?;
    let mut gain = [0.0; CELLS];
    let mut gain_std = [0.0; CELLS];
    for i in 0..CELLS {
        gain[i] = g[i];
        gain_std[i] = (s2 * ata_inv[(i, i)]).max(0.0).sqrt();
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
            let forces: Vec<f64> = (0..CELLS)
                .map(|i| gain[i] * (p.mean_raw[i] - tare.mean[i]))
                .collect();
            let total: f64 = forces.iter().sum();
            let cx = forces
                .iter()
                .zip(&geometry.x)
                .map(|(f, x)| f * x)
                .sum::<f64>()
                / total;
            let cy = forces
                .iter()
                .zip(&geometry.y)
                .map(|(f, y)| f * y)
                .sum::<f64>()
                / total;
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
        residuals,
    })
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

    fn run(cells: &CellArray, samples: usize) -> Solution {
        let (mean, std) = readings(cells, 0.0, 0.0, 0.0, samples, 1);
        let tare = Tare { mean, std, samples };
        let placements: Vec<Placement> = plan()
            .iter()
            .enumerate()
            .map(|(k, &(m, x, y))| Placement {
                mass_kg: m,
                x,
                y,
                mean_raw: readings(cells, m, x, y, samples, 10 + k as u64).0,
            })
            .collect();
        solve(&geometry(cells), &tare, &placements).unwrap()
    }

    #[test]
    fn exact_data_recovers_exact_gains() {
        let cells = truth(0.0);
        let s = run(&cells, 1);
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
        let s = run(&cells, 400);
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
}
