//! Claim 6: "hints toward anomalous dispersion" (our MSD figure).

use super::common::{est_or_dash, group_cells, ClaimSpec};
use crate::report::model::{ClaimResult, Scales, StudyReport, Verdict};
use crate::report::stats::{sig3 as fmt, Z};

/// Claim 6 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 6,
    title: "\"Hints toward anomalous dispersion\"",
    paper: "Since D is not constant along the channel, the paper sees hints toward anomalous dispersion.",
    figure: "— (not in the paper; our MSD figure)",
    source: "src/report/claims/claim6_anomalous.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    "The lateral MSD of single particles since their exact entry, free particles only (reflected ones apart), fitted as t^α below a quarter of the wall saturation. The model's time scales (transit L_x/<u_s>, drag response 1/(β σ_u), T_L) predict α = 4 while the transit is shorter than the drag response (velocity still building up), 2 while shorter than T_L, 1 beyond. 'Anomalous' would be an α that is none of these (within max(2 SE, 0.3)). Contradicted if at every point α is the predicted one: the growth is then a known pre-asymptotic regime.".into()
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

/// Claim 6 ("hints toward anomalous dispersion") judged on the report: the
/// verdict, its reason, the evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut rows = Vec::new();
    let mut parts = Vec::new();
    for g in r
        .groups
        .iter()
        .filter(|g| g.condition.is_empty() || g.condition.contains("contacts"))
    {
        let p = &r.points[g.points[0]];
        let stokes = p.label.contains("stokes") || g.condition.contains("stokes");
        let (pred, why) = predicted_exponent(&p.scales, stokes);
        let (pa, refl) = p.msd_particles.unwrap_or((0, 0));
        let mut row = group_cells(g);
        row.extend([
            est_or_dash(&g.msd_exponent),
            fmt(pred),
            format!("{pa} ({refl} reflected)"),
            fmt(p.scales.transit * 1e3),
            fmt(p.scales.tau_quadratic * 1e3),
            fmt(p.scales.t_lagrangian * 1e3),
            fmt(p.scales.t_eta * 1e3),
        ]);
        rows.push(row);
        if let Some(e) = &g.msd_exponent {
            let tol = e.se.map(|s| (Z * s).max(0.3)).unwrap_or(0.3);
            let near = [4.0, 2.0, 1.0]
                .into_iter()
                .find(|k| (e.value - k).abs() <= tol);
            parts.push(match near {
                Some(k) if k == pred => (
                    Verdict::Contradicted,
                    format!(
                        "{}D R = {}: α = {} as the time scales predict ({why})",
                        g.dim,
                        g.reynolds,
                        e.show()
                    ),
                ),
                Some(k) => (
                    Verdict::Inconclusive,
                    format!(
                        "{}D R = {}: α = {} is near {k}, not the predicted {pred}",
                        g.dim,
                        g.reynolds,
                        e.show()
                    ),
                ),
                None => (
                    Verdict::Reproduced,
                    format!(
                        "{}D R = {}: α = {} is none of 4, 2, 1",
                        g.dim,
                        g.reynolds,
                        e.show()
                    ),
                ),
            });
        }
    }
    let (verdict, why) = if parts.is_empty() {
        (
            Verdict::Inconclusive,
            "no MSD exponent in any point".to_string(),
        )
    } else {
        let n = parts.len();
        let c = parts
            .iter()
            .filter(|p| p.0 == Verdict::Contradicted)
            .count();
        let rep = parts.iter().filter(|p| p.0 == Verdict::Reproduced).count();
        if c == n {
            (Verdict::Contradicted, format!("at all {n} points the exponent is the one the model's time scales predict for a pre-asymptotic regime, so the growth is a transient, not anomalous dispersion"))
        } else if rep == n {
            (
                Verdict::Reproduced,
                format!("at all {n} points the exponent matches no simple regime"),
            )
        } else {
            (Verdict::Inconclusive, format!("{c} of {n} points as predicted, {rep} anomalous, the rest near another regime: {}", parts.iter().map(|p| p.1.clone()).collect::<Vec<_>>().join("; ")))
        }
    };
    ClaimResult {
        evidence: vec!["time scales from the configuration, as `chanmix params` prints them; the drag response of the quadratic law at a slip of σ_u".into()],
        table: Some((
            ["dim", "R_λ", "ρ_v", "condition", "α", "α predicted", "particles", "transit [ms]", "drag response [ms]", "T_L [ms]", "t_η [ms]"]
                .map(String::from)
                .to_vec(),
            rows,
        )),
        figures: vec!["fig6_msd".into(), "fig6b_msd_distance".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
