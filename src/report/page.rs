//! The report's page: the text as blocks, rendered into `report.md` (for
//! a repository, figures as files beside it) and `report.html` (one
//! self-contained page, figures inline) from the same blocks, so that the
//! two pages cannot drift apart.

use super::claims::common::show_with_dof;
use super::figures::Figure;
use super::model::{condition_label, StudyReport, SubTest, Verdict};
use super::stats::sig3 as s3;
use super::stats::{show_p, Est};
use std::fmt::Write as _;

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

fn show(e: &Option<Est>) -> String {
    e.as_ref().map(|q| q.show()).unwrap_or_else(|| "-".into())
}

/// One row of a claim's tests table.
fn test_row(t: &SubTest) -> Vec<String> {
    let p = |v: Option<f64>| v.map(show_p).unwrap_or_else(|| "-".into());
    vec![
        t.what.clone(),
        t.test.clone(),
        t.margin.clone(),
        t.estimate
            .as_ref()
            .map(show_with_dof)
            .unwrap_or_else(|| "-".into()),
        t.estimate
            .as_ref()
            .and_then(|e| e.interval())
            .map(|(a, b)| format!("{} .. {}", s3(a), s3(b)))
            .unwrap_or_else(|| "-".into()),
        p(t.p_for),
        p(t.p_against_holm),
        match t.outcome {
            Verdict::Reproduced => "reproduced".into(),
            Verdict::Contradicted => "contradicted".into(),
            Verdict::Inconclusive if t.note.is_empty() => "inconclusive".into(),
            Verdict::Inconclusive => format!("inconclusive: {}", t.note),
        },
    ]
}

/// The analysis geometry of each box in the study (n_s, the interval
/// width, the slices, x_ref, the analysed window), from its first analysed
/// point: every number of a claim is measured on these.
fn measured(r: &StudyReport) -> Vec<String> {
    let mut seen: Vec<(usize, Vec<u64>)> = Vec::new();
    let mut out = Vec::new();
    for p in r.points.iter().filter(|p| p.excluded.is_none()) {
        let Some(a) = p.analysis.as_ref() else {
            continue;
        };
        let key = (p.dim, a.lengths.iter().map(|l| l.to_bits()).collect());
        if seen.contains(&key) {
            continue;
        }
        seen.push(key);
        let g = &a.geometry;
        let mm = |x: f64| s3(x * 1e3);
        let box_mm: Vec<String> = a.lengths.iter().map(|&l| mm(l)).collect();
        let ly = a.lengths.get(1).copied().unwrap_or(f64::NAN);
        let spacing = match g.slices.as_slice() {
            [first, second, ..] => format!(", every {} mm", mm(second.x_lo - first.x_lo)),
            _ => String::new(),
        };
        let transit = p.scales.transit;
        let window = if transit > 0.0 && a.dt > 0.0 {
            let t = |step: u64| s3(step as f64 * a.dt / transit);
            format!(
                "{} to {} transits L_x/<u_s> (at R = {}, steps {} to {} of dt = {} s)",
                t(a.from_step),
                t(a.until_step),
                s3(p.reynolds),
                a.from_step,
                a.until_step,
                s3(a.dt)
            )
        } else {
            format!("steps {} to {}", a.from_step, a.until_step)
        };
        out.push(format!(
            "{}D box {} mm: n_s = {} intervals across y of {} mm{}; {} slices of width {} mm{spacing}; D(x) relative to x_ref = {} mm; averaged over {window}. Λ is fitted over the slices with no empty interval and Λ/n_s at most {} (a saturated slice is left out).",
            p.dim,
            box_mm.join(" x "),
            g.ny,
            mm(ly / g.ny as f64),
            if p.dim == 3 {
                format!(" (and {} across z, averaged)", g.nz)
            } else {
                String::new()
            },
            g.slices.len(),
            mm(g.width),
            a.measures.x_ref.map(mm).unwrap_or("-".into()),
            crate::analysis::measures::LAMBDA_SATURATION,
        ));
    }
    if out.is_empty() {
        out.push("no point is analysed yet".into());
    }
    out
}

const MECHANISM: &str = "Quadratic drag turns a particle toward the fluid velocity it sees at the rate β|w| (w the slip, β = 3 ρ_f C_d / (8 ρ_i r)), and that velocity changes on the Lagrangian time T_L. Where the drag's response time 1/(β σ_u) and T_L are both longer than the transit L_x/<u_s>, a particle crosses the channel under a nearly frozen fluid velocity: its lateral velocity grows linearly and its displacement quadratically in time, y ~ ½ β σ_u² t² at x = <u_s> t, that is y ~ ½ β (σ_u/<u_s>)² x², and its MSD grows as t⁴ (claim 6's late-time exponent). That spread does not depend on R where σ_u/<u_s> does not. Each scale below is derived from the points' configuration (as `chanmix params` derives it), beside the measured dΛ/dx and MSD exponent of the base condition; \"frozen\" marks the R where both times exceed the transit. The linear Stokes-drag control responds on τ_i = St τ_η instead (its column), far sooner at every R: where the study holds it, the Controls table gives its slope against the quadratic law's.";

/// The mechanism table: for each base group (every dimension, its lowest
/// density unless 0.2 is there), the model's scales against the transit
/// and the spread they predict, beside what was measured.
pub(super) fn mechanism_rows(r: &StudyReport) -> (Vec<&'static str>, Vec<Vec<String>>) {
    let head = vec![
        "dim",
        "R_λ",
        "σ_u/<u_s>",
        "T_L / transit",
        "τ_η / transit",
        "1/(β σ_u) / transit",
        "1/(β σ_u) / τ_η",
        "St = τ_i / τ_η (Stokes drag)",
        "½ β (σ_u/<u_s>)² L_x² / L_y",
        "regime",
        "dΛ/dx [1/m]",
        "MSD exponent",
    ];
    let mut rows = Vec::new();
    for dim in [2, 3] {
        let rhos = r.densities(dim);
        let Some(rho) = rhos
            .iter()
            .copied()
            .find(|&x| x == 0.2)
            .or(rhos.first().copied())
        else {
            continue;
        };
        for g in r.base_series(dim, rho) {
            let sc = &r.points[g.points[0]].scales;
            if sc.transit <= 0.0 || sc.mean_velocity <= 0.0 {
                continue;
            }
            let ratio = sc.sigma_u / sc.mean_velocity;
            let frozen = sc.t_lagrangian > sc.transit && sc.tau_quadratic > sc.transit;
            rows.push(vec![
                dim.to_string(),
                s3(g.reynolds),
                s3(ratio),
                s3(sc.t_lagrangian / sc.transit),
                s3(sc.tau_eta / sc.transit),
                s3(sc.tau_quadratic / sc.transit),
                s3(sc.tau_quadratic / sc.tau_eta),
                s3(sc.stokes),
                s3(0.5 * sc.beta * ratio * ratio * sc.lx * sc.lx / sc.ly),
                if frozen { "frozen" } else { "fluctuating" }.to_string(),
                show(&g.slope),
                show(&g.msd_exponent),
            ]);
        }
    }
    (head, rows)
}

/// Whether the scales that set the spread (sigma_u/<u_s>, T_L and the
/// drag response against the transit; columns 2, 3 and 5) are the same at
/// every R of a dimension (within 1 %): then R only rescales time for
/// them, and says so, with what does change.
pub(super) fn self_similar(rows: &[Vec<String>]) -> Option<String> {
    let mut out = Vec::new();
    for dim in ["2", "3"] {
        let of: Vec<&Vec<String>> = rows.iter().filter(|r| r[0] == dim).collect();
        if of.len() < 2 {
            continue;
        }
        let same = [2usize, 3, 5].iter().all(|&c| {
            let v: Vec<f64> = of.iter().filter_map(|r| r[c].parse().ok()).collect();
            v.len() == of.len() && {
                let (lo, hi) = v
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
                lo > 0.0 && hi / lo < 1.01
            }
        });
        if same {
            out.push(format!(
                "In {dim}D, across R = {} .. {}, σ_u/<u_s>, T_L / transit and 1/(β σ_u) / transit are the same at every R (within 1 %): with Table I's parameters, R rescales the fluid's velocities and times together, and what sets the spread against x does not change with R; only τ_η / transit, the Stokes time and the contact's duration (fixed k, γ0 and m) change against the transit.",
                of[0][1],
                of[of.len() - 1][1]
            ));
        }
    }
    (!out.is_empty()).then(|| out.join(" "))
}

const ERROR_BARS: &str = "Error bars and tests: the standard error of the mean over seeds (independent runs) with n - 1 degrees of freedom, and t quantiles and p-values for those degrees of freedom (Welch-Satterthwaite for differences, ratios and fitted slopes). Only seed errors enter a test. A group of one seed shows the standard error over 4 time blocks of its analysed window instead, a diagnostic only (a lower bound: the tracer pool's velocities stay correlated over T_L, about three transits, longer than a block); where there are seeds, the block error of their mean is shown beside the seed error as a ratio. Each claim's tests are listed with their margin and p-values at level 0.05: a claim is reproduced when every test supports it, contradicted when any is against it after Holm's correction over the claim's tests. Each table says where its error comes from.";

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
        Block::Heading(2, "What is measured".into(), Some("measured".into())),
        Block::List(measured(r)),
        Block::Fig("fig1_snapshot".into()),
        Block::Fig("fig2_mu".into()),
    ];
    for c in &r.claims {
        b.push(Block::Heading(
            2,
            format!("Claim {}: {}", c.number, c.title),
            Some(format!("claim{}", c.number)),
        ));
        b.push(labelled(&format!("Paper ({}):", c.figure), c.paper.clone()));
        b.push(labelled(
            &format!("Criterion (fixed in {}):", c.source),
            c.criterion.clone(),
        ));
        b.push(Block::Para {
            bold_prefix: Some(format!("Verdict: {} —", c.verdict.word())),
            text: c.why.clone(),
            class: Some(c.verdict.word().to_string()),
        });
        if !c.tests.is_empty() {
            b.push(Block::Table {
                id: None,
                head: [
                    "test of",
                    "test",
                    "margin",
                    "estimate (dof)",
                    "95 % interval",
                    "p for",
                    "p against (Holm)",
                    "outcome",
                ]
                .map(String::from)
                .to_vec(),
                rows: c.tests.iter().map(test_row).collect(),
                verdict_col: Some(7),
            });
        }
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
    b.push(Block::Heading(
        2,
        "Mechanism: what changes with R in this model".into(),
        Some("mechanism".into()),
    ));
    b.push(para(MECHANISM));
    let (head, rows) = mechanism_rows(r);
    if rows.is_empty() {
        b.push(para("No base point is analysed yet."));
    } else {
        if let Some(t) = self_similar(&rows) {
            b.push(para(t));
        }
        b.push(table(&head, rows));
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
                    condition_label(&c.condition),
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
                            // The class is the verdict word (a test's cell
                            // may add ": why" after it).
                            let class = x.split(':').next().unwrap_or("");
                            let _ =
                                write!(s, "<td class=\"{}\"><b>{}</b></td>", esc(class), esc(x));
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
