//! Line and scatter plots as SVG and PNG (plotters, with an embedded
//! DejaVu font so no system font library is needed).
//!
//! A [`Plot`] draws its data series in distinct colours and marker shapes
//! (filled and hollow in turn, so series that lie on top of each other both
//! show), a theory curve ([`Style::Theory`]) dashed in black on top of the
//! data, reference lines each in its own dash style with a legend entry,
//! and the legend where it covers no data ([`layout`]). The x axis may be
//! logarithmic.
//!
//! # Layout
//! - [`mod@layout`]: padded axis ranges and the legend's place (pure).
//! - [`mod@draw`]: the drawing on a plotters backend.

mod draw;
pub(crate) mod layout;

use std::sync::Once;

use anyhow::Result;
use plotters::prelude::*;

use crate::out::OutDir;

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Style {
    Line,
    Points,
    /// Points joined by a thin line.
    LinePoints,
    /// A model or theory curve: a dashed black line drawn above the data,
    /// so the measured series under it stays visible.
    Theory,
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
    /// A theory curve (see [`Style::Theory`]).
    pub fn theory(name: impl Into<String>, points: Vec<(f64, f64)>) -> Series {
        Series {
            name: name.into(),
            points,
            style: Style::Theory,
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
    /// Shaded intervals of x: (from, to, legend label), drawn as light
    /// bands (a band with an empty label has no legend entry).
    pub x_bands: Vec<(f64, f64, String)>,
    /// Reference lines at x = value, each with its legend label; drawn
    /// under the data, each (with the horizontal ones) in its own dash
    /// style.
    pub vlines: Vec<(f64, String)>,
    /// Reference lines at y = value.
    pub hlines: Vec<(f64, String)>,
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// A logarithmic x axis: points with x <= 0 are not drawn (callers
    /// decide what to do with them first, see `sweep`'s `--log-x`).
    pub log_x: bool,
    /// Text notes at data points `(x, y, text)`, written beside the point.
    pub notes: Vec<(f64, f64, String)>,
    /// The y tick labels' text (default: the numbers); e.g. `10^y` for
    /// data given as log10 of a rate.
    pub y_fmt: Option<fn(&f64) -> String>,
}

static FONT: Once = Once::new();

pub(crate) fn ensure_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

impl Plot {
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
