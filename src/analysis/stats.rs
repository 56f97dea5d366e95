//! Small statistics: the inverse error function and least-squares lines
//! (with and without intercept). Undefined results are `None`, never NaN.

use serde::{Deserialize, Serialize};

/// The inverse error function on (-1, 1): Giles' single-precision
/// approximation ("Approximating the erfinv function", 2010) refined by
/// Newton steps on ln `libm::erfc`, which bring it to double precision.
/// Returns +-infinity at +-1 and `None` outside [-1, 1] or for NaN.
pub fn erfinv(y: f64) -> Option<f64> {
    if y.is_nan() || !(-1.0..=1.0).contains(&y) {
        return None;
    }
    if y == 1.0 {
        return Some(f64::INFINITY);
    }
    if y == -1.0 {
        return Some(f64::NEG_INFINITY);
    }
    if y < 0.0 {
        return erfinv(-y).map(|x| -x);
    }
    // Giles' approximation.
    let mut w = -libm::log((1.0 - y) * (1.0 + y));
    let mut x = if w < 5.0 {
        w -= 2.5;
        let mut p = 2.810_226_36e-08;
        p = 3.432_739_39e-07 + p * w;
        p = -3.523_387_7e-06 + p * w;
        p = -4.391_506_54e-06 + p * w;
        p = 0.000_218_580_87 + p * w;
        p = -0.001_253_725_03 + p * w;
        p = -0.004_177_681_64 + p * w;
        p = 0.246_640_727 + p * w;
        p = 1.501_409_41 + p * w;
        p * y
    } else {
        w = libm::sqrt(w) - 3.0;
        let mut p = -0.000_200_214_257;
        p = 0.000_100_950_558 + p * w;
        p = 0.001_349_343_22 + p * w;
        p = -0.003_673_428_44 + p * w;
        p = 0.005_739_507_73 + p * w;
        p = -0.007_622_461_3 + p * w;
        p = 0.009_438_870_47 + p * w;
        p = 1.001_674_06 + p * w;
        p = 2.832_976_82 + p * w;
        p * y
    };
    // Newton on ln erfc(x) = ln(1 - y): accurate near y = 1, where erf
    // loses digits, and fast in the tail, where ln erfc is nearly -x^2.
    let two_over_sqrt_pi = 2.0 / libm::sqrt(std::f64::consts::PI);
    if y < 0.5 {
        // Near 0, Newton on erf itself keeps the relative precision of small y.
        for _ in 0..3 {
            let d = two_over_sqrt_pi * libm::exp(-x * x);
            x -= (libm::erf(x) - y) / d;
        }
        return Some(x);
    }
    let ln_target = libm::log(1.0 - y);
    for _ in 0..12 {
        let c = libm::erfc(x);
        let d = two_over_sqrt_pi * libm::exp(-x * x);
        if c.is_nan() || c <= 0.0 || d.is_nan() || d <= 0.0 {
            break;
        }
        let step = (libm::log(c) - ln_target) * c / d;
        x += step;
        if step.abs() <= 1e-16 * x.abs().max(1e-300) {
            break;
        }
    }
    Some(x)
}

/// A least-squares line y = intercept + slope x.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct LineFit {
    /// Slope.
    pub slope: f64,
    /// Standard error of the slope (needs at least 3 points).
    pub slope_se: Option<f64>,
    /// Intercept.
    pub intercept: f64,
    /// Standard error of the intercept (needs at least 3 points).
    pub intercept_se: Option<f64>,
    /// Coefficient of determination (undefined when every y is equal).
    pub r2: Option<f64>,
    /// Points used.
    pub n: usize,
}

/// Fits y = a + b x by ordinary least squares. `None` with fewer than two
/// points or when every x is equal.
pub fn fit_line(x: &[f64], y: &[f64]) -> Option<LineFit> {
    let n = x.len().min(y.len());
    if n < 2 {
        return None;
    }
    let nf = n as f64;
    let mx = x[..n].iter().sum::<f64>() / nf;
    let my = y[..n].iter().sum::<f64>() / nf;
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for i in 0..n {
        let (dx, dy) = (x[i] - mx, y[i] - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    if sxx.is_nan() || sxx <= 0.0 || !sxx.is_finite() || !sxy.is_finite() {
        return None;
    }
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let ssr: f64 = (0..n)
        .map(|i| {
            let r = y[i] - intercept - slope * x[i];
            r * r
        })
        .sum();
    let (slope_se, intercept_se) = if n > 2 {
        let s2 = ssr / (nf - 2.0);
        let sxx_raw: f64 = x[..n].iter().map(|v| v * v).sum();
        (
            Some(libm::sqrt(s2 / sxx)),
            Some(libm::sqrt(s2 * sxx_raw / (nf * sxx))),
        )
    } else {
        (None, None)
    };
    let r2 = if syy > 0.0 {
        Some((1.0 - ssr / syy).clamp(0.0, 1.0))
    } else {
        None
    };
    Some(LineFit {
        slope,
        slope_se,
        intercept,
        intercept_se,
        r2,
        n,
    })
}

/// A least-squares line through the origin, y = slope x.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct OriginFit {
    /// Slope.
    pub slope: f64,
    /// Standard error of the slope (needs at least 2 points).
    pub slope_se: Option<f64>,
    /// Points used.
    pub n: usize,
}

/// Fits y = b x by least squares. `None` without points or when every x is 0.
pub fn fit_origin(x: &[f64], y: &[f64]) -> Option<OriginFit> {
    let n = x.len().min(y.len());
    if n == 0 {
        return None;
    }
    let sxx: f64 = x[..n].iter().map(|v| v * v).sum();
    let sxy: f64 = (0..n).map(|i| x[i] * y[i]).sum();
    if sxx.is_nan() || sxx <= 0.0 || !sxx.is_finite() || !sxy.is_finite() {
        return None;
    }
    let slope = sxy / sxx;
    let slope_se = if n > 1 {
        let ssr: f64 = (0..n)
            .map(|i| {
                let r = y[i] - slope * x[i];
                r * r
            })
            .sum();
        Some(libm::sqrt(ssr / (n as f64 - 1.0) / sxx))
    } else {
        None
    };
    Some(OriginFit { slope, slope_se, n })
}

/// `Some(v)` if `v` is finite, else `None` (keeps NaN out of every output).
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}
