//! The Python environment of the third-party checks: made once under
//! target/tmp/pyenv from PyPI, with pinned versions (no manual step).
//! Included with `#[path = "common/python.rs"] mod python;`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The packages, pinned.
pub const PACKAGES: [&str; 10] = [
    "ase==3.30.0",
    "jsonschema==4.26.0",
    "mcap==1.6.0",
    "meshio==5.3.5",
    "msgpack==1.2.4",
    "ovito==3.17.2",
    "pillow==12.1.1",
    "pymcap-cli==0.34.0",
    "selenium==4.38.0",
    "signac==2.4.1",
];

pub fn venv() -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("pyenv");
    let py = dir.join("bin/python");
    let stamp = dir.join(".installed");
    let want = PACKAGES.join(" ");
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(want.as_str()) {
        let ok = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&dir)
            .status()
            .expect("python3 runs");
        assert!(ok.success(), "python3 -m venv failed");
        let ok = Command::new(&py)
            .args([
                "-m",
                "pip",
                "install",
                "--quiet",
                "--disable-pip-version-check",
            ])
            .args(PACKAGES)
            .status()
            .expect("pip runs");
        assert!(ok.success(), "pip install {want} failed");
        std::fs::write(&stamp, &want).unwrap();
    }
    dir
}
