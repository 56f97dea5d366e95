//! Measuring this machine's speed: particle-steps per second on paper-2d
//! and paper-3d at rho_v = 0.2, R = 300, for the full model and for
//! contacts only (no drag, no tracers, velocities <u_s> + N(0, sigma_u^2)
//! per component so that contacts happen), on given thread counts.
//!
//! Part of the library, not of `chanmix bench` alone, because every cost
//! estimate needs it: `study init` measures the one-thread full-model
//! rate once ([`machine_rate`]) and caches it, and the dry run, `study
//! status`, the report and a run's wall-time warning all price work at it
//! ([`crate::config::Rate`]).

use crate::config::{Rate, RunConfig};
use crate::error::Result;
use crate::math::Vector;
use crate::rng::{Purpose, Stream};
use crate::sim::{MultistepStats, PhaseTimes, Setup, Simulation, State};
use std::path::PathBuf;
use std::time::Instant;

/// The cases, by name.
pub const CASES: [&str; 4] = [
    "paper-2d-full",
    "paper-2d-contacts",
    "paper-3d-full",
    "paper-3d-contacts",
];

/// What to measure.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Timed steps per run (after 200 untimed warm-up steps).
    pub steps: u64,
    /// Runs per case and thread count; the fastest is kept.
    pub repeats: usize,
    /// Thread counts.
    pub threads: Vec<usize>,
    /// Cases (all of [`CASES`] if empty).
    pub cases: Vec<String>,
    /// R_lambda.
    pub reynolds: f64,
    /// Extra `key=value` overrides of every case.
    pub set: Vec<String>,
    /// Renumber the particles in order of x before timing.
    pub sort_x: bool,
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
    /// What the multistep integrator did in the timed steps (`None` for
    /// the fixed step).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub multistep: Option<crate::sim::MultistepStats>,
}

/// The configuration of a named case (see [`CASES`]).
pub(crate) fn case_config(name: &str, reynolds: f64, extra: &[String]) -> Result<RunConfig> {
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
pub(crate) fn sort_by_x<const D: usize>(st: &mut State<D>) {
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

pub(crate) fn prepare<const D: usize>(
    cfg: &RunConfig,
    contacts_only: bool,
) -> Result<(Setup<D>, State<D>)> {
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

/// One timed run from the prepared state: 200 untimed warm-up steps (to
/// the next synchronised step for the multistep integrator), then `steps`
/// timed ones. Returns (particle-steps, seconds, rebuilds, phases, contacts
/// per particle, candidate pairs per particle, the multistep integrator's
/// figures over the timed steps).
#[allow(clippy::type_complexity)]
pub(crate) fn measure<const D: usize>(
    setup: &Setup<D>,
    state: &State<D>,
    steps: u64,
) -> Result<(f64, f64, u64, PhaseTimes, f64, f64, Option<MultistepStats>)> {
    let mut sim = Simulation::from_state(setup.clone(), state.clone());
    sim.initialize_forces();
    sim.run(200)?;
    while !sim.synchronised() {
        sim.step()?;
    }
    let m0 = sim.multistep_stats();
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
    let m1 = sim.multistep_stats();
    let ms = setup.multistep.is_some().then(|| MultistepStats {
        coarse_steps: m1.coarse_steps - m0.coarse_steps,
        all_fine: m1.all_fine - m0.all_fine,
        shortened: m1.shortened - m0.shortened,
        particles: m1.particles - m0.particles,
        fine_at_start: m1.fine_at_start - m0.fine_at_start,
        fine_for_boundary: m1.fine_for_boundary - m0.fine_for_boundary,
        promoted: m1.promoted - m0.promoted,
        woken: m1.woken - m0.woken,
        classified: m1.classified - m0.classified,
        fine_particle_steps: m1.fine_particle_steps - m0.fine_particle_steps,
        steps: m1.steps - m0.steps,
    });
    Ok((
        count,
        secs,
        sim.rebuilds() - r0,
        sim.timing().unwrap_or_default(),
        2.0 * (sim.counters().contact_pair_steps - c0) as f64 / count.max(1.0),
        sim.candidate_pairs() as f64 / n,
        ms,
    ))
}

/// One timed run of `measure` on `threads` threads, as a result named
/// `case`.
fn timed_run<const D: usize>(
    case: &str,
    threads: usize,
    setup: &Setup<D>,
    state: &State<D>,
    steps: u64,
) -> Result<BenchResult> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| crate::Error::Thread {
            what: "a benchmark pool's",
            source: std::io::Error::other(e),
        })?;
    let (ps, secs, rebuilds, phases, contacts, candidates, multistep) =
        pool.install(|| measure::<D>(setup, state, steps))?;
    Ok(BenchResult {
        case: case.to_string(),
        threads,
        particles: ps / steps as f64,
        steps,
        seconds: secs,
        particle_steps_per_s: ps / secs,
        rebuilds,
        phases,
        contacts_per_particle: contacts,
        candidates_per_particle: candidates,
        multistep,
    })
}

/// Measures one case at every thread count, `repeats` times, interleaving
/// the thread counts (so that a slow spell of a shared machine hits all of
/// them alike), and keeps the fastest run of each.
fn measure_case<const D: usize>(
    a: &BenchOptions,
    case: &str,
    cfg: &RunConfig,
    progress: &mut dyn FnMut(&BenchResult, usize),
) -> Result<Vec<BenchResult>> {
    let contacts_only = case.ends_with("contacts");
    let (setup, mut state) = prepare::<D>(cfg, contacts_only)?;
    if a.sort_x {
        sort_by_x(&mut state);
    }
    let mut best: Vec<Option<BenchResult>> = vec![None; a.threads.len()];
    for rep in 0..a.repeats.max(1) {
        for (k, &t) in a.threads.iter().enumerate() {
            let r = timed_run::<D>(case, t, &setup, &state, a.steps)?;
            progress(&r, rep + 1);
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

/// Runs the benchmark cases; `progress` gets each run as it ends, with its
/// repeat number (from 1).
pub fn bench(
    a: &BenchOptions,
    mut progress: impl FnMut(&BenchResult, usize),
) -> Result<Vec<BenchResult>> {
    let cases: Vec<String> = if a.cases.is_empty() {
        CASES.iter().map(|s| s.to_string()).collect()
    } else {
        a.cases.clone()
    };
    let mut out = Vec::new();
    for case in &cases {
        let cfg = case_config(case, a.reynolds, &a.set)?;
        out.extend(
            crate::with_dim!(cfg.dim(), D => measure_case::<D>(a, case, &cfg, &mut progress)?),
        );
    }
    Ok(out)
}

/// Where the integrators are compared: the recording, the checkpoint step,
/// and what the flow there is.
#[derive(Clone, Debug)]
pub struct FromRecording {
    /// The checkpoint step the runs start from.
    pub step: u64,
    /// Its simulated time [s].
    pub time: f64,
    /// Particles in the box there.
    pub particles: usize,
    /// The recorded configuration (with `--set` applied).
    pub cfg: RunConfig,
}

/// Both integrators from one recorded state, in turn: the fixed step, then
/// the multistep integrator, each from the checkpoint at `from_step` (the
/// last one by default) for `a.steps` timed steps, at each thread count,
/// `a.repeats` rounds. Every run is returned (not the best), in the order
/// run, so that each pair is a ratio measured in one spell.
///
/// Why from a recording: the cases' pre-filled boxes put every particle on
/// its tracer's velocity, far from the channel's developed flow (under
/// quadratic drag the particles follow the fluid only over 1/(beta
/// sigma_u), longer than a transit above R ~ 100), and the multistep
/// integrator's speed depends on exactly that: how close the particles come
/// and how fast they close. A checkpoint of a real run is the flow itself.
pub fn integrators_from(
    path: &std::path::Path,
    from_step: Option<u64>,
    a: &BenchOptions,
    mut progress: impl FnMut(&BenchResult, usize),
) -> Result<(FromRecording, Vec<BenchResult>)> {
    let s = crate::record::scan::scan(path)?;
    let base = s.identity()?.cfg.clone();
    let from = match from_step {
        Some(f) => f,
        None => *s.checkpoints.last().ok_or_else(|| {
            crate::error::OutOfRange::new(
                "--from",
                path.display(),
                "holds no checkpoint to start from",
            )
        })?,
    };
    if !s.checkpoints.contains(&from) {
        return Err(crate::error::OutOfRange::new(
            "--from-step",
            from,
            format!(
                "no checkpoint at that step in {} (checkpoints: {} .. {})",
                path.display(),
                s.checkpoints.first().copied().unwrap_or(0),
                s.checkpoints.last().copied().unwrap_or(0)
            ),
        )
        .into());
    }
    let ck = s.read_checkpoint(from)?;
    let user = RunConfig::from_toml_with(&base.to_toml(), &a.set)?;
    let mut fixed = user.clone();
    fixed.numerics.integrator = crate::config::Integrator::Fixed;
    fixed.numerics.coarse_steps = None;
    let mut multi = user.clone();
    multi.numerics.integrator = crate::config::Integrator::Multistep;
    fixed.validate(false)?;
    multi.validate(false)?;
    crate::with_dim!(user.dim(), D => {
        let state = ck.to_state::<D>().map_err(crate::Error::from)?;
        let info = FromRecording {
            step: from,
            time: from as f64 * user.numerics.dt,
            particles: state.particles.len(),
            cfg: user.clone(),
        };
        let setups = [Setup::<D>::new(&fixed), Setup::<D>::new(&multi)];
        let mut out = Vec::new();
        for rep in 0..a.repeats.max(1) {
            for &t in &a.threads {
                for (setup, name) in setups.iter().zip(["fixed", "multistep"]) {
                    let r = timed_run::<D>(name, t, setup, &state, a.steps)?;
                    progress(&r, rep + 1);
                    out.push(r);
                }
            }
        }
        Ok((info, out))
    })
}

/// The one-thread full-model rates of a bench run, if it measured both.
pub fn rate_of(results: &[BenchResult]) -> Option<Rate> {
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
/// which is then cached; `measuring` is called before a measurement starts
/// (to say why the command pauses).
pub fn machine_rate(measuring: impl FnOnce()) -> Result<Rate> {
    if let Some(r) = Rate::cached() {
        return Ok(r);
    }
    measuring();
    let a = BenchOptions {
        steps: 300,
        repeats: 1,
        threads: vec![1],
        cases: vec!["paper-2d-full".into(), "paper-3d-full".into()],
        reynolds: 300.0,
        set: Vec::new(),
        sort_x: false,
    };
    let results = bench(&a, |_, _| {})?;
    let rate = rate_of(&results)
        .ok_or_else(|| crate::Error::Usage("the speed measurement gave no result".into()))?;
    save_rate(&rate);
    Ok(rate)
}

/// Saves a measurement into the cache ([`Rate::cache_path`]), written whole
/// or not at all (the output protocol's atomic replace, synced), so that a
/// crash mid-write never leaves a half file that every later estimate
/// would ignore. Best effort: a read-only home only costs a new
/// measurement next time.
pub fn save_rate(rate: &Rate) -> Option<PathBuf> {
    let p = Rate::cache_path()?;
    std::fs::create_dir_all(p.parent()?).ok()?;
    let text = serde_json::to_string_pretty(rate).ok()?;
    crate::output::write_file(&p, text.as_bytes()).ok()
}
