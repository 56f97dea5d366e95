//! The report's statistics: a number with its error bar ([`Est`]), the
//! combination of seeds into one estimate, and the weighted fits the
//! claims test (a trend, the two-regime hinge). They know nothing of
//! points or claims, so that every claim and figure computes an error bar
//! and a fit the same way.

use serde::Serialize;

/// "Differs": by more than this many combined standard errors.
pub const Z: f64 = 2.0;

/// A number with its standard error and where the error comes from.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Est {
    /// The value.
    pub value: f64,
    /// Its standard error, if known.
    pub se: Option<f64>,
    /// "seeds (n)", "blocks (1 seed)", "fit (1 seed)" or "none".
    pub error_from: String,
}

impl Est {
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
        Some(Est {
            value: r,
            se,
            error_from: format!("{} / {}", self.error_from, o.error_from),
        })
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
        }),
        n => {
            let m = vals.iter().map(|v| v.0).sum::<f64>() / n as f64;
            let var = vals.iter().map(|v| (v.0 - m).powi(2)).sum::<f64>() / (n as f64 - 1.0);
            Some(Est {
                value: m,
                se: Some((var / n as f64).sqrt()),
                error_from: format!("seeds ({n})"),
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

/// Whether the values rise with R (weighted slope > Z se; for two points
/// their difference), or `None` without the points or errors.
pub fn trend(pts: &[(f64, f64, f64)]) -> Option<(f64, f64)> {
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
