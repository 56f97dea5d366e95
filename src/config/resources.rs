//! What a run will cost, estimated before it starts: memory against what
//! this machine has (a run that cannot fit is refused unless forced, rather
//! than aborting an hour in), and wall time (a warning above an hour).

use super::{Dim, RunConfig};
use crate::error::{num, ConfigError, OutOfRange};

/// Bytes per particle of a recorded run, measured with generous margins
/// (max RSS of `chanmix record` on paper-2d and paper-3d: about 310 and
/// 1,300 bytes per particle with its two tracers, checkpoint buffers and
/// the writer's queue included).
const BYTES_PER_PARTICLE: [(Dim, f64); 2] = [(Dim::Two, 600.0), (Dim::Three, 1_500.0)];
/// The process's own memory besides the particles [bytes].
const BASE_BYTES: f64 = 64e6;
/// Bytes per neighbour of a particle in the Verlet list: an entry is a
/// `[u32; 2]`, a pair across two blocks is listed in both, and a list's
/// vector may hold up to twice its length.
const BYTES_PER_NEIGHBOUR: f64 = 16.0;
/// Bytes per cell of the neighbour grid (its start and fill offsets, u32).
const BYTES_PER_CELL: f64 = 8.0;
/// Bytes per base-grid box of a recording: two species' u32 counts, in the
/// accumulator, the window's message, its encoding and the writer's queue.
const BYTES_PER_BOX: f64 = 32.0;
/// Copies of a tracer the pool holds at its peak (drawn, stored, encoded
/// into a checkpoint).
const TRACER_COPIES: f64 = 3.0;
/// A run estimated to take longer than this gets a warning [s].
const WARN_SECONDS: f64 = 3600.0;

/// Particle-steps per second of one thread, full model, per dimension: the
/// one speed that every estimate of time uses (a run's wall-time warning, a
/// study's dry run, its status and its report), so that two commands never
/// price the same work differently. It is this machine's measurement when
/// `chanmix bench` has cached one ([`Rate::cached`]), else [`Rate::nominal`].
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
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
    pub fn cache_path() -> Option<std::path::PathBuf> {
        use std::path::PathBuf;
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

    /// The rate for when nothing is cached and nothing may be measured (a
    /// report or a status must not start a benchmark): the one-thread
    /// full-model rates `chanmix bench` measured on the 2-core VM of
    /// BENCHMARKS.md ("Studies"), 2026-12-15.
    pub fn nominal() -> Rate {
        Rate {
            rate_2d: 3.5e7,
            rate_3d: 1.29e7,
            source: "nominal rate of BENCHMARKS.md (3.5e7 / 1.29e7 particle-steps/s per core, 2D / 3D); no measurement cached on this machine (run `chanmix bench`)".into(),
        }
    }

    /// The rate every estimate uses: the cached measurement, else nominal.
    pub fn current() -> Rate {
        Self::cached().unwrap_or_else(Self::nominal)
    }
}

/// The estimated cost of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cost {
    /// Particles in the box at steady state (or when pre-filled).
    pub particles: f64,
    /// Peak memory [bytes].
    pub bytes: f64,
    /// Wall time at [`Rate::current`] on the run's threads [s].
    pub seconds: f64,
    /// Of `bytes`, what the neighbour list and its cell grid take beyond
    /// the default skin's (they grow as (2 + numerics.skin)^D), so that
    /// whatever skin validation accepts is in the estimate.
    pub neighbour_bytes: f64,
}

/// This machine's available memory [bytes] (`MemAvailable` of
/// /proc/meminfo), if it can be read.
pub fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024.0)
}

fn gb(b: f64) -> String {
    format!("{:.1} GB", b / 1e9)
}

impl RunConfig {
    /// Cells of the neighbour grid: the box cut into cells at least the
    /// list cutoff (2 + skin) r wide along each axis, as `CellGrid::new`
    /// does (0 without contacts, which build no grid).
    pub fn neighbour_cells(&self) -> f64 {
        if !self.physics.contacts {
            return 0.0;
        }
        let cutoff = (2.0 + self.numerics.skin) * self.material.radius * (1.0 + 1e-9);
        self.domain
            .lengths()
            .iter()
            .map(|l| (l / cutoff).floor().max(1.0))
            .product()
    }

    /// Neighbours per particle within the list cutoff (2 + skin) r at the
    /// mean density: rho_v ((2 + skin) r / r)^D, since rho_v is the number
    /// density times a particle's measure (0 without contacts).
    pub fn neighbours_per_particle(&self) -> f64 {
        if !self.physics.contacts {
            return 0.0;
        }
        self.particles.volume_fraction * (2.0 + self.numerics.skin).powi(self.dim().n() as i32)
    }

    /// The memory of the parts that the measured bytes per particle do not
    /// cover, each with the field that sets it: the neighbour list and grid
    /// beyond the default skin's, the tracers beyond 2N and the recording's
    /// base grid.
    fn extra_bytes(&self) -> [(&'static str, f64); 3] {
        let n = self.expected_particles();
        let mut at_default = self.clone();
        // `BYTES_PER_PARTICLE` was measured at the default skin.
        at_default.numerics.skin = super::skin();
        let list = |c: &RunConfig| {
            n * c.neighbours_per_particle() * BYTES_PER_NEIGHBOUR
                + c.neighbour_cells() * BYTES_PER_CELL
        };
        let neighbours = (list(self) - list(&at_default)).max(0.0);
        let per_tracer = (1 + 2 * self.dim().n()) as f64 * 8.0 * TRACER_COPIES;
        let tracers = (self.pool_size() as f64 - 2.0 * n).max(0.0) * per_tracer;
        let boxes: f64 = self
            .record
            .grid
            .iter()
            .take(self.dim().n())
            .map(|&g| g as f64)
            .product();
        [
            ("numerics.skin", neighbours),
            ("turbulence.pool_size", tracers),
            ("record.grid", boxes * BYTES_PER_BOX),
        ]
    }

    /// The estimated cost of `steps` steps on `threads` threads.
    pub fn cost(&self, steps: u64, threads: usize) -> Cost {
        let d = self.dim();
        let pick = |t: &[(Dim, f64); 2]| t.iter().find(|(k, _)| *k == d).map_or(0.0, |x| x.1);
        let particles = self.expected_particles();
        let extra = self.extra_bytes();
        let bytes = BASE_BYTES
            + particles * pick(&BYTES_PER_PARTICLE)
            + extra.iter().map(|e| e.1).sum::<f64>();
        let rate = Rate::current().of(d) * threads.max(1) as f64 * self.integrator_speedup();
        Cost {
            particles,
            bytes,
            seconds: particles.max(1.0) * steps as f64 / rate,
            neighbour_bytes: extra[0].1,
        }
    }

    /// Refuses a run whose estimated memory exceeds what this machine has
    /// (unless `force`), and warns about one estimated to take over an hour.
    pub fn check_cost(
        &self,
        steps: u64,
        threads: usize,
        force: bool,
    ) -> Result<Vec<String>, ConfigError> {
        let c = self.cost(steps, threads);
        let mut warnings = Vec::new();
        if let Some(avail) = available_memory() {
            if c.bytes > avail {
                let what = format!(
                    "the run needs about {} for {:.3e} particles at rho_v = {}, this machine has {} available",
                    gb(c.bytes),
                    c.particles,
                    num(self.particles.volume_fraction),
                    gb(avail)
                );
                // The field to change: a part beyond the particles' own
                // memory if it is most of the estimate, else the box.
                let part = self.extra_bytes().into_iter().find(|p| p.1 > 0.5 * c.bytes);
                let err = match part {
                    Some(("numerics.skin", b)) => OutOfRange::new(
                        "numerics.skin",
                        num(self.numerics.skin),
                        format!(
                            "{what}, {} of it for the neighbour list at this skin ({:.3e} neighbours per particle): lower numerics.skin, or --force",
                            gb(b),
                            self.neighbours_per_particle()
                        ),
                    ),
                    Some(("turbulence.pool_size", b)) => OutOfRange::new(
                        "turbulence.pool_size",
                        self.pool_size(),
                        format!("{what}, {} of it for the tracers beyond 2N: lower turbulence.pool_size, or --force", gb(b)),
                    ),
                    Some((field, b)) => OutOfRange::new(
                        field,
                        format!("{:?}", self.record.grid),
                        format!("{what}, {} of it for the base grid's counts: use fewer boxes, or --force", gb(b)),
                    ),
                    None => OutOfRange::new(
                        "domain",
                        self.lengths_text(),
                        format!("{what}: use a smaller box, or --force"),
                    ),
                };
                if !force {
                    return Err(err.into());
                }
                warnings.push(format!("warning: {what}; continuing because of --force"));
            }
        }
        if c.seconds > WARN_SECONDS {
            warnings.push(format!(
                "warning: estimated wall time {:.1} h ({:.3e} particles x {steps} steps at ~{:.1e} particle-steps/s on {threads} thread(s)); record with --max-wall to stop it resumably",
                c.seconds / 3600.0,
                c.particles,
                c.particles * steps as f64 / c.seconds.max(1e-30),
            ));
        }
        Ok(warnings)
    }
}
