//! The run's constants, compiled once from a validated configuration.

use super::contact::ContactLaw;
use super::drag::Drag;
use super::turbulence::TurbulenceParams;
use crate::config::RunConfig;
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
    /// The tracer SDE's cadence in DEM steps (the pool advances by
    /// h = sde_every dt every `sde_every` steps).
    pub sde_every: u64,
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
    /// The multistep integrator's constants, or `None` for the fixed step.
    pub multistep: Option<super::multistep::MultistepSetup>,
}

impl<const D: usize> Setup<D> {
    /// Compiles a configuration (already validated, with `dim == D`).
    pub fn new(cfg: &RunConfig) -> Self {
        let m = &cfg.material;
        let derived = cfg.derived();
        let lengths = cfg.domain.lengths_of::<D>();
        let dt = cfg.numerics.dt;
        let sde_every = cfg.sde_every();
        let turbulence = cfg
            .turbulence
            .enabled
            .then(|| TurbulenceParams::new(&derived, m, !cfg.turbulence.dissipation_fluctuations));
        let h = sde_every as f64 * dt;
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
            drag: Drag::new(cfg.physics.drag, m),
            mean_velocity: derived.mean_velocity,
            turbulence,
            sde_every,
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
            multistep: multistep_setup(cfg, sde_every),
        }
    }

    /// Tracer step length h = sde_every * dt [s].
    pub fn tracer_h(&self) -> f64 {
        self.sde_every as f64 * self.dt
    }
}

/// The multistep constants of a validated configuration: its coarse step and
/// the cadences whose multiples are synchronised steps (see `multistep`).
fn multistep_setup(cfg: &RunConfig, sde_every: u64) -> Option<super::multistep::MultistepSetup> {
    if cfg.numerics.integrator.is_fixed() {
        return None;
    }
    let mut sync = vec![cfg.coarse_steps()];
    if cfg.turbulence.enabled {
        sync.push(sde_every);
    }
    // (A validated configuration's cadences resolve.)
    if let Ok(c) = cfg.cadences() {
        sync.extend([
            c.checkpoint_every,
            c.slice_window,
            c.frame_every,
            c.tracer_frame_every,
        ]);
        sync.extend(c.foxglove_every);
    }
    sync.retain(|&c| c > 0);
    sync.sort_unstable();
    sync.dedup();
    Some(super::multistep::MultistepSetup {
        coarse: cfg.coarse_steps(),
        levels: super::multistep::sub_levels(cfg.coarse_steps()),
        sync,
        reach_factor: 1.0,
        all_fine: [
            super::multistep::ALL_FINE_FRACTION,
            super::multistep::ALL_FINE_REACH_FRACTION,
        ],
    })
}
