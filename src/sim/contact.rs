//! The spring-dashpot normal contact (paper eqs. 3–6) and the fixed-point
//! force accumulator that makes force sums independent of summation order.
//!
//! F_ij = (k delta_ij + gamma0 v_ij^n) n_ij for delta_ij = r_i + r_j - |x_i - x_j| > 0,
//! n_ij = (x_i - x_j)/|x_i - x_j|, v_ij^n = -(v_i - v_j) . n_ij.
//! No tangential force, no rotation.
//!
//! The pair force computed from j's side is the exact negation of the one
//! computed from i's side (IEEE negation and subtraction are symmetric), and
//! its fixed-point image is too (truncation toward zero is odd), so
//! momentum is conserved to the last bit and per-particle sums are exact
//! integer sums: any order, any thread count, any neighbour-list content.

use crate::math::Vector;

/// Fixed-point scale of a step's overlap sum: 1 unit = 2^-64 m.
pub const OVERLAP_SCALE: f64 = (1u128 << 64) as f64;

/// Contact constants.
#[derive(Clone, Copy, Debug)]
pub struct ContactLaw {
    /// Spring stiffness k [kg/s^2].
    pub k: f64,
    /// Damping gamma0 [kg/s].
    pub gamma: f64,
    /// Contact distance r_i + r_j [m].
    pub sigma: f64,
}

/// Result of one pair evaluation.
#[derive(Clone, Copy, Debug)]
pub struct PairForce<const D: usize> {
    /// Force on i [N].
    pub f: Vector<D>,
    /// Overlap delta_ij [m].
    pub overlap: f64,
}

impl ContactLaw {
    /// The force on i from j, or `None` if they do not touch. `order_sign`
    /// (+1 if id_i < id_j, else -1) fixes the normal of two coincident
    /// centres, which must never be divided by zero: it then points along +x
    /// for the lower id, keeping the pair force antisymmetric.
    #[inline]
    pub fn pair<const D: usize>(
        &self,
        xi: &Vector<D>,
        xj: &Vector<D>,
        vi: &Vector<D>,
        vj: &Vector<D>,
        order_sign: f64,
    ) -> Option<PairForce<D>> {
        let d = xi - xj;
        let r2 = d.dot(&d);
        if r2 >= self.sigma * self.sigma {
            return None;
        }
        let (n, dist) = if r2 > 0.0 {
            let dist = r2.sqrt();
            (d / dist, dist)
        } else {
            let mut n = Vector::<D>::zeros();
            n[0] = order_sign;
            (n, 0.0)
        };
        let overlap = self.sigma - dist;
        let vn = -((vi - vj).dot(&n));
        let f = n * (self.k * overlap + self.gamma * vn);
        Some(PairForce { f, overlap })
    }
}

/// A D-vector of fixed-point force units, each split in two integer words:
/// `hi` in units of 2^-40 N and `lo` in units of 2^-92 N (|lo| < 2^52 per
/// term, so 2^11 terms cannot overflow).
/// Both words are summed as integers, so each sum is exact and independent
/// of order; the pair (hi, lo) is thus a canonical image of the total.
/// Conversions are single machine instructions (unlike i128).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FixedForce<const D: usize> {
    /// Whole units of 2^-40 N.
    pub hi: [i64; D],
    /// Remainder in units of 2^-92 N.
    pub lo: [i64; D],
}

impl<const D: usize> Default for FixedForce<D> {
    fn default() -> Self {
        FixedForce {
            hi: [0; D],
            lo: [0; D],
        }
    }
}

const HI_SCALE: f64 = (1u64 << 40) as f64;
const LO_SCALE: f64 = (1u64 << 52) as f64;

impl<const D: usize> FixedForce<D> {
    /// Adds a force (truncation toward zero in both words: odd, so adding
    /// -f cancels f exactly).
    #[inline]
    pub fn add(&mut self, f: &Vector<D>) {
        for d in 0..D {
            let s = f[d] * HI_SCALE; // exact (power of two)
            let h = s as i64; // truncation toward zero (one instruction, unlike f64::trunc)
            let l = (s - h as f64) * LO_SCALE; // exact for |s| < 2^53; the scaling too
            self.hi[d] += h;
            self.lo[d] += l as i64;
        }
    }

    /// Subtracts a force (the exact inverse of `add`).
    #[inline]
    pub fn sub(&mut self, f: &Vector<D>) {
        self.add(&-f);
    }

    /// The total as a force [N]: a deterministic function of (hi, lo).
    #[inline]
    pub fn value(&self) -> Vector<D> {
        let mut out = Vector::<D>::zeros();
        for d in 0..D {
            out[d] = self.hi[d] as f64 / HI_SCALE + self.lo[d] as f64 / (HI_SCALE * LO_SCALE);
        }
        out
    }
}
