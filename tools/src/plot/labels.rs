//! Where the labels of the marks on the time axis go: each starts at its
//! mark's line, in the highest row where its box touches no other label
//! and no obstacle (the legend), so that marks close in time (arming, then
//! balancing 0.2 s later; two commands within a quarter second) are
//! staggered instead of written over each other.

/// A box in pixels: `x0..x1` by `y0..y1` (y grows downwards).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    /// Left edge.
    pub x0: i32,
    /// Top edge.
    pub y0: i32,
    /// Right edge (excluded).
    pub x1: i32,
    /// Bottom edge (excluded).
    pub y1: i32,
}

impl Rect {
    /// Whether the two boxes share a pixel.
    pub fn overlaps(&self, other: &Rect) -> bool {
        self.x0 < other.x1 && other.x0 < self.x1 && self.y0 < other.y1 && other.y0 < self.y1
    }
}

/// Pixels between a label and its line, and between two rows.
pub const GAP: i32 = 3;

/// Rows of labels at most, from the top of the panel down.
pub const MAX_ROWS: i32 = 6;

/// The boxes of labels of `sizes` (width, height in pixels) at the lines
/// `xs`, inside `area` and clear of `obstacles`: a label starts at its line
/// and is moved down a row while it would overlap a label placed before it
/// or an obstacle; one too close to the right edge ends at its line
/// instead. A label that finds no free row in [`MAX_ROWS`] is left out
/// (`None`; its line is still drawn). No two boxes returned overlap.
pub fn layout(
    xs: &[i32],
    sizes: &[(i32, i32)],
    area: Rect,
    obstacles: &[Rect],
) -> Vec<Option<Rect>> {
    let mut placed: Vec<Rect> = Vec::with_capacity(xs.len());
    xs.iter()
        .zip(sizes)
        .map(|(&x, &(w, h))| {
            let (x0, x1) = if x + GAP + w <= area.x1 {
                (x + GAP, x + GAP + w)
            } else {
                (x - GAP - w, x - GAP)
            };
            let found = (0..MAX_ROWS)
                .map(|row| {
                    let y0 = area.y0 + GAP + row * (h + GAP);
                    Rect {
                        x0,
                        y0,
                        x1,
                        y1: y0 + h,
                    }
                })
                .take_while(|r| r.y1 <= area.y1 && r.x0 >= area.x0)
                .find(|r| !placed.iter().chain(obstacles).any(|o| o.overlaps(r)));
            placed.extend(found);
            found
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const AREA: Rect = Rect {
        x0: 70,
        y0: 40,
        x1: 1190,
        y1: 300,
    };

    fn assert_apart(boxes: &[Rect]) {
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[i + 1..] {
                assert!(!a.overlaps(b), "{a:?} overlaps {b:?}");
            }
        }
    }

    #[test]
    fn labels_of_marks_close_in_time_do_not_overlap() {
        // 15 s over 1120 px: marks 0.25 s apart are 18 px apart, their
        // labels 60-140 px wide: commands in a burst, then two near the
        // right edge, under a legend.
        let px = |t: f64| AREA.x0 + (t / 15.0 * 1120.0) as i32;
        let times = [0.0, 0.2, 0.25, 0.5, 0.6, 0.7, 7.0, 7.1, 14.8, 14.9, 15.0];
        let xs: Vec<i32> = times.iter().map(|t| px(*t)).collect();
        let sizes: Vec<(i32, i32)> = (0..xs.len())
            .map(|i| (60 + (i as i32 * 37) % 80, 16))
            .collect();
        let legend = Rect {
            x0: 1000,
            y0: 45,
            x1: 1185,
            y1: 100,
        };
        let boxes = layout(&xs, &sizes, AREA, &[legend]);
        let placed: Vec<Rect> = boxes.iter().flatten().copied().collect();
        assert_eq!(placed.len(), xs.len(), "every label found a row: {boxes:?}");
        assert_apart(&placed);
        for (b, x) in placed.iter().zip(&xs) {
            assert!(!b.overlaps(&legend), "{b:?} under the legend");
            assert!(
                b.x0 >= AREA.x0 && b.x1 <= AREA.x1 && b.y1 <= AREA.y1,
                "{b:?}"
            );
            assert!(
                b.x0 == x + GAP || b.x1 == x - GAP,
                "{b:?} beside its line {x}"
            );
        }
    }

    #[test]
    fn labels_beyond_the_rows_are_left_out_never_overlapped() {
        // Forty marks at one instant: six rows, the rest unlabelled.
        let xs = vec![500; 40];
        let sizes = vec![(90, 16); 40];
        let boxes = layout(&xs, &sizes, AREA, &[]);
        let placed: Vec<Rect> = boxes.iter().flatten().copied().collect();
        assert_eq!(placed.len(), MAX_ROWS as usize);
        assert_apart(&placed);
    }
}
