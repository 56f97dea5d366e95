//! Helpers of the tests that drive `chanmix study ...` through the binary
//! (tests/e2e/study.rs, tests/e2e/report.rs): a fixed rate file, so that no test
//! measures the machine, and runners that keep the exit code and both
//! streams and fail on a panic. Included with
//! `#[path = "../common/cli.rs"] mod cli;` beside `mod rec;`.
#![allow(dead_code)]

use super::rec::{bin, TmpDir};
use std::path::{Path, PathBuf};
use std::process::Command;

/// A rate file with round numbers (2D 1e7, 3D 5e6 particle-steps/s per
/// core), written into `t`: the dry run's prices are then exact.
pub fn rate_file(t: &TmpDir) -> PathBuf {
    let p = t.join("rate.json");
    std::fs::write(
        &p,
        r#"{"rate_2d": 1.0e7, "rate_3d": 5.0e6, "source": "test rates"}"#,
    )
    .unwrap();
    p
}

/// What a finished `chanmix` said.
pub struct Out {
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
}

/// Runs `chanmix args` with the test rate file; any exit code, never a panic.
pub fn cm(t: &TmpDir, args: &[&str]) -> Out {
    let o = Command::new(bin())
        .args(args)
        .env("CHANMIX_RATE_FILE", rate_file(t))
        .output()
        .expect("chanmix runs");
    let r = Out {
        code: o.status.code(),
        stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    };
    assert!(
        !r.stderr.contains("panicked"),
        "chanmix {args:?} panicked:\n{}",
        r.stderr
    );
    r
}

/// Runs `chanmix args` and requires exit code 0.
pub fn ok(t: &TmpDir, args: &[&str]) -> Out {
    let r = cm(t, args);
    assert_eq!(
        r.code,
        Some(0),
        "chanmix {args:?} failed:\n{}{}",
        r.stdout,
        r.stderr
    );
    r
}

/// A path as an argument.
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The repository (studies/, presets).
pub fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}
