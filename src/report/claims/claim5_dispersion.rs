//! Claim 5: D(x)/D(x_ref) collapses onto one curve, and D(x_ref) ∝ R_λ²
//! (Fig. 5).

use super::common::{combine_verdicts, est_or_dash, ClaimSpec};
use crate::report::model::{ClaimResult, StudyReport, Verdict};
use crate::report::stats::{sig3 as fmt, trend, Z};

/// Claim 5 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 5,
    title: "D(x)/D(x_ref) collapses onto one curve, and D(x_ref) ∝ R_λ²",
    paper: "Rescaled by its value at x_ref = 0.02 m, the dispersion coefficient D(x, R_λ) collapses onto one curve for all R_λ, and D(x_ref, R_λ) grows quadratically with R_λ (Fig. 5 and its inset).",
    figure: "Fig. 5",
    source: "src/report/claims/claim5_dispersion.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("2D, base condition, the density with most R. Collapse: at each slice with D/D_ref at 3 or more R, the standard deviation across R over the mean error bar; reproduced if its mean over the slices is <= {Z}, contradicted above. Exponent: weighted fit of ln D(x_ref) against ln R (3 or more R with errors); reproduced if within {Z} SE of 2, contradicted otherwise. Both must hold.")
}

/// Claim 5 (D(x)/D(x_ref) collapses; D(x_ref) ~ R^2) judged on the report:
/// the verdict, its reason, the evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut evidence = Vec::new();
    let mut parts = Vec::new();
    let Some(&rho) = r.densities(2).first() else {
        return ClaimResult {
            evidence,
            ..SPEC.result(criterion(), Verdict::Inconclusive, "no 2D points".into())
        };
    };
    let gs = r.base_series(2, rho);
    // Collapse: per slice, the spread over R of D/D_ref against its errors.
    let mut ratios = Vec::new();
    let mut spreads = Vec::new();
    let curves: Vec<Vec<(f64, f64, f64)>> = gs
        .iter()
        .filter_map(|g| {
            let a = r.points[g.points[0]].analysis.as_ref()?;
            Some(
                a.measures
                    .dispersion
                    .iter()
                    .filter_map(|d| Some((d.x, d.d_over_ref?, d.d_over_ref_se?)))
                    .collect(),
            )
        })
        .collect();
    if curves.len() >= 3 {
        let xs: Vec<f64> = curves[0].iter().map(|c| c.0).collect();
        for x in xs {
            let at: Vec<(f64, f64)> = curves
                .iter()
                .filter_map(|c| c.iter().find(|p| p.0 == x).map(|p| (p.1, p.2)))
                .collect();
            if at.len() < 3 {
                continue;
            }
            let n = at.len() as f64;
            let m = at.iter().map(|a| a.0).sum::<f64>() / n;
            let sd = (at.iter().map(|a| (a.0 - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let err = at.iter().map(|a| a.1).sum::<f64>() / n;
            if err > 0.0 {
                ratios.push(sd / err);
                spreads.push(sd / m.abs().max(1e-300));
            }
        }
    }
    if ratios.is_empty() {
        parts.push((
            Verdict::Inconclusive,
            "collapse: needs D(x)/D(x_ref) at 3 or more R values (one seed each is enough: errors from the erfinv fits)".to_string(),
        ));
    } else {
        let q = ratios.iter().sum::<f64>() / ratios.len() as f64;
        let sp = spreads.iter().sum::<f64>() / spreads.len() as f64;
        evidence.push(format!(
            "collapse over {} R values and {} slices: spread across R / mean error = {} (relative spread {} %)",
            curves.len(),
            ratios.len(),
            fmt(q),
            fmt(100.0 * sp)
        ));
        parts.push(if q <= Z {
            (
                Verdict::Reproduced,
                format!(
                    "the curves collapse within the errors (spread / error = {})",
                    fmt(q)
                ),
            )
        } else {
            (
                Verdict::Contradicted,
                format!("the spread across R is {} times the errors", fmt(q)),
            )
        });
    }
    // Exponent of D(x_ref) against R.
    let pts: Vec<(f64, f64, f64)> = gs
        .iter()
        .filter_map(|g| {
            let d = g.d_ref.as_ref()?;
            let fit_se = r.points[g.points[0]].analysis.as_ref().and_then(|a| {
                let x = a.measures.x_ref?;
                a.measures
                    .dispersion
                    .iter()
                    .find(|row| row.x == x)
                    .and_then(|row| row.d_se)
            });
            let se = d.se.or(fit_se)?;
            (d.value > 0.0).then(|| (g.reynolds.ln(), d.value.ln(), se / d.value))
        })
        .collect();
    match trend(&pts).filter(|_| pts.len() >= 3) {
        Some((p, s)) => {
            evidence.push(format!(
                "D(x_ref) ∝ R^p with p = {} ± {} over R = {}",
                fmt(p),
                fmt(s),
                gs.iter()
                    .filter(|g| g.d_ref.is_some())
                    .map(|g| fmt(g.reynolds))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            parts.push(if (p - 2.0).abs() <= Z * s {
                (
                    Verdict::Reproduced,
                    format!("p = {} ± {} is consistent with 2", fmt(p), fmt(s)),
                )
            } else {
                (
                    Verdict::Contradicted,
                    format!(
                        "p = {} ± {} differs from 2 by {:.1} SE",
                        fmt(p),
                        fmt(s),
                        (p - 2.0).abs() / s
                    ),
                )
            });
        }
        None => parts.push((
            Verdict::Inconclusive,
            "the exponent needs D(x_ref) with an error at 3 or more R".into(),
        )),
    }
    let (verdict, why) = combine_verdicts(&parts);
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
            ]
        })
        .collect();
    ClaimResult {
        evidence,
        table: Some((
            ["R_λ", "D(x_ref) [m²/s]", "error from"]
                .map(String::from)
                .to_vec(),
            rows,
        )),
        figures: vec!["fig5_dispersion".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
