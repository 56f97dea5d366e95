//! `chanmix bench`: particle-steps per second on paper-2d and paper-3d at
//! rho_v = 0.2, R = 300, for the full model and for contacts only (no drag,
//! no tracers, velocities <u_s> + N(0, sigma_u^2) per component so that
//! contacts happen), on 1 and 2 threads. Prints a table and one
//! machine-readable line per case.

use crate::bench::{
    bench, case_config, measure, prepare, rate_of, save_rate, sort_by_x, BenchOptions,
};
use crate::config::RunConfig;
use anyhow::Result;
use clap::Args;
use std::time::Instant;

/// Options of `chanmix bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Timed steps per case (after 200 warm-up steps).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, default_value_t = 2000)]
    pub steps: u64,
    /// Runs per case and thread count (thread counts interleaved); the
    /// fastest is reported, which filters out slow spells of a shared machine.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize, default_value_t = 3)]
    pub repeats: usize,
    /// Thread counts to measure.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize, value_delimiter = ',', default_value = "1,2")]
    pub threads: Vec<usize>,
    /// Cases to run (paper-2d-full, paper-2d-contacts, paper-3d-full, paper-3d-contacts).
    #[arg(long, value_delimiter = ',')]
    pub cases: Vec<String>,
    /// Reynolds number.
    #[arg(long, allow_hyphen_values = true, default_value_t = 300.0)]
    pub reynolds: f64,
    /// Extra config overrides for every case, e.g. `--set numerics.skin=0.6`
    /// (speed knobs only make sense here: the cases fix the physics).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Instead of the cases: the cost of recording. Runs PRESET twice side
    /// by side on one thread, unrecorded and recorded (to a temporary
    /// file, at the preset's cadence), alternating blocks of 10000 steps so
    /// that a slow spell of a shared machine hits both alike.
    #[arg(long, value_name = "PRESET", num_args = 0..=1, default_missing_value = "quick-2d")]
    pub record_overhead: Option<String>,
    /// Instead of the cases: cost per particle-step against N. Runs the
    /// paper-2d and paper-3d contacts cases with the box stretched in x to
    /// hold N = 10^3 ... 10^6 particles (`--scaling-n` to choose), each for
    /// about 5e7 particle-steps on `--threads`' first entry, and prints
    /// particle-steps/s and the memory per particle (resident-set growth).
    #[arg(long)]
    pub scaling: bool,
    /// The N of --scaling.
    #[arg(long, value_delimiter = ',', value_parser = super::count, default_value = "1000,3000,10000,30000,100000,300000,1000000")]
    pub scaling_n: Vec<u64>,
    /// Renumber the prepared box's particles in order of x (as the inflow
    /// of a real run leaves them: ids follow entry time, hence x), instead
    /// of the random order of a pre-filled box. A benchmark state only.
    #[arg(long)]
    pub sort_x: bool,
    /// Instead of the cases: this machine's memory roof, a streaming copy
    /// (read + write) of a buffer far larger than the caches, and of one
    /// that fits in them, best of 5, in GB/s.
    #[arg(long)]
    pub roof: bool,
    /// Instead of the cases: the fixed step against the multistep
    /// integrator in the flow of a recording (a study point's run.mcap),
    /// from its last checkpoint or `--from-step`, in turn, `--repeats`
    /// rounds: the speed-up in the developed flow, which the pre-filled
    /// cases do not reproduce. `--set` applies to both.
    #[arg(long, value_name = "REC")]
    pub from: Option<std::path::PathBuf>,
    /// The checkpoint step of `--from` to start at (default: its last).
    #[arg(long, value_name = "STEP", requires = "from")]
    pub from_step: Option<u64>,
    /// Steps of each run of --record-overhead.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, default_value_t = 300_000)]
    pub record_steps: u64,
}

fn overhead(cfg: &RunConfig, steps: u64) -> Result<(f64, f64, Vec<f64>)> {
    use crate::record::observer::Observer;
    use crate::record::run_meta;
    use crate::record::writer::{Background, Recorder, SyncFile};
    use crate::sim::AnySim;
    let path = std::env::temp_dir().join(format!("chanmix-bench-{}.mcap", std::process::id()));
    let file = std::fs::File::create(&path)?;
    let rec = Recorder::create(SyncFile::new(file), &run_meta(cfg, steps)?, &cfg.to_toml())?;
    let mut rec = Background::spawn(rec)?;
    let mut plain = AnySim::new(cfg)?;
    let mut recorded = AnySim::new(cfg)?;
    let mut obs = Observer::of(cfg)?;
    for m in obs.observe(&mut recorded, true, steps == 0) {
        rec.write(m)?;
    }
    let block = 10_000u64;
    let (mut t_plain, mut t_rec) = (0.0, 0.0);
    let mut ratios = Vec::new();
    while plain.step_index() < steps {
        let until = (plain.step_index() + block).min(steps);
        let t0 = Instant::now();
        while plain.step_index() < until {
            plain.step()?;
        }
        let a = t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        while recorded.step_index() < until {
            recorded.step()?;
            let s = recorded.step_index();
            for m in obs.observe(&mut recorded, false, s == steps) {
                rec.write(m)?;
            }
        }
        let b = t0.elapsed().as_secs_f64();
        t_plain += a;
        t_rec += b;
        ratios.push(b / a);
    }
    let t0 = Instant::now();
    rec.finish()?;
    t_rec += t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    if plain.state_hash() != recorded.state_hash() {
        anyhow::bail!("the recorded run diverged from the unrecorded one (a recorder bug)");
    }
    Ok((t_plain, t_rec, ratios))
}

fn record_overhead(preset: &str, steps: u64) -> Result<()> {
    let cfg = RunConfig::preset(preset, &[])?;
    cfg.validate(false)?;
    eprintln!(
        "chanmix bench --record-overhead: preset {preset}, {steps} steps unrecorded and recorded, alternating blocks of 10000 steps, 1 thread"
    );
    let pool = super::thread_pool(Some(1))?;
    let (a, b, mut r) = pool.install(|| overhead(&cfg, steps))?;
    r.sort_by(f64::total_cmp);
    let median = if r.is_empty() { 1.0 } else { r[r.len() / 2] };
    println!("| run | seconds |\n|---|---|\n| unrecorded | {a:.3} |\n| recorded (incl. final flush) | {b:.3} |");
    println!(
        "bench case=record-overhead-{preset} threads=1 unrecorded_s={a:.4} recorded_s={b:.4} overhead_pct={:.2} median_block_overhead_pct={:.2}",
        100.0 * (b / a - 1.0),
        100.0 * (median - 1.0)
    );
    Ok(())
}

/// Resident set size of this process [bytes] (`/proc/self/statm`).
fn rss() -> f64 {
    let page = 4096.0;
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|t| t.split_whitespace().nth(1)?.parse::<f64>().ok())
        .map_or(0.0, |p| p * page)
}

/// One scaling point: (particles, particle-steps/s, bytes per particle,
/// neighbour-list rebuilds per 100 steps).
fn scaling_point<const D: usize>(
    cfg: &RunConfig,
    target_ps: f64,
    sort_x: bool,
) -> Result<(f64, f64, f64, f64)> {
    // SAFETY: malloc_trim only returns free memory to the system.
    unsafe {
        libc::malloc_trim(0);
    }
    let before = rss();
    let (setup, mut state) = prepare::<D>(cfg, true)?;
    if sort_x {
        sort_by_x(&mut state);
    }
    let n = state.particles.len().max(1) as f64;
    let steps = ((target_ps / n).ceil() as u64).clamp(20, 20_000);
    let (ps, secs, rebuilds, ..) = measure::<D>(&setup, &state, steps)?;
    let bytes = (rss() - before).max(0.0) / n;
    Ok((
        ps / steps as f64,
        ps / secs,
        bytes,
        100.0 * rebuilds as f64 / steps as f64,
    ))
}

/// `chanmix bench --scaling`.
fn scaling(a: &BenchArgs) -> Result<()> {
    let threads = a.threads.first().copied().unwrap_or(1);
    let pool = super::thread_pool(Some(threads))?;
    eprintln!(
        "chanmix bench --scaling: contacts only, R = {}, rho_v = 0.2, the paper's cross-sections stretched in x, {threads} thread(s), best of {}",
        a.reynolds,
        a.repeats.max(1)
    );
    println!("| geometry | N | L_x [m] | particle-steps/s | ns per particle-step | bytes per particle | rebuilds per 100 steps |");
    println!("|---|---|---|---|---|---|---|");
    let mut lines = Vec::new();
    for (preset, d) in [("paper-2d", 2usize), ("paper-3d", 3)] {
        let mut rates = Vec::new();
        for &n in &a.scaling_n {
            let base = case_config(&format!("{preset}-contacts"), a.reynolds, &a.set)?;
            let per = base.expected_particles() / base.domain.lx;
            let lx = n as f64 / per;
            let mut set = a.set.clone();
            set.push(format!("domain.lx={lx:e}"));
            let cfg = match case_config(&format!("{preset}-contacts"), a.reynolds, &set) {
                Ok(c) => c,
                Err(e) => {
                    eprintln!("  {preset} N={n}: skipped ({e})");
                    continue;
                }
            };
            let mut best: (f64, f64, f64, f64) = (0.0, 0.0, 0.0, 0.0);
            for _ in 0..a.repeats.max(1) {
                let r = pool.install(
                    || crate::with_dim!(cfg.dim(), D => scaling_point::<D>(&cfg, 5e7, a.sort_x)),
                )?;
                if r.1 > best.1 {
                    best = (
                        r.0,
                        r.1,
                        if best.2 > 0.0 { best.2.min(r.2) } else { r.2 },
                        r.3,
                    );
                }
            }
            let (np, rate, bytes, rebuilds) = best;
            eprintln!("  {preset} N={np:.0}: {rate:.3e} particle-steps/s");
            println!(
                "| {preset} | {np:.0} | {lx:.4} | {rate:.3e} | {:.1} | {bytes:.0} | {rebuilds:.1} |",
                1e9 / rate
            );
            lines.push(format!(
                "bench case=scaling-{preset} n={np:.0} threads={threads} particle_steps_per_s={rate:.4e} bytes_per_particle={bytes:.0}"
            ));
            rates.push(rate);
        }
        let (lo, hi) = rates
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &r| (l.min(r), h.max(r)));
        lines.push(format!(
            "bench case=scaling-{preset} dim={d} fastest_over_slowest={:.3}",
            hi / lo
        ));
    }
    for l in lines {
        println!("{l}");
    }
    Ok(())
}

/// `chanmix bench --roof`: streaming-copy bandwidth (bytes read + written).
fn roof() -> Result<()> {
    let mut out = Vec::new();
    for (what, bytes) in [("memory (1 GiB)", 1usize << 30), ("cache (1 MiB)", 1 << 20)] {
        let n = bytes / 8;
        let src: Vec<f64> = (0..n).map(|k| k as f64).collect();
        let mut dst = vec![0.0f64; n];
        let reps = ((1usize << 31) / bytes).max(1);
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t0 = Instant::now();
            for _ in 0..reps {
                dst.copy_from_slice(&src);
                std::hint::black_box(&mut dst);
            }
            best = best.min(t0.elapsed().as_secs_f64() / reps as f64);
        }
        let gbs = 2.0 * bytes as f64 / best / 1e9;
        println!("| streaming copy, {what} | {gbs:.1} GB/s |");
        out.push(format!(
            "bench case=roof-{} gb_per_s={gbs:.2}",
            if bytes > 1 << 24 { "memory" } else { "cache" }
        ));
    }
    for l in out {
        println!("{l}");
    }
    Ok(())
}

/// Runs `chanmix bench`.
pub fn run(a: BenchArgs) -> Result<()> {
    if let Some(p) = &a.record_overhead {
        return record_overhead(p, a.record_steps);
    }
    if a.scaling {
        return scaling(&a);
    }
    if a.roof {
        return roof();
    }
    if let Some(rec) = &a.from {
        return integrators(&a, rec);
    }
    eprintln!(
        "chanmix bench: R = {}, rho_v = 0.2, dt = 1e-7 s, {} timed steps per run, best of {}",
        a.reynolds,
        a.steps,
        a.repeats.max(1)
    );
    let opts = BenchOptions {
        steps: a.steps,
        repeats: a.repeats,
        threads: a.threads.clone(),
        cases: a.cases.clone(),
        reynolds: a.reynolds,
        set: a.set.clone(),
        sort_x: a.sort_x,
    };
    let repeats = a.repeats.max(1);
    let results = bench(&opts, |r, rep| {
        eprintln!(
            "  {:<18} threads={} N={:.0} {:.3e} particle-steps/s (run {rep} of {repeats})",
            r.case, r.threads, r.particles, r.particle_steps_per_s
        )
    })?;
    println!(
        "| case | threads | N | steps | seconds | particle-steps/s | rebuilds | contacts per particle | candidate pairs per particle | tracers | drift | inflow | rebuild | forces |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &results {
        let p = &r.phases;
        let pct = |x: f64| format!("{:.0} %", 100.0 * x / r.seconds);
        println!(
            "| {} | {} | {:.0} | {} | {:.3} | {:.3e} | {} | {:.3} | {:.2} | {} | {} | {} | {} | {} |",
            r.case,
            r.threads,
            r.particles,
            r.steps,
            r.seconds,
            r.particle_steps_per_s,
            r.rebuilds,
            r.contacts_per_particle,
            r.candidates_per_particle,
            pct(p.tracers),
            pct(p.drift),
            pct(p.inflow),
            pct(p.rebuild),
            pct(p.forces)
        );
    }
    multistep_table(&results);
    for r in &results {
        println!(
            "bench case={} threads={} particle_steps_per_s={:.4e}",
            r.case, r.threads, r.particle_steps_per_s
        );
    }
    if a.reynolds == 300.0 && a.set.is_empty() {
        if let Some(rate) = rate_of(&results) {
            if let Some(p) = save_rate(&rate) {
                eprintln!(
                    "saved the one-thread full-model rates into {} (every cost estimate uses them)",
                    p.display()
                );
            }
        }
    }
    Ok(())
}

/// What the multistep integrator did in each run that used it.
fn multistep_table(results: &[crate::bench::BenchResult]) {
    if results.iter().any(|r| r.multistep.is_some()) {
        println!("\n| case | threads | coarse steps (with the fixed step, shortened) | within reach of a contact at a coarse step's start | of which for a wall, the outlet or a fast reach | promoted per coarse step | woken per coarse step | sub-level classifications (of the fixed step's particle-steps) | particle-steps on dt (of the fixed step's) |");
        println!("|---|---|---|---|---|---|---|---|---|");
        for r in results {
            if let Some(m) = &r.multistep {
                let per = |x: u64| x as f64 / (m.particles as f64).max(1.0);
                let coarse = (m.coarse_steps as f64).max(1.0);
                println!(
                    "| {} | {} | {} ({}, {}) | {:.2} % | {:.2} % | {:.1} | {:.1} | {:.2} % | {:.2} % |",
                    r.case,
                    r.threads,
                    m.coarse_steps,
                    m.all_fine,
                    m.shortened,
                    100.0 * m.fine_fraction(),
                    100.0 * per(m.fine_for_boundary),
                    m.promoted as f64 / coarse,
                    m.woken as f64 / coarse,
                    100.0 * m.classified as f64 * coarse
                        / (m.particles as f64 * m.steps as f64).max(1.0),
                    100.0 * m.fine_work_fraction()
                );
            }
        }
    }
}

/// `bench --from`: the integrators in a recorded flow, pairs in turn.
fn integrators(a: &BenchArgs, rec: &std::path::Path) -> Result<()> {
    let opts = BenchOptions {
        steps: a.steps,
        repeats: a.repeats,
        threads: a.threads.clone(),
        cases: Vec::new(),
        reynolds: a.reynolds,
        set: a.set.clone(),
        sort_x: false,
    };
    let rounds = a.repeats.max(1);
    eprintln!(
        "chanmix bench --from {}: the fixed step and the multistep integrator in turn, {} timed steps each, {rounds} round(s)",
        rec.display(),
        a.steps
    );
    let (info, runs) = crate::bench::integrators_from(rec, a.from_step, &opts, |r, rep| {
        eprintln!(
            "  {:<10} threads={} N={:.0} {:.3e} particle-steps/s (round {rep} of {rounds})",
            r.case, r.threads, r.particles, r.particle_steps_per_s
        )
    })?;
    let c = &info.cfg;
    println!(
        "{}D, R_lambda = {}, rho_v = {}, from the checkpoint at step {} (t = {:.4e} s, {:.2} transits, {} particles)\n",
        c.dim().n(),
        c.turbulence.reynolds,
        c.particles.volume_fraction,
        info.step,
        info.time,
        info.time / c.transit_time(),
        info.particles
    );
    println!("| round | threads | fixed [particle-steps/s] | multistep [particle-steps/s] | multistep / fixed |");
    println!("|---|---|---|---|---|");
    for (k, pair) in runs.chunks(2).enumerate() {
        if let [f, m] = pair {
            println!(
                "| {} | {} | {:.3e} | {:.3e} | {:.2} |",
                k / a.threads.len().max(1) + 1,
                f.threads,
                f.particle_steps_per_s,
                m.particle_steps_per_s,
                m.particle_steps_per_s / f.particle_steps_per_s
            );
        }
    }
    multistep_table(&runs);
    for r in &runs {
        println!(
            "bench integrator={} threads={} particle_steps_per_s={:.4e}",
            r.case, r.threads, r.particle_steps_per_s
        );
    }
    Ok(())
}
