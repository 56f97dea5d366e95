//! `chanmix recover`: rewrite a truncated recording as a valid one, keeping
//! every complete chunk, the metadata and the attachments.

use crate::record::recover::recover;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// Options of `chanmix recover`.
#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// The damaged recording.
    pub file: PathBuf,
    /// Output.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Replace an existing output.
    #[arg(long)]
    pub overwrite: bool,
}

/// Runs `chanmix recover`.
pub fn run(a: RecoverArgs) -> Result<()> {
    // SIGTERM/SIGINT: remove the unfinished copy (the input is untouched), exit 75.
    crate::output::exit_on_signals("recover")?;
    let r = recover(&a.file, &a.output, a.overwrite)?;
    println!("{}", r.describe());
    Ok(())
}
