//! Claim 6: "hints toward anomalous dispersion" (our MSD figure).

use super::common::{est_or_dash, group_cells, verdict_of, ClaimSpec};
use crate::report::model::{ClaimResult, Scales, StudyReport, SubTest, Verdict};
use crate::report::stats::{combine, sig3 as fmt, ALPHA};

/// Claim 6 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 6,
    title: "\"Hints toward anomalous dispersion\"",
    paper: "Since D is not constant along the channel, the paper sees hints toward anomalous dispersion.",
    figure: "— (not in the paper; our MSD figure)",
    source: "src/report/claims/claim6_anomalous.rs",
};

/// How near a regime's exponent (4, 2 or 1) an exponent counts as that
/// regime (an equivalence margin).
pub const REGIME_MARGIN: f64 = 0.3;

/// The late lags: the local exponents over this last fraction of the lags
/// are averaged into the late-time exponent.
pub const LATE_FRACTION: f64 = 1.0 / 3.0;

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("Base condition only (controls are reported, not counted). The lateral MSD of single particles since their exact entry, free particles only (reflected ones apart); its local exponent d ln MSD / d ln t along the lags (i.e. along x, lag × <u_s>), averaged over the last {} of the lags: the late-time exponent, per seed, then the seeds' mean and standard error. Where the transit is shorter than both T_L and the drag response 1/(β σ_u), no asymptotic regime is reached within the box, so the claim is not testable there (any exponent is a crossover, e.g. from 4 toward 2). Elsewhere: anomalous if the late-time exponent lies outside ±{REGIME_MARGIN} of each of 4, 2 and 1 (for: every one of the three equivalence nulls rejected, the largest p); against: it lies within ±{REGIME_MARGIN} of the regime the time scales predict (equivalence, two one-sided t tests). Each test at level {ALPHA}; reproduced if every testable point supports the claim, contradicted if any is against it after Holm's correction.", "a third")
}

/// The exponent the time scales predict over a transit: 4 while the
/// transit is short against the drag response (lateral velocity still
/// building up), 2 while short against T_L only, 1 beyond.
fn predicted_exponent(s: &Scales, stokes: bool) -> (f64, String) {
    let tau = if stokes {
        s.tau_stokes
    } else {
        s.tau_quadratic
    };
    if s.transit < tau && s.transit < s.t_lagrangian {
        (
            4.0,
            format!(
                "transit {} ms < drag response {} ms and < T_L = {} ms: the lateral velocity is still building up from 0, MSD ∝ t⁴",
                fmt(s.transit * 1e3),
                fmt(tau * 1e3),
                fmt(s.t_lagrangian * 1e3)
            ),
        )
    } else if s.transit < s.t_lagrangian {
        (
            2.0,
            format!(
                "drag response {} ms < transit {} ms < T_L = {} ms: ballistic, MSD ∝ t²",
                fmt(tau * 1e3),
                fmt(s.transit * 1e3),
                fmt(s.t_lagrangian * 1e3)
            ),
        )
    } else {
        (1.0, "transit > T_L: diffusive, MSD ∝ t".into())
    }
}

/// The mean local exponent over the late lags of one point's MSD.
fn late_exponent(p: &crate::report::model::PointRow) -> Option<f64> {
    let m = p.analysis.as_ref()?.msd.as_ref()?;
    let n = m.local_exponents.len();
    if n == 0 {
        return None;
    }
    let from = ((n as f64) * (1.0 - LATE_FRACTION)).floor() as usize;
    let late = &m.local_exponents[from.min(n - 1)..];
    Some(late.iter().map(|e| e.1).sum::<f64>() / late.len() as f64)
}

/// Claim 6 ("hints toward anomalous dispersion") judged on the report: the
/// verdict, its reason, the tests, evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut rows = Vec::new();
    let mut tests = Vec::new();
    for g in &r.groups {
        let p = &r.points[g.points[0]];
        let stokes = p.label.contains("stokes") || g.condition.contains("stokes");
        let (pred, why) = predicted_exponent(&p.scales, stokes);
        let (pa, refl) = p.msd_particles.unwrap_or((0, 0));
        let late_vals: Vec<(f64, Option<f64>)> = g
            .points
            .iter()
            .filter_map(|&i| late_exponent(&r.points[i]).map(|a| (a, None)))
            .collect();
        let late = combine(&late_vals, "none");
        let mut row = group_cells(g);
        row.extend([
            est_or_dash(&g.msd_exponent),
            est_or_dash(&late),
            fmt(pred),
            format!("{pa} ({refl} reflected)"),
            fmt(p.scales.transit * 1e3),
            fmt(p.scales.tau_quadratic * 1e3),
            fmt(p.scales.t_lagrangian * 1e3),
        ]);
        rows.push(row);
        if !g.condition.is_empty() {
            continue;
        }
        let tau = if stokes {
            p.scales.tau_stokes
        } else {
            p.scales.tau_quadratic
        };
        let what = format!(
            "{}D R = {} ρ_v = {}: the late-time MSD exponent is anomalous",
            g.dim,
            fmt(g.reynolds),
            fmt(g.volume_fraction)
        );
        let test = "equivalence (two one-sided t) against each regime";
        let margin = format!("±{REGIME_MARGIN} of 4, 2, 1");
        if p.scales.transit < p.scales.t_lagrangian && p.scales.transit < tau {
            tests.push(SubTest::untestable(
                what,
                test,
                &margin,
                format!("not testable in this box: {why}"),
            ));
            continue;
        }
        tests.push(match late {
            Some(a) if a.testable().is_some() => {
                let inside = |k: f64| a.p_inside(k - REGIME_MARGIN, k + REGIME_MARGIN);
                let outside = |k: f64| a.p_outside(k - REGIME_MARGIN, k + REGIME_MARGIN);
                let p_for = [4.0, 2.0, 1.0]
                    .into_iter()
                    .map(outside)
                    .collect::<Option<Vec<f64>>>()
                    .map(|v| v.into_iter().fold(0.0, f64::max));
                SubTest {
                    p_for,
                    p_against: inside(pred),
                    estimate: Some(a),
                    note: why,
                    ..SubTest::untestable(what, test, &margin, String::new())
                }
            }
            _ => SubTest::untestable(
                what,
                test,
                &margin,
                "needs the MSD of 2 or more seeds".into(),
            ),
        });
    }
    let (verdict, why) = if tests.is_empty() {
        (
            Verdict::Inconclusive,
            "no point of the base condition".to_string(),
        )
    } else {
        verdict_of(&mut tests)
    };
    ClaimResult {
        evidence: vec!["time scales from the configuration, as `chanmix params` prints them; the drag response of the quadratic law at a slip of σ_u. α is the fitted exponent over the lags below a quarter of the wall saturation (shown, not tested); the late-time α is the mean local exponent over the last third of the lags (tested)".into()],
        tests,
        table: Some((
            ["dim", "R_λ", "ρ_v", "condition", "α (fit)", "α (late, local)", "α predicted", "particles", "transit [ms]", "drag response [ms]", "T_L [ms]"]
                .map(String::from)
                .to_vec(),
            rows,
        )),
        figures: vec!["fig6_msd".into(), "fig6b_msd_distance".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
