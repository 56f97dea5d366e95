//! Claim 3: lower density mixes faster (Fig. 3b).

use super::common::combine_verdicts;
use super::common::ClaimSpec;
use crate::report::model::{ClaimResult, Group, StudyReport, Verdict};
use crate::report::stats::{sig3 as fmt, trend, Z};

/// Claim 3 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 3,
    title: "Lower density mixes faster",
    paper: "At fixed R_λ (800 in the figure), systems of lower density mix faster; the inset gives the growth rate against ρ_v (Fig. 3b).",
    figure: "Fig. 3b",
    source: "src/report/claims/claim3_density.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("At each R with two or more densities (base condition), the weighted slope of dΛ/dx against ρ_v must be negative by more than {Z} SE. Reproduced if it is at every such R, contradicted if it is positive by more than {Z} SE at any, else inconclusive.")
}

/// Claim 3 (lower density mixes faster) judged on the report: the verdict,
/// its reason, the evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut parts = Vec::new();
    let mut evidence = Vec::new();
    let mut tested = 0;
    let mut rs: Vec<(usize, f64)> = r
        .groups
        .iter()
        .filter(|g| g.condition.is_empty())
        .map(|g| (g.dim, g.reynolds))
        .collect();
    rs.dedup();
    rs.sort_by(|a, b| (a.0, a.1).partial_cmp(&(b.0, b.1)).unwrap());
    rs.dedup();
    for (dim, re) in rs {
        let mut gs: Vec<&Group> = r
            .groups
            .iter()
            .filter(|g| g.condition.is_empty() && g.dim == dim && g.reynolds == re)
            .collect();
        gs.sort_by(|a, b| a.volume_fraction.total_cmp(&b.volume_fraction));
        if gs.len() < 2 {
            continue;
        }
        let pts: Vec<(f64, f64, f64)> = gs
            .iter()
            .filter_map(|g| {
                let e = g.slope.as_ref()?;
                Some((g.volume_fraction, e.value, e.se?))
            })
            .collect();
        let Some((b, s)) = trend(&pts) else {
            parts.push((
                Verdict::Inconclusive,
                format!("{dim}D R = {re}: no error bars"),
            ));
            continue;
        };
        tested += 1;
        evidence.push(format!(
            "{dim}D, R_λ = {re}: d(dΛ/dx)/dρ_v = {} ± {} /m over ρ_v = {} ({:+.1} SE)",
            fmt(b),
            fmt(s),
            gs.iter()
                .map(|g| fmt(g.volume_fraction))
                .collect::<Vec<_>>()
                .join(", "),
            b / s
        ));
        parts.push(if b < -Z * s {
            (
                Verdict::Reproduced,
                format!("{dim}D R = {re}: falls with density"),
            )
        } else if b > Z * s {
            (
                Verdict::Contradicted,
                format!("{dim}D R = {re}: rises with density ({:+.1} SE)", b / s),
            )
        } else {
            (
                Verdict::Inconclusive,
                format!("{dim}D R = {re}: no significant trend ({:+.1} SE)", b / s),
            )
        });
    }
    let (verdict, why) = if tested == 0 {
        (
            Verdict::Inconclusive,
            "needs two or more densities at the same R (the study has one)".to_string(),
        )
    } else {
        combine_verdicts(&parts)
    };
    ClaimResult {
        evidence,
        table: None,
        figures: vec!["fig3b_density".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
