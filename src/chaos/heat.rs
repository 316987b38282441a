//! The `lyapunov-map` picture: a heat map of the largest exponent with the
//! base point (and the paper's) marked and the key below the map, as SVG
//! and PNG.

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
        let h = root.dim_in_pixel().1;
        let (map, strip) = root.split_vertically(h.saturating_sub(74));
        let (xl, xh) = (self.x.0.min(self.x.1), self.x.0.max(self.x.1));
        let (yl, yh) = (self.y.0.min(self.y.1), self.y.0.max(self.y.1));
        let dx = (xh - xl) / (self.n - 1) as f64;
        let dy = (yh - yl) / (self.n - 1) as f64;
        let mut chart = ChartBuilder::on(&map)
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
            .map_err(e)?;
        if let Some(pp) = self.paper {
            chart
                .draw_series(std::iter::once(Circle::new(pp, 7, BLACK.stroke_width(3))))
                .map_err(e)?;
        }
        self.draw_key(&strip, vmax).map_err(e)?;
        root.present().map_err(e)?;
        Ok(())
    }

    /// The key, in a strip below the map so that it covers none of it: the
    /// colour scale of the chaotic cells, the periodic and unbounded
    /// colours, and the marked points.
    fn draw_key<DB: DrawingBackend>(
        &self,
        strip: &DrawingArea<DB, plotters::coord::Shift>,
        vmax: f64,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let font: TextStyle = ("sans-serif", 13).into();
        let (x0, y0) = (72, 8);
        // Colour bar over (0, vmax], as the cells are coloured.
        let (bar_w, bar_h, steps) = (180, 14, 60);
        for k in 0..steps {
            let v = vmax * (k as f64 + 0.5) / steps as f64;
            let xa = x0 + bar_w * k / steps;
            let xb = x0 + bar_w * (k + 1) / steps;
            strip.draw(&Rectangle::new(
                [(xa, y0), (xb, y0 + bar_h)],
                self.colour(v.max(0.0051), vmax).filled(),
            ))?;
        }
        strip.draw(&Rectangle::new(
            [(x0, y0), (x0 + bar_w, y0 + bar_h)],
            BLACK.mix(0.5),
        ))?;
        strip.draw(&Text::new("0", (x0 - 4, y0 + bar_h + 3), font.clone()))?;
        strip.draw(&Text::new(
            format!("{vmax:.3}"),
            (x0 + bar_w - 18, y0 + bar_h + 3),
            font.clone(),
        ))?;
        strip.draw(&Text::new(
            "chaotic: largest exponent (per RC)",
            (x0 + bar_w + 8, y0),
            font.clone(),
        ))?;
        let swatch =
            |x: i32, c: RGBColor, text: &str| -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
                strip.draw(&Rectangle::new([(x, y0), (x + 14, y0 + bar_h)], c.filled()))?;
                strip.draw(&Rectangle::new(
                    [(x, y0), (x + 14, y0 + bar_h)],
                    BLACK.mix(0.5),
                ))?;
                strip.draw(&Text::new(text.to_string(), (x + 20, y0), font.clone()))
            };
        swatch(
            500,
            self.colour(-0.05, vmax),
            "periodic or stable (exponent <= 0)",
        )?;
        swatch(760, self.colour(f64::NAN, vmax), "unbounded")?;
        // The marked points, on a second row.
        let y1 = y0 + 38;
        strip.draw(&Cross::new((x0 + 6, y1 + 7), 6, BLACK.stroke_width(2)))?;
        strip.draw(&Text::new(self.mark.1.clone(), (x0 + 20, y1), font.clone()))?;
        if let Some(pp) = self.paper {
            strip.draw(&Circle::new((500 + 7, y1 + 7), 6, BLACK.stroke_width(2)))?;
            strip.draw(&Text::new(
                format!("paper ({}, {})", short(pp.0), short(pp.1)),
                (500 + 20, y1),
                font,
            ))?;
        }
        Ok(())
    }

    pub(super) fn save(&self, out: &OutDir, stem: &str) -> Result<()> {
        crate::plot::save_svg_png(self, out, stem, (900, 770))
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
