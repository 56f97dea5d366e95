//! Running a study's unfinished points on this machine, N at a time: each
//! point is a child process (`chanmix study run-point DIR`), so that a
//! point that crashes or is killed takes nothing else with it and leaves a
//! resumable partial, exactly as under row or Slurm.
//!
//! This is the process scheduler behind `chanmix study run`; the CLI only
//! parses its options and prints the [`Event`]s. Longest points start
//! first (the last to finish is then a short one); a stop request or a
//! deadline asks every running point to stop at its next step (SIGTERM
//! once: a second signal would abort it) and starts no new one.

use super::cost::Rate;
use super::workspace::{open_point_log, point_state, read_status, PointDir, LOG_FILE};
use super::PointState;
use crate::error::{ErrorKind, StudyError, EXIT_STOPPED};
use crate::lifecycle::{Deadline, StopFlag};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How to run the points.
#[derive(Clone, Debug)]
pub struct RunAllOptions {
    /// Points run at once (>= 1).
    pub jobs: usize,
    /// Threads of each point (>= 1).
    pub threads_per_job: usize,
    /// Only the points whose id starts with one of these (all if empty).
    pub only: Vec<String>,
    /// The chanmix executable the points run with.
    pub exe: PathBuf,
    /// When to stop (each point gets the time left as `--max-wall`).
    pub deadline: Option<Deadline>,
}

/// What the runner reports as it goes, for a progress display.
#[derive(Debug)]
pub enum Event {
    /// The plan, before anything starts.
    Plan {
        /// Points selected.
        total: usize,
        /// Of them, complete already.
        complete: usize,
        /// Of them, to run here.
        to_run: usize,
        /// Of them, running in another process (left alone).
        elsewhere: usize,
    },
    /// A stop was requested: the running points are asked to stop.
    Stopping,
    /// A point finished complete.
    Complete {
        /// Its id.
        id: String,
    },
    /// A point failed (or could not be started).
    Failed {
        /// Its id.
        id: String,
        /// What went wrong, as its status says.
        why: String,
        /// Its log.
        log: PathBuf,
    },
    /// Where the run stands (about every 200 ms).
    Progress {
        /// Points running now.
        running: usize,
        /// Core-seconds left: queued points in full, running ones from their status.
        core_seconds_left: f64,
    },
}

/// How the run ended.
#[derive(Debug, Default)]
pub struct RunAllSummary {
    /// Points selected.
    pub total: usize,
    /// Of them, complete now.
    pub complete: usize,
    /// Points running in another process (never counted as complete).
    pub elsewhere: Vec<String>,
    /// Points stopped resumably.
    pub stopped: Vec<String>,
    /// Points that failed.
    pub failed: Vec<String>,
    /// Whether a stop request or the deadline ended the run.
    pub asked_to_stop: bool,
}

/// Runs the unfinished points of `points` as child processes, `jobs` at a
/// time, until all are done, failed or stopped. The core-seconds of the
/// progress are at `rate`. Errors only where nothing can go on (the
/// executable cannot be started); a point's failure is in the summary.
pub fn run_all(
    points: Vec<PointDir>,
    opts: &RunAllOptions,
    rate: &Rate,
    stop: &StopFlag,
    mut on: impl FnMut(Event),
) -> Result<RunAllSummary, StudyError> {
    let mut sum = RunAllSummary::default();
    let mut todo: Vec<(PointDir, f64)> = Vec::new();
    for p in points {
        if !opts.only.is_empty() && !opts.only.iter().any(|o| p.point.id.starts_with(o.as_str())) {
            continue;
        }
        sum.total += 1;
        let st = point_state(&p);
        match st {
            PointState::Complete => sum.complete += 1,
            PointState::Running { .. } => sum.elsewhere.push(label(&p)),
            _ => {
                let left = p
                    .point
                    .particle_steps_between(st.steps_done(p.point.target), p.point.target)
                    / rate.of(p.point.cfg.dim());
                todo.push((p, left));
            }
        }
    }
    // Longest first, so that the last to finish is a short one.
    todo.sort_by(|a, b| b.1.total_cmp(&a.1));
    on(Event::Plan {
        total: sum.total,
        complete: sum.complete,
        to_run: todo.len(),
        elsewhere: sum.elsewhere.len(),
    });
    let mut running: Vec<(Child, PointDir)> = Vec::new();
    let mut queue = todo.into_iter();
    let busy = ErrorKind::Busy.exit_code();
    loop {
        let stopping =
            stop.requested().is_some() || opts.deadline.as_ref().is_some_and(|d| d.passed());
        if stopping && !sum.asked_to_stop {
            sum.asked_to_stop = true;
            on(Event::Stopping);
            for (c, _) in &running {
                // SAFETY: kill(2) on our own child's pid.
                unsafe {
                    libc::kill(c.id() as libc::pid_t, libc::SIGTERM);
                }
            }
        }
        while !sum.asked_to_stop && running.len() < opts.jobs {
            let Some((p, _)) = queue.next() else { break };
            match start(&p, opts) {
                Ok(child) => running.push((child, p)),
                // Nothing else can start either (the running points go on
                // and leave their state in the workspace).
                Err(StudyError::Io { path, source }) if path == opts.exe => {
                    return Err(StudyError::Io { path, source })
                }
                Err(e) => {
                    on(Event::Failed {
                        id: p.point.id.clone(),
                        why: e.to_string(),
                        log: p.file(LOG_FILE),
                    });
                    sum.failed.push(p.point.id.clone());
                }
            }
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            let status = running[k]
                .0
                .try_wait()
                .map_err(|e| StudyError::io(&running[k].1.dir, e))?;
            let Some(status) = status else {
                k += 1;
                continue;
            };
            let (_, p) = running.remove(k);
            match status.code() {
                Some(0) => {
                    sum.complete += 1;
                    on(Event::Complete {
                        id: p.point.id.clone(),
                    });
                }
                Some(EXIT_STOPPED) => sum.stopped.push(p.point.id.clone()),
                // Another runner took its lock first.
                Some(c) if c == busy => sum.elsewhere.push(label(&p)),
                _ => {
                    let why = match point_state(&p) {
                        PointState::Failed { error, .. } | PointState::Inconsistent { error } => {
                            error
                        }
                        s => format!("exit {status}, {}", s.word()),
                    };
                    on(Event::Failed {
                        id: p.point.id.clone(),
                        why,
                        log: p.file(LOG_FILE),
                    });
                    sum.failed.push(p.point.id.clone());
                }
            }
        }
        let running_left: f64 = running
            .iter()
            .map(|(_, p)| {
                let step = read_status(p).map_or(0, |s| s.step);
                p.point.particle_steps_between(step, p.point.target) / rate.of(p.point.cfg.dim())
            })
            .sum();
        let queued_left: f64 = queue.as_slice().iter().map(|(_, l)| l).sum();
        on(Event::Progress {
            running: running.len(),
            core_seconds_left: running_left + queued_left,
        });
    }
    Ok(sum)
}

/// A point as the summary names it: id and state-point label.
fn label(p: &PointDir) -> String {
    format!("{} ({})", p.point.id, p.label())
}

/// Starts `chanmix study run-point DIR` for one point, its output into the
/// point's log (never through a link), in its own process group (a Ctrl-C
/// reaches the runner, which asks each point to stop once).
fn start(p: &PointDir, opts: &RunAllOptions) -> Result<Child, StudyError> {
    let log = open_point_log(p)?;
    let out = log
        .try_clone()
        .map_err(|e| StudyError::io(p.file(LOG_FILE), e))?;
    let mut cmd = Command::new(&opts.exe);
    cmd.args(["study", "run-point"])
        .arg(&p.dir)
        .args(["--threads", &opts.threads_per_job.to_string()])
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(log);
    std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
    if let Some(d) = &opts.deadline {
        let left = d.at.saturating_duration_since(Instant::now());
        cmd.args(["--max-wall", &format!("{}", left.as_secs().max(1))])
            .args(["--stop-margin", "0"]);
    }
    cmd.spawn().map_err(|e| StudyError::io(&opts.exe, e))
}
