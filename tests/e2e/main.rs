//! The end-to-end tests in one binary: recording, resume and replay
//! (recording), integrity of damaged and forged files (integrity), SIGKILL
//! at random moments (kill), the library's graceful stop (stop), studies
//! (study) and their report in a real browser (report), and third-party
//! readers of our files (interop, viewers), and a study through row, locally
//! and on a real Slurm cluster (slurm).
//!
//! One binary, not eight, because every integration-test binary costs a
//! link of the whole crate and its dependencies in the release build, which
//! was most of CI's time; and these tests share no process-wide state (no
//! global allocator, no resource limit, no environment variable set), so
//! they can run side by side. The tests that do set such state stay in
//! binaries of their own: `faults` (a counting global allocator) and
//! `mutations` (an address-space limit); the Slurm test passes its
//! environment to its commands instead of setting the process's. Their temporary directories are kept
//! apart per file (`rec::TmpDir` prefixes the calling file's name). Run one
//! part with `cargo test --profile ci --test e2e study::`.

#[path = "../common/apt.rs"]
mod apt;
#[path = "../common/cli.rs"]
mod cli;
#[path = "../common/python.rs"]
mod python;
#[path = "../common/rec.rs"]
mod rec;

mod integrity;
mod interop;
mod kill;
mod multistep;
mod recording;
mod report;
mod slurm;
mod stop;
mod study;
mod viewers;
