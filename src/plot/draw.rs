//! Drawing a [`Plot`] on any plotters backend: ranges, legend place,
//! reference lines under the data, data series, theory curves on top.

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::element::{DashedPathElement, MultiLineText};
use plotters::prelude::*;

use super::layout::{self, Corner, place_legend, trace};
use super::{Plot, Series, Style};

/// A pixel position on the backend, as plotters' elements take it.
type BackendCoord = (i32, i32);
/// A point in data coordinates.
type Point = (f64, f64);

const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(90, 90, 90),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Reference lines: colour, dash and gap (px), one style each in turn.
const REFS: [(RGBColor, u32, u32); 4] = [
    (RGBColor(40, 40, 40), 7, 4),
    (RGBColor(40, 40, 40), 2, 3),
    (RGBColor(150, 80, 20), 14, 4),
    (RGBColor(20, 100, 150), 4, 2),
];

/// The theory curve's dash and gap (px).
const THEORY_DASH: (u32, u32) = (10, 5);

const BAND: RGBColor = RGBColor(44, 160, 44);

#[derive(Clone, Copy)]
enum Shape {
    Circle,
    Square,
    Triangle,
    Diamond,
    Cross,
}

const SHAPES: [Shape; 5] = [
    Shape::Circle,
    Shape::Square,
    Shape::Triangle,
    Shape::Diamond,
    Shape::Cross,
];

/// The outline of a marker of `shape` and radius `r` px around (0, 0),
/// and whether it encloses an area (a cross is strokes only).
fn outline(shape: Shape, r: i32) -> (Vec<BackendCoord>, bool) {
    let rf = f64::from(r);
    match shape {
        Shape::Circle => (
            (0..16)
                .map(|k| {
                    let t = std::f64::consts::TAU * f64::from(k) / 16.0;
                    ((rf * t.cos()).round() as i32, (rf * t.sin()).round() as i32)
                })
                .collect(),
            true,
        ),
        Shape::Square => (vec![(-r, -r), (r, -r), (r, r), (-r, r)], true),
        Shape::Triangle => {
            let (h, w) = (r + 1, ((rf + 1.0) * 0.87).round() as i32);
            (vec![(0, -h), (w, h / 2 + 1), (-w, h / 2 + 1)], true)
        }
        Shape::Diamond => (vec![(0, -r - 1), (r + 1, 0), (0, r + 1), (-r - 1, 0)], true),
        Shape::Cross => (vec![(-r, -r), (r, r), (0, 0), (-r, r), (r, -r)], false),
    }
}

/// `pts` of an outline closed into a ring.
fn ring(mut pts: Vec<BackendCoord>) -> Vec<BackendCoord> {
    if let Some(&first) = pts.first() {
        pts.push(first);
    }
    pts
}

/// Draw markers at `pts` with a legend entry `label` (a short line through
/// the marker when `line`): filled shapes as polygons, hollow ones and
/// crosses as 2 px outlines.
#[allow(clippy::too_many_arguments)]
fn draw_markers<'a, DB, X>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, RangedCoordf64>>,
    pts: &[(f64, f64)],
    shape: Shape,
    r: i32,
    c: RGBColor,
    filled: bool,
    label: &str,
    line: bool,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64>,
{
    let (shape_pts, area) = outline(shape, r);
    // In the legend: a stub of line (when `line`) and the marker on it.
    let (dx, w) = if line { (10, 20) } else { (8, 0) };
    let shifted = |v: &[BackendCoord]| v.iter().map(|&(a, b)| (a + dx, b)).collect::<Vec<_>>();
    let stub = move || PathElement::new(vec![(0, 0), (w, 0)], c.stroke_width(2));
    if filled && area {
        let key = shifted(&shape_pts);
        let v = shape_pts;
        let anno = chart.draw_series(
            pts.iter()
                .map(|&p| EmptyElement::at(p) + Polygon::new(v.clone(), c.filled())),
        )?;
        anno.label(label).legend(move |at| {
            EmptyElement::at(at) + stub() + Polygon::new(key.clone(), c.filled())
        });
    } else {
        let v = if area { ring(shape_pts) } else { shape_pts };
        let key = shifted(&v);
        let anno =
            chart
                .draw_series(pts.iter().map(|&p| {
                    EmptyElement::at(p) + PathElement::new(v.clone(), c.stroke_width(2))
                }))?;
        anno.label(label).legend(move |at| {
            EmptyElement::at(at) + stub() + PathElement::new(key.clone(), c.stroke_width(2))
        });
    }
    Ok(())
}

/// How data series `i` (theory curves not counted) is drawn: colour,
/// marker shape and whether the marker is filled. Shapes and fills differ
/// between neighbours, so a hollow marker drawn over a filled one of
/// another series leaves both visible.
fn look(i: usize) -> (RGBColor, Shape, bool) {
    (
        COLORS[i % COLORS.len()],
        SHAPES[i % SHAPES.len()],
        i.is_multiple_of(2),
    )
}

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

impl Plot {
    /// Whether `x` can be drawn on this plot's x axis.
    fn x_ok(&self, x: f64) -> bool {
        x.is_finite() && (!self.log_x || x > 0.0)
    }

    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
        let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
        for s in &self.series {
            for &(x, y) in &s.points {
                if self.x_ok(x) && y.is_finite() {
                    xs = (xs.0.min(x), xs.1.max(x));
                    ys = (ys.0.min(y), ys.1.max(y));
                }
            }
            for &(x, lo, hi) in &s.errors {
                if self.x_ok(x) && lo.is_finite() && hi.is_finite() {
                    ys = (ys.0.min(lo), ys.1.max(hi));
                }
            }
        }
        for (y, _) in &self.hlines {
            ys = (ys.0.min(*y), ys.1.max(*y));
        }
        let x = self.x_range.unwrap_or_else(|| {
            if self.log_x {
                layout::log_range(xs.0, xs.1).unwrap_or((0.1, 10.0))
            } else {
                layout::linear_range(xs.0, xs.1)
            }
        });
        let y = self
            .y_range
            .unwrap_or_else(|| layout::linear_range(ys.0, ys.1));
        (x, y)
    }

    /// Everything the legend must not cover, normalised to the plotting
    /// area for the ranges `x` and `y`: the data, error bars and theory
    /// curves (lines traced between their points) and horizontal reference
    /// lines. Vertical reference lines span the plot and cannot be avoided.
    fn ink(&self, x: (f64, f64), y: (f64, f64)) -> Vec<(f64, f64)> {
        let tx = |v: f64| if self.log_x { v.log10() } else { v };
        let (ax, bx) = (tx(x.0), tx(x.1));
        let norm = |(px, py): (f64, f64)| ((tx(px) - ax) / (bx - ax), (py - y.0) / (y.1 - y.0));
        let mut ink = Vec::new();
        for s in &self.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|p| finite(p) && self.x_ok(p.0))
                .map(norm)
                .collect();
            if s.style == Style::Points {
                ink.extend(pts);
            } else {
                trace(&pts, 0.005, &mut ink);
            }
            for &(ex, lo, hi) in &s.errors {
                if self.x_ok(ex) && lo.is_finite() && hi.is_finite() {
                    trace(&[norm((ex, lo)), norm((ex, hi))], 0.005, &mut ink);
                }
            }
        }
        for (h, _) in &self.hlines {
            trace(&[norm((x.0, *h)), norm((x.1, *h))], 0.005, &mut ink);
        }
        ink
    }

    /// The legend's labels, in the order they are drawn.
    fn legend_labels(&self) -> Vec<&str> {
        let mut v: Vec<&str> = self
            .series
            .iter()
            .filter(|s| s.style != Style::Theory)
            .chain(self.series.iter().filter(|s| s.style == Style::Theory))
            .map(|s| s.name.as_str())
            .collect();
        v.extend(
            self.hlines
                .iter()
                .chain(&self.vlines)
                .map(|(_, l)| l.as_str()),
        );
        v.extend(self.x_bands.iter().map(|b| b.2.as_str()));
        v.retain(|l| !l.is_empty());
        v
    }

    pub(super) fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {e:?}");
        root.fill(&WHITE).map_err(e)?;
        let area = root.titled(&self.title, ("sans-serif", 22)).map_err(e)?;
        // The chart below: margin 12 all round, 70 px of y labels, 42 of x labels.
        let (w, h) = area.dim_in_pixel();
        let (pw, ph) = ((w as f64 - 94.0).max(1.0), (h as f64 - 66.0).max(1.0));
        let ((x0, x1), (y0, mut y1)) = self.ranges();
        let labels = self.legend_labels();
        let mut corner = Corner::UpperLeft;
        if !labels.is_empty() {
            let font: TextStyle = ("sans-serif", 13).into();
            let mut text = MultiLineText::<_, &str>::new((0, 0), &font);
            for l in &labels {
                text.push_line(*l);
            }
            let (tw, th) = text
                .estimate_dimension()
                .map_err(|err| anyhow!("plot: legend text: {err:?}"))?;
            // plotters' box: 30 px of keys and 10 px margins; 6 px kept clear
            // round it so markers next to the box do not touch it.
            let (bw, bh) = (tw as f64 + 50.0 + 12.0, th as f64 + 20.0 + 12.0);
            let spot = place_legend(
                &self.ink((x0, x1), (y0, y1)),
                (bw / pw, bh / ph),
                (-1.0 / pw, -1.0 / ph),
                self.y_range.is_none(),
            );
            corner = spot.corner;
            y1 += spot.headroom * (y1 - y0);
        }
        let mut builder = ChartBuilder::on(&area);
        builder
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(70);
        if self.log_x {
            let chart = builder
                .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(e)?;
            self.draw_body(chart, corner, (x0, x1, y0, y1), Some(&log_label))?;
        } else {
            let chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
            self.draw_body(chart, corner, (x0, x1, y0, y1), None)?;
        }
        root.present().map_err(e)?;
        Ok(())
    }

    fn draw_body<'a, DB, X>(
        &self,
        mut chart: ChartContext<'a, DB, Cartesian2d<X, RangedCoordf64>>,
        corner: Corner,
        (x0, x1, y0, y1): (f64, f64, f64, f64),
        x_fmt: Option<&dyn Fn(&f64) -> String>,
    ) -> Result<()>
    where
        DB: DrawingBackend + 'a,
        DB::ErrorType: 'static,
        X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {e:?}");
        let mut mesh = chart.configure_mesh();
        mesh.x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14));
        if let Some(f) = x_fmt {
            mesh.x_label_formatter(f);
        }
        let y_fmt = self.y_fmt;
        if let Some(f) = &y_fmt {
            mesh.y_label_formatter(f);
        }
        mesh.draw().map_err(e)?;
        for (a, b, _) in &self.x_bands {
            let (a, b) = (a.min(*b).max(x0), a.max(*b).min(x1));
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, y0), (b, y1)],
                    BAND.mix(0.12).filled(),
                )))
                .map_err(e)?;
        }
        // Reference lines under the data; their legend entries come after.
        let refs: Vec<(Point, Point, &str)> = self
            .hlines
            .iter()
            .map(|(v, l)| ((x0, *v), (x1, *v), l.as_str()))
            .chain(
                self.vlines
                    .iter()
                    .map(|(v, l)| ((*v, y0), (*v, y1), l.as_str())),
            )
            .collect();
        for (k, (a, b, _)) in refs.iter().enumerate() {
            let (c, dash, gap) = REFS[k % REFS.len()];
            chart
                .draw_series(DashedLineSeries::new(
                    vec![*a, *b],
                    dash,
                    gap,
                    c.stroke_width(1),
                ))
                .map_err(e)?;
        }
        let data = self.series.iter().filter(|s| s.style != Style::Theory);
        for (i, s) in data.enumerate() {
            self.draw_series(&mut chart, i, s)?;
        }
        for s in self.series.iter().filter(|s| s.style == Style::Theory) {
            let pts: Vec<(f64, f64)> = self.drawable(s);
            let (dash, gap) = THEORY_DASH;
            chart
                .draw_series(DashedLineSeries::new(pts, dash, gap, BLACK.stroke_width(2)))
                .map_err(e)?
                .label(s.name.clone())
                .legend(move |(x, y)| {
                    DashedPathElement::new(vec![(x, y), (x + 20, y)], 6, 3, BLACK.stroke_width(2))
                });
        }
        for (k, (_, _, label)) in refs.iter().enumerate() {
            let (c, dash, gap) = REFS[k % REFS.len()];
            chart
                .draw_series(std::iter::empty::<EmptyElement<(f64, f64), DB>>())
                .map_err(e)?
                .label(label.to_string())
                .legend(move |(x, y)| {
                    DashedPathElement::new(
                        vec![(x, y), (x + 20, y)],
                        dash.min(8),
                        gap,
                        c.stroke_width(1),
                    )
                });
        }
        for (_, _, label) in self.x_bands.iter().filter(|b| !b.2.is_empty()) {
            chart
                .draw_series(std::iter::empty::<EmptyElement<(f64, f64), DB>>())
                .map_err(e)?
                .label(label.clone())
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 16, y + 5)], BAND.mix(0.3).filled())
                });
        }
        let font: TextStyle = ("sans-serif", 13).into();
        for (x, y, text) in &self.notes {
            if self.x_ok(*x) && y.is_finite() {
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at((*x, *y))
                            + Text::new(text.clone(), (8, -16), font.clone()),
                    ))
                    .map_err(e)?;
            }
        }
        if !self.legend_labels().is_empty() {
            chart
                .configure_series_labels()
                .position(position(corner))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.4))
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(e)?;
        }
        Ok(())
    }

    /// The points of `s` this plot's axes can show.
    fn drawable(&self, s: &Series) -> Vec<(f64, f64)> {
        s.points
            .iter()
            .copied()
            .filter(|p| finite(p) && self.x_ok(p.0))
            .collect()
    }

    /// Data series `i`: error bars, line, markers, legend entry.
    fn draw_series<'a, DB, X>(
        &self,
        chart: &mut ChartContext<'a, DB, Cartesian2d<X, RangedCoordf64>>,
        i: usize,
        s: &Series,
    ) -> Result<()>
    where
        DB: DrawingBackend + 'a,
        DB::ErrorType: 'static,
        X: Ranged<ValueType = f64>,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {e:?}");
        let (c, shape, filled) = look(i);
        let pts = self.drawable(s);
        if !s.errors.is_empty() {
            chart
                .draw_series(
                    s.errors
                        .iter()
                        .filter(|b| self.x_ok(b.0) && b.1.is_finite() && b.2.is_finite())
                        .map(|&(x, lo, hi)| {
                            PathElement::new(vec![(x, lo), (x, hi)], c.stroke_width(1))
                        }),
                )
                .map_err(e)?;
        }
        let r = if filled { 4 } else { 5 };
        match s.style {
            Style::Line | Style::Theory => {
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                    .map_err(e)?
                    .label(s.name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
            }
            Style::LinePoints => {
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(e)?;
                draw_markers(chart, &pts, shape, r, c, filled, &s.name, true).map_err(e)?;
            }
            Style::Points if i == 0 => {
                // The first series is the dense cloud (small dots); later
                // ones mark particular points on it.
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 2, c.filled())))
                    .map_err(e)?
                    .label(s.name.clone())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 3, c.filled()));
            }
            Style::Points => {
                draw_markers(chart, &pts, shape, 5, c, filled, &s.name, false).map_err(e)?;
            }
        }
        Ok(())
    }
}

fn position(c: Corner) -> SeriesLabelPosition {
    match c {
        Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
        Corner::UpperRight => SeriesLabelPosition::UpperRight,
        Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
        Corner::LowerRight => SeriesLabelPosition::LowerRight,
        Corner::MiddleRight => SeriesLabelPosition::MiddleRight,
        Corner::MiddleLeft => SeriesLabelPosition::MiddleLeft,
        Corner::UpperMiddle => SeriesLabelPosition::UpperMiddle,
        Corner::LowerMiddle => SeriesLabelPosition::LowerMiddle,
    }
}

/// Tick labels on a log axis: plain numbers from 0.01 to 100, else
/// scientific (`1e-6`, `2.5e-3`).
pub(crate) fn log_label(v: &f64) -> String {
    // Ticks are products of powers of ten and carry their rounding
    // (9.999999999999999e-6): keep 4 significant digits.
    let v: f64 = format!("{v:.3e}").parse().unwrap_or(*v);
    let k = v.abs().log10().floor();
    if (-2.0..=2.0).contains(&k) {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_labels_read_as_numbers() {
        assert_eq!(log_label(&1e-6), "1e-6");
        assert_eq!(log_label(&0.001), "1e-3");
        assert_eq!(log_label(&0.01), "0.01");
        assert_eq!(log_label(&0.1), "0.1");
        assert_eq!(log_label(&1.0), "1");
        assert_eq!(log_label(&20.0), "20");
        assert_eq!(log_label(&1000.0), "1e3");
        assert_eq!(log_label(&9.999999999999999e-6), "1e-5");
        assert_eq!(log_label(&0.30000000000000004), "0.3");
    }

    #[test]
    fn neighbouring_series_differ_in_shape_and_fill() {
        for i in 0..9 {
            let (a, b) = (look(i), look(i + 1));
            assert_ne!(a.0, b.0);
            assert_ne!(a.2, b.2);
            assert_ne!(a.1 as u8, b.1 as u8);
        }
    }
}
