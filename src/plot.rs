//! Line and scatter plots as SVG and PNG (plotters, with an embedded
//! DejaVu font so no system font library is needed).

use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::prelude::*;

use crate::out::OutDir;

#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Points,
    /// Points joined by a thin line.
    LinePoints,
}

pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    /// Vertical error bars `(x, low, high)`, drawn in the series' colour.
    pub errors: Vec<(f64, f64, f64)>,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            style: Style::Line,
            errors: Vec::new(),
        }
    }
    pub fn points(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            style: Style::Points,
            errors: Vec::new(),
        }
    }
    pub fn line_points(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            style: Style::LinePoints,
            errors: Vec::new(),
        }
    }
}

#[derive(Default)]
pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Shade x >= or <= a value: (from, to) in x, drawn as a light band.
    pub x_band: Option<(f64, f64, String)>,
    pub vlines: Vec<(f64, String)>,
    pub hlines: Vec<(f64, String)>,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

static FONT: Once = Once::new();

fn ensure_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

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

impl Plot {
    fn ranges(&self) -> ((f64, f64), (f64, f64)) {
        let mut xs = (f64::INFINITY, f64::NEG_INFINITY);
        let mut ys = (f64::INFINITY, f64::NEG_INFINITY);
        for s in &self.series {
            for &(x, y) in &s.points {
                if x.is_finite() && y.is_finite() {
                    xs = (xs.0.min(x), xs.1.max(x));
                    ys = (ys.0.min(y), ys.1.max(y));
                }
            }
            for &(x, lo, hi) in &s.errors {
                if x.is_finite() && lo.is_finite() && hi.is_finite() {
                    ys = (ys.0.min(lo), ys.1.max(hi));
                }
            }
        }
        for (y, _) in &self.hlines {
            ys = (ys.0.min(*y), ys.1.max(*y));
        }
        let pad = |r: (f64, f64)| {
            if !r.0.is_finite() {
                return (0.0, 1.0);
            }
            let w = (r.1 - r.0).abs().max(1e-12);
            (r.0 - 0.04 * w, r.1 + 0.04 * w)
        };
        (
            self.x_range.unwrap_or_else(|| pad(xs)),
            self.y_range.unwrap_or_else(|| pad(ys)),
        )
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow!("plot: {e:?}");
        root.fill(&WHITE).map_err(e)?;
        let ((x0, x1), (y0, y1)) = self.ranges();
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        if let Some((a, b, label)) = &self.x_band {
            let (a, b) = (a.max(x0), b.min(x1));
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, y0), (b, y1)],
                    RGBColor(44, 160, 44).mix(0.12).filled(),
                )))
                .map_err(e)?
                .label(label.clone())
                .legend(|(x, y)| {
                    Rectangle::new(
                        [(x, y - 5), (x + 16, y + 5)],
                        RGBColor(44, 160, 44).mix(0.3).filled(),
                    )
                });
        }
        for (v, label) in &self.vlines {
            chart
                .draw_series(LineSeries::new(
                    vec![(*v, y0), (*v, y1)],
                    BLACK.mix(0.5).stroke_width(1),
                ))
                .map_err(e)?
                .label(label.clone())
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.mix(0.5)));
        }
        for (v, label) in &self.hlines {
            chart
                .draw_series(LineSeries::new(
                    vec![(x0, *v), (x1, *v)],
                    RGBColor(120, 120, 120).stroke_width(1),
                ))
                .map_err(e)?
                .label(label.clone())
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], RGBColor(120, 120, 120))
                });
        }
        for (i, s) in self.series.iter().enumerate() {
            let c = COLORS[i % COLORS.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            if !s.errors.is_empty() {
                chart
                    .draw_series(
                        s.errors
                            .iter()
                            .filter(|e| e.1.is_finite() && e.2.is_finite())
                            .map(|&(x, lo, hi)| {
                                PathElement::new(vec![(x, lo), (x, hi)], c.stroke_width(1))
                            }),
                    )
                    .map_err(e)?;
            }
            match s.style {
                Style::Line | Style::LinePoints => {
                    chart
                        .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                        .map_err(e)?
                        .label(s.name.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                        });
                    if s.style == Style::LinePoints {
                        chart
                            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                            .map_err(e)?;
                    }
                }
                Style::Points => {
                    chart
                        .draw_series(
                            pts.iter()
                                .map(|&p| Circle::new(p, if i == 0 { 2 } else { 5 }, c.filled())),
                        )
                        .map_err(e)?
                        .label(s.name.clone())
                        .legend(move |(x, y)| Circle::new((x + 8, y), 3, c.filled()));
                }
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    }

    /// Write `<stem>.svg` and `<stem>.png` into `out`, atomically.
    pub fn save(&self, out: &OutDir, stem: &str) -> Result<()> {
        save_svg_png(self, out, stem, (900, 600))
    }
}

/// A picture that can draw itself on any plotters backend.
pub(crate) trait Picture {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB::ErrorType: 'static;
}

impl Picture for Plot {
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: DrawingArea<DB, plotters::coord::Shift>,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        self.draw(root)
    }
}

/// Write `<stem>.svg` and `<stem>.png` of `pic` at `size` into `out`,
/// atomically (the one place pictures are encoded).
pub(crate) fn save_svg_png(
    pic: &impl Picture,
    out: &OutDir,
    stem: &str,
    size: (u32, u32),
) -> Result<()> {
    ensure_font();
    let mut svg = String::new();
    pic.draw_on(SVGBackend::with_string(&mut svg, size).into_drawing_area())?;
    out.write(&format!("{stem}.svg"), svg.as_bytes())?;
    save_png(pic, out, stem, size)?;
    Ok(())
}

/// Write `<stem>.png` of `pic` at `size` into `out`, atomically; its path.
pub(crate) fn save_png(
    pic: &impl Picture,
    out: &OutDir,
    stem: &str,
    size: (u32, u32),
) -> Result<std::path::PathBuf> {
    ensure_font();
    let (w, h) = size;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    pic.draw_on(BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area())?;
    let mut png = Vec::new();
    image_png(&mut png, w, h, &buf)?;
    out.write(&format!("{stem}.png"), &png)
}

/// Encode an RGB buffer as PNG.
fn image_png(out: &mut Vec<u8>, w: u32, h: u32, rgb: &[u8]) -> Result<()> {
    let mut enc = png::Encoder::new(out, w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header()?;
    wr.write_image_data(rgb)?;
    Ok(())
}
