//! The `lyapunov-map` picture: a heat map of the largest exponent with the
//! base point (and the paper's) marked, as SVG and PNG.

use anyhow::Result;
use plotters::prelude::*;

use super::short;
use crate::out::OutDir;

/// A heat map of the largest exponent: blue (≤ 0, periodic) to red
/// (chaotic), grey for unbounded, the base point marked.
pub(super) struct Heat {
    pub(super) title: String,
    pub(super) axes: (String, String),
    pub(super) x: (f64, f64),
    pub(super) y: (f64, f64),
    pub(super) n: usize,
    pub(super) cells: Vec<f64>,
    pub(super) mark: ((f64, f64), String),
    /// The paper's point, when the mark is another.
    pub(super) paper: Option<(f64, f64)>,
}

impl Heat {
    fn colour(&self, v: f64, vmax: f64) -> RGBColor {
        if !v.is_finite() {
            return RGBColor(170, 170, 170);
        }
        if v <= 0.005 {
            // periodic / stable: blue, darker the more negative
            let s = (-v / 0.1).clamp(0.0, 1.0);
            return RGBColor((200.0 - 150.0 * s) as u8, (220.0 - 150.0 * s) as u8, 255);
        }
        let s = (v / vmax).clamp(0.0, 1.0);
        RGBColor(255, (235.0 * (1.0 - s)) as u8, (120.0 * (1.0 - s)) as u8)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let e = |err: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("plot: {err:?}");
        root.fill(&WHITE).map_err(e)?;
        let (xl, xh) = (self.x.0.min(self.x.1), self.x.0.max(self.x.1));
        let (yl, yh) = (self.y.0.min(self.y.1), self.y.0.max(self.y.1));
        let dx = (xh - xl) / (self.n - 1) as f64;
        let dy = (yh - yl) / (self.n - 1) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(&self.title, ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(60)
            .build_cartesian_2d(xl - dx / 2.0..xh + dx / 2.0, yl - dy / 2.0..yh + dy / 2.0)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&self.axes.0)
            .y_desc(&self.axes.1)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
        let vmax = self
            .cells
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.02, f64::max);
        let at = |lo: f64, hi: f64, i: usize| lo + (hi - lo) * i as f64 / (self.n - 1) as f64;
        chart
            .draw_series(self.cells.iter().enumerate().map(|(idx, &v)| {
                let (i, j) = (idx % self.n, idx / self.n);
                let (cx, cy) = (at(self.x.0, self.x.1, i), at(self.y.0, self.y.1, j));
                Rectangle::new(
                    [
                        (cx - dx / 2.0, cy - dy / 2.0),
                        (cx + dx / 2.0, cy + dy / 2.0),
                    ],
                    self.colour(v, vmax).filled(),
                )
            }))
            .map_err(e)?;
        let (bx, by) = self.mark.0;
        chart
            .draw_series(std::iter::once(Cross::new(
                (bx, by),
                8,
                BLACK.stroke_width(3),
            )))
            .map_err(e)?
            .label(self.mark.1.clone())
            .legend(|(x, y)| Cross::new((x + 8, y), 5, BLACK.stroke_width(2)));
        if let Some(pp) = self.paper {
            chart
                .draw_series(std::iter::once(Circle::new(pp, 7, BLACK.stroke_width(3))))
                .map_err(e)?
                .label(format!("paper ({}, {})", short(pp.0), short(pp.1)))
                .legend(|(x, y)| Circle::new((x + 8, y), 5, BLACK.stroke_width(2)));
        }
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(xl, yl), (xl, yl)],
                RGBColor(255, 0, 0).filled(),
            )))
            .map_err(e)?
            .label(format!("red: chaotic (largest exponent up to {vmax:.3})"))
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], RED.filled()));
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(xl, yl), (xl, yl)],
                RGBColor(80, 90, 255).filled(),
            )))
            .map_err(e)?
            .label("blue: periodic or stable (exponent <= 0); grey: unbounded")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 12, y + 5)],
                    RGBColor(80, 90, 255).filled(),
                )
            });
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    }

    pub(super) fn save(&self, out: &OutDir, stem: &str) -> Result<()> {
        crate::plot::save_svg_png(self, out, stem, (900, 700))
    }
}

impl crate::plot::Picture for Heat {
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
