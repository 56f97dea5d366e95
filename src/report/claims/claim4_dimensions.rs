//! Claim 4: 3D mixes slower than 2D at low R_λ, faster at high R_λ; 2D
//! saturates sooner (Fig. 4).

use super::common::{combine_verdicts, missing_r, points_of, ClaimSpec};
use crate::report::model::{ClaimResult, StudyReport, Verdict, PAPER_RC};
use crate::report::stats::{hinge, sig3 as fmt, Z};

/// Claim 4 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 4,
    title: "3D mixes slower than 2D at low R_λ, faster at high R_λ; 2D saturates sooner",
    paper: "In 3D the mixing is slower than in 2D at low R_λ and faster at high R_λ, and the 2D slope saturates at a lower R_λ (Fig. 4, open 2D and filled 3D symbols).",
    figure: "Fig. 4",
    source: "src/report/claims/claim4_dimensions.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("At each R with both dimensions (base condition, common density), the box-independent rate (L_y/n_s) dΛ/dx of 3D minus 2D in combined SE: below R = {PAPER_RC} it must be < -{Z}, at R >= {PAPER_RC} > +{Z}; and the R_c interval of the 2D two-regime fit must lie below the 3D one. Reproduced if all three hold, contradicted if any opposite holds beyond {Z} SE, else inconclusive.")
}

/// Claim 4 (3D slower than 2D at low R, faster at high R; 2D saturates
/// sooner) judged on the report: the verdict, its reason, the evidence and
/// table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let (rho2, rho3) = (r.densities(2), r.densities(3));
    let common: Vec<f64> = rho2.iter().copied().filter(|x| rho3.contains(x)).collect();
    let mut evidence = Vec::new();
    let mut rows = Vec::new();
    let mut low: Vec<(f64, f64)> = Vec::new();
    let mut high: Vec<(f64, f64)> = Vec::new();
    if let Some(&rho) = common.first() {
        for g3 in r.base_series(3, rho) {
            let Some(g2) = r
                .base_series(2, rho)
                .into_iter()
                .find(|g| g.reynolds == g3.reynolds)
            else {
                continue;
            };
            let (Some(a), Some(b)) = (&g3.rate, &g2.rate) else {
                continue;
            };
            let z = a.z_diff(b);
            let raw = match (&g3.slope, &g2.slope) {
                (Some(x), Some(y)) => x.ratio(y).map(|q| q.show()).unwrap_or("-".into()),
                _ => "-".into(),
            };
            rows.push(vec![
                fmt(g3.reynolds),
                a.show(),
                b.show(),
                a.ratio(b).map(|q| q.show()).unwrap_or("-".into()),
                z.map(|z| format!("{z:+.1}")).unwrap_or("-".into()),
                raw,
            ]);
            if let Some(z) = z {
                if g3.reynolds < PAPER_RC {
                    low.push((g3.reynolds, z));
                } else {
                    high.push((g3.reynolds, z));
                }
            }
        }
    }
    let part = |v: &[(f64, f64)], want_positive: bool, what: &str| -> (Verdict, String) {
        if v.is_empty() {
            return (
                Verdict::Inconclusive,
                format!("{what}: no R with both 2D and 3D points and error bars"),
            );
        }
        let ok = v
            .iter()
            .all(|&(_, z)| if want_positive { z > Z } else { z < -Z });
        let bad = v
            .iter()
            .any(|&(_, z)| if want_positive { z < -Z } else { z > Z });
        let list = v
            .iter()
            .map(|(re, z)| format!("R = {re}: {z:+.1} SE"))
            .collect::<Vec<_>>()
            .join(", ");
        if bad {
            (
                Verdict::Contradicted,
                format!("{what}: the opposite holds ({list})"),
            )
        } else if ok {
            (Verdict::Reproduced, format!("{what}: holds ({list})"))
        } else {
            (
                Verdict::Inconclusive,
                format!("{what}: within the errors ({list})"),
            )
        }
    };
    let mut parts = vec![
        part(&low, false, &format!("3D slower below R = {PAPER_RC}")),
        part(&high, true, &format!("3D faster at R >= {PAPER_RC}")),
    ];
    // Saturation: R_c from the hinge fits of both dimensions.
    let rc = |dim: usize, rho: f64| {
        let gs = r.base_series(dim, rho);
        let (pts, _) = points_of(&gs, |g| g.rate.clone());
        hinge(&pts)
    };
    match common.first().map(|&rho| (rc(2, rho), rc(3, rho))) {
        Some((Some(a), Some(b))) => {
            evidence.push(format!(
                "R_c: 2D {} ({} .. {}), 3D {} ({} .. {})",
                fmt(a.rc),
                fmt(a.rc_range.0),
                fmt(a.rc_range.1),
                fmt(b.rc),
                fmt(b.rc_range.0),
                fmt(b.rc_range.1)
            ));
            parts.push(if a.rc_range.1 < b.rc_range.0 {
                (Verdict::Reproduced, "2D saturates at a lower R_c".into())
            } else if a.rc_range.0 > b.rc_range.1 {
                (Verdict::Contradicted, "3D saturates at a lower R_c".into())
            } else {
                (Verdict::Inconclusive, "the R_c intervals of 2D and 3D overlap".into())
            });
        }
        _ => parts.push((
            Verdict::Inconclusive,
            "2D saturates sooner: needs the two-regime fit in both dimensions (4 R values with errors each)".into(),
        )),
    }
    let (verdict, why) = combine_verdicts(&parts);
    evidence.push("compared as (L_y/n_s) dΛ/dx, the growth in interval widths per unit length, because the 2D and 3D boxes differ in L_y (2 mm and 1 mm in the paper); the raw ratio of dΛ/dx is in the last column: with the same n_s in both boxes it favours the narrower box by L_y(2D)/L_y(3D), and the verdict can differ from it".into());
    if let Some(&rho) = common.first() {
        let m = missing_r(r, 3, rho, "", |_| true);
        if !m.is_empty() {
            evidence.push(m);
        }
    }
    ClaimResult {
        evidence,
        table: Some((
            [
                "R_λ",
                "3D rate",
                "2D rate",
                "3D / 2D",
                "3D − 2D [SE]",
                "raw dΛ/dx 3D / 2D",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        )),
        figures: vec!["fig4b_rate".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
