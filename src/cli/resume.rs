//! `chanmix resume`: continue a recording from its last (or a chosen)
//! checkpoint into a new recording whose messages up to that checkpoint
//! are copied and whose later messages are those the uninterrupted run
//! would have written.

use super::run::progress;
use super::{conclude, thread_pool, StopArgs};
use crate::lifecycle::{RecordOptions, Recording, ResumeOptions, StopFlag, Until};
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// Options of `chanmix resume`.
#[derive(Args, Debug, Clone)]
pub struct ResumeArgs {
    /// The recording to continue (complete, .partial, or stopped).
    pub file: PathBuf,
    /// Resume from this checkpoint step (default: the last readable one,
    /// or where a stopped run stopped).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count)]
    pub from_step: Option<u64>,
    /// Run until this step (default: the recording's target).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, conflicts_with = "extend")]
    pub until_step: Option<u64>,
    /// Run this many simulated seconds beyond the recording's target.
    #[arg(long, allow_hyphen_values = true)]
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
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Graceful stop on a wall-time limit (signals always stop gracefully).
    #[command(flatten)]
    pub stop: StopArgs,
}

/// Runs `chanmix resume`.
pub fn run(a: ResumeArgs) -> Result<()> {
    let stop = StopFlag::on_signals()?;
    let opts = ResumeOptions {
        from_step: a.from_step,
        until: match (a.until_step, a.extend) {
            (Some(u), _) => Until::Step(u),
            (None, Some(t)) => Until::Extend(t),
            (None, None) => Until::Target,
        },
        output: a.output.clone(),
        overrides: a.set.clone(),
        force: a.force,
        record: RecordOptions {
            overwrite: a.overwrite,
            stop: Some(stop),
            deadline: a.stop.deadline()?,
            force: a.force,
        },
    };
    let pool = thread_pool(a.threads)?;
    let summary = pool.install(|| -> Result<_> {
        let mut rec = Recording::resume(&a.file, opts)?;
        for w in rec.warnings() {
            eprintln!("{w}");
        }
        eprintln!(
            "resuming {} from step {} to step {} into {}",
            a.file.display(),
            rec.from_step(),
            rec.target(),
            rec.path().display()
        );
        let pb = progress(rec.target(), a.quiet, "resume");
        pb.set_position(rec.from_step());
        let outcome = rec.run(&mut |s| pb.set_position(s))?;
        pb.finish_and_clear();
        conclude(rec, outcome)
    })?;
    eprintln!("wrote {}", summary.path.display());
    Ok(())
}
