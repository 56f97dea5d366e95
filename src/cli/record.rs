//! `chanmix record`: a run written as an MCAP recording with checkpoints.

use super::run::{progress, steps_for};
use super::{thread_pool, ConfigArgs};
use crate::config::RunConfig;
use crate::record::observer::Observer;
use crate::record::writer::{Background, Recorder, SyncFile};
use crate::record::{observer_for, run_meta};
use crate::sim::Simulation;
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::ProgressBar;
use std::fs::{File, OpenOptions};
use std::io::{Seek, Write};
use std::path::{Path, PathBuf};

/// Options of `chanmix record`.
#[derive(Args, Debug, Clone)]
pub struct RecordArgs {
    /// Configuration source and overrides.
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Number of DEM steps.
    #[arg(long, conflicts_with = "until")]
    pub steps: Option<u64>,
    /// Simulated time to reach [s] (default: one transit).
    #[arg(long)]
    pub until: Option<f64>,
    /// Worker threads (results do not depend on it).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output recording.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The `.partial` path of an output.
pub fn partial_path(out: &Path) -> PathBuf {
    let mut s = out.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

/// Opens `partial` for writing under an exclusive lock (released when the
/// process ends, even by SIGKILL). Refuses an existing `out` unless
/// `overwrite`, and a partial that another process holds.
pub fn open_output(
    out: &Path,
    partial: &Path,
    overwrite: bool,
    allow_existing_partial: bool,
) -> Result<File> {
    if out.exists() && !overwrite {
        bail!(
            "output {} exists; pass --overwrite to replace it",
            out.display()
        );
    }
    let existed = partial.exists();
    let f = OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .read(true)
        .open(partial)
        .with_context(|| format!("cannot open {}", partial.display()))?;
    match f.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            bail!(
                "another process is writing {} (it holds the lock)",
                partial.display()
            )
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(e).context(format!("cannot lock {}", partial.display()))
        }
    }
    if existed && !overwrite && !allow_existing_partial {
        bail!(
            "{} exists (an interrupted recording?): continue it with `chanmix resume {}`, or pass --overwrite to start afresh",
            partial.display(),
            partial.display()
        );
    }
    f.set_len(0)?;
    Ok(f)
}

/// Steps a simulation to `until`, writing every observed message.
pub fn record_loop<const D: usize, W: Write + Seek + Send + 'static>(
    sim: &mut Simulation<D>,
    obs: &mut Observer,
    rec: &mut Background<W>,
    until: u64,
    pb: &ProgressBar,
) -> Result<()> {
    while sim.step_index() < until {
        sim.step()?;
        let s = sim.step_index();
        for m in obs.observe(sim, false, s == until) {
            rec.write(m)?;
        }
        if s.is_multiple_of(1000) {
            pb.set_position(s);
        }
    }
    pb.finish_and_clear();
    Ok(())
}

fn record_dim<const D: usize>(cfg: &RunConfig, n: u64, file: File, pb: &ProgressBar) -> Result<()> {
    let rec = Recorder::create(SyncFile::new(file), &run_meta(cfg, n), &cfg.to_toml())?;
    let mut rec = Background::spawn(rec);
    let mut sim = Simulation::<D>::new(cfg)?;
    let mut obs = observer_for(cfg);
    for m in obs.observe(&mut sim, true, n == 0) {
        rec.write(m)?;
    }
    record_loop(&mut sim, &mut obs, &mut rec, n, pb)?;
    rec.finish()?;
    Ok(())
}

/// Runs `chanmix record`.
pub fn run(a: RecordArgs) -> Result<()> {
    let cfg = a.config.load()?;
    let n = steps_for(&cfg, a.steps, a.until)?;
    let partial = partial_path(&a.output);
    let file = open_output(&a.output, &partial, a.overwrite, false)?;
    let pool = thread_pool(a.threads)?;
    let pb = progress(n, a.quiet, "record");
    let t0 = std::time::Instant::now();
    pool.install(|| match cfg.dim {
        2 => record_dim::<2>(&cfg, n, file, &pb),
        _ => record_dim::<3>(&cfg, n, file, &pb),
    })
    .with_context(|| {
        format!(
            "recording into {} (kept; resume it with `chanmix resume`)",
            partial.display()
        )
    })?;
    std::fs::rename(&partial, &a.output).with_context(|| {
        format!(
            "cannot rename {} to {}",
            partial.display(),
            a.output.display()
        )
    })?;
    let size = std::fs::metadata(&a.output).map(|m| m.len()).unwrap_or(0);
    eprintln!(
        "recorded {} steps in {:.2} s into {} ({:.2} MB)",
        n,
        t0.elapsed().as_secs_f64(),
        a.output.display(),
        size as f64 / 1e6
    );
    Ok(())
}
