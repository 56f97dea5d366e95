//! The paper's claims and their criteria. Each criterion is written here,
//! in the code, independent of any result: the report applies it to
//! whatever the study holds and gives the verdict it yields.

use super::report::{
    condition_label, Claim, Est, Group, StudyReport, Verdict, CONTACT_R, PAPER_RC, Z,
};

fn fmt(v: f64) -> String {
    crate::analysis::output::sig(v, 3)
}

fn est_or_dash(e: &Option<Est>) -> String {
    e.as_ref().map(Est::show).unwrap_or_else(|| "-".into())
}

/// Every claim, 1..7.
pub fn all(r: &StudyReport) -> Vec<Claim> {
    vec![
        claim1(r),
        claim2(r),
        claim3(r),
        claim4(r),
        claim5(r),
        claim6(r),
        claim7(r),
    ]
}

fn missing_r(
    r: &StudyReport,
    dim: usize,
    rho: f64,
    cond: &str,
    pred: impl Fn(f64) -> bool,
) -> String {
    let m: Vec<String> = r
        .missing
        .iter()
        .filter(|m| {
            m.dim == dim && m.volume_fraction == rho && m.condition == cond && pred(m.reynolds)
        })
        .map(|m| format!("R = {} ({} core-h)", m.reynolds, fmt(m.core_hours)))
        .collect();
    if m.is_empty() {
        String::new()
    } else {
        format!("missing {}D points: {}", dim, m.join(", "))
    }
}

/// Claim 1: Lambda(x) is linear.
fn claim1(r: &StudyReport) -> Claim {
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
    Claim {
        number: 1,
        title: "Λ(x) grows linearly along the channel".into(),
        paper: "The size Λ of the mixing zone increases linearly along the channel, at every R_λ and density (Fig. 3a, 3b; Fig. 7 in 3D).".into(),
        figure: "Fig. 3a".into(),
        criterion: "Least-squares line through Λ(x) over the slices without empty intervals, per point of the base condition. Reproduced if R² >= 0.95 at every point, contradicted if R² < 0.90 at any, else inconclusive. Reported beside it: where the line crosses Λ = 0 (the entrance length) and the sign runs of the residuals (far fewer runs than at random mean a systematic curvature).".into(),
        verdict,
        why,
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
    }
}

/// The weighted two-regime fit of s(R): s = s_c + b (R - R_c) below R_c,
/// s_c above, by a scan of R_c; with the R_c interval where chi^2 stays
/// within 1 of its minimum.
#[derive(Clone, Debug)]
pub struct Hinge {
    /// Best R_c.
    pub rc: f64,
    /// Its interval (chi^2_min + 1).
    pub rc_range: (f64, f64),
    /// Plateau value.
    pub plateau: f64,
    /// Slope below R_c.
    pub rise: f64,
}

/// Fits the hinge to (R, s, se): needs 4 points with errors (three free
/// parameters; with 3 points it would pass through them exactly).
pub fn hinge(pts: &[(f64, f64, f64)]) -> Option<Hinge> {
    if pts.len() < 4 || pts.iter().any(|p| p.2.is_nan() || p.2 <= 0.0) {
        return None;
    }
    let (lo, hi) = (pts[0].0, pts[pts.len() - 1].0);
    let fit_at = |rc: f64| -> (f64, f64, f64) {
        // WLS on basis [1, min(R - rc, 0)].
        let (mut s00, mut s01, mut s11, mut t0, mut t1) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(x, y, e) in pts {
            let w = 1.0 / (e * e);
            let u = (x - rc).min(0.0);
            s00 += w;
            s01 += w * u;
            s11 += w * u * u;
            t0 += w * y;
            t1 += w * u * y;
        }
        let det = s00 * s11 - s01 * s01;
        let (a, b) = if det.abs() < 1e-300 {
            (t0 / s00, 0.0)
        } else {
            ((s11 * t0 - s01 * t1) / det, (s00 * t1 - s01 * t0) / det)
        };
        let chi: f64 = pts
            .iter()
            .map(|&(x, y, e)| ((y - a - b * (x - rc).min(0.0)) / e).powi(2))
            .sum();
        (chi, a, b)
    };
    let n = 400;
    let grid: Vec<f64> = (0..=n)
        .map(|k| lo * (hi / lo).powf(k as f64 / n as f64))
        .collect();
    let fits: Vec<(f64, (f64, f64, f64))> = grid.iter().map(|&rc| (rc, fit_at(rc))).collect();
    let best = fits.iter().min_by(|a, b| a.1 .0.total_cmp(&b.1 .0))?;
    let within: Vec<f64> = fits
        .iter()
        .filter(|f| f.1 .0 <= best.1 .0 + 1.0)
        .map(|f| f.0)
        .collect();
    Some(Hinge {
        rc: best.0,
        rc_range: (within[0], within[within.len() - 1]),
        plateau: best.1 .1,
        rise: best.1 .2,
    })
}

/// Whether the values rise with R (weighted slope > Z se; for two points
/// their difference), or `None` without the points or errors.
fn trend(pts: &[(f64, f64, f64)]) -> Option<(f64, f64)> {
    if pts.len() < 2 || pts.iter().any(|p| p.2.is_nan() || p.2 <= 0.0) {
        return None;
    }
    if pts.len() == 2 {
        let d = pts[1].1 - pts[0].1;
        let s = (pts[0].2.powi(2) + pts[1].2.powi(2)).sqrt();
        return Some((d / (pts[1].0 - pts[0].0), s / (pts[1].0 - pts[0].0)));
    }
    let (mut sw, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, y, e) in pts {
        let w = 1.0 / (e * e);
        sw += w;
        sx += w * x;
        sy += w * y;
        sxx += w * x * x;
        sxy += w * x * y;
    }
    let det = sw * sxx - sx * sx;
    if det <= 0.0 {
        return None;
    }
    Some(((sw * sxy - sx * sy) / det, (sw / det).sqrt()))
}

/// (R, value, se) of the groups with an error bar.
fn points_of(gs: &[&Group], f: impl Fn(&Group) -> Option<Est>) -> (Vec<(f64, f64, f64)>, usize) {
    let mut out = Vec::new();
    let mut no_err = 0;
    for g in gs {
        if let Some(e) = f(g) {
            match e.se {
                Some(s) if s > 0.0 => out.push((g.reynolds, e.value, s)),
                _ => no_err += 1,
            }
        }
    }
    (out, no_err)
}

/// Evaluates claim 2 for one dimension: (verdict, why, evidence, hinge).
fn rise_and_plateau(r: &StudyReport, dim: usize, rho: f64) -> (Verdict, String, Vec<String>) {
    let gs = r.base_series(dim, rho);
    let (pts, no_err) = points_of(&gs, |g| g.slope.clone());
    let mut ev = vec![];
    if no_err > 0 {
        ev.push(format!(
            "{dim}D ρ_v = {rho}: {no_err} R value(s) without an error bar left out"
        ));
    }
    let below: Vec<(f64, f64, f64)> = pts.iter().copied().filter(|p| p.0 <= PAPER_RC).collect();
    let above: Vec<(f64, f64, f64)> = pts.iter().copied().filter(|p| p.0 >= PAPER_RC).collect();
    if let Some(h) = hinge(&pts) {
        ev.push(format!(
            "{dim}D, ρ_v = {rho}: two-regime fit R_c = {} (Δχ² <= 1: {} .. {}), plateau dΛ/dx = {} /m, rise {} /m per unit R below R_c",
            fmt(h.rc),
            fmt(h.rc_range.0),
            fmt(h.rc_range.1),
            fmt(h.plateau),
            fmt(h.rise)
        ));
    }
    let rise = trend(&below);
    let flat = trend(&above);
    if let Some((b, s)) = rise {
        ev.push(format!(
            "{dim}D ρ_v = {rho}: slope of dΛ/dx against R for R <= {PAPER_RC}: {} ± {} per unit R ({:+.1} SE)",
            fmt(b),
            fmt(s),
            b / s
        ));
    }
    if let Some((b, s)) = flat {
        ev.push(format!(
            "{dim}D ρ_v = {rho}: slope of dΛ/dx against R for R >= {PAPER_RC}: {} ± {} per unit R ({:+.1} SE)",
            fmt(b),
            fmt(s),
            b / s
        ));
    }
    let missing = missing_r(r, dim, rho, "", |_| true);
    if !missing.is_empty() {
        ev.push(missing.clone());
    }
    match (rise, flat) {
        (Some((b, s)), _) if b < -Z * s => (
            Verdict::Contradicted,
            format!("{dim}D ρ_v = {rho}: dΛ/dx falls with R below R_c ({:+.1} SE)", b / s),
            ev,
        ),
        (_, Some((b, s))) if b.abs() > Z * s => (
            Verdict::Contradicted,
            format!(
                "{dim}D ρ_v = {rho}: dΛ/dx is not constant above R_c = {PAPER_RC}: it changes by {:+.1} SE over the R range",
                b / s
            ),
            ev,
        ),
        (Some((b, s)), Some(_)) if b > Z * s => (
            Verdict::Reproduced,
            format!("{dim}D ρ_v = {rho}: rises below R_c ({:+.1} SE) and is constant above within {Z} SE", b / s),
            ev,
        ),
        (Some((b, s)), Some(_)) => (
            Verdict::Inconclusive,
            format!("{dim}D ρ_v = {rho}: the rise below R_c is within the errors ({:+.1} SE)", b / s),
            ev,
        ),
        _ => (
            Verdict::Inconclusive,
            format!(
                "{dim}D ρ_v = {rho}: needs at least 2 R values with error bars on each side of R_c = {PAPER_RC} (has {} at R <= {PAPER_RC}, {} at R >= {PAPER_RC}; the missing points and their cost are listed below)",
                below.len(),
                above.len(),
            ),
            ev,
        ),
    }
}

fn combine_verdicts(parts: &[(Verdict, String)]) -> (Verdict, String) {
    let why = parts
        .iter()
        .map(|p| p.1.clone())
        .collect::<Vec<_>>()
        .join("; ");
    let v = if parts.iter().any(|p| p.0 == Verdict::Contradicted) {
        Verdict::Contradicted
    } else if !parts.is_empty() && parts.iter().all(|p| p.0 == Verdict::Reproduced) {
        Verdict::Reproduced
    } else {
        Verdict::Inconclusive
    };
    (v, why)
}

/// The first four cells of a row about a group (dimension, R_lambda,
/// rho_v, condition), the same in every claim's table.
fn group_cells(g: &Group) -> Vec<String> {
    vec![
        format!("{}D", g.dim),
        fmt(g.reynolds),
        fmt(g.volume_fraction),
        condition_label(&g.condition),
    ]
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
        ]
        .map(String::from)
        .to_vec(),
        rows,
    )
}

/// Claim 2: dLambda/dx rises up to R_c ~ 300, then stays nearly constant.
fn claim2(r: &StudyReport) -> Claim {
    let mut parts = Vec::new();
    let mut evidence = Vec::new();
    for dim in [2, 3] {
        if r.densities(dim).is_empty() {
            parts.push((
                Verdict::Inconclusive,
                format!("no {dim}D points in the study"),
            ));
            continue;
        }
        for rho in r.densities(dim) {
            let (v, w, ev) = rise_and_plateau(r, dim, rho);
            parts.push((v, w));
            evidence.extend(ev);
        }
    }
    let (verdict, why) = combine_verdicts(&parts);
    Claim {
        number: 2,
        title: "dΛ/dx rises with R_λ up to R_c ≈ 300, then stays nearly constant".into(),
        paper: "The slope dΛ/dx grows with R_λ up to R_c ≈ 300 and stays almost constant above it, in 2D and in 3D (Fig. 4).".into(),
        figure: "Fig. 4".into(),
        criterion: format!("At the base condition and the density with most R values, per dimension: the weighted slope of dΛ/dx against R over R <= {PAPER_RC} must be positive by more than {Z} SE (rise), and over R >= {PAPER_RC} within {Z} SE of zero (plateau). Contradicted if it falls below R_c or changes above it by more than {Z} SE; inconclusive without 2 points with error bars on each side. Reproduced only if both dimensions are. A two-regime fit (a line up to R_c, a constant above, R_c scanned, its interval where χ² is within 1 of the minimum) estimates R_c."),
        verdict,
        why,
        evidence,
        table: Some(slope_table(r)),
        figures: vec!["fig4_slope".into()],
    }
}

/// Claim 3: lower density mixes faster.
fn claim3(r: &StudyReport) -> Claim {
    let mut parts = Vec::new();
    let mut evidence = Vec::new();
    let mut tested = 0;
    let mut rs: Vec<(usize, f64)> = r
        .groups
        .iter()
        .filter(|g| g.condition.is_empty())
        .map(|g| (g.dim, g.reynolds))
        .collect();
    rs.dedup();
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
        let pts: Vec<(f64, f64, f64)> = gs
            .iter()
            .filter_map(|g| {
                let e = g.slope.as_ref()?;
                Some((g.volume_fraction, e.value, e.se?))
            })
            .collect();
        let Some((b, s)) = trend(&pts) else {
            parts.push((
                Verdict::Inconclusive,
                format!("{dim}D R = {re}: no error bars"),
            ));
            continue;
        };
        tested += 1;
        evidence.push(format!(
            "{dim}D, R_λ = {re}: d(dΛ/dx)/dρ_v = {} ± {} /m over ρ_v = {} ({:+.1} SE)",
            fmt(b),
            fmt(s),
            gs.iter()
                .map(|g| fmt(g.volume_fraction))
                .collect::<Vec<_>>()
                .join(", "),
            b / s
        ));
        parts.push(if b < -Z * s {
            (
                Verdict::Reproduced,
                format!("{dim}D R = {re}: falls with density"),
            )
        } else if b > Z * s {
            (
                Verdict::Contradicted,
                format!("{dim}D R = {re}: rises with density ({:+.1} SE)", b / s),
            )
        } else {
            (
                Verdict::Inconclusive,
                format!("{dim}D R = {re}: no significant trend ({:+.1} SE)", b / s),
            )
        });
    }
    let (verdict, why) = if tested == 0 {
        (
            Verdict::Inconclusive,
            "needs two or more densities at the same R (the study has one)".to_string(),
        )
    } else {
        combine_verdicts(&parts)
    };
    Claim {
        number: 3,
        title: "Lower density mixes faster".into(),
        paper: "At fixed R_λ (800 in the figure), systems of lower density mix faster; the inset gives the growth rate against ρ_v (Fig. 3b).".into(),
        figure: "Fig. 3b".into(),
        criterion: format!("At each R with two or more densities (base condition), the weighted slope of dΛ/dx against ρ_v must be negative by more than {Z} SE. Reproduced if it is at every such R, contradicted if it is positive by more than {Z} SE at any, else inconclusive."),
        verdict,
        why,
        evidence,
        table: None,
        figures: vec!["fig3b_density".into()],
    }
}

/// Claim 4: 3D slower than 2D at low R, faster at high R; 2D saturates sooner.
fn claim4(r: &StudyReport) -> Claim {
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
    Claim {
        number: 4,
        title: "3D mixes slower than 2D at low R_λ, faster at high R_λ; 2D saturates sooner".into(),
        paper: "In 3D the mixing is slower than in 2D at low R_λ and faster at high R_λ, and the 2D slope saturates at a lower R_λ (Fig. 4, open 2D and filled 3D symbols).".into(),
        figure: "Fig. 4".into(),
        criterion: format!("At each R with both dimensions (base condition, common density), the box-independent rate (L_y/n_s) dΛ/dx of 3D minus 2D in combined SE: below R = {PAPER_RC} it must be < -{Z}, at R >= {PAPER_RC} > +{Z}; and the R_c interval of the 2D two-regime fit must lie below the 3D one. Reproduced if all three hold, contradicted if any opposite holds beyond {Z} SE, else inconclusive."),
        verdict,
        why,
        evidence,
        table: Some((
            ["R_λ", "3D rate", "2D rate", "3D / 2D", "3D − 2D [SE]", "raw dΛ/dx 3D / 2D"].map(String::from).to_vec(),
            rows,
        )),
        figures: vec!["fig4b_rate".into()],
    }
}

/// Claim 5: D(x)/D(x_ref) collapses; D(x_ref) ~ R^2.
fn claim5(r: &StudyReport) -> Claim {
    let mut evidence = Vec::new();
    let mut parts = Vec::new();
    let Some(&rho) = r.densities(2).first() else {
        return Claim {
            number: 5,
            title: "D(x)/D(x_ref) collapses and D(x_ref) ∝ R²".into(),
            paper: String::new(),
            figure: "Fig. 5".into(),
            criterion: String::new(),
            verdict: Verdict::Inconclusive,
            why: "no 2D points".into(),
            evidence,
            table: None,
            figures: vec![],
        };
    };
    let gs = r.base_series(2, rho);
    // Collapse: per slice, the spread over R of D/D_ref against its errors.
    let mut ratios = Vec::new();
    let mut spreads = Vec::new();
    let curves: Vec<Vec<(f64, f64, f64)>> = gs
        .iter()
        .filter_map(|g| {
            let a = r.points[g.points[0]].analysis.as_ref()?;
            Some(
                a.measures
                    .dispersion
                    .iter()
                    .filter_map(|d| Some((d.x, d.d_over_ref?, d.d_over_ref_se?)))
                    .collect(),
            )
        })
        .collect();
    if curves.len() >= 3 {
        let xs: Vec<f64> = curves[0].iter().map(|c| c.0).collect();
        for x in xs {
            let at: Vec<(f64, f64)> = curves
                .iter()
                .filter_map(|c| c.iter().find(|p| p.0 == x).map(|p| (p.1, p.2)))
                .collect();
            if at.len() < 3 {
                continue;
            }
            let n = at.len() as f64;
            let m = at.iter().map(|a| a.0).sum::<f64>() / n;
            let sd = (at.iter().map(|a| (a.0 - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let err = at.iter().map(|a| a.1).sum::<f64>() / n;
            if err > 0.0 {
                ratios.push(sd / err);
                spreads.push(sd / m.abs().max(1e-300));
            }
        }
    }
    if ratios.is_empty() {
        parts.push((
            Verdict::Inconclusive,
            "collapse: needs D(x)/D(x_ref) at 3 or more R values (one seed each is enough: errors from the erfinv fits)".to_string(),
        ));
    } else {
        let q = ratios.iter().sum::<f64>() / ratios.len() as f64;
        let sp = spreads.iter().sum::<f64>() / spreads.len() as f64;
        evidence.push(format!(
            "collapse over {} R values and {} slices: spread across R / mean error = {} (relative spread {} %)",
            curves.len(),
            ratios.len(),
            fmt(q),
            fmt(100.0 * sp)
        ));
        parts.push(if q <= Z {
            (
                Verdict::Reproduced,
                format!(
                    "the curves collapse within the errors (spread / error = {})",
                    fmt(q)
                ),
            )
        } else {
            (
                Verdict::Contradicted,
                format!("the spread across R is {} times the errors", fmt(q)),
            )
        });
    }
    // Exponent of D(x_ref) against R.
    let pts: Vec<(f64, f64, f64)> = gs
        .iter()
        .filter_map(|g| {
            let d = g.d_ref.as_ref()?;
            let fit_se = r.points[g.points[0]].analysis.as_ref().and_then(|a| {
                let x = a.measures.x_ref?;
                a.measures
                    .dispersion
                    .iter()
                    .find(|row| row.x == x)
                    .and_then(|row| row.d_se)
            });
            let se = d.se.or(fit_se)?;
            (d.value > 0.0).then(|| (g.reynolds.ln(), d.value.ln(), se / d.value))
        })
        .collect();
    match trend(&pts).filter(|_| pts.len() >= 3) {
        Some((p, s)) => {
            evidence.push(format!(
                "D(x_ref) ∝ R^p with p = {} ± {} over R = {}",
                fmt(p),
                fmt(s),
                gs.iter()
                    .filter(|g| g.d_ref.is_some())
                    .map(|g| fmt(g.reynolds))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
            parts.push(if (p - 2.0).abs() <= Z * s {
                (
                    Verdict::Reproduced,
                    format!("p = {} ± {} is consistent with 2", fmt(p), fmt(s)),
                )
            } else {
                (
                    Verdict::Contradicted,
                    format!(
                        "p = {} ± {} differs from 2 by {:.1} SE",
                        fmt(p),
                        fmt(s),
                        (p - 2.0).abs() / s
                    ),
                )
            });
        }
        None => parts.push((
            Verdict::Inconclusive,
            "the exponent needs D(x_ref) with an error at 3 or more R".into(),
        )),
    }
    let (verdict, why) = combine_verdicts(&parts);
    let rows = gs
        .iter()
        .map(|g| {
            vec![
                fmt(g.reynolds),
                est_or_dash(&g.d_ref),
                g.d_ref
                    .as_ref()
                    .map(|e| e.error_from.clone())
                    .unwrap_or_default(),
            ]
        })
        .collect();
    Claim {
        number: 5,
        title: "D(x)/D(x_ref) collapses onto one curve, and D(x_ref) ∝ R_λ²".into(),
        paper: "Rescaled by its value at x_ref = 0.02 m, the dispersion coefficient D(x, R_λ) collapses onto one curve for all R_λ, and D(x_ref, R_λ) grows quadratically with R_λ (Fig. 5 and its inset).".into(),
        figure: "Fig. 5".into(),
        criterion: format!("2D, base condition, the density with most R. Collapse: at each slice with D/D_ref at 3 or more R, the standard deviation across R over the mean error bar; reproduced if its mean over the slices is <= {Z}, contradicted above. Exponent: weighted fit of ln D(x_ref) against ln R (3 or more R with errors); reproduced if within {Z} SE of 2, contradicted otherwise. Both must hold."),
        verdict,
        why,
        evidence,
        table: Some((
            ["R_λ", "D(x_ref) [m²/s]", "error from"].map(String::from).to_vec(),
            rows,
        )),
        figures: vec!["fig5_dispersion".into()],
    }
}

/// The exponent the time scales predict over a transit: 4 while the
/// transit is short against the drag response (lateral velocity still
/// building up), 2 while short against T_L only, 1 beyond.
fn predicted_exponent(s: &super::report::Scales, stokes: bool) -> (f64, String) {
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

/// Claim 6: "hints toward anomalous dispersion".
fn claim6(r: &StudyReport) -> Claim {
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
    Claim {
        number: 6,
        title: "\"Hints toward anomalous dispersion\"".into(),
        paper: "Since D is not constant along the channel, the paper sees hints toward anomalous dispersion.".into(),
        figure: "— (not in the paper; our MSD figure)".into(),
        criterion: "The lateral MSD of single particles since their exact entry, free particles only (reflected ones apart), fitted as t^α below a quarter of the wall saturation. The model's time scales (transit L_x/<u_s>, drag response 1/(β σ_u), T_L) predict α = 4 while the transit is shorter than the drag response (velocity still building up), 2 while shorter than T_L, 1 beyond. 'Anomalous' would be an α that is none of these (within max(2 SE, 0.3)). Contradicted if at every point α is the predicted one: the growth is then a known pre-asymptotic regime.".into(),
        verdict,
        why,
        evidence: vec!["time scales from the configuration, as `chanmix params` prints them; the drag response of the quadratic law at a slip of σ_u".into()],
        table: Some((
            ["dim", "R_λ", "ρ_v", "condition", "α", "α predicted", "particles", "transit [ms]", "drag response [ms]", "T_L [ms]", "t_η [ms]"]
                .map(String::from)
                .to_vec(),
            rows,
        )),
        figures: vec!["fig6_msd".into(), "fig6b_msd_distance".into()],
    }
}

/// Claim 7: contacts hardly matter below R ~ 400, dominate above.
fn claim7(r: &StudyReport) -> Claim {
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
    Claim {
        number: 7,
        title: "Below R_λ ≈ 400 (St < 1) the contact law hardly matters; above it collisions dominate".into(),
        paper: "For R_λ below about 400 (St < 1) the particles follow the flow and the collision model hardly matters; above, collisions dominate the dynamics.".into(),
        figure: "— (argued in the text)".into(),
        criterion: format!("The contacts-off control against the base at the same (dim, R, ρ_v): dΛ/dx differs by more than {Z} combined SE or not. Reproduced if it does not at every R < {CONTACT_R} and does at every R >= {CONTACT_R}; contradicted if either fails; inconclusive without controls on both sides."),
        verdict,
        why,
        evidence: vec![],
        table: Some((
            ["dim", "R_λ", "ρ_v", "St", "dΛ/dx off / on", "off − on [SE]"].map(String::from).to_vec(),
            rows,
        )),
        figures: vec!["fig7_controls".into()],
    }
}
