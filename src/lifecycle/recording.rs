//! A recorded run as a library object: what `chanmix record` and `chanmix
//! resume` are, for a study runner or a test to drive without the CLI.
//!
//! ```no_run
//! use chanmix::config::RunConfig;
//! use chanmix::lifecycle::{RecordOptions, Recording, ResumeOptions, RunOutcome, StopFlag};
//! # fn main() -> chanmix::Result<()> {
//! let cfg = RunConfig::preset("quick-2d", &[])?;
//! cfg.validate(false)?;
//! let stop = StopFlag::new(); // or StopFlag::on_signals()?
//! let opts = RecordOptions { stop: Some(stop.clone()), ..Default::default() };
//! let mut rec = Recording::create("run.mcap".as_ref(), &cfg, 100_000, opts)?;
//! match rec.run(&mut |step| eprintln!("step {step}"))? {
//!     RunOutcome::Reached => println!("{:?}", rec.finish()?),
//!     RunOutcome::StopRequested(why) => {
//!         let stopped = rec.suspend(why)?; // run.mcap.partial, resumable
//!         let mut again = Recording::resume(&stopped.partial, ResumeOptions::default())?;
//!         again.run(&mut |_| {})?;
//!         again.finish()?; // run.mcap, byte-identical to an uninterrupted run
//!     }
//! }
//! # Ok(()) }
//! ```
//!
//! The file is written as `out.partial` under a lock ([`crate::output`]) and
//! renamed by [`Recording::finish`]. The simulation runs on the caller's
//! rayon pool (`pool.install(|| ...)`); results do not depend on its size.

use super::options::{RecordOptions, ResumeOptions};
use super::resume::{check_steps, resumable, ResumePlan};
use super::stop::StopFlag;
use crate::config::RunConfig;
use crate::error::{Error, OutputError, Result, StopReason};
use crate::output::{lock_input, partial_path, Claim, Output};
use crate::record::identity::{self, run_meta};
use crate::record::observer::{Message, Observer};
use crate::record::wire::{CheckpointMsg, Topic, WindowWire};
use crate::record::writer::{Background, Recorder, SyncFile};
use crate::record::{scan, MessageStream};
use crate::sim::{AnySim, Diagnostics, Flow};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How often (in steps) the wall-time deadline is looked at.
const DEADLINE_POLL_STEPS: u32 = 64;
/// How often (in steps) the progress callback is called.
const PROGRESS_STEPS: u64 = 1000;

/// What [`Recording::run_until`] ended with.
#[derive(Clone, Debug, PartialEq)]
pub enum RunOutcome {
    /// The requested step was reached.
    Reached,
    /// A stop was requested; call [`Recording::suspend`] to keep the run resumable.
    StopRequested(StopReason),
}

/// A finished recording.
#[derive(Clone, Debug)]
pub struct Summary {
    /// The recording.
    pub path: PathBuf,
    /// The step it was created or resumed at.
    pub from_step: u64,
    /// Its last step.
    pub steps: u64,
    /// Its size [bytes].
    pub bytes: u64,
    /// Wall time since it was created or resumed [s].
    pub seconds: f64,
    /// Diagnostics of the last step.
    pub diagnostics: Diagnostics,
}

pub use crate::error::Stopped;

/// A run being recorded.
pub struct Recording {
    cfg: RunConfig,
    sim: AnySim,
    obs: Observer,
    writer: Background<SyncFile>,
    output: Output,
    target: u64,
    from: u64,
    opts: RecordOptions,
    /// A `.partial` input that the finished output supersedes.
    consumed_input: Option<PathBuf>,
    /// A shared lock on a resumed input, held for the life of the resume:
    /// a writer of the input holds it exclusively, so a resume of a file
    /// that is still being recorded is refused, and no writer can start on
    /// an input while it is being resumed.
    _input_lock: Option<crate::output::FileLock>,
    warnings: Vec<String>,
    started: Instant,
}

/// Where a resume starts: a checkpoint, or a stop point with its open window.
enum ResumePoint {
    Checkpoint(CheckpointMsg),
    Stop(CheckpointMsg, WindowWire),
}

impl ResumePoint {
    fn checkpoint(&self) -> &CheckpointMsg {
        match self {
            ResumePoint::Checkpoint(c) | ResumePoint::Stop(c, _) => c,
        }
    }
}

impl Recording {
    /// Starts recording `cfg` (validated by the caller, who decides about
    /// `--force`) into `out` for `target` steps: claims `out.partial`,
    /// writes the identity records and the messages of step 0.
    pub fn create(out: &Path, cfg: &RunConfig, target: u64, opts: RecordOptions) -> Result<Self> {
        let mut warnings = cfg.validate(true)?;
        check_steps("steps", target)?;
        let target = cfg.synchronised_at_or_after(target);
        warnings.extend(cfg.check_cost(target, rayon::current_num_threads(), opts.force)?);
        let meta = run_meta(cfg, target)?;
        let mut obs = Observer::of(cfg)?;
        let claim = Claim {
            overwrite: opts.overwrite,
            reuse_partial: false,
            disposable: false,
        };
        let output = Output::claim(out, &partial_path(out), claim).map_err(|e| match e {
            // Offer `resume` only for a partial it can continue.
            OutputError::PartialExists { partial } if !resumable(&partial) => {
                OutputError::PartialUnresumable { partial }
            }
            e => e,
        })?;
        let rec = Recorder::create(SyncFile::new(output.file()?), &meta, &cfg.to_toml())?;
        let mut writer = Background::spawn(rec)?;
        let mut sim = AnySim::new(cfg)?;
        for m in obs.observe(&mut sim, true, target == 0) {
            writer.write(m)?;
        }
        Ok(Recording {
            cfg: cfg.clone(),
            sim,
            obs,
            writer,
            output,
            target,
            from: 0,
            opts,
            consumed_input: None,
            _input_lock: None,
            warnings,
            started: Instant::now(),
        })
    }

    /// Continues a recording (complete, `.partial`, truncated or stopped)
    /// from its last resume point or `opts.from_step`: reads its index once,
    /// checks the checkpoint against the configuration, copies every message
    /// up to it into the new output and continues the run there. The result
    /// is byte-identical to the uninterrupted run.
    pub fn resume(input: &Path, opts: ResumeOptions) -> Result<Self> {
        let input_lock = Some(lock_input(input)?);
        let s = scan(input)?;
        let plan = ResumePlan::of(input, &s, &opts)?;
        let id = s.identity()?;
        let ResumePlan {
            from,
            from_stop,
            recorded,
            cfg,
            until,
            out,
            partial,
            same_as_input,
            superseded,
            mut warnings,
        } = plan;
        let point = if from_stop {
            let stop = s.read_stop()?.ok_or_else(|| Error::NotResumable {
                path: input.to_path_buf(),
                why: format!("the stop point at step {from} cannot be read"),
            })?;
            ResumePoint::Stop(stop.checkpoint, stop.window)
        } else {
            ResumePoint::Checkpoint(s.read_checkpoint(from)?)
        };
        // A damaged checkpoint is refused before the output is opened.
        let mut sim = point.checkpoint().to_sim(&cfg)?;
        let mut problems = point.checkpoint().problems(&cfg);
        problems.extend(recorded.diff(&cfg));
        if !problems.is_empty() {
            if !opts.force {
                return Err(Error::ConfigMismatch {
                    step: from,
                    problems,
                });
            }
            warnings.push(format!(
                "warning: continuing despite differences; the result is NOT bit-identical to the original run:\n{}",
                problems.iter().map(|p| format!("  {p}")).collect::<Vec<_>>().join("\n")
            ));
        }
        let claim = Claim {
            overwrite: opts.record.overwrite || same_as_input,
            reuse_partial: true,
            disposable: false,
        };
        let output = Output::claim(&out, &partial, claim)?;
        let mut meta = run_meta(&cfg, until)?;
        // The copied steps keep the configurations that made them: after a
        // forced resume with another one, the copied checkpoints carry the
        // old hash, and re-simulating them needs the old config (see
        // `Identity`); so does every later resume of the result.
        let eras = id.eras_until(from, &cfg.hash_hex());
        let era_configs = identity::eras_meta(&eras, &mut meta.fields);
        let start = || -> Result<Background<SyncFile>> {
            let mut rec = Recorder::create_with(
                SyncFile::new(output.file()?),
                &meta,
                &era_configs,
                &cfg.to_toml(),
            )?;
            copy_until(input, from, from_stop, &mut rec)?;
            Ok(Background::spawn(rec)?)
        };
        let mut writer = match start() {
            Ok(w) => w,
            Err(e) => {
                // Nothing of the new file is of use yet (the input is whole).
                output.discard();
                return Err(e);
            }
        };
        let mut obs = Observer::of(&cfg)?;
        if let ResumePoint::Stop(_, w) = &point {
            obs.restore_window(w, from)?;
            if until == from {
                // The run ends where it stopped: its last step needs the
                // checkpoint that the cadence did not write there.
                writer.write(obs.checkpoint_message(&mut sim))?;
            }
        }
        Ok(Recording {
            cfg,
            sim,
            obs,
            writer,
            output,
            target: until,
            from,
            opts: opts.record,
            consumed_input: superseded,
            _input_lock: input_lock,
            warnings,
            started: Instant::now(),
        })
    }

    /// Steps the run to `step` (at most the target), writing every observed
    /// message; `progress` gets the step every 1000 steps. Returns early,
    /// after finishing the current step, when a stop is requested. With the
    /// multistep integrator, `step` and the stop are carried to the next
    /// synchronised step (`RunConfig::synchronised_at_or_after`).
    pub fn run_until(&mut self, step: u64, progress: &mut dyn FnMut(u64)) -> Result<RunOutcome> {
        let target = self.target;
        let step = self.cfg.synchronised_at_or_after(step);
        let (obs, writer) = (&mut self.obs, &mut self.writer);
        let (stop, deadline) = (&self.opts.stop, &self.opts.deadline);
        let mut reason = None;
        let mut polls = 0u32;
        self.sim.advance(step.min(target), |sim| -> Result<Flow> {
            let s = sim.step_index();
            for m in obs.observe(sim, false, s == target) {
                writer.write(m)?;
            }
            if s.is_multiple_of(PROGRESS_STEPS) {
                progress(s);
            }
            if s == target {
                return Ok(Flow::Continue);
            }
            if reason.is_none() {
                reason = stop.as_ref().and_then(StopFlag::requested);
            }
            polls += 1;
            if reason.is_none() && polls.is_multiple_of(DEADLINE_POLL_STEPS) {
                reason = deadline
                    .as_ref()
                    .filter(|d| d.passed())
                    .map(|d| StopReason::WallTime(d.source.clone()));
            }
            Ok(if reason.is_some() && sim.synchronised() {
                Flow::Break
            } else {
                Flow::Continue
            })
        })?;
        Ok(match reason {
            Some(r) => RunOutcome::StopRequested(r),
            None => RunOutcome::Reached,
        })
    }

    /// Steps the run to its target (see [`Recording::run_until`]).
    pub fn run(&mut self, progress: &mut dyn FnMut(u64)) -> Result<RunOutcome> {
        self.run_until(self.target, progress)
    }

    /// Finishes the file at the target (summary, index, footer, fsync),
    /// renames it to its final name and removes a `.partial` input that it
    /// supersedes.
    pub fn finish(self) -> Result<Summary> {
        let step = self.sim.step_index();
        if step != self.target {
            return Err(Error::Usage(format!(
                "finish() at step {step}, before the target step {}: call run() first",
                self.target
            )));
        }
        let Recording {
            mut sim,
            writer,
            output,
            from,
            consumed_input,
            started,
            ..
        } = self;
        let diagnostics = sim.diagnostics();
        drop(writer.finish()?);
        let path = output.commit()?;
        if let Some(input) = consumed_input {
            if input.exists() {
                std::fs::remove_file(&input).map_err(|e| Error::io("cannot remove", &input, e))?;
            }
        }
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        Ok(Summary {
            path,
            from_step: from,
            steps: step,
            bytes,
            seconds: started.elapsed().as_secs_f64(),
            diagnostics,
        })
    }

    /// Stops here, resumably: writes a `/stop` resume point at the current
    /// step (the full state and the open `/slices` window), ends and syncs
    /// the file, and leaves it as `.partial` for [`Recording::resume`].
    pub fn suspend(self, reason: StopReason) -> Result<Stopped> {
        let Recording {
            mut sim,
            obs,
            mut writer,
            output,
            ..
        } = self;
        writer.write(obs.stop_message(&mut sim, &reason.to_string()))?;
        drop(writer.finish()?);
        Ok(Stopped {
            step: sim.step_index(),
            reason,
            partial: output.partial().to_path_buf(),
        })
    }

    /// The current step.
    pub fn step(&self) -> u64 {
        self.sim.step_index()
    }

    /// The step the run ends at.
    pub fn target(&self) -> u64 {
        self.target
    }

    /// The step it was created (0) or resumed at.
    pub fn from_step(&self) -> u64 {
        self.from
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        self.output.path()
    }

    /// The partial being written.
    pub fn partial(&self) -> &Path {
        self.output.partial()
    }

    /// The configuration being run.
    pub fn config(&self) -> &RunConfig {
        &self.cfg
    }

    /// Warnings for what `force` allowed (print them).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }
}

/// Copies the messages of `input` up to its resume point at step `from`
/// (the checkpoint there, or the messages of the step before a `/stop`,
/// which is not copied), stopping before any later, possibly damaged, chunk.
fn copy_until(
    input: &Path,
    from: u64,
    from_stop: bool,
    rec: &mut Recorder<SyncFile>,
) -> Result<()> {
    let mut s = MessageStream::open(input)?;
    while let Some(m) = s.next_message()? {
        let step = m.step;
        if m.topic == Topic::Stop {
            if from_stop && step == from {
                break;
            }
            continue;
        }
        if step > from {
            break;
        }
        let last = !from_stop && step == from && m.topic == Topic::Checkpoint;
        rec.write(&Message {
            topic: m.topic,
            step,
            log_time: m.log_time,
            data: m.data,
        })?;
        if last {
            break;
        }
    }
    Ok(())
}
