//! The in-process and single-command tests in one binary: random streams,
//! Table I, configuration, contacts, inflow, turbulence, determinism and
//! the golden hash, the analyser, the reference recordings and the exit
//! codes. One binary, not ten, because every integration-test binary costs
//! 20-60 s of a fresh release build (one codegen unit and thin LTO each),
//! which was most of CI's 20 minutes; and the tests here share no
//! process-wide state (no signal handlers, no resource limits), so they can
//! run side by side. Run one part with `cargo test --profile ci --test physics
//! config::`.

#[path = "../common/mod.rs"]
mod common;

mod analysis;
mod config;
mod contacts;
mod determinism;
mod exit_codes;
mod inflow;
mod params;
mod reference;
mod rng;
mod turbulence;
