//! `chanmix record`: a run written as an MCAP recording with checkpoints.

use super::run::{progress, steps_for, RunSpec};
use super::{conclude, thread_pool, StopArgs};
use crate::lifecycle::{RecordOptions, Recording, StopFlag};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

/// Options of `chanmix record`.
#[derive(Args, Debug, Clone)]
pub struct RecordArgs {
    /// Configuration, length, threads.
    #[command(flatten)]
    pub run: RunSpec,
    /// Output recording.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output file.
    #[arg(long)]
    pub overwrite: bool,
    /// Graceful stop on a wall-time limit (SIGTERM, SIGINT and SIGUSR1
    /// always stop gracefully).
    #[command(flatten)]
    pub stop: StopArgs,
}

/// Runs `chanmix record`.
pub fn run(a: RecordArgs) -> Result<()> {
    // First, so that a signal from now on stops gracefully.
    let stop = StopFlag::on_signals()?;
    let cfg = a.run.config.load()?;
    let n = steps_for(&cfg, a.run.steps, a.run.until)?;
    let opts = RecordOptions {
        overwrite: a.overwrite,
        stop: Some(stop),
        deadline: a.stop.deadline()?,
        force: a.run.config.force,
    };
    let pool = thread_pool(a.run.threads)?;
    let pb = progress(n, a.run.quiet, "record");
    let summary = pool.install(|| -> Result<_> {
        let mut rec = Recording::create(&a.output, &cfg, n, opts)?;
        for w in rec.warnings() {
            eprintln!("{w}");
        }
        let outcome = rec.run(&mut |s| pb.set_position(s)).with_context(|| {
            format!(
                "recording into {} (kept; resume it with `chanmix resume`)",
                rec.partial().display()
            )
        })?;
        pb.finish_and_clear();
        conclude(rec, outcome)
    })?;
    eprintln!(
        "recorded {} steps in {:.2} s into {} ({:.2} MB)",
        summary.steps,
        summary.seconds,
        summary.path.display(),
        summary.bytes as f64 / 1e6
    );
    Ok(())
}
