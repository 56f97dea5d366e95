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
