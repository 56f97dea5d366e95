//! `chanmix bench`: particle-steps per second on paper-2d and paper-3d at
//! rho_v = 0.2, R = 300, for the full model and for contacts only (no drag,
//! no tracers, velocities <u_s> + N(0, sigma_u^2) per component so that
//! contacts happen), on 1 and 2 threads. Prints a table and one
//! machine-readable line per case.

use crate::config::RunConfig;
use crate::math::Vector;
use crate::rng::{Purpose, Stream};
use crate::sim::{Setup, Simulation};
use anyhow::Result;
use clap::Args;
use std::time::Instant;

/// Options of `chanmix bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Timed steps per case (after 200 warm-up steps).
    #[arg(long, default_value_t = 2000)]
    pub steps: u64,
    /// Thread counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub threads: Vec<usize>,
    /// Cases to run (paper-2d-full, paper-2d-contacts, paper-3d-full, paper-3d-contacts).
    #[arg(long, value_delimiter = ',')]
    pub cases: Vec<String>,
    /// Reynolds number.
    #[arg(long, default_value_t = 300.0)]
    pub reynolds: f64,
}

/// One measured case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct BenchResult {
    /// Case name.
    pub case: String,
    /// Threads.
    pub threads: usize,
    /// Mean particle count over the timed steps.
    pub particles: f64,
    /// Timed steps.
    pub steps: u64,
    /// Wall time [s].
    pub seconds: f64,
    /// Particle-steps per second.
    pub particle_steps_per_s: f64,
    /// Neighbour-list rebuilds during the timed steps.
    pub rebuilds: u64,
}

fn case_config(name: &str, reynolds: f64) -> Result<RunConfig> {
    let (preset, contacts_only) = match name {
        "paper-2d-full" => ("paper-2d", false),
        "paper-2d-contacts" => ("paper-2d", true),
        "paper-3d-full" => ("paper-3d", false),
        "paper-3d-contacts" => ("paper-3d", true),
        other => anyhow::bail!("unknown bench case '{other}'"),
    };
    let mut set = vec![
        format!("turbulence.reynolds={reynolds}"),
        "particles.volume_fraction=0.2".to_string(),
        "particles.initial=\"filled\"".to_string(),
    ];
    if contacts_only {
        set.push("turbulence.enabled=false".into());
        set.push("physics.drag=\"none\"".into());
    }
    let cfg = RunConfig::preset(preset, &set)?;
    cfg.validate(false)?;
    Ok(cfg)
}

fn measure<const D: usize>(
    cfg: &RunConfig,
    contacts_only: bool,
    steps: u64,
) -> Result<(f64, f64, u64)> {
    let mut setup = Setup::<D>::new(cfg);
    // The pool starts in its stationary law; the benchmark skips the burn-in.
    setup.burn_in_steps = 0;
    let sim = Simulation::<D>::with_setup(cfg, setup)?;
    // Velocities of a developed flow, so that the neighbour list ages as it
    // does in a real run: contacts only, <u_s> + N(0, sigma_u^2) per
    // component; full model, each particle on its streamline <u_s> + u_t.
    let setup = sim.setup.clone();
    let mut st = sim.into_state();
    let su = setup.derived.sigma_u2.sqrt();
    for k in 0..st.particles.len() {
        let v = &mut st.particles.vel[k];
        if contacts_only {
            let mut r = Stream::new(setup.seed, Purpose::BenchVelocity, k as u64, 0);
            let mut dv = Vector::<D>::zeros();
            for d in 0..D {
                dv[d] = su * r.normal();
            }
            *v += dv;
        } else {
            *v += st.tracers.vel[st.particles.tracer[k] as usize];
        }
    }
    let mut sim = Simulation::from_state(setup, st);
    sim.initialize_forces();
    sim.run(200)?;
    let r0 = sim.rebuilds();
    let mut count = 0.0;
    let t0 = Instant::now();
    for _ in 0..steps {
        sim.step()?;
        count += sim.particle_count() as f64;
    }
    let secs = t0.elapsed().as_secs_f64();
    Ok((count, secs, sim.rebuilds() - r0))
}

/// Runs the benchmark cases.
pub fn bench(a: &BenchArgs) -> Result<Vec<BenchResult>> {
    let all = [
        "paper-2d-full",
        "paper-2d-contacts",
        "paper-3d-full",
        "paper-3d-contacts",
    ];
    let cases: Vec<String> = if a.cases.is_empty() {
        all.iter().map(|s| s.to_string()).collect()
    } else {
        a.cases.clone()
    };
    let mut out = Vec::new();
    for case in &cases {
        let cfg = case_config(case, a.reynolds)?;
        let contacts_only = case.ends_with("contacts");
        for &t in &a.threads {
            let pool = super::thread_pool(Some(t))?;
            let (ps, secs, rebuilds) = pool.install(|| match cfg.dim {
                2 => measure::<2>(&cfg, contacts_only, a.steps),
                _ => measure::<3>(&cfg, contacts_only, a.steps),
            })?;
            let r = BenchResult {
                case: case.clone(),
                threads: t,
                particles: ps / a.steps as f64,
                steps: a.steps,
                seconds: secs,
                particle_steps_per_s: ps / secs,
                rebuilds,
            };
            eprintln!(
                "  {:<18} threads={} N={:.0} {:.3e} particle-steps/s",
                r.case, r.threads, r.particles, r.particle_steps_per_s
            );
            out.push(r);
        }
    }
    Ok(out)
}

/// Runs `chanmix bench`.
pub fn run(a: BenchArgs) -> Result<()> {
    eprintln!(
        "chanmix bench: R = {}, rho_v = 0.2, dt = 1e-7 s, {} timed steps per case",
        a.reynolds, a.steps
    );
    let results = bench(&a)?;
    println!("| case | threads | N | steps | seconds | particle-steps/s | rebuilds |");
    println!("|---|---|---|---|---|---|---|");
    for r in &results {
        println!(
            "| {} | {} | {:.0} | {} | {:.3} | {:.3e} | {} |",
            r.case, r.threads, r.particles, r.steps, r.seconds, r.particle_steps_per_s, r.rebuilds
        );
    }
    for r in &results {
        println!(
            "bench case={} threads={} particle_steps_per_s={:.4e}",
            r.case, r.threads, r.particle_steps_per_s
        );
    }
    Ok(())
}
