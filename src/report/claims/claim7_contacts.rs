//! Claim 7: below R_λ ≈ 400 (St < 1) the values of the contact law's
//! stiffness k and damping γ0 hardly matter (argued in the text, l. 305).

use super::common::{verdict_of, ClaimSpec};
use crate::report::model::{
    condition_label, ClaimResult, ControlRow, StudyReport, SubTest, Verdict, CONTACT_R,
};
use crate::report::stats::{sig3 as fmt, ALPHA};

/// Claim 7 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 7,
    title: "Below R_λ ≈ 400 (St < 1) the values of k and γ0 hardly matter",
    paper: "For R_λ below about 400 the Stokes number is below one, the particles follow the fluid closely and collisions are small perturbations, so the actual values of the spring stiffness k and the damping γ0 should not influence the results much, even for hard spheres (l. 305); above, collisions become more important and k and γ0 may change the asymptotic mixing rate.",
    figure: "— (argued in the text)",
    source: "src/report/claims/claim7_contacts.rs",
};

/// "Hardly matters": dLambda/dx of a stiffness or damping control within
/// this fraction of the base's (equivalence).
pub const MARGIN: f64 = 0.05;

/// Whether a control varies the contact law's values (k or gamma0).
fn is_material(c: &ControlRow) -> bool {
    c.condition.contains("material.stiffness=") || c.condition.contains("material.damping=")
}

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("Each control that changes only the stiffness k or the damping γ0 (material.stiffness, material.damping) at R < {CONTACT_R}, against the base at the same (dim, R, ρ_v), seed errors: the ratio of dΛ/dx control / base lies within 1 ± {MARGIN} (equivalence, two one-sided t tests, Welch-Satterthwaite degrees of freedom of the ratio; against: outside 1 ± {MARGIN}). Each test at level {ALPHA}; reproduced if every test supports the claim, contradicted if any is against it after Holm's correction. At R >= {CONTACT_R} the paper says only that k and γ0 may matter: those controls are reported, not tested. The contacts-off control tests the premise (collisions as small perturbations), not the claim: reported separately, not counted.")
}

/// Claim 7 (the values of k and gamma0 hardly matter below R ~ 400) judged
/// on the report: the verdict, its reason, the tests, evidence and table,
/// by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let stokes = |c: &ControlRow| {
        r.groups
            .iter()
            .find(|g| g.dim == c.dim && g.reynolds == c.reynolds)
            .map(|g| r.points[g.points[0]].scales.stokes)
            .unwrap_or(f64::NAN)
    };
    let mut rows = Vec::new();
    let mut tests = Vec::new();
    let mut evidence = Vec::new();
    let test = "equivalence (two one-sided t) on the ratio control / base";
    let margin = format!("1 ± {MARGIN}");
    for c in r
        .controls
        .iter()
        .filter(|c| is_material(c) || c.condition.contains("physics.contacts=false"))
    {
        let material = is_material(c);
        let counted = material && c.reynolds < CONTACT_R;
        let q = c.slope_ratio.as_ref();
        rows.push(vec![
            condition_label(&c.condition),
            format!("{}D", c.dim),
            fmt(c.reynolds),
            fmt(c.volume_fraction),
            fmt(stokes(c)),
            q.map(|q| q.show()).unwrap_or("-".into()),
            q.and_then(|q| q.interval())
                .map(|(a, b)| format!("{} .. {}", fmt(a), fmt(b)))
                .unwrap_or("-".into()),
            if counted {
                "tested".into()
            } else if material {
                format!("reported (R >= {CONTACT_R})")
            } else {
                "premise (not counted)".into()
            },
        ]);
        if !material {
            if let Some(q) = q {
                evidence.push(format!(
                    "premise, {}D R = {} ρ_v = {}: without contacts dΛ/dx is {} times the base (two-sided p = {}): {}",
                    c.dim,
                    fmt(c.reynolds),
                    fmt(c.volume_fraction),
                    q.show(),
                    q.p_differs(1.0).map(crate::report::stats::show_p).unwrap_or("-".into()),
                    if q.p_differs(1.0).is_some_and(|p| p < ALPHA) { "collisions are not a small perturbation here" } else { "no difference shown" }
                ));
            }
            continue;
        }
        if !counted {
            continue;
        }
        let what = format!(
            "{}D R = {} ρ_v = {}: {} leaves dΛ/dx unchanged",
            c.dim,
            fmt(c.reynolds),
            fmt(c.volume_fraction),
            condition_label(&c.condition)
        );
        tests.push(SubTest::equivalence(
            what,
            test,
            &margin,
            q.cloned(),
            (1.0 - MARGIN, 1.0 + MARGIN),
            "needs seed errors in the control and the base".into(),
        ));
    }
    let (verdict, why) = if tests.is_empty() {
        (
            Verdict::Inconclusive,
            format!("no stiffness or damping control below R = {CONTACT_R} (the contacts-off control tests the premise, not the claim)"),
        )
    } else {
        verdict_of(&mut tests)
    };
    ClaimResult {
        evidence,
        tests,
        table: Some((
            [
                "control",
                "dim",
                "R_λ",
                "ρ_v",
                "St",
                "dΛ/dx control / base",
                "95 % interval",
                "role",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        )),
        figures: vec!["fig7_controls".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
