//! Bad input and faults: each a clear error (its documented exit code, a message that
//! names the problem), no panic, and nothing lost that could be kept: not an
//! MCAP file, a foreign MCAP, truncation (and `recover`), a corrupted chunk,
//! a checkpoint of another config or format version, an existing output, a
//! locked output, a full disk, absurd lengths; then truncation at many
//! offsets and random byte flips.

#[path = "common/rec.rs"]
mod rec;

use chanmix::record::observer::Message;
use chanmix::record::reader::{Event, ReadError, Reader, RECORD_LIMIT};
use chanmix::record::wire::{decode, encode, CheckpointMsg, DiagnosticsMsg, ParticlesMsg, Topic};
use chanmix::record::writer::{RecordError, Recorder, RunMeta};
use chanmix::record::{scan, Scan};
use rec::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::OsStr;
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::{Arc, Mutex};

const STEPS: u64 = 30_000;

// ---------------------------------------------------------------------------
// The largest single allocation made by the current thread, to show that an
// absurd length is rejected before anything of that size is allocated.

struct Tracking;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(n: usize) {
    let _ = LARGEST.try_with(|c| {
        if n > c.get() {
            c.set(n)
        }
    });
}

unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(l.size());
        System.alloc(l)
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        note(l.size());
        System.alloc_zeroed(l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        note(n);
        System.realloc(p, l, n)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
}

#[global_allocator]
static ALLOC: Tracking = Tracking;

/// Runs `f`, returning its result and the largest allocation it made.
fn largest_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|c| c.set(0));
    let t = f();
    (t, LARGEST.with(|c| c.get()))
}

const MIB: usize = 1 << 20;

// ---------------------------------------------------------------------------

fn info_text(p: &Path) -> Run {
    chanmix([OsStr::new("info"), p.as_os_str()])
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

/// The steps of the checkpoints that lie in chunks ending at or before
/// `limit`, in the reference file (chunk k holds the checkpoint 10000 k).
fn checkpoints_before(reference: &[u8], limit: u64) -> Vec<u64> {
    records(reference)
        .iter()
        .filter(|r| r.op == OP_CHUNK)
        .enumerate()
        .filter(|(_, r)| r.end() <= limit)
        .map(|(k, _)| 10_000 * k as u64)
        .collect()
}

#[test]
fn not_an_mcap_file() {
    let dir = TmpDir::new("not-mcap");
    let mut g = Rng(3);
    let random: Vec<u8> = (0..10_000).map(|_| g.next_u64() as u8).collect();
    let mut magic_garbage = b"\x89MCAP0\r\n".to_vec();
    magic_garbage.extend_from_slice(&random[..500]);
    // Not an MCAP file is bad input (2); an MCAP file cut or damaged right
    // after its magic is a corrupt recording (3).
    let cases: Vec<(&str, Vec<u8>, &str, i32)> = vec![
        (
            "text.mcap",
            b"hello, world\n".to_vec(),
            "not an MCAP file",
            2,
        ),
        ("empty.mcap", Vec::new(), "not an MCAP file", 2),
        ("random.mcap", random.clone(), "not an MCAP file", 2),
        (
            "magic-only.mcap",
            b"\x89MCAP0\r\n".to_vec(),
            "truncated at byte 8",
            3,
        ),
        ("magic-garbage.mcap", magic_garbage, "at byte 8", 3),
    ];
    for (name, bytes, needle, code) in &cases {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        assert!(scan(&p).is_err(), "{name} scanned");
        let out = dir.join("out.mcap");
        for args in [
            vec![os("info"), p.as_os_str()],
            vec![os("info"), p.as_os_str(), os("--format"), os("json")],
            vec![os("replay"), p.as_os_str(), os("--verify")],
            vec![os("resume"), p.as_os_str(), os("-o"), out.as_os_str()],
            vec![os("recover"), p.as_os_str(), os("-o"), out.as_os_str()],
        ] {
            let r = chanmix(&args).fails(*code, &[needle, name]);
            assert!(r.stdout.is_empty(), "{args:?} printed {}", r.stdout);
            assert!(!out.exists() && !dir.join("out.mcap.partial").exists());
        }
    }
    chanmix([os("info"), dir.join("missing.mcap").as_os_str()])
        .fails(2, &["missing.mcap", "No such file"]);
}

#[test]
fn an_mcap_from_another_tool() {
    let dir = TmpDir::new("foreign");
    let p = dir.join("ros.mcap");
    {
        let f = std::fs::File::create(&p).unwrap();
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .library("some-other-tool 1.0")
            .create(std::io::BufWriter::new(f))
            .unwrap();
        let s = w.add_schema("Pose", "jsonschema", b"{}").unwrap();
        let c = w
            .add_channel(s, "/pose", "json", &Default::default())
            .unwrap();
        for k in 0..10u32 {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: c,
                    sequence: k,
                    log_time: k as u64,
                    publish_time: k as u64,
                },
                br#"{"x": 1}"#,
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    // Profile "chanmix" but none of its identity records.
    let q = dir.join("impostor.mcap");
    {
        let f = std::fs::File::create(&q).unwrap();
        let mut w = mcap::WriteOptions::new()
            .profile("chanmix")
            .create(std::io::BufWriter::new(f))
            .unwrap();
        let s = w.add_schema("x", "jsonschema", b"{}").unwrap();
        let c = w
            .add_channel(s, "/particles", "msgpack", &Default::default())
            .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: c,
                sequence: 0,
                log_time: 0,
                publish_time: 0,
            },
            &[0x80],
        )
        .unwrap();
        w.finish().unwrap();
    }
    assert!(matches!(Reader::open(&p), Err(ReadError::Foreign { .. })));
    assert!(matches!(
        scan(&q),
        Err(chanmix::Error::Read(ReadError::Foreign { .. }))
    ));
    let out = dir.join("out.mcap");
    for (f, needles) in [
        (
            &p,
            vec![
                "not a chanmix recording",
                "profile 'ros2'",
                "some-other-tool",
            ],
        ),
        (&q, vec!["not a chanmix recording", "chanmix.run"]),
    ] {
        for args in [
            vec![os("info"), f.as_os_str()],
            vec![os("replay"), f.as_os_str(), os("--verify")],
            vec![os("resume"), f.as_os_str(), os("-o"), out.as_os_str()],
        ] {
            chanmix(&args).fails(2, &needles);
        }
        chanmix([os("recover"), f.as_os_str(), os("-o"), out.as_os_str()]).fails(2, &[needles[1]]);
        assert!(!out.exists(), "recover wrote {}", out.display());
        assert!(
            !dir.join("out.mcap.partial").exists(),
            "a failed recover left out.mcap.partial"
        );
    }
}

#[test]
fn truncated_file_says_how_far_it_is_readable_and_recovers() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let len = bytes.len() as u64;
    let dir = TmpDir::new("truncated");
    let cut = dir.join("cut.mcap");
    let at = len * 6 / 10;
    std::fs::write(&cut, &bytes[..at as usize]).unwrap();
    let good = *records(&bytes)
        .iter()
        .filter(|x| x.op == OP_CHUNK && x.end() <= at)
        .map(|x| x.end())
        .collect::<Vec<_>>()
        .last()
        .unwrap();

    let t = info_text(&cut).ok();
    assert!(
        t.stdout
            .contains(&format!("complete        no (readable up to byte {good})")),
        "{}",
        t.stdout
    );
    assert!(t.stdout.contains("truncated at byte"), "{}", t.stdout);
    assert!(t.stdout.contains("chanmix recover"), "{}", t.stdout);
    let v = info_json(&cut);
    assert_eq!(v["complete"], false);
    assert_eq!(v["truncated"], true);
    assert_eq!(v["good_until"], good);
    assert_eq!(v["checkpoints"], serde_json::json!([0, 10000]));

    // recover keeps every complete chunk: here everything up to the
    // checkpoint at step 10000; the result is valid and verifies.
    let rec = dir.join("rec.mcap");
    let o = chanmix([os("recover"), cut.as_os_str(), os("-o"), rec.as_os_str()]).ok();
    assert!(
        o.stdout.contains("last checkpoint at step 10000"),
        "{}",
        o.stdout
    );
    assert!(
        o.stdout.contains("dropped everything from byte"),
        "{}",
        o.stdout
    );
    // Valid (no damage) but not complete: its checkpoints stop short of
    // the target, which `resume` can still reach.
    let v = info_json(&rec);
    assert_eq!(v["complete"], false);
    assert_eq!(v["error"], serde_json::Value::Null);
    assert_eq!(
        v["missing"],
        serde_json::json!(["the checkpoints reach step 10000, the target is step 30000"])
    );
    assert_eq!(v["checkpoints"], serde_json::json!([0, 10000]));
    assert_eq!(v["meta"], info_json(&r)["meta"]);
    let kept = messages(&rec);
    let orig: Vec<Msg> = stream(&r).take(kept.len()).collect();
    assert!(kept == orig, "recover changed messages");
    assert_eq!(step_of(kept.last().unwrap()), 10_000);
    let o = chanmix([os("replay"), rec.as_os_str(), os("--verify")]).ok();
    assert!(o.stdout.contains("verified: 1 segments"), "{}", o.stdout);
    assert!(
        o.stdout
            .contains("incomplete: the checkpoints reach step 10000, the target is step 30000"),
        "{}",
        o.stdout
    );
    // The mcap crate reads the recovered file, summary and all.
    let rb = std::fs::read(&rec).unwrap();
    assert_eq!(mcap::MessageStream::new(&rb).unwrap().count(), kept.len());
    assert!(mcap::Summary::read(&rb).unwrap().is_some());

    // A file cut inside its summary: the data is complete, the file is not.
    let cut2 = dir.join("cut2.mcap");
    std::fs::write(&cut2, &bytes[..bytes.len() - 3]).unwrap();
    let v = info_json(&cut2);
    assert_eq!(v["complete"], false, "{v:#}");
    assert_eq!(v["truncated"], true);
    assert!(v["error"].as_str().unwrap().contains("recover"));
    assert_eq!(
        v["checkpoints"],
        serde_json::json!([0, 10000, 20000, 30000])
    );
    let rec2 = dir.join("rec2.mcap");
    chanmix([os("recover"), cut2.as_os_str(), os("-o"), rec2.as_os_str()]).ok();
    assert_eq!(info_json(&rec2)["complete"], true);
    assert_same_messages(&r, &rec2);
}

#[test]
fn recovered_file_with_messages_after_its_last_checkpoint() {
    // A chunk that ends after the frame at step 15000 (as a chunk that
    // reached the size limit would), then a cut: recover keeps messages
    // past the last checkpoint, and verify re-simulates and checks them.
    let r = reference(STEPS);
    let dir = TmpDir::new("tail");
    let split = dir.join("split.mcap");
    let at_15000 = |m: &Msg| m.topic == Topic::Particles.name() && step_of(m) == 15_000;
    rewrite(&r, &split, |_| true, at_15000);
    let bytes = std::fs::read(&split).unwrap();
    let chunks: Vec<Rec> = records(&bytes)
        .into_iter()
        .filter(|x| x.op == OP_CHUNK)
        .collect();
    // Chunks: step 0 | ..10000 | ..15000 | ..20000 | ..30000.
    let cut_at = chunks[2].end() + 500;
    let cut = dir.join("split.mcap.partial");
    std::fs::write(&cut, &bytes[..cut_at as usize]).unwrap();
    let rec = dir.join("rec.mcap");
    let o = chanmix([os("recover"), cut.as_os_str(), os("-o"), rec.as_os_str()]).ok();
    assert!(
        o.stdout
            .contains("up to step 15000 (last checkpoint at step 10000)"),
        "{}",
        o.stdout
    );
    let v = info_json(&rec);
    assert_eq!(v["last_step"], 15000);
    assert_eq!(v["checkpoints"], serde_json::json!([0, 10000]));
    let o = chanmix([os("replay"), rec.as_os_str(), os("--verify")]).ok();
    assert!(o.stdout.contains("verified: 1 segments"), "{}", o.stdout);
    assert!(
        o.stdout
            .contains("after the last checkpoint (step 10000) up to step 15000"),
        "the unclosed tail is reported: {}",
        o.stdout
    );

    // The tail is really compared: damage there is found.
    let bad = dir.join("bad.mcap");
    rewrite(
        &rec,
        &bad,
        |m| {
            if m.topic == Topic::Diagnostics.name() && step_of(m) == 13_000 {
                let mut d: DiagnosticsMsg = decode(&m.data).unwrap();
                d.kinetic_energy = f64::from_bits(d.kinetic_energy.to_bits() ^ 1);
                m.data = encode(&d);
            }
            true
        },
        |_| false,
    );
    chanmix([os("replay"), bad.as_os_str(), os("--verify")])
        .fails(4, &["MISMATCH at step 13000", "/diagnostics"]);

    // And resume completes it to the uninterrupted run.
    let full = dir.join("full.mcap");
    let o = chanmix([
        os("resume"),
        rec.as_os_str(),
        os("--quiet"),
        os("-o"),
        full.as_os_str(),
    ])
    .ok();
    assert!(
        o.stderr.contains("from step 10000 to step 30000"),
        "{}",
        o.stderr
    );
    assert_same_messages(&r, &full);
}

#[test]
fn corrupted_chunk_names_its_offset_and_resume_keeps_the_rest() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let chunks: Vec<Rec> = records(&bytes)
        .into_iter()
        .filter(|x| x.op == OP_CHUNK)
        .collect();
    let dir = TmpDir::new("corrupt");
    let c = &chunks[2]; // holds the checkpoint at step 20000
    let (start, n) = chunk_data(&bytes, c);
    let crc_field = c.offset as usize + 9 + 24;
    let p = dir.join("bad.mcap");
    for (k, pos) in [
        start,
        start + n / 3,
        start + n / 2,
        start + n - 1,
        crc_field,
    ]
    .into_iter()
    .enumerate()
    {
        let mut b = bytes.clone();
        b[pos] ^= 0x20;
        std::fs::write(&p, &b).unwrap();
        let t = info_text(&p).ok();
        let named = format!("at byte {}:", c.offset);
        assert!(t.stdout.contains(&named), "flip {k} at {pos}: {}", t.stdout);
        assert!(
            t.stdout.contains("CRC") || t.stdout.contains("zstd"),
            "flip {k}: {}",
            t.stdout
        );
        let s = scan(&p).unwrap();
        assert_eq!(s.checkpoints, vec![0, 10_000]);
        assert!(!s.complete && !s.truncated);
        assert_eq!(s.good_until, chunks[1].end());
    }
    let o = chanmix([os("replay"), p.as_os_str(), os("--verify")])
        .fails(3, &[&format!("corrupted chunk at byte {}", c.offset)]);
    assert!(!o.stdout.contains("verified"));
    // Nothing lost: resume continues from the last intact checkpoint and
    // reproduces the original run.
    let fixed = dir.join("fixed.mcap");
    let o = chanmix([
        os("resume"),
        p.as_os_str(),
        os("--quiet"),
        os("-o"),
        fixed.as_os_str(),
    ])
    .ok();
    assert!(o.stderr.contains("from step 10000"), "{}", o.stderr);
    assert_same_messages(&r, &fixed);
}

#[test]
fn checkpoint_of_another_config_is_refused_with_a_diff() {
    let r = reference(STEPS);
    let dir = TmpDir::new("config");
    let out = dir.join("b.mcap");
    let o = chanmix([
        os("resume"),
        r.as_os_str(),
        os("--set"),
        os("turbulence.reynolds=310"),
        os("--until-step"),
        os("40000"),
        os("-o"),
        out.as_os_str(),
    ])
    .fails(
        2,
        &[
            "does not match",
            "turbulence.reynolds: recorded 300.0, now 310.0",
            "config_hash",
            "--force",
        ],
    );
    // Only the field that changed is listed (besides the hash).
    let listed = o.stderr.lines().filter(|l| l.starts_with("  ")).count();
    assert_eq!(listed, 2, "{}", o.stderr);
    assert!(!out.exists() && !dir.join("b.mcap.partial").exists());

    let o = chanmix([
        os("resume"),
        r.as_os_str(),
        os("--set"),
        os("turbulence.reynolds=310"),
        os("--until-step"),
        os("40000"),
        os("--force"),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ])
    .ok();
    assert!(o.stderr.contains("warning"), "{}", o.stderr);
    assert!(o.stderr.contains("NOT bit-identical"), "{}", o.stderr);
    assert!(o.stderr.contains("turbulence.reynolds"), "{}", o.stderr);
    // The copied part is the original; the continuation differs from the
    // original config's continuation.
    let same = dir.join("same.mcap");
    chanmix([
        os("resume"),
        r.as_os_str(),
        os("--until-step"),
        os("40000"),
        os("--quiet"),
        os("-o"),
        same.as_os_str(),
    ])
    .ok();
    let a = messages(&out);
    let b = messages(&same);
    let k = stream(&r).count();
    assert!(a[..k] == b[..k]);
    assert!(a[k..] != b[k..], "--set had no effect");
    let v = info_json(&out);
    assert!(v["config_toml"]
        .as_str()
        .unwrap()
        .contains("reynolds = 310.0"));
}

/// `chanmix resume` of `input` with `args`, into `out` (quietly).
fn resume_into(input: &Path, out: &Path, args: &[&str]) -> Run {
    let mut a = vec![os("resume"), input.as_os_str(), os("--quiet")];
    a.extend(args.iter().map(|x| os(x)));
    a.extend([os("-o"), out.as_os_str()]);
    chanmix(a)
}

fn verify_ok(p: &Path, segments: usize) {
    let v = chanmix([os("replay"), p.as_os_str(), os("--verify")]).ok();
    assert!(
        v.stdout.contains(&format!("verified: {segments} segments")),
        "{}",
        v.stdout
    );
    assert!(!v.stdout.contains("NOT verified"), "{}", v.stdout);
}

#[test]
fn forced_resumes_keep_every_configuration_so_the_result_verifies_extends_and_rewinds() {
    use chanmix::record::identity::{FORCED_FROM_STEP, FORCED_HISTORY};
    let r = reference(STEPS);
    let dir = TmpDir::new("eras");
    let (a, b, c, d, same) = (
        dir.join("a.mcap"),
        dir.join("b.mcap"),
        dir.join("c.mcap"),
        dir.join("d.mcap"),
        dir.join("same.mcap"),
    );
    let forced = |input: &Path, out: &Path, re: &str, until: &str| {
        let set = format!("turbulence.reynolds={re}");
        resume_into(
            input,
            out,
            &["--set", &set, "--until-step", until, "--force"],
        )
        .ok();
    };
    forced(&r, &a, "310", "40000");
    // Every segment re-simulates with the configuration that made it: the
    // copied ones with the recorded config, the rest with the forced one.
    verify_ok(&a, 4);

    // Forced a second time, and extended without a change: both readable,
    // complete and verified (before, the first lost its first era and the
    // second its forced keys, and chanmix refused both as damaged).
    forced(&a, &b, "320", "50000");
    resume_into(&a, &c, &["--until-step", "50000"]).ok();
    for p in [&b, &c] {
        assert_eq!(info_json(p)["complete"], true, "{}", p.display());
        verify_ok(p, 5);
    }
    let v = info_json(&b);
    let eras = v["earlier_configs"].as_array().unwrap();
    assert_eq!(eras.len(), 2, "{v:#}");
    assert_eq!(eras[0]["until_step"], 30000);
    assert_eq!(eras[1]["until_step"], 40000);
    assert!(eras[1]["config_toml"]
        .as_str()
        .unwrap()
        .contains("reynolds = 310.0"));
    let text = info_text(&b).ok().stdout;
    assert!(
        text.contains("steps 0..30000") && text.contains("300.0 -> 310.0"),
        "{text}"
    );
    assert!(
        text.contains("steps 30001..40000") && text.contains("310.0 -> 320.0"),
        "{text}"
    );
    assert_eq!(
        info_json(&c)["earlier_configs"].as_array().unwrap().len(),
        1
    );
    chanmix([os("analyze"), b.as_os_str(), os("--resimulate")]).ok();
    // Across the forces only when asked (each configuration's steps
    // re-simulated with it, the last one's parameters labelling them).
    let all = [
        os("analyze"),
        b.as_os_str(),
        os("--resimulate"),
        os("--from-step"),
        os("0"),
    ];
    chanmix(all).fails(2, &["more than one configuration", "--mixed-configs"]);
    let mut mixed = all.to_vec();
    mixed.push(os("--mixed-configs"));
    chanmix(mixed).ok();

    // Resumed from before the force point without --set: the steps there
    // were made with the recorded config, which the resume takes back, so
    // the result is the original run, byte for byte, with no forced keys.
    let o = resume_into(&a, &d, &["--from-step", "20000", "--until-step", "40000"]).ok();
    assert!(
        o.stderr
            .contains("step 20000 was made with an earlier configuration of this recording"),
        "{}",
        o.stderr
    );
    resume_into(&r, &same, &["--until-step", "40000"]).ok();
    assert_eq!(std::fs::read(&d).unwrap(), std::fs::read(&same).unwrap());
    assert!(info_json(&d)["meta"].get(FORCED_FROM_STEP).is_none());

    // A forced recording of an older chanmix, which kept only the latest
    // force point and not the config before it: what can be re-simulated
    // is, and the rest is named and fails the verification (exit 2), as it
    // fails a re-simulating analysis; an extension keeps what it has.
    let old = dir.join("old.mcap");
    rewrite_identity(
        &a,
        &old,
        |m| {
            m.remove(FORCED_HISTORY);
        },
        |t| t,
        |_| true,
    );
    let o = chanmix([os("replay"), old.as_os_str(), os("--verify")]).fails(
        2,
        &["the steps of 4 of its parts", "not verified as a whole"],
    );
    assert!(o.stdout.contains("verified: 1 segments"), "{}", o.stdout);
    assert!(o.stdout.contains("NOT verified: steps 10001..20000: steps up to 30000 were made with an earlier configuration (hash"), "{}", o.stdout);
    chanmix([
        os("analyze"),
        old.as_os_str(),
        os("--resimulate"),
        os("--from-step"),
        os("0"),
    ])
    .fails(2, &["does not hold"]);
    let old_c = dir.join("old-c.mcap");
    resume_into(&old, &old_c, &["--until-step", "50000"]).ok();
    assert_eq!(info_json(&old_c)["complete"], true);
    assert!(info_text(&old_c)
        .ok()
        .stdout
        .contains("cannot be re-simulated"));
    // What the messages are indexed and sized by cannot change, even with
    // --force: before, a changed dt wrote a file readable only up to its
    // first /slices, and a changed pool one that no replay could read.
    for (set, field) in [
        ("numerics.dt=5e-8", "numerics.dt = "),
        ("domain.lx=0.003", "domain = 0.003 x 0.0005 m"),
        (
            "dim=3 domain.lz=0.0003 record.grid=[40,20,2]",
            "domain = 0.002 x 0.0005 x 0.0003 m",
        ),
        ("record.grid=[20,10]", "record.grid = [20, 10]"),
        ("record.sample_every=100", "record.sample_every = 100 steps"),
        ("particles.volume_fraction=0.1", "turbulence.pool_size = "),
        ("turbulence.enabled=false", "turbulence.pool_size = 0"),
    ] {
        let out = dir.join("refused.mcap");
        let mut args: Vec<&str> = set.split(' ').flat_map(|x| ["--set", x]).collect();
        args.extend(["--until-step", "40000", "--force"]);
        resume_into(&r, &out, &args).fails(2, &[field, "even with --force", "record a new run"]);
        assert!(!out.exists() && !partial_of(&out).exists(), "{set}");
    }

    // An edited history is named, like every other identity record.
    let bad = dir.join("bad.mcap");
    rewrite_identity(
        &b,
        &bad,
        |m| {
            m.insert(FORCED_HISTORY.into(), "[{\"until_step\": 1}]".into());
        },
        |t| t,
        |_| true,
    );
    info_text(&bad).fails(3, &["forced_history: not a list of steps and hashes"]);
}

#[test]
fn checkpoint_of_another_format_version_or_damaged_state() {
    let r = reference(STEPS);
    let dir = TmpDir::new("format");
    let fv = dir.join("fv.mcap");
    rewrite(
        &r,
        &fv,
        |m| {
            if m.topic == Topic::Checkpoint.name() {
                let mut c: CheckpointMsg = decode(&m.data).unwrap();
                c.format_version = chanmix::record::wire::FORMAT_VERSION + 1;
                m.data = encode(&c);
            }
            true
        },
        |_| false,
    );
    let out = dir.join("out.mcap");
    chanmix([os("resume"), fv.as_os_str(), os("-o"), out.as_os_str()]).fails(
        2,
        &[
            &*format!(
                "format_version: checkpoint {} vs this chanmix {}",
                chanmix::record::wire::FORMAT_VERSION + 1,
                chanmix::record::wire::FORMAT_VERSION
            ),
            "--force",
        ],
    );
    assert!(!out.exists());
    let o = chanmix([
        os("resume"),
        fv.as_os_str(),
        os("--force"),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ])
    .ok();
    assert!(o.stderr.contains("NOT bit-identical"), "{}", o.stderr);
    assert!(o.stderr.contains("format_version"), "{}", o.stderr);
    assert!(out.exists());

    // A checkpoint whose state does not hash to its recorded hash.
    let dmg = dir.join("dmg.mcap");
    rewrite(
        &r,
        &dmg,
        |m| {
            if m.topic == Topic::Checkpoint.name() && step_of(m) == STEPS {
                let mut c: CheckpointMsg = decode(&m.data).unwrap();
                c.vel[3] = -c.vel[3];
                m.data = encode(&c);
            }
            true
        },
        |_| false,
    );
    // Every reader refuses it (its hash is one of a checkpoint's
    // invariants), so a resume continues from the checkpoint before it,
    // naming the damage, and reproduces the original run.
    let out2 = dir.join("out2.mcap");
    let o = chanmix([
        os("resume"),
        dmg.as_os_str(),
        os("--quiet"),
        os("-o"),
        out2.as_os_str(),
    ])
    .ok();
    for n in [
        "/checkpoint at step 30000",
        "the state is damaged",
        "from step 20000",
    ] {
        assert!(o.stderr.contains(n), "{n}: {}", o.stderr);
    }
    assert_same_messages(&r, &out2);
    let v = info_json(&dmg);
    assert_eq!(v["complete"], false);
    assert!(
        v["error"]
            .as_str()
            .unwrap()
            .contains("the state is damaged"),
        "{v}"
    );
}

#[test]
fn existing_output_is_refused_without_overwrite() {
    let r = reference(STEPS);
    let dir = TmpDir::new("existing");
    let out = dir.join("out.mcap");
    std::fs::write(&out, b"precious").unwrap();
    for args in [
        vec![
            os("record"),
            os("--steps"),
            os("100"),
            os("-o"),
            out.as_os_str(),
        ],
        vec![os("resume"), r.as_os_str(), os("-o"), out.as_os_str()],
        vec![os("recover"), r.as_os_str(), os("-o"), out.as_os_str()],
    ] {
        chanmix(&args).fails(2, &["exists", "--overwrite"]);
        assert_eq!(std::fs::read(&out).unwrap(), b"precious");
        assert!(!dir.join("out.mcap.partial").exists());
    }
    chanmix([
        os("record"),
        os("--steps"),
        os("100"),
        os("--quiet"),
        os("--overwrite"),
        os("-o"),
        out.as_os_str(),
    ])
    .ok();
    assert_eq!(info_json(&out)["last_step"], 100);

    // A leftover .partial (an interrupted run) is not silently replaced.
    let out2 = dir.join("out2.mcap");
    let partial = dir.join("out2.mcap.partial");
    std::fs::write(&partial, b"interrupted").unwrap();
    chanmix([
        os("record"),
        os("--steps"),
        os("100"),
        os("-o"),
        out2.as_os_str(),
    ])
    .fails(
        2,
        &[
            "out2.mcap.partial exists",
            "no checkpoint to resume from",
            "--overwrite",
        ],
    );
    assert_eq!(std::fs::read(&partial).unwrap(), b"interrupted");
    // One that holds checkpoints is offered to `resume` (issue 21, F15: the
    // advice is given only where it can work).
    let out3 = dir.join("out3.mcap");
    std::fs::copy(&r, partial_of(&out3)).unwrap();
    chanmix([
        os("record"),
        os("--steps"),
        os("100"),
        os("-o"),
        out3.as_os_str(),
    ])
    .fails(2, &["out3.mcap.partial exists", "chanmix resume"]);
}

#[test]
fn two_writers_of_one_output_are_refused_by_a_lock() {
    let dir = TmpDir::new("lock");
    let out = dir.join("out.mcap");
    let partial = dir.join("out.mcap.partial");
    std::fs::write(&partial, b"someone else's data").unwrap();
    let held = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&partial)
        .unwrap();
    held.try_lock().unwrap();
    for extra in [&[][..], &[os("--overwrite")][..]] {
        let mut a = vec![
            os("record"),
            os("--steps"),
            os("100"),
            os("-o"),
            out.as_os_str(),
        ];
        a.extend_from_slice(extra);
        chanmix(&a).fails(
            5,
            &["another process is writing", "out.mcap.partial", "lock"],
        );
        assert_eq!(std::fs::read(&partial).unwrap(), b"someone else's data");
    }
    held.unlock().unwrap();
    drop(held);
    chanmix([
        os("record"),
        os("--steps"),
        os("100"),
        os("--quiet"),
        os("--overwrite"),
        os("-o"),
        out.as_os_str(),
    ])
    .ok();

    // Two real processes.
    let r = reference(STEPS);
    let out2 = dir.join("two.mcap");
    let mut first = std::process::Command::new(bin())
        .args(["record", "--steps", "30000", "--quiet", "-o"])
        .arg(&out2)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let p2 = dir.join("two.mcap.partial");
    let t0 = std::time::Instant::now();
    while std::fs::metadata(&p2).map_or(true, |m| m.len() == 0) {
        assert!(
            t0.elapsed().as_secs() < 30,
            "the first writer never started"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let second = chanmix([
        os("record"),
        os("--steps"),
        os("30000"),
        os("--overwrite"),
        os("-o"),
        out2.as_os_str(),
    ]);
    assert!(
        first.try_wait().unwrap().is_none(),
        "the first writer ended too soon"
    );
    second.fails(5, &["another process is writing", "two.mcap.partial"]);
    assert!(first.wait().unwrap().success());
    assert_same_messages(&r, &out2);
}

// ---------------------------------------------------------------------------
// Disk full.

/// A device of `cap` bytes: writes beyond it fail with ENOSPC.
#[derive(Clone)]
struct FullDisk {
    buf: Arc<Mutex<Vec<u8>>>,
    pos: u64,
    cap: u64,
}

impl Write for FullDisk {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if b.is_empty() {
            return Ok(0);
        }
        if self.pos >= self.cap {
            return Err(std::io::Error::from_raw_os_error(28));
        }
        let n = b.len().min((self.cap - self.pos) as usize);
        let mut v = self.buf.lock().unwrap();
        let p = self.pos as usize;
        if v.len() < p + n {
            v.resize(p + n, 0);
        }
        v[p..p + n].copy_from_slice(&b[..n]);
        self.pos += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FullDisk {
    fn seek(&mut self, s: SeekFrom) -> std::io::Result<u64> {
        let len = self.buf.lock().unwrap().len() as i64;
        self.pos = match s {
            SeekFrom::Start(p) => p as i64,
            SeekFrom::End(d) => len + d,
            SeekFrom::Current(d) => self.pos as i64 + d,
        } as u64;
        Ok(self.pos)
    }
}

#[test]
fn disk_full_in_process_keeps_the_previous_checkpoint() {
    let r = reference(STEPS);
    let reference_bytes = std::fs::read(&r).unwrap();
    let (meta, toml) = identity(&r);
    let meta = RunMeta { fields: meta };
    let msgs = messages(&r);
    let dir = TmpDir::new("full-mem");
    let chunk_ends: Vec<u64> = records(&reference_bytes)
        .iter()
        .filter(|x| x.op == OP_CHUNK)
        .map(|x| x.end())
        .collect();
    for cap in [
        300,
        50_000,
        chunk_ends[1] - 1,
        chunk_ends[1] + 20,
        250_000,
        440_000,
    ] {
        let disk = FullDisk {
            buf: Arc::default(),
            pos: 0,
            cap,
        };
        let buf = disk.buf.clone();
        let err = match Recorder::create(disk, &meta, &toml) {
            Err(e) => e,
            Ok(mut rec) => {
                let mut err = None;
                for m in &msgs {
                    let m = Message {
                        topic: topic_of(&m.topic),
                        step: step_of(m),
                        log_time: m.log_time,
                        data: m.data.clone(),
                    };
                    if let Err(e) = rec.write(&m) {
                        err = Some(e);
                        // Refuses to go on.
                        assert!(matches!(rec.write(&m), Err(RecordError::Poisoned)));
                        break;
                    }
                }
                match err {
                    Some(e) => {
                        assert!(rec.finish().is_err());
                        e
                    }
                    None => rec.finish().err().expect("the summary does not fit"),
                }
            }
        };
        let mut chain = err.to_string();
        let mut src = std::error::Error::source(&err);
        while let Some(e) = src {
            chain += &format!(": {e}");
            src = e.source();
        }
        assert!(
            chain.contains("No space left on device"),
            "cap {cap}: {chain}"
        );
        let written = buf.lock().unwrap().clone();
        assert!(written.len() as u64 <= cap);
        let f = dir.join(&format!("cap{cap}.mcap.partial"));
        std::fs::write(&f, &written).unwrap();
        match scan(&f) {
            Err(e) => {
                // Only when even the identity records did not fit.
                assert!(cap < chunk_ends[0], "cap {cap}: {e}");
                assert!(e.is_truncation(), "cap {cap}: {e}");
            }
            Ok(s) => {
                assert_eq!(
                    s.checkpoints,
                    checkpoints_before(&reference_bytes, cap),
                    "cap {cap}: {s:?}"
                );
                assert!(s.truncated && !s.complete, "cap {cap}: {s:?}");
                let kept = messages_until_damage(&f);
                assert!(kept[..] == msgs[..kept.len()], "cap {cap}");
            }
        }
    }
    // The partial left by a full disk resumes to the uninterrupted run.
    let f = dir.join("cap250000.mcap.partial");
    let out = dir.join("resumed.mcap");
    chanmix([
        os("resume"),
        f.as_os_str(),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ])
    .ok();
    assert_same_messages(&r, &out);
}

/// Messages of a damaged file up to the damage.
fn messages_until_damage(p: &Path) -> Vec<Msg> {
    let mut r = Reader::open(p).unwrap();
    let mut out = Vec::new();
    while let Ok(Some(e)) = r.next_event() {
        if let Event::Message {
            topic,
            sequence,
            log_time,
            data,
        } = e
        {
            out.push(Msg {
                topic,
                sequence,
                log_time,
                data,
            });
        }
    }
    out
}

/// Unmounts a tmpfs when dropped.
struct Mount(std::path::PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn disk_full_on_a_small_tmpfs() {
    let r = reference(STEPS);
    let dir = TmpDir::new("full-tmpfs");
    let mnt = dir.join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let ok = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=300k", "tmpfs"])
        .arg(&mnt)
        .stderr(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        // Mounting needs root (CI runs as root); elsewhere say so loudly,
        // and under CI=true fail rather than pass without running, as the
        // Slurm test does.
        let msg = "\n\n*** DISK-FULL TEST NOT RUN: cannot mount a 300 kB tmpfs here (needs root). ***\n\n";
        eprintln!("{msg}");
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "{msg}(CI=true: refusing to pass without running)"
        );
        return;
    }
    let _m = Mount(mnt.clone());
    let out = mnt.join("run.mcap");
    chanmix([
        os("record"),
        os("--steps"),
        os("30000"),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ])
    .fails(1, &["No space left on device", "run.mcap.partial", "kept"]);
    let partial = mnt.join("run.mcap.partial");
    assert!(partial.exists() && !out.exists());
    let t = info_text(&partial).ok();
    assert!(t.stdout.contains("truncated at byte"), "{}", t.stdout);
    assert!(t.stdout.contains("chanmix recover"), "{}", t.stdout);
    let s = scan(&partial).unwrap();
    let reference_bytes = std::fs::read(&r).unwrap();
    assert_eq!(s.checkpoints, checkpoints_before(&reference_bytes, s.len));
    assert!(s.truncated);
    // And recover makes a valid file of what fitted.
    let rec = dir.join("rec.mcap");
    chanmix([
        os("recover"),
        partial.as_os_str(),
        os("-o"),
        rec.as_os_str(),
    ])
    .ok();
    chanmix([os("replay"), rec.as_os_str(), os("--verify")]).ok();
    // Resumed elsewhere (which consumes the partial), it is the uninterrupted run.
    let resumed = dir.join("resumed.mcap");
    chanmix([
        os("resume"),
        partial.as_os_str(),
        os("--quiet"),
        os("-o"),
        resumed.as_os_str(),
    ])
    .ok();
    assert_same_messages(&r, &resumed);
}

// ---------------------------------------------------------------------------
// Absurd lengths.

fn op_len(op: u8, len: u64) -> Vec<u8> {
    let mut v = vec![op];
    v.extend_from_slice(&len.to_le_bytes());
    v
}

#[test]
fn absurd_record_length_is_rejected_before_allocating() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let recs = records(&bytes);
    let head = &bytes[..recs[0].end() as usize]; // magic + header
    let dir = TmpDir::new("absurd-record");

    // A metadata record claiming 2^40 bytes.
    let p = dir.join("meta.mcap");
    let mut b = head.to_vec();
    b.extend(op_len(0x0C, 1 << 40));
    b.extend_from_slice(&[0u8; 64]);
    std::fs::write(&p, &b).unwrap();
    let (res, peak) = largest_allocation(|| {
        let mut rd = Reader::open(&p).unwrap();
        rd.next_event()
    });
    match res {
        Err(ReadError::BadLength {
            offset, claimed, ..
        }) => {
            assert_eq!(offset, recs[0].end());
            assert_eq!(claimed, 1 << 40);
        }
        other => panic!("expected BadLength, got {other:?}"),
    }
    assert!(peak < 4 * MIB, "allocated {peak} bytes");
    chanmix([os("info"), p.as_os_str()]).fails(3, &["claims 1099511627776 bytes"]);

    // The header itself claiming 2^40 bytes, and just under the limit
    // (more than the file holds: a truncation, nothing allocated).
    for (len, want) in [(1u64 << 40, "claims"), (RECORD_LIMIT - 1, "truncated")] {
        let mut b = bytes[..8].to_vec();
        b.extend(op_len(0x01, len));
        b.extend_from_slice(&[0u8; 100]);
        std::fs::write(&p, &b).unwrap();
        let (res, peak) = largest_allocation(|| Reader::open(&p).map(|_| ()));
        let e = res.unwrap_err().to_string();
        assert!(e.contains(want), "{e}");
        assert!(peak < 4 * MIB, "allocated {peak} bytes");
    }

    // The first chunk of a real recording claiming 2^40 bytes: the
    // identity records stay readable, the damage is reported.
    let chunk = recs.iter().find(|x| x.op == OP_CHUNK).unwrap();
    let mut b = bytes.clone();
    b[chunk.offset as usize + 1..chunk.offset as usize + 9]
        .copy_from_slice(&(1u64 << 40).to_le_bytes());
    std::fs::write(&p, &b).unwrap();
    let (s, peak) = largest_allocation(|| scan(&p).unwrap());
    assert!(peak < 4 * MIB, "allocated {peak} bytes");
    let e = s.error.unwrap();
    assert!(
        e.contains(&format!(
            "record at byte {} claims 1099511627776 bytes",
            chunk.offset
        )),
        "{e}"
    );
    let t = info_text(&p).ok();
    assert!(
        t.stdout.contains("claims 1099511627776 bytes"),
        "{}",
        t.stdout
    );
    chanmix([
        os("resume"),
        p.as_os_str(),
        os("-o"),
        dir.join("x.mcap").as_os_str(),
    ])
    .fails(3, &["no readable checkpoint"]);

    // A chunk header claiming a decompressed size of 2^40, and of just
    // under the limit, and a message record inside a chunk claiming 2^40.
    let (start, n) = chunk_data(&bytes, chunk);
    let usize_field = chunk.offset as usize + 9 + 16;
    for claimed in [1u64 << 40, RECORD_LIMIT - 1] {
        let mut b = bytes.clone();
        b[usize_field..usize_field + 8].copy_from_slice(&claimed.to_le_bytes());
        std::fs::write(&p, &b).unwrap();
        let (s, peak) = largest_allocation(|| scan(&p).unwrap());
        let e = s.error.unwrap();
        assert!(e.contains(&format!("at byte {}", chunk.offset)), "{e}");
        assert!(peak < 64 * MIB, "claimed {claimed}: allocated {peak} bytes");
    }
    let _ = (start, n);
    let mut inner = op_len(0x05, 1 << 40); // a message record
    inner.extend_from_slice(&[0u8; 32]);
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes()); // start time
    body.extend_from_slice(&0u64.to_le_bytes()); // end time
    body.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    body.extend_from_slice(&crc32fast::hash(&inner).to_le_bytes());
    body.extend_from_slice(&0u32.to_le_bytes()); // compression ""
    body.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    body.extend_from_slice(&inner);
    let mut b = bytes[..chunk.offset as usize].to_vec();
    b.extend(op_len(OP_CHUNK, body.len() as u64));
    b.extend_from_slice(&body);
    std::fs::write(&p, &b).unwrap();
    let (s, peak) = largest_allocation(|| scan(&p).unwrap());
    let e = s.error.unwrap();
    assert!(e.contains("claims 1099511627776 bytes"), "{e}");
    assert!(e.contains(&format!("at byte {}", chunk.offset)), "{e}");
    assert!(peak < 4 * MIB, "allocated {peak} bytes");
}

/// A MessagePack map {step: 30000, <field>: <absurd header>} with nothing
/// after the header.
fn absurd_payload(field: &str, header: &[u8]) -> Vec<u8> {
    let mut v = vec![0x82]; // fixmap of 2
    v.push(0xa4);
    v.extend_from_slice(b"step");
    v.push(0xcd);
    v.extend_from_slice(&30_000u16.to_be_bytes());
    v.push(0xa0 | field.len() as u8);
    v.extend_from_slice(field.as_bytes());
    v.extend_from_slice(header);
    v
}

#[test]
fn absurd_length_inside_a_message_is_rejected_before_allocating() {
    let arr32 = [0xdd, 0xff, 0xff, 0xff, 0xff]; // array of 2^32 - 1
    let str32 = [0xdb, 0xff, 0xff, 0xff, 0xff]; // string of 2^32 - 1 bytes
    let bin32 = [0xc6, 0xff, 0xff, 0xff, 0xff]; // bytes
    let map32 = [0xdf, 0xff, 0xff, 0xff, 0xff]; // map
    for (field, h) in [
        ("id", &arr32),
        ("pos", &arr32),
        ("state_hash", &str32),
        ("pos", &bin32),
        ("counters", &map32),
        ("tracer_chi", &arr32),
    ] {
        let data = absurd_payload(field, h);
        let (res, peak) = largest_allocation(|| decode::<CheckpointMsg>(&data).map(|_| ()));
        assert!(res.is_err(), "{field}: decoded");
        assert!(peak < 4 * MIB, "{field}: allocated {peak} bytes");
        let (res, peak) = largest_allocation(|| decode::<ParticlesMsg>(&data).map(|_| ()));
        assert!(res.is_err(), "{field}: decoded");
        assert!(peak < 4 * MIB, "{field}: allocated {peak} bytes");
        assert_eq!(chanmix::record::message_step(&data), None);
    }

    // In a recording: the last checkpoint replaced by such a payload.
    let r = reference(STEPS);
    let dir = TmpDir::new("absurd-message");
    let p = dir.join("absurd.mcap");
    rewrite(
        &r,
        &p,
        |m| {
            if m.topic == Topic::Checkpoint.name() && step_of(m) == STEPS {
                m.data = absurd_payload("pos", &arr32);
            }
            true
        },
        |_| false,
    );
    chanmix([os("replay"), p.as_os_str(), os("--verify")]).fails(3, &["/checkpoint"]);
    let out = dir.join("out.mcap");
    let o = chanmix([
        os("resume"),
        p.as_os_str(),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ]);
    // Either refused clearly, or resumed from the last decodable
    // checkpoint into the original run.
    match o.code {
        Some(0) => assert_same_messages(&r, &out),
        _ => {
            o.fails(3, &["checkpoint"]);
        }
    }
}

// ---------------------------------------------------------------------------
// Truncation at many offsets and random flips never panic.

fn scan_no_panic(p: &Path, what: &str) -> Result<Scan, chanmix::Error> {
    match std::panic::catch_unwind(|| scan(p)) {
        Ok(r) => r,
        Err(_) => panic!("scan panicked on {what}"),
    }
}

#[test]
fn truncation_at_many_offsets_never_panics() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let orig = messages(&r);
    let first = records(&bytes)
        .into_iter()
        .find(|x| x.op == OP_CHUNK)
        .unwrap();
    let first_chunk = first.offset;
    let dir = TmpDir::new("truncation-sweep");
    let len = bytes.len();
    let mut offsets: Vec<usize> = (0..50).map(|k| k * len / 50).collect();
    offsets.extend([1, 7, 8, 9, 17, len - 9, len - 8, len - 1]);
    let mut recovered = 0;
    for off in offsets {
        let p = dir.join("cut.mcap");
        std::fs::write(&p, &bytes[..off]).unwrap();
        let what = format!("a cut at {off}");
        let s = scan_no_panic(&p, &what);
        match &s {
            Ok(s) => {
                assert!(!s.complete, "{what}: complete");
                assert!(s.error.is_some() && s.truncated, "{what}: {s:?}");
            }
            Err(e) => assert!(
                (off as u64) < first_chunk,
                "{what}: scan failed although the identity records are whole: {e}"
            ),
        }
        let info = info_text(&p);
        // Bad input (2: no magic, no identity records) or corrupt (3).
        if s.is_ok() {
            assert_eq!(info.code, Some(0), "{what}: {info:#?}");
        } else {
            assert!(matches!(info.code, Some(2 | 3)), "{what}: {info:#?}");
        }
        let out = dir.join("rec.mcap");
        let rc = chanmix([
            os("recover"),
            p.as_os_str(),
            os("--overwrite"),
            os("-o"),
            out.as_os_str(),
        ]);
        assert!(matches!(rc.code, Some(0 | 2 | 3)), "{what}: {rc:#?}");
        // Recoverable exactly when the first chunk is whole: before that
        // not one message is intact, which is an error, not an empty file.
        assert_eq!(
            rc.code == Some(0),
            off as u64 >= first.end(),
            "{what}: {rc:#?}"
        );
        if rc.code == Some(0) {
            recovered += 1;
            let s = scan(&out).unwrap();
            assert!(s.error.is_none(), "{what}: recovered {s:?}");
            assert!(
                s.complete
                    || s.missing
                        .iter()
                        .all(|m| m.contains("the checkpoints reach")),
                "{what}: recovered {s:?}"
            );
            let kept = messages(&out);
            assert!(
                kept[..] == orig[..kept.len()],
                "{what}: recover changed messages"
            );
        }
    }
    assert!(recovered >= 44, "only {recovered} cuts recovered");
}

#[test]
fn random_byte_flips_never_panic() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let orig = messages(&r);
    let chunks: Vec<(usize, usize)> = records(&bytes)
        .iter()
        .filter(|x| x.op == OP_CHUNK)
        .map(|x| chunk_data(&bytes, x))
        .collect();
    let dir = TmpDir::new("flips");
    let mut g = Rng(20_240_601);
    let (mut detected, mut in_data) = (0, 0);
    for k in 0..300 {
        let pos = g.below(bytes.len() as u64) as usize;
        let bit = 1u8 << g.below(8);
        let mut b = bytes.clone();
        b[pos] ^= bit;
        let p = dir.join(&format!("flip{}.mcap", k % 4));
        std::fs::write(&p, &b).unwrap();
        let what = format!("flip {k}: bit {bit:#x} at byte {pos}");
        let s = scan_no_panic(&p, &what);
        let inside = chunks.iter().any(|&(s, n)| pos >= s && pos < s + n);
        if inside {
            in_data += 1;
            // Chunk CRCs: damage to compressed data is detected, or it did
            // not change a single message.
            let damaged = match &s {
                Ok(s) => s.error.is_some(),
                Err(_) => true,
            };
            if damaged {
                detected += 1;
            } else {
                assert!(messages(&p) == orig, "{what}: undetected damage");
            }
        }
        if k % 3 == 0 {
            let info = info_text(&p);
            assert!(matches!(info.code, Some(0 | 2 | 3)), "{what}: {info:#?}");
        }
    }
    println!("{in_data} flips in chunk data, {detected} detected");
    assert!(in_data > 200 && detected * 10 >= in_data * 9);
}

// ---------------------------------------------------------------------------
// Writers replace only a regular file (issue 21, F09) and leave nothing
// behind when refused, failed or stopped (F13).

/// What is at `p`, in words (for the assertions' messages).
fn kind_at(p: &Path) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    match std::fs::symlink_metadata(p) {
        Err(_) => "nothing",
        Ok(m) => {
            let t = m.file_type();
            if t.is_symlink() {
                "symlink"
            } else if t.is_fifo() {
                "fifo"
            } else if t.is_char_device() {
                "char device"
            } else if t.is_dir() {
                "directory"
            } else {
                "regular file"
            }
        }
    }
}

/// Makes a node of `kind` at `p` (a FIFO, a character device as /dev/full
/// is, a link to `aside`, a directory); false if this machine cannot
/// (mknod needs root).
fn make_node(kind: &str, p: &Path, aside: &Path) -> bool {
    use std::os::unix::ffi::OsStrExt;
    let _ = std::fs::remove_file(p);
    let _ = std::fs::remove_dir_all(p);
    let c = std::ffi::CString::new(p.as_os_str().as_bytes()).unwrap();
    match kind {
        // SAFETY: plain libc calls on a NUL-terminated path.
        "fifo" => unsafe { libc::mkfifo(c.as_ptr(), 0o600) == 0 },
        "char device" => unsafe {
            libc::mknod(c.as_ptr(), libc::S_IFCHR | 0o600, libc::makedev(1, 7)) == 0
        },
        "symlink" => std::os::unix::fs::symlink(aside, p).is_ok(),
        "directory" => std::fs::create_dir(p).is_ok(),
        _ => unreachable!(),
    }
}

#[test]
fn writers_replace_only_regular_files_even_with_overwrite() {
    let base = reference(STEPS);
    let dir = TmpDir::new("not-regular");
    let node = dir.join("node");
    let aside = dir.join("aside.txt");
    let b = base.as_os_str();
    let n = node.as_os_str();
    let writers: Vec<(&str, Vec<&OsStr>)> = vec![
        (
            "record",
            vec![
                os("record"),
                os("--preset"),
                os("quick-2d"),
                os("--steps"),
                os("100"),
                os("--quiet"),
                os("--overwrite"),
                os("-o"),
                n,
            ],
        ),
        (
            "resume",
            vec![
                os("resume"),
                b,
                os("--extend"),
                os("0.00001"),
                os("--quiet"),
                os("--overwrite"),
                os("-o"),
                n,
            ],
        ),
        (
            "recover",
            vec![os("recover"), b, os("--overwrite"), os("-o"), n],
        ),
        (
            "export",
            vec![
                os("export"),
                b,
                os("--format"),
                os("foxglove"),
                os("-q"),
                os("--overwrite"),
                os("-o"),
                n,
            ],
        ),
    ];
    let mut tried = 0;
    for kind in ["fifo", "char device", "symlink", "directory"] {
        for (what, args) in &writers {
            std::fs::write(&aside, b"not chanmix's").unwrap();
            if !make_node(kind, &node, &aside) {
                continue;
            }
            tried += 1;
            let r = chanmix(args);
            assert_eq!(
                (r.code, kind_at(&node)),
                (Some(2), kind),
                "{what} -o <{kind}> --overwrite must be refused and leave the {kind}: {r:#?}"
            );
            assert!(
                r.stderr.contains("not a regular file"),
                "{what}: {}",
                r.stderr
            );
            assert_eq!(
                std::fs::read(&aside).unwrap(),
                b"not chanmix's",
                "{what} through a link"
            );
            assert_eq!(
                kind_at(&partial_of(&node)),
                "nothing",
                "{what} left a partial"
            );
        }
    }
    assert!(
        tried >= 12,
        "FIFOs, links and directories are always possible"
    );

    // A partial that is not a regular file (a FIFO where the recorder's
    // partial goes) is refused as well, and left alone.
    let out = dir.join("out.mcap");
    assert!(make_node("fifo", &partial_of(&out), &aside));
    chanmix([
        os("record"),
        os("--steps"),
        os("100"),
        os("--quiet"),
        os("--overwrite"),
        os("-o"),
        out.as_os_str(),
    ])
    .fails(2, &["out.mcap.partial", "FIFO", "not a regular file"]);
    assert_eq!(kind_at(&partial_of(&out)), "fifo");

    // Tables and figures: a link among them is refused, not written through.
    let tables = dir.join("tables");
    std::fs::create_dir(&tables).unwrap();
    std::fs::write(&aside, b"not chanmix's").unwrap();
    std::os::unix::fs::symlink(&aside, tables.join("summary.txt")).unwrap();
    chanmix([
        os("analyze"),
        b,
        os("--from-step"),
        os("5000"),
        os("--out"),
        tables.as_os_str(),
    ])
    .fails(2, &["summary.txt", "symbolic link", "not a regular file"]);
    assert_eq!(std::fs::read(&aside).unwrap(), b"not chanmix's");
    assert_eq!(kind_at(&tables.join("summary.txt")), "symlink");
}

/// Waits until process `pid` catches SIGTERM (its handler is installed):
/// then a SIGTERM tests the handler, not the start-up.
fn wait_catching_sigterm(pid: u32) {
    let t0 = std::time::Instant::now();
    loop {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let caught = status
            .lines()
            .find_map(|l| l.strip_prefix("SigCgt:"))
            .and_then(|m| u64::from_str_radix(m.trim(), 16).ok())
            .unwrap_or(0);
        if caught & (1 << (libc::SIGTERM - 1)) != 0 {
            return;
        }
        assert!(
            t0.elapsed().as_secs() < 60,
            "process {pid} never caught SIGTERM"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

#[test]
fn export_leaves_nothing_when_refused_failed_or_stopped() {
    let base = reference(STEPS);
    let dir = TmpDir::new("export-leftovers");
    let b = base.as_os_str();
    let export = |fmt: &str, out: &Path, extra: &[&str]| -> Vec<std::ffi::OsString> {
        let mut a: Vec<std::ffi::OsString> = ["export", "--format", fmt, "-q", "-o"]
            .iter()
            .map(|x| x.into())
            .collect();
        a.insert(1, b.to_owned());
        a.push(out.as_os_str().to_owned());
        a.extend(extra.iter().map(|x| x.into()));
        a
    };
    // Refused (no frame in range): no directory is left, nor its parents.
    for fmt in ["xyz", "vtu", "foxglove"] {
        let out = dir.join(&format!("new-{fmt}/a/b"));
        chanmix(export(fmt, &out, &["--from-step", "999999999"])).fails(2, &["--from-step"]);
        assert_eq!(
            kind_at(&dir.join(&format!("new-{fmt}"))),
            "nothing",
            "{fmt}"
        );
    }
    // An existing directory stays, with what it held.
    let kept = dir.join("kept");
    std::fs::create_dir(&kept).unwrap();
    std::fs::write(kept.join("mine.txt"), b"mine").unwrap();
    chanmix(export("vtu", &kept, &["--from-step", "999999999"])).fails(2, &["--from-step"]);
    let names: Vec<_> = std::fs::read_dir(&kept)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names, ["mine.txt"]);
    // A file where the directory goes: refused (exit 2), with --overwrite too.
    let file = dir.join("file");
    std::fs::write(&file, b"hi").unwrap();
    for fmt in ["xyz", "vtu"] {
        chanmix(export(fmt, &file, &["--overwrite"]))
            .fails(2, &["file exists and is a regular file, not a directory"]);
        assert_eq!(std::fs::read(&file).unwrap(), b"hi");
    }
    // A frames directory holding something no export wrote is not replaced.
    let vtu = dir.join("vtu");
    chanmix(export("vtu", &vtu, &["--every", "10000"])).ok();
    std::fs::write(vtu.join("ref").join("notes.txt"), b"mine").unwrap();
    chanmix(export("vtu", &vtu, &["--every", "10000", "--overwrite"]))
        .fails(2, &["notes.txt", "did not write"]);
    assert_eq!(std::fs::read(vtu.join("ref/notes.txt")).unwrap(), b"mine");

    // Stopped by SIGTERM mid-way: exit 75, a message, nothing left.
    for fmt in ["xyz", "vtu"] {
        let out = dir.join(&format!("stopped-{fmt}"));
        let args = export(fmt, &out, &["--resimulate", "--every", "1"]);
        let child = std::process::Command::new(bin())
            .args(&args)
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        wait_catching_sigterm(child.id());
        // Mid-way: its partial exists.
        let partial = if fmt == "xyz" {
            out.join("ref.xyz.partial")
        } else {
            out.join("ref.partial")
        };
        let t0 = std::time::Instant::now();
        while kind_at(&partial) == "nothing" {
            assert!(t0.elapsed().as_secs() < 60, "no partial appeared");
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        // SAFETY: a signal to our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(75), "{fmt}: {err}");
        assert!(err.contains("stopped by SIGTERM"), "{fmt}: {err}");
        assert_eq!(
            kind_at(&out),
            "nothing",
            "{fmt}: the stopped export left {out:?}"
        );
    }
}

#[test]
fn verify_stops_cleanly_on_sigterm() {
    let base = reference(STEPS);
    let child = std::process::Command::new(bin())
        .args([
            os("replay"),
            base.as_os_str(),
            os("--verify"),
            os("--threads"),
            os("1"),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    wait_catching_sigterm(child.id());
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    // Finished before the signal arrived is fine too (a fast machine);
    // killed by it is not.
    assert!(
        o.status.code() == Some(0)
            || (o.status.code() == Some(75) && err.contains("stopped by SIGTERM")),
        "{:?}: {err}",
        o.status
    );
}
