//! A small declarative chart for the study report: series of points with
//! optional error bars (open or filled markers, optionally joined), fitted
//! lines, and an optional inset, rendered to an SVG string. The report's
//! figures (Figs. 3-5 of the paper, the MSD, the controls) are all of this
//! shape, so they share one renderer and one style.

use super::{axes, e, font, frame, init_font, legend, C1, C2, C3, C4, GREY};
use crate::error::PlotError;
use crate::text::sig;
use plotters::coord::Shift;
use plotters::prelude::*;

/// Colours in series order.
const PALETTE: [RGBColor; 8] = [
    C1,
    C2,
    C3,
    C4,
    RGBColor(214, 39, 40),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];

/// The colour of series `k`.
fn colour(k: usize) -> RGBColor {
    PALETTE[k % PALETTE.len()]
}

/// One data series.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// (x, y, error of y).
    pub points: Vec<(f64, f64, Option<f64>)>,
    /// Filled markers (else open).
    pub filled: bool,
    /// Join the points by a line.
    pub joined: bool,
    /// Colour index.
    pub colour: usize,
}

/// A line drawn through given points (a fit or a reference).
#[derive(Clone, Debug, Default)]
pub struct Line {
    /// Legend text (none: not in the legend).
    pub label: Option<String>,
    /// The points.
    pub points: Vec<(f64, f64)>,
    /// Colour index (None: grey).
    pub colour: Option<usize>,
    /// Dashed.
    pub dashed: bool,
}

/// A chart.
#[derive(Clone, Debug, Default)]
pub struct Chart {
    /// Caption.
    pub title: String,
    /// Axis descriptions.
    pub xlabel: String,
    /// Axis descriptions.
    pub ylabel: String,
    /// Logarithmic axes.
    pub logx: bool,
    /// Logarithmic axes.
    pub logy: bool,
    /// Data.
    pub series: Vec<Series>,
    /// Lines.
    pub lines: Vec<Line>,
    /// Where the legend goes.
    pub legend_upper_left: bool,
    /// An inset chart (drawn as a panel beside the main chart, so that it
    /// hides no data).
    pub inset: Option<Box<Chart>>,
}

impl Chart {
    /// The data range, padded (log axes: by factors; linear: by 6 %).
    fn ranges(&self) -> Option<((f64, f64), (f64, f64))> {
        let mut xs: Vec<f64> = Vec::new();
        let mut ys: Vec<f64> = Vec::new();
        for s in &self.series {
            for &(x, y, err) in &s.points {
                xs.push(x);
                let e = err.unwrap_or(0.0).abs();
                ys.push(y + e);
                ys.push(if self.logy && y - e <= 0.0 { y } else { y - e });
            }
        }
        for l in &self.lines {
            for &(x, y) in &l.points {
                xs.push(x);
                ys.push(y);
            }
        }
        let pad = |v: &[f64], log: bool| -> Option<(f64, f64)> {
            let v: Vec<f64> = v
                .iter()
                .copied()
                .filter(|a| a.is_finite() && (!log || *a > 0.0))
                .collect();
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if !lo.is_finite() || !hi.is_finite() {
                return None;
            }
            Some(if log {
                let f = if hi > lo { (hi / lo).powf(0.06) } else { 2.0 };
                (lo / f, hi * f)
            } else {
                let w = if hi > lo {
                    hi - lo
                } else {
                    lo.abs().max(1e-300)
                };
                (lo - 0.06 * w, hi + 0.06 * w)
            })
        };
        let (xr, (lo, mut hi)) = (pad(&xs, self.logx)?, pad(&ys, self.logy)?);
        // Headroom for the legend box, which sits at the top.
        let legend = self.series.iter().any(|s| !s.label.is_empty())
            || self.lines.iter().any(|l| l.label.is_some());
        if legend {
            let k = (0.07 * (self.series.len() + self.lines.len()) as f64).min(0.6);
            hi = if self.logy {
                hi * (hi / lo).powf(k)
            } else {
                hi + (hi - lo) * k
            };
        }
        Some((xr, (lo, hi)))
    }
}

/// Renders `c` as an SVG document of `size` pixels.
pub fn svg(c: &Chart, size: (u32, u32)) -> Result<String, PlotError> {
    init_font();
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        match &c.inset {
            // The inset as a panel to the right: it never hides data.
            Some(inset) => {
                let (main, side) = root.split_horizontally((size.0 as f64 * 0.68) as u32);
                draw(&main, c, false)?;
                let (w, h) = side.dim_in_pixel();
                let panel = side.shrink((0, h / 5), (w, h * 3 / 5));
                draw(&panel, inset, true)?;
            }
            None => draw(&root, c, false)?,
        }
        root.present().map_err(e)?;
    }
    Ok(out)
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    c: &Chart,
    small: bool,
) -> Result<(), PlotError> {
    let Some(((x0, x1), (y0, y1))) = c.ranges() else {
        let style = font(18);
        root.draw(&Text::new("no data", (40, 40), style))
            .map_err(e)?;
        return Ok(());
    };
    macro_rules! body {
        ($chart:ident) => {{
            let (lab, desc) = if small { (12, 13) } else { (15, 17) };
            let mut mesh = $chart.configure_mesh();
            mesh.x_label_formatter(&|v| sig(*v, 3))
                .y_label_formatter(&|v| sig(*v, 3))
                .x_labels(if small { 4 } else { 8 })
                .y_labels(if small { 4 } else { 8 });
            if small {
                mesh.x_desc(c.xlabel.as_str())
                    .y_desc(c.ylabel.as_str())
                    .label_style(font(lab))
                    .axis_desc_style(font(desc))
                    .light_line_style(WHITE.mix(0.0))
                    .draw()
                    .map_err(e)?;
            } else {
                axes(&mut mesh, &c.xlabel, &c.ylabel)?;
            }
            for l in &c.lines {
                let col = l.colour.map(colour).unwrap_or(GREY);
                let style = col.stroke_width(2);
                let pts = l.points.clone();
                if l.dashed {
                    let s = $chart
                        .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                        .map_err(e)?;
                    if let Some(lab) = &l.label {
                        s.label(lab.clone()).legend(move |(a, b)| {
                            PathElement::new(vec![(a, b), (a + 20, b)], style)
                        });
                    }
                } else {
                    let s = $chart.draw_series(LineSeries::new(pts, style)).map_err(e)?;
                    if let Some(lab) = &l.label {
                        s.label(lab.clone()).legend(move |(a, b)| {
                            PathElement::new(vec![(a, b), (a + 20, b)], style)
                        });
                    }
                }
            }
            for s in &c.series {
                let col = colour(s.colour);
                let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, p.1)).collect();
                if s.joined && pts.len() > 1 {
                    $chart
                        .draw_series(LineSeries::new(pts.clone(), col.stroke_width(1)))
                        .map_err(e)?;
                }
                let bars: Vec<(f64, f64, f64)> = s
                    .points
                    .iter()
                    .filter_map(|&(x, y, err)| {
                        err.filter(|v| v.is_finite() && *v > 0.0).map(|v| (x, y, v))
                    })
                    .collect();
                $chart
                    .draw_series(bars.iter().map(|&(x, y, v)| {
                        let lo = if c.logy && y - v <= 0.0 {
                            y / 10.0
                        } else {
                            y - v
                        };
                        PathElement::new(vec![(x, lo), (x, y + v)], col.stroke_width(1))
                    }))
                    .map_err(e)?;
                let r = if small { 3 } else { 5 };
                let filled = s.filled;
                let style = if filled {
                    col.filled()
                } else {
                    col.stroke_width(2)
                };
                let drawn = $chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, r, style)))
                    .map_err(e)?;
                if !s.label.is_empty() {
                    drawn
                        .label(s.label.clone())
                        .legend(move |(a, b)| Circle::new((a + 10, b), r, style));
                }
            }
            let any_label = c.series.iter().any(|s| !s.label.is_empty())
                || c.lines.iter().any(|l| l.label.is_some());
            if any_label && !small {
                let pos = if c.legend_upper_left {
                    SeriesLabelPosition::UpperLeft
                } else {
                    SeriesLabelPosition::UpperRight
                };
                legend(&mut $chart, pos, 14)?;
            }
        }};
    }
    let caption = if small {
        String::new()
    } else {
        c.title.clone()
    };
    let mut b = frame(root, caption, if small { 60 } else { 85 });
    if small {
        b.margin(8).x_label_area_size(38);
    }
    match (c.logx, c.logy) {
        (false, false) => {
            let mut ch = b.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
            body!(ch);
        }
        (true, false) => {
            let mut ch = b
                .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(e)?;
            body!(ch);
        }
        (false, true) => {
            let mut ch = b
                .build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                .map_err(e)?;
            body!(ch);
        }
        (true, true) => {
            let mut ch = b
                .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
                .map_err(e)?;
            body!(ch);
        }
    }
    Ok(())
}
