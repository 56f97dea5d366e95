//! chanmix: a deterministic DEM simulator of two particle species mixing in
//! turbulent channel flow (Burgener, Kadau & Herrmann), with recording,
//! replay and analysis.

// Index loops over dimensions and particle ranges read like the formulas they
// implement; iterator rewrites would obscure them.
#![allow(clippy::needless_range_loop)]

pub mod analysis;
pub mod cli;
pub mod config;
pub mod math;
pub mod params;
pub mod plot;
pub mod record;
pub mod replay;
pub mod rng;
pub mod sim;
