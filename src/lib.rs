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
//! use chanmix::record::{RecordOptions, Recording, RunOutcome};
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

pub mod analysis;
pub mod cli;
pub mod config;
pub mod error;
pub mod export;
pub mod math;
pub mod output;
pub mod params;
pub mod plot;
pub mod record;
pub mod replay;
/// The reproduction report: the paper's claims checked against a study's points.
pub mod report;
pub mod rng;
pub mod sim;
pub mod study;

pub use error::{Error, ErrorKind, Result};
