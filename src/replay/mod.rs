//! Resume and replay. Replay is resume plus comparison: each segment between
//! consecutive checkpoints is re-simulated from its first checkpoint and
//! every message it produces is compared byte for byte with the recording;
//! segments are independent, so they run in parallel.

pub mod diff;

use crate::config::RunConfig;
use crate::record::observer::Message;
use crate::record::reader::{Event, Reader};
use crate::record::wire::{decode, topic, CheckpointMsg};
use crate::record::{message_step, observer_for, open_recording};
use crate::sim::{Setup, Simulation};
use rayon::prelude::*;
use std::path::Path;

/// A recorded message, as read.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// Topic.
    pub topic: String,
    /// Step (from the payload).
    pub step: u64,
    /// log_time [ns].
    pub log_time: u64,
    /// Payload.
    pub data: Vec<u8>,
}

/// One segment to verify: from the checkpoint at `start` to the one at `end`.
pub struct Segment {
    /// The starting checkpoint.
    pub start: CheckpointMsg,
    /// Step of the closing checkpoint.
    pub end: u64,
    /// The recorded messages with start < step <= end, in order.
    pub messages: Vec<Recorded>,
}

/// The result of verifying one segment.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every message matched.
    Match {
        /// Messages compared.
        messages: usize,
    },
    /// The first mismatch.
    Mismatch {
        /// Step of the first differing message.
        step: u64,
        /// What differs (topic, particle, field).
        what: String,
    },
}

/// The configuration of a recording (attachment), parsed and validated.
pub fn recording_config(toml: &str) -> Result<RunConfig, String> {
    let cfg = RunConfig::from_toml_with(toml, &[]).map_err(|e| e.to_string())?;
    cfg.validate(true).map_err(|e| e.to_string())?;
    Ok(cfg)
}

/// Re-simulates a segment and compares every message.
pub fn verify_segment<const D: usize>(cfg: &RunConfig, seg: &Segment) -> Result<Verdict, String> {
    verify_messages::<D>(cfg, seg, true)
}

/// Re-simulates the messages after the last checkpoint of a recording that
/// ends without a closing checkpoint (e.g. one rewritten by `recover`):
/// they are compared as far as they go, and the recording may end inside
/// its last step.
pub fn verify_tail<const D: usize>(cfg: &RunConfig, seg: &Segment) -> Result<Verdict, String> {
    verify_messages::<D>(cfg, seg, false)
}

fn verify_messages<const D: usize>(
    cfg: &RunConfig,
    seg: &Segment,
    closed: bool,
) -> Result<Verdict, String> {
    let state = seg.start.to_state::<D>()?;
    let mut sim = Simulation::from_state(Setup::<D>::new(cfg), state);
    let mut obs = observer_for(cfg);
    let mut expected = seg.messages.iter().peekable();
    let mut compared = 0usize;
    let end = if closed {
        seg.end
    } else {
        seg.messages.last().map_or(seg.start.step, |m| m.step)
    };
    while sim.step_index() < end {
        let step_before = sim.step_index();
        if let Err(e) = sim.step() {
            return Ok(Verdict::Mismatch {
                step: step_before + 1,
                what: format!("re-simulation failed: {e}"),
            });
        }
        let step = sim.step_index();
        let produced = obs.observe(&mut sim, false, closed && step == end);
        for m in produced {
            match expected.next() {
                Some(r) => {
                    if let Some(what) = compare(&m, r) {
                        return Ok(Verdict::Mismatch { step, what });
                    }
                    compared += 1;
                }
                // An open tail may end inside its last step.
                None if !closed && step == end => return Ok(Verdict::Match { messages: compared }),
                None => {
                    return Ok(Verdict::Mismatch {
                        step,
                        what: format!(
                            "replay produced {} at step {step}, the recording has nothing more",
                            m.topic
                        ),
                    })
                }
            }
        }
    }
    if let Some(r) = expected.next() {
        return Ok(Verdict::Mismatch {
            step: r.step,
            what: format!(
                "the recording has {} at step {} that the replay did not produce",
                r.topic, r.step
            ),
        });
    }
    Ok(Verdict::Match { messages: compared })
}

/// Compares a produced message with a recorded one; `None` if identical.
pub fn compare(m: &Message, r: &Recorded) -> Option<String> {
    if m.topic != r.topic || m.step != r.step {
        return Some(format!(
            "replay produced {} at step {}, the recording has {} at step {}",
            m.topic, m.step, r.topic, r.step
        ));
    }
    if m.log_time != r.log_time {
        return Some(format!(
            "{} log_time {} differs from recorded {}",
            m.topic, m.log_time, r.log_time
        ));
    }
    if m.data == r.data {
        return None;
    }
    Some(format!(
        "{}: {}",
        m.topic,
        diff::describe(m.topic, &r.data, &m.data)
    ))
}

/// Summary of a verification.
#[derive(Debug, Clone, serde::Serialize)]
pub struct VerifyReport {
    /// Segments verified.
    pub segments: usize,
    /// Messages compared.
    pub messages: usize,
    /// First mismatch: (step, description).
    pub mismatch: Option<(u64, String)>,
    /// Messages after the last checkpoint (the recording ends without a
    /// closing checkpoint), re-simulated from it and compared as far as
    /// they go: (checkpoint step, last step, messages).
    pub tail: Option<(u64, u64, usize)>,
}

/// Reads a recording segment by segment: the messages up to the first
/// checkpoint are checked against a fresh start from the config (when the
/// run starts at step 0), then each closed segment is yielded; the open
/// segment after the last checkpoint (if any) is left in `tail`.
/// Work for one verifying worker.
enum Job {
    /// The messages of step 0, against a fresh start from the config.
    Initial(Vec<Recorded>),
    /// A closed segment.
    Segment(Box<Segment>),
}

struct SegmentReader<'a> {
    reader: Reader,
    path: &'a Path,
    current: Option<Segment>,
    initial: Vec<Recorded>,
    seen_first_checkpoint: bool,
    done: bool,
}

impl SegmentReader<'_> {
    fn next_job(&mut self) -> Result<Option<Job>, String> {
        if self.done {
            return Ok(None);
        }
        loop {
            let ev = self.reader.next_event().map_err(|e| e.to_string())?;
            let Some(ev) = ev else { break };
            let Event::Message {
                topic: t,
                log_time,
                data,
                ..
            } = ev
            else {
                if matches!(ev, Event::DataEnd) {
                    break;
                }
                continue;
            };
            let step = message_step(&data).ok_or_else(|| format!("{t} message without a step"))?;
            let rec = Recorded {
                topic: t.clone(),
                step,
                log_time,
                data,
            };
            let is_ck = t == topic::CHECKPOINT;
            if !self.seen_first_checkpoint {
                self.initial.push(rec.clone());
                if is_ck {
                    self.seen_first_checkpoint = true;
                    let ck: CheckpointMsg =
                        decode(&rec.data).map_err(|e| format!("checkpoint at step {step}: {e}"))?;
                    self.current = Some(Segment {
                        start: ck,
                        end: 0,
                        messages: Vec::new(),
                    });
                    if step == 0 {
                        // Checked by a worker like any segment.
                        return Ok(Some(Job::Initial(std::mem::take(&mut self.initial))));
                    }
                }
                continue;
            }
            let seg = self
                .current
                .as_mut()
                .expect("a segment is open after the first checkpoint");
            let data_for_next = if is_ck { Some(rec.data.clone()) } else { None };
            seg.messages.push(rec);
            if let Some(d) = data_for_next {
                seg.end = step;
                let ck: CheckpointMsg =
                    decode(&d).map_err(|e| format!("checkpoint at step {step}: {e}"))?;
                let done = self.current.replace(Segment {
                    start: ck,
                    end: 0,
                    messages: Vec::new(),
                });
                return Ok(done.map(|s| Job::Segment(Box::new(s))));
            }
        }
        self.done = true;
        if !self.seen_first_checkpoint {
            return Err(if self.initial.is_empty() {
                format!(
                    "{}: the recording holds no messages to verify",
                    self.path.display()
                )
            } else {
                format!(
                    "{}: the recording holds no checkpoint, so nothing can be verified",
                    self.path.display()
                )
            });
        }
        Ok(None)
    }
}

/// Verifies a whole recording. Segments are re-simulated in parallel as
/// they stream in: each worker that falls idle reads the next segment
/// (so reading overlaps simulation and no batch waits for its slowest
/// member), and at most about one segment per thread is in memory. The
/// first mismatch stops the reading; every segment before it has been
/// verified, so the reported mismatch is the earliest one.
/// `progress` gets the closing step of each verified segment.
pub fn verify(path: &Path, progress: impl FnMut(u64) + Send) -> Result<VerifyReport, String> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Mutex;
    let (reader, _meta, toml) = open_recording(path).map_err(|e| e.to_string())?;
    let cfg = recording_config(&toml)?;
    let mut report = VerifyReport {
        segments: 0,
        messages: 0,
        mismatch: None,
        tail: None,
    };
    let segments = Mutex::new(SegmentReader {
        reader,
        path,
        current: None,
        initial: Vec::new(),
        seen_first_checkpoint: false,
        done: false,
    });
    let stop = AtomicBool::new(false);
    let read_error: Mutex<Option<String>> = Mutex::new(None);
    let progress = Mutex::new(progress);
    let feed = std::iter::from_fn(|| {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        let next = segments.lock().expect("segment reader").next_job();
        match next {
            Ok(s) => s,
            Err(e) => {
                *read_error.lock().expect("error slot") = Some(e);
                None
            }
        }
    });
    let verdicts: Vec<(u64, Result<Verdict, String>)> = feed
        .par_bridge()
        .map(|job| {
            let (end, v) = match job {
                Job::Initial(msgs) => (
                    0,
                    match cfg.dim {
                        2 => verify_initial::<2>(&cfg, &msgs),
                        _ => verify_initial::<3>(&cfg, &msgs),
                    }
                    .map(|v| match v {
                        // Its messages are counted with the segments'.
                        Verdict::Match { .. } => Verdict::Match { messages: 0 },
                        m => m,
                    }),
                ),
                Job::Segment(s) => (
                    s.end,
                    match cfg.dim {
                        2 => verify_segment::<2>(&cfg, &s),
                        _ => verify_segment::<3>(&cfg, &s),
                    },
                ),
            };
            if !matches!(v, Ok(Verdict::Match { .. })) {
                stop.store(true, Ordering::Relaxed);
            }
            (progress.lock().expect("progress"))(end);
            (end, v)
        })
        .collect();
    let mut verdicts = verdicts;
    verdicts.sort_by_key(|(end, _)| *end);
    for (end, v) in verdicts {
        match v? {
            Verdict::Match { messages } => {
                if end > 0 {
                    report.segments += 1;
                }
                report.messages += messages;
            }
            Verdict::Mismatch { step, what } => {
                if report.mismatch.as_ref().is_none_or(|(s0, _)| step < *s0) {
                    report.mismatch = Some((step, what));
                }
            }
        }
    }
    if let Some(e) = read_error.into_inner().expect("error slot") {
        return Err(e);
    }
    let segments = segments.into_inner().expect("segment reader");
    if report.mismatch.is_some() {
        return Ok(report);
    }
    if let Some(seg) = segments.current {
        if !seg.messages.is_empty() {
            let from = seg.start.step;
            let last = seg.messages.last().map_or(from, |m| m.step);
            let v = match cfg.dim {
                2 => verify_tail::<2>(&cfg, &seg)?,
                _ => verify_tail::<3>(&cfg, &seg)?,
            };
            match v {
                Verdict::Match { messages } => {
                    report.messages += messages;
                    report.tail = Some((from, last, messages));
                }
                Verdict::Mismatch { step, what } => report.mismatch = Some((step, what)),
            }
        }
    }
    Ok(report)
}

fn verify_initial<const D: usize>(
    cfg: &RunConfig,
    recorded: &[Recorded],
) -> Result<Verdict, String> {
    let mut sim = Simulation::<D>::new(cfg).map_err(|e| e.to_string())?;
    let mut obs = observer_for(cfg);
    let produced = obs.observe(&mut sim, true, false);
    for (k, m) in produced.iter().enumerate() {
        let Some(r) = recorded.get(k) else {
            return Ok(Verdict::Mismatch {
                step: 0,
                what: format!("the recording lacks the initial {}", m.topic),
            });
        };
        if let Some(what) = compare(m, r) {
            return Ok(Verdict::Mismatch { step: 0, what });
        }
    }
    Ok(Verdict::Match {
        messages: produced.len(),
    })
}

/// Reads the recording's config and checks a checkpoint against it.
pub fn check_checkpoint(ck: &CheckpointMsg, cfg: &RunConfig) -> Vec<String> {
    let mut problems = Vec::new();
    if ck.format_version != crate::record::wire::FORMAT_VERSION {
        problems.push(format!(
            "format_version: checkpoint {} vs this chanmix {}",
            ck.format_version,
            crate::record::wire::FORMAT_VERSION
        ));
    }
    if ck.state_version != crate::sim::state::STATE_FORMAT_VERSION {
        problems.push(format!(
            "state_version: checkpoint {} vs this chanmix {}",
            ck.state_version,
            crate::sim::state::STATE_FORMAT_VERSION
        ));
    }
    if ck.config_hash != cfg.hash_hex() {
        problems.push(format!(
            "config_hash: checkpoint {} vs config {}",
            ck.config_hash,
            cfg.hash_hex()
        ));
    }
    problems
}

/// Reader for the messages of a recording up to and including step `until`
/// (used by resume to copy the part it keeps).
pub fn copy_until(
    path: &Path,
    until: u64,
    mut f: impl FnMut(Recorded) -> Result<(), String>,
) -> Result<(), String> {
    let (mut reader, _, _): (Reader, _, _) = open_recording(path).map_err(|e| e.to_string())?;
    loop {
        match reader.next_event() {
            Ok(Some(Event::Message {
                topic: t,
                log_time,
                data,
                ..
            })) => {
                let step =
                    message_step(&data).ok_or_else(|| format!("{t} message without a step"))?;
                if step > until {
                    return Ok(());
                }
                // The checkpoint is the last message of its step: stop
                // there, before reading (possibly damaged) later chunks.
                let last = step == until && t == topic::CHECKPOINT;
                f(Recorded {
                    topic: t,
                    step,
                    log_time,
                    data,
                })?;
                if last {
                    return Ok(());
                }
            }
            Ok(Some(Event::DataEnd)) | Ok(None) => return Ok(()),
            Ok(Some(_)) => {}
            // Damage after the resume point does not matter.
            Err(e) => return Err(e.to_string()),
        }
    }
}
