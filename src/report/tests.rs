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

/// A point with dLambda/dx = `slope` and its block error `se` (one seed, so
/// the group's error is the block error; with interval width 1 the
/// box-independent rate equals the slope).
fn sloped(dim: usize, reynolds: f64, rho: f64, slope: f64, se: f64) -> PointRow {
    PointRow {
        slope: Some(slope),
        slope_blocks: Some((slope, se)),
        ..point(dim, reynolds, rho)
    }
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
    assert_eq!(c.verdict, v, "claim {}: {}", c.number, c.why);
}

/// A series of one dimension at rho = 0.1: (R, dLambda/dx), error 0.01.
fn series(dim: usize, values: &[(f64, f64)]) -> Vec<PointRow> {
    values
        .iter()
        .map(|&(re, s)| sloped(dim, re, 0.1, s, 0.01))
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

/// Rises up to R = 400, then constant: still rising above R_c = 300.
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
    let fitted = |r2: &[f64]| -> Vec<PointRow> {
        r2.iter()
            .enumerate()
            .map(|(k, &q)| PointRow {
                r2: Some(q),
                ..sloped(2, 100.0 * (k + 1) as f64, 0.1, 1.0, 0.1)
            })
            .collect()
    };
    assert_verdict(&claim(1, fitted(&[0.99, 0.97])), Verdict::Reproduced);
    assert_verdict(&claim(1, fitted(&[0.99, 0.85])), Verdict::Contradicted);
    assert_verdict(&claim(1, fitted(&[0.99, 0.92])), Verdict::Inconclusive);
    assert_verdict(&claim(1, vec![]), Verdict::Inconclusive);
}

#[test]
fn claim2_rise_and_plateau() {
    let both = |a: &[(f64, f64)], b: &[(f64, f64)]| [series(2, a), series(3, b)].concat();
    assert_verdict(&claim(2, both(&EARLY, &EARLY)), Verdict::Reproduced);
    // Still rising above R_c in 3D.
    assert_verdict(&claim(2, both(&EARLY, &LATE)), Verdict::Contradicted);
    // Falling below R_c.
    let falling = [(100.0, 3.0), (200.0, 2.0), (300.0, 1.0), (400.0, 1.0)];
    assert_verdict(&claim(2, both(&falling, &EARLY)), Verdict::Contradicted);
    // 3D missing: that dimension cannot be decided.
    assert_verdict(&claim(2, series(2, &EARLY)), Verdict::Inconclusive);
    // One R value on each side only.
    assert_verdict(
        &claim(2, both(&EARLY[..2], &EARLY[..2])),
        Verdict::Inconclusive,
    );
}

#[test]
fn claim3_density() {
    let at = |slopes: &[(f64, f64)]| -> Vec<PointRow> {
        slopes
            .iter()
            .map(|&(rho, s)| sloped(2, 800.0, rho, s, 0.05))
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
    // 3D slower below R_c, faster above, and 2D saturating at R = 200
    // against 3D at 400.
    let study = |d2: &[(f64, f64)], d3: &[(f64, f64)]| [series(2, d2), series(3, d3)].concat();
    assert_verdict(&claim(4, study(&EARLY, &LATE)), Verdict::Reproduced);
    assert_verdict(&claim(4, study(&LATE, &EARLY)), Verdict::Contradicted);
    // 2D only.
    assert_verdict(&claim(4, series(2, &EARLY)), Verdict::Inconclusive);
    // 3D equal to 2D: within the errors.
    assert_verdict(&claim(4, study(&EARLY, &EARLY)), Verdict::Inconclusive);
}

/// A 2D point with D(x_ref) = `d` (1 % block error) and the rescaled
/// dispersion curve D/D_ref = 1, 1.5, 2 at three slices (error 0.05) in its
/// analysis, as claim 5 reads them.
fn dispersed(reynolds: f64, d: f64) -> PointRow {
    let rows: Vec<serde_json::Value> = [(0.01, 1.0), (0.02, 1.5), (0.03, 2.0)]
        .iter()
        .enumerate()
        .map(|(k, &(x, q))| {
            serde_json::json!({"slice": k, "x": x, "slope": null, "d": d * q,
                "d_se": 0.01 * d * q, "points": 10, "saturated": 0,
                "d_over_ref": q, "d_over_ref_se": 0.05})
        })
        .collect();
    let a = serde_json::json!({
        "file": "t.mcap", "dim": 2, "reynolds": reynolds, "volume_fraction": 0.1,
        "lengths": [0.04, 0.002], "dt": 1e-6, "mean_velocity": 1.0,
        "taylor_diffusivity": 1e-6, "radius": 1e-5, "source": "base grid",
        "from_step": 0, "until_step": 1, "start_rule": "test", "samples": 1,
        "geometry": {"dim": 2, "lengths": [0.04, 0.002], "width": 0.001,
            "slices": [], "ny": 10, "nz": 1},
        "measures": {"intervals": [], "lambda": [], "lambda_fit": null,
            "dispersion": rows, "x_ref": 0.02, "d_ref": d},
        "clustering": null, "msd": null, "notes": []
    });
    PointRow {
        d_ref: Some(d),
        d_ref_block_se: Some(0.01 * d),
        analysis: Some(Box::new(serde_json::from_value(a).expect("analysis"))),
        ..point(2, reynolds, 0.1)
    }
}

#[test]
fn claim5_dispersion() {
    let rs = [100.0, 200.0, 400.0];
    let quadratic = rs.iter().map(|&r| dispersed(r, 1e-6 * (r / 100.0).powi(2)));
    let c = claim(5, quadratic.collect());
    assert_verdict(&c, Verdict::Reproduced);
    let linear = rs.iter().map(|&r| dispersed(r, 1e-6 * r / 100.0));
    assert_verdict(&claim(5, linear.collect()), Verdict::Contradicted);
    // Two R values: neither the collapse nor the exponent can be judged.
    let two = rs[..2].iter().map(|&r| dispersed(r, 1e-6 * r * r));
    assert_verdict(&claim(5, two.collect()), Verdict::Inconclusive);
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
    // scales predict alpha = 1 (diffusive).
    let with_alpha = |alphas: &[f64]| -> Vec<PointRow> {
        alphas
            .iter()
            .enumerate()
            .map(|(k, &a)| PointRow {
                msd_exponent: Some((a, Some(0.05))),
                ..point(2, 100.0 * (k + 1) as f64, 0.1)
            })
            .collect()
    };
    assert_verdict(&claim(6, with_alpha(&[1.5, 1.5])), Verdict::Reproduced);
    assert_verdict(&claim(6, with_alpha(&[1.0, 1.05])), Verdict::Contradicted);
    assert_verdict(&claim(6, with_alpha(&[1.0, 2.0])), Verdict::Inconclusive);
    assert_verdict(&claim(6, series(2, &EARLY)), Verdict::Inconclusive);
}

#[test]
fn claim7_contacts() {
    // The base and the contacts-off control at (R, slope on, slope off).
    let study = |pairs: &[(f64, f64, f64)]| -> Vec<PointRow> {
        pairs
            .iter()
            .flat_map(|&(re, on, off)| {
                [
                    sloped(2, re, 0.1, on, 0.05),
                    PointRow {
                        condition: "physics.contacts=false".into(),
                        ..sloped(2, re, 0.1, off, 0.05)
                    },
                ]
            })
            .collect()
    };
    assert_verdict(
        &claim(7, study(&[(200.0, 1.0, 1.02), (600.0, 1.0, 2.0)])),
        Verdict::Reproduced,
    );
    assert_verdict(
        &claim(7, study(&[(200.0, 1.0, 2.0), (600.0, 1.0, 2.0)])),
        Verdict::Contradicted,
    );
    assert_verdict(
        &claim(7, study(&[(200.0, 1.0, 1.02), (600.0, 1.0, 1.02)])),
        Verdict::Contradicted,
    );
    // Controls below R = 400 only.
    assert_verdict(
        &claim(7, study(&[(200.0, 1.0, 1.02)])),
        Verdict::Inconclusive,
    );
    assert_verdict(&claim(7, series(2, &EARLY)), Verdict::Inconclusive);
}
