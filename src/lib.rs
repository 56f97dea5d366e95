//! chanmix: a deterministic DEM simulator of two particle species mixing in
//! turbulent channel flow (Burgener, Kadau & Herrmann), with recording,
//! replay and analysis.
//!
//! The library is the product; the `chanmix` binary is a thin shell over it.
//! Record a run, stop it, resume it, check it and analyse it:
//!
//! ```no_run
//! use chanmix::analysis::{analyze, Options};
//! use chanmix::config::RunConfig;
//! use chanmix::lifecycle::{RecordOptions, Recording, RunOutcome};
//! # fn main() -> chanmix::Result<()> {
//! let cfg = RunConfig::preset("quick-2d", &["seed=7".to_string()])?;
//! cfg.validate(false)?;
//! let mut rec = Recording::create("q.mcap".as_ref(), &cfg, 130_000, RecordOptions::default())?;
//! if rec.run(&mut |_step| {})? == RunOutcome::Reached {
//!     let summary = rec.finish()?;
//!     let report = chanmix::replay::verify(&summary.path, |_| {})?;
//!     assert!(report.mismatch.is_none());
//!     let r = analyze(&summary.path, &Options::default())?;
//!     println!("dLambda/dx = {:?}", r.measures.lambda_fit.map(|f| f.slope));
//! }
//! # Ok(()) }
//! ```
//!
//! Errors are typed ([`Error`], with [`ErrorKind`] for branching); nothing
//! below `cli` returns a `String` error.

// Index loops over dimensions and particle ranges read like the formulas they
// implement; iterator rewrites would obscure them.
#![allow(clippy::needless_range_loop)]

// In data-path order, each module using only those above it (number
// formatting first, then the error vocabulary, which defines every error
// family and uses nothing else of the library); rustfmt.toml keeps this
// order (reorder_modules = false).
/// Numbers as text: one way per kind of output (tables, files, messages).
pub mod text;
/// Errors of the whole library, and their exit codes.
pub mod error;
/// Fixed-size vectors and the few geometric helpers the physics shares.
pub mod math;
/// Counter-based random streams: one per purpose, particle and step.
pub mod rng;
/// The paper's constants and Table I derived from R_lambda.
pub mod params;
/// A run's configuration: presets, TOML, validation, its cost.
pub mod config;
/// The simulation: state, forces, integration, boundaries, turbulence.
pub mod sim;
/// The one protocol by which every output file is written and locked.
pub mod output;
/// The recording file (MCAP): its channels, writer, reader, checks, recovery.
pub mod record;
/// A recorded run's lifecycle: create, stop, suspend, resume, finish.
pub mod lifecycle;
/// Re-simulating a recording: verification bit for bit, frames at any step.
pub mod replay;
/// Mixing statistics from a recording: Lambda, D, the MSD, at any slicing.
pub mod analysis;
/// Figures of one run's analysis.
pub mod plot;
/// Recordings in the viewers' formats: XYZ, VTU/PVD, Foxglove.
pub mod export;
/// This machine's speed, which every cost estimate is priced at.
pub mod bench;
/// Parameter sweeps as signac workspaces, run here, by row or on Slurm.
pub mod study;
/// The reproduction report: the paper's claims checked against a study's points.
pub mod report;
/// The command line: parses, calls the library, prints.
pub mod cli;

pub use error::{Error, ErrorKind, Result};
