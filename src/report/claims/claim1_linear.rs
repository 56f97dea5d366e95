//! Claim 1: Λ(x) grows linearly along the channel (Fig. 3a).

use super::common::ClaimSpec;
use crate::report::model::{ClaimResult, Group, StudyReport, Verdict};
use crate::report::stats::{sig3 as fmt, Z};

/// Claim 1 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 1,
    title: "Λ(x) grows linearly along the channel",
    paper: "The size Λ of the mixing zone increases linearly along the channel, at every R_λ and density (Fig. 3a, 3b; Fig. 7 in 3D).",
    figure: "Fig. 3a",
    source: "src/report/claims/claim1_linear.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    "Least-squares line through Λ(x) over the slices without empty intervals, per point of the base condition. Reproduced if R² >= 0.95 at every point, contradicted if R² < 0.90 at any, else inconclusive. Reported beside it: where the line crosses Λ = 0 (the entrance length) and the sign runs of the residuals (far fewer runs than at random mean a systematic curvature).".into()
}

/// Claim 1 (Lambda(x) is linear) judged on the report: the verdict, its
/// reason, the evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let base: Vec<&Group> = r.groups.iter().filter(|g| g.condition.is_empty()).collect();
    let mut rows = Vec::new();
    let mut r2s = Vec::new();
    for g in &base {
        for &i in &g.points {
            let p = &r.points[i];
            if let Some(q) = p.r2 {
                r2s.push(q);
            }
            rows.push(vec![
                format!("{}D", p.dim),
                fmt(p.reynolds),
                fmt(p.volume_fraction),
                p.seed.to_string(),
                p.r2.map(|v| format!("{v:.4}")).unwrap_or("-".into()),
                p.slope.map(fmt).unwrap_or("-".into()),
                p.entrance_length
                    .map(|v| format!("{:.3}", v * 1e3))
                    .unwrap_or("-".into()),
                p.residual_runs
                    .map(|(n, e, sd)| format!("{n} (random: {e:.1} ± {sd:.1})"))
                    .unwrap_or("-".into()),
            ]);
        }
    }
    let (verdict, why) = if r2s.is_empty() {
        (
            Verdict::Inconclusive,
            "no analysed point of the base condition".to_string(),
        )
    } else {
        let min = r2s.iter().copied().fold(f64::INFINITY, f64::min);
        if min >= 0.95 {
            (
                Verdict::Reproduced,
                format!(
                    "R² >= 0.95 at every one of {} points (smallest {min:.4})",
                    r2s.len()
                ),
            )
        } else if min < 0.90 {
            (
                Verdict::Contradicted,
                format!("R² = {min:.4} < 0.90 at one of {} points", r2s.len()),
            )
        } else {
            (
                Verdict::Inconclusive,
                format!("smallest R² {min:.4} lies between 0.90 and 0.95"),
            )
        }
    };
    let runs: Vec<(usize, f64, f64)> = base
        .iter()
        .flat_map(|g| g.points.iter().filter_map(|&i| r.points[i].residual_runs))
        .collect();
    let curved = runs
        .iter()
        .filter(|(n, e, sd)| (*n as f64) < e - Z * sd)
        .count();
    ClaimResult {
        evidence: vec![format!(
            "{} points; at {curved} of the {} with residual runs, the residuals change sign fewer times than at random by more than {Z} standard deviations: a systematic curvature, which R² does not show",
            rows.len(),
            runs.len()
        )],
        table: Some((
            ["dim", "R_λ", "ρ_v", "seed", "R²", "dΛ/dx [1/m]", "Λ = 0 at x [mm]", "residual sign runs"]
                .map(String::from)
                .to_vec(),
            rows,
        )),
        figures: vec!["fig3a_lambda".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
