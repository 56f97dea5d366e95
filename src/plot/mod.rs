//! Figures like the paper's, as SVG and PNG (plotters): a snapshot of the
//! particles coloured by species (Fig. 1), mu_i across two slices with the
//! relative densities beside them (Fig. 2), Lambda(x) with its fit (Fig. 3),
//! D(x)/D(x_ref) (Fig. 5), and the lateral MSD since entry against time and
//! distance (beyond the paper).
//!
//! Text is drawn with DejaVu Sans, shipped beside this file and registered
//! through plotters' `ab_glyph` feature, so no system font library is needed.

pub mod chart;

use crate::analysis::Report;
use crate::text::sig;
use plotters::chart::MeshStyle;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

static FONT: &[u8] = include_bytes!("DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn init_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT);
    });
}

pub use crate::error::PlotError;

type Res = Result<(), PlotError>;

fn e<E: std::fmt::Debug>(err: E) -> PlotError {
    PlotError::Draw(format!("{err:?}"))
}

const C1: RGBColor = RGBColor(31, 119, 180);
const C2: RGBColor = RGBColor(230, 110, 20);
const C3: RGBColor = RGBColor(44, 160, 44);
const C4: RGBColor = RGBColor(148, 103, 189);
const GREY: RGBColor = RGBColor(120, 120, 120);

fn font(size: u32) -> TextStyle<'static> {
    (FAMILY, size).into_font().color(&BLACK)
}

/// A chart frame: the caption, the margin and the label areas that every
/// figure shares.
fn frame<'a, 'b, DB: DrawingBackend, S: AsRef<str>>(
    root: &'a DrawingArea<DB, Shift>,
    caption: S,
    y_area: u32,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(root);
    b.caption(caption, font(22))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(y_area);
    b
}

/// Draws the axes with their descriptions in the figures' style.
fn axes<X, Y, XT, YT, DB>(mesh: &mut MeshStyle<'_, '_, X, Y, DB>, x: &str, y: &str) -> Res
where
    X: Ranged<ValueType = XT> + ValueFormatter<XT>,
    Y: Ranged<ValueType = YT> + ValueFormatter<YT>,
    DB: DrawingBackend,
{
    mesh.x_desc(x)
        .y_desc(y)
        .label_style(font(15))
        .axis_desc_style(font(17))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(e)
}

/// Draws the series labels in a framed, nearly opaque box at `pos`.
fn legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
    size: u32,
) -> Res {
    chart
        .configure_series_labels()
        .position(pos)
        .label_font(font(size))
        .background_style(WHITE.mix(0.9))
        .border_style(GREY)
        .draw()
        .map_err(e)
}

/// " \u{b1} se" with two significant digits, or nothing.
fn plus_minus(se: Option<f64>) -> String {
    se.map(|s| format!(" \u{b1} {}", sig(s, 2)))
        .unwrap_or_default()
}

/// Draws a labelled line through `pts` (a fit).
fn draw_line<'a, DB: DrawingBackend + 'a, CT: CoordTranslate<From = (f64, f64)>>(
    chart: &mut ChartContext<'a, DB, CT>,
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
    label: String,
) -> Res {
    chart
        .draw_series(LineSeries::new(pts, style))
        .map_err(e)?
        .label(label)
        .legend(line_mark(style));
    Ok(())
}

/// A line's legend mark: a short segment of the same style.
fn line_mark(style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(a, b)| PathElement::new(vec![(a, b), (a + 20, b)], style)
}

/// Renders `$f(&area, $r)` to `$dir/$name.svg` and `.png`: drawn in
/// memory, then written by the output protocol ([`crate::output`]), so a
/// figure replaces only a regular file and never appears half-written.
macro_rules! render {
    ($out:expr, $dir:expr, $name:expr, $size:expr, $f:ident, $($arg:expr),*) => {{
        let svg = $dir.join(format!("{}.svg", $name));
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, $size).into_drawing_area();
            $f(&root, $($arg),*)?;
            root.present().map_err(e)?;
        }
        crate::output::write_file(&svg, text.as_bytes())?;
        let png = $dir.join(format!("{}.png", $name));
        let (w, h) = $size;
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, $size).into_drawing_area();
            $f(&root, $($arg),*)?;
            root.present().map_err(e)?;
        }
        crate::output::write_file(&png, &png_bytes(&rgb, w, h)?)?;
        $out.push(svg);
        $out.push(png);
    }};
}

/// An RGB buffer as PNG, encoded as plotters encodes the files it saves
/// (the `image` crate's default PNG encoder), so the bytes are the same.
fn png_bytes(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, PlotError> {
    use image::ImageEncoder as _;
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(rgb, w, h, image::ColorType::Rgb8)
        .map_err(e)?;
    Ok(out)
}

/// Writes every figure the report allows into `dir`; returns the files.
pub fn write_figures(r: &Report, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    init_font();
    crate::output::OutputDir::make(dir)?.keep();
    let mut out = Vec::new();
    if r.snapshot.is_some() {
        let size = snapshot_size(r);
        render!(out, dir, "fig1_snapshot", size, fig_snapshot, r);
    }
    render!(out, dir, "fig2_mu", (1200, 520), fig_mu, r);
    render!(out, dir, "fig3_lambda", (900, 600), fig_lambda, r);
    if r.measures.dispersion.iter().any(|d| d.d_over_ref.is_some()) {
        render!(out, dir, "fig5_dispersion", (900, 600), fig_dispersion, r);
    }
    if r.msd
        .as_ref()
        .is_some_and(|m| m.rows.iter().filter(|x| x.msd > 0.0).count() >= 2)
    {
        render!(out, dir, "fig_msd", (900, 600), fig_msd, r);
        render!(
            out,
            dir,
            "fig_msd_distance",
            (900, 600),
            fig_msd_distance,
            r
        );
    }
    Ok(out)
}

/// The snapshot figure (the particles of the analysis' last frame, seen
/// from above) as an SVG document, or `None` when the analysis kept no
/// frame: the reproduction report's Fig. 1, drawn as `plot` draws it.
pub fn snapshot_svg(r: &Report) -> Result<Option<String>, PlotError> {
    if r.snapshot.is_none() {
        return Ok(None);
    }
    init_font();
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, snapshot_size(r)).into_drawing_area();
        fig_snapshot(&root, r)?;
        root.present().map_err(e)?;
    }
    Ok(Some(text))
}

const SNAP_W: u32 = 1400;
const SNAP_YLAB: u32 = 70;
const SNAP_MARGIN: u32 = 15;
const SNAP_CAPTION: u32 = 40;
const SNAP_XLAB: u32 = 50;
const SNAP_LEGEND: u32 = 36;

/// The x range of the snapshot figure [m]: its window, or the box.
fn snapshot_x(r: &Report) -> (f64, f64) {
    r.snapshot
        .as_ref()
        .and_then(|s| s.x_window)
        .unwrap_or((0.0, r.lengths[0]))
}

fn snapshot_size(r: &Report) -> (u32, u32) {
    let (x0, x1) = snapshot_x(r);
    let (lx, ly) = (x1 - x0, r.lengths[1]);
    let pw = SNAP_W - SNAP_YLAB - 2 * SNAP_MARGIN;
    let ph = ((pw as f64 * ly / lx).round() as u32).clamp(120, 900);
    (
        SNAP_W,
        ph + SNAP_CAPTION + SNAP_XLAB + 2 * SNAP_MARGIN + SNAP_LEGEND,
    )
}

fn fig_snapshot<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &Report) -> Res {
    let Some(snap) = &r.snapshot else {
        return Ok(());
    };
    root.fill(&WHITE).map_err(e)?;
    let (_, h) = root.dim_in_pixel();
    let (main, legend) = root.split_vertically(h - SNAP_LEGEND);
    let (x0, x1) = snapshot_x(r);
    let (x0, x1, ly) = (x0 * 1e3, x1 * 1e3, r.lengths[1] * 1e3);
    let lx = x1 - x0;
    let mut chart = ChartBuilder::on(&main)
        .caption(
            format!(
                "Particles at step {} (t = {} s), R\u{3bb} = {}, \u{3c1}v = {}{}",
                snap.step,
                sig(snap.time, 4),
                r.reynolds,
                r.volume_fraction,
                if r.dim == 3 { ", projected on x-y" } else { "" }
            ),
            font(22),
        )
        .margin(SNAP_MARGIN)
        .x_label_area_size(SNAP_XLAB)
        .y_label_area_size(SNAP_YLAB)
        .build_cartesian_2d(x0..x1, 0.0..ly)
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x [mm] (flow \u{2192})")
        .y_desc("y [mm]")
        .label_style(font(16))
        .axis_desc_style(font(18))
        .draw()
        .map_err(e)?;
    let (pw, _) = chart.plotting_area().dim_in_pixel();
    // True size in 2D; in 3D (a projection through the depth) smaller and
    // translucent, so that both species stay visible.
    let scale = if r.dim == 3 { 0.5 } else { 1.0 };
    let alpha = if r.dim == 3 { 0.45 } else { 1.0 };
    let rad = ((scale * pw as f64 * r.radius * 1e3 / lx).round() as i32).max(1);
    for (sp, col) in [(1u8, C1), (2u8, C2)] {
        chart
            .draw_series(
                (0..snap.x.len())
                    .filter(|&i| snap.species[i] == sp)
                    .filter(|&i| (x0..=x1).contains(&(snap.x[i] * 1e3)))
                    .map(|i| {
                        Circle::new(
                            (snap.x[i] * 1e3, snap.y[i] * 1e3),
                            rad,
                            col.mix(alpha).filled(),
                        )
                    }),
            )
            .map_err(e)?;
    }
    // Legend below the plot, so that it hides no particle.
    let y = (SNAP_LEGEND / 2) as i32;
    let x0 = (SNAP_YLAB + SNAP_MARGIN) as i32;
    let items = [
        (C1, "species 1 (enters at y < Ly/2)"),
        (C2, "species 2 (enters at y > Ly/2)"),
    ];
    let mut x = x0;
    for (col, text) in items {
        legend
            .draw(&Circle::new((x, y), 7, col.filled()))
            .map_err(e)?;
        legend
            .draw(&Text::new(text, (x + 14, y - 9), font(17)))
            .map_err(e)?;
        x += 360;
    }
    Ok(())
}

/// Where the mu profiles of Fig. 2 are drawn, as fractions of L_x: one
/// slice near the inlet's end of the channel, one at the analyser's x_ref.
const PROFILE_FRACTIONS: [f64; 2] = [0.3, crate::analysis::X_REF_FRACTION];

/// Indices of the slices nearest the [`PROFILE_FRACTIONS`] of L_x that have data.
fn two_slices(r: &Report) -> Vec<usize> {
    let lx = r.lengths[0];
    let ok: Vec<usize> = r
        .measures
        .lambda
        .iter()
        .filter(|l| l.particles > 0.0)
        .map(|l| l.slice)
        .collect();
    let mut pick = Vec::new();
    for f in PROFILE_FRACTIONS {
        if let Some(&s) = ok.iter().min_by(|&&a, &&b| {
            let xa = r.geometry.slices[a].center();
            let xb = r.geometry.slices[b].center();
            (xa - f * lx).abs().total_cmp(&(xb - f * lx).abs())
        }) {
            if !pick.contains(&s) {
                pick.push(s);
            }
        }
    }
    pick
}

/// Legend glyph of a series: solid line with a circle (slice A) or dashed
/// line with a triangle (slice B).
macro_rules! legend_for {
    ($anno:expr, $k:expr, $col:expr) => {{
        let col = $col;
        if $k == 0 {
            $anno.legend(move |(a, b)| {
                EmptyElement::at((a, b))
                    + PathElement::new(vec![(0, 0), (22, 0)], col.stroke_width(2))
                    + Circle::new((11, 0), 4, col.filled())
            });
        } else {
            $anno.legend(move |(a, b)| {
                EmptyElement::at((a, b))
                    + PathElement::new(vec![(0, 0), (7, 0)], col.stroke_width(2))
                    + PathElement::new(vec![(15, 0), (22, 0)], col.stroke_width(2))
                    + TriangleMarker::new((11, 0), 5, col.filled())
            });
        }
    }};
}

fn fig_mu<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &Report) -> Res {
    root.fill(&WHITE).map_err(e)?;
    let (w, _) = root.dim_in_pixel();
    let (left, right) = root.split_horizontally(w / 2);
    let half = r.lengths[1] * 1e3 / 2.0;
    let picks = two_slices(r);
    let rows = |s: usize| r.measures.intervals.iter().filter(move |i| i.slice == s);
    // Slice A: solid line and circles; slice B: dashed line and triangles.
    macro_rules! series {
        ($chart:expr, $pts:expr, $k:expr, $col:expr, $label:expr) => {{
            let (pts, col): (Vec<(f64, f64)>, RGBColor) = ($pts, $col);
            let style = col.stroke_width(2);
            if $k == 0 {
                $chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 4, col.filled())))
                    .map_err(e)?;
                let anno = $chart
                    .draw_series(LineSeries::new(pts, style))
                    .map_err(e)?
                    .label($label);
                legend_for!(anno, 0, col);
            } else {
                $chart
                    .draw_series(pts.iter().map(|&p| TriangleMarker::new(p, 5, col.filled())))
                    .map_err(e)?;
                let anno = $chart
                    .draw_series(DashedLineSeries::new(pts, 9, 6, style))
                    .map_err(e)?
                    .label($label);
                legend_for!(anno, 1, col);
            }
        }};
    }
    // Left: mu_i across the slices.
    {
        let mut chart = frame(&left, "\u{3bc}\u{1d62} across two slices", 60)
            .build_cartesian_2d(-half..half, 0.0..1.35)
            .map_err(e)?;
        axes(&mut chart.configure_mesh(), "y \u{2212} Ly/2 [mm]", "\u{3bc}\u{1d62} = 1 \u{2212} |\u{3c1}\u{1d62},\u{2081} \u{2212} \u{3c1}\u{1d62},\u{2082}|")?;
        for (k, &s) in picks.iter().enumerate() {
            let col = if k == 0 { C3 } else { C4 };
            let pts: Vec<(f64, f64)> = rows(s)
                .filter_map(|i| i.mu.map(|m| (i.y * 1e3, m)))
                .collect();
            let x = r.geometry.slices[s].center() * 1e3;
            series!(
                chart,
                pts,
                k,
                col,
                format!("\u{3bc}\u{1d62} at x\u{209b} = {} mm", sig(x, 3))
            );
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight, 15)?;
    }
    // Right: the relative densities.
    {
        let mut chart = frame(&right, "relative densities \u{3c1}\u{1d62},\u{2096}", 60)
            .build_cartesian_2d(-half..half, 0.0..1.5)
            .map_err(e)?;
        axes(
            chart.configure_mesh().y_labels(8),
            "y \u{2212} Ly/2 [mm]",
            "\u{3c1}\u{1d62},\u{2096} = N\u{1d62},\u{2096} / (N\u{1d62},\u{2081} + N\u{1d62},\u{2082})",
        )?;
        for (k, &s) in picks.iter().enumerate() {
            let x = r.geometry.slices[s].center() * 1e3;
            for (sp, col) in [(1usize, C1), (2usize, C2)] {
                let pts: Vec<(f64, f64)> = rows(s)
                    .filter_map(|i| if sp == 1 { i.rho1 } else { i.rho2 }.map(|v| (i.y * 1e3, v)))
                    .collect();
                series!(
                    chart,
                    pts,
                    k,
                    col,
                    format!("species k = {sp} at x\u{209b} = {} mm", sig(x, 3))
                );
            }
        }
        legend(&mut chart, SeriesLabelPosition::UpperMiddle, 14)?;
    }
    Ok(())
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let span = (hi - lo).abs().max(1e-12 * hi.abs().max(1.0));
    (lo - 0.08 * span, hi + 0.08 * span)
}

fn fig_lambda<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &Report) -> Res {
    root.fill(&WHITE).map_err(e)?;
    let m = &r.measures;
    let pts: Vec<(f64, f64)> = m.lambda.iter().map(|l| (l.x * 1e3, l.lambda)).collect();
    let ymax = pts.iter().map(|p| p.1).fold(0.0f64, f64::max).max(1e-3);
    let lx = r.lengths[0] * 1e3;
    let mut chart = frame(
        root,
        format!(
            "Size of the mixing zone \u{39b}(x), n\u{209b} = {}",
            r.geometry.ny
        ),
        65,
    )
    .build_cartesian_2d(0.0..lx, 0.0..ymax * 1.3)
    .map_err(e)?;
    axes(
        &mut chart.configure_mesh(),
        "slice position x\u{209b} [mm]",
        "\u{39b} = \u{3a3}\u{1d62} \u{3bc}\u{1d62}",
    )?;
    let (inf, outf): (Vec<_>, Vec<_>) = m.lambda.iter().partition(|l| l.in_fit);
    chart
        .draw_series(
            inf.iter()
                .map(|l| Circle::new((l.x * 1e3, l.lambda), 5, C1.filled())),
        )
        .map_err(e)?
        .label("\u{39b}(x\u{209b})")
        .legend(|(a, b)| Circle::new((a + 10, b), 5, C1.filled()));
    if !outf.is_empty() {
        chart
            .draw_series(
                outf.iter()
                    .map(|l| Circle::new((l.x * 1e3, l.lambda), 5, GREY.stroke_width(2))),
            )
            .map_err(e)?
            .label("slices with empty intervals (not fitted)")
            .legend(|(a, b)| Circle::new((a + 10, b), 5, GREY.stroke_width(2)));
    }
    if let (Some(f), Some([a, b])) = (&m.lambda_fit, m.lambda_fit_line()) {
        let line = vec![(a.0 * 1e3, a.1), (b.0 * 1e3, b.1)];
        let se = plus_minus(f.slope_se);
        let r2 =
            f.r2.map(|v| format!(", R\u{b2} = {}", sig(v, 3)))
                .unwrap_or_default();
        let label = format!(
            "fit: d\u{39b}/dx = {}{se} m\u{207b}\u{b9}{r2}",
            sig(f.slope, 4)
        );
        draw_line(&mut chart, line, C2.stroke_width(2), label)?;
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft, 15)?;
    Ok(())
}

fn fig_dispersion<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &Report) -> Res {
    root.fill(&WHITE).map_err(e)?;
    let m = &r.measures;
    let rows: Vec<_> = m
        .dispersion
        .iter()
        .filter(|d| d.d_over_ref.is_some())
        .collect();
    let lx = r.lengths[0] * 1e3;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for d in &rows {
        let v = d.d_over_ref.unwrap_or(1.0);
        let s = d.d_over_ref_se.unwrap_or(0.0).min(v.abs() * 3.0);
        lo = lo.min(v - s);
        hi = hi.max(v + s);
    }
    let (lo, hi) = padded(lo.min(0.0), hi.max(1.0));
    let hi = hi + 0.25 * (hi - lo); // room for the legend
    let xr = m.x_ref.unwrap_or(0.0);
    let mut chart = frame(
        root,
        format!(
            "Lateral dispersion D(x)/D(x_ref), x_ref = {} mm",
            sig(xr * 1e3, 3)
        ),
        65,
    )
    .build_cartesian_2d(0.0..lx, lo..hi)
    .map_err(e)?;
    axes(
        &mut chart.configure_mesh(),
        "slice position x\u{209b} [mm]",
        "D(x) / D(x_ref)",
    )?;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 1.0), (lx, 1.0)],
            GREY.stroke_width(1),
        )))
        .map_err(e)?;
    chart
        .draw_series(rows.iter().filter_map(|d| {
            let v = d.d_over_ref?;
            let s = d.d_over_ref_se?;
            Some(PathElement::new(
                vec![(d.x * 1e3, v - s), (d.x * 1e3, v + s)],
                C1.mix(0.6).stroke_width(1),
            ))
        }))
        .map_err(e)?;
    chart
        .draw_series(
            rows.iter()
                .filter_map(|d| Some(Circle::new((d.x * 1e3, d.d_over_ref?), 5, C1.filled()))),
        )
        .map_err(e)?
        .label(format!(
            "D(x)/D(x_ref), D(x_ref) = {} m\u{b2}/s (\u{b1} 1 s.e.)",
            m.d_ref.map(|v| sig(v, 3)).unwrap_or_else(|| "-".into())
        ))
        .legend(|(a, b)| Circle::new((a + 10, b), 5, C1.filled()));
    // The Taylor value, as a ratio, if it is on scale; otherwise in the legend.
    if let Some(dr) = m.d_ref {
        let t = r.taylor_diffusivity / dr;
        let lab = format!(
            "Taylor D_E = \u{3c3}\u{1d64}\u{b2} T_L = {} m\u{b2}/s (= {} D(x_ref){})",
            sig(r.taylor_diffusivity, 3),
            sig(t, 3),
            if t > hi { ", off scale" } else { "" }
        );
        if t <= hi {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(0.0, t), (lx, t)],
                    C2.stroke_width(2),
                )))
                .map_err(e)?
                .label(lab)
                .legend(line_mark(C2.stroke_width(2)));
        } else {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
                .map_err(e)?
                .label(lab)
                .legend(line_mark(C2.stroke_width(2)));
        }
    }
    legend(&mut chart, SeriesLabelPosition::UpperLeft, 15)?;
    Ok(())
}

/// Points (x, MSD) of a table with a positive MSD, x scaled by `sx`.
fn msd_points(
    rows: &[crate::analysis::msd::MsdRow],
    x: fn(&crate::analysis::msd::MsdRow) -> f64,
    sx: f64,
) -> Vec<(f64, f64)> {
    rows.iter()
        .filter(|r| r.msd > 0.0 && x(r) > 0.0)
        .map(|r| (x(r) * sx, r.msd))
        .collect()
}

/// A log-log MSD chart: free particles (filled circles), reflected ones
/// (open triangles), the wall saturation, and a fit line if given.
fn msd_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    caption: &str,
    xdesc: &str,
    free: &[(f64, f64)],
    reflected: &[(f64, f64)],
    saturation: f64,
    fit: Option<(Vec<(f64, f64)>, String)>,
) -> Res {
    root.fill(&WHITE).map_err(e)?;
    let all = free.iter().chain(reflected);
    let (t0, t1) = all.clone().fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.0), b.max(p.0))
    });
    let (m0, m1) = all.fold((f64::INFINITY, 0.0f64), |(a, b), p| {
        (a.min(p.1), b.max(p.1))
    });
    if !(t0.is_finite() && m0.is_finite()) {
        return Ok(());
    }
    let m1 = m1.max(saturation) * 4.0;
    let m0 = m0 / 3.0;
    let mut chart = frame(root, caption, 80)
        .build_cartesian_2d((t0 / 1.5..t1 * 1.5).log_scale(), (m0..m1).log_scale())
        .map_err(e)?;
    axes(
        chart
            .configure_mesh()
            .x_label_formatter(&|v| sig(*v, 2))
            .y_label_formatter(&|v| sig(*v, 2)),
        xdesc,
        "\u{27e8}(y \u{2212} y_entry)\u{b2}\u{27e9} [m\u{b2}]",
    )?;
    chart
        .draw_series(free.iter().map(|&p| Circle::new(p, 4, C1.filled())))
        .map_err(e)?
        .label("free (not reflected yet)")
        .legend(|(a, b)| Circle::new((a + 10, b), 4, C1.filled()));
    if !reflected.is_empty() {
        chart
            .draw_series(
                reflected
                    .iter()
                    .map(|&p| TriangleMarker::new(p, 5, C2.stroke_width(2))),
            )
            .map_err(e)?
            .label("reflected at a side boundary")
            .legend(|(a, b)| TriangleMarker::new((a + 10, b), 5, C2.stroke_width(2)));
    }
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(t0 / 1.5, saturation), (t1 * 1.5, saturation)],
            GREY.stroke_width(1),
        )))
        .map_err(e)?
        .label(format!(
            "wall saturation Ly\u{b2}/6 = {} m\u{b2}",
            sig(saturation, 3)
        ))
        .legend(line_mark(GREY.stroke_width(1)));
    if let Some((line, label)) = fit {
        draw_line(&mut chart, line, C3.stroke_width(3), label)?;
    }
    legend(&mut chart, SeriesLabelPosition::LowerRight, 15)?;
    Ok(())
}

fn fig_msd<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &Report) -> Res {
    let Some(ms) = &r.msd else { return Ok(()) };
    let fit = match (&ms.fit, ms.fit_range) {
        (Some(f), Some((a, b))) => Some((
            [a, b]
                .iter()
                .map(|&t| (t * 1e3, libm::exp(f.intercept + f.slope * libm::log(t))))
                .collect(),
            format!(
                "fit: MSD \u{221d} t^\u{3b1}, \u{3b1} = {}{}",
                sig(f.slope, 3),
                plus_minus(f.slope_se)
            ),
        )),
        _ => None,
    };
    msd_chart(
        root,
        "Lateral MSD of single particles since entry",
        &format!(
            "time since entry t [ms] (one transit = {} ms)",
            sig(ms.transit_time * 1e3, 3)
        ),
        &msd_points(&ms.rows, |x| x.lag, 1e3),
        &msd_points(&ms.reflected_rows, |x| x.lag, 1e3),
        ms.saturation,
        fit,
    )
}

fn fig_msd_distance<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &Report) -> Res {
    let Some(ms) = &r.msd else { return Ok(()) };
    msd_chart(
        root,
        "Lateral MSD against the distance travelled since entry",
        "distance travelled x \u{2212} x_entry [mm]",
        &msd_points(&ms.distance_rows, |x| x.distance, 1e3),
        &msd_points(&ms.reflected_distance_rows, |x| x.distance, 1e3),
        ms.saturation,
        None,
    )
}
