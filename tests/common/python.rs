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

/// The environment, made on first use. The tests of one binary run side by
/// side and several ask for it, and two test processes may too, so making
/// it is serialised within the process (a mutex) and across processes (an
/// flock on `pyenv.lock`): a second caller waits and finds it made.
pub fn venv() -> PathBuf {
    use std::os::fd::AsRawFd;
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _in_process = LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let base = Path::new(env!("CARGO_TARGET_TMPDIR"));
    std::fs::create_dir_all(base).unwrap();
    let lock = std::fs::File::create(base.join("pyenv.lock")).unwrap();
    // SAFETY: flock on the open descriptor of `lock`, released when it is
    // closed at the end of this function.
    let r = unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) };
    assert_eq!(r, 0, "flock {}", base.join("pyenv.lock").display());
    let dir = base.join("pyenv");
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
