//! What the claims share: the cells and phrases their tables and reasons
//! have in common and the way a claim's parts combine into one verdict,
//! so that every claim words and decides these the same way.

use crate::report::model::{condition_label, ClaimResult, Group, StudyReport, Verdict};
use crate::report::stats::{sig3 as fmt, Est};

/// What a claim is, apart from any result: its number, title, the paper's
/// text and figure, and the file that holds its criterion. Each claim file
/// writes one as a constant, so that every path of the claim (an early
/// "no points" as much as the full test) reports the same claim.
#[derive(Clone, Copy, Debug)]
pub struct ClaimSpec {
    /// 1..7.
    pub number: usize,
    /// A short title.
    pub title: &'static str,
    /// The paper's claim, paraphrased.
    pub paper: &'static str,
    /// The paper's figure.
    pub figure: &'static str,
    /// The claim's file (from the repository root), which the report names
    /// as where the criterion is fixed.
    pub source: &'static str,
}

impl ClaimSpec {
    /// The claim's result with this claim's description, the criterion and
    /// the verdict; no evidence, table or figure (a claim adds those with
    /// `ClaimResult { evidence, ..spec.result(..) }`).
    pub fn result(&self, criterion: String, verdict: Verdict, why: String) -> ClaimResult {
        ClaimResult {
            number: self.number,
            title: self.title.into(),
            paper: self.paper.into(),
            figure: self.figure.into(),
            criterion,
            source: self.source,
            verdict,
            why,
            evidence: Vec::new(),
            table: None,
            figures: Vec::new(),
        }
    }
}

/// An estimate as "v ± se", or "-" where there is none: a table cell.
pub fn est_or_dash(e: &Option<Est>) -> String {
    e.as_ref().map(Est::show).unwrap_or_else(|| "-".into())
}

/// The study's missing points of (dim, rho, condition) whose R passes
/// `pred`, with their cost: the line a claim adds to say what it would need.
pub fn missing_r(
    r: &StudyReport,
    dim: usize,
    rho: f64,
    cond: &str,
    pred: impl Fn(f64) -> bool,
) -> String {
    let m: Vec<String> = r
        .missing
        .iter()
        .filter(|m| {
            m.dim == dim && m.volume_fraction == rho && m.condition == cond && pred(m.reynolds)
        })
        .map(|m| format!("R = {} ({} core-h)", m.reynolds, fmt(m.core_hours)))
        .collect();
    if m.is_empty() {
        String::new()
    } else {
        format!("missing {}D points: {}", dim, m.join(", "))
    }
}

/// (R, value, se) of the groups with an error bar.
pub fn points_of(
    gs: &[&Group],
    f: impl Fn(&Group) -> Option<Est>,
) -> (Vec<(f64, f64, f64)>, usize) {
    let mut out = Vec::new();
    let mut no_err = 0;
    for g in gs {
        if let Some(e) = f(g) {
            match e.se {
                Some(s) if s > 0.0 => out.push((g.reynolds, e.value, s)),
                _ => no_err += 1,
            }
        }
    }
    (out, no_err)
}

/// The verdict of a claim made of parts: contradicted if any part is,
/// reproduced only if every part is, else inconclusive; the reasons joined.
pub fn combine_verdicts(parts: &[(Verdict, String)]) -> (Verdict, String) {
    let why = parts
        .iter()
        .map(|p| p.1.clone())
        .collect::<Vec<_>>()
        .join("; ");
    let v = if parts.iter().any(|p| p.0 == Verdict::Contradicted) {
        Verdict::Contradicted
    } else if !parts.is_empty() && parts.iter().all(|p| p.0 == Verdict::Reproduced) {
        Verdict::Reproduced
    } else {
        Verdict::Inconclusive
    };
    (v, why)
}

/// The first four cells of a row about a group (dimension, R_lambda,
/// rho_v, condition), the same in every claim's table.
pub fn group_cells(g: &Group) -> Vec<String> {
    vec![
        format!("{}D", g.dim),
        fmt(g.reynolds),
        fmt(g.volume_fraction),
        condition_label(&g.condition),
    ]
}
