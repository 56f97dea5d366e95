//! The report's statistics: a number with its error bar ([`Est`]), the
//! combination of seeds into one estimate, the tests the claims run on them
//! (Student t with the seeds' degrees of freedom, equivalence within a
//! margin, Holm's correction over a claim's tests) and the weighted fits
//! the claims test (a trend, the two-regime hinge). They know nothing of
//! points or claims, so that every claim and figure computes an error bar,
//! a p-value and a fit the same way.
//!
//! Only the seeds' standard error is used in a test: runs of different
//! seeds are independent, so their scatter is the error of the mean with
//! n - 1 degrees of freedom. A point's block error (from the correlated
//! samples of one run) is kept beside it as a diagnostic ([`Est::block_se`])
//! and never decides a verdict: it is a lower bound where the blocks are
//! shorter than the correlation time.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// "Differs": by more than this many combined standard errors. Used only
/// where a table shows z (the integrator comparison); the claims test with
/// t quantiles and p-values at [`ALPHA`].
pub const Z: f64 = 2.0;

/// The level of every test of a claim: a one-sided test rejects at p <
/// ALPHA, an equivalence test when both of its one-sided tests do.
pub const ALPHA: f64 = 0.05;

/// A number with its standard error and where the error comes from.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Est {
    /// The value.
    pub value: f64,
    /// Its standard error, if known.
    pub se: Option<f64>,
    /// "seeds (n)", "blocks (1 seed)", "fit (1 seed)" or "none".
    pub error_from: String,
    /// The degrees of freedom of `se` where a test may use it (n - 1 for
    /// the mean of n seeds; Welch-Satterthwaite for what is computed from
    /// such means); `None` where `se` is a diagnostic (a block or fit
    /// error of one run), which no test uses.
    pub dof: Option<f64>,
    /// The block standard error of the same mean (from the points' block
    /// errors, sqrt(sum b_i^2) / n), beside the seed error as a diagnostic.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub block_se: Option<f64>,
}

impl Est {
    /// A value with no error bar.
    pub fn bare(value: f64) -> Est {
        Est {
            value,
            se: None,
            error_from: "none".into(),
            dof: None,
            block_se: None,
        }
    }

    /// (se, dof) if a test may use this estimate: a seed error (or one
    /// derived from seed errors) that is positive and finite.
    pub fn testable(&self) -> Option<(f64, f64)> {
        match (self.se, self.dof) {
            (Some(s), Some(d)) if s > 0.0 && s.is_finite() && d > 0.0 => Some((s, d)),
            _ => None,
        }
    }

    /// One-sided p-value against "the true value is at most c" (small when
    /// the value is significantly above c); `None` if not testable.
    pub fn p_above(&self, c: f64) -> Option<f64> {
        let (s, d) = self.testable()?;
        Some(1.0 - t_cdf((self.value - c) / s, d))
    }

    /// One-sided p-value against "the true value is at least c".
    pub fn p_below(&self, c: f64) -> Option<f64> {
        let (s, d) = self.testable()?;
        Some(t_cdf((self.value - c) / s, d))
    }

    /// Two-sided p-value against "the true value is c".
    pub fn p_differs(&self, c: f64) -> Option<f64> {
        Some((2.0 * self.p_above(c)?.min(self.p_below(c)?)).min(1.0))
    }

    /// Equivalence within [lo, hi] (two one-sided tests): the p-value
    /// against "the true value lies outside the margin", the larger of the
    /// two one-sided p-values. Small means: shown to be inside.
    pub fn p_inside(&self, lo: f64, hi: f64) -> Option<f64> {
        Some(self.p_above(lo)?.max(self.p_below(hi)?))
    }

    /// The p-value against "the true value lies inside [lo, hi]": small
    /// when the value is significantly beyond one of the margins (the
    /// smaller one-sided p-value, doubled for the two sides).
    pub fn p_outside(&self, lo: f64, hi: f64) -> Option<f64> {
        Some((2.0 * self.p_below(lo)?.min(self.p_above(hi)?)).min(1.0))
    }

    /// The two-sided (1 - ALPHA) confidence interval, with the t quantile
    /// of the degrees of freedom.
    pub fn interval(&self) -> Option<(f64, f64)> {
        let (s, d) = self.testable()?;
        let q = t_quantile(1.0 - ALPHA / 2.0, d);
        Some((self.value - q * s, self.value + q * s))
    }

    /// self - o, with the combined error and the Welch-Satterthwaite
    /// degrees of freedom (a test of two groups' difference).
    pub fn minus(&self, o: &Est) -> Option<Est> {
        let ((a, da), (b, db)) = (self.testable()?, o.testable()?);
        let v = a * a + b * b;
        Some(Est {
            value: self.value - o.value,
            se: Some(v.sqrt()),
            error_from: format!("{} - {}", self.error_from, o.error_from),
            dof: Some(v * v / (a.powi(4) / da + b.powi(4) / db)),
            block_se: None,
        })
    }

    /// (self - o) in combined standard errors, if both have one.
    pub fn z_diff(&self, o: &Est) -> Option<f64> {
        let (a, b) = (self.se?, o.se?);
        let s = (a * a + b * b).sqrt();
        (s > 0.0).then(|| (self.value - o.value) / s)
    }

    /// "v +- se" with 3 significant digits.
    pub fn show(&self) -> String {
        match self.se {
            Some(s) => format!("{} ± {}", sig3(self.value), sig2(s)),
            None => sig3(self.value),
        }
    }

    /// The ratio self / o with the propagated relative error.
    pub fn ratio(&self, o: &Est) -> Option<Est> {
        if o.value == 0.0 {
            return None;
        }
        let r = self.value / o.value;
        let se = match (self.se, o.se) {
            (Some(a), Some(b)) if self.value != 0.0 => {
                Some(r.abs() * ((a / self.value).powi(2) + (b / o.value).powi(2)).sqrt())
            }
            _ => None,
        };
        let dof = match (self.testable(), o.testable()) {
            (Some((a, da)), Some((b, db))) if self.value != 0.0 => {
                let (ca, cb) = ((a / self.value).powi(2), (b / o.value).powi(2));
                Some((ca + cb).powi(2) / (ca * ca / da + cb * cb / db))
            }
            _ => None,
        };
        Some(Est {
            value: r,
            se,
            error_from: format!("{} / {}", self.error_from, o.error_from),
            dof,
            block_se: None,
        })
    }
}

/// The Student t distribution's CDF at t with `dof` degrees of freedom.
pub fn t_cdf(t: f64, dof: f64) -> f64 {
    match StudentsT::new(0.0, 1.0, dof) {
        Ok(d) => d.cdf(t),
        Err(_) => f64::NAN,
    }
}

/// The Student t quantile: the t with `t_cdf(t, dof) = p`.
pub fn t_quantile(p: f64, dof: f64) -> f64 {
    match StudentsT::new(0.0, 1.0, dof) {
        Ok(d) => d.inverse_cdf(p),
        Err(_) => f64::NAN,
    }
}

/// Holm's step-down adjustment of a family of p-values (in their order):
/// the family-wise error stays at most ALPHA when each adjusted p is
/// compared with ALPHA, whatever the tests' dependence.
pub fn holm(ps: &[f64]) -> Vec<f64> {
    let m = ps.len();
    let mut idx: Vec<usize> = (0..m).collect();
    idx.sort_by(|&a, &b| ps[a].total_cmp(&ps[b]));
    let mut out = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in idx.iter().enumerate() {
        running = running.max(((m - rank) as f64 * ps[i]).min(1.0));
        out[i] = running;
    }
    out
}

/// A p-value as tables show it: 2 significant digits, "< 1e-6" below.
pub fn show_p(p: f64) -> String {
    if p < 1e-6 {
        "< 1e-6".into()
    } else {
        sig2(p)
    }
}

/// A value with 3 significant digits, as every table and figure shows it.
pub fn sig3(v: f64) -> String {
    crate::text::sig(v, 3)
}
fn sig2(v: f64) -> String {
    crate::text::sig(v, 2)
}

/// Combines per-seed values: the mean with the seeds' standard error if
/// there are two or more, else the one value with its own error.
pub fn combine(vals: &[(f64, Option<f64>)], single_kind: &str) -> Option<Est> {
    match vals.len() {
        0 => None,
        1 => Some(Est {
            value: vals[0].0,
            se: vals[0].1,
            error_from: if vals[0].1.is_some() {
                format!("{single_kind} (1 seed)")
            } else {
                "none (1 seed)".into()
            },
            dof: None,
            block_se: vals[0].1,
        }),
        n => {
            let m = vals.iter().map(|v| v.0).sum::<f64>() / n as f64;
            let var = vals.iter().map(|v| (v.0 - m).powi(2)).sum::<f64>() / (n as f64 - 1.0);
            let block_se = vals
                .iter()
                .map(|v| v.1.map(|b| b * b))
                .sum::<Option<f64>>()
                .map(|s| s.sqrt() / n as f64);
            Some(Est {
                value: m,
                se: Some((var / n as f64).sqrt()),
                error_from: format!("seeds ({n})"),
                dof: Some(n as f64 - 1.0),
                block_se,
            })
        }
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

/// The weighted least-squares slope of y against x through (x, y) with
/// y's errors: an estimate with its standard error and, where every point
/// has seed errors, the Welch-Satterthwaite degrees of freedom (the slope
/// is a linear combination sum c_i y_i of the means). Two or more points
/// with positive errors; `None` otherwise.
pub fn slope_of(pts: &[(f64, Est)]) -> Option<Est> {
    if pts.len() < 2
        || pts
            .iter()
            .any(|p| !p.1.se.is_some_and(|s| s > 0.0 && s.is_finite()))
    {
        return None;
    }
    let w: Vec<f64> = pts.iter().map(|p| 1.0 / p.1.se.unwrap().powi(2)).collect();
    let sw: f64 = w.iter().sum();
    let xm = pts.iter().zip(&w).map(|(p, w)| w * p.0).sum::<f64>() / sw;
    let sxx: f64 = pts
        .iter()
        .zip(&w)
        .map(|(p, w)| w * (p.0 - xm).powi(2))
        .sum();
    if sxx <= 0.0 {
        return None;
    }
    let c: Vec<f64> = pts
        .iter()
        .zip(&w)
        .map(|(p, w)| w * (p.0 - xm) / sxx)
        .collect();
    let value = pts.iter().zip(&c).map(|(p, c)| c * p.1.value).sum();
    let var = 1.0 / sxx;
    let dof = pts
        .iter()
        .zip(&c)
        .map(|(p, c)| {
            let (s, d) = p.1.testable()?;
            Some((c * c * s * s).powi(2) / d)
        })
        .sum::<Option<f64>>()
        .map(|den| var * var / den);
    Some(Est {
        value,
        se: Some(var.sqrt()),
        error_from: "weighted slope".into(),
        dof,
        block_se: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seeds(vals: &[f64]) -> Est {
        combine(
            &vals.iter().map(|&v| (v, None)).collect::<Vec<_>>(),
            "blocks",
        )
        .unwrap()
    }

    #[test]
    fn t_quantiles_and_p_values_follow_the_tables() {
        // t_{0.975} for 2 and 10 degrees of freedom (any table).
        assert!((t_quantile(0.975, 2.0) - 4.3027).abs() < 1e-3);
        assert!((t_quantile(0.975, 10.0) - 2.2281).abs() < 1e-3);
        // Three seeds 1, 2, 3: mean 2, se 1/sqrt(3), 2 dof.
        let e = seeds(&[1.0, 2.0, 3.0]);
        assert_eq!(e.dof, Some(2.0));
        assert!((e.se.unwrap() - 1.0 / 3f64.sqrt()).abs() < 1e-12);
        // t = (2 - 0) sqrt(3) = 3.46 at 2 dof: one-sided p = 0.037.
        let p = e.p_above(0.0).unwrap();
        assert!((p - 0.0370).abs() < 1e-3, "{p}");
        assert!((e.p_below(0.0).unwrap() - (1.0 - p)).abs() < 1e-12);
        // The interval uses the t quantile, not 2.
        let (lo, hi) = e.interval().unwrap();
        assert!((hi - lo - 2.0 * 4.3027 / 3f64.sqrt()).abs() < 1e-3);
    }

    #[test]
    fn one_seed_gives_no_test_and_keeps_its_block_error_as_a_diagnostic() {
        let e = combine(&[(5.0, Some(0.1))], "blocks").unwrap();
        assert_eq!(e.se, Some(0.1));
        assert_eq!(e.block_se, Some(0.1));
        assert_eq!(e.dof, None);
        assert!(e.p_above(0.0).is_none() && e.interval().is_none());
        // With seeds, the block error of the mean sits beside the seed error.
        let e = combine(&[(1.0, Some(0.3)), (3.0, Some(0.4))], "blocks").unwrap();
        assert!((e.block_se.unwrap() - 0.25).abs() < 1e-12);
        assert_eq!(e.se, Some(1.0));
    }

    #[test]
    fn equivalence_needs_the_interval_inside_the_margin() {
        // 100 +- 1 (10 dof): inside +-5 % shown; 100 +- 4 is not.
        let e = |v: f64, s: f64| Est {
            se: Some(s),
            dof: Some(10.0),
            ..Est::bare(v)
        };
        assert!(e(100.0, 1.0).p_inside(95.0, 105.0).unwrap() < ALPHA);
        assert!(e(100.0, 4.0).p_inside(95.0, 105.0).unwrap() > ALPHA);
        assert!(e(100.0, 4.0).p_outside(95.0, 105.0).unwrap() > ALPHA);
        // 120 +- 2 is shown outside.
        assert!(e(120.0, 2.0).p_outside(95.0, 105.0).unwrap() < ALPHA);
        assert!(e(120.0, 2.0).p_inside(95.0, 105.0).unwrap() > 0.5);
    }

    #[test]
    fn holm_adjusts_step_down_and_keeps_the_order() {
        let adj = holm(&[0.01, 0.04, 0.03]);
        // Sorted 0.01, 0.03, 0.04: 3 x 0.01, max(0.03, 2 x 0.03), max(0.06, 0.04).
        for (a, b) in adj.iter().zip([0.03, 0.06, 0.06]) {
            assert!((a - b).abs() < 1e-15, "{adj:?}");
        }
        assert!(holm(&[]).is_empty());
    }

    #[test]
    fn the_weighted_slope_has_welch_degrees_of_freedom() {
        // y = 2 x exactly at x = 0, 1, 2, each a mean of 3 seeds with se 1/sqrt(3).
        let pts: Vec<(f64, Est)> = (0..3)
            .map(|k| {
                let y = 2.0 * k as f64;
                (k as f64, seeds(&[y - 1.0, y, y + 1.0]))
            })
            .collect();
        let b = slope_of(&pts).unwrap();
        assert!((b.value - 2.0).abs() < 1e-12);
        // Equal errors: var = s^2 / sum (x - 1)^2 = (1/3) / 2.
        assert!((b.se.unwrap() - (1.0f64 / 6.0).sqrt()).abs() < 1e-12);
        // Two of the three points carry the slope (c = -1/2, 0, +1/2): 4 dof.
        assert!((b.dof.unwrap() - 4.0).abs() < 1e-9, "{:?}", b.dof);
        // The difference of two seed means: Welch dof.
        let d = seeds(&[1.0, 2.0, 3.0])
            .minus(&seeds(&[0.0, 1.0, 2.0, 3.0, 4.0]))
            .unwrap();
        assert!(d.dof.unwrap() > 2.0 && d.dof.unwrap() < 6.0);
    }
}
