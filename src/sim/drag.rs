//! Fluid drag toward the local fluid velocity u_s = <u_s> + u_t (paper §II.B):
//! a_i = (u_s - v_i)/tau with, for the quadratic law,
//! 1/tau = (3/8) rho_f C_D |u_s - v_i| / (rho_i r_i) (Bini & Jones), or
//! tau = tau_i = 4 r^2 rho_i/(18 nu rho_f) for the linear Stokes control.

use crate::config::DragLaw;
use crate::math::Vector;

/// The drag law with its constants.
#[derive(Clone, Copy, Debug)]
pub struct Drag {
    /// Which law.
    pub law: DragLaw,
    /// beta in 1/tau = beta |w| (quadratic) [1/m].
    pub beta: f64,
    /// 1/tau_i (Stokes) [1/s].
    pub inv_tau_stokes: f64,
}

impl Drag {
    /// Acceleration of a particle with velocity `v` in fluid velocity `u`.
    #[inline]
    pub fn accel<const D: usize>(&self, u: &Vector<D>, v: &Vector<D>) -> Vector<D> {
        let w = u - v;
        match self.law {
            DragLaw::Quadratic => w * (self.beta * w.dot(&w).sqrt()),
            DragLaw::Stokes => w * self.inv_tau_stokes,
            DragLaw::None => Vector::<D>::zeros(),
        }
    }
}
