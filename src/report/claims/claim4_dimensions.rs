//! Claim 4: 3D mixes slower than 2D at low R_λ, faster at high R_λ; 2D
//! saturates sooner (Fig. 4).

use super::claim2_plateau::{relative_change, tested_slopes};
use super::common::{hinge_of, missing_r, verdict_of, ClaimSpec};
use crate::report::model::{ClaimResult, StudyReport, SubTest, PAPER_RC};
use crate::report::stats::{combine, sig3 as fmt, Est, ALPHA};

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
    format!("At each R with both dimensions (base condition, the common density, seed errors): dΛ/dx of 3D minus 2D, as Fig. 4 plots it (the paper compares the slopes of Λ(x), l. 325, with no n_s stated), is negative below R = {PAPER_RC} and positive at R >= {PAPER_RC} (one-sided Welch t each; against: the opposite sign). 2D saturates sooner: over R >= {PAPER_RC} (2D's plateau), the relative change of dΛ/dx across the range (as in claim 2) is larger in 3D than in 2D (one-sided Welch t on the difference; against: smaller). Each test at level {ALPHA}; reproduced if every test supports the claim, contradicted if any is against it after Holm's correction. Reported beside it, not tested: the same comparison as the box-independent rate (L_y/n_s) dΛ/dx and D(x) at the same x in metres (no normalisation at all).")
}

/// D at the slice nearest to `x` [m] of a group's points: the seeds' mean.
fn d_at(r: &StudyReport, g: &crate::report::model::Group, x: f64) -> Option<(f64, Est)> {
    let mut at = None;
    let vals: Vec<(f64, Option<f64>)> = g
        .points
        .iter()
        .filter_map(|&i| {
            let a = r.points[i].analysis.as_ref()?;
            let row = a
                .measures
                .dispersion
                .iter()
                .filter(|d| d.d.is_some())
                .min_by(|p, q| (p.x - x).abs().total_cmp(&(q.x - x).abs()))?;
            at = Some(row.x);
            Some((row.d?, None))
        })
        .collect();
    Some((at?, combine(&vals, "none")?))
}

/// The box control at (rho, R): the 2D group whose only condition is the
/// 3D box's x-y section (`domain.lx` and `domain.ly` set, nothing else).
fn box_control(r: &StudyReport, rho: f64, reynolds: f64) -> Option<&crate::report::model::Group> {
    r.groups.iter().find(|g| {
        g.dim == 2
            && g.volume_fraction == rho
            && g.reynolds == reynolds
            && !g.condition.is_empty()
            && g.condition
                .split(", ")
                .all(|kv| kv.starts_with("domain.lx=") || kv.starts_with("domain.ly="))
    })
}

/// Claim 4 (3D slower than 2D at low R, faster at high R; 2D saturates
/// sooner) judged on the report: the verdict, its reason, the tests,
/// evidence and table, by [`criterion`].
pub fn check(r: &StudyReport) -> ClaimResult {
    let (rho2, rho3) = (r.densities(2), r.densities(3));
    let common: Vec<f64> = rho2.iter().copied().filter(|x| rho3.contains(x)).collect();
    let mut evidence = Vec::new();
    let mut rows = Vec::new();
    let mut tests = Vec::new();
    let diff_test = "one-sided Welch t on 3D − 2D";
    let mut with_box = false;
    if let Some(&rho) = common.first() {
        for g3 in r.base_series(3, rho) {
            let Some(g2) = r
                .base_series(2, rho)
                .into_iter()
                .find(|g| g.reynolds == g3.reynolds)
            else {
                continue;
            };
            let (Some(a), Some(b)) = (&g3.slope, &g2.slope) else {
                continue;
            };
            let show_ratio = |x: &Option<Est>, y: &Option<Est>| match (x, y) {
                (Some(x), Some(y)) => x.ratio(y).map(|q| q.show()).unwrap_or("-".into()),
                _ => "-".into(),
            };
            // D at the same x: the 3D box's middle slice, nearest in 2D.
            let lx3 = g3
                .points
                .first()
                .and_then(|&i| Some(r.points[i].analysis.as_ref()?.lengths[0]));
            let d_same_x = lx3
                .and_then(|lx| d_at(r, g3, 0.5 * lx))
                .and_then(|(x, d3)| Some((x, d3, d_at(r, g2, x)?.1)));
            // The box control: 2D in the 3D box's x-y section, same R.
            let small = box_control(r, rho, g3.reynolds).and_then(|g| g.slope.clone());
            if small.is_some() {
                with_box = true;
            }
            rows.push(vec![
                fmt(g3.reynolds),
                a.show(),
                b.show(),
                a.ratio(b).map(|q| q.show()).unwrap_or("-".into()),
                show_ratio(&g3.slope, &small),
                show_ratio(&small, &g2.slope),
                show_ratio(&g3.rate, &g2.rate),
                d_same_x
                    .as_ref()
                    .map(|(x, d3, d2)| {
                        format!(
                            "{} (x = {} mm)",
                            d3.ratio(d2).map(|q| q.show()).unwrap_or("-".into()),
                            fmt(x * 1e3)
                        )
                    })
                    .unwrap_or("-".into()),
            ]);
            let below = g3.reynolds < PAPER_RC;
            let what = format!(
                "R = {}: 3D mixes {} than 2D (dΛ/dx)",
                fmt(g3.reynolds),
                if below { "slower" } else { "faster" }
            );
            tests.push(SubTest::direction(
                what,
                diff_test,
                a.minus(b),
                !below,
                "needs seed errors in both dimensions".into(),
            ));
        }
    }
    if !tests.iter().any(|t| t.what.contains("slower")) {
        tests.push(SubTest::untestable(
            format!("3D mixes slower than 2D below R = {PAPER_RC}"),
            diff_test,
            "0",
            format!("no R < {PAPER_RC} with both dimensions"),
        ));
    }
    if !tests.iter().any(|t| t.what.contains("faster")) {
        tests.push(SubTest::untestable(
            format!("3D mixes faster than 2D at R >= {PAPER_RC}"),
            diff_test,
            "0",
            format!("no R >= {PAPER_RC} with both dimensions"),
        ));
    }
    // Saturation: over 2D's plateau, 3D still changes more.
    let change =
        |dim: usize, rho: f64| relative_change(&tested_slopes(r, dim, rho, |x| x >= PAPER_RC));
    let what = format!("2D saturates sooner: over R >= {PAPER_RC}, dΛ/dx changes more in 3D");
    let test = "one-sided Welch t on the relative change, 3D − 2D";
    tests.push(SubTest::direction(
        what,
        test,
        common
            .first()
            .and_then(|&rho| change(3, rho)?.minus(&change(2, rho)?)),
        true,
        format!("needs 2 or more R >= {PAPER_RC} with seed errors in both dimensions"),
    ));
    // The two-regime fits, reported.
    let rc = |dim: usize, rho: f64| hinge_of(r, dim, rho);
    if let Some((Some(a), Some(b))) = common.first().map(|&rho| (rc(2, rho), rc(3, rho))) {
        evidence.push(format!(
            "two-regime fits (reported, not tested): R_c 2D {} ({} .. {}), 3D {} ({} .. {})",
            fmt(a.rc),
            fmt(a.rc_range.0),
            fmt(a.rc_range.1),
            fmt(b.rc),
            fmt(b.rc_range.0),
            fmt(b.rc_range.1)
        ));
    }
    let (verdict, why) = verdict_of(&mut tests);
    evidence.push(format!("three readings of \"faster\": dΛ/dx as the paper plots it (tested); the box-independent rate (L_y/n_s) dΛ/dx, growth in interval widths per unit length (with the same n_s in both boxes the raw slope favours the narrower box by L_y(2D)/L_y(3D) = 2); and D(x) at the same x in m²/s, which needs no n_s at all. The 3D box is also shorter (10 mm) and narrower, with walls 0.3 mm apart in z: {}", if with_box {
        "the box control (2D in the 3D box's x-y section, 10 x 1 mm, the same grid cells; columns 5 and 6, reported, not tested) separates the two: 3D against 2D in the same section is the dimension alone, the small 2D box against the paper's 2D box the box alone"
    } else {
        "dimension and box are not separated by these points (a 2D run in the 3D box's x-y section would: `domain.lx`/`domain.ly` as in studies/paper.toml)"
    }));
    if let Some(&rho) = common.first() {
        let m = missing_r(r, 3, rho, "", |_| true);
        if !m.is_empty() {
            evidence.push(m);
        }
    }
    ClaimResult {
        evidence,
        tests,
        table: Some((
            [
                "R_λ",
                "3D dΛ/dx [1/m]",
                "2D dΛ/dx [1/m]",
                "3D / 2D (dΛ/dx)",
                "3D / 2D in the 3D box's section (dΛ/dx)",
                "2D in the 3D box's section / 2D (dΛ/dx)",
                "3D / 2D ((L_y/n_s) dΛ/dx)",
                "3D / 2D (D at the same x)",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        )),
        figures: vec!["fig4b_rate".into()],
        ..SPEC.result(criterion(), verdict, why)
    }
}
