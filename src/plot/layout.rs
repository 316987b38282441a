//! Pure layout choices for a plot: the padded ranges of a linear or log
//! axis, and where the legend goes so that it covers no data.
//!
//! Coordinates here are normalised to the plotting area: (0, 0) is the
//! lower left corner, (1, 1) the upper right.

/// The fraction of the span added on each side of the data.
const PAD: f64 = 0.04;

/// The padded range of a linear axis over `lo..=hi` (the data's extremes);
/// `(0, 1)` when there are no finite data.
pub(crate) fn linear_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) {
        return (0.0, 1.0);
    }
    let w = (hi - lo).abs().max(1e-12);
    (lo - PAD * w, hi + PAD * w)
}

/// The padded range of a log axis over the positive `lo..=hi`: the same
/// fraction of the span, taken in decades, so the extreme points sit off
/// the frame; one decade around a single value. `None` when `lo` is not a
/// positive finite number (a log axis cannot show it).
pub(crate) fn log_range(lo: f64, hi: f64) -> Option<(f64, f64)> {
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) {
        return None;
    }
    let (a, b) = (lo.log10(), hi.log10());
    let span = b - a;
    let pad = if span > 0.0 { PAD * span } else { 0.5 };
    Some((10f64.powf(a - pad), 10f64.powf(b + pad)))
}

/// The nine places plotters can put a legend; the order is the order of
/// preference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Corner {
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
    MiddleRight,
    MiddleLeft,
    UpperMiddle,
    LowerMiddle,
}

impl Corner {
    const ALL: [Corner; 8] = [
        Corner::UpperLeft,
        Corner::UpperRight,
        Corner::LowerLeft,
        Corner::LowerRight,
        Corner::MiddleRight,
        Corner::MiddleLeft,
        Corner::UpperMiddle,
        Corner::LowerMiddle,
    ];

    /// The legend's box `(x0, y0, x1, y1)` in normalised coordinates, for
    /// a box of `size` placed `inset` from the frame (as plotters does).
    fn rect(self, size: (f64, f64), inset: (f64, f64)) -> (f64, f64, f64, f64) {
        let (w, h) = size;
        let (mx, my) = inset;
        let x0 = match self {
            Corner::UpperLeft | Corner::LowerLeft | Corner::MiddleLeft => mx,
            Corner::UpperRight | Corner::LowerRight | Corner::MiddleRight => 1.0 - mx - w,
            Corner::UpperMiddle | Corner::LowerMiddle => (1.0 - w) / 2.0,
        };
        let y0 = match self {
            Corner::UpperLeft | Corner::UpperRight | Corner::UpperMiddle => 1.0 - my - h,
            Corner::LowerLeft | Corner::LowerRight | Corner::LowerMiddle => my,
            Corner::MiddleLeft | Corner::MiddleRight => (1.0 - h) / 2.0,
        };
        (x0, y0, x0 + w, y0 + h)
    }
}

/// Where the legend goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LegendSpot {
    pub(crate) corner: Corner,
    /// The fraction of the y span to add above the data (0 when a corner
    /// was free) so the legend sits in empty space.
    pub(crate) headroom: f64,
}

/// Choose the legend's place: the first corner (in [`Corner`]'s order)
/// whose box holds none of the `ink` (the data, normalised), else the
/// upper left with enough room added above the data that the box is free;
/// when the box is taller than half the plot (headroom would squash the
/// data), the corner covering the fewest points. `size` and `inset` are
/// fractions of the plotting area; `can_grow` is false when the y range
/// is fixed.
pub(crate) fn place_legend(
    ink: &[(f64, f64)],
    size: (f64, f64),
    inset: (f64, f64),
    can_grow: bool,
) -> LegendSpot {
    let covered = |c: Corner| {
        let (x0, y0, x1, y1) = c.rect(size, inset);
        ink.iter()
            .filter(|&&(x, y)| x >= x0 && x <= x1 && y >= y0 && y <= y1)
            .count()
    };
    if let Some(&corner) = Corner::ALL.iter().find(|&&c| covered(c) == 0) {
        return LegendSpot {
            corner,
            headroom: 0.0,
        };
    }
    // The band the legend needs at the top, with a gap of one inset below it.
    let band = size.1 + 2.0 * inset.1;
    if can_grow && band <= 0.5 {
        let top = ink.iter().map(|p| p.1).fold(0.0f64, f64::max);
        // After scaling y by 1 / (1 + headroom), `top` must sit below the band.
        let headroom = (top / (1.0 - band) - 1.0).max(0.0);
        return LegendSpot {
            corner: Corner::UpperLeft,
            headroom,
        };
    }
    let corner = Corner::ALL
        .iter()
        .copied()
        .min_by_key(|&c| covered(c))
        .unwrap_or(Corner::UpperLeft);
    LegendSpot {
        corner,
        headroom: 0.0,
    }
}

/// Points along the polyline `pts` (normalised) at most `step` apart, so
/// that a line crossing a legend box without a vertex inside still counts.
pub(crate) fn trace(pts: &[(f64, f64)], step: f64, into: &mut Vec<(f64, f64)>) {
    if let Some(&first) = pts.first() {
        into.push(first);
    }
    for w in pts.windows(2) {
        let ((ax, ay), (bx, by)) = (w[0], w[1]);
        let len = ((bx - ax).powi(2) + (by - ay).powi(2)).sqrt();
        let n = ((len / step).ceil() as usize).clamp(1, 10_000);
        for i in 1..=n {
            let t = i as f64 / n as f64;
            into.push((ax + t * (bx - ax), ay + t * (by - ay)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const INSET: (f64, f64) = (0.01, 0.01);

    #[test]
    fn log_range_pads_in_decades_and_refuses_non_positive() {
        let (lo, hi) = log_range(1e-6, 1e-1).unwrap();
        // 5 decades, 4 % of them (0.2 decade) on each side.
        assert!((lo.log10() + 6.2).abs() < 1e-12, "{lo}");
        assert!((hi.log10() + 0.8).abs() < 1e-12, "{hi}");
        let (lo, hi) = log_range(5.0, 5.0).unwrap();
        assert!((lo - 5.0 / 10f64.sqrt()).abs() < 1e-12);
        assert!((hi - 5.0 * 10f64.sqrt()).abs() < 1e-12);
        assert_eq!(log_range(0.0, 1.0), None);
        assert_eq!(log_range(-1e-3, 1.0), None);
        assert_eq!(log_range(f64::INFINITY, f64::INFINITY), None);
    }

    #[test]
    fn linear_range_pads_four_percent() {
        assert_eq!(linear_range(0.0, 100.0), (-4.0, 104.0));
        assert_eq!(linear_range(f64::INFINITY, f64::NEG_INFINITY), (0.0, 1.0));
    }

    #[test]
    fn the_legend_avoids_the_corner_with_data() {
        // A line rising from the lower left to the upper left corner region.
        let mut ink = Vec::new();
        trace(&[(0.0, 0.0), (0.05, 1.0), (0.2, 1.0)], 0.01, &mut ink);
        let spot = place_legend(&ink, (0.3, 0.2), INSET, true);
        assert_eq!(spot.corner, Corner::UpperRight);
        assert_eq!(spot.headroom, 0.0);
    }

    #[test]
    fn a_segment_through_a_box_counts_even_without_a_vertex_in_it() {
        // A level line near the top with vertices only on the frame,
        // outside both upper boxes.
        let line = [(0.0, 0.9), (1.0, 0.9)];
        let mut ink = Vec::new();
        trace(&line, 0.01, &mut ink);
        let spot = place_legend(&ink, (0.3, 0.2), INSET, true);
        assert_eq!(spot.corner, Corner::LowerLeft);
        let spot = place_legend(&line, (0.3, 0.2), INSET, true);
        assert_eq!(spot.corner, Corner::UpperLeft);
    }

    #[test]
    fn with_every_corner_covered_room_is_added_above_the_data() {
        let ink: Vec<(f64, f64)> = (0..=20)
            .flat_map(|i| (0..=20).map(move |j| (i as f64 / 20.0, j as f64 / 20.0)))
            .collect();
        let size = (0.4, 0.2);
        let spot = place_legend(&ink, size, INSET, true);
        assert_eq!(spot.corner, Corner::UpperLeft);
        assert!(spot.headroom > 0.0);
        // Rescaled as the plot will be, no point is inside the box.
        let (x0, y0, x1, y1) = spot.corner.rect(size, INSET);
        let inside = ink
            .iter()
            .map(|&(x, y)| (x, y / (1.0 + spot.headroom)))
            .filter(|&(x, y)| x >= x0 && x <= x1 && y >= y0 && y <= y1)
            .count();
        assert_eq!(inside, 0);
        // A fixed y range cannot grow: the least covered corner instead.
        let spot = place_legend(&ink, size, INSET, false);
        assert_eq!(spot.headroom, 0.0);
    }
}
