//! `chanmix export` read by the viewers' own readers: extended XYZ by ASE
//! (`ase.io.read(..., index=":")`) and OVITO's Python module, VTU/PVD by
//! meshio and by ParaView itself (Debian's python3-paraview, installed by
//! the test, playing the .pvd through its time steps), the Foxglove MCAP by
//! the python `mcap` reader with every message validated (`jsonschema`)
//! against Foxglove's published schemas. Positions, ids and times equal the
//! recording's bit for bit (tests/python/check_export.py). Re-simulated
//! frames equal recorded ones where both exist. The vendored Foxglove
//! schemas equal the npm package's. Bad input fails cleanly and leaves
//! nothing behind.

use crate::{apt, python, rec};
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
    recorded(t, "run.mcap", &[])
}

/// `small`'s run into `name`, with more `--set` overrides.
fn recorded(t: &TmpDir, name: &str, sets: &[&str]) -> PathBuf {
    let p = t.join(name);
    let mut a = vec![
        "--set",
        "record.frame_every=1000",
        "--set",
        "record.checkpoint_every=2000",
    ];
    for x in sets {
        a.extend(["--set", x]);
    }
    record(&p, 6000, &a);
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
fn vtu_series_plays_in_paraview_at_the_recorded_times() {
    let pv = PathBuf::from("/usr/bin/pvpython");
    if let Err(why) = apt::install(&["python3-paraview"], &["/usr/bin/pvpython"], false) {
        return apt::not_run("PARAVIEW CHECK", &why);
    }
    let t = TmpDir::new("viewers-paraview");
    let run = small(&t);
    let out = t.join("view");
    chanmix([
        "export",
        s(&run),
        "--format",
        "vtu",
        "-o",
        s(&out),
        "--quiet",
    ])
    .ok();
    let dump = t.join("paraview.json");
    let o = Command::new(&pv)
        .arg(repo().join("tests/python/paraview_dump.py"))
        .arg(out.join("run.pvd"))
        .arg(&dump)
        .output()
        .expect("pvpython runs");
    assert!(
        o.status.success(),
        "pvpython failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let frames: Vec<u64> = (0..=6).map(|k| k * 1000).collect();
    let v = check(&[&run, Path::new("paraview"), &dump], Some(&frames));
    assert!(
        v.contains(
            "7 time steps played by ParaView's PVD reader, 7 equal to the recording bit for bit"
        ),
        "{v}"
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

/// A quick-2d recording of 6000 steps with the Foxglove channel on at a
/// cadence of its own (1500 steps: 0, 1500, ..., 6000, three of them at
/// /particles frames, none but 0 and 6000 at checkpoints).
fn with_channel(t: &TmpDir) -> PathBuf {
    recorded(
        t,
        "fox.mcap",
        &["record.foxglove=true", "record.foxglove_every=1500"],
    )
}

/// The payloads of `topic` in `p`, by step.
fn payloads(p: &Path, topic: &str) -> std::collections::BTreeMap<u64, Vec<u8>> {
    let bytes = std::fs::read(p).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == topic)
        .map(|m| {
            let step = chanmix::record::foxglove::message_step(&m.data).expect("a step");
            (step, m.data.into_owned())
        })
        .collect()
}

#[test]
fn foxglove_channel_records_replays_resumes_and_exports_bit_for_bit() {
    let t = TmpDir::new("viewers-channel");
    let run = with_channel(&t);
    let steps: Vec<u64> = (0..=4).map(|k| k * 1500).collect();
    // What info says about it.
    let v = rec::info_json(&run);
    assert_eq!(v["counts"]["/foxglove/particles"], 5, "{v}");
    let viewers = v["viewers"].to_string();
    assert!(
        viewers.contains("/foxglove/particles") && viewers.contains("channel_mm"),
        "{viewers}"
    );
    // Every message validates against Foxglove's published schema, and its
    // points are the /particles frame's where the recording has one.
    let c = check(
        &[
            &run,
            Path::new("foxglove"),
            &run,
            &repo().join("schemas/foxglove"),
        ],
        Some(&steps),
    );
    assert!(c.contains("'/foxglove/particles': 5"), "{c}");
    // A re-simulation reproduces every message of the channel bit for bit.
    let r = chanmix(["replay", s(&run), "--verify"]).ok();
    assert!(r.stdout.contains("match bit for bit"), "{}", r.stdout);
    // A damaged point cloud is caught by the re-simulation and named.
    let bad = t.join("bad.mcap");
    rec::rewrite(
        &run,
        &bad,
        |m| {
            if m.topic == "/foxglove/particles" && rec::step_of(m) == 3000 {
                let mut j: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                j["point_stride"] = 18.into();
                m.data = serde_json::to_vec(&j).unwrap();
            }
            true
        },
        |m| m.topic == "/checkpoint",
    );
    chanmix(["replay", s(&bad), "--verify"]).fails(4, &["/foxglove/particles", "3000"]);
    // One point's species changed: the re-simulation names the point.
    let bad_point = t.join("bad-point.mcap");
    rec::rewrite(
        &run,
        &bad_point,
        |m| {
            if m.topic == "/foxglove/particles" && rec::step_of(m) == 4500 {
                use base64::Engine as _;
                let b64 = base64::engine::general_purpose::STANDARD;
                let mut j: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                let mut data = b64.decode(j["data"].as_str().unwrap()).unwrap();
                // 2D: x, y, speed (float32), species (uint8): 13 bytes a point.
                data[7 * 13 + 12] = 3 - data[7 * 13 + 12];
                j["data"] = b64.encode(&data).into();
                m.data = serde_json::to_vec(&j).unwrap();
            }
            true
        },
        |m| m.topic == "/checkpoint",
    );
    chanmix(["replay", s(&bad_point), "--verify"])
        .fails(4, &["/foxglove/particles", "4500", "point 7"]);
    // `recover` checks each message's content and keeps what comes before.
    let r = chanmix(["recover", s(&bad), "-o", s(&t.join("rec.mcap"))]).ok();
    assert!(
        r.stdout
            .contains("/foxglove/particles at step 3000: point_stride = 18, expected 13 in 2D"),
        "{}",
        r.stdout
    );
    // A resume of a run cut short (inside a chunk, and at a chunk's end, as
    // a killed run leaves it) writes the uninterrupted file byte for byte.
    let bytes = std::fs::read(&run).unwrap();
    let chunk_ends: Vec<u64> = rec::records(&bytes)
        .iter()
        .filter(|x| x.op == rec::OP_CHUNK)
        .map(|x| x.end())
        .collect();
    for (k, off) in [chunk_ends[1], chunk_ends[2] - 1000]
        .into_iter()
        .enumerate()
    {
        let cut = t.join(&format!("cut{k}.mcap.partial"));
        std::fs::write(&cut, &bytes[..off as usize]).unwrap();
        chanmix(["resume", s(&cut), "--quiet"]).ok();
        let out = t.join(&format!("cut{k}.mcap"));
        assert!(
            std::fs::read(&out).unwrap() == bytes,
            "resumed from a cut at byte {off}: {:?}",
            rec::first_difference(&run, &out)
        );
    }
    // `export --format foxglove` of the /particles frames writes the very
    // payloads the channel holds at the steps both have.
    let fox = t.join("view.mcap");
    export(&run, "foxglove", &fox, &["--quiet"]).ok();
    let (a, b) = (
        payloads(&run, "/foxglove/particles"),
        payloads(&fox, "/foxglove/particles"),
    );
    assert_eq!(a.keys().copied().collect::<Vec<_>>(), steps);
    assert_eq!(b.len(), 7);
    for step in [0, 3000, 6000] {
        assert!(a[&step] == b[&step], "step {step}: the payloads differ");
    }
}

#[test]
fn foxglove_channel_on_a_recording_without_it_is_refused() {
    // A /foxglove/particles message in a recording whose config does not
    // record the channel is not chanmix's: named, not skipped.
    let t = TmpDir::new("viewers-channel-foreign");
    let fox = with_channel(&t);
    let plain = small(&t);
    let mixed = t.join("mixed.mcap");
    let cloud = payloads(&fox, "/foxglove/particles")[&3000].clone();
    let (meta, toml) = rec::identity(&plain);
    let file = std::fs::File::create(&mixed).unwrap();
    let mut w = chanmix::record::writer::Recorder::create(
        chanmix::record::writer::SyncFile::new(file),
        &chanmix::record::writer::RunMeta { fields: meta },
        &toml,
    )
    .unwrap();
    for m in rec::stream(&plain) {
        let step = rec::step_of(&m);
        let topic = rec::topic_of(&m.topic);
        w.write(&chanmix::record::observer::Message {
            topic,
            step,
            log_time: m.log_time,
            data: m.data,
        })
        .unwrap();
        if topic == chanmix::record::wire::Topic::Diagnostics && step == 3000 {
            w.write(&chanmix::record::observer::Message {
                topic: chanmix::record::wire::Topic::Foxglove,
                step,
                log_time: m.log_time,
                data: cloud.clone(),
            })
            .unwrap();
        }
    }
    w.finish().unwrap();
    chanmix(["replay", s(&mixed), "--verify"])
        .fails(3, &["/foxglove/particles", "record.foxglove is off"]);
    let r = chanmix(["info", s(&mixed)]);
    assert!(
        r.stdout.contains("record.foxglove is off") || r.stderr.contains("record.foxglove is off"),
        "{r:#?}"
    );
}

/// In 3D the points carry z (17 bytes a point, 13 in 2D): a tiny paper-3d
/// box recorded with the channel at the frame cadence, checked against its
/// /particles frames and Foxglove's schema, and re-simulated bit for bit.
#[test]
fn foxglove_channel_in_3d_carries_z() {
    let t = TmpDir::new("viewers-channel-3d");
    let run = t.join("tiny3d.mcap");
    chanmix([
        "record",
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
        "record.checkpoint_every=2000",
        "--set",
        "record.grid=[8,8,4]",
        "--set",
        "record.foxglove=true",
        "--steps",
        "2000",
        "--quiet",
        "-o",
        s(&run),
    ])
    .ok();
    let c = check(
        &[
            &run,
            Path::new("foxglove"),
            &run,
            &repo().join("schemas/foxglove"),
        ],
        Some(&[0, 1000, 2000]),
    );
    assert!(c.contains("'/foxglove/particles': 3"), "{c}");
    let cloud: serde_json::Value =
        serde_json::from_slice(&payloads(&run, "/foxglove/particles")[&1000]).unwrap();
    assert_eq!(cloud["point_stride"], 17);
    assert_eq!(cloud["fields"][2]["name"], "z");
    chanmix(["replay", s(&run), "--verify"]).ok();
}
