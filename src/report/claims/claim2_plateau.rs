//! Claim 2: dΛ/dx rises with R_λ up to R_c ≈ 300, then stays nearly
//! constant (Fig. 4).

use super::common::{combine_verdicts, est_or_dash, group_cells, missing_r, points_of, ClaimSpec};
use crate::report::model::{ClaimResult, StudyReport, Verdict, PAPER_RC};
use crate::report::stats::{hinge, sig3 as fmt, trend, Z};

/// Claim 2 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 2,
    title: "dΛ/dx rises with R_λ up to R_c ≈ 300, then stays nearly constant",
    paper: "The slope dΛ/dx grows with R_λ up to R_c ≈ 300 and stays almost constant above it, in 2D and in 3D (Fig. 4).",
    figure: "Fig. 4",
    source: "src/report/claims/claim2_plateau.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("At the base condition and the density with most R values, per dimension: the weighted slope of dΛ/dx against R over R <= {PAPER_RC} must be positive by more than {Z} SE (rise), and over R >= {PAPER_RC} within {Z} SE of zero (plateau). Contradicted if it falls below R_c or changes above it by more than {Z} SE; inconclusive without 2 points with error bars on each side. Reproduced only if both dimensions are. A two-regime fit (a line up to R_c, a constant above, R_c scanned, its interval where χ² is within 1 of the minimum) estimates R_c.")
}

/// Evaluates claim 2 for one dimension: (verdict, why, evidence, hinge).
fn rise_and_plateau(r: &StudyReport, dim: usize, rho: f64) -> (Verdict, String, Vec<String>) {
    let gs = r.base_series(dim, rho);
    let (pts, no_err) = points_of(&gs, |g| g.slope.clone());
    let mut ev = vec![];
    if no_err > 0 {
        ev.push(format!(
            "{dim}D ρ_v = {rho}: {no_err} R value(s) without an error bar left out"
        ));
    }
    let below: Vec<(f64, f64, f64)> = pts.iter().copied().filter(|p| p.0 <= PAPER_RC).collect();
    let above: Vec<(f64, f64, f64)> = pts.iter().copied().filter(|p| p.0 >= PAPER_RC).collect();
    if let Some(h) = hinge(&pts) {
        ev.push(format!(
            "{dim}D, ρ_v = {rho}: two-regime fit R_c = {} (Δχ² <= 1: {} .. {}), plateau dΛ/dx = {} /m, rise {} /m per unit R below R_c",
            fmt(h.rc),
            fmt(h.rc_range.0),
            fmt(h.rc_range.1),
            fmt(h.plateau),
            fmt(h.rise)
        ));
    }
    let rise = trend(&below);
    let flat = trend(&above);
    if let Some((b, s)) = rise {
        ev.push(format!(
            "{dim}D ρ_v = {rho}: slope of dΛ/dx against R for R <= {PAPER_RC}: {} ± {} per unit R ({:+.1} SE)",
            fmt(b),
            fmt(s),
            b / s
        ));
    }
    if let Some((b, s)) = flat {
        ev.push(format!(
            "{dim}D ρ_v = {rho}: slope of dΛ/dx against R for R >= {PAPER_RC}: {} ± {} per unit R ({:+.1} SE)",
            fmt(b),
            fmt(s),
            b / s
        ));
    }
    let missing = missing_r(r, dim, rho, "", |_| true);
    if !missing.is_empty() {
        ev.push(missing.clone());
    }
    match (rise, flat) {
        (Some((b, s)), _) if b < -Z * s => (
            Verdict::Contradicted,
            format!("{dim}D ρ_v = {rho}: dΛ/dx falls with R below R_c ({:+.1} SE)", b / s),
            ev,
        ),
        (_, Some((b, s))) if b.abs() > Z * s => (
            Verdict::Contradicted,
            format!(
                "{dim}D ρ_v = {rho}: dΛ/dx is not constant above R_c = {PAPER_RC}: it changes by {:+.1} SE over the R range",
                b / s
            ),
            ev,
        ),
        (Some((b, s)), Some(_)) if b > Z * s => (
            Verdict::Reproduced,
            format!("{dim}D ρ_v = {rho}: rises below R_c ({:+.1} SE) and is constant above within {Z} SE", b / s),
            ev,
        ),
        (Some((b, s)), Some(_)) => (
            Verdict::Inconclusive,
            format!("{dim}D ρ_v = {rho}: the rise below R_c is within the errors ({:+.1} SE)", b / s),
            ev,
        ),
        _ => (
            Verdict::Inconclusive,
            format!(
                "{dim}D ρ_v = {rho}: needs at least 2 R values with error bars on each side of R_c = {PAPER_RC} (has {} at R <= {PAPER_RC}, {} at R >= {PAPER_RC}; the missing points and their cost are listed below)",
                below.len(),
                above.len(),
            ),
            ev,
        ),
    }
}

fn slope_table(r: &StudyReport) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rows = Vec::new();
    for g in &r.groups {
        let mut row = group_cells(g);
        row.extend([
            g.seeds.len().to_string(),
            est_or_dash(&g.slope),
            g.slope
                .as_ref()
                .map(|e| e.error_from.clone())
                .unwrap_or_default(),
            est_or_dash(&g.rate),
        ]);
        rows.push(row);
    }
    (
        [
            "dim",
            "R_λ",
            "ρ_v",
            "condition",
            "seeds",
            "dΛ/dx [1/m]",
            "error from",
            "(L_y/n_s) dΛ/dx",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    )
}

/// Claim 2 (dLambda/dx rises up to R_c ~ 300, then stays nearly constant)
/// judged on the report: the verdict, its reason, the evidence and table,
/// by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut parts = Vec::new();
    let mut evidence = Vec::new();
    for dim in [2, 3] {
        if r.densities(dim).is_empty() {
            parts.push((
                Verdict::Inconclusive,
                format!("no {dim}D points in the study"),
            ));
            continue;
        }
        for rho in r.densities(dim) {
            let (v, w, ev) = rise_and_plateau(r, dim, rho);
            parts.push((v, w));
            evidence.extend(ev);
        }
    }
    let (verdict, why) = combine_verdicts(&parts);
    ClaimResult {
        evidence,
        table: Some(slope_table(r)),
        figures: vec!["fig4_slope".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
