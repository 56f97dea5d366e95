//! The run's constants, compiled once from a validated configuration.

use super::contact::ContactLaw;
use super::drag::Drag;
use super::turbulence::TurbulenceParams;
use crate::config::{DragLaw, RunConfig};
use crate::math::particle_measure;
use crate::params::Derived;

/// Constants of one run (everything the step loop needs besides the state).
#[derive(Clone, Debug)]
pub struct Setup<const D: usize> {
    /// Master seed.
    pub seed: u64,
    /// DEM step [s].
    pub dt: f64,
    /// Box lengths [m].
    pub lengths: [f64; D],
    /// Particle radius [m].
    pub radius: f64,
    /// Particle mass [kg].
    pub mass: f64,
    /// Contact law, or `None` when contacts are off.
    pub contact: Option<ContactLaw>,
    /// Drag law.
    pub drag: Drag,
    /// Mean stream velocity <u_s> along x [m/s].
    pub mean_velocity: f64,
    /// Tracer SDE constants, or `None` when the stochastic velocity is off.
    pub turbulence: Option<TurbulenceParams>,
    /// Tracer cadence in DEM steps.
    pub tracer_every: u64,
    /// Tracer pool size.
    pub pool_size: usize,
    /// Tracer burn-in steps before the run.
    pub burn_in_steps: u64,
    /// Particles owed to the inlet per DEM step: rho_v A <u_s> dt / v_p.
    pub inflow_per_step: f64,
    /// Verlet skin [m].
    pub skin: f64,
    /// Parameters derived from R_lambda.
    pub derived: Derived,
}

impl<const D: usize> Setup<D> {
    /// Compiles a configuration (already validated, with `dim == D`).
    pub fn new(cfg: &RunConfig) -> Self {
        assert_eq!(cfg.dim, D, "config dimension does not match");
        let m = &cfg.material;
        let derived = cfg.derived();
        let mut lengths = [0.0; D];
        lengths[0] = cfg.domain.lx;
        lengths[1] = cfg.domain.ly;
        if D == 3 {
            lengths[2] = cfg.domain.lz.expect("validated: lz in 3D");
        }
        let dt = cfg.numerics.dt;
        let tracer_every = cfg.tracer_every();
        let turbulence = cfg
            .turbulence
            .enabled
            .then(|| TurbulenceParams::new(&derived, m, !cfg.turbulence.dissipation_fluctuations));
        let h = tracer_every as f64 * dt;
        let burn_in_steps = match &turbulence {
            Some(t) => (cfg.turbulence.burn_in * t.t_chi / h).ceil() as u64,
            None => 0,
        };
        Setup {
            seed: cfg.seed,
            dt,
            lengths,
            radius: m.radius,
            mass: m.mass(),
            contact: cfg.physics.contacts.then_some(ContactLaw {
                k: m.stiffness,
                gamma: m.damping,
                sigma: 2.0 * m.radius,
            }),
            drag: Drag {
                law: cfg.physics.drag,
                beta: m.quadratic_drag_beta(),
                inv_tau_stokes: if cfg.physics.drag == DragLaw::Stokes {
                    1.0 / m.stokes_time()
                } else {
                    0.0
                },
            },
            mean_velocity: derived.mean_velocity,
            turbulence,
            tracer_every,
            pool_size: cfg.pool_size(),
            burn_in_steps,
            inflow_per_step: if !cfg.physics.inflow {
                0.0
            } else {
                cfg.particles.volume_fraction * cfg.cross_section() * derived.mean_velocity * dt
                    / particle_measure(D, m.radius)
            },
            skin: cfg.numerics.skin * m.radius,
            derived,
        }
    }

    /// Tracer step length h = tracer_every * dt [s].
    pub fn tracer_h(&self) -> f64 {
        self.tracer_every as f64 * self.dt
    }
}
