//! `chanmix run`: simulate with a progress bar, then print the diagnostics
//! and the state hash.

use super::{thread_pool, ConfigArgs};
use crate::config::RunConfig;
use crate::error::OutOfRange;
use crate::sim::{AnySim, Diagnostics};
use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use std::time::Instant;

/// What to run: the configuration, for how long, on how many threads.
#[derive(Args, Debug, Clone, Default)]
pub struct RunSpec {
    /// Configuration source and overrides.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Number of DEM steps.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, conflicts_with = "until")]
    pub steps: Option<u64>,
    /// Simulated time to reach [s] (default: one transit L_x/<u_s>).
    #[arg(long, allow_hyphen_values = true)]
    pub until: Option<f64>,
    /// Worker threads (default: all cores). Results do not depend on it.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Options of `chanmix run`.
#[derive(Args, Debug, Clone, Default)]
pub struct RunArgs {
    /// Configuration, length, threads.
    #[command(flatten)]
    pub run: RunSpec,
    /// Output format of the final diagnostics.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    pub format: String,
}

/// Number of steps requested by --steps / --until (default one transit).
pub fn steps_for(cfg: &RunConfig, steps: Option<u64>, until: Option<f64>) -> Result<u64> {
    match (steps, until) {
        (Some(n), _) => Ok(n),
        (None, Some(t)) => {
            if !(t.is_finite() && t >= 0.0) {
                return Err(OutOfRange::new("--until", t, "must be a finite time >= 0 s").into());
            }
            Ok((t / cfg.numerics.dt).round() as u64)
        }
        (None, None) => Ok(cfg.transit_steps()),
    }
}

/// A progress bar over `n` steps (hidden when quiet or not a terminal).
pub fn progress(n: u64, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(n);
    pb.set_style(
        ProgressStyle::with_template(&format!(
            "{what} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} steps ({{per_sec}}, ETA {{eta}})"
        ))
        .expect("valid template"),
    );
    pb
}

/// The result of a finished run.
pub struct Outcome {
    /// Final diagnostics.
    pub diagnostics: Diagnostics,
    /// Wall time [s].
    pub seconds: f64,
    /// Steps run.
    pub steps: u64,
    /// What the multistep integrator did (`None` for the fixed step).
    pub multistep: Option<crate::sim::MultistepStats>,
}

/// Runs `cfg` for `n` steps.
pub fn simulate(cfg: &RunConfig, n: u64, pb: &ProgressBar) -> Result<Outcome> {
    let mut sim = AnySim::new(cfg)?;
    let t0 = Instant::now();
    let chunk = 1000u64;
    let mut done = 0;
    while done < n {
        let k = chunk.min(n - done);
        sim.run(k)?;
        done += k;
        pb.set_position(done);
    }
    pb.finish_and_clear();
    let seconds = t0.elapsed().as_secs_f64();
    let ms = (!cfg.numerics.integrator.is_fixed()).then(|| sim.multistep_stats());
    Ok(Outcome {
        diagnostics: sim.diagnostics(),
        seconds,
        steps: n,
        multistep: ms,
    })
}

/// Prints diagnostics in text form.
pub fn print_diagnostics(d: &Diagnostics, radius: f64) {
    let c = &d.counters;
    println!("step                  {}", d.step);
    println!("time                  {:.6e} s", d.time);
    println!(
        "particles             {} (species 1: {}, species 2: {})",
        d.species[0] + d.species[1],
        d.species[0],
        d.species[1]
    );
    println!("inserted              {}", c.inserted);
    println!("removed               {}", c.removed);
    println!("wall hits             {}", c.wall_hits);
    println!("insertion failures    {}", c.insert_failures);
    println!("contacts now          {}", c.contacts_now);
    println!("contact pair-steps    {}", c.contact_pair_steps);
    println!(
        "max overlap           {:.4e} m ({:.4} r)",
        c.overlap_max(),
        c.overlap_max() / radius
    );
    println!(
        "mean overlap          {:.4e} m ({:.4} r)",
        c.overlap_mean(),
        c.overlap_mean() / radius
    );
    println!("kinetic energy        {:.6e} J", d.kinetic_energy);
    println!("state_hash={}", d.state_hash);
}

/// Runs `chanmix run`.
pub fn run(a: RunArgs) -> Result<()> {
    let cfg = a.run.config.load()?;
    let n = steps_for(&cfg, a.run.steps, a.run.until)?;
    let pool = thread_pool(a.run.threads)?;
    for w in cfg.check_cost(n, pool.current_num_threads(), a.run.config.force)? {
        eprintln!("{w}");
    }
    let pb = progress(n, a.run.quiet, "run");
    let out = pool.install(|| simulate(&cfg, n, &pb))?;
    if a.format == "json" {
        println!("{}", serde_json::to_string_pretty(&out.diagnostics)?);
        return Ok(());
    }
    let np = (out.diagnostics.species[0] + out.diagnostics.species[1]) as f64;
    eprintln!(
        "{} steps in {:.2} s ({:.3e} steps/s, ~{:.3e} particle-steps/s at the final N)",
        out.steps,
        out.seconds,
        out.steps as f64 / out.seconds,
        out.steps as f64 * np / out.seconds
    );
    if let Some(m) = &out.multistep {
        eprintln!(
            "multistep: {} coarse steps of up to {} steps ({} of them with the fixed step, {} at a shorter step); within reach of a contact at a coarse step's start {:.2} % of the particles ({:.2} % for a wall, the outlet or a fast reach); {} promoted, {} woken; particle-steps on dt {:.2} % of the fixed step's",
            m.coarse_steps,
            cfg.coarse_steps(),
            m.all_fine,
            m.shortened,
            100.0 * m.fine_fraction(),
            100.0 * m.fine_for_boundary as f64 / (m.particles as f64).max(1.0),
            m.promoted,
            m.woken,
            100.0 * m.fine_work_fraction()
        );
    }
    print_diagnostics(&out.diagnostics, cfg.material.radius);
    Ok(())
}
