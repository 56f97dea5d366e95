//! Claim 1: Λ(x) grows linearly along the channel (Fig. 3a).

use super::common::verdict_of;
use super::common::ClaimSpec;
use crate::analysis::measures::LAMBDA_SATURATION;
use crate::report::model::{ClaimResult, Group, PointRow, StudyReport, SubTest, Verdict};
use crate::report::stats::{combine, sig3 as fmt, ALPHA};

/// Claim 1 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 1,
    title: "Λ(x) grows linearly along the channel",
    paper: "The size Λ of the mixing zone increases linearly along the channel, at every R_λ and density (Fig. 3a, 3b; Fig. 7 in 3D).",
    figure: "Fig. 3a",
    source: "src/report/claims/claim1_linear.rs",
};

/// "Linear": the slope over the channel's second half within this
/// fraction of the slope over its first half (equivalence). Λ ∝ x^1.2 over
/// the channel gives about 1.2.
pub const MARGIN: f64 = 0.10;

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("Per group of the base condition, from the slices of its Λ(x) fit (no empty interval, and Λ/n_s <= {LAMBDA_SATURATION}: beyond it Λ, bounded by n_s, saturates as the mixing zone reaches the walls): the local slope of Λ(x), a least-squares line through the slices of the channel's second half over one through its first half (each seed's ratio, then the seeds' mean and standard error); linear if the ratio lies within 1 ± {MARGIN} (equivalence, two one-sided t tests; against: outside 1 ± {MARGIN}, worded convex above and concave below). Each test at level {ALPHA}; reproduced if every group supports the claim, contradicted if any is against it after Holm's correction. Shown beside it, not tested: R² of the line (a power law x^1.2 gives R² > 0.99), the exponent p of a fit ln Λ = ln c + p ln x, where the line crosses Λ = 0 (the entrance length), and the sign runs of the residuals (far fewer runs than at random mean a systematic curvature).")
}

/// One point's Lambda(x) on the slices of its fit: (x, Lambda).
fn lambda_of(p: &PointRow) -> Vec<(f64, f64)> {
    p.analysis
        .as_ref()
        .map(|a| {
            a.measures
                .lambda
                .iter()
                .filter(|l| l.in_fit)
                .map(|l| (l.x, l.lambda))
                .collect()
        })
        .unwrap_or_default()
}

/// The least-squares slope of y on x (two or more distinct x).
fn ls_slope(v: &[(f64, f64)]) -> Option<f64> {
    let n = v.len() as f64;
    if v.len() < 2 {
        return None;
    }
    let (mx, my) = (
        v.iter().map(|p| p.0).sum::<f64>() / n,
        v.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = v.iter().map(|p| (p.0 - mx).powi(2)).sum();
    (sxx > 0.0).then(|| v.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>() / sxx)
}

/// The local-slope ratio (second half over first half) of one point.
fn slope_ratio(p: &PointRow) -> Option<f64> {
    let l = lambda_of(p);
    let h = l.len() / 2;
    if h < 2 {
        return None;
    }
    let (a, b) = (ls_slope(&l[..h])?, ls_slope(&l[l.len() - h..])?);
    (a != 0.0).then(|| b / a)
}

/// The exponent p of ln Lambda = ln c + p ln x of one point.
fn exponent(p: &PointRow) -> Option<f64> {
    let v: Vec<(f64, f64)> = lambda_of(p)
        .into_iter()
        .filter(|q| q.0 > 0.0 && q.1 > 0.0)
        .map(|q| (q.0.ln(), q.1.ln()))
        .collect();
    ls_slope(&v)
}

/// Claim 1 (Lambda(x) is linear) judged on the report: the verdict, its
/// reason, the tests, evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let base: Vec<&Group> = r.groups.iter().filter(|g| g.condition.is_empty()).collect();
    let mut rows = Vec::new();
    let mut tests = Vec::new();
    let test = "equivalence (two one-sided t) on the local-slope ratio";
    let margin = format!("1 ± {MARGIN}");
    for g in &base {
        for &i in &g.points {
            let p = &r.points[i];
            rows.push(vec![
                format!("{}D", p.dim),
                fmt(p.reynolds),
                fmt(p.volume_fraction),
                p.seed.to_string(),
                p.r2.map(|v| format!("{v:.4}")).unwrap_or("-".into()),
                p.fit_range
                    .map(|(a, b)| format!("{} .. {}", fmt(a * 1e3), fmt(b * 1e3)))
                    .unwrap_or("-".into()),
                slope_ratio(p).map(fmt).unwrap_or("-".into()),
                exponent(p).map(fmt).unwrap_or("-".into()),
                p.slope.map(fmt).unwrap_or("-".into()),
                p.entrance_length
                    .map(|v| format!("{:.3}", v * 1e3))
                    .unwrap_or("-".into()),
                p.residual_runs
                    .map(|(n, e, sd)| format!("{n} (random: {e:.1} ± {sd:.1})"))
                    .unwrap_or("-".into()),
            ]);
        }
        let vals: Vec<(f64, Option<f64>)> = g
            .points
            .iter()
            .filter_map(|&i| slope_ratio(&r.points[i]).map(|q| (q, None)))
            .collect();
        let what = format!(
            "{}D R = {} ρ_v = {}: Λ(x) is linear (slope of the second half / first half)",
            g.dim,
            fmt(g.reynolds),
            fmt(g.volume_fraction)
        );
        let q = combine(&vals, "none");
        let shown = |p: Option<f64>| p.is_some_and(|p| p < ALPHA);
        let shape = match &q {
            Some(q) if shown(q.p_above(1.0 + MARGIN)) => "convex: the slope grows along x",
            Some(q) if shown(q.p_below(1.0 - MARGIN)) => "concave: the slope falls along x",
            Some(q) if shown(q.p_inside(1.0 - MARGIN, 1.0 + MARGIN)) => "near-linear",
            _ => "the curvature is within the errors",
        };
        let t = SubTest::equivalence(
            what,
            test,
            &margin,
            q,
            (1.0 - MARGIN, 1.0 + MARGIN),
            "needs 2 or more seeds with 4 or more usable slices".into(),
        );
        tests.push(if t.estimate.is_some() {
            SubTest {
                note: shape.into(),
                ..t
            }
        } else {
            t
        });
    }
    let (verdict, mut why) = if tests.is_empty() {
        (
            Verdict::Inconclusive,
            "no analysed point of the base condition".to_string(),
        )
    } else {
        verdict_of(&mut tests)
    };
    let mut shapes: Vec<(String, usize)> = Vec::new();
    for t in tests.iter().filter(|t| t.estimate.is_some()) {
        match shapes.iter_mut().find(|s| s.0 == t.note) {
            Some(s) => s.1 += 1,
            None => shapes.push((t.note.clone(), 1)),
        }
    }
    if !shapes.is_empty() {
        let list: Vec<String> = shapes.iter().map(|(s, k)| format!("{s} at {k}")).collect();
        why = format!(
            "{why}; shape by group (its own test, before Holm's correction): {}",
            list.join(", ")
        );
    }
    let r2s: Vec<f64> = base
        .iter()
        .flat_map(|g| g.points.iter().filter_map(|&i| r.points[i].r2))
        .collect();
    let runs: Vec<(usize, f64, f64)> = base
        .iter()
        .flat_map(|g| g.points.iter().filter_map(|&i| r.points[i].residual_runs))
        .collect();
    let curved = runs
        .iter()
        .filter(|(n, e, sd)| (*n as f64) < e - 2.0 * sd)
        .count();
    let mut evidence = vec![format!(
        "{} points; at {curved} of the {} with residual runs, the residuals change sign fewer times than at random by more than 2 standard deviations: a systematic curvature, which R² does not show",
        rows.len(),
        runs.len()
    )];
    if let Some(min) = r2s.iter().copied().reduce(f64::min) {
        evidence.push(format!("smallest R² of the line: {min:.4} (shown, not tested: R² >= 0.95 does not tell a line from x^1.2)"));
    }
    ClaimResult {
        evidence,
        tests,
        table: Some((
            [
                "dim",
                "R_λ",
                "ρ_v",
                "seed",
                "R²",
                "slope 2nd / 1st half",
                "p (Λ ∝ x^p)",
                "dΛ/dx [1/m]",
                "Λ = 0 at x [mm]",
                "residual sign runs",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        )),
        figures: vec!["fig3a_lambda".into(), "fig3a_lambda_contacts_off".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
