//! Recordings as viewers read them: extended XYZ (OVITO, ASE), VTK XML
//! unstructured grids with a `.pvd` time series (ParaView), and a Foxglove
//! MCAP with `foxglove.PointCloud` frames.
//!
//! Frames come from the recording's `/particles` channel, or, with
//! [`Source::Resimulate`], from a re-simulation of the segments between its
//! checkpoints (each segment's end is checked against the recorded
//! checkpoint bit for bit, as `analyze` does), so that a run recorded with
//! sparse frames can still be watched at any cadence. Frames are streamed
//! one at a time: memory is one frame whatever the length of the run.
//!
//! Outputs are written beside their final name and renamed into place when
//! complete, so an interrupted or failed export never leaves a file that
//! looks finished, and an existing output is replaced (with `overwrite`)
//! only once its successor is whole.

pub mod foxglove;
pub mod vtu;
pub mod xyz;

use crate::config::RunConfig;
use crate::error::{OutOfRange, Result};
use crate::output::OutputDir;
use crate::record::wire::{ParticlesMsg, Topic};
use crate::record::{for_each_on, Identity};
use crate::replay::{Job, SegmentOptions, Segments};
use crate::sim::Flow;
use std::path::{Path, PathBuf};

/// The formats `chanmix export` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// One extended-XYZ file, frames one after another.
    Xyz,
    /// One `.vtu` per frame and a `.pvd` collection with the times.
    Vtu,
    /// An MCAP file with `/foxglove/particles` (foxglove.PointCloud, JSON).
    Foxglove,
}

/// Where the frames come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The recorded `/particles` frames.
    Recorded,
    /// Re-simulated from the checkpoints, verified at each segment's end.
    Resimulate,
}

/// What to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// The format.
    pub format: Format,
    /// Frames at steps >= this.
    pub from: u64,
    /// Frames at steps <= this.
    pub until: u64,
    /// Only frames whose step is a multiple of this (None: every recorded
    /// frame; with re-simulation, the recording's `record.frame_every`).
    pub every: Option<u64>,
    /// Recorded frames or re-simulation.
    pub source: Source,
    /// Replace an existing output.
    pub overwrite: bool,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            format: Format::Xyz,
            from: 0,
            until: u64::MAX,
            every: None,
            source: Source::Recorded,
            overwrite: false,
        }
    }
}

/// What an export wrote.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ExportSummary {
    /// The files written (the main file first).
    pub files: Vec<PathBuf>,
    /// Frames written.
    pub frames: u64,
    /// Particles over all frames.
    pub particles: u64,
    /// Bytes written.
    pub bytes: u64,
    /// First and last step written.
    pub steps: Option<(u64, u64)>,
    /// "recorded" or "re-simulated".
    pub source: &'static str,
    /// Wall time [s].
    pub seconds: f64,
}

/// The run facts a writer needs beside the frames.
#[derive(Clone, Debug)]
pub struct RunInfo {
    /// 2 or 3.
    pub dim: usize,
    /// L_x, L_y[, L_z] [m].
    pub lengths: Vec<f64>,
    /// Particle radius [m] (both species).
    pub radius: f64,
    /// Time step [s].
    pub dt: f64,
    /// The recording's file name without extension (names the outputs).
    pub stem: String,
}

impl RunInfo {
    fn of(cfg: &RunConfig, path: &Path) -> Self {
        RunInfo {
            dim: cfg.dim().n(),
            lengths: cfg.domain.lengths(),
            radius: cfg.material.radius,
            dt: cfg.numerics.dt,
            stem: path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "run".into()),
        }
    }
}

/// A format's writer: frames in step order, then `finish`.
pub trait Sink {
    /// Writes one frame.
    fn frame(&mut self, f: &ParticlesMsg) -> Result<()>;
    /// Completes the output (renames it into place); returns the files and
    /// the bytes written.
    fn finish(self: Box<Self>) -> Result<(Vec<PathBuf>, u64)>;
}

/// Exports the frames of the recording at `path` into `out` (a directory
/// for XYZ and VTU, a file for Foxglove). `progress` is called with each
/// frame's step.
pub fn export(
    path: &Path,
    out: &Path,
    opt: &ExportOptions,
    mut progress: impl FnMut(u64),
) -> Result<ExportSummary> {
    let t0 = std::time::Instant::now();
    if opt.every == Some(0) {
        return Err(OutOfRange::new("--every", 0, "must be at least 1 step").into());
    }
    if opt.from > opt.until {
        return Err(OutOfRange::new(
            "--from-step",
            opt.from,
            format!("must not be after --until-step {}", opt.until),
        )
        .into());
    }
    let (_, id) = Identity::open(path)?;
    let info = RunInfo::of(&id.cfg, path);
    let every = opt.every.unwrap_or(match opt.source {
        Source::Recorded => 1,
        Source::Resimulate => id.expect.cadences.frame_every.max(1),
    });
    // The directory the output goes in; made here, and removed again (if
    // still empty) when the export fails or is refused. Declared before the
    // sink, so that it is dropped after the sink has removed its partials.
    let dir = match opt.format {
        Format::Xyz | Format::Vtu => OutputDir::make(out)?,
        Format::Foxglove => match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => OutputDir::make(p)?,
            _ => OutputDir::make(Path::new("."))?,
        },
    };
    let mut sink: Box<dyn Sink> = match opt.format {
        Format::Xyz => Box::new(xyz::XyzSink::create(out, &info, opt.overwrite)?),
        Format::Vtu => Box::new(vtu::VtuSink::create(out, &info, opt.overwrite)?),
        Format::Foxglove => Box::new(foxglove::FoxgloveSink::create(out, &info, opt.overwrite)?),
    };
    let mut frames = 0u64;
    let mut particles = 0u64;
    let mut steps: Option<(u64, u64)> = None;
    let mut emit = |m: &ParticlesMsg| -> Result<()> {
        sink.frame(m)?;
        frames += 1;
        particles += m.id.len() as u64;
        steps = Some((steps.map_or(m.step, |s| s.0), m.step));
        progress(m.step);
        Ok(())
    };
    let source = match opt.source {
        Source::Recorded => {
            recorded_frames(path, opt.from, opt.until, every, &mut emit)?;
            "recorded"
        }
        Source::Resimulate => {
            // The run's end, unless asked for less: a recording whose
            // checkpoints stop short of it (recovered, or still open) is
            // refused rather than exported short.
            let until = opt.until.min(id.target);
            resimulated_frames(path, opt.from, until, every, &mut emit)?;
            "re-simulated"
        }
    };
    if frames == 0 {
        return Err(no_frames(&id, opt, every).into());
    }
    let (files, bytes) = sink.finish()?;
    dir.keep();
    Ok(ExportSummary {
        files,
        frames,
        particles,
        bytes,
        steps,
        source,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn no_frames(id: &Identity, opt: &ExportOptions, every: u64) -> OutOfRange {
    let range = format!(
        "steps {}..={}{}",
        opt.from,
        if opt.until == u64::MAX {
            "end".to_string()
        } else {
            opt.until.to_string()
        },
        if every > 1 {
            format!(" at multiples of {every}")
        } else {
            String::new()
        }
    );
    match opt.source {
        Source::Recorded => OutOfRange::new(
            "--from-step/--until-step/--every",
            &range,
            format!(
                "the recording has no /particles frame there (it records one every {} steps); pass --resimulate to fill frames from the checkpoints",
                id.expect.cadences.frame_every
            ),
        ),
        Source::Resimulate => OutOfRange::new(
            "--from-step/--until-step/--every",
            &range,
            "no step of the re-simulated segments is there (the checkpoints do not cover it)",
        ),
    }
}

/// Streams the recorded `/particles` frames with from <= step <= until and
/// step a multiple of `every`, decoded and checked, to `f`.
pub fn recorded_frames(
    path: &Path,
    from: u64,
    until: u64,
    every: u64,
    f: &mut dyn FnMut(&ParticlesMsg) -> Result<()>,
) -> Result<()> {
    for_each_on(path, Topic::Particles, until, |id, msg| {
        if msg.step < from || !msg.step.is_multiple_of(every) {
            return Ok(true);
        }
        let m: ParticlesMsg = msg.decode_checked(&id.expect)?;
        f(&m)?;
        Ok(true)
    })
}

/// Re-simulates the segments of the recording that cover [from, until] in
/// order, one at a time (memory: one simulation), and gives `f` the frame
/// of every step in range that is a multiple of `every`, built as the
/// recorder builds `/particles` (so a re-simulated frame at a recorded step
/// is the recorded frame, bit for bit). Each segment's end state must hash
/// as the recorded checkpoint, or the export fails with a mismatch; steps
/// past the last checkpoint (up to `until`) fail as out of range.
pub fn resimulated_frames(
    path: &Path,
    from: u64,
    until: u64,
    every: u64,
    f: &mut dyn FnMut(&ParticlesMsg) -> Result<()>,
) -> Result<()> {
    let mut segments = Segments::open(
        path,
        SegmentOptions {
            // Segments overlapping (from - 1, until], so that a frame at
            // `from` itself is inside one.
            from: from.saturating_sub(1),
            until,
            messages: false,
            initial: false,
            tail: false,
        },
    )?;
    let mut last_emitted: Option<u64> = None;
    while let Some(job) = segments.next_job()? {
        let Job::Segment(seg) = job else { continue };
        let wanted = |s: u64, last: Option<u64>| {
            s >= from && s <= until && s.is_multiple_of(every) && last.is_none_or(|l| s > l)
        };
        // A frame at the segment's start too (the first frame may be at a
        // checkpoint); one at a segment boundary is emitted once.
        seg.resimulate(true, |sim: &mut crate::sim::AnySim| -> Result<Flow> {
            let s = sim.step_index();
            if wanted(s, last_emitted) {
                // dt is the same in every configuration of a recording (a
                // resume refuses to change it, even when forced).
                let dt = sim.dt();
                f(&frame_of(sim, dt))?;
                last_emitted = Some(s);
            }
            Ok(Flow::Continue)
        })?;
        if seg.end_step() >= until {
            break;
        }
    }
    segments.require_reached(until)?;
    Ok(())
}

fn frame_of(sim: &mut crate::sim::AnySim, dt: f64) -> ParticlesMsg {
    crate::on_sim!(sim, s => ParticlesMsg::of(s.state(), dt))
}

pub(crate) use crate::output::PartialFile;

pub(crate) use crate::text::exact as f64_text;
