//! Re-simulation from checkpoints. Replay is resume plus comparison.
//!
//! One pipeline serves every caller: [`Segments`] streams a recording as the
//! segments between consecutive checkpoints (each with its starting
//! checkpoint and, when asked, its recorded messages), and [`run_parallel`]
//! re-simulates them on the rayon pool, each idle worker taking the next
//! segment as it is read (so reading overlaps simulation, no batch waits for
//! its slowest member, and about one segment per thread is in memory). Each
//! segment starts with [`CheckpointMsg::to_sim`] and steps with
//! [`AnySim::advance`]; what is checked along the way is the caller's:
//! `replay --verify` compares every message ([`verify`]), `analyze
//! --resimulate` samples each step and checks the end's state hash
//! (`analysis::source`), and `resume` records (`record::Recording`).

pub mod diff;

pub use diff::Difference;

use crate::config::RunConfig;
use crate::error::{Error, Mismatch, MissingEra, Result};
use crate::record::observer::{Message, Observer};
use crate::record::wire::{CheckpointMsg, StopMsg, Topic};
use crate::record::{MessageStream, Recorded};
use crate::sim::{AnySim, Flow};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// How a segment ends.
#[derive(Clone, Debug)]
pub enum End {
    /// At the next checkpoint.
    Checkpoint {
        /// Its step.
        step: u64,
        /// Its recorded state hash.
        state_hash: String,
    },
    /// At a `/stop` resume point (a run stopped early).
    Stop(Box<StopMsg>),
    /// Nowhere: the recording ends after `last_step` without a closing
    /// checkpoint (truncated and recovered, or still being written).
    Open {
        /// Step of the last recorded message.
        last_step: u64,
    },
}

impl End {
    /// The step it is at.
    pub fn step(&self) -> u64 {
        match self {
            End::Checkpoint { step, .. } => *step,
            End::Stop(s) => s.step,
            End::Open { last_step } => *last_step,
        }
    }
}

/// The run between two resume points of a recording.
#[derive(Clone, Debug)]
pub struct Segment {
    /// The checkpoint it starts from.
    pub start: CheckpointMsg,
    /// How it ends.
    pub end: End,
    /// The recorded messages with start < step <= end, in order (empty
    /// unless [`SegmentOptions::messages`]).
    pub messages: Vec<Recorded>,
    /// The configuration that made its steps (see [`Segment::config`]).
    config: Made,
}

/// The eras that made some steps of a recording, or the one whose
/// configuration the recording does not hold (see `Identity::eras_for`).
#[derive(Clone, Debug)]
struct Made {
    eras: std::result::Result<Vec<(u64, Arc<RunConfig>)>, MissingEra>,
    path: Arc<PathBuf>,
}

impl Made {
    fn eras(&self) -> Result<&[(u64, Arc<RunConfig>)]> {
        self.eras.as_deref().map_err(|why| Error::CannotResimulate {
            path: self.path.to_path_buf(),
            why: why.to_string(),
        })
    }

    fn first(&self) -> Result<&RunConfig> {
        Ok(&self.eras()?[0].1)
    }
}

/// The simulation `sim` continued with another configuration, through the
/// canonical state as a resume does (checkpoint -> state -> simulation), so
/// that a re-simulation across a forced resume from a stop point steps as
/// the resumed run did, bit for bit.
fn reconfigured(sim: &mut AnySim, cfg: &RunConfig) -> Result<AnySim> {
    let ck = crate::on_sim!(sim, s => {
        let dt = s.setup.dt;
        CheckpointMsg::of(s.state(), dt, "")
    });
    Ok(ck.to_sim(cfg)?)
}

impl Segment {
    /// The configuration that made its first step, to start a
    /// re-simulation with: the recording's, or the earlier one of a
    /// recording resumed with `--force` and a changed configuration; an
    /// error if the recording lacks it.
    pub fn config(&self) -> Result<&RunConfig> {
        self.config.first()
    }

    /// The simulation at its starting checkpoint (see [`Segment::config`]).
    pub fn start_sim(&self) -> Result<AnySim> {
        Ok(self.start.to_sim(self.config()?)?)
    }

    /// Steps `sim` (from [`Segment::start_sim`]) to the segment's end as
    /// [`AnySim::advance`] does, with the configuration that made each step:
    /// at a forced resume from a stop point inside the segment it continues
    /// with the next configuration, as the resumed run did, and tells
    /// `switch` (the new configuration and the step) so that an observer
    /// can follow.
    pub fn advance(
        &self,
        sim: &mut AnySim,
        mut after: impl FnMut(&mut AnySim) -> Result<Flow>,
        mut switch: impl FnMut(&RunConfig, u64) -> Result<()>,
    ) -> Result<Flow> {
        for (k, (until, cfg)) in self.config.eras()?.iter().enumerate() {
            if k > 0 {
                *sim = reconfigured(sim, cfg)?;
                switch(cfg, sim.step_index())?;
            }
            let until = (*until).min(self.end_step());
            if sim.advance(until, &mut after)? == Flow::Break {
                return Ok(Flow::Break);
            }
        }
        Ok(Flow::Continue)
    }

    /// Re-simulates the segment from its checkpoint to its end, calling
    /// `visit` after every step (and on the start state first if
    /// `at_start`), and checks the end state against the closing checkpoint
    /// ([`Segment::check_end`]): the one way re-simulated frames or counts
    /// are made, so that none is used unchecked. Returns the end state.
    pub fn resimulate(
        &self,
        at_start: bool,
        mut visit: impl FnMut(&mut AnySim) -> Result<Flow>,
    ) -> Result<AnySim> {
        let mut sim = self.start_sim()?;
        if at_start {
            visit(&mut sim)?;
        }
        self.advance(&mut sim, visit, |_, _| Ok(()))?;
        self.check_end(&sim.state_hash())?;
        Ok(sim)
    }

    /// The last step of the segment.
    pub fn end_step(&self) -> u64 {
        self.end.step()
    }

    /// Checks the state a re-simulation of this segment reached, hashed to
    /// `hash`, against the recorded checkpoint that closes it (a segment
    /// closed otherwise has nothing to check here): what makes every use of
    /// re-simulated frames or counts as trustworthy as the recorded ones.
    pub fn check_end(&self, hash: &str) -> Result<()> {
        match &self.end {
            End::Checkpoint { step, state_hash } if hash != state_hash => Err(Error::Mismatch(
                Mismatch::new(
                    *step,
                    format!(
                        "re-simulation of the segment {}..{step} does not reproduce the recorded checkpoint (state hash {hash}, recorded {state_hash}): the recording and this chanmix disagree",
                        self.start.step
                    ),
                )
                .in_topic(Topic::Checkpoint.name())
                .in_field("state_hash"),
            )),
            _ => Ok(()),
        }
    }
}

/// One piece of work of a re-simulation.
#[derive(Clone, Debug)]
pub enum Job {
    /// The messages of step 0, to compare with a fresh start from the
    /// config that made them.
    Initial(Vec<Recorded>, StepZero),
    /// A segment.
    Segment(Box<Segment>),
}

/// What step 0 was made with (see [`Job::Initial`]); named apart from
/// [`crate::config::Initial`], how a channel starts.
#[derive(Clone, Debug)]
pub struct StepZero(Made);

impl StepZero {
    /// The configuration that made step 0 (see [`Segment::config`]).
    pub fn config(&self) -> Result<&RunConfig> {
        self.0.first()
    }
}

impl Job {
    /// The step it ends at (its order in the recording).
    pub fn end_step(&self) -> u64 {
        match self {
            Job::Initial(..) => 0,
            Job::Segment(s) => s.end_step(),
        }
    }
}

/// Which segments a [`Segments`] stream yields.
#[derive(Clone, Copy, Debug)]
pub struct SegmentOptions {
    /// Segments overlapping steps (from, until] only.
    pub from: u64,
    /// See `from`.
    pub until: u64,
    /// Keep each segment's recorded messages (to compare them).
    pub messages: bool,
    /// Also yield step 0's messages ([`Job::Initial`]).
    pub initial: bool,
    /// Also yield a last segment that ends at a stop point or nowhere.
    pub tail: bool,
}

impl SegmentOptions {
    /// Every job, with messages: what a full verification needs.
    pub fn everything() -> Self {
        SegmentOptions {
            from: 0,
            until: u64::MAX,
            messages: true,
            initial: true,
            tail: true,
        }
    }
}

/// A recording streamed as re-simulation jobs (see the module doc).
pub struct Segments {
    stream: MessageStream,
    path: PathBuf,
    opt: SegmentOptions,
    /// The checkpoint the open segment starts from, and its messages so far.
    open: Option<(Recorded, Vec<Recorded>)>,
    /// Messages before the first checkpoint.
    initial: Vec<Recorded>,
    seen_checkpoint: bool,
    seen_message: bool,
    done: bool,
    /// Largest end step of the segments yielded.
    reached: u64,
    /// The last checkpoint read.
    last_checkpoint: Option<u64>,
    /// Whether the data section was read to its end.
    ended: bool,
}

impl Segments {
    /// Opens a recording for re-simulation.
    pub fn open(path: &Path, opt: SegmentOptions) -> Result<Self> {
        Ok(Segments {
            stream: MessageStream::open(path)?,
            path: path.to_path_buf(),
            opt,
            open: None,
            initial: Vec::new(),
            seen_checkpoint: false,
            seen_message: false,
            done: false,
            reached: 0,
            last_checkpoint: None,
            ended: false,
        })
    }

    /// The last step covered by the segments yielded so far.
    pub fn reached(&self) -> u64 {
        self.reached
    }

    /// After the segments were used: an error naming `--until-step` if they
    /// stopped short of `until` (a recovered or still-open recording has no
    /// checkpoint to close the rest), so that nothing re-simulated comes out
    /// short without saying so.
    pub fn require_reached(&self, until: u64) -> Result<()> {
        if self.reached >= until {
            return Ok(());
        }
        Err(crate::error::OutOfRange::new(
            "--until-step",
            until,
            format!(
                "re-simulation needs a closing checkpoint, and the recording's checkpoints reach step {}",
                self.reached
            ),
        )
        .into())
    }

    /// After the whole recording was streamed: what keeps it from being
    /// complete (the summary and footer, a stop, checkpoints short of the
    /// target), or `None` if it was not read to its end.
    pub fn missing(&mut self, stopped: Option<u64>) -> Option<Vec<String>> {
        if !self.ended {
            return None;
        }
        let damage = self
            .stream
            .reader_mut()
            .check_summary()
            .err()
            .map(|e| format!("the summary or footer is damaged ({e})"));
        let m = crate::record::scan::incomplete(
            damage,
            stopped.map(|s| (s, None)),
            self.last_checkpoint,
            self.stream.identity().target,
        );
        Some(m)
    }

    fn wanted(&self, start: u64, end: u64) -> bool {
        start < self.opt.until && end > self.opt.from
    }

    /// The configuration that made steps `first..=last`.
    fn made(&self, first: u64, last: u64) -> Made {
        Made {
            eras: self.stream.identity().eras_for(first, last),
            path: Arc::new(self.path.clone()),
        }
    }

    fn segment(&mut self, start: Recorded, messages: Vec<Recorded>, end: End) -> Result<Job> {
        let start: CheckpointMsg = start.decode_checked(&self.stream.identity().expect)?;
        let config = self.made(start.step + 1, end.step());
        let seg = Segment {
            start,
            end,
            messages,
            config,
        };
        self.reached = self.reached.max(seg.end_step());
        Ok(Job::Segment(Box::new(seg)))
    }

    /// The next job, `None` at the end.
    pub fn next_job(&mut self) -> Result<Option<Job>> {
        while !self.done {
            let Some(raw) = self.stream.next_raw()? else {
                self.done = true;
                self.ended = true;
                return self.finish();
            };
            self.seen_message = true;
            // Steps are decoded only where they are used: messages that a
            // segment does not keep are skipped unread.
            let keep = self.opt.messages || !self.seen_checkpoint && self.opt.initial;
            if !keep && !raw.topic.is_resume_point() {
                continue;
            }
            let m = raw.with_step(self.stream.identity().expect.dt)?;
            match m.topic {
                Topic::Checkpoint => {
                    if let Some(job) = self.checkpoint(m)? {
                        return Ok(Some(job));
                    }
                }
                Topic::Stop => {
                    // Read on to the end: the stream refuses anything after
                    // a stop, and the data section's CRC is checked there.
                    let Some((start, msgs)) = self.open.take() else {
                        continue;
                    };
                    let stop: StopMsg = m.decode_checked(&self.stream.identity().expect)?;
                    if self.opt.tail && self.wanted(start.step, stop.step) {
                        return self
                            .segment(start, msgs, End::Stop(Box::new(stop)))
                            .map(Some);
                    }
                }
                _ if !self.seen_checkpoint => {
                    if self.opt.initial {
                        self.initial.push(m);
                    }
                }
                _ => {
                    if let Some((_, msgs)) = self.open.as_mut() {
                        if self.opt.messages {
                            msgs.push(m);
                        }
                    }
                }
            }
        }
        Ok(None)
    }

    fn checkpoint(&mut self, m: Recorded) -> Result<Option<Job>> {
        let step = m.step;
        self.last_checkpoint = Some(step);
        let mut job = None;
        if !self.seen_checkpoint {
            self.seen_checkpoint = true;
            if self.opt.initial && step == 0 {
                let mut msgs = std::mem::take(&mut self.initial);
                msgs.push(m.clone());
                job = Some(Job::Initial(msgs, StepZero(self.made(0, 0))));
            }
        } else if let Some((start, mut msgs)) = self.open.take() {
            if self.wanted(start.step, step) {
                #[derive(serde::Deserialize)]
                struct Hash {
                    state_hash: String,
                }
                let state_hash = m.decode::<Hash>()?.state_hash;
                if self.opt.messages {
                    msgs.push(m.clone());
                }
                job = Some(self.segment(start, msgs, End::Checkpoint { step, state_hash })?);
            }
        }
        if step < self.opt.until {
            self.open = Some((m, Vec::new()));
        } else {
            // No later segment can overlap the range.
            self.done = true;
        }
        Ok(job)
    }

    fn finish(&mut self) -> Result<Option<Job>> {
        if !self.seen_checkpoint {
            let why = if self.seen_message {
                "the recording holds no checkpoint, so nothing can be re-simulated"
            } else {
                "the recording holds no messages to re-simulate"
            };
            return Err(Error::NotResumable {
                path: self.path.clone(),
                why: why.into(),
            });
        }
        match self.open.take() {
            Some((start, msgs)) if self.opt.tail && !msgs.is_empty() => {
                let last_step = msgs.last().map_or(start.step, |m| m.step);
                self.segment(start, msgs, End::Open { last_step }).map(Some)
            }
            _ => Ok(None),
        }
    }
}

/// Runs `work` on every job of `jobs` in parallel on the current rayon pool
/// and returns the results in recording order, with the stream (which knows
/// how far it got). A reader thread beside the pool streams the jobs through
/// a channel of one place per worker, and each idle worker takes the next:
/// reading overlaps simulation even on one thread, and memory holds about
/// two segments per worker. The first error, or a result for which `halt`
/// is true, stops the reading; every job before it has run, so the earliest
/// failure is reported.
pub fn run_parallel<T: Send>(
    jobs: Segments,
    work: impl Fn(Job) -> Result<T> + Sync,
    halt: impl Fn(&T) -> bool + Sync,
) -> Result<(Vec<T>, Segments)> {
    let stop = AtomicBool::new(false);
    let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(rayon::current_num_threads());
    let (mut results, (jobs, read_error)) = std::thread::scope(|scope| -> Result<_> {
        let reader = std::thread::Builder::new()
            .name("chanmix-segments".into())
            .spawn_scoped(scope, || {
                let mut jobs = jobs;
                let mut error = None;
                while !stop.load(Ordering::Relaxed) {
                    match jobs.next_job() {
                        Ok(Some(j)) => {
                            if tx.send(j).is_err() {
                                break;
                            }
                        }
                        Ok(None) => break,
                        Err(e) => {
                            error = Some(e);
                            break;
                        }
                    }
                }
                drop(tx);
                (jobs, error)
            })
            .map_err(|source| Error::Thread {
                what: "the segment reader",
                source,
            })?;
        let results: Vec<(u64, Result<T>)> = rx
            .into_iter()
            .par_bridge()
            .map(|job| {
                let key = job.end_step();
                let r = work(job);
                if r.as_ref().map_or(true, &halt) {
                    stop.store(true, Ordering::Relaxed);
                }
                (key, r)
            })
            .collect();
        let read = reader
            .join()
            .unwrap_or_else(|p| std::panic::resume_unwind(p));
        Ok((results, read))
    })?;
    results.sort_by_key(|(k, _)| *k);
    let mut out = Vec::with_capacity(results.len());
    for (_, r) in results {
        let halted = r.as_ref().map_or(true, &halt);
        out.push(r?);
        if halted {
            break;
        }
    }
    let halted = out.last().is_some_and(&halt);
    if let Some(e) = read_error {
        if !halted {
            return Err(e);
        }
    }
    Ok((out, jobs))
}

/// The result of re-simulating one job and comparing its messages (named
/// apart from the report's `Verdict` on a claim).
#[derive(Debug, Clone, PartialEq)]
pub enum Comparison {
    /// Every message matched.
    Match {
        /// Messages compared.
        messages: usize,
    },
    /// The first mismatch.
    Mismatch(Mismatch),
    /// The recording does not hold the configuration that made the job's
    /// steps (see [`Segment::config`]): nothing was compared.
    Unverifiable {
        /// Why.
        why: String,
    },
}

/// Summary of a verification.
#[derive(Debug, Clone, serde::Serialize)]
pub struct VerifyReport {
    /// Closed segments verified.
    pub segments: usize,
    /// Messages compared.
    pub messages: usize,
    /// The first mismatch.
    pub mismatch: Option<Mismatch>,
    /// Messages after the last checkpoint (the recording ends without a
    /// closing checkpoint), re-simulated from it and compared as far as
    /// they go: (checkpoint step, last step, messages).
    pub tail: Option<(u64, u64, usize)>,
    /// The run was stopped early: (checkpoint step, stop step, messages),
    /// the stop point's state and window verified too.
    pub stopped: Option<(u64, u64, usize)>,
    /// Steps that could not be re-simulated, so were not compared: (first
    /// step, last step, why). A verification with any is not a pass.
    pub unverified: Vec<(u64, u64, String)>,
    /// What keeps the recording from being complete (empty if it is; also
    /// empty after a mismatch, which ends the reading).
    pub missing: Vec<String>,
}

/// Verifies a whole recording: step 0 against a fresh start from the
/// config, then every segment re-simulated from its checkpoint with every
/// message compared byte for byte, a stopped run's stop point included.
/// Each job runs with the configuration that made its steps (a recording
/// resumed with `--force` and a changed configuration holds the earlier
/// ones), and steps it does not hold one for are reported as unverified.
/// `progress` gets the end step of each verified segment.
pub fn verify(path: &Path, progress: impl Fn(u64) + Sync) -> Result<VerifyReport> {
    let jobs = Segments::open(path, SegmentOptions::everything())?;
    let (verdicts, mut jobs) = run_parallel(
        jobs,
        |job| {
            let v = verify_job(&job)?;
            progress(job.end_step());
            Ok((job, v))
        },
        |(_, v)| matches!(v, Comparison::Mismatch(_)),
    )?;
    let mut report = VerifyReport {
        segments: 0,
        messages: 0,
        mismatch: None,
        tail: None,
        stopped: None,
        unverified: Vec::new(),
        missing: Vec::new(),
    };
    for (job, v) in verdicts {
        let messages = match v {
            Comparison::Mismatch(m) => {
                report.mismatch = Some(m);
                break;
            }
            Comparison::Unverifiable { why } => {
                let (first, last) = match &job {
                    Job::Initial(..) => (0, 0),
                    Job::Segment(seg) => (seg.start.step + 1, seg.end_step()),
                };
                report.unverified.push((first, last, why));
                continue;
            }
            Comparison::Match { messages } => messages,
        };
        let Job::Segment(seg) = job else {
            continue; // step 0's messages are counted with its segment's
        };
        report.messages += messages;
        let span = (seg.start.step, seg.end_step(), messages);
        match seg.end {
            End::Checkpoint { .. } => report.segments += 1,
            End::Open { .. } => report.tail = Some(span),
            End::Stop(_) => report.stopped = Some(span),
        }
    }
    if report.mismatch.is_none() {
        report.missing = jobs
            .missing(report.stopped.map(|s| s.1))
            .unwrap_or_default();
    }
    Ok(report)
}

/// Verifies one job with the configuration that made its steps.
fn verify_job(job: &Job) -> Result<Comparison> {
    let r = match job {
        Job::Initial(msgs, made) => made.config().and_then(|cfg| verify_initial(cfg, msgs)),
        Job::Segment(seg) => verify_segment(seg),
    };
    match r {
        Err(Error::CannotResimulate { why, .. }) => Ok(Comparison::Unverifiable { why }),
        r => r,
    }
}

/// Step 0 from the config against the recorded messages of step 0.
fn verify_initial(cfg: &RunConfig, recorded: &[Recorded]) -> Result<Comparison> {
    let mut sim = AnySim::new(cfg)?;
    let mut obs = Observer::of(cfg)?;
    let produced = obs.observe(&mut sim, true, false);
    for (k, m) in produced.iter().enumerate() {
        let Some(r) = recorded.get(k) else {
            return Ok(Comparison::Mismatch(
                Mismatch::new(0, format!("the recording lacks the initial {}", m.topic))
                    .in_topic(m.topic.name()),
            ));
        };
        if let Some(d) = compare(m, r) {
            return Ok(Comparison::Mismatch(d.at(0, m.topic)));
        }
    }
    if let Some(r) = recorded.get(produced.len()) {
        return Ok(Comparison::Mismatch(
            Mismatch::new(
                0,
                format!(
                    "the recording has {} at step {} that a fresh start does not produce",
                    r.topic, r.step
                ),
            )
            .in_topic(r.topic.name()),
        ));
    }
    Ok(Comparison::Match { messages: 0 })
}

/// Re-simulates a segment and compares every message it produces with the
/// recorded ones. A segment closed by a checkpoint must match exactly; an
/// open one as far as it goes (the recording may end inside its last step);
/// one ending at a stop point must also reach the stop's state and window.
/// Across a forced resume from a stop point inside the segment the observer
/// continues as the resumed run's did: with the new configuration and the
/// open `/slices` window.
pub fn verify_segment(seg: &Segment) -> Result<Comparison> {
    let mut sim = seg.start_sim()?;
    let obs = std::cell::RefCell::new(Observer::of(seg.config()?)?);
    let end = seg.end_step();
    let closed = matches!(seg.end, End::Checkpoint { .. });
    let mut expected = seg.messages.iter();
    let mut compared = 0usize;
    let mut verdict = None;
    let switch = |cfg: &RunConfig, step: u64| -> Result<()> {
        let window = obs.borrow().window();
        let mut next = Observer::of(cfg)?;
        next.restore_window(&window, step)?;
        *obs.borrow_mut() = next;
        Ok(())
    };
    let after = |sim: &mut AnySim| -> Result<Flow> {
        let step = sim.step_index();
        let produced = obs.borrow_mut().observe(sim, false, closed && step == end);
        for m in produced {
            match expected.next() {
                Some(r) => match compare(&m, r) {
                    Some(d) => {
                        verdict = Some(Comparison::Mismatch(d.at(step, m.topic)));
                        return Ok(Flow::Break);
                    }
                    None => compared += 1,
                },
                // An open tail may end inside its last step.
                None if !closed && step == end => break,
                None => {
                    verdict = Some(Comparison::Mismatch(
                        Mismatch::new(
                            step,
                            format!(
                                "replay produced {} at step {step}, the recording has nothing more",
                                m.topic
                            ),
                        )
                        .in_topic(m.topic.name()),
                    ));
                    return Ok(Flow::Break);
                }
            }
        }
        Ok(Flow::Continue)
    };
    let run = seg.advance(&mut sim, after, switch);
    match run {
        Err(Error::Sim(e)) => {
            return Ok(Comparison::Mismatch(Mismatch::new(
                sim.step_index() + 1,
                format!("re-simulation failed: {e}"),
            )))
        }
        Err(e) => return Err(e),
        Ok(_) => {}
    }
    if let Some(v) = verdict {
        return Ok(v);
    }
    if let Some(r) = expected.next() {
        return Ok(Comparison::Mismatch(
            Mismatch::new(
                r.step,
                format!(
                    "the recording has {} at step {} that the replay did not produce",
                    r.topic, r.step
                ),
            )
            .in_topic(r.topic.name()),
        ));
    }
    if let End::Stop(stop) = &seg.end {
        let h = sim.state_hash();
        if h != stop.checkpoint.state_hash {
            return Ok(Comparison::Mismatch(
                Mismatch::new(
                    end,
                    format!(
                        "/stop: the state at the stop point hashes to {h}, recorded {}",
                        stop.checkpoint.state_hash
                    ),
                )
                .in_topic(Topic::Stop.name())
                .in_field("state_hash"),
            ));
        }
        if obs.borrow().window() != stop.window {
            return Ok(Comparison::Mismatch(
                Mismatch::new(
                    end,
                    "/stop: the open /slices window differs from the recorded one",
                )
                .in_topic(Topic::Stop.name())
                .in_field("window"),
            ));
        }
        compared += 1;
    }
    Ok(Comparison::Match { messages: compared })
}

/// Compares a produced message with a recorded one; `None` if identical.
/// The words name the produced message's topic; [`Difference::at`] makes
/// the mismatch of it.
pub fn compare(m: &Message, r: &Recorded) -> Option<Difference> {
    if m.topic != r.topic || m.step != r.step {
        return Some(Difference::words(format!(
            "replay produced {} at step {}, the recording has {} at step {}",
            m.topic, m.step, r.topic, r.step
        )));
    }
    if m.log_time != r.log_time {
        return Some(Difference::field(
            "log_time",
            format!(
                "{} log_time {} differs from recorded {}",
                m.topic, m.log_time, r.log_time
            ),
        ));
    }
    if m.data == r.data {
        return None;
    }
    let d = diff::describe(m.topic, &r.data, &m.data);
    Some(Difference {
        text: format!("{}: {}", m.topic, d.text),
        ..d
    })
}
