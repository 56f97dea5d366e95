//! Claim 2: dΛ/dx rises with R_λ up to R_c ≈ 300, then stays nearly
//! constant (Fig. 4).

use super::common::{est_or_dash, group_cells, hinge_of, missing_r, verdict_of, ClaimSpec};
use crate::report::model::{ClaimResult, StudyReport, SubTest, PAPER_RC};
use crate::report::stats::{sig3 as fmt, slope_of, Est, ALPHA};

/// Claim 2 as the paper states it, written once: every path of
/// [`check`] reports this title, text and figure.
pub const SPEC: ClaimSpec = ClaimSpec {
    number: 2,
    title: "dΛ/dx rises with R_λ up to R_c ≈ 300, then stays nearly constant",
    paper: "The slope dΛ/dx grows with R_λ up to R_c ≈ 300 and stays almost constant above it, in 2D and in 3D (Fig. 4).",
    figure: "Fig. 4",
    source: "src/report/claims/claim2_plateau.rs",
};

/// The plateau's margin: "nearly constant" is shown when the fitted change
/// of dΛ/dx across the plateau's R range lies within this fraction of its
/// mean (an equivalence test).
pub const PLATEAU_MARGIN: f64 = 0.05;

/// Where 3D's plateau is tested: the paper gives R_c for 2D only and says
/// 3D approaches its constant more slowly (l. 325), so in 3D the plateau is
/// looked for in the upper half of Table I's range only.
pub const PLATEAU_3D_FROM: f64 = 600.0;

/// The fewest R values a rise is judged on (two always give a line).
pub const MIN_RISE_R: usize = 3;

/// The criterion, fixed in the code before any result was looked at (it
/// depends only on the report's constants, never on the study).
pub fn criterion() -> String {
    format!("At the base condition, per dimension and density, from the groups with seed errors (2 or more seeds): (rise) the weighted least-squares slope of dΛ/dx against R over R <= {PAPER_RC}, from at least {MIN_RISE_R} R values, is positive (one-sided t, Welch-Satterthwaite degrees of freedom; against: negative); (plateau) the change of dΛ/dx across the plateau's R range that the weighted line through it gives, as a fraction of the plateau's mean, lies within ±{pm} % (equivalence: two one-sided t tests; against: outside ±{pm} %), from at least 2 R values; the plateau is R >= {PAPER_RC} in 2D (R_c ≈ {PAPER_RC}, tex l. 222) and R >= {PLATEAU_3D_FROM} in 3D (the paper gives no R_c for 3D and says it is approached more slowly, l. 325). Each test at level {ALPHA}; reproduced if every test supports the claim, contradicted if any is against it after Holm's correction over the claim's tests. A two-regime fit (a line up to R_c, a constant above, R_c scanned, its interval where χ² is within 1 of the minimum) estimates R_c; it is reported, not tested.", pm = PLATEAU_MARGIN * 100.0)
}

/// The (R, dLambda/dx) of the base series of (dim, rho) at the R that pass
/// `pred`, from the groups with seed errors only (what a test may use).
pub fn tested_slopes(
    r: &StudyReport,
    dim: usize,
    rho: f64,
    pred: impl Fn(f64) -> bool,
) -> Vec<(f64, Est)> {
    r.base_series(dim, rho)
        .iter()
        .filter(|g| pred(g.reynolds))
        .filter_map(|g| Some((g.reynolds, g.slope.clone().filter(|e| e.dof.is_some())?)))
        .collect()
}

/// The change of y across its x range that the weighted line through
/// (x, y) gives, as a fraction of y's mean: how far from constant a
/// plateau is (with the line's error and degrees of freedom).
pub fn relative_change(pts: &[(f64, Est)]) -> Option<Est> {
    let b = slope_of(pts)?;
    let span = pts.last()?.0 - pts.first()?.0;
    let mean = pts.iter().map(|p| p.1.value).sum::<f64>() / pts.len() as f64;
    (mean != 0.0).then(|| Est {
        value: b.value * span / mean,
        se: b.se.map(|s| s * span / mean.abs()),
        error_from: format!(
            "weighted line over R {} .. {}, change / mean",
            fmt(pts[0].0),
            fmt(pts[pts.len() - 1].0)
        ),
        ..b
    })
}

/// The rise and plateau tests of one (dim, rho), with the evidence lines.
fn rise_and_plateau(r: &StudyReport, dim: usize, rho: f64) -> (Vec<SubTest>, Vec<String>) {
    let gs = r.base_series(dim, rho);
    let mut ev = vec![];
    if let Some(h) = hinge_of(r, dim, rho) {
        ev.push(format!(
            "{dim}D, ρ_v = {rho}: two-regime fit R_c = {} (Δχ² <= 1: {} .. {}), plateau dΛ/dx = {} /m, rise {} /m per unit R below R_c (reported, not tested)",
            fmt(h.rc),
            fmt(h.rc_range.0),
            fmt(h.rc_range.1),
            fmt(h.plateau),
            fmt(h.rise)
        ));
    }
    let one_seed = gs
        .iter()
        .filter(|g| g.slope.as_ref().is_some_and(|e| e.dof.is_none()))
        .count();
    if one_seed > 0 {
        ev.push(format!("{dim}D ρ_v = {rho}: {one_seed} R value(s) with one seed: their block errors are shown, not tested"));
    }
    let missing = missing_r(r, dim, rho, "", |_| true);
    if !missing.is_empty() {
        ev.push(missing);
    }
    let below = tested_slopes(r, dim, rho, |x| x <= PAPER_RC);
    let from = if dim == 3 { PLATEAU_3D_FROM } else { PAPER_RC };
    let above = tested_slopes(r, dim, rho, |x| x >= from);
    let rise = slope_of(&below)
        .filter(|_| below.len() >= MIN_RISE_R)
        .map(|b| Est {
            error_from: "weighted slope [1/m per unit R]".into(),
            ..b
        });
    let tests = vec![
        SubTest::direction(
            format!("{dim}D ρ_v = {rho}: dΛ/dx rises with R over R <= {PAPER_RC}"),
            "one-sided t on the weighted slope",
            rise,
            true,
            format!(
                "{} R value(s) with seed errors at R <= {PAPER_RC}, needs {MIN_RISE_R}",
                below.len()
            ),
        ),
        SubTest::equivalence(
            format!("{dim}D ρ_v = {rho}: dΛ/dx is nearly constant over R >= {from}"),
            "equivalence (two one-sided t) on the fitted relative change",
            &format!("±{} % of the mean", PLATEAU_MARGIN * 100.0),
            relative_change(&above),
            (-PLATEAU_MARGIN, PLATEAU_MARGIN),
            format!(
                "{} R value(s) with seed errors at R >= {from}, needs 2",
                above.len()
            ),
        ),
    ];
    (tests, ev)
}

/// The block error of a seed mean over its seed error (a diagnostic: far
/// below 1 means the blocks understate the error), "-" for one seed.
pub fn block_ratio(e: &Option<Est>) -> String {
    match e {
        Some(Est {
            se: Some(s),
            block_se: Some(b),
            dof: Some(_),
            ..
        }) if *s > 0.0 => fmt(b / s),
        _ => "-".into(),
    }
}

fn slope_table(r: &StudyReport) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rows = Vec::new();
    for g in &r.groups {
        let mut row = group_cells(g);
        row.extend([
            g.seeds.len().to_string(),
            est_or_dash(&g.slope),
            g.slope
                .as_ref()
                .map(|e| e.error_from.clone())
                .unwrap_or_default(),
            est_or_dash(&g.rate),
            block_ratio(&g.slope),
        ]);
        rows.push(row);
    }
    (
        [
            "dim",
            "R_λ",
            "ρ_v",
            "condition",
            "seeds",
            "dΛ/dx [1/m]",
            "error from",
            "(L_y/n_s) dΛ/dx",
            "block / seed error",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    )
}

/// Claim 2 (dLambda/dx rises up to R_c ~ 300, then stays nearly constant)
/// judged on the report: the verdict, its reason, the tests, evidence and
/// table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let mut tests = Vec::new();
    let mut evidence = Vec::new();
    for dim in [2, 3] {
        if r.densities(dim).is_empty() {
            tests.push(SubTest::untestable(
                format!("{dim}D: dΛ/dx rises, then stays nearly constant"),
                "-",
                "-",
                format!("no {dim}D points in the study"),
            ));
            continue;
        }
        for rho in r.densities(dim) {
            let (t, ev) = rise_and_plateau(r, dim, rho);
            tests.extend(t);
            evidence.extend(ev);
        }
    }
    let (verdict, why) = verdict_of(&mut tests);
    ClaimResult {
        evidence,
        tests,
        table: Some(slope_table(r)),
        figures: vec!["fig4_slope".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
