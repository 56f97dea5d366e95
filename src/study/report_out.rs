//! Writing the reproduction report: the figures (SVG, drawn like the
//! paper's), `report.html` (one self-contained page, figures inline),
//! `report.md` (the same for a repository, figures as files beside it) and
//! every number as CSV and JSON.

use super::report::{condition_label, Group, StudyReport, Verdict};
use super::StudyError;
use crate::analysis::output::sig;
use crate::plot::chart::{svg, Chart, Line, Series};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn s3(v: f64) -> String {
    sig(v, 3)
}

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
    let fit = a.measures.lambda_fit.as_ref().map(|f| {
        let (x0, x1) = (
            a.measures.lambda.first().map(|l| l.x).unwrap_or(0.0),
            a.measures.lambda.last().map(|l| l.x).unwrap_or(0.0),
        );
        Line {
            label: None,
            points: vec![
                (x0 * 1e3, f.intercept + f.slope * x0 + shift),
                (x1 * 1e3, f.intercept + f.slope * x1 + shift),
            ],
            colour: None,
            dashed: true,
        }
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

fn fig3a(r: &StudyReport) -> Option<Figure> {
    let dim = main_dim(r);
    let rho = *r.densities(dim).first()?;
    let gs = r.base_series(dim, rho);
    let max = gs
        .iter()
        .filter_map(|g| r.points[g.points[0]].analysis.as_ref())
        .flat_map(|a| a.measures.lambda.iter().map(|l| l.lambda))
        .fold(0.0f64, f64::max);
    let step = (0.25 * max).max(0.1);
    let mut c = Chart {
        title: format!(
            "Λ(x), {dim}D, ρ_v = {rho} (curves shifted by {} each)",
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
    Some(Figure {
        name: "fig3a_lambda".into(),
        caption: format!("Like the paper's Fig. 3a: the size Λ of the mixing zone along the channel at ρ_v = {rho} for each R_λ, with its linear fit (dashed); curves shifted vertically as in the paper."),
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
            if let Some(h) = super::claims::hinge(&with_err) {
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

/// Every figure the report's data allow.
pub fn figures(r: &StudyReport) -> Vec<Figure> {
    [
        fig3a(r),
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

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn md_cell(s: &str) -> String {
    s.replace('|', "\\|")
}

/// One piece of the report's text, rendered the same way into markdown
/// and HTML (so that the two pages cannot drift apart).
enum Block {
    /// A heading: level, text, anchor id.
    Heading(usize, String, Option<String>),
    /// A paragraph; `class` colours it in HTML (a verdict); `bold_prefix`
    /// is set in bold before the text.
    Para {
        bold_prefix: Option<String>,
        text: String,
        class: Option<String>,
    },
    /// A bulleted list.
    List(Vec<String>),
    /// A table: id, header, rows; `verdict_col` holds verdict words to colour.
    Table {
        id: Option<String>,
        head: Vec<String>,
        rows: Vec<Vec<String>>,
        verdict_col: Option<usize>,
    },
    /// A figure by name.
    Fig(String),
    /// Preformatted text.
    Pre(String),
}

fn para(text: impl Into<String>) -> Block {
    Block::Para {
        bold_prefix: None,
        text: text.into(),
        class: None,
    }
}

fn labelled(label: &str, text: impl Into<String>) -> Block {
    Block::Para {
        bold_prefix: Some(label.to_string()),
        text: text.into(),
        class: None,
    }
}

fn table(head: &[&str], rows: Vec<Vec<String>>) -> Block {
    Block::Table {
        id: None,
        head: head.iter().map(|h| h.to_string()).collect(),
        rows,
        verdict_col: None,
    }
}

fn show(e: &Option<super::report::Est>) -> String {
    e.as_ref().map(|q| q.show()).unwrap_or_else(|| "-".into())
}

const ERROR_BARS: &str = "Error bars: the standard error of the mean over seeds where a point has two or more seeds; for one seed, the standard error over 4 time blocks of the analysed window, a lower bound (the tracer pool's velocities stay correlated over T_L, about three transits, longer than a block). Each table says which.";

/// The report as blocks: the claims table first, one section per claim,
/// the controls, the points, the missing points, the study file.
fn blocks(r: &StudyReport, study_toml: &str) -> Vec<Block> {
    let mut b = vec![
        Block::Heading(1, format!("Reproduction report: study {}", r.study), None),
        para(r.description.clone()),
        para(format!(
            "Made {} by {} from the workspace {}. Points: {}. Core-hours left in the study: {}.",
            r.made,
            r.chanmix,
            r.workspace,
            r.states
                .iter()
                .map(|(k, v)| format!("{v} {k}"))
                .collect::<Vec<_>>()
                .join(", "),
            s3(r.core_hours_left)
        )),
        Block::Heading(2, "Claims".into(), None),
        Block::Table {
            id: Some("claims".into()),
            head: ["#", "claim", "verdict", "why"].map(String::from).to_vec(),
            rows: r
                .claims
                .iter()
                .map(|c| {
                    vec![
                        c.number.to_string(),
                        c.title.clone(),
                        c.verdict.word().to_string(),
                        c.why.clone(),
                    ]
                })
                .collect(),
            verdict_col: Some(2),
        },
        para(ERROR_BARS),
    ];
    for c in &r.claims {
        b.push(Block::Heading(
            2,
            format!("Claim {}: {}", c.number, c.title),
            Some(format!("claim{}", c.number)),
        ));
        b.push(labelled(&format!("Paper ({}):", c.figure), c.paper.clone()));
        b.push(labelled(
            "Criterion (fixed in src/study/claims.rs):",
            c.criterion.clone(),
        ));
        b.push(Block::Para {
            bold_prefix: Some(format!("Verdict: {} —", c.verdict.word())),
            text: c.why.clone(),
            class: Some(c.verdict.word().to_string()),
        });
        if !c.evidence.is_empty() {
            b.push(Block::List(c.evidence.clone()));
        }
        if let Some((head, rows)) = &c.table {
            b.push(Block::Table {
                id: None,
                head: head.clone(),
                rows: rows.clone(),
                verdict_col: None,
            });
        }
        for f in &c.figures {
            b.push(Block::Fig(f.clone()));
        }
    }
    b.push(Block::Heading(2, "Controls".into(), None));
    if r.controls.is_empty() {
        b.push(para("The study holds no control (no axis other than dim, R, density and seed differs from the base)."));
    } else {
        let rows = r
            .controls
            .iter()
            .map(|c| {
                vec![
                    c.condition.clone(),
                    format!("{}D", c.dim),
                    c.reynolds.to_string(),
                    c.volume_fraction.to_string(),
                    show(&c.slope_ratio),
                    show(&c.d_ref_ratio),
                    format!(
                        "{} / {}",
                        show(&c.msd_exponents.0),
                        show(&c.msd_exponents.1)
                    ),
                    c.statement.clone(),
                ]
            })
            .collect();
        b.push(table(
            &[
                "control",
                "dim",
                "R_λ",
                "ρ_v",
                "dΛ/dx ratio",
                "D(x_ref) ratio",
                "MSD α control / base",
                "what changes",
            ],
            rows,
        ));
    }
    b.push(Block::Heading(2, "Points".into(), None));
    let rows = r
        .points
        .iter()
        .map(|p| {
            vec![
                p.id[..8.min(p.id.len())].to_string(),
                p.label.clone(),
                p.state.clone(),
                p.slope.map(s3).unwrap_or_else(|| "-".into()),
                p.r2.map(|v| format!("{v:.4}"))
                    .unwrap_or_else(|| "-".into()),
                p.d_ref.map(s3).unwrap_or_else(|| "-".into()),
                p.msd_exponent
                    .map(|e| s3(e.0))
                    .unwrap_or_else(|| "-".into()),
                p.excluded.clone().unwrap_or_default(),
            ]
        })
        .collect();
    b.push(table(
        &[
            "id",
            "point",
            "state",
            "dΛ/dx [1/m]",
            "R²",
            "D(x_ref) [m²/s]",
            "MSD α",
            "excluded because",
        ],
        rows,
    ));
    if !r.missing.is_empty() {
        let total: f64 = r.missing.iter().map(|m| m.core_hours).sum();
        b.push(Block::Heading(
            2,
            "Missing points (the cluster's work)".into(),
            None,
        ));
        b.push(para(format!(
            "The paper's R_λ values (Table I) that this study lacks, for each dimension, density and condition it holds; one seed each, at this study's run length: {} core-hours in all at {}.",
            s3(total),
            r.rate
        )));
        let rows = r
            .missing
            .iter()
            .map(|m| {
                vec![
                    format!("{}D", m.dim),
                    m.reynolds.to_string(),
                    m.volume_fraction.to_string(),
                    condition_label(&m.condition),
                    s3(m.core_hours),
                ]
            })
            .collect();
        b.push(table(
            &["dim", "R_λ", "ρ_v", "condition", "core-hours"],
            rows,
        ));
    }
    for n in &r.notes {
        b.push(labelled("Note:", n.clone()));
    }
    b.push(Block::Heading(2, "The study".into(), None));
    b.push(Block::Pre(study_toml.trim_end().to_string()));
    b
}

/// The report as markdown, figures as the SVG files beside it.
pub fn markdown(r: &StudyReport, figs: &[Figure], study_toml: &str) -> String {
    let mut s = String::new();
    for b in blocks(r, study_toml) {
        match b {
            Block::Heading(level, text, _) => {
                let _ = writeln!(s, "{} {}\n", "#".repeat(level), text);
            }
            Block::Para {
                bold_prefix, text, ..
            } => match bold_prefix {
                Some(p) => {
                    let _ = writeln!(s, "**{p}** {text}\n");
                }
                None => {
                    let _ = writeln!(s, "{text}\n");
                }
            },
            Block::List(items) => {
                for i in items {
                    let _ = writeln!(s, "- {i}");
                }
                s.push('\n');
            }
            Block::Table {
                head,
                rows,
                verdict_col,
                ..
            } => {
                let _ = writeln!(
                    s,
                    "| {} |\n|{}",
                    head.join(" | "),
                    "---|".repeat(head.len())
                );
                for row in rows {
                    let cells: Vec<String> = row
                        .iter()
                        .enumerate()
                        .map(|(k, x)| {
                            if Some(k) == verdict_col {
                                format!("**{}**", md_cell(x))
                            } else {
                                md_cell(x)
                            }
                        })
                        .collect();
                    let _ = writeln!(s, "| {} |", cells.join(" | "));
                }
                s.push('\n');
            }
            Block::Fig(name) => {
                if let Some(f) = figs.iter().find(|f| f.name == name) {
                    let _ = writeln!(s, "![{}]({}.svg)\n\n*{}*\n", f.name, f.name, f.caption);
                }
            }
            Block::Pre(text) => {
                let _ = writeln!(s, "```toml\n{text}\n```");
            }
        }
    }
    s
}

/// The report as one self-contained HTML page, figures inline.
pub fn html(r: &StudyReport, figs: &[Figure], study_toml: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Reproduction report: {}</title>\n<style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}}table{{border-collapse:collapse;margin:1em 0;font-size:0.92em}}td,th{{border:1px solid #bbb;padding:3px 7px;text-align:left;vertical-align:top}}th{{background:#eee}}.reproduced{{background:#d4f0d4}}.contradicted{{background:#f6d2d2}}.inconclusive{{background:#f3ecc8}}figure{{margin:1.5em 0}}figure svg{{max-width:100%;height:auto;border:1px solid #ddd}}figcaption{{font-size:0.9em;color:#444}}pre{{background:#f5f5f5;padding:1em;overflow-x:auto}}</style></head><body>\n",
        esc(&r.study)
    );
    for b in blocks(r, study_toml) {
        match b {
            Block::Heading(level, text, id) => {
                let id = id.map(|i| format!(" id=\"{i}\"")).unwrap_or_default();
                let _ = writeln!(s, "<h{level}{id}>{}</h{level}>", esc(&text));
            }
            Block::Para {
                bold_prefix,
                text,
                class,
            } => {
                let class = class.map(|c| format!(" class=\"{c}\"")).unwrap_or_default();
                let prefix = bold_prefix
                    .map(|p| format!("<b>{}</b> ", esc(&p)))
                    .unwrap_or_default();
                let _ = writeln!(s, "<p{class}>{prefix}{}</p>", esc(&text));
            }
            Block::List(items) => {
                s.push_str("<ul>");
                for i in items {
                    let _ = write!(s, "<li>{}</li>", esc(&i));
                }
                s.push_str("</ul>\n");
            }
            Block::Table {
                id,
                head,
                rows,
                verdict_col,
            } => {
                let id = id.map(|i| format!(" id=\"{i}\"")).unwrap_or_default();
                let _ = write!(s, "<table{id}><thead><tr>");
                for h in &head {
                    let _ = write!(s, "<th>{}</th>", esc(h));
                }
                s.push_str("</tr></thead><tbody>\n");
                for row in rows {
                    s.push_str("<tr>");
                    for (k, x) in row.iter().enumerate() {
                        if Some(k) == verdict_col {
                            let _ = write!(s, "<td class=\"{}\"><b>{}</b></td>", esc(x), esc(x));
                        } else {
                            let _ = write!(s, "<td>{}</td>", esc(x));
                        }
                    }
                    s.push_str("</tr>\n");
                }
                s.push_str("</tbody></table>\n");
            }
            Block::Fig(name) => {
                if let Some(f) = figs.iter().find(|f| f.name == name) {
                    let body = f.svg.find("<svg").map(|i| &f.svg[i..]).unwrap_or(&f.svg);
                    let _ = writeln!(
                        s,
                        "<figure id=\"{}\" class=\"figure\">{}<figcaption>{}</figcaption></figure>",
                        f.name,
                        body,
                        esc(&f.caption)
                    );
                }
            }
            Block::Pre(text) => {
                let _ = writeln!(s, "<pre>{}</pre>", esc(&text));
            }
        }
    }
    s.push_str("</body></html>\n");
    s
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:e}")).unwrap_or_default()
}

/// The CSV tables: (file name, contents).
pub fn csv(r: &StudyReport) -> Vec<(String, String)> {
    let mut claims = String::from("number,title,verdict,why\n");
    for c in &r.claims {
        let _ = writeln!(
            claims,
            "{},{},{},{}",
            c.number,
            csv_field(&c.title),
            c.verdict.word(),
            csv_field(&c.why)
        );
    }
    let mut groups = String::from("dim,reynolds,volume_fraction,condition,seeds,slope_per_m,slope_se,rate,rate_se,d_ref_m2_s,d_ref_se,msd_exponent,msd_exponent_se,error_from,r2_min\n");
    for g in &r.groups {
        let e = |x: &Option<super::report::Est>| {
            (
                opt(x.as_ref().map(|v| v.value)),
                opt(x.as_ref().and_then(|v| v.se)),
            )
        };
        let (a, b) = e(&g.slope);
        let (c, d) = e(&g.rate);
        let (f, h) = e(&g.d_ref);
        let (i, j) = e(&g.msd_exponent);
        let _ = writeln!(
            groups,
            "{},{},{},{},{},{a},{b},{c},{d},{f},{h},{i},{j},{},{}",
            g.dim,
            g.reynolds,
            g.volume_fraction,
            csv_field(&g.condition),
            g.seeds.len(),
            csv_field(
                &g.slope
                    .as_ref()
                    .map(|s| s.error_from.clone())
                    .unwrap_or_default()
            ),
            opt(g.r2_min)
        );
    }
    let mut points = String::from("id,label,dim,reynolds,volume_fraction,seed,condition,state,slope_per_m,slope_fit_se,slope_block_mean,slope_block_se,r2,entrance_length_m,d_ref_m2_s,d_ref_block_se,msd_exponent,msd_exponent_se,core_hours_left,excluded\n");
    for p in &r.points {
        let _ = writeln!(
            points,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            p.id,
            csv_field(&p.label),
            p.dim,
            p.reynolds,
            p.volume_fraction,
            p.seed,
            csv_field(&p.condition),
            p.state,
            opt(p.slope),
            opt(p.slope_fit_se),
            opt(p.slope_blocks.map(|b| b.0)),
            opt(p.slope_blocks.map(|b| b.1)),
            opt(p.r2),
            opt(p.entrance_length),
            opt(p.d_ref),
            opt(p.d_ref_block_se),
            opt(p.msd_exponent.map(|e| e.0)),
            opt(p.msd_exponent.and_then(|e| e.1)),
            p.core_hours_left,
            csv_field(p.excluded.as_deref().unwrap_or(""))
        );
    }
    let mut controls = String::from("condition,dim,reynolds,volume_fraction,slope_ratio,slope_ratio_se,slope_z,d_ref_ratio,d_ref_ratio_se,statement\n");
    for c in &r.controls {
        let _ = writeln!(
            controls,
            "{},{},{},{},{},{},{},{},{},{}",
            csv_field(&c.condition),
            c.dim,
            c.reynolds,
            c.volume_fraction,
            opt(c.slope_ratio.as_ref().map(|q| q.value)),
            opt(c.slope_ratio.as_ref().and_then(|q| q.se)),
            opt(c.slope_z),
            opt(c.d_ref_ratio.as_ref().map(|q| q.value)),
            opt(c.d_ref_ratio.as_ref().and_then(|q| q.se)),
            csv_field(&c.statement)
        );
    }
    let mut missing = String::from("dim,reynolds,volume_fraction,condition,core_hours\n");
    for m in &r.missing {
        let _ = writeln!(
            missing,
            "{},{},{},{},{}",
            m.dim,
            m.reynolds,
            m.volume_fraction,
            csv_field(&m.condition),
            m.core_hours
        );
    }
    vec![
        ("claims.csv".into(), claims),
        ("groups.csv".into(), groups),
        ("points.csv".into(), points),
        ("controls.csv".into(), controls),
        ("missing.csv".into(), missing),
    ]
}

/// Writes the report into `out` (created if needed); returns the files.
pub fn write(r: &StudyReport, study_toml: &str, out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    std::fs::create_dir_all(out).map_err(|e| StudyError::io(out, e))?;
    let figs = figures(r);
    let mut files = Vec::new();
    let mut put = |name: &str, text: &str| -> Result<(), StudyError> {
        let p = out.join(name);
        super::workspace::write_file(&p, text)?;
        files.push(p);
        Ok(())
    };
    for f in &figs {
        put(&format!("{}.svg", f.name), &f.svg)?;
    }
    put("report.md", &markdown(r, &figs, study_toml))?;
    put("report.html", &html(r, &figs, study_toml))?;
    for (name, text) in csv(r) {
        put(&name, &text)?;
    }
    put(
        "report.json",
        &serde_json::to_string_pretty(r).expect("report to json"),
    )?;
    Ok(files)
}

impl Verdict {
    /// Counts of each verdict, for a one-line summary.
    pub fn tally(claims: &[super::report::Claim]) -> String {
        let n = |v: Verdict| claims.iter().filter(|c| c.verdict == v).count();
        format!(
            "{} reproduced, {} contradicted, {} inconclusive",
            n(Verdict::Reproduced),
            n(Verdict::Contradicted),
            n(Verdict::Inconclusive)
        )
    }
}
