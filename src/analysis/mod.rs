//! The analyser: the paper's measurements (relative densities, mu_i,
//! Lambda(x), the lateral dispersion coefficient D(x)) recomputed from a
//! recording at a slice geometry chosen after the run, plus the lateral MSD
//! of individual particles and a clustering measure.
//!
//! Two sources, one answer: a geometry whose slices and intervals lie on
//! the recorded `/slices` base grid is summed from it (no simulation);
//! any other geometry (or `resimulate`) re-simulates the segments between
//! checkpoints in parallel, checks each segment's end against the recorded
//! checkpoint bit for bit, and samples the requested boxes directly. The
//! binning is the recorder's own, so the two agree exactly where both apply.

pub mod dynamics;
pub mod geometry;
pub mod measures;
pub mod msd;
pub mod output;
pub mod source;
pub mod stats;

use crate::error::{OutOfRange, Result};
use geometry::{base_map, resolve, Geometry, GeometrySpec};
use measures::{clustering, measure, Clustering, Measures};
use msd::{msd_table, Msd};
use serde::{Deserialize, Serialize};
use source::{
    counts_by_resimulation, counts_from_base, detect_steady, frame_pass, scan_recording, Counts,
    FramePass, RecordingInfo, ResimInfo, Snapshot, Steady,
};
use std::path::Path;

/// The default reference position of D(x)/D(x_ref), as a fraction of L_x:
/// far enough downstream that D has settled, short of the outlet.
pub const X_REF_FRACTION: f64 = 0.8;

pub use crate::error::AnalysisError;

/// What to analyse and how.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// The slice geometry.
    pub geometry: GeometrySpec,
    /// Analyse samples after this step (default: steady state).
    pub from_step: Option<u64>,
    /// ... up to and including this one (default: the end).
    pub until_step: Option<u64>,
    /// Re-simulate even if the base grid would do.
    pub resimulate: bool,
    /// Refuse to re-simulate (error if the geometry is off the base grid).
    pub base_only: bool,
    /// Re-simulation samples every this many steps (default: the
    /// recording's `record.sample_every`).
    pub sample_every: Option<u64>,
    /// Reference position for D(x)/D(x_ref) [m] (default
    /// [`X_REF_FRACTION`] L_x).
    pub x_ref: Option<f64>,
    /// Analyse a range whose steps were made with more than one
    /// configuration (a recording resumed with `--force` and, say, another
    /// R_lambda) with the last one's parameters, instead of refusing it.
    pub mixed_configs: bool,
}

/// The result of an analysis.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Report {
    /// The recording.
    pub file: String,
    /// Dimension.
    pub dim: usize,
    /// R_lambda.
    pub reynolds: f64,
    /// rho_v.
    pub volume_fraction: f64,
    /// Box lengths [m].
    pub lengths: Vec<f64>,
    /// DEM step [s].
    pub dt: f64,
    /// <u_s> [m/s].
    pub mean_velocity: f64,
    /// Taylor diffusivity D_E = sigma_u^2 T_L [m^2/s].
    pub taylor_diffusivity: f64,
    /// Particle radius [m].
    pub radius: f64,
    /// "base grid" or "re-simulation".
    pub source: String,
    /// Why re-simulation was used, if it was.
    pub resimulation_reason: Option<String>,
    /// Re-simulation details.
    pub resimulation: Option<ResimInfo>,
    /// Samples after this step are analysed.
    pub from_step: u64,
    /// Up to and including this step.
    pub until_step: u64,
    /// How `from_step` was chosen.
    pub start_rule: String,
    /// The detected steady state (when not given).
    pub steady: Option<Steady>,
    /// Samples averaged.
    pub samples: u64,
    /// The geometry.
    pub geometry: Geometry,
    /// The tables.
    pub measures: Measures,
    /// The clustering measure.
    pub clustering: Option<Clustering>,
    /// The lateral MSD.
    pub msd: Option<Msd>,
    /// dLambda/dx and D(x_ref) in time blocks of the range (base grid only).
    #[serde(default)]
    pub blocks: Option<Blocks>,
    /// Collisions, overlaps, wall hits and outflow per transit over the
    /// range, from `/diagnostics` (absent in analyses written before it).
    #[serde(default)]
    pub dynamics: Option<dynamics::Dynamics>,
    /// Remarks on the result (what was skipped and why).
    pub notes: Vec<String>,
    /// The last frame in range, for the snapshot figure.
    #[serde(skip)]
    pub snapshot: Option<Snapshot>,
}

/// Analyses a recording.
pub fn analyze(path: &Path, opt: &Options) -> Result<Report> {
    let info = scan_recording(path)?;
    analyze_with(path, &info, opt)
}

/// Time blocks of the analysed range into which `blocks` splits it.
pub const BLOCKS: usize = 4;

/// The within-run error bars: the analysed range cut into `BLOCKS` time
/// blocks of whole `/slices` windows, the measures taken in each, and their
/// spread. A lower bound on the error: each particle keeps its tracer until
/// it is reflected, tracers are drawn again from one pool, and the pool's
/// velocities stay correlated over T_L (about three transits), longer than
/// a block, so neighbouring blocks are not independent.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Blocks {
    /// Block edges (first block is (edges[0], edges[1]]) [steps].
    pub edges: Vec<u64>,
    /// dLambda/dx per block [1/m] (none where the fit is undefined).
    pub slopes: Vec<Option<f64>>,
    /// D(x_ref) per block [m^2/s].
    pub d_refs: Vec<Option<f64>>,
    /// Mean of the block slopes.
    pub slope_mean: Option<f64>,
    /// Standard error of that mean: sd / sqrt(blocks).
    pub slope_se: Option<f64>,
    /// Mean of the block D(x_ref).
    pub d_ref_mean: Option<f64>,
    /// Its standard error.
    pub d_ref_se: Option<f64>,
}

/// Mean and standard error of the mean of the defined values (both need
/// at least two).
pub fn mean_se(v: &[Option<f64>]) -> (Option<f64>, Option<f64>) {
    let x: Vec<f64> = v
        .iter()
        .flatten()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    if x.len() < 2 {
        return (x.first().copied(), None);
    }
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / (n - 1.0);
    (Some(m), Some((var / n).sqrt()))
}

/// Block averages of (from, until] over whole `/slices` windows.
fn blocks_of(
    path: &Path,
    info: &RecordingInfo,
    g: &Geometry,
    (from, until): (u64, u64),
    mean_velocity: f64,
    x_ref: f64,
) -> Result<Option<Blocks>> {
    let ends: Vec<u64> = info
        .windows
        .iter()
        .filter(|w| w.0 > from && w.1 <= until && w.2 > 0)
        .map(|w| w.1)
        .collect();
    if ends.len() < BLOCKS {
        return Ok(None);
    }
    let mut edges = vec![from];
    for b in 1..=BLOCKS {
        edges.push(ends[b * ends.len() / BLOCKS - 1]);
    }
    let mut slopes = Vec::new();
    let mut d_refs = Vec::new();
    for w in edges.windows(2) {
        let c = counts_from_base(path, g, &info.base, w[0], w[1])?;
        let m = measure(g, &c, None, mean_velocity, x_ref);
        slopes.push(m.lambda_fit.map(|f| f.slope));
        d_refs.push(m.d_ref);
    }
    let (slope_mean, slope_se) = mean_se(&slopes);
    let (d_ref_mean, d_ref_se) = mean_se(&d_refs);
    Ok(Some(Blocks {
        edges,
        slopes,
        d_refs,
        slope_mean,
        slope_se,
        d_ref_mean,
        d_ref_se,
    }))
}

/// The analysis range (from, until] and how it was chosen.
fn range(info: &RecordingInfo, opt: &Options) -> Result<(u64, u64, String, Option<Steady>)> {
    let last = info.last_step;
    let first = info.first_step;
    let window = info.cfg.cadences()?.slice_window;
    let until = match opt.until_step {
        Some(u) if u > last => {
            return Err(OutOfRange::new(
                "--until-step",
                u,
                format!("the recording ends at step {last}"),
            )
            .into())
        }
        Some(u) if u <= first => {
            return Err(OutOfRange::new(
                "--until-step",
                u,
                format!("must be after the recording's first step {first}"),
            )
            .into())
        }
        Some(u) => u,
        None => last,
    };
    if let Some(f) = opt.from_step {
        if f >= until {
            return Err(OutOfRange::new(
                "--from-step",
                f,
                format!("must be below the last analysed step {until} (--until-step or the recording's end)"),
            )
            .into());
        }
        return Ok((f, until, "--from-step".into(), None));
    }
    let transit = info.cfg.transit_steps();
    let steady = detect_steady(&info.diagnostics, first, transit)
        .ok_or(AnalysisError::NoSteadyState { last_step: last })?;
    let from = steady.step.div_ceil(window) * window;
    if from >= until {
        return Err(AnalysisError::TooShort {
            from,
            until,
            count_step: steady.count_step,
            transit_steps: steady.transit_steps,
            first_step: first,
        }
        .into());
    }
    let rule = format!(
        "steady state from /diagnostics: particle count within {:.1} % of its later mean {:.1} (largest deviation {:.1} %) from step {}, and one transit ({} steps) after step {first}; rounded up to a /slices window",
        100.0 * steady.tolerance,
        steady.mean_count,
        100.0 * steady.max_deviation,
        steady.count_step,
        steady.transit_steps
    );
    Ok((from, until, rule, Some(steady)))
}

/// Checks the options that do not depend on the range.
fn check_options(opt: &Options, lx: f64) -> Result<()> {
    if let Some(0) = opt.sample_every {
        return Err(OutOfRange::new("--sample-every", 0, "must be >= 1 step").into());
    }
    if let Some(x) = opt.x_ref {
        if !x.is_finite() || x <= 0.0 || x > lx {
            return Err(
                OutOfRange::new("--x-ref", x, format!("must lie in (0, L_x = {lx}] m")).into(),
            );
        }
    }
    if opt.base_only && opt.resimulate {
        return Err(OutOfRange::new(
            "--base-only",
            "given with --resimulate",
            "give at most one of them",
        )
        .into());
    }
    Ok(())
}

/// Where the counts came from.
struct Sourced {
    counts: Counts,
    resim: Option<ResimInfo>,
    reason: Option<String>,
    name: String,
    /// The range actually covered.
    from: u64,
    until: u64,
}

/// The counts of (from, until] at `g`: summed from the base grid when the
/// geometry lies on it (narrowed to whole windows), else re-simulated.
fn gather(
    path: &Path,
    info: &RecordingInfo,
    g: &Geometry,
    opt: &Options,
    (from, until): (u64, u64),
    notes: &mut Vec<String>,
) -> Result<Sourced> {
    let on_base = base_map(g, &info.base);
    match on_base {
        Ok(_) if !opt.resimulate => {
            if let Some(k) = opt.sample_every.filter(|&k| k != info.sample_every) {
                return Err(OutOfRange::new(
                    "--sample-every",
                    k,
                    format!(
                        "applies to re-simulation only, and this geometry is summed from the base grid, sampled every {} steps; drop it, or add --resimulate",
                        info.sample_every
                    ),
                )
                .into());
            }
            // Whole /slices windows within (from, until].
            let used: Vec<&(u64, u64, u32)> = info
                .windows
                .iter()
                .filter(|w| w.0 > from && w.1 <= until && w.2 > 0)
                .collect();
            let (Some(first), Some(last)) = (used.first(), used.last()) else {
                return Err(AnalysisError::NoWindow {
                    from,
                    until,
                    window: info.cfg.cadences()?.slice_window,
                }
                .into());
            };
            let (f0, u0) = (first.0 - info.sample_every, last.1);
            if f0 != from || u0 != until {
                notes.push(format!(
                    "the base grid sums whole /slices windows: steps ({from}, {until}] were narrowed to ({f0}, {u0}]"
                ));
            }
            Ok(Sourced {
                counts: counts_from_base(path, g, &info.base, f0, u0)?,
                resim: None,
                reason: None,
                name: "base grid (/slices)".into(),
                from: f0,
                until: u0,
            })
        }
        Err(why) if opt.base_only => Err(AnalysisError::NeedsResimulation(why).into()),
        _ => {
            let every = opt.sample_every.unwrap_or(info.sample_every);
            let last_ck = info.checkpoints.last().copied().unwrap_or(0);
            let first_ck = info.checkpoints.first().copied().unwrap_or(u64::MAX);
            if until > last_ck {
                return Err(OutOfRange::new(
                    "--until-step",
                    until,
                    format!("re-simulation needs a closing checkpoint, and the last one is at step {last_ck}"),
                )
                .into());
            }
            let from = from.max(first_ck);
            let reason = match on_base {
                Err(why) => why.to_string(),
                Ok(_) => "--resimulate".to_string(),
            };
            let (counts, ri) = counts_by_resimulation(path, g, &info.base, from, until, every)?;
            Ok(Sourced {
                counts,
                resim: Some(ri),
                reason: Some(reason),
                name: "re-simulation".into(),
                from,
                until,
            })
        }
    }
}

/// The clustering measure: from the re-simulation's per-sample counts, or
/// from the frames (the base grid holds only sums).
fn clustering_of(
    src: &Sourced,
    fp: &FramePass,
    frame_every: u64,
    notes: &mut Vec<String>,
) -> (Option<Clustering>, bool) {
    if let Some(r) = &src.resim {
        let what = format!(
            "re-simulation: {} samples, every {} steps",
            src.counts.samples, r.sample_every
        );
        (Some(clustering(&src.counts, &what)), true)
    } else if fp.frames >= 2 {
        let what = format!(
            "/particles frames: {} frames, every {frame_every} steps (the base grid holds only sums)",
            fp.frames
        );
        (Some(clustering(&fp.counts, &what)), false)
    } else {
        notes.push("clustering: fewer than 2 /particles frames in range and no re-simulation, so no per-sample counts".into());
        (None, false)
    }
}

/// Remarks on what the measures left undefined or how they were made.
fn measure_notes(m: &Measures, dim: usize, notes: &mut Vec<String>) {
    let empty = m.lambda.iter().filter(|r| r.empty > 0).count();
    if empty > 0 {
        notes.push(format!(
            "{empty} slice(s) with empty intervals (mu undefined, skipped) left out of the Lambda(x) fit"
        ));
    }
    let saturated = m
        .lambda
        .iter()
        .filter(|r| r.empty == 0 && r.lambda_per_ns > measures::LAMBDA_SATURATION)
        .count();
    if saturated > 0 {
        let range = match m.fit_range() {
            Some((a, b)) => format!("; fitted over x = {:.2} .. {:.2} mm", a * 1e3, b * 1e3),
            None => "; no slice left to fit".into(),
        };
        notes.push(format!(
            "{saturated} slice(s) with Lambda/n_s > {} (saturated: the mixing zone reaches the walls) left out of the Lambda(x) fit{range}",
            measures::LAMBDA_SATURATION
        ));
    }
    let no_d = m.dispersion.iter().filter(|r| r.d.is_none()).count();
    if no_d > 0 {
        notes.push(format!(
            "D undefined at {no_d} slice(s): fewer than one interval with 0 < rho < 1, or a profile of the wrong sign"
        ));
    }
    if dim == 3 {
        notes.push("3D: counts averaged over z first (rho_{i,k} = <N_{i,k}>_z / sum_k <N_{i,k}>_z), as in the paper".into());
    }
    notes.push(
        "D from erfinv(1 - 2 rho_1) = y / (2 sqrt(D x/<u_s>)) fitted through the origin (y from the channel centre); the walls reflect, so the erf profile holds only while the mixing zone is narrower than L_y".into(),
    );
}

/// The configuration whose parameters label the steps (from, until]: the
/// one that made them. A recording resumed with `--force` and another
/// configuration holds steps of several (see `Identity::eras_for`); a
/// range across a change of anything but the recording cadences is refused
/// unless `mixed`, and then analysed with the last one's, said in a note.
fn window_config(
    info: &RecordingInfo,
    (from, until): (u64, u64),
    mixed: bool,
    notes: &mut Vec<String>,
) -> Result<crate::config::RunConfig> {
    let id = &info.identity;
    if id.eras.is_empty() {
        return Ok(info.cfg.clone());
    }
    let eras = match id.eras_for(from + 1, until) {
        Ok(p) => p,
        Err(why) if mixed => {
            notes.push(format!(
                "--mixed-configs: {why}; the recording's configuration (hash {}) labels all of steps ({from}, {until}]",
                info.cfg.hash_hex()
            ));
            return Ok(info.cfg.clone());
        }
        Err(why) => {
            return Err(AnalysisError::UnknownConfig {
                from,
                until,
                why: why.to_string(),
            }
            .into())
        }
    };
    let mut changes = Vec::new();
    for w in eras.windows(2) {
        let physics: Vec<String> = w[0]
            .1
            .diff(&w[1].1)
            .into_iter()
            .filter(|d| !d.starts_with("record."))
            .collect();
        if !physics.is_empty() {
            changes.push((w[0].0, physics.join(", ")));
        }
    }
    let last = eras.last().map(|p| p.1.as_ref().clone());
    let cfg = last.unwrap_or_else(|| info.cfg.clone());
    let said = changes
        .iter()
        .map(|(s, d)| format!("after step {s} ({d})"))
        .collect::<Vec<_>>()
        .join("; ");
    match (changes.first(), changes.last()) {
        (Some(first), Some(last)) if !mixed => {
            return Err(AnalysisError::MixedConfigs {
                from,
                until,
                changes: said,
                first_change: first.0,
                last_change: last.0,
            }
            .into())
        }
        (Some(_), _) => notes.push(format!(
            "--mixed-configs: steps ({from}, {until}] were made with more than one configuration, changed {said}; all of them are analysed with the parameters (R_lambda, <u_s>, D_E) of the last (hash {})",
            cfg.hash_hex()
        )),
        _ => {}
    }
    if cfg.hash_hex() != info.cfg.hash_hex() && changes.is_empty() {
        notes.push(format!(
            "steps ({from}, {until}] were made with an earlier configuration of this recording (hash {}; its config.toml, hash {}, was forced in after them): its parameters are used",
            cfg.hash_hex(),
            info.cfg.hash_hex()
        ));
    }
    Ok(cfg)
}

/// As `analyze`, with the first pass already done.
pub fn analyze_with(path: &Path, info: &RecordingInfo, opt: &Options) -> Result<Report> {
    let g = resolve(&opt.geometry, &info.base)?;
    check_options(opt, info.cfg.domain.lx)?;
    let (from, until, start_rule, steady) = range(info, opt)?;
    let mut notes: Vec<String> = info
        .missing
        .iter()
        .map(|m| format!("incomplete recording: {m}"))
        .collect();
    let cfg = &window_config(info, (from, until), opt.mixed_configs, &mut notes)?;
    let d = cfg.derived();
    let cad = cfg.cadences()?;
    let src = gather(path, info, &g, opt, (from, until), &mut notes)?;
    let (from, until) = (src.from, src.until);
    if src.counts.samples == 0 {
        return Err(AnalysisError::NoSamples { from, until }.into());
    }
    // Frames: per-frame counts (clustering from the base grid), MSD, snapshot.
    let acc = msd::MsdAccumulator::new(cfg.transit_steps(), cfg.domain.lx);
    let fp = frame_pass(path, &g, &info.base, (from, until), 1, acc)?;
    let (clust, from_resim) = clustering_of(&src, &fp, cad.frame_every, &mut notes);
    let clust_counts = match (&clust, from_resim) {
        (None, _) => None,
        (Some(_), true) => Some(&src.counts),
        (Some(_), false) => Some(&fp.counts),
    };
    let x_ref = opt.x_ref.unwrap_or(X_REF_FRACTION * cfg.domain.lx);
    let m = measure(&g, &src.counts, clust_counts, d.mean_velocity, x_ref);
    let msd = (fp.msd.followed() > 0).then(|| {
        msd_table(
            &fp.msd,
            cfg.numerics.dt,
            cfg.domain.ly,
            &format!(
                "/particles frames every {} steps; displacements since each particle's exact entry",
                cad.frame_every
            ),
        )
    });
    if msd.is_none() {
        notes.push(
            "MSD: no particle that entered through the inlet is in the frames in range".into(),
        );
    }
    let blocks = if src.resim.is_none() {
        blocks_of(path, info, &g, (from, until), d.mean_velocity, x_ref)?
    } else {
        None
    };
    if blocks.is_none() {
        notes.push(format!(
            "no block error bars: they need the base grid and at least {BLOCKS} /slices windows in range"
        ));
    }
    measure_notes(&m, g.dim, &mut notes);
    let dynamics = dynamics::dynamics(&info.counters, (from, until), cfg);
    Ok(Report {
        file: path.display().to_string(),
        dim: g.dim,
        reynolds: cfg.turbulence.reynolds,
        volume_fraction: cfg.particles.volume_fraction,
        lengths: g.lengths.clone(),
        dt: cfg.numerics.dt,
        mean_velocity: d.mean_velocity,
        taylor_diffusivity: d.taylor_diffusivity,
        radius: cfg.material.radius,
        source: src.name,
        resimulation_reason: src.reason,
        resimulation: src.resim,
        from_step: from,
        until_step: until,
        start_rule,
        steady,
        samples: src.counts.samples,
        geometry: g,
        measures: m,
        clustering: clust,
        msd,
        blocks,
        dynamics,
        notes,
        snapshot: fp.snapshot,
    })
}
