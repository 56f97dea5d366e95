//! The paper's measures from time-summed counts: relative densities
//! rho_{i,k}, mu_i = 1 - |rho_{i,1} - rho_{i,2}|, Lambda = sum_i mu_i, the
//! erfinv dispersion fit, and the clustering measure.
//!
//! Empty boxes: an interval in which no particle was ever counted has no
//! relative density, so rho and mu are undefined there. Such an interval is
//! skipped (it adds nothing to Lambda) and counted in `empty`; a slice with
//! an empty interval is left out of the Lambda(x) fit. Undefined values
//! are `None` (empty in CSV, null in JSON), never NaN.

use super::geometry::Geometry;
use super::source::Counts;
use super::stats::{erfinv, finite, fit_line, fit_origin, LineFit};
use serde::{Deserialize, Serialize};

/// One lateral interval of one slice.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct IntervalRow {
    /// Slice index.
    pub slice: usize,
    /// Slice centre x_s [m].
    pub x: f64,
    /// Interval index i (0 at y = 0).
    pub interval: usize,
    /// Interval centre from the channel centre, y - L_y/2 [m].
    pub y: f64,
    /// Time-averaged count of species 1 (averaged over z in 3D).
    pub n1: f64,
    /// Time-averaged count of species 2.
    pub n2: f64,
    /// rho_{i,1}.
    pub rho1: Option<f64>,
    /// rho_{i,2}.
    pub rho2: Option<f64>,
    /// mu_i.
    pub mu: Option<f64>,
    /// erfinv(1 - 2 rho_{i,1}) (undefined where rho is 0 or 1).
    pub erfinv: Option<f64>,
    /// Variance over mean of the box count (Poisson: 1), pooled over z.
    pub dispersion_index: Option<f64>,
}

/// The largest Lambda / n_s of a slice in the Lambda(x) fit. Lambda is
/// bounded by n_s (every interval fully mixed), so its growth along x
/// slows before it gets there: for a mixing zone of erf profile with width
/// sigma between reflecting walls L_y apart, Lambda / n_s is about
/// 1.6 sigma / L_y while the profile's tails are clear of the walls, and
/// 0.5 means sigma about L_y / 3, where they reach them (1.5 sigma from the
/// centre). Beyond it a straight line through Lambda(x) measures the walls
/// as much as the mixing (with contacts off in the paper's box Lambda
/// reaches 37 of 40).
pub const LAMBDA_SATURATION: f64 = 0.5;

/// One slice: Lambda.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct LambdaRow {
    /// Slice index.
    pub slice: usize,
    /// Centre x_s [m].
    pub x: f64,
    /// Lower edge [m].
    pub x_lo: f64,
    /// Upper edge [m].
    pub x_hi: f64,
    /// Lambda = sum of mu_i over the non-empty intervals.
    pub lambda: f64,
    /// Lambda / n_s.
    pub lambda_per_ns: f64,
    /// Empty intervals (mu undefined, skipped).
    pub empty: usize,
    /// Time-averaged particles in the slice.
    pub particles: f64,
    /// Whether the slice enters the Lambda(x) fit: no empty interval, and
    /// not saturated (Lambda/n_s at most [`LAMBDA_SATURATION`]).
    pub in_fit: bool,
    /// Variance over mean of the box counts, pooled over the slice's boxes.
    pub dispersion_index: Option<f64>,
}

/// One slice: the lateral dispersion coefficient.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DispersionRow {
    /// Slice index.
    pub slice: usize,
    /// Centre x_s [m].
    pub x: f64,
    /// Fitted slope of erfinv(1 - 2 rho_1) against y [1/m].
    pub slope: Option<f64>,
    /// D = <u_s> / (4 x slope^2) [m^2/s].
    pub d: Option<f64>,
    /// Standard error of D [m^2/s].
    pub d_se: Option<f64>,
    /// Intervals used (0 < rho < 1).
    pub points: usize,
    /// Non-empty intervals left out because rho is 0 or 1.
    pub saturated: usize,
    /// D / D(x_ref).
    pub d_over_ref: Option<f64>,
    /// Its standard error (errors of D and D_ref added in quadrature).
    pub d_over_ref_se: Option<f64>,
}

/// The clustering measure: variance of box counts against Poisson's.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Clustering {
    /// Where the per-sample counts come from.
    pub source: String,
    /// Samples.
    pub samples: u64,
    /// Sum of variances over sum of means over all boxes (Poisson: 1;
    /// below 1: more regular than random, above: clustered).
    pub index: Option<f64>,
    /// Boxes with a non-zero mean.
    pub boxes: usize,
}

/// All tables of one geometry.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Measures {
    /// Per slice and interval.
    pub intervals: Vec<IntervalRow>,
    /// Per slice.
    pub lambda: Vec<LambdaRow>,
    /// Least-squares line Lambda(x) over the slices in the fit (no empty
    /// interval, not saturated: [`LambdaRow::in_fit`]).
    pub lambda_fit: Option<LineFit>,
    /// Per slice.
    pub dispersion: Vec<DispersionRow>,
    /// The reference slice position [m].
    pub x_ref: Option<f64>,
    /// D(x_ref) [m^2/s].
    pub d_ref: Option<f64>,
}

impl Measures {
    /// The Lambda(x) fit's rule, in one place: a slice is in the fit when
    /// it has no empty interval and is not saturated (Lambda/n_s at most
    /// [`LAMBDA_SATURATION`]), and the line is the least-squares fit over
    /// those. [`measure`] applies it; the report applies it again to an
    /// analysis written before the saturation rule, so that old and new
    /// analyses are judged by the same line (idempotent: a second pass
    /// changes nothing).
    pub fn apply_fit_rule(&mut self) {
        for l in &mut self.lambda {
            l.in_fit = l.in_fit && l.empty == 0 && l.lambda_per_ns <= LAMBDA_SATURATION;
        }
        let (fx, fy): (Vec<f64>, Vec<f64>) = self
            .lambda
            .iter()
            .filter(|r| r.in_fit)
            .map(|r| (r.x, r.lambda))
            .unzip();
        self.lambda_fit = fit_line(&fx, &fy);
    }

    /// The x range of the slices in the fit [m]: first and last.
    pub fn fit_range(&self) -> Option<(f64, f64)> {
        let mut xs = self.lambda.iter().filter(|l| l.in_fit).map(|l| l.x);
        let a = xs.next()?;
        Some((a, xs.next_back().unwrap_or(a)))
    }

    /// The fitted line Lambda(x) as drawn: its two ends at the first and the
    /// last slice *in the fit*, (x [m], Lambda). The one rule of every
    /// figure that shows the fit (a single run's plot and the report's),
    /// so that none extrapolates it over slices it was not fitted to.
    pub fn lambda_fit_line(&self) -> Option<[(f64, f64); 2]> {
        let f = self.lambda_fit.as_ref()?;
        let xs = self.lambda.iter().filter(|l| l.in_fit).map(|l| l.x);
        let x0 = xs.clone().fold(f64::INFINITY, f64::min);
        let x1 = xs.fold(f64::NEG_INFINITY, f64::max);
        (x0 <= x1).then_some([
            (x0, f.intercept + f.slope * x0),
            (x1, f.intercept + f.slope * x1),
        ])
    }
}

fn box_var(sum: u64, sumsq: u64, n: u64) -> Option<(f64, f64)> {
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let mean = sum as f64 / nf;
    let var = ((sumsq as f64 - (sum as f64) * (sum as f64) / nf) / (nf - 1.0)).max(0.0);
    Some((mean, var))
}

/// Pooled variance-over-mean of the boxes `ks` of `c` (needs squares).
pub fn pooled_index(c: &Counts, ks: impl Iterator<Item = usize>) -> (Option<f64>, usize) {
    let Some(sq) = &c.sumsq else {
        return (None, 0);
    };
    let (mut vs, mut ms, mut nb) = (0.0, 0.0, 0usize);
    for k in ks {
        if let Some((m, v)) = box_var(c.n1[k] + c.n2[k], sq[k], c.samples) {
            if m > 0.0 {
                vs += v;
                ms += m;
                nb += 1;
            }
        }
    }
    (if ms > 0.0 { finite(vs / ms) } else { None }, nb)
}

/// The erfinv profile of one slice: points (y, erfinv(1 - 2 rho_1)) and the
/// intervals where one species is absent (no point).
#[derive(Default)]
struct Profile {
    ys: Vec<f64>,
    zs: Vec<f64>,
    saturated: usize,
}

/// The intervals of slice `s` and its Lambda row; its erfinv profile.
fn slice_rows(
    g: &Geometry,
    c: &Counts,
    clust: Option<&Counts>,
    s: usize,
    intervals: &mut Vec<IntervalRow>,
) -> (LambdaRow, Profile) {
    let (ny, nz) = (g.ny, g.nz);
    let norm = (c.samples.max(1) * nz as u64) as f64;
    let sl = &g.slices[s];
    let x = sl.center();
    let (mut lam, mut empty, mut particles) = (0.0, 0usize, 0.0);
    let mut prof = Profile::default();
    for iy in 0..ny {
        let (mut a, mut b) = (0u64, 0u64);
        for iz in 0..nz {
            let k = g.index(s, iy, iz);
            a += c.n1[k];
            b += c.n2[k];
        }
        let y = g.y_from_center(iy);
        let (n1, n2) = (a as f64 / norm, b as f64 / norm);
        particles += (n1 + n2) * nz as f64;
        let (rho1, rho2, mu, ei) = if a + b == 0 {
            empty += 1;
            (None, None, None, None)
        } else {
            let r1 = a as f64 / (a + b) as f64;
            let r2 = b as f64 / (a + b) as f64;
            let mu = 1.0 - (r1 - r2).abs();
            lam += mu;
            let ei = if a == 0 || b == 0 {
                prof.saturated += 1;
                None
            } else {
                erfinv(1.0 - 2.0 * r1).and_then(finite)
            };
            if let Some(e) = ei {
                prof.ys.push(y);
                prof.zs.push(e);
            }
            (Some(r1), Some(r2), Some(mu), ei)
        };
        let di = clust.and_then(|cc| pooled_index(cc, (0..nz).map(|iz| g.index(s, iy, iz))).0);
        intervals.push(IntervalRow {
            slice: s,
            x,
            interval: iy,
            y,
            n1,
            n2,
            rho1,
            rho2,
            mu,
            erfinv: ei,
            dispersion_index: di,
        });
    }
    let di = clust.and_then(|cc| pooled_index(cc, (0..ny * nz).map(|l| s * ny * nz + l)).0);
    let row = LambdaRow {
        slice: s,
        x,
        x_lo: sl.x_lo,
        x_hi: sl.x_hi,
        lambda: lam,
        lambda_per_ns: lam / ny as f64,
        empty,
        particles,
        // Saturation is added by `Measures::apply_fit_rule`.
        in_fit: empty == 0 && c.samples > 0,
        dispersion_index: di,
    };
    (row, prof)
}

/// D at slice `s` (centre `x`) from its erfinv profile:
/// erfinv(1 - 2 rho_1) = y / (2 sqrt(D x / <u_s>)), so the slope through the
/// origin is b = 1/(2 sqrt(D x/u)), D = u / (4 x b^2), se(D) = 2 D se(b) / b.
fn dispersion_row(s: usize, x: f64, prof: &Profile, mean_velocity: f64) -> DispersionRow {
    let fit = fit_origin(&prof.ys, &prof.zs);
    let (slope, d, d_se) = match &fit {
        Some(f) if f.slope > 0.0 && x > 0.0 => {
            let d = mean_velocity / (4.0 * x * f.slope * f.slope);
            let se = f.slope_se.map(|e| 2.0 * d * e / f.slope);
            (finite(f.slope), finite(d), se.and_then(finite))
        }
        Some(f) => (finite(f.slope), None, None),
        None => (None, None, None),
    };
    DispersionRow {
        slice: s,
        x,
        slope,
        d,
        d_se,
        points: prof.ys.len(),
        saturated: prof.saturated,
        d_over_ref: None,
        d_over_ref_se: None,
    }
}

/// Divides D(x) by D at the slice with a D nearest `x_ref` (errors combined
/// in quadrature; zero at the reference itself). Returns (x_ref, D(x_ref)).
fn normalise_to_reference(dispersion: &mut [DispersionRow], x_ref: f64) -> Option<(f64, f64)> {
    let (rs, rx, dref, dref_se) = dispersion
        .iter()
        .filter(|r| r.d.is_some())
        .min_by(|a, b| (a.x - x_ref).abs().total_cmp(&(b.x - x_ref).abs()))
        .map(|r| (r.slice, r.x, r.d.unwrap_or(0.0), r.d_se))?;
    for r in dispersion.iter_mut() {
        if let Some(d) = r.d {
            let ratio = d / dref;
            r.d_over_ref = finite(ratio);
            r.d_over_ref_se = if r.slice == rs {
                Some(0.0)
            } else {
                match (r.d_se, dref_se) {
                    (Some(e), Some(er)) => {
                        finite(ratio * libm::sqrt((e / d).powi(2) + (er / dref).powi(2)))
                    }
                    _ => None,
                }
            };
        }
    }
    Some((rx, dref))
}

/// Computes every table. `clust` holds per-sample squares (may be the
/// same counts); `x_ref` picks the reference slice (nearest with a D).
pub fn measure(
    g: &Geometry,
    c: &Counts,
    clust: Option<&Counts>,
    mean_velocity: f64,
    x_ref: f64,
) -> Measures {
    let mut intervals = Vec::new();
    let mut lambda = Vec::new();
    let mut dispersion = Vec::new();
    for s in 0..g.slices.len() {
        let (row, prof) = slice_rows(g, c, clust, s, &mut intervals);
        dispersion.push(dispersion_row(s, row.x, &prof, mean_velocity));
        lambda.push(row);
    }
    let reference = normalise_to_reference(&mut dispersion, x_ref);
    let mut m = Measures {
        intervals,
        lambda,
        lambda_fit: None,
        dispersion,
        x_ref: reference.map(|r| r.0),
        d_ref: reference.and_then(|r| finite(r.1)),
    };
    m.apply_fit_rule();
    m
}

/// The clustering measure over all boxes of a geometry.
pub fn clustering(c: &Counts, source: &str) -> Clustering {
    let (index, boxes) = pooled_index(c, 0..c.n1.len());
    Clustering {
        source: source.to_string(),
        samples: c.samples,
        index,
        boxes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::stats::LineFit;

    fn row(slice: usize, x: f64, in_fit: bool) -> LambdaRow {
        LambdaRow {
            slice,
            x,
            x_lo: x - 1e-4,
            x_hi: x + 1e-4,
            lambda: 1.0,
            lambda_per_ns: 0.1,
            empty: usize::from(!in_fit),
            particles: 10.0,
            in_fit,
            dispersion_index: None,
        }
    }

    #[test]
    fn the_fit_line_spans_only_the_slices_in_the_fit() {
        let m = Measures {
            intervals: Vec::new(),
            lambda: vec![
                row(0, 1e-3, false),
                row(1, 2e-3, true),
                row(2, 3e-3, true),
                row(3, 4e-3, false),
            ],
            lambda_fit: Some(LineFit {
                slope: 100.0,
                slope_se: None,
                intercept: 0.5,
                intercept_se: None,
                r2: None,
                n: 2,
            }),
            dispersion: Vec::new(),
            x_ref: None,
            d_ref: None,
        };
        let [a, b] = m.lambda_fit_line().unwrap();
        assert_eq!((a.0, b.0), (2e-3, 3e-3));
        assert_eq!((a.1, b.1), (0.5 + 100.0 * 2e-3, 0.5 + 100.0 * 3e-3));
        let none = Measures {
            lambda_fit: None,
            ..m
        };
        assert!(none.lambda_fit_line().is_none());
    }
}
