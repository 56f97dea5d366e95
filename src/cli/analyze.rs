//! `chanmix analyze`: Lambda(x), D(x), the lateral MSD and a clustering
//! measure from a recording, at a slice geometry chosen after the run (from
//! the base grid, or by verified re-simulation).

use super::thread_pool;
use crate::analysis::geometry::GeometrySpec;
use crate::analysis::{analyze, output, Options, Report};
use anyhow::{Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};

/// Slice geometry and range options, shared by `analyze` and `plot`.
#[derive(Args, Debug, Clone, Default)]
pub struct AnalysisArgs {
    /// Slice centres x_s [m], comma-separated (default: one slice per base-grid column).
    #[arg(
        long,
        allow_hyphen_values = true,
        value_delimiter = ',',
        conflicts_with = "slice_spacing"
    )]
    pub slices_at: Option<Vec<f64>>,
    /// Slices every DX metres, starting at x = 0.
    #[arg(long, allow_hyphen_values = true, value_name = "DX")]
    pub slice_spacing: Option<f64>,
    /// Slice width [m] (default: one base-grid column, or DX with --slice-spacing).
    #[arg(long, allow_hyphen_values = true, value_name = "W")]
    pub slice_width: Option<f64>,
    /// Lateral intervals n_s across y (default: the base grid's).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize, value_name = "N")]
    pub ny: Option<usize>,
    /// Intervals across z, 3D only (default: the base grid's; averaged over).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize, value_name = "N")]
    pub nz: Option<usize>,
    /// Analyse samples after this step (default: steady state from /diagnostics).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count)]
    pub from_step: Option<u64>,
    /// Up to and including this step (default: the end).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count)]
    pub until_step: Option<u64>,
    /// Re-simulate the segments from the checkpoints (automatic when the
    /// geometry is not on the base grid).
    #[arg(long, conflicts_with = "base_only")]
    pub resimulate: bool,
    /// Never re-simulate: fail if the geometry is not on the base grid.
    #[arg(long)]
    pub base_only: bool,
    /// Re-simulation samples every K steps (default: the recording's record.sample_every).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count, value_name = "K")]
    pub sample_every: Option<u64>,
    /// Reference position of D(x)/D(x_ref) [m] (default 0.8 L_x, `analysis::X_REF_FRACTION`).
    #[arg(long, allow_hyphen_values = true)]
    pub x_ref: Option<f64>,
    /// Worker threads for re-simulation (default: all cores).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize)]
    pub threads: Option<usize>,
    /// Analyse a range that spans a forced resume with another
    /// configuration, with the last one's parameters (refused otherwise).
    #[arg(long)]
    pub mixed_configs: bool,
}

impl AnalysisArgs {
    /// The analysis options.
    pub fn options(&self) -> Options {
        Options {
            geometry: GeometrySpec {
                slices_at: self.slices_at.clone(),
                slice_spacing: self.slice_spacing,
                slice_width: self.slice_width,
                ny: self.ny,
                nz: self.nz,
            },
            from_step: self.from_step,
            until_step: self.until_step,
            resimulate: self.resimulate,
            base_only: self.base_only,
            sample_every: self.sample_every,
            x_ref: self.x_ref,
            mixed_configs: self.mixed_configs,
        }
    }

    /// Runs the analysis in a pool of `--threads` threads.
    pub fn run(&self, file: &Path) -> Result<Report> {
        let pool = thread_pool(self.threads)?;
        let opt = self.options();
        pool.install(|| analyze(file, &opt))
            .with_context(|| format!("analysing {}", file.display()))
    }
}

/// Options of `chanmix analyze`.
#[derive(Args, Debug, Clone)]
pub struct AnalyzeArgs {
    /// The recording.
    pub file: PathBuf,
    /// Geometry and range.
    #[command(flatten)]
    pub analysis: AnalysisArgs,
    /// Output on stdout.
    #[arg(long, default_value = "text", value_parser = ["text", "csv", "json"])]
    pub format: String,
    /// Write one CSV per table, the summary, the JSON and the figures into DIR.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// Writes tables and figures into `dir`; returns the files written.
pub fn write_outputs(r: &Report, dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files = output::write_tables(r, dir)
        .map_err(crate::Error::from)
        .context("writing tables")?;
    files.extend(crate::plot::write_figures(r, dir).map_err(crate::Error::from)?);
    Ok(files)
}

/// Runs `chanmix analyze`.
pub fn run(a: AnalyzeArgs) -> Result<()> {
    // SIGTERM/SIGINT: remove unfinished tables or figures, exit 75.
    crate::output::exit_on_signals("analyze")?;
    let t0 = std::time::Instant::now();
    let r = a.analysis.run(&a.file)?;
    for n in r
        .notes
        .iter()
        .filter(|n| n.starts_with("incomplete recording"))
    {
        eprintln!("warning: {n}");
    }
    match a.format.as_str() {
        "json" => println!("{}", output::json(&r)),
        "csv" => print!("{}", output::csv(&r)),
        _ => print!("{}", output::summary(&r)),
    }
    if let Some(dir) = &a.out {
        use std::io::Write as _;
        std::io::stdout().flush().ok();
        let files = write_outputs(&r, dir)?;
        eprintln!(
            "wrote {} files into {} ({:.2} s)",
            files.len(),
            dir.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
