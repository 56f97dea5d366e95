//! `chanmix bench`: particle-steps per second on paper-2d and paper-3d at
//! rho_v = 0.2, R = 300, for the full model and for contacts only (no drag,
//! no tracers, velocities <u_s> + N(0, sigma_u^2) per component so that
//! contacts happen), on 1 and 2 threads. Prints a table and one
//! machine-readable line per case.

use crate::config::RunConfig;
use crate::math::Vector;
use crate::rng::{Purpose, Stream};
use crate::sim::{PhaseTimes, Setup, Simulation, State};
use crate::study::cost::Rate;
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
    /// Steps of each run of --record-overhead.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, default_value_t = 300_000)]
    pub record_steps: u64,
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
    /// Touching pairs per particle and step, times two (contacts per
    /// particle, the figure LAMMPS and the C peer print).
    pub contacts_per_particle: f64,
    /// Entries of the neighbour list per particle at the end of the timed
    /// steps (each pair once, except the few across two blocks, listed in
    /// both).
    pub candidates_per_particle: f64,
    /// Wall time per phase during the timed steps.
    pub phases: PhaseTimes,
}

fn case_config(name: &str, reynolds: f64, extra: &[String]) -> Result<RunConfig> {
    let (preset, contacts_only) = match name {
        "paper-2d-full" => ("paper-2d", false),
        "paper-2d-contacts" => ("paper-2d", true),
        "paper-3d-full" => ("paper-3d", false),
        "paper-3d-contacts" => ("paper-3d", true),
        other => {
            return Err(crate::error::OutOfRange::new(
                "--cases",
                other,
                "known: paper-2d-full, paper-2d-contacts, paper-3d-full, paper-3d-contacts",
            )
            .into())
        }
    };
    let mut set = vec![
        format!(
            "turbulence.reynolds={}",
            crate::config::toml_float(reynolds)
        ),
        "particles.volume_fraction=0.2".to_string(),
        "particles.initial=\"filled\"".to_string(),
    ];
    if contacts_only {
        set.push("turbulence.enabled=false".into());
        set.push("physics.drag=\"none\"".into());
    }
    set.extend(extra.iter().cloned());
    let cfg = RunConfig::preset(preset, &set)?;
    cfg.validate(false)?;
    Ok(cfg)
}

/// The benchmark's starting state: the case's filled box with the
/// velocities of a developed flow, so that the neighbour list ages as it
/// does in a real run: contacts only, <u_s> + N(0, sigma_u^2) per component;
/// full model, each particle on its streamline <u_s> + u_t.
/// The particles of `st` renumbered in order of x (ids 0, 1, ... follow x).
fn sort_by_x<const D: usize>(st: &mut State<D>) {
    let p = &st.particles;
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by(|&a, &b| p.pos[a][0].total_cmp(&p.pos[b][0]));
    let mut q = crate::sim::Particles::<D>::default();
    for (new_id, &k) in order.iter().enumerate() {
        q.push(
            new_id as u64,
            p.species[k],
            p.tracer[k],
            p.pos[k],
            p.vel[k],
            p.entry_step[k],
        );
    }
    st.particles = q;
}

fn prepare<const D: usize>(cfg: &RunConfig, contacts_only: bool) -> Result<(Setup<D>, State<D>)> {
    let mut setup = Setup::<D>::new(cfg);
    // The pool starts in its stationary law; the benchmark skips the burn-in.
    setup.burn_in_steps = 0;
    let sim = Simulation::<D>::with_setup(cfg, setup)?;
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
    Ok((setup, st))
}

/// One timed run from the prepared state: 200 untimed warm-up steps, then
/// `steps` timed ones. Returns (particle-steps, seconds, rebuilds, phases,
/// contacts per particle, candidate pairs per particle).
fn measure<const D: usize>(
    setup: &Setup<D>,
    state: &State<D>,
    steps: u64,
) -> Result<(f64, f64, u64, PhaseTimes, f64, f64)> {
    let mut sim = Simulation::from_state(setup.clone(), state.clone());
    sim.initialize_forces();
    sim.run(200)?;
    let r0 = sim.rebuilds();
    let c0 = sim.counters().contact_pair_steps;
    sim.enable_timing();
    let mut count = 0.0;
    let t0 = Instant::now();
    for _ in 0..steps {
        sim.step()?;
        count += sim.particle_count() as f64;
    }
    let secs = t0.elapsed().as_secs_f64();
    let n = sim.particle_count().max(1) as f64;
    Ok((
        count,
        secs,
        sim.rebuilds() - r0,
        sim.timing().unwrap_or_default(),
        2.0 * (sim.counters().contact_pair_steps - c0) as f64 / count.max(1.0),
        sim.candidate_pairs() as f64 / n,
    ))
}

/// Measures one case at every thread count, `repeats` times, interleaving
/// the thread counts (so that a slow spell of a shared machine hits all of
/// them alike), and keeps the fastest run of each.
fn measure_case<const D: usize>(
    a: &BenchArgs,
    case: &str,
    cfg: &RunConfig,
) -> Result<Vec<BenchResult>> {
    let contacts_only = case.ends_with("contacts");
    let (setup, mut state) = prepare::<D>(cfg, contacts_only)?;
    if a.sort_x {
        sort_by_x(&mut state);
    }
    let mut best: Vec<Option<BenchResult>> = vec![None; a.threads.len()];
    for rep in 0..a.repeats.max(1) {
        for (k, &t) in a.threads.iter().enumerate() {
            let pool = super::thread_pool(Some(t))?;
            let (ps, secs, rebuilds, phases, contacts, candidates) =
                pool.install(|| measure::<D>(&setup, &state, a.steps))?;
            let r = BenchResult {
                case: case.to_string(),
                threads: t,
                particles: ps / a.steps as f64,
                steps: a.steps,
                seconds: secs,
                particle_steps_per_s: ps / secs,
                rebuilds,
                phases,
                contacts_per_particle: contacts,
                candidates_per_particle: candidates,
            };
            eprintln!(
                "  {:<18} threads={} N={:.0} {:.3e} particle-steps/s (run {} of {})",
                r.case,
                r.threads,
                r.particles,
                r.particle_steps_per_s,
                rep + 1,
                a.repeats.max(1)
            );
            if best[k]
                .as_ref()
                .is_none_or(|b| r.particle_steps_per_s > b.particle_steps_per_s)
            {
                best[k] = Some(r);
            }
        }
    }
    Ok(best.into_iter().flatten().collect())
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
        let cfg = case_config(case, a.reynolds, &a.set)?;
        out.extend(crate::with_dim!(cfg.dim(), D => measure_case::<D>(a, case, &cfg)?));
    }
    Ok(out)
}

fn overhead(cfg: &RunConfig, steps: u64) -> Result<(f64, f64, Vec<f64>)> {
    use crate::record::observer::Observer;
    use crate::record::run_meta;
    use crate::record::writer::{Background, Recorder, SyncFile};
    use crate::sim::AnySim;
    let path = std::env::temp_dir().join(format!("chanmix-bench-{}.mcap", std::process::id()));
    let file = std::fs::File::create(&path)?;
    let rec = Recorder::create(SyncFile::new(file), &run_meta(cfg, steps)?, &cfg.to_toml())?;
    let mut rec = Background::spawn(rec);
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
    eprintln!(
        "chanmix bench: R = {}, rho_v = 0.2, dt = 1e-7 s, {} timed steps per run, best of {}",
        a.reynolds,
        a.steps,
        a.repeats.max(1)
    );
    let results = bench(&a)?;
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
    for r in &results {
        println!(
            "bench case={} threads={} particle_steps_per_s={:.4e}",
            r.case, r.threads, r.particle_steps_per_s
        );
    }
    if a.reynolds == 300.0 && a.set.is_empty() {
        if let Some(rate) = rate_of(&results) {
            if let Some(p) = rate.save() {
                eprintln!(
                    "saved the one-thread full-model rates into {} (study cost estimates use them)",
                    p.display()
                );
            }
        }
    }
    Ok(())
}

/// The one-thread full-model rates of a bench run, if it measured both.
fn rate_of(results: &[BenchResult]) -> Option<Rate> {
    let find = |case: &str| {
        results
            .iter()
            .find(|r| r.case == case && r.threads == 1)
            .map(|r| r.particle_steps_per_s)
    };
    Some(Rate {
        rate_2d: find("paper-2d-full")?,
        rate_3d: find("paper-3d-full")?,
        source: format!(
            "chanmix {} bench on {}, {}",
            env!("CARGO_PKG_VERSION"),
            crate::study::workspace::host(),
            crate::study::workspace::utc_now()
        ),
    })
}

/// This machine's one-thread full-model rate: the cached measurement, or
/// a short one now (paper-2d and paper-3d, 300 steps each, about 7 s),
/// which is then cached.
pub fn machine_rate() -> Result<Rate> {
    if let Some(r) = Rate::cached() {
        return Ok(r);
    }
    eprintln!("measuring this machine's speed for the cost estimate (paper-2d and paper-3d, one thread; cached for next time) ...");
    let a = BenchArgs {
        steps: 300,
        repeats: 1,
        threads: vec![1],
        cases: vec!["paper-2d-full".into(), "paper-3d-full".into()],
        reynolds: 300.0,
        set: Vec::new(),
        record_overhead: None,
        record_steps: 0,
        scaling: false,
        scaling_n: Vec::new(),
        sort_x: false,
        roof: false,
    };
    let results = bench(&a)?;
    let rate =
        rate_of(&results).ok_or_else(|| anyhow::anyhow!("the speed measurement gave no result"))?;
    rate.save();
    Ok(rate)
}
