//! Fluid drag toward the local fluid velocity u_s = <u_s> + u_t (paper §II.B):
//! a_i = (u_s - v_i)/tau with, for the quadratic law,
//! 1/tau = (3/8) rho_f C_D |u_s - v_i| / (rho_i r_i) (Bini & Jones), or
//! tau = tau_i = 4 r^2 rho_i/(18 nu rho_f) for the linear Stokes control.

use crate::config::DragLaw;
use crate::math::Vector;
use crate::params::Material;

/// The drag law with the constants of that law only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Drag {
    /// The paper's quadratic drag: 1/tau = beta |u_s - v|.
    Quadratic {
        /// beta = (3/8) rho_f C_D / (rho_i r) [1/m].
        beta: f64,
    },
    /// Linear Stokes drag (a control): 1/tau = 1/tau_i.
    Stokes {
        /// 1/tau_i [1/s].
        inv_tau: f64,
    },
    /// No drag (a control).
    None,
}

impl Drag {
    /// The law `law` with the constants of `m`.
    pub fn new(law: DragLaw, m: &Material) -> Self {
        match law {
            DragLaw::Quadratic => Drag::Quadratic {
                beta: m.quadratic_drag_beta(),
            },
            DragLaw::Stokes => Drag::Stokes {
                inv_tau: 1.0 / m.stokes_time(),
            },
            DragLaw::None => Drag::None,
        }
    }

    /// Acceleration of a particle with velocity `v` in fluid velocity `u`.
    #[inline]
    pub fn accel<const D: usize>(&self, u: &Vector<D>, v: &Vector<D>) -> Vector<D> {
        match *self {
            Drag::Quadratic { beta } => {
                let w = u - v;
                w * (beta * w.dot(&w).sqrt())
            }
            Drag::Stokes { inv_tau } => (u - v) * inv_tau,
            Drag::None => Vector::<D>::zeros(),
        }
    }
}
