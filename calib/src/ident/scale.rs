//! The torque scale from the load cells. A record of `v` and `q` fixes
//! Eq. 12 only up to a common factor of every torque; the cells under the
//! feet measure a torque in newton metres. With the rig on the plate and no
//! disturbance the moment of their forces about the axis's foot is
//! (NOTES Eq. 6, 8)
//!
//! ```text
//! p_xm sum(F) = tau_m - fm - R_H (a + b)
//!             = (ka/Ra) [ (I Ra/ka) qdd - (m2 g l Ra/ka)/g (g sin q + (a + b)(sin q qd^2 - cos q qdd)) ]
//! ```
//!
//! so, with `qdd`, `qd` and `q` from the fitted model's own simulation of
//! each segment (noise-free: the encoder's error does not enter the
//! regressor) and `a + b` as configured, a straight line through the
//! moment gives `ka/Ra` in N m/V, and with it `I`, `m2 l`, `fc` and `ka`
//! absolutely. Its accuracy is the cells' calibration's (daq-calib), not
//! the fit's: a gain 1 % off moves it 1 %.

use daq_core::model::NominalModel;

use super::data::Excited;
use super::fit::Fit;
use super::simulate::{acceleration_at, simulate_states};

/// The least share of the excited ticks with a valid measured ZMP.
pub const MIN_VALID_SHARE: f64 = 0.5;

/// The torque scale and what it was found from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// `ka/Ra`, N m/V.
    pub gain: f64,
    /// Its standard uncertainty (the cells' noise), N m/V.
    pub sigma: f64,
    /// The moment's offset (the mount point's error), N m.
    pub offset: f64,
    /// The cells' mean total force, N: `(m1 + m2) g`.
    pub weight: f64,
    /// Ticks used.
    pub ticks: usize,
    /// RMS of the moment's residual, N m.
    pub rms: f64,
}

/// Why the cells give no scale.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScaleError {
    /// Too few ticks with a valid measured ZMP.
    #[error(
        "the measured ZMP is valid on only {valid} of the {ticks} excited ticks (the rig off the plate, or the cells unwired): the torque scale cannot come from the cells; --scale configured keeps model.m2 and model.l"
    )]
    NoCells {
        /// Ticks with a valid measured ZMP.
        valid: usize,
        /// Excited ticks.
        ticks: usize,
    },
    /// The moment does not move with the model's torque.
    #[error(
        "the cells' moment does not follow the identified torque (no spread in it): the torque scale cannot come from the cells; --scale configured keeps model.m2 and model.l"
    )]
    Flat,
}

/// The straight line `moment = gain x + offset` through the fitted model's
/// torque `x` (in volts) along every segment of `fit`.
pub fn torque_scale(data: &Excited, fit: &Fit, base: &NominalModel) -> Result<Scale, ScaleError> {
    let p = fit.lumped;
    let (ab, g) = (base.a + base.b, base.g);
    let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy, mut sw) =
        (0usize, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut states = Vec::new();
    for seg in &fit.segments {
        let st = &data.stretches[seg.stretch];
        let range = seg.start..seg.start + seg.len;
        states.resize(seg.len, (0.0, 0.0));
        simulate_states(&p, seg.x0, &st.v[range.clone()], data.dt, &mut states);
        for (k, &(q, qd)) in range.zip(&states) {
            let y = st.moment[k];
            if k == 0 || !y.is_finite() {
                continue;
            }
            // The cells read with the previous tick's voltage still held.
            let qdd = acceleration_at(&p, st.v[k - 1], (q, qd));
            let (sin, cos) = q.sin_cos();
            let x = p.inertia * qdd - p.gravity / g * (g * sin + ab * (sin * qd * qd - cos * qdd));
            n += 1;
            (sx, sy, sxx, sxy, syy) = (sx + x, sy + y, sxx + x * x, sxy + x * y, syy + y * y);
            sw += st.weight[k];
        }
    }
    let ticks = data.ticks();
    if (n as f64) < MIN_VALID_SHARE * ticks as f64 || n < 3 {
        return Err(ScaleError::NoCells { valid: n, ticks });
    }
    let nf = n as f64;
    let spread = nf * sxx - sx * sx;
    if spread <= 0.0 {
        return Err(ScaleError::Flat);
    }
    let gain = (nf * sxy - sx * sy) / spread;
    let offset = (sy - gain * sx) / nf;
    let ssr = syy - 2.0 * gain * sxy - 2.0 * offset * sy
        + gain * gain * sxx
        + 2.0 * gain * offset * sx
        + nf * offset * offset;
    let variance = ssr.max(0.0) / (nf - 2.0);
    Ok(Scale {
        gain,
        sigma: (variance * nf / spread).sqrt(),
        offset,
        weight: sw / nf,
        ticks: n,
        rms: variance.sqrt(),
    })
}
