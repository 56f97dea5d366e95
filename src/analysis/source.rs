//! Where the counts come from: the recorded `/slices` base grid (sums over
//! windows), `/particles` frames (per-frame counts), or re-simulation of
//! the segments between checkpoints (every sampled step), plus the first
//! pass over a recording that finds its cadences, checkpoints and
//! diagnostics.

use super::geometry::{base_map, BaseGrid, Binner, Geometry};
use super::msd::MsdAccumulator;
use crate::config::RunConfig;
use crate::record::wire::{decode, topic, CheckpointMsg, DiagnosticsMsg, ParticlesMsg, SlicesMsg};
use crate::record::{for_each_message, message_step, open_recording};
use crate::replay::recording_config;
use crate::sim::{Setup, Simulation};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Counts per box of a geometry, summed over samples.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Counts {
    /// Summed counts of species 1 per box (index `Geometry::index`).
    pub n1: Vec<u64>,
    /// Summed counts of species 2 per box.
    pub n2: Vec<u64>,
    /// Sum over samples of the squared total count per box (only where
    /// per-sample counts are known: frames, re-simulation).
    pub sumsq: Option<Vec<u64>>,
    /// Samples summed.
    pub samples: u64,
}

impl Counts {
    /// Empty counts for `boxes` boxes.
    pub fn new(boxes: usize, with_squares: bool) -> Self {
        Counts {
            n1: vec![0; boxes],
            n2: vec![0; boxes],
            sumsq: with_squares.then(|| vec![0; boxes]),
            samples: 0,
        }
    }

    /// Adds another set of counts of the same geometry.
    pub fn add(&mut self, o: &Counts) {
        for (a, b) in self.n1.iter_mut().zip(&o.n1) {
            *a += b;
        }
        for (a, b) in self.n2.iter_mut().zip(&o.n2) {
            *a += b;
        }
        if let (Some(s), Some(t)) = (self.sumsq.as_mut(), o.sumsq.as_ref()) {
            for (a, b) in s.iter_mut().zip(t) {
                *a += b;
            }
        }
        self.samples += o.samples;
    }
}

/// Takes one sample at a time into `Counts`.
pub struct Sampler {
    binner: Binner,
    tmp: Vec<u32>,
    touched: Vec<usize>,
    /// The accumulated counts.
    pub counts: Counts,
}

impl Sampler {
    /// A sampler for `g` on the base grid `base`.
    pub fn new(g: &Geometry, base: &BaseGrid) -> Self {
        Sampler {
            binner: Binner::new(g, base),
            tmp: vec![0; g.boxes()],
            touched: Vec::new(),
            counts: Counts::new(g.boxes(), true),
        }
    }

    /// Counts one particle of the current sample.
    pub fn particle(&mut self, species: u8, pos: &[f64]) {
        let (c, tmp, touched) = (&mut self.counts, &mut self.tmp, &mut self.touched);
        self.binner.for_each_box(pos, |k| {
            if species == 1 {
                c.n1[k] += 1;
            } else {
                c.n2[k] += 1;
            }
            if tmp[k] == 0 {
                touched.push(k);
            }
            tmp[k] += 1;
        });
    }

    /// Closes the current sample.
    pub fn end_sample(&mut self) {
        let sq = self.counts.sumsq.as_mut().expect("sampler keeps squares");
        for &k in &self.touched {
            let t = self.tmp[k] as u64;
            sq[k] += t * t;
            self.tmp[k] = 0;
        }
        self.touched.clear();
        self.counts.samples += 1;
    }
}

/// What the first pass over a recording found.
#[derive(Clone, Debug)]
pub struct RecordingInfo {
    /// The run configuration (attachment).
    pub cfg: RunConfig,
    /// The base grid of `/slices`.
    pub base: BaseGrid,
    /// `/slices` windows: (first sampled step, last step, samples).
    pub windows: Vec<(u64, u64, u32)>,
    /// Base-grid sampling cadence [steps].
    pub sample_every: u64,
    /// `/diagnostics`: (step, particles in the box).
    pub diagnostics: Vec<(u64, u64)>,
    /// Checkpoint steps.
    pub checkpoints: Vec<u64>,
    /// `/particles` frame steps.
    pub frames: Vec<u64>,
    /// First and last step of any message.
    pub first_step: u64,
    /// Last step.
    pub last_step: u64,
}

#[derive(Deserialize)]
struct SliceHead {
    step: u64,
    first_step: u64,
    sample_every: u64,
    samples: u32,
    grid: Vec<u32>,
    lengths: Vec<f64>,
}

/// Reads the identity, cadences, checkpoints and diagnostics of a recording
/// (one streaming pass, decoding only small headers).
pub fn scan_recording(path: &Path) -> Result<RecordingInfo, String> {
    let (_r, _meta, toml) = open_recording(path).map_err(|e| e.to_string())?;
    let cfg = recording_config(&toml)?;
    let dim = cfg.dim;
    let mut lengths = vec![cfg.domain.lx, cfg.domain.ly];
    if dim == 3 {
        lengths.push(cfg.domain.lz.unwrap_or(0.0));
    }
    let base = BaseGrid {
        n: cfg
            .record
            .grid
            .iter()
            .take(dim)
            .map(|&g| g as usize)
            .collect(),
        lengths,
    };
    let mut info = RecordingInfo {
        sample_every: cfg.record.sample_every,
        cfg,
        base,
        windows: Vec::new(),
        diagnostics: Vec::new(),
        checkpoints: Vec::new(),
        frames: Vec::new(),
        first_step: u64::MAX,
        last_step: 0,
    };
    for_each_message(path, |t, _, _, data| {
        let step = message_step(&data).ok_or_else(|| format!("{t} message without a step"))?;
        info.first_step = info.first_step.min(step);
        info.last_step = info.last_step.max(step);
        match t {
            topic::SLICES => {
                let h: SliceHead =
                    decode(&data).map_err(|e| format!("/slices at step {step}: {e}"))?;
                let grid: Vec<usize> = h.grid.iter().map(|&g| g as usize).collect();
                if grid != info.base.n || h.lengths != info.base.lengths {
                    return Err(format!(
                        "/slices at step {} has grid {:?} over {:?} m, the config says {:?} over {:?} m",
                        h.step, grid, h.lengths, info.base.n, info.base.lengths
                    ));
                }
                info.sample_every = h.sample_every;
                info.windows.push((h.first_step, h.step, h.samples));
            }
            topic::DIAGNOSTICS => {
                let d: DiagnosticsMsg =
                    decode(&data).map_err(|e| format!("/diagnostics at step {step}: {e}"))?;
                info.diagnostics.push((d.step, d.species.iter().sum()));
            }
            topic::CHECKPOINT => info.checkpoints.push(step),
            topic::PARTICLES => info.frames.push(step),
            _ => {}
        }
        Ok(true)
    })?;
    if info.first_step == u64::MAX {
        return Err(format!("{} holds no messages", path.display()));
    }
    Ok(info)
}

/// Steady state as detected from `/diagnostics`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Steady {
    /// Where the analysis starts by default [step].
    pub step: u64,
    /// First step from which the particle count stays within `tolerance`
    /// of its mean over the rest of the run.
    pub count_step: u64,
    /// One transit L_x/<u_s> [steps].
    pub transit_steps: u64,
    /// Mean particle count from `count_step` on.
    pub mean_count: f64,
    /// Relative tolerance used: max(3 %, 2/sqrt(mean)).
    pub tolerance: f64,
    /// Largest relative deviation of the count from `mean_count` after `count_step`.
    pub max_deviation: f64,
}

/// Detects the steady state: the first diagnostics step `s` from which the
/// particle count stays within max(3 %, 2/sqrt(N)) of its mean over
/// [s, end], and at least one transit after the first step. `None` if the
/// count never settles.
pub fn detect_steady(diag: &[(u64, u64)], first_step: u64, transit_steps: u64) -> Option<Steady> {
    let n = diag.len();
    if n == 0 {
        return None;
    }
    // Suffix sums, minima and maxima.
    let mut sum = vec![0.0f64; n + 1];
    let mut mn = vec![u64::MAX; n + 1];
    let mut mx = vec![0u64; n + 1];
    for i in (0..n).rev() {
        let c = diag[i].1;
        sum[i] = sum[i + 1] + c as f64;
        mn[i] = mn[i + 1].min(c);
        mx[i] = mx[i + 1].max(c);
    }
    let mut found = None;
    for i in 0..n {
        let mean = sum[i] / (n - i) as f64;
        if mean <= 0.0 {
            continue;
        }
        let tol = 0.03f64.max(2.0 / libm::sqrt(mean));
        let dev = (mx[i] as f64 - mean).max(mean - mn[i] as f64) / mean;
        if dev <= tol {
            found = Some((i, mean, tol, dev));
            break;
        }
    }
    let (i, mean, tol, dev) = found?;
    let count_step = if i == 0 { first_step } else { diag[i].0 };
    let step = count_step.max(first_step + transit_steps);
    Some(Steady {
        step,
        count_step,
        transit_steps,
        mean_count: mean,
        tolerance: tol,
        max_deviation: dev,
    })
}

/// Sums the `/slices` windows lying within (from, until] into the
/// geometry's boxes. Returns the counts and the steps actually covered.
pub fn counts_from_base(
    path: &Path,
    g: &Geometry,
    base: &BaseGrid,
    from: u64,
    until: u64,
) -> Result<Counts, String> {
    let map = base_map(g, base)?;
    let mut c = Counts::new(g.boxes(), false);
    let (nxb, nyb) = (base.n[0], base.n[1]);
    let nzb = if g.dim == 3 { base.n[2] } else { 1 };
    // Per base column, the slices it feeds.
    let mut feeds: Vec<Vec<usize>> = vec![Vec::new(); nxb];
    for (s, &(ia, ib)) in map.columns.iter().enumerate() {
        for f in feeds.iter_mut().take(ib).skip(ia) {
            f.push(s);
        }
    }
    for_each_message(path, |t, _, _, data| {
        if t != topic::SLICES {
            return Ok(true);
        }
        let step = message_step(&data).unwrap_or(0);
        if step > until {
            return Ok(false);
        }
        let m: SlicesMsg = decode(&data).map_err(|e| format!("/slices at step {step}: {e}"))?;
        if m.first_step <= from || m.samples == 0 {
            return Ok(true);
        }
        for iz in 0..nzb {
            let jz = iz / map.per_z;
            for iy in 0..nyb {
                let jy = iy / map.per_y;
                let row = nxb * (iy + nyb * iz);
                for (ix, slices) in feeds.iter().enumerate() {
                    if slices.is_empty() {
                        continue;
                    }
                    let (a, b) = (m.counts1[row + ix] as u64, m.counts2[row + ix] as u64);
                    if a == 0 && b == 0 {
                        continue;
                    }
                    for &s in slices {
                        let k = g.index(s, jy, jz);
                        c.n1[k] += a;
                        c.n2[k] += b;
                    }
                }
            }
        }
        c.samples += m.samples as u64;
        Ok(true)
    })?;
    Ok(c)
}

/// A frame kept for the snapshot figure (positions projected on x-y).
#[derive(Clone, Debug, Serialize)]
pub struct Snapshot {
    /// Step of the frame.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// x [m].
    pub x: Vec<f64>,
    /// y [m].
    pub y: Vec<f64>,
    /// Species (1 or 2).
    pub species: Vec<u8>,
}

/// What one pass over the frames gives.
pub struct FramePass {
    /// Per-frame counts of frames in (from, until] with step % every == 0.
    pub counts: Counts,
    /// Frames counted.
    pub frames: u64,
    /// The lateral MSD accumulator (frames in [from, until]).
    pub msd: MsdAccumulator,
    /// The last frame at or before `until`.
    pub snapshot: Option<Snapshot>,
}

/// Streams the `/particles` frames: per-frame counts at the geometry (for
/// the clustering measure and as an independent check), the lateral MSD by
/// particle id, and the snapshot.
pub fn frame_pass(
    path: &Path,
    g: &Geometry,
    base: &BaseGrid,
    from: u64,
    until: u64,
    every: u64,
) -> Result<FramePass, String> {
    let dim = g.dim;
    let mut sampler = Sampler::new(g, base);
    let mut msd = MsdAccumulator::new();
    let mut frames = 0u64;
    let mut last: Option<Vec<u8>> = None;
    for_each_message(path, |t, _, _, data| {
        if t != topic::PARTICLES {
            return Ok(true);
        }
        let step = message_step(&data).unwrap_or(0);
        if step > until {
            return Ok(false);
        }
        if step < from {
            last = Some(data);
            return Ok(true);
        }
        let m: ParticlesMsg =
            decode(&data).map_err(|e| format!("/particles at step {step}: {e}"))?;
        if m.pos.len() != m.id.len() * dim || m.species.len() != m.id.len() {
            return Err(format!("/particles at step {step}: array lengths disagree"));
        }
        if step > from && step.is_multiple_of(every) {
            for (i, &sp) in m.species.iter().enumerate() {
                sampler.particle(sp, &m.pos[i * dim..(i + 1) * dim]);
            }
            sampler.end_sample();
            frames += 1;
        }
        msd.frame(step, &m.id, |i| m.pos[i * dim + 1]);
        last = Some(data);
        Ok(true)
    })?;
    let snapshot = match last {
        Some(d) => {
            let m: ParticlesMsg = decode(&d).map_err(|e| format!("/particles: {e}"))?;
            let n = m.id.len();
            Some(Snapshot {
                step: m.step,
                time: m.time,
                x: (0..n).map(|i| m.pos[i * dim]).collect(),
                y: (0..n).map(|i| m.pos[i * dim + 1]).collect(),
                species: m.species,
            })
        }
        None => None,
    };
    Ok(FramePass {
        counts: sampler.counts,
        frames,
        msd,
        snapshot,
    })
}

/// What re-simulation did.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ResimInfo {
    /// Segments re-simulated (each verified bit for bit at its end).
    pub segments: usize,
    /// Steps simulated.
    pub steps: u64,
    /// Steps between samples.
    pub sample_every: u64,
    /// Wall time [s].
    pub seconds: f64,
}

struct Job {
    start: CheckpointMsg,
    end: u64,
    end_hash: String,
}

fn resim_segment<const D: usize>(
    cfg: &RunConfig,
    g: &Geometry,
    base: &BaseGrid,
    job: &Job,
    from: u64,
    until: u64,
    every: u64,
) -> Result<Counts, String> {
    let state = job.start.to_state::<D>()?;
    let mut sim = Simulation::from_state(Setup::<D>::new(cfg), state);
    let mut sampler = Sampler::new(g, base);
    while sim.step_index() < job.end {
        sim.step()
            .map_err(|e| format!("re-simulating from step {}: {e}", job.start.step))?;
        let s = sim.step_index();
        if s > from && s <= until && s.is_multiple_of(every) {
            sim.for_each_alive(|sp, x| sampler.particle(sp, x.as_slice()));
            sampler.end_sample();
        }
    }
    let h = sim.state().hash_hex();
    if h != job.end_hash {
        return Err(format!(
            "re-simulation of the segment {}..{} does not reproduce the recorded checkpoint at step {} (state hash {h}, recorded {}): the recording and this chanmix disagree",
            job.start.step, job.end, job.end, job.end_hash
        ));
    }
    Ok(sampler.counts)
}

/// Re-simulates the segments between checkpoints that cover (from, until]
/// in parallel, sampling every `every` steps, and verifies each segment's
/// end against the recorded checkpoint bit for bit. A reader thread streams
/// the segments' checkpoints through a channel of `batch` places; each idle
/// worker takes the next, so reading overlaps simulation and no segment
/// waits for a batch to finish (memory: about `batch` + threads checkpoints).
/// The sums are integer counts, so the order of completion cannot matter.
#[allow(clippy::too_many_arguments)]
pub fn counts_by_resimulation(
    path: &Path,
    cfg: &RunConfig,
    g: &Geometry,
    base: &BaseGrid,
    from: u64,
    until: u64,
    every: u64,
    batch: usize,
) -> Result<(Counts, ResimInfo), String> {
    let t0 = std::time::Instant::now();
    let mut total = Counts::new(g.boxes(), true);
    let mut info = ResimInfo {
        segments: 0,
        steps: 0,
        sample_every: every,
        seconds: 0.0,
    };
    let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(batch.max(1));
    let (read, results) = std::thread::scope(|scope| {
        let reader = scope.spawn(move || -> Result<bool, String> {
            let mut open: Option<CheckpointMsg> = None;
            let mut done = false;
            for_each_message(path, |t, _, _, data| {
                if t != topic::CHECKPOINT {
                    return Ok(true);
                }
                let step = message_step(&data).unwrap_or(0);
                // A segment (c_i, c_{i+1}] is needed if it overlaps (from, until].
                let ck: Option<CheckpointMsg> = if step < until || open.is_some() {
                    Some(decode(&data).map_err(|e| format!("checkpoint at step {step}: {e}"))?)
                } else {
                    None
                };
                if let Some(prev) = open.take() {
                    let ck = ck.as_ref().expect("decoded");
                    if step > from {
                        let job = Job {
                            start: prev,
                            end: step,
                            end_hash: ck.state_hash.clone(),
                        };
                        if tx.send(job).is_err() {
                            // The workers stopped (an error): stop reading.
                            return Ok(false);
                        }
                    }
                }
                if step >= until {
                    done = true;
                    return Ok(false);
                }
                open = ck;
                Ok(true)
            })?;
            Ok(done)
        });
        let results: Vec<Result<(u64, Counts), String>> = rx
            .into_iter()
            .par_bridge()
            .map(|j| {
                let c = match g.dim {
                    2 => resim_segment::<2>(cfg, g, base, &j, from, until, every),
                    _ => resim_segment::<3>(cfg, g, base, &j, from, until, every),
                }?;
                Ok((j.end - j.start.step, c))
            })
            .collect();
        let read = reader
            .join()
            .unwrap_or_else(|_| Err("the recording reader thread panicked".into()));
        (read, results)
    });
    for r in results {
        let (steps, c) = r?;
        total.add(&c);
        info.segments += 1;
        info.steps += steps;
    }
    if !read? {
        return Err(format!(
            "--until-step = {until} is beyond the last checkpoint of the recording: steps after it cannot be re-simulated and verified"
        ));
    }
    info.seconds = t0.elapsed().as_secs_f64();
    Ok((total, info))
}
