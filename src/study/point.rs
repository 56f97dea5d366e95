//! Running one point: start it, or resume it from wherever it stopped,
//! record to its target, analyse it; stop gracefully when asked; and do
//! nothing on a point that is complete. What happened goes into the point's
//! `status.json` and `point.log` at every turn, so that a runner can be
//! killed at any moment and the next one (here, under row, on another
//! node) knows where the point stands.

use super::workspace::{
    analysis_inputs, check_analysis, log, now_secs, read_status, try_lock_point, write_file,
    write_status, AnalysisCheck, PointDir, StatusRecord, Workspace, ANALYSIS_FILE, INPUTS_KEY,
    RUN_FILE,
};
use crate::error::StudyError;
use crate::lifecycle::{
    Deadline, RecordOptions, Recording, ResumeOptions, RunOutcome, StopFlag, Stopped, Until,
};
use crate::{Error, Result};
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How `run_point` runs.
#[derive(Clone, Debug, Default)]
pub struct PointOptions {
    /// Stop gracefully when set (signals).
    pub stop: Option<StopFlag>,
    /// Stop gracefully before this.
    pub deadline: Option<Deadline>,
    /// Run although the memory estimate exceeds what the machine has.
    pub force: bool,
    /// Record only; leave the analysis to a later run (row's `analyze`).
    pub record_only: bool,
}

/// What `run_point` did.
#[derive(Clone, Debug)]
pub enum PointOutcome {
    /// The point was complete already; nothing was run.
    AlreadyComplete,
    /// Recorded (from `from_step`) and analysed now.
    Completed {
        /// Where this run started (0: a fresh start).
        from_step: u64,
        /// Wall time [s].
        seconds: f64,
    },
    /// Recorded now (from `from_step`); the analysis was not asked for.
    Recorded {
        /// Where this run started.
        from_step: u64,
        /// Wall time [s].
        seconds: f64,
    },
    /// Recorded already, and only recording was asked for.
    AlreadyRecorded,
    /// Another runner holds the point's lock; it was left alone.
    Busy,
    /// Stopped early, resumable.
    Stopped(Stopped),
}

/// How often a running point's step is written into its status.
const STATUS_EVERY: Duration = Duration::from_secs(5);

fn partial_of(p: &PointDir) -> PathBuf {
    p.file(&format!("{RUN_FILE}.partial"))
}

/// Moves a damaged file aside as `NAME.damaged-K` (kept for inspection).
fn set_aside(path: &Path) -> Result<PathBuf> {
    set_aside_as(path, "damaged")
}

fn set_aside_as(path: &Path, tag: &str) -> Result<PathBuf> {
    Ok(super::workspace::set_aside_as(path, tag)?)
}

/// Whether `path` begins with the MCAP magic. A file without it (empty,
/// or zero-filled by a crash before its data reached the disk) holds
/// nothing to recover.
fn has_magic(path: &Path) -> Result<bool> {
    let mut f = std::fs::File::open(path).map_err(|e| Error::io("cannot open", path, e))?;
    let mut m = [0u8; 8];
    match f.read_exact(&mut m) {
        Ok(()) => Ok(&m == crate::record::reader::MAGIC),
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Ok(false),
        Err(e) => Err(Error::io("cannot read", path, e)),
    }
}

/// Checks that a recording was made with the point's configuration and
/// target (a recording of another configuration is never continued).
fn check_belongs(p: &PointDir, s: &crate::record::Scan) -> Result<()> {
    let id = s.identity()?;
    let mut problems = id.cfg.diff(&p.point.cfg);
    if let Some(t) = s.target_steps() {
        if t != p.point.target {
            problems.push(format!(
                "target_steps: recorded {t}, the study asks for {}",
                p.point.target
            ));
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(Error::ConfigMismatch {
            step: s.last_resume_point().unwrap_or(0),
            problems,
        })
    }
}

/// The state of the point's recording before the run, after any repair.
enum Start {
    /// `run.mcap` is complete.
    Recorded,
    /// Resume this `.partial`.
    Resume,
    /// Start from step 0.
    Fresh,
}

/// Looks at the point's files and repairs what is damaged, saying so in
/// the log and on stderr: a damaged `run.mcap` or `.partial` is moved aside
/// (never deleted) and its intact prefix recovered into a `.partial` to
/// resume from; one with nothing to resume from is set aside and the point
/// starts again.
fn prepare(p: &PointDir) -> Result<Start> {
    let run = p.file(RUN_FILE);
    let partial = partial_of(p);
    let say = |msg: String| {
        eprintln!("{}: {msg}", p.point.id);
        log(p, &msg);
    };
    adopt_resume_partial(p)?;
    for f in [&run, &partial] {
        if f.exists() && !has_magic(f)? {
            let aside = set_aside(f)?;
            say(format!(
                "{} is not an MCAP file (empty, or no MCAP magic: written only in part before a crash?); nothing of it can be recovered; moved to {}",
                f.file_name().unwrap_or_default().to_string_lossy(),
                aside.display()
            ));
        }
    }
    if run.exists() {
        let damage = match crate::record::scan(&run) {
            Ok(s) if s.complete => {
                check_belongs(p, &s)?;
                return Ok(Start::Recorded);
            }
            Ok(s) => s.error.unwrap_or_else(|| s.missing.join("; ")),
            Err(e) if e.kind() == crate::ErrorKind::Corrupt => e.to_string(),
            Err(e) => return Err(e),
        };
        let aside = set_aside(&run)?;
        say(format!(
            "{RUN_FILE} is damaged ({}); moved to {}",
            damage.lines().next().unwrap_or(""),
            aside.display()
        ));
        if partial.exists() {
            let old = set_aside(&partial)?;
            say(format!("an older partial was moved to {}", old.display()));
        }
        salvage(p, &aside, &partial)?;
    } else if partial.exists() {
        match crate::record::scan(&partial) {
            Ok(s) if s.last_resume_point().is_some() => {
                check_belongs(p, &s)?;
                return Ok(Start::Resume);
            }
            Ok(_) => {
                let aside = set_aside(&partial)?;
                say(format!(
                    "{}.partial has no checkpoint to resume from; moved to {}, starting again",
                    RUN_FILE,
                    aside.display()
                ));
                return Ok(Start::Fresh);
            }
            Err(e) if e.kind() == crate::ErrorKind::Corrupt => {
                let aside = set_aside(&partial)?;
                say(format!(
                    "{RUN_FILE}.partial is damaged ({}); moved to {}",
                    e.to_string().lines().next().unwrap_or(""),
                    aside.display()
                ));
                salvage(p, &aside, &partial)?;
            }
            Err(e) => return Err(e),
        }
    } else {
        return Ok(Start::Fresh);
    }
    Ok(if partial.exists() {
        Start::Resume
    } else {
        Start::Fresh
    })
}

/// A resume of `run.mcap.partial` writes `run.mcap.resume.partial`; a
/// runner killed during it (SIGKILL, a node failure) leaves both. The one
/// that reaches further is kept as `run.mcap.partial` (the resumed file
/// holds everything of its input up to its resume point, so nothing is
/// lost), so that no step is run twice.
fn adopt_resume_partial(p: &PointDir) -> Result<()> {
    let partial = partial_of(p);
    let resumed = p.file(&format!("{RUN_FILE}.resume.partial"));
    if !resumed.exists() {
        return Ok(());
    }
    let reach = |f: &Path| {
        crate::record::scan(f)
            .ok()
            .and_then(|s| s.last_resume_point())
    };
    let (a, b) = (
        reach(&resumed),
        if partial.exists() {
            reach(&partial)
        } else {
            None
        },
    );
    if a.is_some() && (b.is_none() || a > b) {
        std::fs::rename(&resumed, &partial).map_err(|e| Error::io("cannot rename", &resumed, e))?;
        log(
            p,
            &format!(
                "adopted {RUN_FILE}.resume.partial (an interrupted resume; resume point at step {}) as {RUN_FILE}.partial",
                a.unwrap_or(0)
            ),
        );
    } else {
        // It reaches no further than the partial (or not at all): kept
        // aside, so that the next resume can write its own.
        let aside = set_aside(&resumed)?;
        log(
            p,
            &format!(
                "{RUN_FILE}.resume.partial (an interrupted resume) reaches no further than {RUN_FILE}.partial; moved to {}",
                aside.display()
            ),
        );
    }
    Ok(())
}

/// Recovers the intact prefix of `damaged` into `partial`, if it has a
/// checkpoint to resume from.
fn salvage(p: &PointDir, damaged: &Path, partial: &Path) -> Result<()> {
    let tmp = p.file("recovered.mcap");
    let say = |msg: String| {
        eprintln!("{}: {msg}", p.point.id);
        log(p, &msg);
    };
    match crate::record::recover::recover(damaged, &tmp, true) {
        Ok(r) if r.last_checkpoint.is_some() => {
            let s = crate::record::scan(&tmp)?;
            check_belongs(p, &s)?;
            std::fs::rename(&tmp, partial).map_err(|e| Error::io("cannot rename", &tmp, e))?;
            say(format!(
                "recovered its intact part ({} messages, last checkpoint at step {}); resuming from there",
                r.kept,
                r.last_checkpoint.unwrap_or(0)
            ));
        }
        Ok(_) => {
            let _ = std::fs::remove_file(&tmp);
            say("nothing of it can be resumed (no intact checkpoint); starting again".into());
        }
        Err(e) => {
            say(format!(
                "nothing of it can be recovered ({}); starting again",
                e.to_string().lines().next().unwrap_or("")
            ));
        }
    }
    Ok(())
}

/// Runs one point of `ws` to completion (record, then analyse), or until a
/// stop: starts it, resumes it from its `.partial`, repairs a damaged
/// recording (saying so), and leaves a complete point alone. Another
/// runner's point (its lock held) is skipped. Uses the current rayon pool.
///
/// A point whose files disagree with each other or with the study
/// ([`PointDir::problems`]: its `config.toml` is not what its state point
/// and the study make, or a file is a symbolic link) is refused before
/// anything is recorded, naming each difference and the repair.
pub fn run_point(ws: &Workspace, p: &PointDir, opts: &PointOptions) -> Result<PointOutcome> {
    let Some(_lock) = try_lock_point(p)? else {
        return Ok(PointOutcome::Busy);
    };
    // Read again under the lock: `study init --force` may have changed the
    // study or the point since it was loaded (it changes a point only
    // while holding its lock).
    let ws = &Workspace::open(&ws.root)?;
    let p = &ws.point_dir(&p.dir)?;
    if !p.problems.is_empty() {
        log(
            p,
            &format!(
                "refused: the point is not what its files say: {}",
                p.problems.join("; ")
            ),
        );
        return Err(StudyError::Inconsistent {
            dir: p.dir.clone(),
            root: ws.root.clone(),
            problems: p.problems.clone(),
        }
        .into());
    }
    let prev = read_status(p).unwrap_or_default();
    let mut status = StatusRecord {
        state: "running".into(),
        step: 0,
        target: p.point.target,
        host: super::workspace::host(),
        pid: std::process::id(),
        time: now_secs(),
        attempts: prev.attempts,
        wall_seconds: prev.wall_seconds,
        ..Default::default()
    };
    let started = Instant::now();
    let result = (|| -> Result<PointOutcome> {
        let start = prepare(p)?;
        if matches!(start, Start::Recorded) && check_analysis(p) == AnalysisCheck::Current {
            return Ok(PointOutcome::AlreadyComplete);
        }
        if matches!(start, Start::Recorded) && opts.record_only {
            return Ok(PointOutcome::AlreadyRecorded);
        }
        status.attempts += 1;
        let mut from_step = p.point.target;
        if !matches!(start, Start::Recorded) {
            let record = RecordOptions {
                overwrite: false,
                stop: opts.stop.clone(),
                deadline: opts.deadline.clone(),
                force: opts.force,
            };
            let mut rec = match start {
                Start::Resume => Recording::resume(
                    &partial_of(p),
                    ResumeOptions {
                        until: Until::Step(p.point.target),
                        record,
                        ..Default::default()
                    },
                )?,
                _ => Recording::create(&p.file(RUN_FILE), &p.point.cfg, p.point.target, record)?,
            };
            from_step = rec.from_step();
            status.step = from_step;
            write_status(p, &status)?;
            log(
                p,
                &format!(
                    "{} at step {from_step} of {}",
                    if from_step == 0 { "started" } else { "resumed" },
                    p.point.target
                ),
            );
            let mut last = Instant::now();
            let mut tick = |s: u64| {
                if last.elapsed() >= STATUS_EVERY {
                    last = Instant::now();
                    status.step = s;
                    status.time = now_secs();
                    let _ = write_status(p, &status);
                }
            };
            match rec.run(&mut tick)? {
                RunOutcome::Reached => {
                    rec.finish()?;
                }
                RunOutcome::StopRequested(why) => {
                    let mut stopped = rec.suspend(why)?;
                    // A stopped resume is left as `.resume.partial`: it
                    // supersedes the partial it continued.
                    let partial = partial_of(p);
                    if stopped.partial != partial {
                        std::fs::rename(&stopped.partial, &partial)
                            .map_err(|e| Error::io("cannot rename", &stopped.partial, e))?;
                        stopped.partial = partial;
                    }
                    return Ok(PointOutcome::Stopped(stopped));
                }
            }
            status.step = p.point.target;
            status.state = "recorded".into();
            status.wall_seconds = prev.wall_seconds + started.elapsed().as_secs_f64();
            write_status(p, &status)?;
            log(p, &format!("recorded to step {}", p.point.target));
        }
        if opts.record_only {
            return Ok(PointOutcome::Recorded {
                from_step,
                seconds: started.elapsed().as_secs_f64(),
            });
        }
        analyse(ws, p)?;
        Ok(PointOutcome::Completed {
            from_step,
            seconds: started.elapsed().as_secs_f64(),
        })
    })();
    status.time = now_secs();
    status.wall_seconds = prev.wall_seconds + started.elapsed().as_secs_f64();
    match &result {
        Ok(PointOutcome::AlreadyComplete)
        | Ok(PointOutcome::AlreadyRecorded)
        | Ok(PointOutcome::Busy)
        | Ok(PointOutcome::Recorded { .. }) => {}
        Ok(PointOutcome::Completed { seconds, .. }) => {
            status.state = "complete".into();
            status.step = p.point.target;
            write_status(p, &status)?;
            log(p, &format!("complete ({seconds:.1} s this attempt)"));
        }
        Ok(PointOutcome::Stopped(s)) => {
            status.state = "stopped".into();
            status.step = s.step;
            status.reason = Some(s.reason.to_string());
            status.file_len = std::fs::metadata(&s.partial).map(|m| m.len()).ok();
            write_status(p, &status)?;
            log(p, &format!("stopped at step {} ({})", s.step, s.reason));
        }
        Err(e) => {
            status.state = "failed".into();
            let text = crate::error::chain(e);
            status.error = Some(text.clone());
            // Best effort: the failure may be the disk itself.
            let _ = write_status(p, &status);
            log(p, &format!("FAILED: {text}"));
        }
    }
    result
}

/// `analysis.json`: the analysis and, under [`INPUTS_KEY`], what it was
/// computed from (so that an analysis of other inputs is never taken for
/// this one's).
#[derive(serde::Serialize)]
struct KeyedAnalysis<'a> {
    #[serde(flatten)]
    report: &'a crate::analysis::Report,
    study_inputs: serde_json::Value,
}

/// Analyses the point's recording with the study's options into
/// `analysis.json` (written whole or not at all), keyed by its inputs
/// ([`analysis_inputs`]). An earlier analysis that cannot be used (out of
/// date, or damaged) is moved aside as `analysis.json.old-K`, saying why.
fn analyse(ws: &Workspace, p: &PointDir) -> Result<()> {
    if let AnalysisCheck::Unusable(why) | AnalysisCheck::Stale(why) = check_analysis(p) {
        let aside = set_aside_as(&p.file(ANALYSIS_FILE), "old")?;
        let msg = format!("{why}; moved to {}, analysing again", aside.display());
        eprintln!("{}: {msg}", p.point.id);
        log(p, &msg);
    }
    let opts = ws.study.analysis_options(&p.point);
    let mut r = crate::analysis::analyze(&p.file(RUN_FILE), &opts)?;
    // Relative, so that the workspace can move.
    r.file = RUN_FILE.to_string();
    let keyed = KeyedAnalysis {
        report: &r,
        study_inputs: analysis_inputs(p),
    };
    debug_assert_eq!(INPUTS_KEY, "study_inputs");
    let text = serde_json::to_string_pretty(&keyed).expect("analysis serialises");
    write_file(&p.file(ANALYSIS_FILE), &text)?;
    log(p, &format!("analysed into {ANALYSIS_FILE}"));
    Ok(())
}
