//! `chanmix replay --verify`: re-simulate every segment between checkpoints
//! (in parallel) and check every recorded message bit for bit.

use super::thread_pool;
use crate::error::{Error, OutOfRange};
use crate::replay::verify;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// Options of `chanmix replay`.
#[derive(Args, Debug)]
pub struct ReplayArgs {
    /// The recording.
    pub file: PathBuf,
    /// Check every checkpoint and frame bit for bit (the only mode so far).
    #[arg(long)]
    pub verify: bool,
    /// Worker threads (segments run in parallel).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize)]
    pub threads: Option<usize>,
}

/// Runs `chanmix replay`.
pub fn run(a: ReplayArgs) -> Result<()> {
    if !a.verify {
        return Err(OutOfRange::new(
            "--verify",
            "missing",
            "replay needs --verify (re-simulate and compare); to continue a run use `chanmix resume`",
        )
        .into());
    }
    // SIGTERM/SIGINT: a clear "stopped" (exit 75), not death by the signal.
    crate::output::exit_on_signals("replay --verify")?;
    let pool = thread_pool(a.threads)?;
    let t0 = std::time::Instant::now();
    let report = pool.install(|| verify(&a.file, |s| eprint!("\rverified up to step {s}")))?;
    eprintln!();
    if let Some(m) = report.mismatch {
        return Err(Error::Mismatch(m).into());
    }
    println!(
        "verified: {} segments, {} messages match bit for bit ({:.2} s)",
        report.segments,
        report.messages,
        t0.elapsed().as_secs_f64()
    );
    for (first, last, why) in &report.unverified {
        println!("NOT verified: steps {first}..{last}: {why}");
    }
    if let Some((from, last, n)) = report.tail {
        println!(
            "note: the recording ends without a closing checkpoint: its {n} messages after the last checkpoint (step {from}) up to step {last} were re-simulated from that checkpoint and match (counted above); resume it from step {from} to complete it"
        );
    }
    for m in &report.missing {
        if report.stopped.is_none() || !m.contains("stopped early") {
            println!("note: incomplete: {m}");
        }
    }
    if let Some((from, stop, n)) = report.stopped {
        println!(
            "note: the run was stopped early at step {stop}: its {n} messages after the last checkpoint (step {from}) and the stop point's state were re-simulated and match; `chanmix resume {}` continues it",
            a.file.display()
        );
    }
    if !report.unverified.is_empty() {
        return Err(Error::CannotResimulate {
            path: a.file.clone(),
            why: format!(
                "the steps of {} of its parts (step 0 and the segments between checkpoints; listed above) could not be re-simulated, so the recording is not verified as a whole",
                report.unverified.len()
            ),
        }
        .into());
    }
    Ok(())
}
