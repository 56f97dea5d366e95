//! The report's figures (SVG, drawn like the paper's), one function per
//! figure of the paper, each from the model's groups; a figure whose data
//! the study lacks is left out rather than drawn empty.

use super::model::{Group, StudyReport};
use super::stats::hinge;
use super::stats::sig3 as s3;
use crate::analysis::measures::IntervalRow;
use crate::plot::chart::{svg, Chart, Line, Series};

/// A figure: its file name (without .svg), caption and SVG text.
pub struct Figure {
    /// File stem.
    pub name: String,
    /// Caption.
    pub caption: String,
    /// SVG document.
    pub svg: String,
}

const SIZE: (u32, u32) = (900, 600);

/// The size of a chart: wider when it has an inset panel.
fn size_of(c: &Chart) -> (u32, u32) {
    if c.inset.is_some() {
        (1300, 600)
    } else {
        SIZE
    }
}

/// Points (x, y, error of y) of a series.
type Points = Vec<(f64, f64, Option<f64>)>;

/// Lambda(x) of a group's first point [x in mm], shifted up by `shift`, and
/// its fitted line.
fn lambda_points(g: &Group, r: &StudyReport, shift: f64) -> Option<(Points, Option<Line>)> {
    let a = r.points[g.points[0]].analysis.as_ref()?;
    let pts: Vec<(f64, f64, Option<f64>)> = a
        .measures
        .lambda
        .iter()
        .map(|l| (l.x * 1e3, l.lambda + shift, None))
        .collect();
    // The fit over the slices it was fitted to (`Measures::lambda_fit_line`).
    let fit = a.measures.lambda_fit_line().map(|[p, q]| Line {
        label: None,
        points: vec![(p.0 * 1e3, p.1 + shift), (q.0 * 1e3, q.1 + shift)],
        colour: None,
        dashed: true,
    });
    Some((pts, fit))
}

fn main_dim(r: &StudyReport) -> usize {
    if r.densities(2).is_empty() {
        3
    } else {
        2
    }
}

/// The point of Fig. 1 (the paper's snapshot is at R = 1000, rho_v = 0.5,
/// its densest and most turbulent run): of the base condition in the main
/// dimension, the densest group, at its highest R; its first seed. The
/// report's build reads this point's last frame from its recording, when
/// the workspace holds it.
pub fn fig1_point(r: &StudyReport) -> Option<usize> {
    let dim = main_dim(r);
    r.groups
        .iter()
        .filter(|g| g.dim == dim && g.condition.is_empty())
        .max_by(|a, b| {
            (a.volume_fraction, a.reynolds)
                .partial_cmp(&(b.volume_fraction, b.reynolds))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .and_then(|g| g.points.first().copied())
}

/// Like the paper's Fig. 1: the particles of one run seen from above, the
/// two species in their colours, from the point of [`fig1_point`] (drawn
/// only when its recording was there when the report was built: a results
/// copy keeps no frame).
fn fig1(r: &StudyReport) -> Option<Figure> {
    let p = &r.points[fig1_point(r)?];
    let a = p.analysis.as_ref()?;
    let snap = a.snapshot.as_ref()?;
    Some(Figure {
        name: "fig1_snapshot".into(),
        caption: format!(
            "Like the paper's Fig. 1 (upper part, a section at the end of the channel): the {} particles with {} of seed {} at R_λ = {}, ρ_v = {}, at step {} (t = {} s), species 1 (blue) entering in the lower half of the inlet, species 2 (orange) in the upper; the flow runs left to right.",
            snap.x.len(),
            snap.x_window
                .map(|(a, b)| format!("{} mm < x < {} mm", s3(a * 1e3), s3(b * 1e3)))
                .unwrap_or_else(|| "any x".into()),
            p.seed,
            p.reynolds,
            p.volume_fraction,
            snap.step,
            s3(snap.time)
        ),
        svg: crate::plot::snapshot_svg(a).ok()??,
    })
}

/// The paper's x_s of its Fig. 2 inset [m] (tex l. 205), in its 25 mm box.
const FIG2_X: f64 = 0.007625;

/// Like the paper's Fig. 2: mu_i across y along two slices (the one
/// nearest the paper's x_s = 7.625 mm, or the same fraction of a shorter
/// box, and the last), and in the side panel the relative densities
/// rho_{i,1}, rho_{i,2} along the first, of one seed of the base condition
/// at the highest R at the paper's density 0.2 (else the lowest density).
fn fig2(r: &StudyReport) -> Option<Figure> {
    let dim = main_dim(r);
    let rhos = r.densities(dim);
    let rho = rhos
        .iter()
        .copied()
        .find(|&x| x == 0.2)
        .or(rhos.first().copied())?;
    let g = r
        .base_series(dim, rho)
        .into_iter()
        .filter(|g| r.points[g.points[0]].analysis.is_some())
        .max_by(|a, b| a.reynolds.total_cmp(&b.reynolds))?;
    let p = &r.points[g.points[0]];
    let a = p.analysis.as_ref()?;
    let (lx, ly) = (*a.lengths.first()?, *a.lengths.get(1)?);
    let rows = &a.measures.intervals;
    let mut xs: Vec<f64> = rows.iter().map(|i| i.x).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let want = if lx >= 0.02 {
        FIG2_X
    } else {
        FIG2_X / 0.025 * lx
    };
    let near = |x: f64| {
        xs.iter()
            .copied()
            .min_by(|p, q| (p - x).abs().total_cmp(&(q - x).abs()))
    };
    let (x1, x2) = (near(want)?, *xs.last()?);
    let across = |x: f64, f: &dyn Fn(&IntervalRow) -> Option<f64>| -> Points {
        rows.iter()
            .filter(|i| i.x == x)
            .filter_map(|i| Some(((i.y + 0.5 * ly) * 1e3, f(i)?, None)))
            .collect()
    };
    let mm = |x: f64| s3(x * 1e3);
    let mut c = Chart {
        title: format!(
            "μ_i across the channel, {dim}D, R_λ = {}, ρ_v = {rho} (seed {})",
            g.reynolds, p.seed
        ),
        xlabel: "y [mm]".into(),
        ylabel: "μ_i".into(),
        ..Default::default()
    };
    for (k, x) in [x1, x2].into_iter().enumerate() {
        c.series.push(Series {
            label: format!("x_s = {} mm", mm(x)),
            points: across(x, &|i| i.mu),
            joined: true,
            filled: k == 0,
            colour: k + 2,
        });
    }
    let mut inset = Chart {
        xlabel: "y [mm]".into(),
        ylabel: format!("ρ_i,1 (blue), ρ_i,2 (orange) at x_s = {} mm", mm(x1)),
        ..Default::default()
    };
    for (k, label) in ["species 1", "species 2"].into_iter().enumerate() {
        let rho = move |i: &IntervalRow| if k == 0 { i.rho1 } else { i.rho2 };
        inset.series.push(Series {
            label: label.into(),
            points: across(x1, &rho),
            joined: true,
            filled: true,
            // The species' colours of the snapshots (blue 1, orange 2).
            colour: k,
        });
    }
    c.inset = Some(Box::new(inset));
    Some(Figure {
        name: "fig2_mu".into(),
        caption: format!(
            "Like the paper's Fig. 2: μ_i across y along two slices (x_s = {} and {} mm; the paper's inset is at 7.625 mm of its 25 mm box) of seed {} at R_λ = {}, ρ_v = {rho}, n_s = {} intervals of {} mm, averaged over the analysed window (steps {} to {}); right panel (the paper's inset): the two species' relative densities ρ_i,1 and ρ_i,2 along the first slice.",
            mm(x1),
            mm(x2),
            p.seed,
            g.reynolds,
            a.geometry.ny,
            s3(ly / a.geometry.ny as f64 * 1e3),
            a.from_step,
            a.until_step,
        ),
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

/// Lambda(x) of each R of `condition` (the base for ""), like the paper's
/// Fig. 3a, with each fit drawn over the slices it was fitted to.
fn fig3a(r: &StudyReport, condition: &str, name: &str) -> Option<Figure> {
    let dim = main_dim(r);
    let rho = *r.densities(dim).first()?;
    let gs = r.series(dim, rho, condition);
    let first = gs
        .iter()
        .find_map(|g| r.points[g.points[0]].analysis.as_ref())?;
    let ns = first.geometry.ny;
    let max = gs
        .iter()
        .filter_map(|g| r.points[g.points[0]].analysis.as_ref())
        .flat_map(|a| a.measures.lambda.iter().map(|l| l.lambda))
        .fold(0.0f64, f64::max);
    let step = (0.25 * max).max(0.1);
    let what = if condition.is_empty() {
        String::new()
    } else {
        format!(", {}", super::model::condition_label(condition))
    };
    let mut c = Chart {
        title: format!(
            "Λ(x), {dim}D, ρ_v = {rho}{what} (curves shifted by {} each)",
            s3(step)
        ),
        xlabel: "x [mm]".into(),
        ylabel: "Λ + shift".into(),
        legend_upper_left: true,
        ..Default::default()
    };
    for (k, g) in gs.iter().enumerate() {
        let shift = step * k as f64;
        let Some((pts, fit)) = lambda_points(g, r, shift) else {
            continue;
        };
        c.series.push(Series {
            label: format!("R_λ = {} (+{})", g.reynolds, s3(shift)),
            points: pts,
            filled: false,
            joined: false,
            colour: k,
        });
        if let Some(mut f) = fit {
            f.colour = Some(k);
            c.lines.push(f);
        }
    }
    if c.series.is_empty() {
        return None;
    }
    c.lines.push(Line {
        label: Some("linear fits".into()),
        points: vec![],
        colour: None,
        dashed: true,
    });
    let sat = crate::analysis::measures::LAMBDA_SATURATION;
    Some(Figure {
        name: name.into(),
        caption: format!("Like the paper's Fig. 3a: the size Λ of the mixing zone along the channel at ρ_v = {rho}{what} for each R_λ (first seed), n_s = {ns} intervals of {} mm, with its linear fit (dashed) drawn over the slices it was fitted to: those without an empty interval and with Λ <= {} n_s = {} (beyond, Λ saturates toward n_s as the mixing zone reaches the walls); curves shifted vertically as in the paper.", s3(first.geometry.lengths[1] / ns as f64 * 1e3), sat, s3(sat * ns as f64)),
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

fn fig3b(r: &StudyReport) -> Option<Figure> {
    let dim = main_dim(r);
    // The R with the most densities (the highest R among equals).
    let mut best: Option<(usize, f64)> = None;
    for g in r
        .groups
        .iter()
        .filter(|g| g.dim == dim && g.condition.is_empty())
    {
        let n = r
            .groups
            .iter()
            .filter(|h| h.dim == dim && h.condition.is_empty() && h.reynolds == g.reynolds)
            .count();
        if best.is_none_or(|b| n > b.0 || (n == b.0 && g.reynolds > b.1)) {
            best = Some((n, g.reynolds));
        }
    }
    let (n, re) = best?;
    let mut gs: Vec<&Group> = r
        .groups
        .iter()
        .filter(|g| g.dim == dim && g.condition.is_empty() && g.reynolds == re)
        .collect();
    gs.sort_by(|a, b| a.volume_fraction.total_cmp(&b.volume_fraction));
    let mut c = Chart {
        title: format!("Λ(x), {dim}D, R_λ = {re}, by density"),
        xlabel: "x [mm]".into(),
        ylabel: "Λ".into(),
        legend_upper_left: true,
        ..Default::default()
    };
    for (k, g) in gs.iter().enumerate() {
        let Some((pts, fit)) = lambda_points(g, r, 0.0) else {
            continue;
        };
        c.series.push(Series {
            label: format!("ρ_v = {}", g.volume_fraction),
            points: pts,
            colour: k,
            ..Default::default()
        });
        if let Some(mut f) = fit {
            f.colour = Some(k);
            c.lines.push(f);
        }
    }
    if n >= 2 {
        let inset = Chart {
            xlabel: "ρ_v".into(),
            ylabel: "dΛ/dx [1/m]".into(),
            series: vec![Series {
                label: String::new(),
                points: gs
                    .iter()
                    .filter_map(|g| g.slope.as_ref().map(|s| (g.volume_fraction, s.value, s.se)))
                    .collect(),
                filled: true,
                joined: true,
                colour: 0,
            }],
            ..Default::default()
        };
        c.inset = Some(Box::new(inset));
    }
    Some(Figure {
        name: "fig3b_density".into(),
        caption: format!(
            "Like the paper's Fig. 3b: Λ(x) at R_λ = {re} for each density{}",
            if n >= 2 {
                "; right panel (the paper's inset): the slope dΛ/dx against ρ_v (error bars: see claim 2's table)."
            } else {
                " (one density only: no inset)."
            }
        ),
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

fn fig4(r: &StudyReport, rate: bool) -> Option<Figure> {
    let mut c = Chart {
        title: if rate {
            "Box-independent growth rate (L_y/n_s) dΛ/dx against R_λ".into()
        } else {
            "dΛ/dx against R_λ (2D open, 3D filled)".into()
        },
        xlabel: "R_λ".into(),
        ylabel: if rate {
            "(L_y/n_s) dΛ/dx".into()
        } else {
            "dΛ/dx [1/m]".into()
        },
        legend_upper_left: true,
        ..Default::default()
    };
    let mut k = 0;
    for dim in [2, 3] {
        for rho in r.densities(dim) {
            let gs = r.base_series(dim, rho);
            let pts: Vec<(f64, f64, Option<f64>)> = gs
                .iter()
                .filter_map(|g| {
                    let e = if rate {
                        g.rate.as_ref()?
                    } else {
                        g.slope.as_ref()?
                    };
                    Some((g.reynolds, e.value, e.se))
                })
                .collect();
            if pts.is_empty() {
                continue;
            }
            let with_err: Vec<(f64, f64, f64)> =
                pts.iter().filter_map(|p| Some((p.0, p.1, p.2?))).collect();
            if let Some(h) = hinge(&with_err) {
                let (lo, hi) = (pts[0].0, pts[pts.len() - 1].0);
                let mut line = vec![(lo, h.plateau + h.rise * (lo - h.rc).min(0.0))];
                if h.rc > lo && h.rc < hi {
                    line.push((h.rc, h.plateau));
                }
                line.push((hi, h.plateau));
                c.lines.push(Line {
                    label: Some(format!("{dim}D two-regime fit, R_c = {}", s3(h.rc))),
                    points: line,
                    colour: Some(k),
                    dashed: true,
                });
            }
            c.series.push(Series {
                label: format!("{dim}D, ρ_v = {rho}"),
                points: pts,
                filled: dim == 3,
                joined: false,
                colour: k,
            });
            k += 1;
        }
    }
    if c.series.is_empty() {
        return None;
    }
    Some(Figure {
        name: if rate {
            "fig4b_rate".into()
        } else {
            "fig4_slope".into()
        },
        caption: if rate {
            "dΛ/dx times the interval width L_y/n_s (the growth in interval widths per unit length), which compares boxes of different width; claim 4 uses it.".into()
        } else {
            "Like the paper's Fig. 4: the slope dΛ/dx of the linear fits against R_λ, 2D open and 3D filled symbols, base condition, with the two-regime fit (dashed). Error bars: standard error over seeds, or the within-run block error for one seed.".into()
        },
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

fn fig5(r: &StudyReport) -> Option<Figure> {
    let rho = *r.densities(2).first()?;
    let gs = r.base_series(2, rho);
    let mut c = Chart {
        title: format!("D(x, R_λ) / D(x_ref, R_λ), 2D, ρ_v = {rho}"),
        xlabel: "x [mm]".into(),
        ylabel: "D / D(x_ref)".into(),
        legend_upper_left: true,
        ..Default::default()
    };
    for (k, g) in gs.iter().enumerate() {
        let Some(a) = r.points[g.points[0]].analysis.as_ref() else {
            continue;
        };
        let pts: Vec<(f64, f64, Option<f64>)> = a
            .measures
            .dispersion
            .iter()
            .filter_map(|d| Some((d.x * 1e3, d.d_over_ref?, d.d_over_ref_se)))
            .collect();
        if pts.is_empty() {
            continue;
        }
        c.series.push(Series {
            label: format!("R_λ = {}", g.reynolds),
            points: pts,
            colour: k,
            joined: true,
            ..Default::default()
        });
    }
    if c.series.is_empty() {
        return None;
    }
    let dref: Vec<(f64, f64, Option<f64>)> = gs
        .iter()
        .filter_map(|g| {
            g.d_ref
                .as_ref()
                .filter(|d| d.value > 0.0)
                .map(|d| (g.reynolds, d.value, d.se))
        })
        .collect();
    if dref.len() >= 2 {
        let mut inset = Chart {
            xlabel: "R_λ".into(),
            ylabel: "D(x_ref) [m²/s]".into(),
            logx: true,
            logy: true,
            series: vec![Series {
                points: dref.clone(),
                filled: true,
                ..Default::default()
            }],
            ..Default::default()
        };
        // The R^2 law through the geometric centre of the points.
        let n = dref.len() as f64;
        let lx = dref.iter().map(|p| p.0.ln()).sum::<f64>() / n;
        let ly = dref.iter().map(|p| p.1.ln()).sum::<f64>() / n;
        let (a, b) = (dref[0].0, dref[dref.len() - 1].0);
        inset.lines.push(Line {
            label: None,
            points: [a, b]
                .iter()
                .map(|&x| (x, (ly + 2.0 * (x.ln() - lx)).exp()))
                .collect(),
            colour: None,
            dashed: true,
        });
        c.inset = Some(Box::new(inset));
    }
    Some(Figure {
        name: "fig5_dispersion".into(),
        caption: "Like the paper's Fig. 5: the dispersion coefficient along the channel rescaled by its value at x_ref, per R_λ (error bars from the erfinv fits); right panel (the paper's inset): D(x_ref) against R_λ, log-log, with the R² law of the paper (dashed) through the points' centre.".into(),
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

/// The base condition's MSD tables that the two MSD figures draw: for each
/// dimension its first density, then every R_lambda in order, each with the
/// first seed's table. One walk for both figures, so that their series
/// (and colours) stay in the same order.
fn base_msds(r: &StudyReport) -> Vec<(usize, f64, &crate::analysis::msd::Msd)> {
    let mut out = Vec::new();
    for dim in [2, 3] {
        let Some(&rho) = r.densities(dim).first() else {
            continue;
        };
        for g in r.base_series(dim, rho) {
            if let Some(ms) = r.points[g.points[0]]
                .analysis
                .as_ref()
                .and_then(|a| a.msd.as_ref())
            {
                out.push((dim, g.reynolds, ms));
            }
        }
    }
    out
}

fn fig6(r: &StudyReport) -> Option<Figure> {
    let mut c = Chart {
        title: "Lateral MSD since entry, free particles (base condition)".into(),
        xlabel: "time since entry t [ms]".into(),
        ylabel: "⟨(y − y_entry)²⟩ [m²]".into(),
        logx: true,
        logy: true,
        legend_upper_left: true,
        ..Default::default()
    };
    let mut k = 0;
    let mut anchor: Option<(f64, f64)> = None;
    for (dim, reynolds, ms) in base_msds(r) {
        let pts: Vec<(f64, f64, Option<f64>)> = ms
            .rows
            .iter()
            .filter(|x| x.msd > 0.0 && x.particles >= 10)
            .map(|x| (x.lag * 1e3, x.msd, None))
            .collect();
        if pts.is_empty() {
            continue;
        }
        anchor = anchor.or(Some((pts[0].0, pts[0].1)));
        c.series.push(Series {
            label: format!("{dim}D R_λ = {reynolds}"),
            points: pts,
            filled: dim == 3,
            joined: true,
            colour: k,
        });
        k += 1;
    }
    let (t0, m0) = anchor?;
    let t1 = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .fold(t0, f64::max);
    for (p, name) in [
        (4.0, "∝ t⁴ (velocity building up)"),
        (2.0, "∝ t² (ballistic)"),
        (1.0, "∝ t (diffusive)"),
    ] {
        c.lines.push(Line {
            label: Some(name.into()),
            points: vec![(t0, m0), (t1, m0 * (t1 / t0).powf(p))],
            colour: None,
            dashed: p != 4.0,
        });
    }
    Some(Figure {
        name: "fig6_msd".into(),
        caption: "Mean-squared lateral displacement of single particles since their exact entry (free particles: not yet reflected at a side boundary), with the power laws of the three regimes from the first point (grey).".into(),
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

fn fig6b(r: &StudyReport) -> Option<Figure> {
    let mut c = Chart {
        title: "Lateral MSD against the distance travelled since entry (base condition)".into(),
        xlabel: "distance travelled x − x_entry [mm]".into(),
        ylabel: "⟨(y − y_entry)²⟩ [m²]".into(),
        logx: true,
        logy: true,
        legend_upper_left: true,
        ..Default::default()
    };
    for (k, (dim, reynolds, ms)) in base_msds(r).into_iter().enumerate() {
        for (rows, refl) in [
            (&ms.distance_rows, false),
            (&ms.reflected_distance_rows, true),
        ] {
            let pts: Vec<(f64, f64, Option<f64>)> = rows
                .iter()
                .filter(|x| x.msd > 0.0 && x.distance > 0.0 && x.particles >= 10)
                .map(|x| (x.distance * 1e3, x.msd, None))
                .collect();
            if pts.is_empty() {
                continue;
            }
            c.series.push(Series {
                label: format!(
                    "{dim}D R_λ = {reynolds}{}",
                    if refl { ", reflected" } else { "" }
                ),
                points: pts,
                filled: !refl,
                joined: !refl,
                colour: k,
            });
        }
    }
    if c.series.is_empty() {
        return None;
    }
    Some(Figure {
        name: "fig6b_msd_distance".into(),
        caption: "The same MSD against the distance travelled since entry: free particles filled and joined, particles reflected at a side boundary open (their displacement is folded back by the boundary).".into(),
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

fn fig7(r: &StudyReport) -> Option<Figure> {
    if r.controls.is_empty() {
        return None;
    }
    let mut c = Chart {
        title: "Controls: dΛ/dx of the control over the base".into(),
        xlabel: "R_λ".into(),
        ylabel: "dΛ/dx control / base (log)".into(),
        logy: true,
        legend_upper_left: true,
        ..Default::default()
    };
    // One series per control, dimension and density.
    let mut keys: Vec<(String, usize, u64)> = Vec::new();
    for row in &r.controls {
        let k = (
            row.condition.clone(),
            row.dim,
            row.volume_fraction.to_bits(),
        );
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for (n, (cond, dim, rho)) in keys.iter().enumerate() {
        let mut pts: Vec<(f64, f64, Option<f64>)> = r
            .controls
            .iter()
            .filter(|x| {
                &x.condition == cond && x.dim == *dim && x.volume_fraction.to_bits() == *rho
            })
            .filter_map(|x| {
                x.slope_ratio
                    .as_ref()
                    .filter(|q| q.value > 0.0)
                    .map(|q| (x.reynolds, q.value, q.se))
            })
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        for p in &pts {
            lo = lo.min(p.0);
            hi = hi.max(p.0);
        }
        c.series.push(Series {
            label: format!("{cond} ({dim}D, ρ_v = {})", f64::from_bits(*rho)),
            points: pts,
            filled: *dim == 3,
            joined: true,
            colour: n,
        });
    }
    if !lo.is_finite() {
        return None;
    }
    // Log scale only where the ratios span more than a factor 3 (a narrow
    // log axis gets almost no tick labels).
    let ys: Vec<f64> = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .collect();
    let (ymin, ymax) = ys
        .iter()
        .fold((1.0f64, 1.0f64), |(a, b), &y| (a.min(y), b.max(y)));
    c.logy = ymax / ymin > 3.0;
    if !c.logy {
        c.ylabel = "dΛ/dx control / base".into();
    }
    c.lines.push(Line {
        label: Some("no change".into()),
        points: vec![(lo, 1.0), (hi, 1.0)],
        colour: None,
        dashed: true,
    });
    Some(Figure {
        name: "fig7_controls".into(),
        caption: "Each control's dΛ/dx over the base's at the same dimension, R_λ and density (log scale where the ratios span more than a factor 3; error bars propagated from both).".into(),
        svg: svg(&c, size_of(&c)).ok()?,
    })
}

/// The contacts-off control's condition, whose Lambda(x) has a figure of
/// its own (it saturates in the paper's box).
pub const CONTACTS_OFF: &str = "physics.contacts=false";

/// Every figure the report's data allow.
pub fn figures(r: &StudyReport) -> Vec<Figure> {
    [
        fig1(r),
        fig2(r),
        fig3a(r, "", "fig3a_lambda"),
        fig3a(r, CONTACTS_OFF, "fig3a_lambda_contacts_off"),
        fig3b(r),
        fig4(r, false),
        fig4(r, true),
        fig5(r),
        fig6(r),
        fig6b(r),
        fig7(r),
    ]
    .into_iter()
    .flatten()
    .collect()
}
