//! Claim 7: below R_λ ≈ 400 (St < 1) the contact law hardly matters;
//! above it collisions dominate (argued in the text).

use super::common::combine_verdicts;
use super::common::ClaimSpec;
use crate::report::model::{ClaimResult, StudyReport, Verdict, CONTACT_R};
use crate::report::stats::{sig3 as fmt, Z};

/// Claim 7 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 7,
    title: "Below R_λ ≈ 400 (St < 1) the contact law hardly matters; above it collisions dominate",
    paper: "For R_λ below about 400 (St < 1) the particles follow the flow and the collision model hardly matters; above, collisions dominate the dynamics.",
    figure: "— (argued in the text)",
    source: "src/report/claims/claim7_contacts.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("The contacts-off control against the base at the same (dim, R, ρ_v): dΛ/dx differs by more than {Z} combined SE or not. Reproduced if it does not at every R < {CONTACT_R} and does at every R >= {CONTACT_R}; contradicted if either fails; inconclusive without controls on both sides.")
}

/// Claim 7 (contacts hardly matter below R ~ 400, dominate above) judged on
/// the report: the verdict, its reason, the evidence and table, by
/// [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut rows = Vec::new();
    let mut below = Vec::new();
    let mut above = Vec::new();
    for c in r
        .controls
        .iter()
        .filter(|c| c.condition.contains("physics.contacts=false"))
    {
        let st = r
            .groups
            .iter()
            .find(|g| g.dim == c.dim && g.reynolds == c.reynolds)
            .map(|g| r.points[g.points[0]].scales.stokes)
            .unwrap_or(f64::NAN);
        rows.push(vec![
            format!("{}D", c.dim),
            fmt(c.reynolds),
            fmt(c.volume_fraction),
            fmt(st),
            c.slope_ratio
                .as_ref()
                .map(|q| q.show())
                .unwrap_or("-".into()),
            c.slope_z.map(|z| format!("{z:+.1}")).unwrap_or("-".into()),
        ]);
        if let Some(z) = c.slope_z {
            if c.reynolds < CONTACT_R {
                below.push((c.reynolds, c.volume_fraction, z));
            } else {
                above.push((c.reynolds, c.volume_fraction, z));
            }
        }
    }
    let list = |v: &[(f64, f64, f64)]| {
        v.iter()
            .map(|(re, rho, z)| format!("R = {re}, ρ_v = {rho}: {z:+.1} SE"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let lo = if below.is_empty() {
        (
            Verdict::Inconclusive,
            format!("no contacts-off control below R = {CONTACT_R}"),
        )
    } else if below.iter().all(|b| b.2.abs() <= Z) {
        (
            Verdict::Reproduced,
            format!(
                "below R = {CONTACT_R} contacts change nothing beyond the errors ({})",
                list(&below)
            ),
        )
    } else {
        (
            Verdict::Contradicted,
            format!(
                "below R = {CONTACT_R} contacts change dΛ/dx ({})",
                list(&below)
            ),
        )
    };
    let hi = if above.is_empty() {
        (
            Verdict::Inconclusive,
            format!("no contacts-off control at R >= {CONTACT_R}"),
        )
    } else if above.iter().all(|b| b.2.abs() > Z) {
        (
            Verdict::Reproduced,
            format!(
                "at R >= {CONTACT_R} contacts change dΛ/dx ({})",
                list(&above)
            ),
        )
    } else {
        (
            Verdict::Contradicted,
            format!(
                "at R >= {CONTACT_R} contacts do not change dΛ/dx at some R ({})",
                list(&above)
            ),
        )
    };
    let (verdict, why) = combine_verdicts(&[lo, hi]);
    ClaimResult {
        evidence: vec![],
        table: Some((
            ["dim", "R_λ", "ρ_v", "St", "dΛ/dx off / on", "off − on [SE]"]
                .map(String::from)
                .to_vec(),
            rows,
        )),
        figures: vec!["fig7_controls".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
