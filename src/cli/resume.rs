//! `chanmix resume`: continue a recording from its last (or a chosen)
//! checkpoint into a new recording whose messages up to that checkpoint
//! are copied and whose later messages are those the uninterrupted run
//! would have written.

use super::record::{open_output, partial_path, record_loop};
use super::run::progress;
use super::thread_pool;
use crate::config::RunConfig;
use crate::record::observer::Message;
use crate::record::writer::{Background, Recorder, SyncFile};
use crate::record::{observer_for, read_checkpoint, run_meta, scan};
use crate::replay::{check_checkpoint, copy_until, recording_config};
use crate::sim::{Setup, Simulation};
use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};

/// Options of `chanmix resume`.
#[derive(Args, Debug, Clone)]
pub struct ResumeArgs {
    /// The recording to continue (complete or .partial).
    pub file: PathBuf,
    /// Resume from this checkpoint step (default: the last readable one).
    #[arg(long)]
    pub from_step: Option<u64>,
    /// Run until this step (default: the recording's target).
    #[arg(long, conflicts_with = "extend")]
    pub until_step: Option<u64>,
    /// Run this many simulated seconds beyond the recording's target.
    #[arg(long)]
    pub extend: Option<f64>,
    /// Output (default: the input without `.partial`, or the input itself).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Override configuration keys (a changed config is refused unless --force).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Continue although the checkpoint's format or config differs (the
    /// result is then not bit-identical to an uninterrupted run).
    #[arg(long)]
    pub force: bool,
    /// Replace an existing output file.
    #[arg(long)]
    pub overwrite: bool,
    /// Worker threads.
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Field-by-field differences between two configurations (dotted keys).
pub fn config_diff(a: &RunConfig, b: &RunConfig) -> Vec<String> {
    fn walk(prefix: &str, a: &toml::Value, b: &toml::Value, out: &mut Vec<String>) {
        match (a, b) {
            (toml::Value::Table(ta), toml::Value::Table(tb)) => {
                let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    match (ta.get(k), tb.get(k)) {
                        (Some(x), Some(y)) => walk(&p, x, y, out),
                        (Some(x), None) => out.push(format!("{p}: recorded {x}, now absent")),
                        (None, Some(y)) => {
                            out.push(format!("{p}: absent in the recording, now {y}"))
                        }
                        (None, None) => {}
                    }
                }
            }
            (x, y) if x != y => out.push(format!("{prefix}: recorded {x}, now {y}")),
            _ => {}
        }
    }
    let va = toml::Value::try_from(a).expect("config to toml");
    let vb = toml::Value::try_from(b).expect("config to toml");
    let mut out = Vec::new();
    walk("", &va, &vb, &mut out);
    out
}

fn strip_partial(p: &Path) -> PathBuf {
    let s = p.to_string_lossy();
    // `x.mcap.resume.partial` is what an interrupted resume of
    // `x.mcap.partial` leaves: it continues `x.mcap` too.
    match s
        .strip_suffix(".resume.partial")
        .or_else(|| s.strip_suffix(".partial"))
    {
        Some(t) => PathBuf::from(t),
        None => p.to_path_buf(),
    }
}

fn resume_dim<const D: usize>(
    cfg: &RunConfig,
    input: &Path,
    from: u64,
    until: u64,
    partial: &Path,
    file: std::fs::File,
    quiet: bool,
) -> Result<()> {
    let ck = read_checkpoint(input, from).map_err(|e| anyhow!(e))?;
    let state = ck.to_state::<D>().map_err(|e| anyhow!(e))?;
    let mut rec = Recorder::create(SyncFile::new(file), &run_meta(cfg, until), &cfg.to_toml())?;
    // Copy everything up to and including the checkpoint's step.
    copy_until(input, from, |r| {
        let topic = crate::record::wire::topic::ALL
            .into_iter()
            .find(|t| *t == r.topic)
            .ok_or_else(|| format!("unknown topic {}", r.topic))?;
        rec.write(&Message {
            topic,
            step: r.step,
            log_time: r.log_time,
            data: r.data,
        })
        .map_err(|e| e.to_string())
    })
    .map_err(|e| anyhow!(e))
    .with_context(|| format!("copying {} up to step {from}", input.display()))?;
    let mut rec = Background::spawn(rec);
    let mut sim = Simulation::from_state(Setup::<D>::new(cfg), state);
    let mut obs = observer_for(cfg);
    let pb = progress(until, quiet, "resume");
    pb.set_position(from);
    record_loop(&mut sim, &mut obs, &mut rec, until, &pb)?;
    rec.finish()
        .with_context(|| format!("finishing {}", partial.display()))?;
    Ok(())
}

/// Runs `chanmix resume`.
pub fn run(a: ResumeArgs) -> Result<()> {
    let s = scan(&a.file)?;
    let recorded =
        recording_config(&s.config_toml).map_err(|e| anyhow!("the recording's config: {e}"))?;
    let cfg = if a.set.is_empty() {
        recorded.clone()
    } else {
        let c = RunConfig::from_toml_with(&s.config_toml, &a.set)?;
        c.validate(a.force)?;
        c
    };
    let last_ck = *s.checkpoints.last().ok_or_else(|| {
        anyhow!(
            "{} holds no readable checkpoint to resume from",
            a.file.display()
        )
    })?;
    let from = match a.from_step {
        Some(f) => {
            if !s.checkpoints.contains(&f) {
                bail!(
                    "--from-step {f}: no checkpoint at that step (checkpoints: {} .. {}, every {} steps)",
                    s.checkpoints[0],
                    last_ck,
                    cfg.record.checkpoint_every
                );
            }
            f
        }
        None => last_ck,
    };
    let ck = read_checkpoint(&a.file, from).map_err(|e| anyhow!(e))?;
    // A damaged checkpoint is refused before the output is opened.
    match cfg.dim {
        2 => ck.to_state::<2>().map(drop),
        _ => ck.to_state::<3>().map(drop),
    }
    .map_err(|e| anyhow!(e))?;
    let mut problems = check_checkpoint(&ck, &cfg);
    problems.extend(config_diff(&recorded, &cfg));
    if !problems.is_empty() {
        let list = problems
            .iter()
            .map(|p| format!("  {p}"))
            .collect::<Vec<_>>()
            .join("\n");
        if !a.force {
            bail!("the checkpoint at step {from} does not match this run:\n{list}\n(pass --force to continue anyway; the result will not be bit-identical to the original run)");
        }
        eprintln!("warning: continuing despite differences; the result is NOT bit-identical to the original run:\n{list}");
    }
    let target: u64 = s
        .meta
        .get("target_steps")
        .and_then(|t| t.parse().ok())
        .unwrap_or(from);
    let until = match (a.until_step, a.extend) {
        (Some(u), _) => u,
        (None, Some(t)) => {
            if !(t.is_finite() && t >= 0.0) {
                bail!("--extend = {t} is out of range: must be a finite time >= 0 s");
            }
            target.max(s.last_step.unwrap_or(0)) + (t / cfg.numerics.dt).round() as u64
        }
        (None, None) => target,
    };
    // Checked before the output is opened, so a refusal leaves no file.
    if until < from {
        bail!("--until-step {until} is before the resume checkpoint at step {from}");
    }
    let out = a.output.clone().unwrap_or_else(|| strip_partial(&a.file));
    let same_as_input = out == a.file
        || (out.exists()
            && a.file.exists()
            && std::fs::canonicalize(&out)? == std::fs::canonicalize(&a.file)?);
    let mut partial = partial_path(&out);
    if partial == a.file {
        let mut p = out.as_os_str().to_owned();
        p.push(".resume.partial");
        partial = PathBuf::from(p);
    }
    let file = open_output(&out, &partial, a.overwrite || same_as_input, true)?;
    let pool = thread_pool(a.threads)?;
    eprintln!(
        "resuming {} from step {from} to step {until} into {}",
        a.file.display(),
        out.display()
    );
    pool.install(|| match cfg.dim {
        2 => resume_dim::<2>(&cfg, &a.file, from, until, &partial, file, a.quiet),
        _ => resume_dim::<3>(&cfg, &a.file, from, until, &partial, file, a.quiet),
    })?;
    std::fs::rename(&partial, &out)
        .with_context(|| format!("cannot rename {} to {}", partial.display(), out.display()))?;
    if a.file.to_string_lossy().ends_with(".partial") && a.file != out && a.file.exists() {
        std::fs::remove_file(&a.file).ok();
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}
