//! `chanmix export`: a recording's particle frames for viewers: extended
//! XYZ (OVITO, ASE), VTU + PVD (ParaView) or a Foxglove MCAP.

use crate::export::{export, ExportOptions, Format, Source};
use crate::record::Identity;
use anyhow::Result;
use clap::{Args, ValueEnum};
use std::path::PathBuf;

/// The formats on the command line.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FormatArg {
    /// Extended XYZ, one file (OVITO, ASE): DIR/<name>.xyz.
    Xyz,
    /// VTK XML: DIR/<name>/<name>_<step>.vtu and DIR/<name>.pvd (ParaView).
    Vtu,
    /// An MCAP file with foxglove.PointCloud frames (Foxglove): -o is the file.
    Foxglove,
}

/// Options of `chanmix export`.
#[derive(Args, Debug)]
#[command(after_help = "Examples:
  chanmix export run.mcap --format xyz -o view/          # view/run.xyz: ovito view/run.xyz
  chanmix export run.mcap --format vtu -o view/          # view/run.pvd: paraview view/run.pvd
  chanmix export run.mcap --format foxglove -o view.mcap # open view.mcap in Foxglove
  chanmix export run.mcap --format vtu -o view/ --resimulate --every 100
                                                         # a frame every 100 steps, re-simulated")]
pub struct ExportArgs {
    /// The recording.
    pub file: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    pub format: FormatArg,
    /// Output directory (xyz, vtu) or file (foxglove).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Frames at this step and after.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, default_value_t = 0)]
    pub from_step: u64,
    /// Frames up to and including this step (default: the end).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count)]
    pub until_step: Option<u64>,
    /// Only frames at steps that are multiples of K (default: every
    /// recorded frame; with --resimulate, the recording's frame cadence).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, value_name = "K")]
    pub every: Option<u64>,
    /// Fill frames by re-simulating from the checkpoints (verified against
    /// each closing checkpoint bit for bit), e.g. to see steps the
    /// recording has no frame of.
    #[arg(long)]
    pub resimulate: bool,
    /// Replace an existing output (only once the new one is complete).
    #[arg(long)]
    pub overwrite: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `chanmix export`.
pub fn run(a: ExportArgs) -> Result<()> {
    // SIGTERM/SIGINT: remove the unfinished output, exit 75.
    crate::output::exit_on_signals("export")?;
    let (_, id) = Identity::open(&a.file)?;
    let until = a.until_step.unwrap_or(u64::MAX);
    let end = until.min(id.target);
    let pb = super::run::progress(end.saturating_sub(a.from_step), a.quiet, "export");
    let opt = ExportOptions {
        format: match a.format {
            FormatArg::Xyz => Format::Xyz,
            FormatArg::Vtu => Format::Vtu,
            FormatArg::Foxglove => Format::Foxglove,
        },
        from: a.from_step,
        until,
        every: a.every,
        source: if a.resimulate {
            Source::Resimulate
        } else {
            Source::Recorded
        },
        overwrite: a.overwrite,
    };
    let from = a.from_step;
    let s = export(&a.file, &a.output, &opt, |step| {
        pb.set_position(step.saturating_sub(from))
    });
    pb.finish_and_clear();
    let s = s?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    let (first, last) = s.steps.unwrap_or((0, 0));
    println!(
        "exported {} {} frames (steps {first}..={last}, {} particles in all) to {}: {:.1} MB in {:.2} s ({:.0} frames/s, {:.0} MB/s)",
        s.frames,
        s.source,
        s.particles,
        s.files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" and "),
        s.bytes as f64 / 1e6,
        s.seconds,
        s.frames as f64 / s.seconds.max(1e-9),
        s.bytes as f64 / 1e6 / s.seconds.max(1e-9)
    );
    Ok(())
}
