//! Planning a resume: which step a recording continues from, with which
//! configuration, up to which step and into which file, and what to warn
//! about, decided from the scan of the input and the options alone, before
//! anything is read beyond the index or opened for writing.
//! [`Recording::resume`](super::Recording::resume) applies the plan: it
//! reads the resume point, checks it against the plan's configuration,
//! claims the output and copies what comes before.

use super::options::{ResumeOptions, Until};
use crate::config::RunConfig;
use crate::error::{Error, OutOfRange, Result};
use crate::output::partial_path;
use crate::record::check::Expect;
use crate::record::Scan;
use std::path::{Path, PathBuf};

/// What a resume will do (see the module's documentation).
#[derive(Debug)]
pub(super) struct ResumePlan {
    /// The resume point's step.
    pub from: u64,
    /// Whether it is a stop point (else a checkpoint).
    pub from_stop: bool,
    /// The configuration that made the steps up to `from` (a recording
    /// forced with another one later holds it as an earlier config).
    pub recorded: RunConfig,
    /// The configuration the run continues with (`recorded` with the
    /// overrides, if any).
    pub cfg: RunConfig,
    /// The step the run continues to.
    pub until: u64,
    /// The output.
    pub out: PathBuf,
    /// The partial it is written as.
    pub partial: PathBuf,
    /// Whether the output is the input itself.
    pub same_as_input: bool,
    /// A `.partial` input that the finished output supersedes.
    pub superseded: Option<PathBuf>,
    /// Notes and warnings for the caller.
    pub warnings: Vec<String>,
}

impl ResumePlan {
    /// The plan of resuming `input`, scanned as `s`, with `opts`.
    pub(super) fn of(input: &Path, s: &Scan, opts: &ResumeOptions) -> Result<ResumePlan> {
        let id = s.identity()?;
        let from = resume_step(s, opts.from_step, &id.cfg)?;
        let (recorded_toml, recorded) = match id.config_at(from) {
            Some((t, c)) => (t.to_string(), RunConfig::clone(c)),
            None => (id.config_toml.clone(), id.cfg.clone()),
        };
        let mut warnings = Vec::new();
        if let Some(e) = &s.error {
            // What the reader refused (damage, messages after a /stop) is
            // not carried over: the run continues from before it.
            warnings.push(format!(
                "note: {} is damaged: {}; nothing from there on is copied, and the run continues from step {from}",
                input.display(),
                e.lines().next().unwrap_or("")
            ));
        }
        if recorded.hash_hex() != id.cfg.hash_hex() {
            warnings.push(format!(
                "note: step {from} was made with an earlier configuration of this recording (hash {}; its config.toml, hash {}, was forced in after it), so the run continues with that one{}, as the run that checkpoint belongs to",
                recorded.hash_hex(),
                id.cfg.hash_hex(),
                if opts.overrides.is_empty() { "" } else { ", with the --set overrides on top" }
            ));
        }
        let cfg = if opts.overrides.is_empty() {
            recorded.clone()
        } else {
            let c = RunConfig::from_toml_with(&recorded_toml, &opts.overrides)?;
            warnings.extend(c.validate(opts.force)?);
            c
        };
        // A change of what the messages are indexed and sized by is refused
        // first: a checkpoint of another dimension would otherwise read as
        // damaged.
        if let Some(e) = Expect::of(&recorded)?.unchangeable(&Expect::of(&cfg)?) {
            return Err(e.into());
        }
        let from_stop = s
            .stopped
            .as_ref()
            .is_some_and(|sp| sp.step == from && !s.checkpoints.contains(&from));
        let until = resume_until(s, opts.until, from, &cfg)?;
        warnings.extend(cfg.check_cost(
            until - from,
            rayon::current_num_threads(),
            opts.record.force,
        )?);
        let (out, partial, same_as_input) = resume_output(input, opts.output.as_deref())?;
        // Only a partial that the output replaces in place is superseded;
        // one resumed into another file (`-o`) is left alone.
        let in_place = out == strip_partial(input);
        let superseded =
            (in_place && input.to_string_lossy().ends_with(".partial") && input != out)
                .then(|| input.to_path_buf());
        Ok(ResumePlan {
            from,
            from_stop,
            recorded,
            cfg,
            until,
            out,
            partial,
            same_as_input,
            superseded,
            warnings,
        })
    }
}

/// The resume step: `asked`, which must be a resume point, or the last one.
fn resume_step(s: &Scan, asked: Option<u64>, cfg: &RunConfig) -> Result<u64> {
    let last = s.last_resume_point().ok_or_else(|| Error::NotResumable {
        path: s.path().to_path_buf(),
        why: "holds no readable checkpoint to resume from".into(),
    })?;
    let Some(f) = asked else {
        return Ok(last);
    };
    let is_stop = s.stopped.as_ref().is_some_and(|sp| sp.step == f);
    if s.checkpoints.contains(&f) || is_stop {
        return Ok(f);
    }
    let every = cfg
        .cadences()
        .map(|c| c.checkpoint_every.to_string())
        .unwrap_or_else(|_| "?".into());
    let (first, last_ck) = (
        s.checkpoints.first().copied().unwrap_or(0),
        s.checkpoints.last().copied().unwrap_or(0),
    );
    Err(OutOfRange::new(
        "--from-step",
        f,
        format!(
            "no checkpoint at that step (checkpoints: {first} .. {last_ck}, every {every} steps{})",
            s.stopped
                .as_ref()
                .map(|sp| format!("; stopped at {}", sp.step))
                .unwrap_or_default()
        ),
    )
    .into())
}

/// Refuses a run longer than [`MAX_STEPS`](crate::record::MAX_STEPS).
pub(super) fn check_steps(field: &str, steps: u64) -> Result<()> {
    if steps > crate::record::MAX_STEPS {
        return Err(OutOfRange::new(
            field,
            steps,
            format!(
                "a run has at most {:e} steps (10^5 s of simulated time at dt = 1e-7 s)",
                crate::record::MAX_STEPS as f64
            ),
        )
        .into());
    }
    Ok(())
}

/// The step a resume runs to. Targets come from the verified identity and
/// checkpoints only (never from the step of some other message).
fn resume_until(s: &Scan, until: Until, from: u64, cfg: &RunConfig) -> Result<u64> {
    let target = s.target_steps().unwrap_or(from);
    let last_ck = s.checkpoints.last().copied().unwrap_or(from).max(from);
    let u = match until {
        Until::Target => target,
        Until::Step(u) => {
            check_steps("--until-step", u)?;
            u
        }
        Until::Extend(t) => {
            let steps = t / cfg.numerics.dt;
            if !(t.is_finite() && t >= 0.0 && steps <= crate::record::MAX_STEPS as f64) {
                return Err(OutOfRange::new(
                    "--extend",
                    t,
                    format!(
                        "must be a finite time >= 0 s of at most {:e} steps",
                        crate::record::MAX_STEPS as f64
                    ),
                )
                .into());
            }
            target.max(last_ck) + steps.round() as u64
        }
    };
    let u = cfg.synchronised_at_or_after(u);
    check_steps("the resumed run's last step", u)?;
    if u < from {
        return Err(OutOfRange::new(
            "--until-step",
            u,
            format!("must not be before the resume point at step {from}"),
        )
        .into());
    }
    Ok(u)
}

/// The output of a resume and the partial it is written as; whether the
/// output is the input itself.
fn resume_output(input: &Path, output: Option<&Path>) -> Result<(PathBuf, PathBuf, bool)> {
    let out = output
        .map(Path::to_path_buf)
        .unwrap_or_else(|| strip_partial(input));
    let same_as_input = out == input
        || (out.exists()
            && input.exists()
            && std::fs::canonicalize(&out).map_err(|e| Error::io("cannot resolve", &out, e))?
                == std::fs::canonicalize(input)
                    .map_err(|e| Error::io("cannot resolve", input, e))?);
    let mut partial = partial_path(&out);
    if partial == input {
        let mut p = out.as_os_str().to_owned();
        p.push(".resume.partial");
        partial = PathBuf::from(p);
    }
    Ok((out, partial, same_as_input))
}

/// The final name of a partial: `x.mcap.partial` and `x.mcap.resume.partial`
/// (what an interrupted resume of `x.mcap.partial` leaves) both continue `x.mcap`.
fn strip_partial(p: &Path) -> PathBuf {
    let s = p.to_string_lossy();
    match s
        .strip_suffix(".resume.partial")
        .or_else(|| s.strip_suffix(".partial"))
    {
        Some(t) => PathBuf::from(t),
        None => p.to_path_buf(),
    }
}

/// Whether `partial` holds a checkpoint or a stop point that `resume` can
/// continue from (what the advice to resume it needs).
pub(super) fn resumable(partial: &Path) -> bool {
    crate::record::scan(partial).is_ok_and(|s| !s.checkpoints.is_empty() || s.stopped.is_some())
}
