//! Claim 5: D(x)/D(x_ref) collapses onto one curve, and D(x_ref) ∝ R_λ²
//! (Fig. 5).

use super::common::{est_or_dash, verdict_of, ClaimSpec};
use crate::report::model::{ClaimResult, StudyReport, SubTest, Verdict};
use crate::report::stats::{combine, sig3 as fmt, slope_of, Est, ALPHA};

/// Claim 5 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 5,
    title: "D(x)/D(x_ref) collapses onto one curve, and D(x_ref) ∝ R_λ²",
    paper: "Rescaled by its value at x_ref = 0.02 m, the dispersion coefficient D(x, R_λ) collapses onto one curve for all R_λ, and D(x_ref, R_λ) grows quadratically with R_λ (Fig. 5 and its inset).",
    figure: "Fig. 5",
    source: "src/report/claims/claim5_dispersion.rs",
};

/// The collapse's margin: each R's curve D(x)/D(x_ref), averaged over
/// the slices, within this fraction of the lowest R's (equivalence).
pub const COLLAPSE_MARGIN: f64 = 0.10;

/// The exponent's margin: p within 2 ± this (5 % of 2; equivalence).
pub const EXPONENT_MARGIN: f64 = 0.1;

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("2D, base condition, the density with most R, seed errors only (2 or more seeds per R). Collapse: per R, the mean over the slices of D(x)/D(x_ref) (each seed's mean, then the seeds' mean and standard error); each R's value against the lowest R's is within ±{cm} % of it (equivalence, two one-sided t tests, Welch degrees of freedom; against: outside ±{cm} %). Exponent: the weighted least-squares slope p of ln D(x_ref) against ln R over 3 or more R lies within 2 ± {EXPONENT_MARGIN} (equivalence; against: outside). Each test at level {ALPHA}; reproduced if every test supports the claim, contradicted if any is against it after Holm's correction.", cm = COLLAPSE_MARGIN * 100.0)
}

/// The mean over the slices of one point's D(x)/D(x_ref) (the slices
/// with a ratio; the reference slice, 1 by definition, left out).
fn curve_mean(p: &crate::report::model::PointRow) -> Option<f64> {
    let a = p.analysis.as_ref()?;
    let x_ref = a.measures.x_ref;
    let v: Vec<f64> = a
        .measures
        .dispersion
        .iter()
        .filter(|d| Some(d.x) != x_ref)
        .filter_map(|d| d.d_over_ref)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Claim 5 (D(x)/D(x_ref) collapses; D(x_ref) ~ R^2) judged on the report:
/// the verdict, its reason, the tests, evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut evidence = Vec::new();
    let mut tests = Vec::new();
    let Some(&rho) = r.densities(2).first() else {
        return ClaimResult {
            evidence,
            ..SPEC.result(criterion(), Verdict::Inconclusive, "no 2D points".into())
        };
    };
    let gs = r.base_series(2, rho);
    // Collapse: each R's mean of D/D_ref over the slices, over seeds.
    let curves: Vec<(f64, Est)> = gs
        .iter()
        .filter_map(|g| {
            let vals: Vec<(f64, Option<f64>)> = g
                .points
                .iter()
                .filter_map(|&i| curve_mean(&r.points[i]).map(|m| (m, None)))
                .collect();
            Some((g.reynolds, combine(&vals, "none")?))
        })
        .collect();
    let margin = format!("±{} % of the lowest R's", COLLAPSE_MARGIN * 100.0);
    let test = "equivalence (two one-sided t) on the difference";
    match curves.first() {
        Some((r0, c0)) if curves.len() >= 2 => {
            evidence.push(format!(
                "mean over the slices of D(x)/D(x_ref): {}",
                curves
                    .iter()
                    .map(|(re, c)| format!("R = {}: {}", fmt(*re), c.show()))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            for (re, c) in &curves[1..] {
                let what = format!(
                    "D(x)/D(x_ref) at R = {} collapses onto R = {}",
                    fmt(*re),
                    fmt(*r0)
                );
                let m = COLLAPSE_MARGIN * c0.value.abs();
                tests.push(SubTest::equivalence(
                    what,
                    test,
                    &margin,
                    c.minus(c0),
                    (-m, m),
                    "needs 2 or more seeds at both R".into(),
                ));
            }
        }
        _ => tests.push(SubTest::untestable(
            "D(x)/D(x_ref) collapses across R".into(),
            test,
            &margin,
            format!("D(x)/D(x_ref) at {} R value(s), needs 2", curves.len()),
        )),
    }
    // Exponent of D(x_ref) against R.
    let pts: Vec<(f64, Est)> = gs
        .iter()
        .filter_map(|g| {
            let d = g.d_ref.as_ref()?;
            (d.value > 0.0 && d.dof.is_some()).then(|| {
                (
                    g.reynolds.ln(),
                    Est {
                        value: d.value.ln(),
                        se: d.se.map(|s| s / d.value),
                        ..d.clone()
                    },
                )
            })
        })
        .collect();
    let what = "D(x_ref) ∝ R^p with p = 2".to_string();
    let test = "equivalence (two one-sided t) on the weighted slope of ln D(x_ref) against ln R";
    let margin = format!("2 ± {EXPONENT_MARGIN}");
    let p = slope_of(&pts).filter(|_| pts.len() >= 3);
    if let Some(p) = p.as_ref().filter(|p| p.testable().is_some()) {
        evidence.push(format!(
            "D(x_ref) ∝ R^p with p = {} over R = {}",
            p.show(),
            pts.iter()
                .map(|q| fmt(q.0.exp()))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    tests.push(SubTest::equivalence(
        what,
        test,
        &margin,
        p,
        (2.0 - EXPONENT_MARGIN, 2.0 + EXPONENT_MARGIN),
        format!(
            "D(x_ref) with seed errors at {} R value(s), needs 3",
            pts.len()
        ),
    ));
    let (verdict, why) = verdict_of(&mut tests);
    let rows = gs
        .iter()
        .map(|g| {
            vec![
                fmt(g.reynolds),
                est_or_dash(&g.d_ref),
                g.d_ref
                    .as_ref()
                    .map(|e| e.error_from.clone())
                    .unwrap_or_default(),
                super::claim2_plateau::block_ratio(&g.d_ref),
            ]
        })
        .collect();
    ClaimResult {
        evidence,
        tests,
        table: Some((
            ["R_λ", "D(x_ref) [m²/s]", "error from", "block / seed error"]
                .map(String::from)
                .to_vec(),
            rows,
        )),
        figures: vec!["fig5_dispersion".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
