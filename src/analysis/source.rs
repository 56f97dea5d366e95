//! Where the counts come from: the recorded `/slices` base grid (sums over
//! windows), `/particles` frames (per-frame counts), or re-simulation of
//! the segments between checkpoints (every sampled step), plus the first
//! pass over a recording that finds its cadences, checkpoints and
//! diagnostics.

use super::geometry::{base_map, BaseGrid, Binner, Geometry};
use super::msd::MsdAccumulator;
use crate::config::RunConfig;
use crate::error::{Error, Result};
use crate::record::wire::{DiagnosticsMsg, ParticlesMsg, SlicesMsg, Topic};
use crate::record::{for_each_on, MessageStream};
use crate::replay::{run_parallel, Job, SegmentOptions, Segments};
use crate::sim::Flow;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Counts per box of a geometry, summed over samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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
    /// `/diagnostics` whole, for the counter rates ([`super::dynamics`]).
    pub counters: Vec<DiagnosticsMsg>,
    /// Checkpoint steps.
    pub checkpoints: Vec<u64>,
    /// `/particles` frame steps.
    pub frames: Vec<u64>,
    /// First and last step of any message.
    pub first_step: u64,
    /// Last step.
    pub last_step: u64,
    /// What keeps the recording from being complete (empty if it is).
    pub missing: Vec<String>,
    /// The recording's checked identity: which configuration made which
    /// steps (a recording resumed with `--force` holds several).
    pub identity: crate::record::Identity,
}

/// Reads the identity, cadences, checkpoints and diagnostics of a recording
/// in one streaming pass that checks it whole: every CRC, the order of the
/// messages, the invariants of every message, and the summary.
pub fn scan_recording(path: &Path) -> Result<RecordingInfo> {
    let mut st = MessageStream::open(path)?;
    let id = st.identity().clone();
    let cfg = id.cfg.clone();
    let base = BaseGrid {
        n: id.expect.grid.iter().map(|&g| g as usize).collect(),
        lengths: cfg.domain.lengths(),
    };
    let mut info = RecordingInfo {
        sample_every: id.expect.cadences.sample_every,
        cfg,
        base,
        windows: Vec::new(),
        diagnostics: Vec::new(),
        counters: Vec::new(),
        checkpoints: Vec::new(),
        frames: Vec::new(),
        first_step: u64::MAX,
        last_step: 0,
        missing: Vec::new(),
        identity: id.clone(),
    };
    let mut stopped = None;
    while let Some(m) = st.next_message()? {
        let step = m.step;
        info.first_step = info.first_step.min(step);
        info.last_step = info.last_step.max(step);
        match m.topic {
            Topic::Slices => {
                let h: SlicesMsg = m.decode_checked(&id.expect)?;
                info.windows.push((h.first_step, h.step, h.samples));
            }
            Topic::Diagnostics => {
                let d: DiagnosticsMsg = m.decode_checked(&id.expect)?;
                info.diagnostics.push((d.step, d.species.iter().sum()));
                info.counters.push(d);
            }
            Topic::Checkpoint => info.checkpoints.push(step),
            Topic::Particles => info.frames.push(step),
            Topic::Stop => stopped = Some(step),
            Topic::Tracers | Topic::Foxglove => {}
        }
        // Every message's content (slices and diagnostics were checked as
        // they were decoded): nothing the analysis reads later, or that
        // makes the recording what it is, breaks its channel's invariants.
        if !matches!(m.topic, Topic::Slices | Topic::Diagnostics) {
            m.check(&id.expect)?;
        }
    }
    if info.first_step == u64::MAX {
        return Err(Error::NotResumable {
            path: path.to_path_buf(),
            why: "holds no messages to analyse".into(),
        });
    }
    let damage = st
        .reader_mut()
        .check_summary()
        .err()
        .map(|e| format!("the summary or footer is damaged ({e})"));
    info.missing = crate::record::scan::incomplete(
        damage,
        stopped.map(|s| (s, None)),
        info.checkpoints.last().copied(),
        id.target,
    );
    Ok(info)
}

/// Steady state as detected from `/diagnostics`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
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
/// geometry's boxes (which must lie on the base grid).
pub fn counts_from_base(
    path: &Path,
    g: &Geometry,
    base: &BaseGrid,
    from: u64,
    until: u64,
) -> Result<Counts> {
    let map = base_map(g, base).map_err(super::AnalysisError::NeedsResimulation)?;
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
    for_each_on(path, Topic::Slices, until, |id, msg| {
        let m: SlicesMsg = msg.decode_checked(&id.expect)?;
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
#[derive(Clone, Debug, Serialize, Deserialize)]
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
    /// The x range drawn [m] (None: the whole box): a figure of a long
    /// box shows a section of it, as the paper's Fig. 1 does.
    #[serde(default)]
    pub x_window: Option<(f64, f64)>,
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
/// the clustering measure and as an independent check), the lateral MSD
/// since entry (into `msd`), and the snapshot.
pub fn frame_pass(
    path: &Path,
    g: &Geometry,
    base: &BaseGrid,
    (from, until): (u64, u64),
    every: u64,
    mut msd: MsdAccumulator,
) -> Result<FramePass> {
    let dim = g.dim;
    let mut sampler = Sampler::new(g, base);
    let mut frames = 0u64;
    let mut last: Option<crate::record::Recorded> = None;
    let mut expect = None;
    for_each_on(path, Topic::Particles, until, |id, msg| {
        let step = msg.step;
        expect.get_or_insert_with(|| id.expect.clone());
        if step < from {
            last = Some(msg);
            return Ok(true);
        }
        let m: ParticlesMsg = msg.decode_checked(&id.expect)?;
        if step > from && step.is_multiple_of(every) {
            for (i, &sp) in m.species.iter().enumerate() {
                sampler.particle(sp, &m.pos[i * dim..(i + 1) * dim]);
            }
            sampler.end_sample();
            frames += 1;
        }
        msd.frame(&super::msd::FrameView {
            step,
            dim,
            id: &m.id,
            pos: &m.pos,
            entry_step: &m.entry_step,
            entry_pos: &m.entry_pos,
            reflections: &m.reflections,
        });
        last = Some(msg);
        Ok(true)
    })?;
    let snapshot = match (last, expect) {
        (Some(d), Some(e)) => {
            let m: ParticlesMsg = d.decode_checked(&e)?;
            let n = m.id.len();
            Some(Snapshot {
                step: m.step,
                time: m.time,
                x: (0..n).map(|i| m.pos[i * dim]).collect(),
                y: (0..n).map(|i| m.pos[i * dim + 1]).collect(),
                species: m.species,
                x_window: None,
            })
        }
        _ => None,
    };
    Ok(FramePass {
        counts: sampler.counts,
        frames,
        msd,
        snapshot,
    })
}

/// What re-simulation did.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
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

/// Re-simulates the segments between checkpoints that cover (from, until]
/// in parallel (the pipeline of [`crate::replay`]), sampling every `every`
/// steps, and verifies each segment's end against the recorded checkpoint
/// bit for bit. The sums are integer counts, so the order in which segments
/// finish cannot matter.
pub fn counts_by_resimulation(
    path: &Path,
    g: &Geometry,
    base: &BaseGrid,
    from: u64,
    until: u64,
    every: u64,
) -> Result<(Counts, ResimInfo)> {
    let t0 = std::time::Instant::now();
    let segments = Segments::open(
        path,
        SegmentOptions {
            from,
            until,
            messages: false,
            initial: false,
            tail: false,
        },
    )?;
    let (parts, segments) = run_parallel(
        segments,
        |job| {
            let Job::Segment(seg) = job else {
                return Ok(None);
            };
            let mut sampler = Sampler::new(g, base);
            // Not the start state: it is the previous segment's last step.
            seg.resimulate(false, |sim: &mut crate::sim::AnySim| -> Result<Flow> {
                let s = sim.step_index();
                if s > from && s <= until && s.is_multiple_of(every) {
                    sim.for_each_alive(|sp, x| sampler.particle(sp, x));
                    sampler.end_sample();
                }
                Ok(Flow::Continue)
            })?;
            Ok(Some((seg.end_step() - seg.start.step, sampler.counts)))
        },
        |_| false,
    )?;
    segments.require_reached(until)?;
    let mut total = Counts::new(g.boxes(), true);
    let mut info = ResimInfo {
        segments: 0,
        steps: 0,
        sample_every: every,
        seconds: 0.0,
    };
    for (steps, c) in parts.into_iter().flatten() {
        total.add(&c);
        info.segments += 1;
        info.steps += steps;
    }
    info.seconds = t0.elapsed().as_secs_f64();
    Ok((total, info))
}
