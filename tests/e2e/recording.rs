//! Recording, resume and replay end to end: what `info` reports, bit-exact
//! `replay --verify`, an in-memory `Recorder` round trip, resuming truncated
//! copies, branching with `--from-step`/`--until-step`/`--extend`, and a
//! tampered frame that `replay --verify` pins to its step, particle and field.

use crate::rec;
use chanmix::record::observer::Message;
use chanmix::record::reader::{Event, Reader};
use chanmix::record::wire::{decode, encode, ParticlesMsg, Topic};
use chanmix::record::writer::{Recorder, RunMeta};
use rec::*;
use std::collections::BTreeMap;
use std::io::Cursor;

const STEPS: u64 = 30_000;

#[test]
fn info_reports_channels_counts_checkpoints_and_verify_passes() {
    let r = reference(STEPS);
    let v = info_json(&r);
    // quick-2d: frames every 5000, tracers every 10000, slices and
    // diagnostics every 1000 (not at step 0), checkpoints every 10000.
    let counts = &v["counts"];
    for (t, n) in [
        ("/particles", 7),
        ("/tracers", 4),
        ("/slices", 30),
        ("/diagnostics", 30),
        ("/checkpoint", 4),
    ] {
        assert_eq!(counts[t], n, "count of {t} in {v:#}");
        assert!(v["bytes"][t].as_u64().unwrap() > 0, "bytes of {t}");
    }
    assert_eq!(
        v["checkpoints"],
        serde_json::json!([0, 10000, 20000, 30000])
    );
    assert_eq!(v["complete"], true);
    assert_eq!(v["truncated"], false);
    assert!(v["error"].is_null());
    assert_eq!(v["first_step"], 0);
    assert_eq!(v["last_step"], STEPS);
    assert_eq!(v["len"], std::fs::metadata(&r).unwrap().len());
    let meta = &v["meta"];
    assert_eq!(meta["tool"], "chanmix");
    assert_eq!(meta["seed"], "1");
    assert_eq!(meta["dim"], "2");
    assert_eq!(
        meta["format_version"],
        chanmix::record::wire::FORMAT_VERSION.to_string()
    );
    assert_eq!(meta["target_steps"], STEPS.to_string());
    assert_eq!(meta["config_hash"].as_str().unwrap().len(), 32);
    assert!(v["config_toml"]
        .as_str()
        .unwrap()
        .contains("checkpoint_every = 10000"));
    let tc = v["time_covered"].as_array().unwrap();
    assert_eq!(tc[0].as_f64(), Some(0.0));
    assert!((tc[1].as_f64().unwrap() - 3e-3).abs() < 1e-12);

    // The text form says the same.
    let t = chanmix([std::ffi::OsStr::new("info"), r.as_os_str()]).ok();
    assert!(t.stdout.contains("complete        yes"), "{}", t.stdout);
    assert!(t.stdout.contains("checkpoints     4"), "{}", t.stdout);

    let out = chanmix([
        std::ffi::OsStr::new("replay"),
        r.as_os_str(),
        "--verify".as_ref(),
    ])
    .ok();
    assert!(
        out.stdout.contains("verified: 3 segments"),
        "{}\n{}",
        out.stdout,
        out.stderr
    );
    // replay needs --verify.
    chanmix([std::ffi::OsStr::new("replay"), r.as_os_str()]).fails(2, &["--verify"]);
}

fn odd_floats(n: usize, salt: u64) -> Vec<f64> {
    let mut g = Rng(salt);
    let specials = [
        0.0,
        -0.0,
        f64::MIN_POSITIVE / 3.0, // subnormal
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::from_bits(0x7ff8_dead_beef_0001), // a NaN with a payload
        f64::MAX,
        1.0 + f64::EPSILON,
    ];
    (0..n)
        .map(|k| {
            if k < specials.len() {
                specials[k]
            } else {
                f64::from_bits(g.next_u64())
            }
        })
        .collect()
}

#[test]
fn recorder_on_a_cursor_round_trips_byte_for_byte() {
    let dir = TmpDir::new("cursor");
    let mut fields = BTreeMap::new();
    fields.insert("tool".to_string(), "chanmix".to_string());
    fields.insert("seed".to_string(), "42".to_string());
    let meta = RunMeta { fields };
    let toml = "dim = 2\nseed = 42\n# unicode: \u{3bb}\n";
    let mut rec = Recorder::create(Cursor::new(Vec::new()), &meta, toml).unwrap();
    let mut g = Rng(7);
    let mut sent = Vec::new();
    for k in 0..300u64 {
        // Steps beyond u32 test that the sequence wraps, not the step.
        let step = if k < 150 { k * 1000 } else { (1 << 32) + k };
        let t = Topic::RECORDED[(k % 5) as usize];
        let data = if t == Topic::Particles {
            let n = 1 + (k as usize % 40);
            encode(&ParticlesMsg {
                step,
                time: step as f64 * 1e-7,
                id: (0..n as u64).collect(),
                species: (0..n).map(|i| 1 + (i % 2) as u8).collect(),
                tracer: (0..n as u32).collect(),
                pos: odd_floats(2 * n, k),
                vel: odd_floats(2 * n, k + 1000),
                entry_step: (0..n as u64).map(|i| step.saturating_sub(i)).collect(),
                entry_pos: odd_floats(2 * n, k + 2000),
                reflections: (0..n as u32).map(|i| i % 3).collect(),
            })
        } else {
            // Arbitrary bytes, one larger than a chunk (8 MiB), which
            // ends its chunk early.
            let n = if k == 53 {
                9 << 20
            } else {
                g.below(5000) as usize
            };
            (0..n).map(|_| g.next_u64() as u8).collect()
        };
        let m = Message {
            topic: t,
            step,
            log_time: step * 100,
            data,
        };
        rec.write(&m).unwrap();
        sent.push(m);
    }
    let bytes = rec.finish().unwrap().into_inner();
    let path = dir.join("mem.mcap");
    std::fs::write(&path, &bytes).unwrap();

    let mut r = Reader::open(&path).unwrap();
    assert_eq!(r.profile, "chanmix");
    let mut got = Vec::new();
    let (mut saw_meta, mut saw_att, mut chunks, mut end) = (false, false, 0, false);
    while let Some(e) = r.next_event().unwrap() {
        match e {
            Event::Metadata { name, fields } => {
                assert_eq!(name, "chanmix.run");
                assert_eq!(fields, meta.fields);
                saw_meta = true;
            }
            Event::Attachment {
                name,
                media_type,
                data,
            } => {
                assert_eq!(name, "config.toml");
                assert_eq!(media_type, "application/toml");
                assert_eq!(data, toml.as_bytes());
                saw_att = true;
            }
            Event::Message {
                topic,
                sequence,
                log_time,
                data,
            } => got.push((topic, sequence, log_time, data)),
            Event::ChunkEnd { .. } => chunks += 1,
            Event::DataEnd => end = true,
        }
    }
    assert!(saw_meta && saw_att && end);
    // A chunk per checkpoint (60) and one more for the 9 MiB payload.
    assert!(chunks > 60, "{chunks} chunks");
    assert_eq!(got.len(), sent.len());
    for (m, (t, seq, lt, data)) in sent.iter().zip(&got) {
        assert_eq!(t, m.topic.name());
        assert_eq!(*seq, m.step as u32);
        assert_eq!(*lt, m.log_time);
        assert!(data == &m.data, "payload of {} at step {}", m.topic, m.step);
    }
    // The floats survive bit for bit (NaN payload, -0, subnormals).
    let first: ParticlesMsg = decode(&got[0].3).unwrap();
    let want = odd_floats(2, 0);
    assert_eq!(first.pos[0].to_bits(), want[0].to_bits());
    assert_eq!(first.pos[1].to_bits(), want[1].to_bits());
    let p5: ParticlesMsg = decode(&got[5].3).unwrap();
    let w5 = odd_floats(p5.pos.len(), 5);
    assert!(p5
        .pos
        .iter()
        .zip(&w5)
        .all(|(a, b)| a.to_bits() == b.to_bits()));

    // An independent reader (the mcap crate) reads the same messages.
    let mut n = 0;
    for (m, s) in mcap::MessageStream::new(&bytes).unwrap().zip(&sent) {
        let m = m.unwrap();
        assert_eq!(m.channel.topic, s.topic.name());
        assert_eq!(m.channel.message_encoding, "msgpack");
        assert_eq!(m.log_time, s.log_time);
        assert_eq!(&m.data[..], &s.data[..]);
        n += 1;
    }
    assert_eq!(n, sent.len());
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    assert_eq!(
        summary.stats.as_ref().unwrap().message_count,
        sent.len() as u64
    );
}

#[test]
fn resume_of_truncated_copies_equals_the_uninterrupted_run() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let recs = records(&bytes);
    let chunk_ends: Vec<u64> = recs
        .iter()
        .filter(|x| x.op == OP_CHUNK)
        .map(|x| x.end())
        .collect();
    let dir = TmpDir::new("resume-truncated");
    let len = bytes.len() as u64;
    // Inside chunks, exactly at a chunk's end (as a killed run leaves it),
    // and inside the summary.
    let offsets = [
        chunk_ends[0] + 100,
        chunk_ends[1],
        len * 55 / 100,
        len * 80 / 100,
        len * 97 / 100,
        len - 3,
    ];
    let mut identical = Vec::new();
    for (k, &off) in offsets.iter().enumerate() {
        let cut = dir.join(&format!("cut{k}.mcap.partial"));
        std::fs::write(&cut, &bytes[..off as usize]).unwrap();
        let s = chanmix::record::scan(&cut).unwrap();
        assert!(!s.checkpoints.is_empty(), "cut at {off}: {s:?}");
        let out = dir.join(&format!("cut{k}.mcap"));
        let run = chanmix([
            std::ffi::OsStr::new("resume"),
            cut.as_os_str(),
            "--quiet".as_ref(),
        ])
        .ok();
        let from = *s.checkpoints.last().unwrap();
        assert!(
            run.stderr
                .contains(&format!("from step {from} to step {STEPS}")),
            "{}",
            run.stderr
        );
        assert!(out.exists(), "resume wrote {}", out.display());
        assert!(!cut.exists(), "the consumed .partial is removed");
        assert_same_messages(&r, &out);
        let v = info_json(&out);
        assert_eq!(v["complete"], true);
        assert_eq!(
            v["checkpoints"],
            serde_json::json!([0, 10000, 20000, 30000])
        );
        identical.push(std::fs::read(&out).unwrap() == bytes);
    }
    println!("resumed files byte-identical to the uninterrupted run: {identical:?}");
    assert!(
        identical.iter().all(|&b| b),
        "not byte-identical: {identical:?}"
    );
}

#[test]
fn resume_branches_and_extends() {
    let r = reference(STEPS);
    let dir = TmpDir::new("branch");
    let branch = dir.join("branch.mcap");
    let out = chanmix([
        std::ffi::OsStr::new("resume"),
        r.as_os_str(),
        "--from-step".as_ref(),
        "10000".as_ref(),
        "--until-step".as_ref(),
        "50000".as_ref(),
        "--quiet".as_ref(),
        "-o".as_ref(),
        branch.as_os_str(),
    ])
    .ok();
    assert!(out.stderr.contains("from step 10000 to step 50000"));
    assert!(r.exists(), "the input of a branch is kept");
    let v = info_json(&branch);
    assert_eq!(
        v["checkpoints"],
        serde_json::json!([0, 10000, 20000, 30000, 40000, 50000])
    );
    assert_eq!(v["last_step"], 50000);
    assert_eq!(v["complete"], true);
    assert_eq!(v["meta"]["target_steps"], "50000");

    // The branch equals a run recorded to 50000 steps directly.
    let direct = dir.join("direct.mcap");
    record(&direct, 50_000, &[]);
    assert_same_messages(&direct, &branch);
    let same_bytes = std::fs::read(&direct).unwrap() == std::fs::read(&branch).unwrap();
    println!("branch byte-identical to a direct 50000-step recording: {same_bytes}");
    chanmix([
        std::ffi::OsStr::new("replay"),
        branch.as_os_str(),
        "--verify".as_ref(),
    ])
    .ok();

    // --extend 0.001 s = 10000 steps beyond the target.
    let ext = dir.join("ext.mcap");
    chanmix([
        std::ffi::OsStr::new("resume"),
        r.as_os_str(),
        "--extend".as_ref(),
        "0.001".as_ref(),
        "--quiet".as_ref(),
        "-o".as_ref(),
        ext.as_os_str(),
    ])
    .ok();
    let v = info_json(&ext);
    assert_eq!(v["last_step"], 40000);
    assert_eq!(
        v["checkpoints"],
        serde_json::json!([0, 10000, 20000, 30000, 40000])
    );
    let want: Vec<Msg> = stream(&direct).filter(|m| step_of(m) <= 40000).collect();
    assert!(
        messages(&ext) == want,
        "extended run differs from the direct run"
    );

    // A step without a checkpoint, and an end before the start, are refused
    // before anything is written.
    let bad = dir.join("bad.mcap");
    chanmix([
        std::ffi::OsStr::new("resume"),
        r.as_os_str(),
        "--from-step".as_ref(),
        "15000".as_ref(),
        "-o".as_ref(),
        bad.as_os_str(),
    ])
    .fails(2, &["--from-step = 15000", "no checkpoint"]);
    chanmix([
        std::ffi::OsStr::new("resume"),
        r.as_os_str(),
        "--from-step".as_ref(),
        "20000".as_ref(),
        "--until-step".as_ref(),
        "15000".as_ref(),
        "-o".as_ref(),
        bad.as_os_str(),
    ])
    .fails(2, &["15000", "20000"]);
    let left: Vec<_> = std::fs::read_dir(&dir.0)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("bad"))
        .collect();
    assert!(left.is_empty(), "refused resumes left files: {left:?}");
}

#[test]
fn verify_names_step_particle_and_field_of_a_tampered_frame() {
    let r = reference(STEPS);
    let dir = TmpDir::new("tamper");
    // Rewriting unchanged through a Recorder reproduces the file exactly,
    // so any difference below comes from the tampering alone.
    let same = dir.join("same.mcap");
    rewrite(&r, &same, |_| true, |_| false);
    assert!(std::fs::read(&same).unwrap() == std::fs::read(&r).unwrap());

    let bad = dir.join("tampered.mcap");
    let (k, comp) = (7usize, 1usize);
    let mut id = None;
    rewrite(
        &r,
        &bad,
        |m| {
            if m.topic == Topic::Particles.name() && step_of(m) == 15000 {
                let mut p: ParticlesMsg = decode(&m.data).unwrap();
                let x = &mut p.pos[2 * k + comp];
                *x = f64::from_bits(x.to_bits() ^ 1); // one ulp
                id = Some(p.id[k]);
                m.data = encode(&p);
            }
            true
        },
        |_| false,
    );
    let id = id.expect("a frame at step 15000");
    let out = chanmix([
        std::ffi::OsStr::new("replay"),
        bad.as_os_str(),
        "--verify".as_ref(),
    ]);
    assert_ne!(out.code, Some(0), "a tampered file verified: {out:#?}");
    out.fails(
        4,
        &[
            "MISMATCH at step 15000",
            "/particles",
            &format!("particle {id}, field pos[{comp}]"),
        ],
    );
}

#[test]
fn cadences_in_time_and_transits_resolve_to_steps_and_are_recorded() {
    use chanmix::config::{Cadence, ConfigError, RunConfig};
    use chanmix::lifecycle::{RecordOptions, Recording};
    let set = |extra: &[&str]| -> Result<RunConfig, ConfigError> {
        let o: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        RunConfig::preset("quick-2d", &o)
    };
    let c = set(&[
        "record.sample_every=\"5 us\"",
        "record.slice_window=\"0.1 ms\"",
        "record.frame_every=\"0.5 ms\"",
        "record.tracer_every=\"1 transit\"",
        "record.checkpoint_every=\"0.2 transit\"",
    ])
    .unwrap();
    c.validate(false).unwrap();
    assert_eq!(
        c.record.checkpoint_every,
        Cadence::Transits(0.2),
        "{:?}",
        c.record
    );
    let k = c.cadences().unwrap();
    let transit = c.transit_time() / c.numerics.dt;
    assert_eq!(
        (k.sample_every, k.slice_window, k.frame_every),
        (50, 1000, 5000)
    );
    assert_eq!(k.tracer_frame_every, transit.round() as u64);
    // Rounded to the nearest whole number of windows.
    assert_eq!(
        k.checkpoint_every,
        (0.2 * transit / 1000.0).round() as u64 * 1000
    );
    // The text round-trips (and so does the config hash).
    let back = RunConfig::from_toml_with(&c.to_toml(), &[]).unwrap();
    assert_eq!(back, c);
    assert!(c.to_toml().contains("checkpoint_every = \"0.2 transit\""));
    // Step counts stay exact and must nest; bad values name the field.
    let e = set(&["record.slice_window=999"])
        .unwrap()
        .validate(false)
        .unwrap_err();
    assert!(
        e.to_string().contains("record.slice_window = 999") && e.to_string().contains("multiple"),
        "{e}"
    );
    let e = set(&["record.frame_every=\"0 ms\""])
        .unwrap()
        .validate(false)
        .unwrap_err();
    assert!(e.to_string().contains("record.frame_every = 0 ms"), "{e}");
    let e = set(&["record.frame_every=\"-1 transit\""])
        .unwrap()
        .validate(false)
        .unwrap_err();
    assert!(e.to_string().contains("record.frame_every"), "{e}");
    let e = set(&["record.frame_every=\"2 parsecs\""]).unwrap_err();
    assert!(
        e.to_string().contains("2 parsecs") && e.to_string().contains("transit"),
        "{e}"
    );

    // A recording at such cadences records the step counts in its metadata
    // and replays bit for bit.
    let dir = TmpDir::new("cadences");
    let out = dir.join("c.mcap");
    let n = 2 * k.checkpoint_every + 3000;
    let mut rec = Recording::create(&out, &c, n, RecordOptions::default()).unwrap();
    rec.run(&mut |_| {}).unwrap();
    rec.finish().unwrap();
    let (meta, _) = identity(&out);
    let got: serde_json::Value = serde_json::from_str(&meta["cadence_steps"]).unwrap();
    assert_eq!(got["checkpoint_every"], k.checkpoint_every);
    assert_eq!(got["tracer_every"], k.tracer_frame_every);
    let s = chanmix::record::scan(&out).unwrap();
    assert_eq!(
        s.checkpoints,
        vec![0, k.checkpoint_every, 2 * k.checkpoint_every, n]
    );
    let v = chanmix([
        std::ffi::OsStr::new("replay"),
        out.as_os_str(),
        "--verify".as_ref(),
    ])
    .ok();
    assert!(v.stdout.contains("match bit for bit"), "{v:?}");
    let i = chanmix([std::ffi::OsStr::new("info"), out.as_os_str()]).ok();
    assert!(
        i.stdout.contains("as configured: frames 0.5 ms"),
        "{}",
        i.stdout
    );
    // A recording in steps has no such key (and is unchanged by the feature).
    let (meta, _) = identity(&reference(12_000));
    assert!(!meta.contains_key("cadence_steps"));
}
