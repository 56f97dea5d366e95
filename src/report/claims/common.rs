//! What the claims share: the cells and phrases their tables and reasons
//! have in common and the way a claim's parts combine into one verdict,
//! so that every claim words and decides these the same way.

use crate::report::model::{condition_label, Group, StudyReport, Verdict};
use crate::report::stats::{sig3 as fmt, Est};

pub fn est_or_dash(e: &Option<Est>) -> String {
    e.as_ref().map(Est::show).unwrap_or_else(|| "-".into())
}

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
