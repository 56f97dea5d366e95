//! What a point costs: particle-steps, and core-seconds at this machine's
//! measured speed (`chanmix bench`'s one-thread full-model rate, kept in a
//! small cache file so that every estimate uses the same measurement).

use super::spec::Point;
use crate::config::Dim;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Particle-steps per second of one thread, full model, per dimension.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Rate {
    /// paper-2d (R = 300, rho_v = 0.2).
    pub rate_2d: f64,
    /// paper-3d (R = 300, rho_v = 0.2).
    pub rate_3d: f64,
    /// Where the numbers come from, e.g. `chanmix bench on host, 2026-12-15`.
    pub source: String,
}

impl Rate {
    /// The rate of a dimension.
    pub fn of(&self, d: Dim) -> f64 {
        match d {
            Dim::Two => self.rate_2d,
            Dim::Three => self.rate_3d,
        }
    }

    /// The cache file: `$CHANMIX_RATE_FILE`, else
    /// `$XDG_CACHE_HOME/chanmix/rate.json` (`~/.cache/...`).
    pub fn cache_path() -> Option<PathBuf> {
        if let Some(p) = std::env::var_os("CHANMIX_RATE_FILE") {
            return Some(PathBuf::from(p));
        }
        let base = std::env::var_os("XDG_CACHE_HOME")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))?;
        Some(base.join("chanmix").join("rate.json"))
    }

    /// The cached measurement, if there is a readable one with both rates.
    pub fn cached() -> Option<Rate> {
        let text = std::fs::read_to_string(Self::cache_path()?).ok()?;
        let r: Rate = serde_json::from_str(&text).ok()?;
        (r.rate_2d > 0.0 && r.rate_3d > 0.0 && r.rate_2d.is_finite() && r.rate_3d.is_finite())
            .then_some(r)
    }

    /// A nominal rate for when nothing is cached and nothing may be
    /// measured (a report must not start a benchmark): the one-thread
    /// full-model rates of BENCHMARKS.md, issue 10, on a 2-vCPU VM.
    pub fn nominal() -> Rate {
        Rate {
            rate_2d: 5.0e7,
            rate_3d: 1.6e7,
            source: "nominal rate of BENCHMARKS.md (5.0e7 / 1.6e7 particle-steps/s per core, 2D / 3D); no measurement cached on this machine".into(),
        }
    }

    /// Saves the measurement into the cache (best effort: a read-only home
    /// only costs a new measurement next time).
    pub fn save(&self) -> Option<PathBuf> {
        let p = Self::cache_path()?;
        std::fs::create_dir_all(p.parent()?).ok()?;
        let tmp = p.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(self).ok()?).ok()?;
        std::fs::rename(&tmp, &p).ok()?;
        Some(p)
    }
}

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

/// The cost of `p` at `rate`.
pub fn point_cost(p: &Point, rate: &Rate) -> PointCost {
    let ps = p.particle_steps();
    PointCost {
        steps: p.target,
        particles: p.cfg.expected_particles(),
        particle_steps: ps,
        core_seconds: ps / rate.of(p.cfg.dim()),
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
