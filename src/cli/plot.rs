//! `chanmix plot`: the figures only (SVG and PNG), from the same analysis
//! as `chanmix analyze`.

use super::analyze::AnalysisArgs;
use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

/// Options of `chanmix plot`.
#[derive(Args, Debug, Clone)]
pub struct PlotArgs {
    /// The recording.
    pub file: PathBuf,
    /// Geometry and range.
    #[command(flatten)]
    pub analysis: AnalysisArgs,
    /// Directory for the figures.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Runs `chanmix plot`.
pub fn run(a: PlotArgs) -> Result<()> {
    // SIGTERM/SIGINT: remove an unfinished figure, exit 75.
    crate::output::exit_on_signals("plot")?;
    let r = a.analysis.run(&a.file)?;
    let files = crate::plot::write_figures(&r, &a.out).map_err(crate::Error::from)?;
    for f in &files {
        println!("{}", f.display());
    }
    Ok(())
}
