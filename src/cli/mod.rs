//! Command-line interface: one module per subcommand, each exposing
//! `run(args) -> anyhow::Result<()>`.

pub mod analyze;
pub mod bench;
pub mod demo;
pub mod info;
pub mod params;
pub mod plot;
pub mod record;
pub mod recover;
pub mod replay;
pub mod resume;
pub mod run;

use crate::config::RunConfig;
use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};

/// chanmix: particle mixing in turbulent channel flow (Burgener, Kadau & Herrmann),
/// simulated deterministically.
#[derive(Parser, Debug)]
#[command(name = "chanmix", version, about, long_about = None)]
pub struct Cli {
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Print the Reynolds-dependent parameters (the paper's Table I, derived).
    Params(params::ParamsArgs),
    /// Run a simulation and print its diagnostics and state hash.
    Run(run::RunArgs),
    /// Run and write an MCAP recording with periodic checkpoints.
    Record(record::RecordArgs),
    /// Continue a recording from its last (or a chosen) checkpoint.
    Resume(resume::ResumeArgs),
    /// Re-simulate a recording and check it bit for bit.
    Replay(replay::ReplayArgs),
    /// Show what a recording holds.
    Info(info::InfoArgs),
    /// Rewrite a truncated recording as a valid one.
    Recover(recover::RecoverArgs),
    /// Measure particle-steps per second on the paper's systems.
    Bench(bench::BenchArgs),
    /// A guided tour on the built-in quick-2d preset.
    Demo(demo::DemoArgs),
    /// Lambda(x), D(x), MSD and clustering from a recording, at any slice geometry.
    Analyze(analyze::AnalyzeArgs),
    /// The paper's figures from a recording (SVG and PNG).
    Plot(plot::PlotArgs),
}

/// Dispatches a parsed command line.
pub fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Params(a) => params::run(a),
        Command::Run(a) => run::run(a),
        Command::Record(a) => record::run(a),
        Command::Resume(a) => resume::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Info(a) => info::run(a),
        Command::Recover(a) => recover::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Analyze(a) => analyze::run(a),
        Command::Plot(a) => plot::run(a),
    }
}

/// Where a run's configuration comes from.
#[derive(Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// A built-in preset: quick-2d, paper-2d or paper-3d.
    #[arg(long, conflicts_with = "config")]
    pub preset: Option<String>,
    /// A TOML configuration file.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Override any key, e.g. --set turbulence.reynolds=300 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Seed of every random stream (overrides the config's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run even if dt exceeds t_c/10 (with a warning).
    #[arg(long)]
    pub force: bool,
}

impl ConfigArgs {
    /// Loads, overrides and validates the configuration; prints warnings.
    pub fn load(&self) -> Result<RunConfig> {
        let mut overrides = self.set.clone();
        if let Some(s) = self.seed {
            overrides.push(format!("seed={s}"));
        }
        let cfg = match (&self.preset, &self.config) {
            (Some(p), None) => RunConfig::preset(p, &overrides)?,
            (None, Some(f)) => {
                let text = std::fs::read_to_string(f)
                    .with_context(|| format!("cannot read config file {}", f.display()))?;
                RunConfig::from_toml_with(&text, &overrides)
                    .with_context(|| format!("in config file {}", f.display()))?
            }
            (None, None) => RunConfig::preset("quick-2d", &overrides)?,
            (Some(_), Some(_)) => bail!("give either --preset or --config, not both"),
        };
        for w in cfg.validate(self.force)? {
            eprintln!("{w}");
        }
        Ok(cfg)
    }
}

/// Builds a rayon pool with `threads` threads (default: all cores).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        if t == 0 {
            bail!("--threads = 0 is out of range: must be >= 1");
        }
        b = b.num_threads(t);
    }
    Ok(b.build()?)
}
