//! The stochastic fluid velocity: Reynolds' (2003) model as the paper uses
//! it, a pool of tracers each carrying the log-dissipation chi and D
//! (acceleration, velocity) pairs of Sawford's second-order model.
//!
//! Exact scheme of physics-notes §2, per tracer step of length h:
//! 1. chi: the exact Ornstein–Uhlenbeck step
//!    chi' = <chi> + (chi - <chi>) e^(-h/T_chi) + sqrt(sigma_chi^2 (1 - e^(-2h/T_chi))) xi.
//! 2. (u, a) per component: the linear system du = a dt,
//!    da = -(1/T_L + 1/t_eta) a dt - u dt/(T_L t_eta) + sqrt(2 sigma_u^2 (1/T_L + 1/t_eta)/(T_L t_eta)) dW
//!    with T_L, t_eta frozen at the old eps = <eps> e^chi, solved exactly: the mean by the matrix
//!    exponential (Sylvester form with `expm1`, stable when T_L ~ t_eta) and the noise covariance
//!    Sigma(h) = Sigma_inf - M Sigma_inf M^T, Sigma_inf = diag(sigma_u^2, sigma_u^2/(T_L t_eta))
//!    (for h (1/T_L + 1/t_eta) <= 0.05 summed as a Taylor series instead, since that
//!    difference cancels catastrophically for small h).
//! 3. The term sigma^-1 dsigma/dt a dt as the Stratonovich rescale
//!    a <- a exp(3/4 (chi' - chi)), since sigma_{a|eps} ~ eps^(3/4).
//!
//! Each step maps the stationary law (chi ~ N(<chi>, sigma_chi^2), (u, a) | chi ~
//! N(0, diag(sigma_u^2, a0 eps^(3/2) nu^(-1/2)))) onto itself exactly, so the
//! pool starts from it and a burn-in only decorrelates it from the seed.

use crate::math::Vector;
use crate::params::{Derived, Material, A0, C0};
use crate::rng::{Purpose, Stream};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Constants of the tracer SDE for one run.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TurbulenceParams {
    /// Velocity variance sigma_u^2 [m^2/s^2].
    pub sigma_u2: f64,
    /// Mean dissipation <eps> [m^2/s^3].
    pub mean_eps: f64,
    /// Kinematic viscosity nu [m^2/s].
    pub nu: f64,
    /// Variance of chi (0 switches the dissipation fluctuations off: Sawford's model).
    pub sigma_chi2: f64,
    /// chi relaxation time T_chi = 2 sigma_u^2/(C0 <eps>) [s].
    pub t_chi: f64,
}

impl TurbulenceParams {
    /// From the derived parameters; `chi_off` sets sigma_chi = 0.
    pub fn new(d: &Derived, m: &Material, chi_off: bool) -> Self {
        TurbulenceParams {
            sigma_u2: d.sigma_u2,
            mean_eps: d.mean_dissipation,
            nu: m.viscosity,
            sigma_chi2: if chi_off { 0.0 } else { d.sigma_chi2 },
            t_chi: d.t_chi,
        }
    }

    /// Mean of chi, <chi> = -sigma_chi^2/2 (so that <e^chi> = 1).
    pub fn mean_chi(&self) -> f64 {
        -0.5 * self.sigma_chi2
    }

    /// T_L = 2 sigma_u^2/(C0 eps) at the instantaneous eps.
    pub fn t_lagrangian(&self, eps: f64) -> f64 {
        2.0 * self.sigma_u2 / (C0 * eps)
    }

    /// t_eta = C0 nu^(1/2)/(2 a0 eps^(1/2)) at the instantaneous eps.
    pub fn t_eta(&self, eps: f64) -> f64 {
        C0 * libm::sqrt(self.nu) / (2.0 * A0 * libm::sqrt(eps))
    }

    /// Conditional acceleration variance sigma_{a|eps}^2 = a0 eps^(3/2) nu^(-1/2)
    /// (the paper prints nu^(+1/2): physics-notes §2).
    pub fn accel_variance(&self, eps: f64) -> f64 {
        A0 * eps * libm::sqrt(eps) / libm::sqrt(self.nu)
    }
}

/// The exact one-step propagator of the (u, a) system with frozen time scales:
/// mean map M = exp(A h) and the Cholesky factor of the noise covariance.
#[derive(Clone, Copy, Debug)]
pub struct UaPropagator {
    /// exp(A h) row-major: [[m_uu, m_ua], [m_au, m_aa]].
    pub m: [[f64; 2]; 2],
    /// Lower Cholesky factor of Sigma(h): [l11, l21, l22].
    pub l: [f64; 3],
}

/// (e^(x) - 1)/x, accurate near 0.
fn expm1_over_x(x: f64) -> f64 {
    if libm::fabs(x) < 1e-8 {
        1.0 + 0.5 * x
    } else {
        libm::expm1(x) / x
    }
}

/// Below this x = h (1/T_L + 1/t_eta) the noise covariance comes from its
/// Taylor series. In the scaled variables (u/sigma_u, a/sigma_a) B = A h has
/// entries h/sqrt(T_L t_eta) <= x/2 and x, so each term is at most
/// 3x/(n+1) <= 0.15/(n+1) times the last: ~12 terms reach 1e-17, with no
/// cancellation. Above it the closed form's suu ~ (2/3) x^3 (t_eta/T_L) sigma_u^2
/// is large enough that its cancellation (a few ulp of sigma_u^2) costs
/// < 1e-9 relative for T_L/t_eta < 1e3. The default cadence h ~ 0.1 t_eta(<eps>)
/// (x ~ 0.1) stays on the closed form.
const SERIES_MAX_X: f64 = 0.05;

/// The noise covariance Sigma(h) = int_0^h e^(As) Q e^(A^T s) ds, Q = diag(0, q),
/// as (suu, sua, saa) by its Taylor series: Sigma solves the Lyapunov ODE
/// Sigma' = A Sigma + Sigma A^T + Q, Sigma(0) = 0, so with B = A h the terms
/// T_n = S_n h^n are T_1 = Q h, T_(n+1) = (B T_n + T_n B^T)/(n+1). Every term
/// is computed without cancellation, so each entry (saa ~ h, sua ~ h^2,
/// suu ~ h^3) keeps full relative precision however small h is.
fn noise_cov_series(a: &[[f64; 2]; 2], q: f64, h: f64) -> (f64, f64, f64) {
    let b = [[a[0][0] * h, a[0][1] * h], [a[1][0] * h, a[1][1] * h]];
    let (mut tuu, mut tua, mut taa) = (0.0, 0.0, q * h);
    let (mut suu, mut sua, mut saa) = (tuu, tua, taa);
    for n in 1..64 {
        let f = 1.0 / (n as f64 + 1.0);
        // B T + (B T)^T for symmetric T.
        let nuu = 2.0 * (b[0][0] * tuu + b[0][1] * tua) * f;
        let nua = (b[0][0] * tua + b[0][1] * taa + b[1][0] * tuu + b[1][1] * tua) * f;
        let naa = 2.0 * (b[1][0] * tua + b[1][1] * taa) * f;
        tuu = nuu;
        tua = nua;
        taa = naa;
        suu += tuu;
        sua += tua;
        saa += taa;
        let small = |t: f64, s: f64| libm::fabs(t) <= 1e-17 * libm::fabs(s);
        // suu's first term is T_3 (n = 2 here): do not stop before it.
        if n >= 2 && small(tuu, suu) && small(tua, sua) && small(taa, saa) {
            break;
        }
    }
    (suu, sua, saa)
}

impl UaPropagator {
    /// Builds the propagator over a step h for time scales (T_L, t_eta) and
    /// velocity variance sigma_u^2.
    pub fn new(h: f64, tl: f64, te: f64, sigma_u2: f64) -> Self {
        // A = [[0, 1], [-1/(T t), -(1/T + 1/t)]], eigenvalues l1 = -1/T, l2 = -1/t.
        let l1 = -1.0 / tl;
        let l2 = -1.0 / te;
        let a = [[0.0, 1.0], [-1.0 / (tl * te), -(1.0 / tl + 1.0 / te)]];
        // exp(Ah) = e^(l1 h) I + c (A - l1 I), c = (e^(l1 h) - e^(l2 h))/(l1 - l2)
        //         = h e^(l2 h) expm1((l1-l2)h)/((l1-l2)h).
        let e1 = libm::exp(l1 * h);
        let c = h * libm::exp(l2 * h) * expm1_over_x((l1 - l2) * h);
        let m = [
            [e1 + c * (a[0][0] - l1), c * a[0][1]],
            [c * a[1][0], e1 + c * (a[1][1] - l1)],
        ];
        let s_u = sigma_u2;
        let s_a = sigma_u2 / (tl * te);
        // x = h (1/T_L + 1/t_eta) = -trace(A) h measures the step against the fastest scale.
        let x = -a[1][1] * h;
        let (suu, sua, saa) = if x <= SERIES_MAX_X {
            // Small steps: Sigma_inf - M Sigma_inf M^T would cancel to an O(h^3) suu
            // (all digits lost for h/t_eta below ~1e-5), so sum Sigma's Taylor series.
            let q = 2.0 * s_a * (1.0 / tl + 1.0 / te);
            noise_cov_series(&a, q, h)
        } else {
            // Sigma = Sigma_inf - M Sigma_inf M^T
            (
                s_u - (m[0][0] * m[0][0] * s_u + m[0][1] * m[0][1] * s_a),
                -(m[0][0] * m[1][0] * s_u + m[0][1] * m[1][1] * s_a),
                s_a - (m[1][0] * m[1][0] * s_u + m[1][1] * m[1][1] * s_a),
            )
        };
        let l11 = libm::sqrt(suu.max(0.0));
        let l21 = if l11 > 0.0 { sua / l11 } else { 0.0 };
        let l22 = libm::sqrt((saa - l21 * l21).max(0.0));
        UaPropagator {
            m,
            l: [l11, l21, l22],
        }
    }

    /// Advances one (u, a) pair with two standard normals.
    #[inline]
    pub fn apply(&self, u: f64, a: f64, z1: f64, z2: f64) -> (f64, f64) {
        let un = self.m[0][0] * u + self.m[0][1] * a + self.l[0] * z1;
        let an = self.m[1][0] * u + self.m[1][1] * a + self.l[1] * z1 + self.l[2] * z2;
        (un, an)
    }
}

/// The tracer pool: tracer k has log-dissipation `chi[k]`, acceleration
/// `acc[k]` and velocity `vel[k]` (the stochastic fluid velocity u_t).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TracerPool<const D: usize> {
    /// chi = ln(eps/<eps>) per tracer.
    pub chi: Vec<f64>,
    /// Tracer accelerations a_t [m/s^2].
    pub acc: Vec<Vector<D>>,
    /// Tracer velocities u_t [m/s].
    pub vel: Vec<Vector<D>>,
    /// Number of tracer steps taken so far (the counter of their random streams).
    pub steps: u64,
}

impl<const D: usize> TracerPool<D> {
    /// `n` tracers drawn from the stationary law, from the streams
    /// `(seed, TracerInit, k, 0)`.
    pub fn stationary(n: usize, p: &TurbulenceParams, seed: u64) -> Self {
        let draws: Vec<(f64, Vector<D>, Vector<D>)> = (0..n)
            .into_par_iter()
            .map(|k| {
                let mut s = Stream::new(seed, Purpose::TracerInit, k as u64, 0);
                let chi = p.mean_chi() + libm::sqrt(p.sigma_chi2) * s.normal();
                let eps = p.mean_eps * libm::exp(chi);
                let sa = libm::sqrt(p.accel_variance(eps));
                let su = libm::sqrt(p.sigma_u2);
                let mut a = Vector::<D>::zeros();
                let mut u = Vector::<D>::zeros();
                for d in 0..D {
                    u[d] = su * s.normal();
                    a[d] = sa * s.normal();
                }
                (chi, a, u)
            })
            .collect();
        let mut pool = TracerPool {
            chi: Vec::with_capacity(n),
            acc: Vec::with_capacity(n),
            vel: Vec::with_capacity(n),
            steps: 0,
        };
        for (c, a, u) in draws {
            pool.chi.push(c);
            pool.acc.push(a);
            pool.vel.push(u);
        }
        pool
    }

    /// Number of tracers.
    pub fn len(&self) -> usize {
        self.chi.len()
    }

    /// Whether the pool is empty.
    pub fn is_empty(&self) -> bool {
        self.chi.is_empty()
    }

    /// Advances every tracer by one step of length `h` (parallel over
    /// tracers; each tracer draws from `(seed, TracerStep, k, steps)`, so the
    /// result does not depend on the thread count).
    pub fn step(&mut self, p: &TurbulenceParams, seed: u64, h: f64) {
        let step = self.steps;
        let decay = libm::exp(-h / p.t_chi);
        let chi_sd = libm::sqrt(p.sigma_chi2 * -libm::expm1(-2.0 * h / p.t_chi));
        let mean_chi = p.mean_chi();
        // With sigma_chi = 0 every tracer shares one eps: build its propagator once.
        let fixed = (p.sigma_chi2 == 0.0).then(|| {
            let eps = p.mean_eps * libm::exp(mean_chi);
            UaPropagator::new(h, p.t_lagrangian(eps), p.t_eta(eps), p.sigma_u2)
        });
        self.chi
            .par_iter_mut()
            .zip(self.acc.par_iter_mut())
            .zip(self.vel.par_iter_mut())
            .enumerate()
            .with_min_len(256)
            .for_each(|(k, ((chi, a), u))| {
                let mut s = Stream::new(seed, Purpose::TracerStep, k as u64, step);
                let chi_old = *chi;
                let chi_new = if p.sigma_chi2 > 0.0 {
                    mean_chi + (chi_old - mean_chi) * decay + chi_sd * s.normal()
                } else {
                    chi_old
                };
                let prop = match fixed {
                    Some(f) => f,
                    None => {
                        let eps = p.mean_eps * libm::exp(chi_old);
                        UaPropagator::new(h, p.t_lagrangian(eps), p.t_eta(eps), p.sigma_u2)
                    }
                };
                let scale = if p.sigma_chi2 > 0.0 {
                    libm::exp(0.75 * (chi_new - chi_old))
                } else {
                    1.0
                };
                for d in 0..D {
                    let z1 = s.normal();
                    let z2 = s.normal();
                    let (un, an) = prop.apply(u[d], a[d], z1, z2);
                    u[d] = un;
                    a[d] = an * scale;
                }
                *chi = chi_new;
            });
        self.steps += 1;
    }
}
