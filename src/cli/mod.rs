//! Command-line interface: one module per subcommand, each exposing
//! `run(args) -> anyhow::Result<()>` that parses nothing itself, calls the
//! library and prints. Errors keep the library's typed error inside their
//! context, which [`main`] maps to the documented exit codes.

pub mod analyze;
pub mod bench;
pub mod demo;
pub mod export;
pub mod info;
pub mod params;
pub mod plot;
pub mod record;
pub mod recover;
pub mod replay;
pub mod resume;
pub mod run;
pub mod study;

use crate::config::RunConfig;
use crate::error::{kind_of, ErrorKind, OutOfRange};
use crate::lifecycle::{parse_duration, Deadline, Recording, RunOutcome, Stopped, Summary};
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::time::Duration;

/// The exit codes, for `chanmix --help` (and the README's table).
pub fn exit_codes_help() -> String {
    let codes: Vec<String> = crate::error::EXIT_CODES
        .iter()
        .map(|(c, m)| format!("{c} {m}"))
        .collect();
    format!("Exit codes: {}.", codes.join("; "))
}

/// chanmix: particle mixing in turbulent channel flow (Burgener, Kadau & Herrmann),
/// simulated deterministically.
///
/// Exit codes: 0 success, 1 run failed, 2 bad input, 3 corrupt or truncated
/// recording, 4 verification mismatch, 5 output locked by another process,
/// 75 stopped early and resumable, 130 aborted by a second Ctrl-C.
#[derive(Parser, Debug)]
#[command(name = "chanmix", version, about, long_about = None, after_help = exit_codes_help())]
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
    /// Particle frames for viewers: extended XYZ (OVITO), VTU/PVD (ParaView), Foxglove MCAP.
    Export(export::ExportArgs),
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
    /// Parameter sweeps: a study file laid out as a signac/row workspace,
    /// run here or through row on Slurm, resumable after any stop.
    Study(study::StudyArgs),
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
        Command::Export(a) => export::run(a),
        Command::Recover(a) => recover::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Analyze(a) => analyze::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Study(a) => study::run(a),
    }
}

/// Runs a parsed command line and returns the process exit code, having
/// printed the error (or, for a graceful stop, the one line that says where
/// it stopped and how to resume).
pub fn main(cli: Cli) -> i32 {
    match dispatch(cli) {
        Ok(()) => 0,
        Err(e) => {
            let kind = kind_of(&e);
            if kind == ErrorKind::Stopped {
                eprintln!("chanmix: {e}");
            } else {
                eprintln!("Error: {}", message(&e));
            }
            kind.exit_code()
        }
    }
}

/// An error with its causes, each said once: a cause whose text its
/// context already holds (an I/O error inside a message that quotes it) is
/// not repeated.
pub fn message(e: &anyhow::Error) -> String {
    // anyhow's contexts are the error's sources, so the library's one rule
    // of flattening applies as it is.
    crate::error::chain(e.as_ref())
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
    #[arg(long, allow_hyphen_values = true, value_parser = count)]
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
        let cfg = match &self.config {
            Some(f) => {
                crate::output::check_regular(f).map_err(crate::Error::from)?;
                let text = std::fs::read_to_string(f)
                    .map_err(|e| crate::Error::io("cannot read the config file", f, e))?;
                RunConfig::from_toml_with(&text, &overrides)
                    .with_context(|| format!("in config file {}", f.display()))?
            }
            None => RunConfig::preset(self.preset.as_deref().unwrap_or("quick-2d"), &overrides)?,
        };
        for w in cfg.validate(self.force)? {
            eprintln!("{w}");
        }
        Ok(cfg)
    }
}

/// When a recorded run stops early, resumably (see `lifecycle::stop`).
#[derive(Args, Debug, Clone, Default)]
pub struct StopArgs {
    /// Stop gracefully before this much wall time has passed, e.g. 23h30m,
    /// 90m, 3600 (seconds); also ACTION_WALLTIME_IN_MINUTES (row) and
    /// SLURM_JOB_END_TIME are honoured, whichever ends first.
    #[arg(long, value_name = "DURATION", value_parser = duration)]
    pub max_wall: Option<Duration>,
    /// Safety margin before the wall-time limit (default: 1 minute, or a
    /// tenth of the time left if that is shorter).
    #[arg(long, value_name = "DURATION", value_parser = duration)]
    pub stop_margin: Option<Duration>,
}

/// A whole number >= 0 from the command line; a negative one is a range
/// error (not "unexpected argument '-5'").
pub fn count(s: &str) -> std::result::Result<u64, String> {
    match s.trim().parse::<i128>() {
        Ok(v) if v < 0 => Err(format!("{s} is out of range: must be a whole number >= 0")),
        Ok(v) => u64::try_from(v)
            .map_err(|_| format!("{s} is out of range: must be at most {}", u64::MAX)),
        Err(_) => Err(format!("'{s}' is not a whole number")),
    }
}

/// [`count`] for a `usize`.
pub fn count_usize(s: &str) -> std::result::Result<usize, String> {
    let v = count(s)?;
    usize::try_from(v).map_err(|_| format!("{s} is out of range: must be at most {}", usize::MAX))
}

fn duration(s: &str) -> std::result::Result<Duration, String> {
    parse_duration(s)
        .ok_or_else(|| format!("'{s}' is not a duration (e.g. 23h30m, 90m, 45s, 1.5h, or seconds)"))
}

impl StopArgs {
    /// The deadline these options and the environment set, if any.
    pub fn deadline(&self) -> Result<Option<Deadline>> {
        Ok(Deadline::from_limits(self.max_wall, self.stop_margin)?)
    }
}

/// Finishes a recording that reached its target, or suspends one whose
/// stop was requested (returned as an error of kind `Stopped`, exit 75).
pub fn conclude(rec: Recording, outcome: RunOutcome) -> Result<Summary> {
    match outcome {
        RunOutcome::Reached => Ok(rec.finish()?),
        RunOutcome::StopRequested(why) => {
            let stopped: Stopped = rec.suspend(why)?;
            Err(crate::Error::Stopped(stopped).into())
        }
    }
}

/// Builds a rayon pool with `threads` threads (default: all cores).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        if t == 0 {
            return Err(OutOfRange::new("--threads", 0, "must be >= 1").into());
        }
        b = b.num_threads(t);
    }
    Ok(b.build()?)
}
