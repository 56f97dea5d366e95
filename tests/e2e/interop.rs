//! Third-party readers read our files: the Python `mcap` and `msgpack`
//! packages decode every channel (tests/python/check_mcap.py; the optional
//! Foxglove channel is validated with `jsonschema`), and
//! `pymcap-cli doctor` reports no error. The virtual environment is made
//! here (once per machine, in ~/.cache/chanmix-test-tools), from PyPI, with pinned versions: no manual step.

use crate::python;
use python::venv;
use std::path::{Path, PathBuf};
use std::process::Command;

fn record(dir: &Path, name: &str, args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let st = Command::new(env!("CARGO_BIN_EXE_chanmix"))
        .arg("record")
        .args(args)
        .arg("--quiet")
        .arg("--overwrite")
        .arg("-o")
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    out
}

#[test]
fn python_readers_decode_every_channel_and_doctor_is_clean() {
    let env = venv();
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("interop");
    std::fs::create_dir_all(&dir).unwrap();
    let files = [
        record(
            &dir,
            "q2.mcap",
            &["--preset", "quick-2d", "--steps", "12000"],
        ),
        record(
            &dir,
            "q3.mcap",
            &[
                "--preset",
                "paper-3d",
                "--set",
                "domain.lx=0.0008",
                "--set",
                "domain.ly=0.0004",
                "--set",
                "domain.lz=0.0002",
                "--set",
                "particles.initial=\"filled\"",
                "--set",
                "record.frame_every=1000",
                "--set",
                "record.tracer_every=1000",
                "--set",
                "record.checkpoint_every=2000",
                "--set",
                "record.grid=[8,8,4]",
                "--steps",
                "4000",
            ],
        ),
        record(
            &dir,
            "q2-foxglove.mcap",
            &[
                "--preset",
                "quick-2d",
                "--steps",
                "6000",
                "--set",
                "record.foxglove=true",
                "--set",
                "record.foxglove_every=1500",
            ],
        ),
    ];
    let schemas = Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_mcap.py");
    for f in &files {
        let out = Command::new(env.join("bin/python"))
            .arg(&script)
            .arg(f)
            .arg(&schemas)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && text.trim_end().ends_with("ok"),
            "python check failed on {}: {}{}",
            f.display(),
            text,
            String::from_utf8_lossy(&out.stderr)
        );
        if f.ends_with("q2-foxglove.mcap") {
            assert!(
                text.contains("/foxglove/particles 5 valid against Foxglove's schema"),
                "{text}"
            );
        }
        let out = Command::new(env.join("bin/pymcap-cli"))
            .arg("doctor")
            .arg(f)
            .env("COLUMNS", "200")
            .output()
            .unwrap();
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(
            out.status.success(),
            "doctor failed on {}: {text}",
            f.display()
        );
        assert!(
            text.contains("passed MCAP doctor checks"),
            "doctor output: {text}"
        );
        for line in text.lines() {
            let l = line.to_ascii_lowercase();
            assert!(
                !l.contains("│ error") && !l.contains("│ warning"),
                "doctor reports a problem: {line}"
            );
        }
    }
}
