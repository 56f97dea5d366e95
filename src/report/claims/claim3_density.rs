//! Claim 3: lower density mixes faster (Fig. 3b).

use super::common::{verdict_of, ClaimSpec};
use crate::report::model::{ClaimResult, Group, StudyReport, SubTest, Verdict};
use crate::report::stats::{sig3 as fmt, slope_of, Est, ALPHA};

/// Claim 3 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 3,
    title: "Lower density mixes faster",
    paper: "At fixed R_λ (800 in the figure), systems of lower density mix faster; the inset gives the growth rate against ρ_v (Fig. 3b).",
    figure: "Fig. 3b",
    source: "src/report/claims/claim3_density.rs",
};

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("At each (dimension, R) with two or more densities of the base condition with seed errors: the weighted least-squares slope of dΛ/dx against ρ_v is negative (one-sided t, Welch-Satterthwaite degrees of freedom; against: positive). Each test at level {ALPHA}; reproduced if every test supports the claim, contradicted if any is against it after Holm's correction.")
}

/// Claim 3 (lower density mixes faster) judged on the report: the verdict,
/// its reason, the tests, evidence and figure, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut tests = Vec::new();
    let mut evidence = Vec::new();
    let mut rs: Vec<(usize, f64)> = r
        .groups
        .iter()
        .filter(|g| g.condition.is_empty())
        .map(|g| (g.dim, g.reynolds))
        .collect();
    rs.sort_by(|a, b| (a.0, a.1).partial_cmp(&(b.0, b.1)).unwrap());
    rs.dedup();
    for (dim, re) in rs {
        let mut gs: Vec<&Group> = r
            .groups
            .iter()
            .filter(|g| g.condition.is_empty() && g.dim == dim && g.reynolds == re)
            .collect();
        gs.sort_by(|a, b| a.volume_fraction.total_cmp(&b.volume_fraction));
        if gs.len() < 2 {
            continue;
        }
        let pts: Vec<(f64, Est)> = gs
            .iter()
            .filter_map(|g| Some((g.volume_fraction, g.slope.clone()?)))
            .filter(|p| p.1.dof.is_some())
            .collect();
        let what = format!(
            "{dim}D R = {}: dΛ/dx falls with ρ_v over {}",
            fmt(re),
            gs.iter()
                .map(|g| fmt(g.volume_fraction))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let test = "one-sided t on the weighted slope against ρ_v";
        let b = slope_of(&pts);
        if let Some(b) = b.as_ref().filter(|b| b.testable().is_some()) {
            evidence.push(format!(
                "{dim}D, R_λ = {}: d(dΛ/dx)/dρ_v = {} /m",
                fmt(re),
                b.show()
            ));
        }
        tests.push(SubTest::direction(
            what,
            test,
            b,
            false,
            format!("{} densities with seed errors, needs 2", pts.len()),
        ));
    }
    let (verdict, why) = if tests.is_empty() {
        (
            Verdict::Inconclusive,
            "needs two or more densities at the same R (the study has one)".to_string(),
        )
    } else {
        verdict_of(&mut tests)
    };
    ClaimResult {
        evidence,
        tests,
        table: None,
        figures: vec!["fig3b_density".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
