//! The claims' verdicts on hand-built studies: for each claim a study that
//! reproduces it, one that contradicts it and one that cannot decide, so
//! that every branch of a criterion is seen to give its verdict (a real
//! quick study gives "inconclusive" almost everywhere). The points go
//! through the report's own grouping and controls ([`super::build`]), so
//! the error bars are combined as in a real report.

use super::build::{controls, group};
use super::claims;
use super::model::{ClaimResult, PointRow, StudyReport, Verdict};
use std::collections::BTreeMap;

/// A point of the base condition with nothing measured: each test sets
/// what its claim reads.
fn point(dim: usize, reynolds: f64, rho: f64) -> PointRow {
    PointRow {
        id: format!("{dim}-{reynolds}-{rho}"),
        label: format!("dim={dim} reynolds={reynolds} volume_fraction={rho}"),
        dim,
        reynolds,
        volume_fraction: rho,
        seed: 1,
        state: "complete".into(),
        interval_width: Some(1.0),
        ..PointRow::default()
    }
}

/// The seeds 1, 2, 3 of a point, with `v(k)` for k = -1, 0, 1 applied to
/// each: the claims test seed errors only, so a group needs seeds.
fn seeds(p: PointRow, v: impl Fn(f64, PointRow) -> PointRow) -> Vec<PointRow> {
    (1..=3)
        .map(|seed| {
            let mut q = v(seed as f64 - 2.0, p.clone());
            q.seed = seed;
            q.id = format!("{}-s{seed}", q.id);
            q
        })
        .collect()
}

/// Three seeds with dLambda/dx = `slope` - d, `slope`, `slope` + d, so
/// that the seeds' standard error is `se` (d = se sqrt 3), each with its
/// block error `se` (with interval width 1 the box-independent rate
/// equals the slope).
fn sloped(dim: usize, reynolds: f64, rho: f64, slope: f64, se: f64) -> Vec<PointRow> {
    let d = se * 3f64.sqrt();
    seeds(point(dim, reynolds, rho), |k, p| PointRow {
        slope: Some(slope + k * d),
        slope_blocks: Some((slope + k * d, se)),
        ..p
    })
}

/// One seed only: a block error, no seed error.
fn one_seed(dim: usize, reynolds: f64, rho: f64, slope: f64, se: f64) -> PointRow {
    PointRow {
        slope: Some(slope),
        slope_blocks: Some((slope, se)),
        ..point(dim, reynolds, rho)
    }
}

/// A point's analysis as claims 1, 4, 5 and 6 read it: Lambda(x) at the
/// given slices, the dispersion rows (x, D, D/D_ref) and the MSD's local
/// exponents (lag, exponent).
fn analysis(
    dim: usize,
    lambda: &[(f64, f64)],
    dispersion: &[(f64, f64, f64)],
    local_exponents: &[(f64, f64)],
) -> Box<crate::analysis::Report> {
    let lam: Vec<serde_json::Value> = lambda
        .iter()
        .enumerate()
        .map(|(k, &(x, l))| {
            serde_json::json!({"slice": k, "x": x, "x_lo": x, "x_hi": x, "lambda": l,
                "lambda_per_ns": l / 100.0, "empty": 0, "particles": 100.0, "in_fit": true,
                "dispersion_index": null})
        })
        .collect();
    let disp: Vec<serde_json::Value> = dispersion
        .iter()
        .enumerate()
        .map(|(k, &(x, d, q))| {
            serde_json::json!({"slice": k, "x": x, "slope": null, "d": d,
                "d_se": 0.01 * d, "points": 10, "saturated": 0,
                "d_over_ref": q, "d_over_ref_se": 0.05})
        })
        .collect();
    let x_ref = dispersion.get(1).map(|d| d.0);
    let d_ref = dispersion.get(1).map(|d| d.1);
    let msd = serde_json::json!({"source": "test", "particles": 100, "reflected_particles": 0,
        "rows": [], "reflected_rows": [], "distance_rows": [], "reflected_distance_rows": [],
        "local_exponents": local_exponents, "saturation": 1.0, "transit_time": 1.0,
        "fit": null, "exponent": null, "exponent_se": null, "fit_range": null, "fit_rule": "test"});
    let a = serde_json::json!({
        "file": "t.mcap", "dim": dim, "reynolds": 100.0, "volume_fraction": 0.1,
        "lengths": [0.04, 0.002], "dt": 1e-6, "mean_velocity": 1.0,
        "taylor_diffusivity": 1e-6, "radius": 1e-5, "source": "base grid",
        "from_step": 0, "until_step": 1, "start_rule": "test", "samples": 1,
        "geometry": {"dim": dim, "lengths": [0.04, 0.002], "width": 0.001,
            "slices": [], "ny": 10, "nz": 1},
        "measures": {"intervals": [], "lambda": lam, "lambda_fit": null,
            "dispersion": disp, "x_ref": x_ref, "d_ref": d_ref},
        "clustering": null, "msd": msd, "notes": []
    });
    Box::new(serde_json::from_value(a).expect("analysis"))
}

/// The report of these points, grouped and with the controls compared, as
/// `build` makes it from a workspace.
fn report(points: Vec<PointRow>) -> StudyReport {
    let groups = group(&points);
    let mut r = StudyReport {
        study: "test".into(),
        description: String::new(),
        workspace: String::new(),
        chanmix: String::new(),
        made: String::new(),
        states: BTreeMap::new(),
        points,
        groups,
        claims: Vec::new(),
        controls: Vec::new(),
        missing: Vec::new(),
        core_hours_left: 0.0,
        rate: String::new(),
        notes: Vec::new(),
    };
    r.controls = controls(&r);
    r
}

/// Claim `n` (1..7) of the report of these points.
fn claim(n: usize, points: Vec<PointRow>) -> ClaimResult {
    let c = claims::all(&report(points)).swap_remove(n - 1);
    assert_eq!(c.number, n);
    c
}

fn assert_verdict(c: &ClaimResult, v: Verdict) {
    assert_eq!(
        c.verdict, v,
        "claim {}: {}\n{:#?}",
        c.number, c.why, c.tests
    );
}

/// A series of one dimension at rho = 0.1: (R, dLambda/dx), seed error 0.01.
fn series(dim: usize, values: &[(f64, f64)]) -> Vec<PointRow> {
    values
        .iter()
        .flat_map(|&(re, s)| sloped(dim, re, 0.1, s, 0.01))
        .collect()
}

/// Rises up to R = 200, then constant.
const EARLY: [(f64, f64); 6] = [
    (100.0, 1.0),
    (200.0, 2.0),
    (300.0, 2.0),
    (400.0, 2.0),
    (600.0, 2.0),
    (800.0, 2.0),
];

/// Rises up to R = 400, then constant: still rising above R_c = 300 (a
/// plateau in 2D's sense fails; 3D's, from R = 600, holds).
const LATE: [(f64, f64); 6] = [
    (100.0, 0.5),
    (200.0, 1.5),
    (300.0, 2.5),
    (400.0, 3.5),
    (600.0, 3.5),
    (800.0, 3.5),
];

#[test]
fn every_claim_names_its_own_file_which_exists() {
    for c in claims::all(&report(vec![])) {
        let name = std::path::Path::new(c.source)
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        assert!(
            name.starts_with(&format!("claim{}_", c.number)),
            "{}",
            c.source
        );
        assert!(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(c.source)
                .is_file(),
            "{}",
            c.source
        );
        assert!(!c.title.is_empty() && !c.paper.is_empty() && !c.criterion.is_empty());
        assert_verdict(&c, Verdict::Inconclusive);
    }
}

#[test]
fn claim1_linear() {
    // Lambda = a x + e x^2 over 10 slices of 4 cm; the seeds' curvature e
    // scatters by `spread` around `curv`.
    let curved = |curv: f64, spread: f64| -> Vec<PointRow> {
        [100.0, 200.0]
            .iter()
            .flat_map(|&re| {
                seeds(point(2, re, 0.1), move |k, p| {
                    let e = curv + k * spread;
                    let lam: Vec<(f64, f64)> = (1..=10)
                        .map(|i| {
                            let x = 0.004 * i as f64;
                            (x, 500.0 * x + e * x * x)
                        })
                        .collect();
                    PointRow {
                        r2: Some(0.99),
                        analysis: Some(analysis(2, &lam, &[], &[])),
                        ..p
                    }
                })
            })
            .collect()
    };
    // Straight, the seeds' curvature a few % of the slope either way.
    assert_verdict(&claim(1, curved(0.0, 300.0)), Verdict::Reproduced);
    // Convex: the second half's slope about 1.4 times the first's (R^2 of
    // such a curve would pass the old R^2 >= 0.95 rule).
    let c = claim(1, curved(3000.0, 100.0));
    assert_verdict(&c, Verdict::Contradicted);
    assert!(c.why.contains("convex"), "{}", c.why);
    // The seeds disagree: neither shown.
    assert_verdict(&claim(1, curved(0.0, 3000.0)), Verdict::Inconclusive);
    assert_verdict(&claim(1, vec![]), Verdict::Inconclusive);
}

#[test]
fn claim2_rise_and_plateau() {
    let both = |a: &[(f64, f64)], b: &[(f64, f64)]| [series(2, a), series(3, b)].concat();
    assert_verdict(&claim(2, both(&EARLY, &EARLY)), Verdict::Reproduced);
    // 3D approaching its constant later (above 2D's R_c) is what the paper
    // says for 3D: no R_c = 300 is imposed there.
    assert_verdict(&claim(2, both(&EARLY, &LATE)), Verdict::Reproduced);
    // Still rising above R_c = 300 in 2D: not nearly constant there.
    assert_verdict(&claim(2, both(&LATE, &EARLY)), Verdict::Contradicted);
    // Falling below R_c.
    let falling = [(100.0, 3.0), (200.0, 2.0), (300.0, 1.0), (400.0, 1.0)];
    assert_verdict(&claim(2, both(&falling, &EARLY)), Verdict::Contradicted);
    // A drift of 3 % over the plateau is within the margin, 12 % is not,
    // however small the errors.
    let drift = |d: f64| -> Vec<(f64, f64)> {
        EARLY
            .iter()
            .map(|&(re, s)| {
                (
                    re,
                    if re >= 300.0 {
                        s * (1.0 + d * (re - 300.0) / 500.0)
                    } else {
                        s
                    },
                )
            })
            .collect()
    };
    assert_verdict(&claim(2, both(&drift(0.03), &EARLY)), Verdict::Reproduced);
    assert_verdict(&claim(2, both(&drift(0.12), &EARLY)), Verdict::Contradicted);
    // 3D missing: that dimension cannot be decided.
    assert_verdict(&claim(2, series(2, &EARLY)), Verdict::Inconclusive);
    // Two R values below R_c: a rise needs three.
    assert_verdict(
        &claim(2, both(&EARLY[1..], &EARLY[1..])),
        Verdict::Inconclusive,
    );
    // One seed per point: block errors are shown, never tested.
    let single: Vec<PointRow> = [2, 3]
        .iter()
        .flat_map(|&d| {
            EARLY
                .iter()
                .map(move |&(re, s)| one_seed(d, re, 0.1, s, 0.01))
        })
        .collect();
    let c = claim(2, single);
    assert_verdict(&c, Verdict::Inconclusive);
    assert!(c.tests.iter().all(|t| t.p_for.is_none()), "{:#?}", c.tests);
}
#[test]
fn claim3_density() {
    let at = |slopes: &[(f64, f64)]| -> Vec<PointRow> {
        slopes
            .iter()
            .flat_map(|&(rho, s)| sloped(2, 800.0, rho, s, 0.05))
            .collect()
    };
    assert_verdict(
        &claim(3, at(&[(0.05, 2.0), (0.1, 1.5), (0.2, 1.0)])),
        Verdict::Reproduced,
    );
    assert_verdict(
        &claim(3, at(&[(0.05, 1.0), (0.2, 2.0)])),
        Verdict::Contradicted,
    );
    assert_verdict(
        &claim(3, at(&[(0.05, 1.0), (0.2, 1.01)])),
        Verdict::Inconclusive,
    );
    // One density: nothing to compare.
    assert_verdict(&claim(3, at(&[(0.1, 1.0)])), Verdict::Inconclusive);
}

#[test]
fn claim4_dimensions() {
    // 3D slower below R_c, faster above, and still changing over 2D's
    // plateau.
    let study = |d2: &[(f64, f64)], d3: &[(f64, f64)]| [series(2, d2), series(3, d3)].concat();
    let c = claim(4, study(&EARLY, &LATE));
    assert_verdict(&c, Verdict::Reproduced);
    assert_eq!(c.tests.len(), 7, "{:#?}", c.tests);
    assert_verdict(&claim(4, study(&LATE, &EARLY)), Verdict::Contradicted);
    // 2D only.
    assert_verdict(&claim(4, series(2, &EARLY)), Verdict::Inconclusive);
    // 3D equal to 2D: within the errors.
    assert_verdict(&claim(4, study(&EARLY, &EARLY)), Verdict::Inconclusive);
    // The box control (2D in the 3D box's section) at R = 300: its
    // columns are filled there and only there, and the verdict is the
    // same (reported, not tested).
    let mut with_box = study(&EARLY, &LATE);
    with_box.extend(
        sloped(2, 300.0, 0.1, 4.0, 0.01)
            .into_iter()
            .map(|p| PointRow {
                condition: "domain.lx=0.01, domain.ly=0.001".into(),
                ..p
            }),
    );
    let c = claim(4, with_box);
    assert_verdict(&c, Verdict::Reproduced);
    assert_eq!(c.tests.len(), 7);
    let (head, rows) = c.table.as_ref().unwrap();
    let col = head
        .iter()
        .position(|h| h.starts_with("2D in the 3D box"))
        .unwrap();
    let filled: Vec<&str> = rows
        .iter()
        .filter(|row| row[col] != "-")
        .map(|row| row[0].as_str())
        .collect();
    assert_eq!(filled, ["300"], "{rows:?}");
    let at300 = rows.iter().find(|row| row[0] == "300").unwrap();
    assert!(at300[col].starts_with('2'), "4 / 2 = 2: {at300:?}");
    assert!(c.evidence.iter().any(|e| e.contains("separates the two")));
}

/// Three seeds of a 2D point with D(x_ref) = `d` (times 1 + k `noise`) and
/// the rescaled dispersion curve D/D_ref = 1, 1.5, 2 (times 1 + k
/// `curve_noise` + `shift`) at three slices, as claim 5 reads them.
fn dispersed(reynolds: f64, d: f64, shift: f64) -> Vec<PointRow> {
    seeds(point(2, reynolds, 0.1), |k, p| {
        let dk = d * (1.0 + 0.01 * k);
        let q = |v: f64| {
            if v == 1.0 {
                1.0
            } else {
                v * (1.0 + 0.01 * k + shift)
            }
        };
        let rows: Vec<(f64, f64, f64)> = [(0.01, 0.5), (0.02, 1.0), (0.03, 1.5)]
            .iter()
            .map(|&(x, v)| (x, dk * q(v), q(v)))
            .collect();
        PointRow {
            d_ref: Some(dk),
            d_ref_block_se: Some(0.01 * dk),
            analysis: Some(analysis(2, &[], &rows, &[])),
            ..p
        }
    })
}

#[test]
fn claim5_dispersion() {
    let rs = [100.0, 200.0, 400.0];
    let with = |f: &dyn Fn(f64) -> f64, shift: &dyn Fn(f64) -> f64| -> Vec<PointRow> {
        rs.iter()
            .flat_map(|&r| dispersed(r, f(r), shift(r)))
            .collect()
    };
    let quadratic = |r: f64| 1e-6 * (r / 100.0).powi(2);
    let c = claim(5, with(&quadratic, &|_| 0.0));
    assert_verdict(&c, Verdict::Reproduced);
    // D(x_ref) ∝ R: the exponent is shown outside 2 ± 0.1.
    assert_verdict(
        &claim(5, with(&|r| 1e-6 * r / 100.0, &|_| 0.0)),
        Verdict::Contradicted,
    );
    // The curves do not collapse: 30 % higher at R = 400.
    let c2 = claim(5, with(&quadratic, &|r| if r > 300.0 { 0.3 } else { 0.0 }));
    assert_verdict(&c2, Verdict::Contradicted);
    assert!(c2.why.contains("R = 400"), "{}", c2.why);
    // Two R values: the exponent cannot be judged.
    let two: Vec<PointRow> = rs[..2]
        .iter()
        .flat_map(|&r| dispersed(r, quadratic(r), 0.0))
        .collect();
    assert_verdict(&claim(5, two), Verdict::Inconclusive);
    // No 2D point: the early path, with the same claim as the full test.
    let none = claim(5, series(3, &EARLY));
    assert_verdict(&none, Verdict::Inconclusive);
    assert_eq!(
        (&none.title, &none.paper, &none.criterion, &none.figure),
        (&c.title, &c.paper, &c.criterion, &c.figure)
    );
}

#[test]
fn claim6_anomalous() {
    // Scales all zero: the transit is not shorter than T_L, so the time
    // scales predict alpha = 1 (diffusive); the late-time exponent is the
    // mean local exponent over the last third of the lags.
    let with_alpha = |alphas: &[f64], spread: f64, condition: &str| -> Vec<PointRow> {
        let condition = condition.to_string();
        alphas
            .iter()
            .enumerate()
            .flat_map(|(i, &a)| {
                let condition = condition.clone();
                seeds(point(2, 100.0 * (i + 1) as f64, 0.1), move |k, p| {
                    let loc: Vec<(f64, f64)> = (0..9).map(|j| (j as f64, a + k * spread)).collect();
                    PointRow {
                        condition: condition.clone(),
                        analysis: Some(analysis(2, &[], &[], &loc)),
                        ..p
                    }
                })
            })
            .collect()
    };
    assert_verdict(
        &claim(6, with_alpha(&[1.5, 1.5], 0.02, "")),
        Verdict::Reproduced,
    );
    assert_verdict(
        &claim(6, with_alpha(&[1.0, 1.05], 0.02, "")),
        Verdict::Contradicted,
    );
    assert_verdict(
        &claim(6, with_alpha(&[1.0, 1.5], 0.5, "")),
        Verdict::Inconclusive,
    );
    assert_verdict(&claim(6, series(2, &EARLY)), Verdict::Inconclusive);
    // Controls are reported, not counted: an anomalous control beside a
    // predicted base does not change the verdict.
    let mixed = [
        with_alpha(&[1.0, 1.0], 0.02, ""),
        with_alpha(&[1.5, 1.5], 0.02, "physics.contacts=false"),
    ]
    .concat();
    assert_verdict(&claim(6, mixed), Verdict::Contradicted);
    // A transit shorter than T_L and the drag response: not testable here.
    let short: Vec<PointRow> = with_alpha(&[1.5], 0.02, "")
        .into_iter()
        .map(|p| PointRow {
            scales: crate::report::model::Scales {
                transit: 1.0,
                t_lagrangian: 3.0,
                tau_quadratic: 5.0,
                ..Default::default()
            },
            ..p
        })
        .collect();
    let c = claim(6, short);
    assert_verdict(&c, Verdict::Inconclusive);
    assert!(c.why.contains("not testable in this box"), "{}", c.why);
}

#[test]
fn claim7_contacts() {
    // The base and a control at (R, slope of the base, slope of the control).
    let study = |cond: &str, pairs: &[(f64, f64, f64)]| -> Vec<PointRow> {
        pairs
            .iter()
            .flat_map(|&(re, on, off)| {
                let mut v = sloped(2, re, 0.1, on, 0.005);
                v.extend(
                    sloped(2, re, 0.1, off, 0.005)
                        .into_iter()
                        .map(|p| PointRow {
                            condition: cond.into(),
                            ..p
                        }),
                );
                v
            })
            .collect()
    };
    let k = "material.stiffness=10";
    // k hardly matters below R = 400; what it does above is reported only.
    assert_verdict(
        &claim(7, study(k, &[(200.0, 1.0, 1.01), (600.0, 1.0, 2.0)])),
        Verdict::Reproduced,
    );
    assert_verdict(
        &claim(7, study(k, &[(200.0, 1.0, 1.5), (600.0, 1.0, 2.0)])),
        Verdict::Contradicted,
    );
    // Only above R = 400: nothing the claim predicts.
    assert_verdict(
        &claim(7, study(k, &[(600.0, 1.0, 1.01)])),
        Verdict::Inconclusive,
    );
    // Contacts off tests the premise, not the claim: reported, not counted.
    let c = claim(7, study("physics.contacts=false", &[(200.0, 1.0, 2.0)]));
    assert_verdict(&c, Verdict::Inconclusive);
    assert!(
        c.evidence.iter().any(|e| e.contains("premise")),
        "{:?}",
        c.evidence
    );
    assert_verdict(&claim(7, series(2, &EARLY)), Verdict::Inconclusive);
}

#[test]
fn a_condition_is_shown_with_three_digits_and_kept_in_full() {
    use super::model::condition_label;
    assert_eq!(condition_label(""), "base");
    assert_eq!(
        condition_label("material.damping=3.1622776601683796e-06, material.stiffness=10.0"),
        format!(
            "material.damping={}, material.stiffness={}",
            crate::text::sig(3.1622776601683796e-06, 3),
            crate::text::sig(10.0, 3)
        )
    );
    assert_eq!(
        condition_label("physics.drag=\"stokes\""),
        "physics.drag=\"stokes\""
    );
    assert_eq!(
        condition_label("physics.contacts=false"),
        "physics.contacts=false"
    );
}

#[test]
fn holm_keeps_two_marginal_tests_from_contradicting_a_claim() {
    use super::claims::common::decide;
    use super::model::SubTest;
    let t = |p_against: f64| SubTest {
        p_against: Some(p_against),
        ..SubTest::untestable("t".into(), "-", "-", String::new())
    };
    // Each at 0.03 alone would reject; Holm over the two gives 0.06.
    let mut two = vec![t(0.03), t(0.03)];
    assert_eq!(decide(&mut two), Verdict::Inconclusive);
    assert_eq!(two[0].p_against_holm, Some(0.06));
    let mut one = vec![t(0.03)];
    assert_eq!(decide(&mut one), Verdict::Contradicted);
}

/// A seed run with both integrators counts once, with the fixed step's
/// numbers (the two share their random streams), whatever the order of
/// the points; a multistep point with no fixed twin is used, and the
/// report says which points used which integrator.
#[test]
fn a_seed_run_with_both_integrators_counts_once_with_the_fixed_step() {
    use super::build::{integrator_note, set_aside_duplicates};
    let with = |p: PointRow, integrator: &str, slope: f64| PointRow {
        id: format!("{}-{integrator}", p.id),
        integrator: integrator.into(),
        slope: Some(slope),
        ..p
    };
    for flip in [false, true] {
        let mut ps = vec![
            with(one_seed(2, 300.0, 0.2, 0.0, 1.0), "multistep", 10.0),
            with(one_seed(2, 300.0, 0.2, 0.0, 1.0), "fixed", 20.0),
            with(one_seed(2, 100.0, 0.2, 0.0, 1.0), "multistep", 30.0),
        ];
        if flip {
            ps.reverse();
        }
        assert_eq!(
            integrator_note(&ps).map(|n| n.contains("2 of the 3")),
            Some(true)
        );
        set_aside_duplicates(&mut ps);
        let used: Vec<(f64, &str)> = ps
            .iter()
            .filter(|p| p.excluded.is_none())
            .map(|p| (p.slope.unwrap(), p.integrator.as_str()))
            .collect();
        assert_eq!(used.len(), 2, "{used:?}");
        assert!(used.contains(&(20.0, "fixed")) && used.contains(&(30.0, "multistep")));
        let set_aside = ps.iter().find(|p| p.excluded.is_some()).unwrap();
        assert_eq!(set_aside.slope, Some(10.0));
        assert!(set_aside
            .excluded
            .as_ref()
            .unwrap()
            .contains("convergence check"));
        let note = integrator_note(&ps).unwrap();
        assert!(
            note.contains("1 of the 2") && note.contains("2D R = 100"),
            "{note}"
        );
        let g = group(&ps);
        assert_eq!(g.len(), 2);
    }
    // With the fixed step only, nothing to say.
    let fixed = vec![with(one_seed(2, 300.0, 0.2, 0.0, 1.0), "fixed", 1.0)];
    assert_eq!(integrator_note(&fixed), None);
}

/// The mechanism table derives each scale from the points' configuration
/// and says "R only rescales time" only when the ratios that set the
/// spread are the same at every R (here: Table I's parameters at three R,
/// then one R given another drag coefficient).
#[test]
fn the_mechanism_table_says_self_similar_only_when_it_is() {
    use super::page::{mechanism_rows, self_similar};
    let scales = |reynolds: f64, cd: f64| {
        let mut cfg = crate::config::RunConfig::preset("paper-2d", &[]).unwrap();
        cfg.turbulence.reynolds = reynolds;
        cfg.material.drag_coefficient = cd;
        super::build::scales_of(&cfg)
    };
    let study = |cd_at_1000: f64| {
        let ps: Vec<PointRow> = [200.0, 500.0, 1000.0]
            .iter()
            .flat_map(|&re| {
                let cd = if re == 1000.0 { cd_at_1000 } else { 0.45 };
                sloped(2, re, 0.2, 500.0, 1.0)
                    .into_iter()
                    .map(move |p| PointRow {
                        scales: scales(re, cd),
                        ..p
                    })
            })
            .collect();
        report(ps)
    };
    let (head, rows) = mechanism_rows(&study(0.45));
    assert_eq!(rows.len(), 3);
    let col = |name: &str| head.iter().position(|h| *h == name).unwrap();
    // sigma_u = <u_s> in Table I; T_L / transit the same at every R; the
    // Kolmogorov time against the transit falls with R.
    assert!(
        rows.iter().all(|r| r[col("σ_u/<u_s>")] == "1.00"),
        "{rows:?}"
    );
    let tl: Vec<&str> = rows
        .iter()
        .map(|r| r[col("T_L / transit")].as_str())
        .collect();
    assert!(tl.iter().all(|t| *t == tl[0]), "{tl:?}");
    let eta: Vec<f64> = rows
        .iter()
        .map(|r| r[col("τ_η / transit")].parse().unwrap())
        .collect();
    assert!(eta[0] > eta[1] && eta[1] > eta[2], "{eta:?}");
    assert!(rows.iter().all(|r| r[col("regime")] == "frozen"));
    assert!(self_similar(&rows).unwrap().contains("R = 200 .. 1000"));
    // Another drag coefficient at one R: the drag's response time differs.
    let (_, rows) = mechanism_rows(&study(4.5));
    assert_eq!(self_similar(&rows), None);
}
