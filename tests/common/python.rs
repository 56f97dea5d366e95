//! The Python environment of the third-party checks: made once per machine
//! from PyPI, with pinned versions (no manual step), in the per-user cache
//! beside row (`${XDG_CACHE_HOME:-~/.cache}/chanmix-test-tools/pyenv-<hash
//! of the pins>`): it is about 1 GB, and a fresh clone would otherwise
//! spend a minute of CI installing it again. Changing a pin makes a new one.
//! Included with `#[path = "common/python.rs"] mod python;`.
#![allow(dead_code)]

use std::path::PathBuf;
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
    let want = PACKAGES.join(" ");
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")));
    let base = match cache {
        Some(c) => c.join("chanmix-test-tools"),
        None => PathBuf::from(env!("CARGO_TARGET_TMPDIR")),
    };
    let base = base.as_path();
    std::fs::create_dir_all(base).unwrap();
    let lock = std::fs::File::create(base.join("pyenv.lock")).unwrap();
    // SAFETY: flock on the open descriptor of `lock`, released when it is
    // closed at the end of this function.
    let r = unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) };
    assert_eq!(r, 0, "flock {}", base.join("pyenv.lock").display());
    // FNV-1a of the pins: a new set of pins gets its own environment.
    let key = want.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    let dir = base.join(format!("pyenv-{key:016x}"));
    let py = dir.join("bin/python");
    let stamp = dir.join(".installed");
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
