//! A panel's y axis: the span it shows and how its tick labels are
//! written, so that a flat signal (or one whose range is far smaller than
//! its magnitude) still gets an axis whose labels all differ.

use plotters::coord::ranged1d::{BoldPoints, Ranged};
use plotters::coord::types::RangedCoordf64;

/// The least half-span of an axis, as a fraction of its values'
/// magnitude: a signal flat at 101.3 is shown on 101.2 to 101.4, not on a
/// span so thin that its labels need nine digits to differ.
pub const MIN_RELATIVE_HALF_SPAN: f64 = 1e-3;

/// Tick labels on a panel's y axis (a hint: the ticks are round numbers,
/// at most this many).
pub const Y_LABELS: usize = 8;

/// The most decimals a tick label gets.
const MAX_DECIMALS: usize = 12;

/// The span the values of `all` are shown on: their range padded by 8 %,
/// and at least `floor` and [`MIN_RELATIVE_HALF_SPAN`] of their magnitude
/// either side (a flat signal sits in the middle of its panel). Without a
/// finite value, `-floor..floor`.
pub fn value_range(all: &[&[(f64, f64)]], floor: f64) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for (_, v) in all.iter().flat_map(|s| s.iter()) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (-floor, floor);
    }
    let magnitude = lo.abs().max(hi.abs());
    let pad = ((hi - lo) * 0.08)
        .max(floor)
        .max(magnitude * MIN_RELATIVE_HALF_SPAN);
    (lo - pad, hi + pad)
}

/// The tick values plotters labels on `lo..hi` with [`Y_LABELS`] as its
/// hint (the mesh's bold lines).
pub fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    RangedCoordf64::from(lo..hi).key_points(BoldPoints(Y_LABELS))
}

/// `v` with `decimals` decimals; a value that rounds to zero is "0", never
/// "-0".
pub fn tick_label(v: f64, decimals: usize) -> String {
    let text = format!("{v:.decimals$}");
    match text.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_owned(),
        _ => text,
    }
}

/// The fewest decimals with which every tick of `ticks` reads apart from
/// its neighbours (at most 12).
pub fn tick_decimals(ticks: &[f64]) -> usize {
    (0..=MAX_DECIMALS)
        .find(|&d| {
            let labels: Vec<String> = ticks.iter().map(|v| tick_label(*v, d)).collect();
            labels.windows(2).all(|w| w[0] != w[1])
        })
        .unwrap_or(MAX_DECIMALS)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The labels a series of `values` gets on its panel's y axis.
    fn labels_of(values: &[f64], floor: f64) -> Vec<String> {
        let points: Vec<(f64, f64)> = values.iter().map(|v| (0.0, *v)).collect();
        let (lo, hi) = value_range(&[&points], floor);
        let ticks = ticks(lo, hi);
        let d = tick_decimals(&ticks);
        ticks.iter().map(|v| tick_label(*v, d)).collect()
    }

    #[test]
    fn a_flat_series_gets_y_labels_that_all_differ() {
        // Flat, or nearly (a range far below the magnitude), at magnitudes
        // from none to ten thousand, with the panels' floor.
        let flats: [&[f64]; 8] = [
            &[0.0, 0.0, 0.0],
            &[0.5; 4],
            &[-3.2, -3.2],
            &[101.3, 101.3 + 1e-9, 101.3 - 1e-9],
            &[2.0, 2.0 + 1e-12],
            &[1e4, 1e4 + 1e-3],
            &[-0.000_123, -0.000_123],
            &[24.0, 24.0],
        ];
        for values in flats {
            let labels = labels_of(values, 1e-3);
            assert!(labels.len() >= 3, "{values:?}: {labels:?}");
            let mut sorted = labels.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), labels.len(), "{values:?}: {labels:?}");
            assert!(
                labels.iter().all(|l| l.len() <= 9),
                "{values:?}: labels that fit the axis: {labels:?}"
            );
        }
    }

    #[test]
    fn a_series_that_moves_keeps_its_own_range_and_round_labels() {
        let points = [(0.0, -9.45), (1.0, 2.0)];
        let (lo, hi) = value_range(&[&points], 1e-3);
        assert!(
            lo < -9.45 && lo > -11.0 && hi > 2.0 && hi < 3.0,
            "{lo} {hi}"
        );
        let ticks = ticks(lo, hi);
        let d = tick_decimals(&ticks);
        assert_eq!(d, 0, "{ticks:?}");
        assert_eq!(tick_label(-1e-17, 3), "0.000");
    }
}
