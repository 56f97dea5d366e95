//! The tracer model against the analytic results of physics-notes §3.
//!
//! Statistical tolerances: every estimate is compared with its exact
//! expectation within `Z` standard errors, the standard error being derived
//! from the number of independent tracers (tracers draw from independent
//! streams and start from the exact stationary law, so different tracers are
//! independent) and, where one tracer contributes several correlated values
//! (snapshots at several times, components sharing chi), from the exact
//! covariance of those values. Deterministic checks use error bounds derived
//! from Taylor remainders or quadrature rules. Nothing is widened to pass.

use chanmix::params::*;
use chanmix::sim::turbulence::*;

/// Tolerance in standard errors. With some hundreds of (mostly strongly
/// correlated) comparisons a correct model fails one with probability
/// < 1e-3 (two-sided 5 sigma is 5.7e-7 each).
const Z: f64 = 5.0;
const SEED: u64 = 0x5eed_2011_6585;

// ---------------------------------------------------------------- formulas

/// rho_u(s) of Sawford's model (physics-notes §3).
fn rho_u(s: f64, tl: f64, te: f64) -> f64 {
    (tl * (-s / tl).exp() - te * (-s / te).exp()) / (tl - te)
}

/// rho_a(s) of Sawford's model.
fn rho_a(s: f64, tl: f64, te: f64) -> f64 {
    (tl * (-s / te).exp() - te * (-s / tl).exp()) / (tl - te)
}

/// d rho_a / ds.
fn rho_a_prime(s: f64, tl: f64, te: f64) -> f64 {
    (-(tl / te) * (-s / te).exp() + (te / tl) * (-s / tl).exp()) / (tl - te)
}

/// First zero of rho_a: s0 = T_L t_eta ln(T_L/t_eta)/(T_L - t_eta).
fn rho_a_zero(tl: f64, te: f64) -> f64 {
    tl * te * (tl / te).ln() / (tl - te)
}

/// Single-tracer dispersion <y^2>(t) of one component.
fn dispersion(t: f64, su2: f64, tl: f64, te: f64) -> f64 {
    2.0 * su2
        * ((tl + te) * t
            - (tl.powi(3) * -(-t / tl).exp_m1() - te.powi(3) * -(-t / te).exp_m1()) / (tl - te))
}

/// Variance of the mean over `n` independent series of values taken at the
/// given times, each series contributing one value per time, when the
/// covariance of two values of one series `dt` apart is `g(dt)`.
fn snapshot_mean_var(times: &[f64], n: f64, g: impl Fn(f64) -> f64) -> f64 {
    let m = times.len() as f64;
    let mut s = 0.0;
    for &ti in times {
        for &tj in times {
            s += g((ti - tj).abs());
        }
    }
    s / (n * m * m)
}

/// Asserts |measured - expected| <= Z se and prints the comparison.
fn check(name: &str, measured: f64, expected: f64, se: f64) -> f64 {
    let z = (measured - expected) / se;
    println!("{name}: measured {measured:.6} expected {expected:.6} se {se:.2e} z {z:+.2}");
    assert!(
        z.abs() <= Z,
        "{name}: measured {measured} vs expected {expected}: {z:.2} standard errors (se {se:.3e})"
    );
    z
}

fn setup(reynolds: f64, chi_off: bool) -> (Derived, TurbulenceParams) {
    let m = Material::default();
    let d = Derived::new(reynolds, &m);
    let p = TurbulenceParams::new(&d, &m, chi_off);
    (d, p)
}

// ------------------------------------------------ fixed eps: Sawford model

#[test]
fn fixed_eps_moments_correlations_and_dispersion() {
    // R = 100: T_L/t_eta = 6.96, so rho_u, rho_a differ clearly from exponentials.
    let (d, p) = setup(100.0, true);
    assert_eq!(p.sigma_chi2, 0.0);
    let eps = p.mean_eps;
    let (tl, te, su2) = (p.t_lagrangian(eps), p.t_eta(eps), p.sigma_u2);
    assert!((tl / d.t_lagrangian - 1.0).abs() < 1e-12 && (te / d.t_eta - 1.0).abs() < 1e-12);
    let sa2 = su2 / (tl * te);
    assert!(
        (p.accel_variance(eps) / sa2 - 1.0).abs() < 1e-12,
        "identity of §2"
    );

    const N: usize = 100_000;
    const D: usize = 3;
    let n = (N * D) as f64; // independent series (fixed eps: components are independent)
    let h = 0.1 * te;
    let per_tl = (tl / h).round() as usize;
    let steps = 5 * per_tl;
    let mut pool = TracerPool::<D>::stationary(N, &p, SEED);
    let u0: Vec<_> = pool.vel.clone();
    let a0: Vec<_> = pool.acc.clone();
    let mut y = vec![[0.0f64; D]; N];
    let mut cu = vec![0.0; steps + 1];
    let mut ca = vec![0.0; steps + 1];
    let mut yy = vec![0.0; steps + 1];
    cu[0] = u0.iter().map(|u| u.dot(u)).sum::<f64>() / n;
    ca[0] = a0.iter().map(|a| a.dot(a)).sum::<f64>() / n;
    let (mut su, mut su4, mut sa, mut sa4) = (0.0, 0.0, 0.0, 0.0);
    let mut snap_times = Vec::new();
    for k in 1..=steps {
        // y = int u dt by the trapezoid rule: half of the old u now, half of the new after.
        for (yk, u) in y.iter_mut().zip(&pool.vel) {
            for c in 0..D {
                yk[c] += 0.5 * h * u[c];
            }
        }
        pool.step(&p, SEED, h);
        let (mut c_u, mut c_a, mut c_y) = (0.0, 0.0, 0.0);
        for i in 0..N {
            let (u, a) = (&pool.vel[i], &pool.acc[i]);
            for c in 0..D {
                y[i][c] += 0.5 * h * u[c];
                c_u += u0[i][c] * u[c];
                c_a += a0[i][c] * a[c];
                c_y += y[i][c] * y[i][c];
            }
        }
        cu[k] = c_u / n;
        ca[k] = c_a / n;
        yy[k] = c_y / n;
        if k % per_tl == 0 {
            snap_times.push(k as f64 * h);
            for i in 0..N {
                for c in 0..D {
                    let (u2, a2) = (pool.vel[i][c].powi(2), pool.acc[i][c].powi(2));
                    su += u2;
                    su4 += u2 * u2;
                    sa += a2;
                    sa4 += a2 * a2;
                }
            }
        }
    }
    let ns = n * snap_times.len() as f64;
    let (m2u, m4u, m2a, m4a) = (su / ns, su4 / ns, sa / ns, sa4 / ns);

    // Stationary moments pooled over the snapshots t = T_L .. 5 T_L. For a
    // Gaussian process the covariance of x^2/sigma^2 at lag s is 2 rho(s)^2, and
    // that of the flatness' influence function (the Hermite H4) is 24 rho(s)^4
    // (delta method), so the variances follow from the exact rho.
    let ru = |s: f64| rho_u(s, tl, te);
    let ra = |s: f64| rho_a(s, tl, te);
    let se = |g: &dyn Fn(f64) -> f64| snapshot_mean_var(&snap_times, n, g).sqrt();
    check(
        "fixed <u^2>/sigma_u^2",
        m2u / su2,
        1.0,
        se(&|s| 2.0 * ru(s).powi(2)),
    );
    check(
        "fixed <a^2>/(sigma_u^2/(T_L t_eta))",
        m2a / sa2,
        1.0,
        se(&|s| 2.0 * ra(s).powi(2)),
    );
    check(
        "fixed flatness u",
        m4u / (m2u * m2u),
        3.0,
        se(&|s| 24.0 * ru(s).powi(4)),
    );
    check(
        "fixed flatness a",
        m4a / (m2a * m2a),
        3.0,
        se(&|s| 24.0 * ra(s).powi(4)),
    );

    // Autocorrelations at every lag from the single time origin t = 0:
    // <x(0) x(s)>/sigma^2 averaged over n independent bivariate normal pairs has
    // variance (1 + rho^2)/n.
    let (mut zmax_u, mut zmax_a) = (0.0f64, 0.0f64);
    for k in 1..=steps {
        let s = k as f64 * h;
        let (r_u, r_a) = (ru(s), ra(s));
        let z_u = (cu[k] / su2 - r_u) / ((1.0 + r_u * r_u) / n).sqrt();
        let z_a = (ca[k] / sa2 - r_a) / ((1.0 + r_a * r_a) / n).sqrt();
        assert!(
            z_u.abs() <= Z,
            "rho_u({s}) = {} vs {r_u}: z = {z_u:.2}",
            cu[k] / su2
        );
        assert!(
            z_a.abs() <= Z,
            "rho_a({s}) = {} vs {r_a}: z = {z_a:.2}",
            ca[k] / sa2
        );
        zmax_u = zmax_u.max(z_u.abs());
        zmax_a = zmax_a.max(z_a.abs());
    }
    for f in [0.1, 0.5, 1.0, 2.0, 5.0] {
        let k = (f * tl / h).round() as usize;
        println!(
            "rho_u({f} T_L): {:.4} vs {:.4}",
            cu[k] / su2,
            ru(k as f64 * h)
        );
    }
    for f in [0.5, 1.0, 2.0, 4.0, 8.0] {
        let k = (f * te / h).round() as usize;
        println!(
            "rho_a({f} t_eta): {:.4} vs {:.4}",
            ca[k] / sa2,
            ra(k as f64 * h)
        );
    }
    println!("max |z| over {steps} lags: rho_u {zmax_u:.2}, rho_a {zmax_a:.2}");

    // First zero of rho_a, by linear interpolation of the first sign change.
    let s0 = rho_a_zero(tl, te);
    assert!(ra(s0).abs() < 1e-12, "s0 formula");
    let k = (1..=steps)
        .find(|&k| ca[k] <= 0.0)
        .expect("rho_a changes sign");
    let (r1, r2) = (ca[k - 1] / sa2, ca[k] / sa2);
    let s_meas = ((k - 1) as f64 + r1 / (r1 - r2)) * h;
    // Error: the estimate of rho near its zero has se 1/sqrt(n) (correlated
    // between neighbouring lags, so it shifts the crossing by se/|rho_a'(s0)|);
    // linear interpolation adds at most h^2 max|rho_a''|/(8 |rho_a'|), with
    // |rho_a''| <= |rho_a''(0)| = (T_L/t_eta^2 - t_eta/T_L^2)/(T_L - t_eta).
    let slope = rho_a_prime(s0, tl, te).abs();
    let curv = (tl / (te * te) - te / (tl * tl)) / (tl - te);
    let tol = Z * (1.0 / n).sqrt() / slope + h * h * curv / (8.0 * slope);
    println!("rho_a zero: measured {s_meas:.5} s, expected {s0:.5} s (tol {tol:.2e})");
    assert!(
        (s_meas - s0).abs() <= tol,
        "first zero of rho_a: {s_meas} vs {s0} (tol {tol})"
    );

    // Dispersion <y^2>(t). y ~ N(0, V), so the mean of y^2 over n independent
    // series has se V sqrt(2/n). The trapezoid rule on the exactly sampled u
    // makes E[y_h^2] the product-trapezoid sum of sigma_u^2 rho_u(|s - s'|) over
    // [0, t]^2, whose error is at most t^2 h^2 max|rho_u''| sigma_u^2 / 6 with
    // max|rho_u''| = |rho_u''(0)| = 1/(T_L t_eta) (rho_u is C^2 across s = 0).
    let mut zmax = 0.0f64;
    for (k, &yk) in yy.iter().enumerate().skip(1) {
        let t = k as f64 * h;
        let v = dispersion(t, su2, tl, te);
        let disc = su2 * t * t * h * h / (6.0 * tl * te);
        let dev = (yk - v).abs();
        let tol = Z * v * (2.0 / n).sqrt() + disc;
        assert!(dev <= tol, "<y^2>({t}) = {yk} vs {v} (tol {tol})");
        zmax = zmax.max((dev - disc).max(0.0) / (v * (2.0 / n).sqrt()));
    }
    for f in [0.1, 1.0, 3.0, 5.0] {
        let k = (f * tl / h).round() as usize;
        let v = dispersion(k as f64 * h, su2, tl, te);
        println!("<y^2>({f} T_L)/formula = {:.5}", yy[k] / v);
    }
    println!("dispersion: max |z| beyond the discretisation bound {zmax:.2}");
    // The formula's long-time slope is the diffusivity: d<y^2>/dt -> 2 sigma_u^2 (T_L + t_eta).
    let (t1, t2) = (200.0 * tl, 201.0 * tl);
    let slope = (dispersion(t2, su2, tl, te) - dispersion(t1, su2, tl, te)) / (t2 - t1);
    assert!((slope / (2.0 * su2 * (tl + te)) - 1.0).abs() < 1e-9);
}

// ------------------------------------------------------------- full model

/// Truncated moment int_{-b}^{b} z^n phi(z) dz of the standard normal (n even).
fn trunc_moment(n: u32, b: f64) -> f64 {
    let phi0 = 1.0 / (2.0 * std::f64::consts::PI).sqrt();
    if b < 0.5 {
        // Series 2 phi(0) sum_k (-1/2)^k b^(n+2k+1) / (k! (n+2k+1)); ratio <= b^2/2.
        let (mut s, mut c) = (0.0, 1.0);
        for k in 0..30 {
            s += c * b.powi((n + 2 * k + 1) as i32) / (n + 2 * k + 1) as f64;
            c *= -0.5 / (k + 1) as f64;
        }
        2.0 * phi0 * s
    } else if n == 0 {
        libm::erf(b / std::f64::consts::SQRT_2)
    } else {
        // Integration by parts: I_n = -2 b^(n-1) phi(b) + (n-1) I_(n-2).
        let phi = phi0 * (-0.5 * b * b).exp();
        -2.0 * b.powi(n as i32 - 1) * phi + (n - 1) as f64 * trunc_moment(n - 2, b)
    }
}

/// Exact stationary statistics of the per-tracer averages over D components
/// X_c = mean_d min(w_d^4, c) and X_2 = mean_d w_d^2, w = a / sqrt(<a^2>),
/// under the full model's law: chi ~ N(-s2/2, s2), w_d | chi = lam z_d with
/// lam = e^(3 chi/4 - 3 s2/16), z_d iid N(0,1). Returns
/// (E X_c, E X_c^2, E X_c X_2, E X_2^2).
fn capped_stats(s2: f64, c: f64, d: usize) -> (f64, f64, f64, f64) {
    let (sd, mu, dd) = (s2.sqrt(), -0.5 * s2, d as f64);
    let b4 = c.powf(0.25);
    let (mut e1, mut e11, mut e12, mut e22) = (0.0, 0.0, 0.0, 0.0);
    // Trapezoid over xi = (chi - mu)/sd on [-14, 14]: the integrands are smooth
    // and Gaussian-weighted, so the rule is spectrally accurate.
    let dx = 0.004;
    for i in -3500..=3500 {
        let xi = i as f64 * dx;
        let wgt = dx * (-0.5 * xi * xi).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let lam = (0.75 * (mu + sd * xi) - 3.0 * s2 / 16.0).exp();
        let b = b4 / lam;
        let (i0, i2) = (trunc_moment(0, b), trunc_moment(2, b));
        let (i4, i6, i8) = (trunc_moment(4, b), trunc_moment(6, b), trunc_moment(8, b));
        let l2 = lam * lam;
        let l4 = l2 * l2;
        // E_z[min(lam^4 z^4, c)], E_z[min(..)^2], E_z[min(..) lam^2 z^2]
        let g1 = l4 * i4 + c * (1.0 - i0);
        let g2 = l4 * l4 * i8 + c * c * (1.0 - i0);
        let g12 = l4 * l2 * i6 + c * l2 * (1.0 - i2);
        e1 += wgt * g1;
        e11 += wgt * (g2 / dd + (1.0 - 1.0 / dd) * g1 * g1);
        e12 += wgt * (g12 / dd + (1.0 - 1.0 / dd) * g1 * l2);
        e22 += wgt * l4 * (1.0 + 2.0 / dd);
    }
    (e1, e11, e12, e22)
}

/// Cap of the trimmed fourth moment, in units of <a^2>^2 (|a| <= 10 rms).
const CAP: f64 = 1e4;

struct FullRun {
    /// Capped flatness K_c = <min(w^4, CAP)>/<w^2>^2 and its standard error.
    k_cap: f64,
    k_cap_se: f64,
    k_cap_exact: f64,
}

/// Checks the full model's u^2 and acceleration statistics of a pool (at the
/// end of a run from the stationary law).
fn full_model_end_checks<const D: usize>(
    r: f64,
    pool: &TracerPool<D>,
    p: &TurbulenceParams,
) -> FullRun {
    let nt = pool.len() as f64;
    let dd = D as f64;
    // <u^2>: per-tracer averages over the D components are iid; se from their
    // sample variance (u is Gaussian, so that estimate is reliable).
    let xu: Vec<f64> = pool
        .vel
        .iter()
        .map(|u| u.iter().map(|c| c * c).sum::<f64>() / (dd * p.sigma_u2))
        .collect();
    let mean_u = xu.iter().sum::<f64>() / nt;
    let var_u = xu.iter().map(|x| (x - mean_u).powi(2)).sum::<f64>() / (nt - 1.0);
    let se_u = (var_u / nt).sqrt();
    check(&format!("R={r} full <u^2>/sigma_u^2"), mean_u, 1.0, se_u);
    // The test must be able to see the 2-6 % bias of a naive Ito rescale.
    assert!(
        Z * se_u <= 0.02,
        "too few tracers to resolve 2 %: 5 se = {}",
        Z * se_u
    );

    // Acceleration: w = a/sqrt(<a^2>), <a^2> = a0 <eps>^(3/2) nu^(-1/2) e^(3 s2/8).
    let s2 = p.sigma_chi2;
    let sa2 = p.accel_variance(p.mean_eps) * (3.0 * s2 / 8.0).exp();
    let (mut sx2, mut sxc, mut s4) = (0.0, 0.0, 0.0);
    for a in &pool.acc {
        for c in 0..D {
            let w2 = a[c] * a[c] / sa2;
            sx2 += w2;
            sxc += (w2 * w2).min(CAP);
            s4 += w2 * w2;
        }
    }
    let (m2, mc, m4) = (sx2 / (nt * dd), sxc / (nt * dd), s4 / (nt * dd));
    let (e1, e11, e12, e22) = capped_stats(s2, CAP, D);
    // The heavy tails make sample variances unreliable, so the errors come
    // from the exact law: Var X_2 = E[lam^4](1 + 2/D) - 1, and the capped
    // flatness K = X_c / X_2^2 has (delta method) the influence X_c - 2 E_c X_2.
    assert!((e22 / ((9.0 * s2 / 4.0).exp() * (1.0 + 2.0 / dd)) - 1.0).abs() < 1e-9);
    let var_x2 = e22 - 1.0;
    check(
        &format!("R={r} full <a^2>/((sigma_u^2/(T_L t_eta)) e^(3 s2/8))"),
        m2,
        1.0,
        (var_x2 / nt).sqrt(),
    );
    let var_k = e11 - 4.0 * e1 * e12 + 4.0 * e1 * e1 * e22 - e1 * e1;
    let k_cap = mc / (m2 * m2);
    let k_cap_se = (var_k / nt).sqrt();
    check(
        &format!("R={r} capped flatness <min(w^4,{CAP})>/<w^2>^2"),
        k_cap,
        e1,
        k_cap_se,
    );
    println!(
        "R={r}: sample flatness {:.2} (exact law 3 e^(9 s2/4) = {:.2}; the sample value of so heavy a tail is only indicative)",
        m4 / (m2 * m2),
        3.0 * (9.0 * s2 / 4.0).exp()
    );
    FullRun {
        k_cap,
        k_cap_se,
        k_cap_exact: e1,
    }
}

#[test]
fn full_model_chi_statistics_velocity_and_flatness_at_r300() {
    let (_d, p) = setup(300.0, false);
    assert!(p.sigma_chi2 > 1.0);
    const N: usize = 60_000;
    const D: usize = 3;
    let nt = N as f64;
    let (s2, mu, tc) = (p.sigma_chi2, p.mean_chi(), p.t_chi);
    assert!((mu + 0.5 * s2).abs() < 1e-15);
    let h = 0.1 * p.t_eta(p.mean_eps);
    let steps = (3.0 * tc / h).ceil() as usize; // 3 T_chi (the notes' burn-in length)
    let snap_every = (0.5 * tc / h).round() as usize;
    let mut pool = TracerPool::<D>::stationary(N, &p, SEED ^ 1);
    let chi0 = pool.chi.clone();
    let mut cchi = vec![0.0; steps + 1];
    let (mut s1, mut s2sum, mut se_chi) = (0.0, 0.0, 0.0);
    let mut snap_times = Vec::new();
    for (k, ck) in cchi.iter_mut().enumerate().skip(1) {
        pool.step(&p, SEED ^ 1, h);
        *ck = chi0
            .iter()
            .zip(&pool.chi)
            .map(|(x0, x)| (x0 - mu) * (x - mu))
            .sum::<f64>()
            / nt;
        if k % snap_every == 0 {
            snap_times.push(k as f64 * h);
            for &x in &pool.chi {
                s1 += x - mu;
                s2sum += (x - mu) * (x - mu);
                se_chi += x.exp();
            }
        }
    }
    // chi is an exactly sampled Gaussian OU process, rho(s) = e^(-s/T_chi):
    // covariances at lag s of chi, (chi - mu)^2 and e^chi are s2 rho, 2 s2^2 rho^2
    // and e^(s2 rho) - 1 (lognormal), giving the snapshot-pooled variances.
    let rho = |s: f64| (-s / tc).exp();
    let ns = nt * snap_times.len() as f64;
    let var = |g: &dyn Fn(f64) -> f64| snapshot_mean_var(&snap_times, nt, g);
    check("<chi> + s2/2", s1 / ns, 0.0, var(&|s| s2 * rho(s)).sqrt());
    check(
        "var chi / s2",
        s2sum / ns / s2,
        1.0,
        (var(&|s| 2.0 * rho(s).powi(2))).sqrt(),
    );
    check(
        "<e^chi>",
        se_chi / ns,
        1.0,
        var(&|s| (s2 * rho(s)).exp_m1()).sqrt(),
    );
    // Autocorrelation from the origin t = 0: se sqrt((1 + rho^2)/N) per lag.
    let mut zmax = 0.0f64;
    for (k, c) in cchi.iter().enumerate().skip(1) {
        let s = k as f64 * h;
        let r = rho(s);
        let z = (c / s2 - r) / ((1.0 + r * r) / nt).sqrt();
        assert!(z.abs() <= Z, "rho_chi({s}) = {} vs {r}: z = {z:.2}", c / s2);
        zmax = zmax.max(z.abs());
    }
    for f in [0.25, 1.0, 2.0, 3.0] {
        let k = ((f * tc / h).round() as usize).min(steps);
        println!(
            "rho_chi({f} T_chi): {:.4} vs {:.4}",
            cchi[k] / s2,
            rho(k as f64 * h)
        );
    }
    println!("rho_chi: max |z| over {steps} lags {zmax:.2}");

    let run = full_model_end_checks(300.0, &pool, &p);
    // One-sided: flatness >= capped flatness, so a lower confidence bound of
    // the latter bounds the simulated flatness from below.
    let lower = run.k_cap - Z * run.k_cap_se;
    println!(
        "R=300: flatness >= {lower:.2} (capped {:.2} +- {:.2}, exact capped {:.2})",
        run.k_cap, run.k_cap_se, run.k_cap_exact
    );
    assert!(
        lower > 6.0,
        "acceleration flatness not far above 3: lower bound {lower}"
    );
}

#[test]
fn full_model_flatness_grows_with_reynolds() {
    const D: usize = 3;
    let run = |r: f64, n: usize, t_chis: f64| {
        let (_d, p) = setup(r, false);
        let h = 0.1 * p.t_eta(p.mean_eps);
        let steps = (t_chis * p.t_chi / h).ceil() as usize;
        let mut pool = TracerPool::<D>::stationary(n, &p, SEED ^ r as u64);
        for _ in 0..steps {
            pool.step(&p, SEED ^ r as u64, h);
        }
        full_model_end_checks(r, &pool, &p)
    };
    // R = 100 is cheap (T_chi = 70 steps), so it gets more tracers.
    let lo = run(100.0, 200_000, 1.0);
    let hi = run(1000.0, 100_000, 0.5);
    // One-sided test of K_c(1000) > K_c(100) at Z combined standard errors.
    let diff = hi.k_cap - lo.k_cap;
    let se = (hi.k_cap_se.powi(2) + lo.k_cap_se.powi(2)).sqrt();
    println!(
        "capped flatness R=100 {:.2} (exact {:.2}), R=1000 {:.2} (exact {:.2}): difference {:.1} se",
        lo.k_cap, lo.k_cap_exact, hi.k_cap, hi.k_cap_exact, diff / se
    );
    assert!(
        diff > Z * se,
        "flatness does not grow with R: {diff} vs se {se}"
    );
}

// --------------------------------------------------------- UaPropagator

/// Reference matrix exponential: Taylor series with scaling and squaring.
fn expm<const N: usize>(a: [[f64; N]; N]) -> [[f64; N]; N] {
    let norm = a
        .iter()
        .map(|r| r.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let s = if norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let f = 0.5f64.powi(s);
    let mut b = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            b[i][j] = a[i][j] * f;
        }
    }
    let mul = |x: &[[f64; N]; N], y: &[[f64; N]; N]| {
        let mut z = [[0.0; N]; N];
        for i in 0..N {
            for j in 0..N {
                for k in 0..N {
                    z[i][j] += x[i][k] * y[k][j];
                }
            }
        }
        z
    };
    let mut e = [[0.0; N]; N];
    let mut term = [[0.0; N]; N];
    for i in 0..N {
        e[i][i] = 1.0;
        term[i][i] = 1.0;
    }
    for k in 1..40 {
        term = mul(&term, &b);
        for row in term.iter_mut() {
            for x in row.iter_mut() {
                *x /= k as f64;
            }
        }
        for i in 0..N {
            for j in 0..N {
                e[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..s {
        e = mul(&e, &e);
    }
    e
}

fn drift(tl: f64, te: f64) -> [[f64; 2]; 2] {
    [[0.0, 1.0], [-1.0 / (tl * te), -(1.0 / tl + 1.0 / te)]]
}

/// sigma_a/sigma_u = 1/sqrt(T_L t_eta): the scaled variables are (u, a/that).
fn sc(tl: f64, te: f64) -> [f64; 2] {
    [1.0, 1.0 / (tl * te).sqrt()]
}

/// A h in the scaled variables (u/sigma_u, a/sigma_a), where every entry is
/// at most x = h (1/T_L + 1/t_eta): [[0, h/sqrt(T t)], [-h/sqrt(T t), -x]].
fn scaled_a(h: f64, tl: f64, te: f64) -> [[f64; 2]; 2] {
    let (a, s) = (drift(tl, te), sc(tl, te));
    let mut b = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            b[i][j] = a[i][j] * h * s[j] / s[i];
        }
    }
    b
}

/// A scaled matrix back in (u, a): M_ij = Ms_ij s_i / s_j.
fn unscale(ms: &[[f64; 2]; 2], tl: f64, te: f64) -> [[f64; 2]; 2] {
    let s = sc(tl, te);
    let mut m = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            m[i][j] = ms[i][j] * s[i] / s[j];
        }
    }
    m
}

/// Reference mean map e^(A h), computed in the scaled variables.
fn expm_ref(h: f64, tl: f64, te: f64) -> [[f64; 2]; 2] {
    unscale(&expm(scaled_a(h, tl, te)), tl, te)
}

/// Reference noise covariance by Van Loan's method in the scaled variables:
/// exp([[-B, Q h], [0, B^T]]) = [[., F12], [0, F22]], Sigma = F22^T F12, with
/// Q = diag(0, 2 (1/T_L + 1/t_eta)) there (q / sigma_a^2).
fn van_loan(h: f64, tl: f64, te: f64, su2: f64) -> [[f64; 2]; 2] {
    let b = scaled_a(h, tl, te);
    let mut c = [[0.0; 4]; 4];
    for i in 0..2 {
        for j in 0..2 {
            c[i][j] = -b[i][j];
            c[2 + i][2 + j] = b[j][i];
        }
    }
    c[1][3] = 2.0 * (1.0 / tl + 1.0 / te) * h;
    let f = expm(c);
    let s = sc(tl, te);
    let mut out = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let mut v = 0.0;
            for k in 0..2 {
                v += f[2 + k][2 + i] * f[k][2 + j];
            }
            out[i][j] = su2 * s[i] * s[j] * v;
        }
    }
    out
}

/// Closed-form reference Sigma_inf - M Sigma_inf M^T from a reference M
/// (well conditioned once M has decayed, i.e. for large h).
fn closed_form_cov(m: &[[f64; 2]; 2], tl: f64, te: f64, su2: f64) -> [[f64; 2]; 2] {
    let sa = su2 / (tl * te);
    let sua = -m[0][0] * m[1][0] * su2 - m[0][1] * m[1][1] * sa;
    [
        [su2 - m[0][0] * m[0][0] * su2 - m[0][1] * m[0][1] * sa, sua],
        [sua, sa - m[1][0] * m[1][0] * su2 - m[1][1] * m[1][1] * sa],
    ]
}

/// The propagator's noise covariance L L^T.
fn cov(p: &UaPropagator) -> [[f64; 2]; 2] {
    let [l11, l21, l22] = p.l;
    [[l11 * l11, l11 * l21], [l11 * l21, l21 * l21 + l22 * l22]]
}

/// Tolerances of a propagator comparison.
struct Tol {
    /// On scaled mean-map entries (all O(1)).
    m: f64,
    /// On each covariance entry relative to its own size.
    s_rel: f64,
    /// Absolute floor in units of the entry's stationary scale.
    s_abs: f64,
}

/// Derivation: the reference Taylor sums are converged to 1e-17 and squared
/// at most 6 times (2^6 x 1e-16 ~ 1e-14), so 1e-12 on the scaled mean map.
/// Van Loan's F11 = e^(-Bh) grows like e^x (x <= 6 here, factor 400), so its
/// Sigma is good to ~1e-13 relative: 1e-10 relative. Sigma_inf - M Sigma_inf M^T
/// (the implementation above x = 0.05, the reference for h > 3 min(T_L, t_eta))
/// cancels to a few ulp of the stationary scale: floor 4e-15 of that scale.
/// Where that floor exceeds an entry (suu at tiny h), the strict relative
/// check is `propagator_small_steps_match_euler`.
const TOL: Tol = Tol {
    m: 1e-12,
    s_rel: 1e-10,
    s_abs: 4e-15,
};

fn compare(
    what: &str,
    p: &UaPropagator,
    m_ref: &[[f64; 2]; 2],
    s_ref: &[[f64; 2]; 2],
    par: (f64, f64, f64),
    tol: &Tol,
) {
    let (tl, te, su2) = par;
    let s = sc(tl, te);
    for i in 0..2 {
        for j in 0..2 {
            let dm = (p.m[i][j] - m_ref[i][j]) * s[j] / s[i];
            assert!(
                p.m[i][j].is_finite() && dm.abs() <= tol.m,
                "{what}: M[{i}][{j}] = {} vs {} (scaled diff {dm:e})",
                p.m[i][j],
                m_ref[i][j]
            );
        }
    }
    let c = cov(p);
    for i in 0..2 {
        for j in 0..2 {
            let scale = su2 * s[i] * s[j];
            let err = (c[i][j] - s_ref[i][j]).abs();
            assert!(
                c[i][j].is_finite() && err <= tol.s_rel * s_ref[i][j].abs() + tol.s_abs * scale,
                "{what}: Sigma[{i}][{j}] = {:e} vs {:e} (rel {:e})",
                c[i][j],
                s_ref[i][j],
                err / s_ref[i][j].abs()
            );
        }
    }
}

#[test]
fn propagator_matches_matrix_exponential() {
    let (d100, _) = setup(100.0, true);
    let (d1000, _) = setup(1000.0, true);
    let cases = [
        (d100.t_lagrangian, d100.t_eta, d100.sigma_u2),
        (d1000.t_lagrangian, d1000.t_eta, d1000.sigma_u2),
        (1.0, 1.0, 1.0),
        (1.0 + 1e-9, 1.0, 2.0),
        (3.0, 2.9, 0.5),
    ];
    let mut n = 0;
    for &(tl, te, su2) in &cases {
        // Steps on both sides of the series/closed-form switch at x = 0.05
        // (x = f (1 + t_eta/T_L) here, or 2f when T_L = t_eta).
        for f in [
            1e-6, 1e-3, 0.02, 0.03, 0.04, 0.05, 0.06, 0.1, 0.4, 1.0, 3.0, 10.0,
        ] {
            let h = f * te.min(tl);
            let p = UaPropagator::new(h, tl, te, su2);
            let m_ref = expm_ref(h, tl, te);
            // Van Loan while its e^x growth is harmless, then the closed form
            // (well conditioned once M has decayed); tolerances: see TOL.
            let s_ref = if h / te.min(tl) <= 3.0 {
                van_loan(h, tl, te, su2)
            } else {
                closed_form_cov(&m_ref, tl, te, su2)
            };
            let tol = &TOL;
            compare(
                &format!("T_L={tl} t_eta={te} h={h}"),
                &p,
                &m_ref,
                &s_ref,
                (tl, te, su2),
                tol,
            );
            // Exact identity: sua = q c(h)^2/2 with c(h) = M_ua (int of c c').
            let q = 2.0 * su2 * (1.0 / tl + 1.0 / te) / (tl * te);
            let sua = cov(&p)[0][1];
            let ident = 0.5 * q * p.m[0][1] * p.m[0][1];
            assert!(
                (sua - ident).abs() <= 1e-10 * ident + tol.s_abs * su2 / (tl * te).sqrt(),
                "sua identity: {sua} vs {ident}"
            );
            n += 1;
        }
    }
    println!("{n} propagators match the reference matrix exponential and Van Loan covariance");
}

#[test]
fn propagator_small_steps_match_euler() {
    let (d, _) = setup(300.0, true);
    let (tl, te, su2) = (d.t_lagrangian, d.t_eta, d.sigma_u2);
    let q = 2.0 * su2 * (1.0 / tl + 1.0 / te) / (tl * te);
    let s = sc(tl, te);
    let a = drift(tl, te);
    for k in 2..=11 {
        let h = te * 10f64.powi(-k);
        let x = h * (1.0 / tl + 1.0 / te);
        let p = UaPropagator::new(h, tl, te, su2);
        // Euler's mean map I + A h: in the scaled variables the remainder of
        // e^B - I - B is at most ||B||^2 e^||B|| / 2 (max-row-sum norm,
        // ||B|| <= 1.5 x), plus a few ulp of rounding (1e-15).
        let nb = 1.5 * x;
        for i in 0..2 {
            for j in 0..2 {
                let euler = if i == j { 1.0 } else { 0.0 } + a[i][j] * h;
                let dm = (p.m[i][j] - euler) * s[j] / s[i];
                assert!(
                    dm.abs() <= 0.5 * nb * nb * nb.exp() + 1e-15,
                    "h={h}: M[{i}][{j}] {} vs Euler {euler}",
                    p.m[i][j]
                );
            }
        }
        // Euler-Maruyama's noise is variance q h in a only. The exact one, from
        // the Taylor series of int_0^h e^(As) Q e^(A^T s) ds, is
        // saa = q h (1 - x + ..), sua = q h^2/2 (1 - x + ..), suu = q h^3/3 (1 - 3x/4 + ..):
        // Euler's to leading order, with second-order remainders below x^2
        // (plus rounding, 1e-12 relative).
        let c = cov(&p);
        let ratios = [
            ("saa/(q h)", c[1][1] / (q * h), 1.0 - x),
            ("sua/(q h^2/2)", c[0][1] / (q * h * h / 2.0), 1.0 - x),
            (
                "suu/(q h^3/3)",
                c[0][0] / (q * h * h * h / 3.0),
                1.0 - 0.75 * x,
            ),
        ];
        for (name, r, first) in ratios {
            assert!(
                (r - first).abs() <= x * x + 1e-12,
                "h/t_eta = 1e-{k}: {name} = {r} (expected {first} +- {:e})",
                x * x
            );
        }
        // apply() is M (u, a) + L z.
        let (u, aa, z1, z2) = (0.3, -1.7, 0.8, -0.4);
        let (un, an) = p.apply(u, aa, z1, z2);
        assert_eq!(un, p.m[0][0] * u + p.m[0][1] * aa + p.l[0] * z1);
        assert_eq!(
            an,
            p.m[1][0] * u + p.m[1][1] * aa + p.l[1] * z1 + p.l[2] * z2
        );
    }
    // Many tiny Euler sub-steps converge to the exact mean map over a finite
    // step: ||e^B - (I + B/n)^n|| <= ||B||^2 e^||B|| / (2n) (telescoping bound).
    let h = te;
    let nsub = 100_000;
    let b = scaled_a(h, tl, te);
    let mut e = [[1.0, 0.0], [0.0, 1.0]];
    for _ in 0..nsub {
        let mut n = e;
        for i in 0..2 {
            for j in 0..2 {
                n[i][j] += (b[i][0] * e[0][j] + b[i][1] * e[1][j]) / nsub as f64;
            }
        }
        e = n;
    }
    let e = unscale(&e, tl, te);
    let p = UaPropagator::new(h, tl, te, su2);
    let nb = 1.5 * h * (1.0 / tl + 1.0 / te);
    // + 1e-11: rounding accumulated over 1e5 sub-steps.
    let bound = nb * nb * nb.exp() / (2.0 * nsub as f64) + 1e-11;
    for i in 0..2 {
        for j in 0..2 {
            let dm = (p.m[i][j] - e[i][j]) * s[j] / s[i];
            assert!(
                dm.abs() <= bound,
                "Euler sub-steps: M[{i}][{j}] {} vs {} (bound {bound})",
                p.m[i][j],
                e[i][j]
            );
        }
    }
}

#[test]
fn propagator_equal_and_nearly_equal_time_scales() {
    let (d, _) = setup(300.0, true);
    let (te, su2) = (d.t_eta, d.sigma_u2);
    // Van Loan references (x <= 3); tolerances: see TOL.
    let tol = &TOL;
    for f in [1e-4, 0.01, 0.02, 0.03, 0.1, 0.5, 1.0, 1.5] {
        let h = f * te;
        // T_L == t_eta: Jordan form, e^(Ah) = e^(-h/t)(I + h(A + I/t)).
        let e = (-h / te).exp();
        let m_jordan = [
            [e * (1.0 + h / te), e * h],
            [-e * h / (te * te), e * (1.0 - h / te)],
        ];
        let p = UaPropagator::new(h, te, te, su2);
        let s_ref = van_loan(h, te, te, su2);
        compare(
            &format!("T_L = t_eta, h={h}"),
            &p,
            &m_jordan,
            &s_ref,
            (te, te, su2),
            tol,
        );
        for delta in [1e-15, 1e-12, 1e-9, 1e-6, 1e-3, -1e-9] {
            let tl = te * (1.0 + delta);
            let p = UaPropagator::new(h, tl, te, su2);
            let what = format!("T_L = t_eta (1 + {delta}), h={h}");
            compare(
                &what,
                &p,
                &expm_ref(h, tl, te),
                &van_loan(h, tl, te, su2),
                (tl, te, su2),
                tol,
            );
        }
    }
}
