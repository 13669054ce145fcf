//! From the four identified combinations to the `[model]` the controllers
//! use, and the TOML fragment daqd loads.
//!
//! A record of `v` and `q` fixes `I Ra/ka`, `m2 g l Ra/ka`, `fc Ra/ka` and
//! `kb + fv Ra/ka`, not the torque scale `ka/Ra`. That comes either from
//! the load cells ([`super::scale`], `--scale cells`, the default) or from
//! the configured `m2` and `l` (`--scale configured`: what a balance and a
//! ruler measure). `l`, `height`, `a`, `b`, `c`, `g` and `ra` are always
//! kept as configured (no experiment without a current sensor separates
//! `Ra` from `ka`), and
//!
//! ```text
//! ka   = Ra (ka/Ra)
//! izz  = (I Ra/ka) (ka/Ra) - m2 l^2
//! kb   = kb + fv Ra/ka                 (viscous friction in with the back EMF)
//! with --scale cells:       m2 = (m2 g l Ra/ka) (ka/Ra) / (g l),  m1 = sum(F) / g - m2
//! with --scale configured:  ka/Ra = m2 g l / (m2 g l Ra/ka), m1 and m2 kept
//! ```
//!
//! so that the voltage law (Eq. 14), the observer (Eq. 16-17) and the
//! operational controller (Eq. 23) see exactly the identified combinations:
//! Eq. 14 is `v = (I Ra/ka) (u / I) - (m2 g l Ra/ka) sin q + kb qd`, and
//! the observer and Eq. 23 work in `u / I`; the computed ZMP and the joint
//! controller's gains (N m/rad) also need the scale. `fc` has no key in
//! `[model]` (the observer estimates friction as part of `tau_fp`); the
//! fragment states it in a comment.

use daq_core::model::NominalModel;
use nalgebra::{SMatrix, SVector};

use super::fit::Fit;
use super::lumped::NAMES;
use super::scale::Scale;

/// Why the identified combinations make no `[model]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The identified inertia is below `m2 l^2`.
    #[error(
        "the identified inertia I = {inertia:.4e} kg m^2 is below m2 l^2 = {point:.4e} kg m^2: model.l (or, with --scale configured, model.m2) of the record's configuration is wrong for this rig"
    )]
    Inertia {
        /// I.
        inertia: f64,
        /// m2 l^2.
        point: f64,
    },
    /// The model is refused by daqd's own check.
    #[error("the identified model is refused by daqd's check: {0}")]
    Refused(String),
}

/// A parameter of the identified `[model]` with its standard uncertainty
/// (given the configured values it is derived with; a kept combination's
/// assumed uncertainty included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derived {
    /// The `[model]` key (`ka`), or a name (`fc`).
    pub key: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// The value.
    pub value: f64,
    /// Its standard uncertainty.
    pub sigma: f64,
}

/// The identified model and what it was derived from.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// The `[model]` to write.
    pub model: NominalModel,
    /// The torque scale from the cells (`None`: from the configured m2, l).
    pub scale: Option<Scale>,
    /// `ka`, `izz`, `kb`, `fc`, and with the cells' scale `m2` and `m1`,
    /// with their uncertainties.
    pub derived: Vec<Derived>,
}

const KEYS: [(&str, &str); 6] = [
    ("ka", "N m/A"),
    ("izz", "kg m^2"),
    ("kb", "V s/rad"),
    ("fc", "N m"),
    ("m2", "kg"),
    ("m1", "kg"),
];

/// `ka, izz, kb, fc, m2, m1` from `z = [four combinations, ka/Ra]` (the
/// last ignored without the cells' scale, `weight` then unused).
fn derive(base: &NominalModel, z: [f64; 5], cells: bool, weight: f64) -> [f64; 6] {
    let gain = if cells {
        z[4]
    } else {
        base.m2 * base.g * base.l / z[1]
    };
    let m2 = if cells {
        z[1] * gain / (base.g * base.l)
    } else {
        base.m2
    };
    let m1 = if cells { weight / base.g - m2 } else { base.m1 };
    [
        base.ra * gain,
        z[0] * gain - m2 * base.l * base.l,
        z[3],
        z[2] * gain,
        m2,
        m1,
    ]
}

/// The `[model]` that reproduces `fit`'s combinations with the torque
/// scale `scale` (`None`: the configured m2 and l), the rest of `base`
/// kept.
pub fn identified_model(
    base: &NominalModel,
    fit: &Fit,
    scale: Option<Scale>,
) -> Result<Identified, ModelError> {
    let l = fit.lumped.to_array();
    let cells = scale.is_some();
    let (gain, gain_sigma, weight) = scale.map_or((0.0, 0.0, 0.0), |s| (s.gain, s.sigma, s.weight));
    let z = [l[0], l[1], l[2], l[3], gain];
    let values = derive(base, z, cells, weight);
    let point = values[4] * base.l * base.l;
    if values[1] <= 0.0 {
        return Err(ModelError::Inertia {
            inertia: values[1] + point,
            point,
        });
    }
    let model = NominalModel {
        ka: values[0],
        izz: values[1],
        kb: values[2],
        m2: values[4],
        m1: values[5],
        ..*base
    };
    model
        .validate()
        .map_err(|e| ModelError::Refused(e.to_string()))?;
    // First-order propagation: the combinations' covariance and the
    // scale's (independent: the cells' noise is not the encoder's).
    let mut cov = SMatrix::<f64, 5, 5>::zeros();
    cov.fixed_view_mut::<4, 4>(0, 0).copy_from(&fit.covariance);
    cov[(4, 4)] = gain_sigma * gain_sigma;
    let mut jac = SMatrix::<f64, 6, 5>::zeros();
    for j in 0..5 {
        let h = 1e-7 * z[j].abs().max(1e-9);
        let mut up = z;
        up[j] += h;
        let moved = derive(base, up, cells, weight);
        for i in 0..6 {
            jac[(i, j)] = (moved[i] - values[i]) / h;
        }
    }
    let out = jac * cov * jac.transpose();
    let sigma = SVector::<f64, 6>::from_fn(|i, _| out[(i, i)].max(0.0).sqrt());
    let shown = if cells { 6 } else { 4 };
    let derived = (0..shown)
        .map(|i| Derived {
            key: KEYS[i].0,
            unit: KEYS[i].1,
            value: values[i],
            sigma: sigma[i],
        })
        .collect();
    Ok(Identified {
        model,
        scale,
        derived,
    })
}

/// The `[model]` fragment: every key, the identified ones marked, the
/// combinations with their uncertainties and the fit's figures in comments.
pub fn fragment(source: &str, fit: &Fit, id: &Identified) -> String {
    let m = &id.model;
    let mut out = format!(
        "# [model] identified by daq-ident from {source}\n\
         # (docs/identification.md). Output-error fit of Eq. 12 over {} ticks in {} segments,\n\
         # RMS residual {:.3e} rad ({:.2} encoder counts).\n\
         # Identified (value, standard uncertainty):\n",
        fit.residuals,
        fit.segments.len(),
        fit.rms_rad,
        fit.rms_rad / (std::f64::consts::TAU / 4000.0)
    );
    for (i, (name, unit)) in NAMES.iter().enumerate() {
        let value = fit.lumped.to_array()[i];
        out += &if fit.kept[i] {
            format!(
                "#   {name:<14} = {value:.6e} +- {:.2e} {unit} (kept as configured: --keep; taken as known to {:.0} %)\n",
                fit.sigma_with_kept[i],
                100.0 * super::fit::KEPT_RELATIVE_SIGMA
            )
        } else {
            format!(
                "#   {name:<14} = {value:.6e} +- {:.2e} {unit} (+- {:.2e} with what is kept)\n",
                fit.sigma[i], fit.sigma_with_kept[i]
            )
        };
    }
    out += &match &id.scale {
        Some(s) => format!(
            "#   ka/Ra = {:.6e} +- {:.2e} N m/V from the load cells' moment over {} ticks (as good as their calibration)\n\
             # Kept as configured: l, height, a, b, c, g, ra.\n",
            s.gain, s.sigma, s.ticks
        ),
        None => "# Kept as configured (the torque scale from m2 and l): m1, m2, l, height, a, b, c, g, ra.\n".to_owned(),
    };
    for d in &id.derived {
        let note = match d.key {
            "fc" => " (no [model] key: the observer estimates friction)",
            "kb" => " (kb + fv Ra/ka: viscous friction with the back EMF)",
            _ => "",
        };
        out += &format!(
            "#   {} = {:.6e} +- {:.2e} {}{note}\n",
            d.key, d.value, d.sigma, d.unit
        );
    }
    out += &format!(
        "[model]\nm1 = {:e}\nm2 = {:e}\nizz = {:e}\ng = {:e}\nl = {:e}\nheight = {:e}\na = {:e}\nb = {:e}\nc = {:e}\nra = {:e}\nka = {:e}\nkb = {:e}\n",
        m.m1, m.m2, m.izz, m.g, m.l, m.height, m.a, m.b, m.c, m.ra, m.ka, m.kb
    );
    out
}
