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

pub mod geometry;
pub mod measures;
pub mod msd;
pub mod output;
pub mod source;
pub mod stats;

use geometry::{base_map, input_err, resolve, Geometry, GeometrySpec, InputError};
use measures::{clustering, measure, Clustering, Measures};
use msd::{msd_table, Msd};
use serde::Serialize;
use source::{
    counts_by_resimulation, counts_from_base, detect_steady, frame_pass, scan_recording,
    RecordingInfo, ResimInfo, Snapshot, Steady,
};
use std::path::Path;

/// Why an analysis could not be done.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// An option out of range (names the option, the value and the limit).
    #[error(transparent)]
    Input(#[from] InputError),
    /// The recording cannot be read or re-simulated.
    #[error("{0}")]
    Recording(String),
}

impl From<String> for AnalysisError {
    fn from(s: String) -> Self {
        AnalysisError::Recording(s)
    }
}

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
    /// Reference position for D(x)/D(x_ref) [m] (default 0.8 L_x).
    pub x_ref: Option<f64>,
    /// Segments re-simulated at once (default 2 x threads).
    pub batch: Option<usize>,
}

/// The result of an analysis.
#[derive(Clone, Debug, Serialize)]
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
    /// Remarks on the result (what was skipped and why).
    pub notes: Vec<String>,
    /// The last frame in range, for the snapshot figure.
    #[serde(skip)]
    pub snapshot: Option<Snapshot>,
}

/// Analyses a recording.
pub fn analyze(path: &Path, opt: &Options) -> Result<Report, AnalysisError> {
    let info = scan_recording(path)?;
    analyze_with(path, &info, opt)
}

/// The analysis range (from, until] and how it was chosen.
fn range(
    info: &RecordingInfo,
    opt: &Options,
) -> Result<(u64, u64, String, Option<Steady>), AnalysisError> {
    let last = info.last_step;
    let first = info.first_step;
    let window = info.cfg.record.slice_window;
    let until = match opt.until_step {
        Some(u) if u > last => {
            return Err(input_err(
                "--until-step",
                u,
                format!("the recording ends at step {last}"),
            )
            .into())
        }
        Some(u) if u <= first => {
            return Err(input_err(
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
            return Err(input_err(
                "--from-step",
                f,
                format!("must be below the last analysed step {until} (--until-step or the recording's end)"),
            )
            .into());
        }
        return Ok((f, until, "--from-step".into(), None));
    }
    let d = info.cfg.derived();
    let transit = (info.cfg.domain.lx / d.mean_velocity / info.cfg.numerics.dt).ceil() as u64;
    let steady = detect_steady(&info.diagnostics, first, transit).ok_or_else(|| {
        AnalysisError::Recording(format!(
            "no steady state in the recording: the particle count never stays within a few % of its later mean; pass --from-step (it ends at step {last})"
        ))
    })?;
    let from = steady.step.div_ceil(window) * window;
    if from >= until {
        return Err(AnalysisError::Recording(format!(
            "the recording is too short: steady state starts at step {from} (particle count settled at step {}, one transit = {} steps after the first step {first}), but the analysis would end at step {until}; record longer or pass --from-step",
            steady.count_step, steady.transit_steps
        )));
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

/// As `analyze`, with the first pass already done.
pub fn analyze_with(
    path: &Path,
    info: &RecordingInfo,
    opt: &Options,
) -> Result<Report, AnalysisError> {
    let cfg = &info.cfg;
    let g = resolve(&opt.geometry, &info.base)?;
    if let Some(0) = opt.sample_every {
        return Err(input_err("--sample-every", 0, "must be >= 1 step").into());
    }
    if let Some(x) = opt.x_ref {
        if !x.is_finite() || x <= 0.0 || x > cfg.domain.lx {
            return Err(input_err(
                "--x-ref",
                x,
                format!("must lie in (0, L_x = {}] m", cfg.domain.lx),
            )
            .into());
        }
    }
    let (mut from, mut until, start_rule, steady) = range(info, opt)?;
    let d = cfg.derived();
    let mut notes = Vec::new();
    let on_base = base_map(&g, &info.base);
    let use_base = !opt.resimulate && on_base.is_ok();
    if opt.base_only && !use_base {
        let why = on_base
            .err()
            .unwrap_or_else(|| "--resimulate was given".into());
        return Err(AnalysisError::Recording(format!(
            "this geometry needs --resimulate: {why}"
        )));
    }
    let (counts, resim, reason, source_name) = if use_base {
        // Whole /slices windows within (from, until].
        let used: Vec<&(u64, u64, u32)> = info
            .windows
            .iter()
            .filter(|w| w.0 > from && w.1 <= until && w.2 > 0)
            .collect();
        if used.is_empty() {
            return Err(AnalysisError::Recording(format!(
                "no /slices window lies within steps ({from}, {until}]: windows are {} steps long; widen the range or use --resimulate",
                cfg.record.slice_window
            )));
        }
        let (f0, u0) = (used[0].0 - info.sample_every, used[used.len() - 1].1);
        if f0 != from || u0 != until {
            notes.push(format!(
                "the base grid sums whole /slices windows: steps ({from}, {until}] were narrowed to ({f0}, {u0}]"
            ));
        }
        (from, until) = (f0, u0);
        let c = counts_from_base(path, &g, &info.base, from, until)?;
        (c, None, None, "base grid (/slices)".to_string())
    } else {
        let every = opt.sample_every.unwrap_or(info.sample_every);
        let last_ck = info.checkpoints.last().copied().unwrap_or(0);
        let first_ck = info.checkpoints.first().copied().unwrap_or(u64::MAX);
        if until > last_ck {
            return Err(input_err(
                "--until-step",
                until,
                format!(
                    "re-simulation needs a closing checkpoint, and the last one is at step {last_ck}"
                ),
            )
            .into());
        }
        if from < first_ck {
            from = first_ck;
        }
        let reason = if opt.resimulate {
            "--resimulate".to_string()
        } else {
            on_base.err().unwrap_or_default()
        };
        let batch = opt
            .batch
            .unwrap_or_else(|| 2 * rayon::current_num_threads())
            .max(1);
        let (c, ri) = counts_by_resimulation(path, cfg, &g, &info.base, from, until, every, batch)?;
        (c, Some(ri), Some(reason), "re-simulation".to_string())
    };
    if counts.samples == 0 {
        return Err(AnalysisError::Recording(format!(
            "no sample lies within steps ({from}, {until}]"
        )));
    }
    // Frames: per-frame counts (clustering from the base grid), MSD, snapshot.
    let fp = frame_pass(path, &g, &info.base, from, until, 1)?;
    let clust = if resim.is_some() {
        Some(clustering(
            &counts,
            &format!(
                "re-simulation: {} samples, every {} steps",
                counts.samples,
                resim.as_ref().map(|r| r.sample_every).unwrap_or(0)
            ),
        ))
    } else if fp.frames >= 2 {
        Some(clustering(
            &fp.counts,
            &format!(
                "/particles frames: {} frames, every {} steps (the base grid holds only sums)",
                fp.frames, cfg.record.frame_every
            ),
        ))
    } else {
        notes.push("clustering: fewer than 2 /particles frames in range and no re-simulation, so no per-sample counts".into());
        None
    };
    let clust_counts = if resim.is_some() {
        Some(&counts)
    } else if fp.frames >= 2 {
        Some(&fp.counts)
    } else {
        None
    };
    let x_ref = opt.x_ref.unwrap_or(0.8 * cfg.domain.lx);
    let m = measure(&g, &counts, clust_counts, d.mean_velocity, x_ref);
    let msd = (fp.msd.followed() > 0).then(|| {
        msd_table(
            &fp.msd,
            cfg.numerics.dt,
            cfg.domain.ly,
            &format!(
                "/particles frames every {} steps; y(0) at first appearance",
                cfg.record.frame_every
            ),
        )
    });
    if msd.is_none() {
        notes.push("MSD: no particle entered during the frames in range".into());
    }
    let left_out = m.lambda.iter().filter(|r| !r.in_fit).count();
    if left_out > 0 {
        notes.push(format!(
            "{left_out} slice(s) with empty intervals (mu undefined, skipped) left out of the Lambda(x) fit"
        ));
    }
    let no_d = m.dispersion.iter().filter(|r| r.d.is_none()).count();
    if no_d > 0 {
        notes.push(format!(
            "D undefined at {no_d} slice(s): fewer than one interval with 0 < rho < 1, or a profile of the wrong sign"
        ));
    }
    if g.dim == 3 {
        notes.push("3D: counts averaged over z first (rho_{i,k} = <N_{i,k}>_z / sum_k <N_{i,k}>_z), as in the paper".into());
    }
    notes.push(
        "D from erfinv(1 - 2 rho_1) = y / (2 sqrt(D x/<u_s>)) fitted through the origin (y from the channel centre); the walls reflect, so the erf profile holds only while the mixing zone is narrower than L_y".into(),
    );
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
        source: source_name,
        resimulation_reason: reason,
        resimulation: resim,
        from_step: from,
        until_step: until,
        start_rule,
        steady,
        samples: counts.samples,
        geometry: g,
        measures: m,
        clustering: clust,
        msd,
        notes,
        snapshot: fp.snapshot,
    })
}
