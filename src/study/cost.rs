//! What a point costs: particle-steps, and core-seconds at this machine's
//! measured speed (`chanmix bench`'s one-thread full-model rate, kept in a
//! small cache file so that every estimate uses the same measurement).

use super::spec::Point;
use serde::Serialize;

pub use crate::config::Rate;

/// The estimated cost of one point.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct PointCost {
    /// Steps.
    pub steps: u64,
    /// Particles at steady state.
    pub particles: f64,
    /// Particle-steps (the fill of an empty channel counted).
    pub particle_steps: f64,
    /// Core-seconds at the rate.
    pub core_seconds: f64,
}

/// The cost of `p` at `rate` (the fixed step's), times its integrator's
/// measured speed-up.
pub fn point_cost(p: &Point, rate: &Rate) -> PointCost {
    let ps = p.particle_steps();
    PointCost {
        steps: p.target,
        particles: p.cfg.expected_particles(),
        particle_steps: ps,
        core_seconds: ps / (rate.of(p.cfg.dim()) * p.cfg.integrator_speedup()),
    }
}

/// A duration for tables: `42 s`, `12.5 min`, `3.2 h`, `4.1 d`.
pub fn human_seconds(s: f64) -> String {
    if s < 120.0 {
        format!("{s:.0} s")
    } else if s < 7200.0 {
        format!("{:.1} min", s / 60.0)
    } else if s < 2.0 * 86400.0 {
        format!("{:.1} h", s / 3600.0)
    } else {
        format!("{:.1} d", s / 86400.0)
    }
}
