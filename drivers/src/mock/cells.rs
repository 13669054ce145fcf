//! The true load cells: where they sit under the plate, how the rig's weight
//! spreads over them, and what their amplifiers and ADC report.
//!
//! Geometry (plate frame, metres): the plate is a rigid square; the four
//! cells sit at its corners, by default at (+40, +40), (-40, +40),
//! (-40, -40), (+40, -40) mm, numbered counter-clockwise from +x +y. The
//! rig's axis stands at the mount point (default the plate's centre) with
//! the rig's x along the plate's x. A rigid plate on four equally stiff cells
//! shares a vertical load at (x, y) by the least-norm solution of the force
//! and the two moment balances, which is what [`CellArray::spread`] computes.
//! Horizontal forces are not seen by the cells (an ideal plate of zero
//! thickness).

use nalgebra::{Matrix3, Matrix3x4, Matrix4x3, Vector3, Vector4};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::CELL_COUNT;
pub use crate::NOMINAL_GAIN_N_PER_COUNT;

/// The truth of the four cells and their plate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CellsConfig {
    /// x of each cell on the plate, m.
    pub x: [f64; CELL_COUNT],
    /// y of each cell on the plate, m.
    pub y: [f64; CELL_COUNT],
    /// True gain of each channel, N per count (differs from nominal).
    pub gain: [f64; CELL_COUNT],
    /// True reading of each channel with the plate empty, counts.
    pub offset: [f64; CELL_COUNT],
    /// Standard deviation of each reading's noise, counts.
    pub noise: f64,
    /// ADC resolution, bits (signed): readings saturate at its rails.
    pub adc_bits: u32,
    /// Where the rig's axis stands on the plate, x, m.
    pub mount_x: f64,
    /// Where the rig's axis stands on the plate, y, m.
    pub mount_y: f64,
}

impl Default for CellsConfig {
    fn default() -> Self {
        let g = NOMINAL_GAIN_N_PER_COUNT;
        Self {
            x: [0.04, -0.04, -0.04, 0.04],
            y: [0.04, 0.04, -0.04, -0.04],
            gain: [g * 1.012, g * 0.991, g * 1.006, g * 0.994],
            offset: [38.0, -25.0, 17.0, -41.0],
            noise: 80.0,
            adc_bits: 16,
            mount_x: 0.0,
            mount_y: 0.0,
        }
    }
}

impl CellsConfig {
    /// Checks every value's range; names the first bad key and says what
    /// it expected and what it got. The plate is a lab's: cells and the
    /// rig's mount within half a metre of its centre, gains within a
    /// factor 100 of the nominal one, offsets and noise within the ADC's
    /// range.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let (lo, hi) = (
            NOMINAL_GAIN_N_PER_COUNT / 100.0,
            NOMINAL_GAIN_N_PER_COUNT * 100.0,
        );
        if let Some(g) = self
            .gain
            .iter()
            .find(|g| !(g.is_finite() && (lo..=hi).contains(*g)))
        {
            return Err((
                "gain",
                format!(
                    "four gains from {lo:.3e} to {hi:.3e} N per count (a factor 100 of the nominal), got {g:e}"
                ),
            ));
        }
        if !(8..=31).contains(&self.adc_bits) {
            return Err((
                "adc_bits",
                format!("a whole number from 8 to 31, got {}", self.adc_bits),
            ));
        }
        let rail = f64::from(1u32 << (self.adc_bits - 1));
        if let Some(o) = self
            .offset
            .iter()
            .find(|o| !(o.is_finite() && o.abs() < rail))
        {
            return Err((
                "offset",
                format!("four offsets inside the ADC's +-{rail} counts, got {o:e}"),
            ));
        }
        if !(self.noise.is_finite() && self.noise >= 0.0 && self.noise < rail) {
            return Err((
                "noise",
                format!("0 to {rail} counts (the ADC's range), got {:e}", self.noise),
            ));
        }
        let on_plate = |v: &f64| v.is_finite() && v.abs() <= 0.5;
        if let Some(v) = self.x.iter().chain(&self.y).find(|v| !on_plate(v)) {
            return Err((
                "x/y",
                format!("cell positions within 0.5 m of the plate's centre, got {v:e}"),
            ));
        }
        if let Some(v) = [self.mount_x, self.mount_y].iter().find(|v| !on_plate(v)) {
            return Err((
                "mount_x/mount_y",
                format!("the rig's mount within 0.5 m of the plate's centre, got {v:e}"),
            ));
        }
        if spread_matrix(&self.x, &self.y).is_none() {
            return Err(("x/y", "cells not all on one line".to_owned()));
        }
        Ok(())
    }
}

/// The least-norm map from (total force, moment about y, moment about x) to
/// the four cell forces, or `None` when the cells are collinear.
fn spread_matrix(x: &[f64; CELL_COUNT], y: &[f64; CELL_COUNT]) -> Option<Matrix4x3<f64>> {
    let a = Matrix3x4::from_rows(&[
        Vector4::repeat(1.0).transpose(),
        Vector4::from(*x).transpose(),
        Vector4::from(*y).transpose(),
    ]);
    let gram: Matrix3<f64> = a * a.transpose();
    let inverse = gram.try_inverse()?;
    // Collinear cells leave the Gram matrix singular to rounding.
    if gram.determinant().abs() < 1e-18 {
        return None;
    }
    Some(a.transpose() * inverse)
}

/// The four cells as the simulation holds them.
#[derive(Debug, Clone)]
pub struct CellArray {
    config: CellsConfig,
    spread: Matrix4x3<f64>,
    rail: f64,
}

impl CellArray {
    /// Cells from a validated configuration.
    ///
    /// # Panics
    /// If the configuration did not pass [`CellsConfig::validate`].
    pub fn new(config: CellsConfig) -> Self {
        let spread = spread_matrix(&config.x, &config.y).expect("validated cell geometry");
        let rail = f64::from(1u32 << (config.adc_bits - 1));
        Self {
            config,
            spread,
            rail,
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &CellsConfig {
        &self.config
    }

    /// How a vertical load `force` (N, downwards) at the rig-frame point
    /// `zmp_x` (the rig's y being 0) spreads over the four cells, N each.
    pub fn spread(&self, force: f64, zmp_x: f64) -> [f64; CELL_COUNT] {
        self.spread_at(force, self.config.mount_x + zmp_x, self.config.mount_y)
    }

    /// How a vertical load `force` (N) at plate point `(x, y)` spreads over
    /// the four cells, N each.
    pub fn spread_at(&self, force: f64, x: f64, y: f64) -> [f64; CELL_COUNT] {
        let f = self.spread * Vector3::new(force, force * x, force * y);
        [f[0], f[1], f[2], f[3]]
    }

    /// The ADC readings for the given cell forces: offset, gain, noise,
    /// rounding and saturation at the rails.
    pub fn read(&self, forces: &[f64; CELL_COUNT], rng: &mut impl Rng) -> [i32; CELL_COUNT] {
        let mut raw = [0; CELL_COUNT];
        for (i, r) in raw.iter_mut().enumerate() {
            let noise: f64 = StandardNormal.sample(rng);
            let counts =
                self.config.offset[i] + forces[i] / self.config.gain[i] + self.config.noise * noise;
            *r = counts.round().clamp(-self.rail, self.rail - 1.0) as i32;
        }
        raw
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn spread_balances_force_and_moments() {
        let cells = CellArray::new(CellsConfig {
            mount_x: 0.004,
            mount_y: -0.002,
            ..CellsConfig::default()
        });
        let f = cells.spread(2.75, 0.01);
        let c = cells.config();
        let total: f64 = f.iter().sum();
        let mx: f64 = f.iter().zip(&c.x).map(|(f, x)| f * x).sum();
        let my: f64 = f.iter().zip(&c.y).map(|(f, y)| f * y).sum();
        assert!((total - 2.75).abs() < 1e-12);
        assert!((mx / total - 0.014).abs() < 1e-12);
        assert!((my / total + 0.002).abs() < 1e-12);
    }

    #[test]
    fn readings_saturate_at_the_adc_rails() {
        let cells = CellArray::new(CellsConfig {
            noise: 0.0,
            adc_bits: 12,
            ..CellsConfig::default()
        });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let raw = cells.read(&[100.0, -100.0, 0.0, 0.0], &mut rng);
        assert_eq!(raw[0], 2047);
        assert_eq!(raw[1], -2048);
        assert_eq!(raw[2], 17);
    }

    #[test]
    fn collinear_cells_are_refused() {
        let config = CellsConfig {
            y: [0.0; CELL_COUNT],
            ..CellsConfig::default()
        };
        assert_eq!(
            config.validate(),
            Err(("x/y", "cells not all on one line".to_owned()))
        );
    }
}
