//! `chanmix export` read by the viewers' own readers: extended XYZ by ASE
//! (`ase.io.read(..., index=":")`), VTU/PVD by meshio, the Foxglove MCAP by
//! the python `mcap` reader with every message validated (`jsonschema`)
//! against Foxglove's published schemas. Positions, ids and times equal the
//! recording's bit for bit (tests/python/check_export.py). Re-simulated
//! frames equal recorded ones where both exist. The vendored Foxglove
//! schemas equal the npm package's. Bad input fails cleanly and leaves
//! nothing behind.

#[path = "common/python.rs"]
mod python;
#[path = "common/rec.rs"]
mod rec;

use rec::{chanmix, record, TmpDir};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Runs check_export.py; returns its output (asserting "ok").
fn check(args: &[&Path], steps: Option<&[u64]>) -> String {
    let env = python::venv();
    let mut c = Command::new(env.join("bin/python"));
    c.arg(repo().join("tests/python/check_export.py"))
        .args(args);
    if let Some(s) = steps {
        c.arg(
            s.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(","),
        );
    }
    let out = c.output().expect("python runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success() && text.trim_end().ends_with("ok"),
        "check_export.py {args:?} failed:\n{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// A quick-2d recording of 6000 steps with a frame every 1000 steps and a
/// checkpoint every 2000.
fn small(t: &TmpDir) -> PathBuf {
    let p = t.join("run.mcap");
    record(
        &p,
        6000,
        &[
            "--set",
            "record.frame_every=1000",
            "--set",
            "record.checkpoint_every=2000",
        ],
    );
    p
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn xyz_vtu_and_foxglove_read_back_bit_for_bit() {
    let t = TmpDir::new("viewers-read");
    let run = small(&t);
    let out = t.join("view");
    let frames: Vec<u64> = (0..=6).map(|k| k * 1000).collect();
    for f in ["xyz", "vtu"] {
        let r = chanmix(["export", s(&run), "--format", f, "-o", s(&out), "--quiet"]).ok();
        assert!(
            r.stdout.contains("exported 7 recorded frames"),
            "{}",
            r.stdout
        );
    }
    let fox = t.join("view.mcap");
    chanmix([
        "export",
        s(&run),
        "--format",
        "foxglove",
        "-o",
        s(&fox),
        "--quiet",
    ])
    .ok();
    let x = check(
        &[&run, Path::new("xyz"), &out.join("run.xyz")],
        Some(&frames),
    );
    assert!(x.contains("7 frames read by ase, 7 equal"), "{x}");
    assert!(x.contains("7 frames read by ovito, 7 equal"), "{x}");
    let v = check(
        &[&run, Path::new("vtu"), &out.join("run.pvd")],
        Some(&frames),
    );
    assert!(
        v.contains("7 frames read by meshio through the pvd, 7 equal"),
        "{v}"
    );
    check(
        &[
            &run,
            Path::new("foxglove"),
            &fox,
            &repo().join("schemas/foxglove"),
        ],
        Some(&frames),
    );
    // Nothing half-written is left beside the outputs.
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names
            .iter()
            .all(|n| !n.contains("partial") && !n.ends_with(".old")),
        "{names:?}"
    );
}

#[test]
fn resimulated_frames_fill_the_gaps_and_equal_the_recorded_ones() {
    let t = TmpDir::new("viewers-resim");
    let run = small(&t);
    let out = t.join("view");
    // Steps 1500..=4500 every 500: the recorded frames 2000, 3000, 4000 and
    // four that were never recorded.
    let range = [
        "--every",
        "500",
        "--from-step",
        "1500",
        "--until-step",
        "4500",
    ];
    let r = export(
        &run,
        "xyz",
        &out,
        &[&range[..], &["--resimulate", "--quiet", "--json"]].concat(),
    )
    .ok();
    let j: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    assert_eq!(j["frames"], 7, "{j}");
    assert_eq!(j["source"], "re-simulated");
    let steps: Vec<u64> = (3..=9).map(|k| k * 500).collect();
    let x = check(
        &[&run, Path::new("xyz"), &out.join("run.xyz")],
        Some(&steps),
    );
    assert!(x.contains("7 frames read by ase, 3 equal"), "{x}");
    // Without --resimulate the same range has only the recorded frames.
    let r = export(
        &run,
        "xyz",
        &t.join("rec"),
        &[&range[..], &["--quiet"]].concat(),
    )
    .ok();
    assert!(
        r.stdout.contains("exported 3 recorded frames"),
        "{}",
        r.stdout
    );
    // The re-simulated file's frames at recorded steps are the recorded
    // export's text, byte for byte.
    let a = std::fs::read_to_string(out.join("run.xyz")).unwrap();
    let b = std::fs::read_to_string(t.join("rec/run.xyz")).unwrap();
    let frames = |text: &str| -> Vec<String> {
        let mut v = Vec::new();
        let lines: Vec<&str> = text.lines().collect();
        let mut i = 0;
        while i < lines.len() {
            let n: usize = lines[i].parse().unwrap();
            v.push(lines[i..i + n + 2].join("\n"));
            i += n + 2;
        }
        v
    };
    let (fa, fb) = (frames(&a), frames(&b));
    assert_eq!(fa.len(), 7);
    assert_eq!(vec![&fa[1], &fa[3], &fa[5]], fb.iter().collect::<Vec<_>>());
}

/// `chanmix export RUN --format FORMAT -o OUT EXTRA...`.
fn export(run: &Path, format: &str, out: &Path, extra: &[&str]) -> rec::Run {
    let mut a = vec!["export", s(run), "--format", format, "-o", s(out)];
    a.extend_from_slice(extra);
    chanmix(a)
}

#[test]
fn bad_input_fails_cleanly_and_leaves_nothing() {
    let t = TmpDir::new("viewers-bad");
    let run = small(&t);
    let out = t.join("view");
    export(&run, "xyz", &out, &["--every", "0"]).fails(2, &["--every", "0", "at least 1"]);
    // No recorded frame in range: the error suggests --resimulate.
    let range = [
        "--every",
        "1500",
        "--from-step",
        "1",
        "--until-step",
        "2999",
    ];
    export(&run, "vtu", &out, &range).fails(2, &["no /particles frame", "--resimulate", "1000"]);
    assert!(
        std::fs::read_dir(&out).map(|d| d.count()).unwrap_or(0) == 0,
        "a failed export left files"
    );
    // An existing output is refused without --overwrite, and kept.
    export(&run, "xyz", &out, &["--quiet"]).ok();
    let before = std::fs::read(out.join("run.xyz")).unwrap();
    export(&run, "xyz", &out, &["--until-step", "2000"])
        .fails(2, &["run.xyz", "exists", "--overwrite"]);
    assert_eq!(std::fs::read(out.join("run.xyz")).unwrap(), before);
    export(
        &run,
        "xyz",
        &out,
        &["--until-step", "2000", "--overwrite", "--quiet"],
    )
    .ok();
    assert!(std::fs::read(out.join("run.xyz")).unwrap().len() < before.len());
    // VTU: a second export with fewer frames replaces the whole series.
    export(&run, "vtu", &out, &["--quiet"]).ok();
    export(&run, "vtu", &out, &["--until-step", "1000"]).fails(2, &["exists", "--overwrite"]);
    export(
        &run,
        "vtu",
        &out,
        &["--until-step", "1000", "--overwrite", "--quiet"],
    )
    .ok();
    assert_eq!(std::fs::read_dir(out.join("run")).unwrap().count(), 2);
    // An unwritable directory is named.
    let file_in_the_way = t.join("afile");
    std::fs::write(&file_in_the_way, "x").unwrap();
    let r = export(&run, "xyz", &file_in_the_way.join("sub"), &[]);
    assert!(matches!(r.code, Some(1) | Some(2)), "{r:#?}");
    assert!(r.stderr.contains("afile"), "{}", r.stderr);
    // Re-simulation past the last checkpoint of a recovered (cut) run is
    // refused, naming the step its checkpoints reach.
    let bytes = std::fs::read(&run).unwrap();
    let cut = t.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).unwrap();
    let rec = t.join("recovered.mcap");
    chanmix(["recover", s(&cut), "-o", s(&rec)]).ok();
    export(&rec, "xyz", &t.join("r"), &["--resimulate"])
        .fails(2, &["--until-step", "6000", "checkpoints reach step"]);
    // Not a recording.
    export(&file_in_the_way, "xyz", &out, &[]).fails(2, &["afile", "not an MCAP file"]);
}

/// The vendored Foxglove schemas are the ones Foxglove publishes on npm
/// (`@foxglove/schemas` at schemas/foxglove/VERSION), not a hand-written copy.
#[test]
fn vendored_foxglove_schemas_equal_the_npm_package() {
    let dir = repo().join("schemas/foxglove");
    let version = std::fs::read_to_string(dir.join("VERSION")).unwrap();
    let t = TmpDir::new("viewers-npm");
    let ok = Command::new("npm")
        .args(["pack", "--silent"])
        .arg(format!("@foxglove/schemas@{}", version.trim()))
        .current_dir(&t.0)
        .status()
        .expect("npm runs");
    assert!(ok.success(), "npm pack failed");
    let tgz = std::fs::read_dir(&t.0)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "tgz"))
        .expect("a tarball");
    let ok = Command::new("tar")
        .arg("xzf")
        .arg(&tgz)
        .current_dir(&t.0)
        .status()
        .unwrap();
    assert!(ok.success());
    for name in ["PointCloud", "FrameTransform"] {
        let out = Command::new("node")
            .arg("-e")
            .arg("const s = require(process.argv[1]); process.stdout.write(JSON.stringify(s[process.argv[2]]))")
            .arg(t.join("package/jsonschema"))
            .arg(name)
            .output()
            .expect("node runs");
        assert!(out.status.success());
        let published: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let ours: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(format!("{name}.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(
            ours, published,
            "schemas/foxglove/{name}.json differs from the package"
        );
        assert_eq!(ours["title"], format!("foxglove.{name}"));
    }
}
