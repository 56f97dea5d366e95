//! The committed reference recordings (recordings/, made by
//! `bash recordings/regenerate.sh`) replay bit for bit, and their
//! diagnostics equal the committed expected values. A change of physics
//! or of the format fails here until the recordings are regenerated.

use std::path::Path;
use std::process::Command;

fn check(name: &str) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let file = root.join(format!("{name}.mcap"));
    let out = Command::new(env!("CARGO_BIN_EXE_chanmix"))
        .args(["replay", "--verify"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "replay --verify {name}: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let scan = chanmix::record::scan(&file).unwrap();
    assert!(scan.complete && scan.error.is_none());
    let expected: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join(format!("expected/{name}.info.json"))).unwrap(),
    )
    .unwrap();
    let got = serde_json::to_value(&scan).unwrap();
    for key in [
        "last_diagnostics",
        "checkpoints",
        "counts",
        "meta",
        "first_step",
        "last_step",
    ] {
        assert_eq!(
            got[key], expected[key],
            "{name}: {key} differs from recordings/expected"
        );
    }
    assert!(
        std::fs::metadata(&file).unwrap().len() <= 2_000_000,
        "{name} is over 2 MB"
    );
}

#[test]
fn quick_2d_reference_replays_bit_for_bit() {
    check("quick-2d");
}

#[test]
fn tiny_3d_reference_replays_bit_for_bit() {
    check("tiny-3d");
}

/// Recording quick-2d again, as recordings/regenerate.sh does, gives the
/// committed file byte for byte: whatever the recorder gained since (the
/// optional Foxglove channel, off by default), a run that does not ask for
/// it writes exactly what it wrote before.
#[test]
fn quick_2d_reference_is_recorded_again_byte_for_byte() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("recordings");
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("reference-again");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("quick-2d.mcap");
    let st = Command::new(env!("CARGO_BIN_EXE_chanmix"))
        .args(["record", "--quiet", "--overwrite", "--preset", "quick-2d"])
        .args(["--steps", "30000", "-o"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let (got, want) = (
        std::fs::read(&out).unwrap(),
        std::fs::read(root.join("quick-2d.mcap")).unwrap(),
    );
    assert_eq!(got.len(), want.len(), "sizes differ");
    let first = got.iter().zip(&want).position(|(a, b)| a != b);
    assert_eq!(first, None, "the files differ first at byte {first:?}");
}
