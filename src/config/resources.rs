//! What a run will cost, estimated before it starts: memory against what
//! this machine has (a run that cannot fit is refused unless forced, rather
//! than aborting an hour in), and wall time (a warning above an hour).

use super::{ConfigError, Dim, RunConfig};
use crate::error::OutOfRange;

/// Bytes per particle of a recorded run, measured with generous margins
/// (max RSS of `chanmix record` on paper-2d and paper-3d: about 310 and
/// 1,300 bytes per particle with its two tracers, checkpoint buffers and
/// the writer's queue included).
const BYTES_PER_PARTICLE: [(Dim, f64); 2] = [(Dim::Two, 600.0), (Dim::Three, 1_500.0)];
/// The process's own memory besides the particles [bytes].
const BASE_BYTES: f64 = 64e6;
/// Particle-steps per second of one thread, from BENCHMARKS.md (full model),
/// for the wall-time estimate only.
const RATE_PER_THREAD: [(Dim, f64); 2] = [(Dim::Two, 3.0e7), (Dim::Three, 1.2e7)];
/// A run estimated to take longer than this gets a warning [s].
const WARN_SECONDS: f64 = 3600.0;

/// The estimated cost of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cost {
    /// Particles in the box at steady state (or when pre-filled).
    pub particles: f64,
    /// Peak memory [bytes].
    pub bytes: f64,
    /// Wall time at the nominal speed [s].
    pub seconds: f64,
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
    /// The estimated cost of `steps` steps on `threads` threads.
    pub fn cost(&self, steps: u64, threads: usize) -> Cost {
        let d = self.dim();
        let pick = |t: &[(Dim, f64); 2]| t.iter().find(|(k, _)| *k == d).map_or(0.0, |x| x.1);
        let particles = self.expected_particles();
        let bytes = BASE_BYTES + particles * pick(&BYTES_PER_PARTICLE);
        let rate = pick(&RATE_PER_THREAD) * threads.max(1) as f64;
        Cost {
            particles,
            bytes,
            seconds: particles.max(1.0) * steps as f64 / rate,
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
                let lengths = self
                    .domain
                    .lengths()
                    .iter()
                    .map(|l| l.to_string())
                    .collect::<Vec<_>>()
                    .join(" x ");
                let what = format!(
                    "the run needs about {} for {:.3e} particles at rho_v = {}, this machine has {} available",
                    gb(c.bytes),
                    c.particles,
                    self.particles.volume_fraction,
                    gb(avail)
                );
                if !force {
                    return Err(OutOfRange::new(
                        "domain",
                        format!("{lengths} m"),
                        format!("{what}: use a smaller box, or --force"),
                    )
                    .into());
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
