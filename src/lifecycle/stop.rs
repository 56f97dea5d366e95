//! A graceful stop, for schedulers and for people.
//!
//! A recorded run checks a [`StopFlag`] after every step and a
//! [`Deadline`] every few steps. When either says stop, the run finishes the
//! step it is in, writes a `/stop` resume point there, flushes and fsyncs,
//! and leaves its `.partial` for `chanmix resume`, which continues with
//! exactly the messages the uninterrupted run would have written.
//!
//! Schedulers ask with SIGTERM (Slurm at the time limit or on preemption,
//! then SIGKILL after its grace time), people with Ctrl-C (SIGINT); SIGUSR1
//! is what `sbatch --signal=USR1@120` sends ahead of the limit.
//! [`StopFlag::on_signals`] turns all three into a stop request; a SIGINT
//! after any of them aborts at once (exit code 130), leaving the file as a
//! crash would: resumable from its last durable checkpoint.
//!
//! A wall-time limit stops the same way, a safety margin before the limit:
//! `--max-wall`, the `ACTION_WALLTIME_IN_MINUTES` that the workflow tool row
//! sets in its job scripts, and Slurm's `SLURM_JOB_END_TIME`, whichever ends first.

use crate::error::{OutOfRange, EXIT_ABORTED};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

pub use crate::error::StopReason;

/// The value of a flag that was asked to stop without a signal.
const REQUESTED: usize = usize::MAX;

/// A shared request to stop: set by signal handlers or by any thread,
/// polled by the run after every step (one atomic load).
#[derive(Clone, Debug, Default)]
pub struct StopFlag {
    state: Arc<AtomicUsize>,
}

impl StopFlag {
    /// A flag nobody has set yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the run to stop after its current step.
    pub fn request(&self) {
        self.state.store(REQUESTED, Ordering::SeqCst);
    }

    /// Why a stop was asked for, if it was.
    pub fn requested(&self) -> Option<StopReason> {
        match self.state.load(Ordering::Relaxed) {
            0 => None,
            REQUESTED => Some(StopReason::Requested),
            s => Some(StopReason::Signal(s as i32)),
        }
    }

    /// A flag set by SIGTERM, SIGINT and SIGUSR1 (the handlers stay
    /// installed for the life of the process). Once one of them has come, a
    /// SIGINT exits the process at once with code 130: the impatient second
    /// Ctrl-C, for a stop that takes too long.
    pub fn on_signals() -> std::io::Result<StopFlag> {
        use signal_hook::consts::{SIGINT, SIGTERM, SIGUSR1};
        let flag = StopFlag::new();
        let armed = Arc::new(AtomicBool::new(false));
        // Order matters: SIGINT's abort looks at the flag before SIGINT's
        // own handler below arms it, so only a later SIGINT aborts.
        signal_hook::flag::register_conditional_shutdown(SIGINT, EXIT_ABORTED, Arc::clone(&armed))?;
        for sig in [SIGTERM, SIGINT, SIGUSR1] {
            signal_hook::flag::register(sig, Arc::clone(&armed))?;
            signal_hook::flag::register_usize(sig, Arc::clone(&flag.state), sig as usize)?;
        }
        Ok(flag)
    }
}

/// A wall-time limit: stop when it is reached.
#[derive(Clone, Debug)]
pub struct Deadline {
    /// When to stop (the limit minus the margin).
    pub at: Instant,
    /// Where the limit came from, e.g. `--max-wall 23h30m`.
    pub source: String,
}

/// The margin kept before a wall-time limit: one minute, or a tenth of the
/// time left when that is shorter (a checkpoint of the paper's largest
/// systems is written and synced in a few seconds).
pub fn default_margin(left: Duration) -> Duration {
    Duration::from_secs(60).min(left / 10)
}

impl Deadline {
    /// Whether it has passed.
    pub fn passed(&self) -> bool {
        Instant::now() >= self.at
    }

    /// The earliest of the limits that apply to this process, each less a
    /// margin (`margin`, or [`default_margin`]): `max_wall` from now,
    /// `ACTION_WALLTIME_IN_MINUTES` from now (row's job walltime; the job
    /// may have started a little earlier, which the margin covers), and
    /// `SLURM_JOB_END_TIME` (seconds since the epoch). `None` if no limit
    /// is set. A malformed environment value is an error naming it.
    pub fn from_limits(
        max_wall: Option<Duration>,
        margin: Option<Duration>,
    ) -> Result<Option<Deadline>, OutOfRange> {
        let now = Instant::now();
        let mut limits: Vec<(Duration, String)> = Vec::new();
        if let Some(w) = max_wall {
            limits.push((w, format!("--max-wall {}", format_duration(w))));
        }
        if let Ok(v) = std::env::var("ACTION_WALLTIME_IN_MINUTES") {
            let minutes: f64 = v
                .trim()
                .parse()
                .ok()
                .filter(|m: &f64| *m > 0.0 && m.is_finite())
                .ok_or_else(|| {
                    OutOfRange::new(
                        "ACTION_WALLTIME_IN_MINUTES",
                        &v,
                        "must be a number of minutes > 0",
                    )
                })?;
            limits.push((
                Duration::from_secs_f64(minutes * 60.0),
                format!("ACTION_WALLTIME_IN_MINUTES={v}"),
            ));
        }
        if let Ok(v) = std::env::var("SLURM_JOB_END_TIME") {
            let end: u64 = v.trim().parse().map_err(|_| {
                OutOfRange::new("SLURM_JOB_END_TIME", &v, "must be seconds since the epoch")
            })?;
            let epoch = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap_or_default()
                .as_secs_f64();
            let left = (end as f64 - epoch).max(0.0);
            limits.push((
                Duration::from_secs_f64(left),
                format!("SLURM_JOB_END_TIME={v}"),
            ));
        }
        Ok(limits
            .into_iter()
            .min_by_key(|(left, _)| *left)
            .map(|(left, source)| Deadline {
                at: now + left.saturating_sub(margin.unwrap_or_else(|| default_margin(left))),
                source,
            }))
    }
}

/// Parses a duration such as `23h30m`, `90m`, `1d`, `45s`, `1.5h` or a
/// plain number of seconds.
pub fn parse_duration(text: &str) -> Option<Duration> {
    let t = text.trim();
    if let Ok(s) = t.parse::<f64>() {
        return (s.is_finite() && s >= 0.0).then(|| Duration::from_secs_f64(s));
    }
    let mut total = 0.0;
    let mut num = String::new();
    let mut any = false;
    for c in t.chars() {
        if c.is_ascii_digit() || c == '.' {
            num.push(c);
            continue;
        }
        let unit = match c {
            'd' => 86_400.0,
            'h' => 3_600.0,
            'm' => 60.0,
            's' => 1.0,
            _ => return None,
        };
        let v: f64 = num.parse().ok()?;
        total += v * unit;
        num.clear();
        any = true;
    }
    (any && num.is_empty() && total.is_finite()).then(|| Duration::from_secs_f64(total))
}

/// A duration as `1h2m3s` (whole seconds; sub-second as seconds with decimals).
pub fn format_duration(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 60.0 {
        return format!("{s}s");
    }
    let total = d.as_secs();
    let (h, m, sec) = (total / 3600, (total / 60) % 60, total % 60);
    let mut out = String::new();
    if h > 0 {
        out += &format!("{h}h");
    }
    if m > 0 {
        out += &format!("{m}m");
    }
    if sec > 0 {
        out += &format!("{sec}s");
    }
    out
}
