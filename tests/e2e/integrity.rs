//! Integrity (issue 8): nothing damaged is accepted, nothing running is
//! clobbered, no input hangs or exhausts the machine. One test per finding;
//! they drive the binary, so `CHANMIX_TEST_BIN=<older build> cargo test --profile ci
//! --test e2e integrity::` shows each of them failing on a build before the fix.

use crate::rec;
use chanmix::record::wire::{decode, encode, DiagnosticsMsg, ParticlesMsg, SlicesMsg};
use rec::*;
use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const STEPS: u64 = 30_000;

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

/// Runs the binary with a time limit; `None` if it had to be killed.
fn within(secs: u64, args: &[&OsStr]) -> Option<Run> {
    let mut child = Command::new(bin())
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(secs) {
        if child.try_wait().unwrap().is_some() {
            let out = child.wait_with_output().unwrap();
            return Some(Run {
                code: out.status.code(),
                stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
                stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().ok();
    child.wait().ok();
    None
}

/// `chanmix args` under resource limits (prlimit), e.g. `--as=2000000000`.
fn limited(limits: &[&str], args: &[&OsStr]) -> Run {
    let out = Command::new("prlimit")
        .args(limits)
        .arg("--")
        .arg(bin())
        .args(args)
        .output()
        .expect("prlimit runs");
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// `analyze`, `replay --verify` and `plot` on `p` all fail with `code`
/// and every needle.
fn all_refuse(p: &Path, code: i32, needles: &[&str]) {
    let dir = p.with_extension("figs");
    for args in [
        vec![os("analyze"), p.as_os_str(), os("--from-step"), os("0")],
        vec![os("replay"), p.as_os_str(), os("--verify")],
        vec![
            os("plot"),
            p.as_os_str(),
            os("--from-step"),
            os("0"),
            os("--out"),
            dir.as_os_str(),
        ],
    ] {
        chanmix(&args).fails(code, needles);
    }
}

// ------------------------------------------------------------ finding 1

#[test]
fn a_recording_being_written_is_neither_resumed_nor_recovered_and_inputs_are_kept() {
    let dir = TmpDir::new("integrity-busy");
    let out = dir.join("run.mcap");
    let partial = partial_of(&out);
    let mut child = Command::new(bin())
        .args([
            "record", "--preset", "quick-2d", "--steps", "600000", "--quiet", "-o",
        ])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until the partial holds a checkpoint.
    let t0 = Instant::now();
    while !chanmix::record::scan(&partial).is_ok_and(|s| !s.checkpoints.is_empty()) {
        assert!(t0.elapsed() < Duration::from_secs(20), "no checkpoint yet");
        std::thread::sleep(Duration::from_millis(20));
    }
    let other = dir.join("other.mcap");
    for args in [
        vec![
            os("resume"),
            partial.as_os_str(),
            os("-o"),
            other.as_os_str(),
        ],
        vec![os("resume"), partial.as_os_str()],
        vec![
            os("recover"),
            partial.as_os_str(),
            os("-o"),
            other.as_os_str(),
        ],
    ] {
        chanmix(&args).fails(5, &["another process is writing", "run.mcap.partial"]);
    }
    assert!(!other.exists() && !partial_of(&other).exists());
    assert!(child.wait().unwrap().success(), "the recorder failed");
    assert_eq!(info_json(&out)["complete"], true);

    // A partial resumed into another file (-o) is the user's: it stays.
    let stopped = dir.join("s.mcap");
    chanmix([
        os("record"),
        os("--steps"),
        os("30000"),
        os("--quiet"),
        os("--max-wall"),
        os("0"),
        os("-o"),
        stopped.as_os_str(),
    ])
    .fails(75, &["stopped at step"]);
    let sp = partial_of(&stopped);
    let branch = dir.join("branch.mcap");
    chanmix([
        os("resume"),
        sp.as_os_str(),
        os("-o"),
        branch.as_os_str(),
        os("--quiet"),
    ])
    .ok();
    assert!(sp.exists(), "resume -o deleted its input");
    // Resumed in place, the partial is replaced by the output.
    chanmix([os("resume"), sp.as_os_str(), os("--quiet")]).ok();
    assert!(!sp.exists() && stopped.exists());
    assert_same_messages(&branch, &stopped);
    assert_same_messages(&reference(STEPS), &stopped);
}

// ------------------------------------------------------------ finding 2

#[test]
fn a_message_that_breaks_its_channels_invariants_names_channel_step_and_field() {
    let r = reference(STEPS);
    let dir = TmpDir::new("integrity-invariants");
    type Edit = Box<dyn Fn(&mut Msg)>;
    let cases: Vec<(&str, u64, Edit, Vec<&str>)> = vec![
        (
            "/slices",
            20_000,
            Box::new(|m: &mut Msg| {
                let mut s: SlicesMsg = decode(&m.data).unwrap();
                s.counts1.pop();
                m.data = encode(&s);
            }),
            vec![
                "/slices at step 20000",
                "counts1 has 799 entries, expected 800",
            ],
        ),
        (
            "/particles",
            15_000,
            Box::new(|m: &mut Msg| {
                let mut p: ParticlesMsg = decode(&m.data).unwrap();
                p.species[7] = 3;
                m.data = encode(&p);
            }),
            vec!["/particles at step 15000", "species[7] = 3, must be 1 or 2"],
        ),
        (
            "/particles",
            20_000,
            Box::new(|m: &mut Msg| {
                let mut p: ParticlesMsg = decode(&m.data).unwrap();
                p.pos[11] = f64::NAN;
                m.data = encode(&p);
            }),
            vec!["/particles at step 20000", "pos[11] = NaN is not finite"],
        ),
        (
            "/particles",
            25_000,
            Box::new(|m: &mut Msg| {
                let mut p: ParticlesMsg = decode(&m.data).unwrap();
                p.id.swap(3, 4);
                m.data = encode(&p);
            }),
            vec!["/particles at step 25000", "ids not increasing"],
        ),
        (
            "/diagnostics",
            12_000,
            Box::new(|m: &mut Msg| {
                let mut d: DiagnosticsMsg = decode(&m.data).unwrap();
                d.time *= 2.0;
                m.data = encode(&d);
            }),
            vec!["/diagnostics at step 12000", "time = "],
        ),
    ];
    for (k, (topic, step, edit, needles)) in cases.iter().enumerate() {
        let bad = dir.join(&format!("bad{k}.mcap"));
        rewrite(
            &r,
            &bad,
            |m| {
                if m.topic == *topic && step_of(m) == *step {
                    edit(m);
                }
                true
            },
            |m| m.topic == "/checkpoint",
        );
        // Re-simulation tells any change; the readers must not even use it.
        chanmix([os("analyze"), bad.as_os_str(), os("--from-step"), os("0")]).fails(3, needles);
        let figs = dir.join(&format!("figs{k}"));
        chanmix([
            os("plot"),
            bad.as_os_str(),
            os("--from-step"),
            os("0"),
            os("--out"),
            figs.as_os_str(),
        ])
        .fails(3, needles);
        chanmix([os("replay"), bad.as_os_str(), os("--verify")]).fails(4, &["MISMATCH"]);
        // recover keeps what comes before the bad message, and says so.
        let rec = dir.join(&format!("rec{k}.mcap"));
        let o = chanmix([os("recover"), bad.as_os_str(), os("-o"), rec.as_os_str()]).ok();
        assert!(
            o.stdout.contains("dropped everything from byte"),
            "{}",
            o.stdout
        );
        assert!(o.stdout.contains(needles[1]), "{}", o.stdout);
        let kept = messages(&rec);
        assert!(
            kept.iter().all(|m| step_of(m) <= *step),
            "kept a later message"
        );
    }
}

// ------------------------------------------------------------ finding 3

#[test]
fn every_crc_is_checked_and_duplicated_or_reordered_chunks_are_refused() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let dir = TmpDir::new("integrity-crc");
    let chunks: Vec<Rec> = records(&bytes)
        .into_iter()
        .filter(|x| x.op == OP_CHUNK)
        .collect();
    let c = &chunks[1];
    let put = |name: &str, b: &[u8]| {
        let p = dir.join(name);
        std::fs::write(&p, b).unwrap();
        p
    };

    // A chunk CRC of 0 is damage in a chanmix file, not "unset".
    let mut b = bytes.clone();
    let crc_at = c.offset as usize + 9 + 24;
    b[crc_at..crc_at + 4].copy_from_slice(&[0; 4]);
    let p = put("crc0.mcap", &b);
    all_refuse(&p, 3, &[&format!("corrupted chunk at byte {}", c.offset)]);

    // The data section's CRC (in the data end record).
    let (de, ft) = data_end_and_footer(&bytes);
    let mut b = bytes.clone();
    b[de.offset as usize + 9] ^= 1;
    let p = put("data-crc.mcap", &b);
    let v = info_json(&p);
    assert_eq!(v["complete"], false);
    assert!(v["error"].as_str().unwrap().contains("data section"), "{v}");
    all_refuse(&p, 3, &["data section", "CRC"]);

    // The summary's CRC (in the footer): the data is whole, the file is not.
    let mut b = bytes.clone();
    b[ft.offset as usize + 9 + 16] ^= 1;
    let p = put("summary-crc.mcap", &b);
    let v = info_json(&p);
    assert_eq!(v["complete"], false);
    assert!(
        v["error"].as_str().unwrap().contains("summary section"),
        "{v}"
    );
    let o = chanmix([os("replay"), p.as_os_str(), os("--verify")]).ok();
    assert!(
        o.stdout
            .contains("note: incomplete: the summary or footer is damaged"),
        "{}",
        o.stdout
    );

    // A chunk duplicated in place doubles nothing: it is out of order.
    let mut b = bytes[..c.end() as usize].to_vec();
    b.extend_from_slice(&bytes[c.offset as usize..]);
    let p = put("dup.mcap", &b);
    all_refuse(&p, 3, &["out of order", "duplicated or reordered chunk"]);
    let rec = dir.join("dup-rec.mcap");
    let o = chanmix([os("recover"), p.as_os_str(), os("-o"), rec.as_os_str()]).ok();
    assert!(
        o.stdout
            .contains(&format!("dropped everything from byte {}", c.end())),
        "{}",
        o.stdout
    );
    assert!(!o.stdout.contains("intact"), "{}", o.stdout);
    let kept = messages(&rec);
    let orig = messages(&r);
    assert_eq!(kept[..], orig[..kept.len()]);
    assert_eq!(step_of(kept.last().unwrap()), 10_000);
    assert_eq!(info_json(&rec)["complete"], false);

    // Two chunks swapped.
    let (c1, c2) = (&chunks[1], &chunks[2]);
    let mut b = bytes[..c1.offset as usize].to_vec();
    b.extend_from_slice(&bytes[c2.offset as usize..c2.end() as usize]);
    b.extend_from_slice(&bytes[c1.offset as usize..c1.end() as usize]);
    b.extend_from_slice(&bytes[c2.end() as usize..]);
    let p = put("swap.mcap", &b);
    all_refuse(&p, 3, &["out of order"]);
}

// ------------------------------------------------------------ finding 4

#[test]
fn a_file_cut_and_closed_half_way_is_not_complete() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let dir = TmpDir::new("integrity-complete");
    let chunks: Vec<Rec> = records(&bytes)
        .into_iter()
        .filter(|x| x.op == OP_CHUNK)
        .collect();
    let keep = chunks[1].end() as usize; // up to the checkpoint at step 10000
                                         // Closed with a data end record whose CRC is not the data's.
    let p = dir.join("closed0.mcap");
    std::fs::write(&p, close_at(&bytes, keep, false)).unwrap();
    let v = info_json(&p);
    assert_eq!(v["complete"], false, "{v}");
    all_refuse(&p, 3, &["data section", "CRC"]);
    // Closed carefully, every CRC right: valid, but short of its target.
    let p = dir.join("closed.mcap");
    std::fs::write(&p, close_at(&bytes, keep, true)).unwrap();
    let v = info_json(&p);
    assert_eq!(v["complete"], false, "{v}");
    assert_eq!(v["error"], serde_json::Value::Null, "{v}");
    assert_eq!(
        v["missing"],
        serde_json::json!(["the checkpoints reach step 10000, the target is step 30000"])
    );
    let o = chanmix([os("info"), p.as_os_str()]).ok();
    assert!(o.stdout.contains("complete        no"), "{}", o.stdout);
    let o = chanmix([os("replay"), p.as_os_str(), os("--verify")]).ok();
    assert!(
        o.stdout.contains(
            "note: incomplete: the checkpoints reach step 10000, the target is step 30000"
        ),
        "{}",
        o.stdout
    );
    let o = chanmix([os("analyze"), p.as_os_str(), os("--from-step"), os("0")]).ok();
    assert!(
        o.stderr.contains("warning: incomplete recording"),
        "{}",
        o.stderr
    );
}

// ------------------------------------------------------------ finding 5

#[test]
fn edited_identity_records_are_refused_naming_the_fields() {
    let r = reference(STEPS);
    let dir = TmpDir::new("integrity-identity");
    type MetaEdit = Box<dyn Fn(&mut std::collections::BTreeMap<String, String>)>;
    type TomlEdit = Box<dyn Fn(String) -> String>;
    let mut cases: Vec<(String, MetaEdit, TomlEdit)> = Vec::new();
    for (key, value) in [
        ("seed", "2"),
        ("dt", "2e-7"),
        ("dim", "3"),
        ("config_hash", "00000000000000000000000000000000"),
        ("format_version", "99"),
        ("target_steps", "18446744073709551615"),
    ] {
        cases.push((
            key.to_string(),
            Box::new(move |m| {
                m.insert(key.into(), value.into());
            }),
            Box::new(|t| t),
        ));
    }
    cases.push((
        "config_hash".into(),
        Box::new(|_| {}),
        Box::new(|t: String| t.replace("reynolds = 300.0", "reynolds = 301.0")),
    ));
    for (k, (field, meta, toml)) in cases.into_iter().enumerate() {
        let p = dir.join(&format!("id{k}.mcap"));
        rewrite_identity(&r, &p, meta, toml, |_| true);
        let needles = ["identity records disagree", &format!("{field}: ")];
        chanmix([os("info"), p.as_os_str()]).fails(3, &needles);
        all_refuse(&p, 3, &needles);
        let out = dir.join(&format!("out{k}.mcap"));
        let o = within(
            20,
            &[os("resume"), p.as_os_str(), os("-o"), out.as_os_str()],
        )
        .expect("resume returned");
        o.fails(3, &needles);
    }
}

// ------------------------------------------------------------ finding 6

#[test]
fn huge_inner_lengths_are_refused_before_allocating() {
    let r = reference(STEPS);
    let bytes = std::fs::read(&r).unwrap();
    let dir = TmpDir::new("integrity-alloc");
    let recs = records(&bytes);
    let header = &recs[0];
    let attachment = recs.iter().find(|x| x.op == 0x09).unwrap();
    let chunk = recs.iter().find(|x| x.op == OP_CHUNK).unwrap();
    for (name, at) in [
        // The header's profile string.
        ("profile", header.offset as usize + 9),
        // The attachment's name (after log_time, create_time).
        ("attachment", attachment.offset as usize + 9 + 16),
        // A chunk's compression name (after times, size, crc).
        ("compression", chunk.offset as usize + 9 + 28),
    ] {
        for len in [u32::MAX, 1 << 31] {
            let mut b = bytes.clone();
            b[at..at + 4].copy_from_slice(&len.to_le_bytes());
            let p = dir.join(&format!("{name}-{len}.mcap"));
            std::fs::write(&p, &b).unwrap();
            for cmd in ["info", "analyze"] {
                let o = limited(&["--as=2000000000"], &[os(cmd), p.as_os_str()]);
                // info shows what is readable (exit 0, the damage named);
                // the others refuse. None may abort on an allocation.
                let ok = match o.code {
                    Some(0) => cmd == "info" && o.stdout.contains(&format!("claims {len} bytes")),
                    Some(2 | 3) => o.stderr.contains(&format!("claims {len} bytes")),
                    _ => false,
                };
                assert!(ok, "{cmd} on {name} length {len}: {o:#?}");
                assert!(!o.stderr.contains("memory allocation"), "{o:#?}");
            }
        }
    }
}

// ------------------------------------------------------------ finding 7

#[test]
fn inputs_that_would_hang_or_exhaust_are_refused_up_front() {
    let r = reference(STEPS);
    let dir = TmpDir::new("integrity-limits");
    for (set, needle) in [
        ("numerics.dt=1e-25", "numerics.dt = 1e-25"),
        ("turbulence.reynolds=1e308", "turbulence.reynolds = 1e308"),
    ] {
        within(10, &[os("run"), os("--quiet"), os("--set"), os(set)])
            .expect("refused at once")
            .fails(2, &[needle]);
    }
    within(
        10,
        &[
            os("run"),
            os("--quiet"),
            os("--set"),
            os("domain.lx=1"),
            os("--set"),
            os("domain.ly=1"),
        ],
    )
    .expect("refused at once")
    .fails(2, &["GB", "--force"]);
    let out = dir.join("x.mcap");
    within(
        10,
        &[
            os("resume"),
            r.as_os_str(),
            os("--until-step"),
            os("18446744073709551615"),
            os("-o"),
            out.as_os_str(),
        ],
    )
    .expect("refused at once")
    .fails(2, &["--until-step"]);
    // A /slices message claiming step 17,000,000 (header and payload) does
    // not move the target of a resume: targets come from checkpoints.
    let bad = dir.join("far.mcap");
    rewrite_identity(
        &r,
        &bad,
        |_| {},
        |t| t,
        |m| {
            if m.topic == "/slices" && step_of(m) == 29_000 {
                let mut s: SlicesMsg = decode(&m.data).unwrap();
                s.step = 17_000_000;
                m.data = encode(&s);
            }
            true
        },
    );
    let out = dir.join("extended.mcap");
    let o = within(
        60,
        &[
            os("resume"),
            bad.as_os_str(),
            os("--extend"),
            os("0.0001"),
            os("--quiet"),
            os("-o"),
            out.as_os_str(),
        ],
    )
    .expect("resume returned");
    if o.code == Some(0) {
        let v = info_json(&out);
        assert_eq!(v["meta"]["target_steps"], "31000", "{v}");
    } else {
        assert!(matches!(o.code, Some(2 | 3)), "{o:#?}");
    }
}

// ------------------------------------------------------------ finding 8

#[test]
fn rough_edges_are_clean_errors() {
    let r = reference(STEPS);
    let dir = TmpDir::new("integrity-edges");
    // A FIFO without a writer would block in open().
    let fifo = dir.join("pipe.mcap");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    within(10, &[os("info"), fifo.as_os_str()])
        .expect("info returned")
        .fails(2, &["FIFO"]);
    chanmix([os("info"), dir.0.as_os_str()]).fails(2, &["a directory"]);
    // Each cause said once.
    let o = chanmix(["run", "--config", "missing.toml"]).fails(2, &["missing.toml"]);
    assert_eq!(o.stderr.matches("(os error 2)").count(), 1, "{}", o.stderr);
    // A long number in exponent form.
    let o =
        chanmix(["run", "--set", "material.radius=1e300"]).fails(2, &["material.radius = 1e300"]);
    assert!(!o.stderr.contains("000000000000"), "{}", o.stderr);
    // A negative count is a range error.
    chanmix(["run", "--steps", "-5"]).fails(2, &["-5", "must be a whole number >= 0"]);
    // Nothing recoverable is an error, and leaves no file.
    let bytes = std::fs::read(&r).unwrap();
    let first = records(&bytes)
        .into_iter()
        .find(|x| x.op == OP_CHUNK)
        .unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..first.end() as usize - 10]).unwrap();
    let out = dir.join("nothing.mcap");
    chanmix([os("recover"), cut.as_os_str(), os("-o"), out.as_os_str()])
        .fails(3, &["nothing recoverable"]);
    assert!(!out.exists() && !partial_of(&out).exists());
    // --sample-every is for re-simulation: said, not ignored.
    chanmix([
        os("analyze"),
        r.as_os_str(),
        os("--from-step"),
        os("0"),
        os("--sample-every"),
        os("10"),
    ])
    .fails(2, &["--sample-every = 10", "re-simulation only"]);
    // A file size limit: a clean error, never a kill by SIGXFSZ; what
    // failed leaves nothing useless behind, what ran is kept resumable.
    let fsize = "--fsize=150000";
    let o = limited(
        &[fsize],
        &[os("recover"), r.as_os_str(), os("-o"), out.as_os_str()],
    );
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(o.stderr.contains("File too large"), "{o:#?}");
    assert!(!out.exists() && !partial_of(&out).exists());
    let y = dir.join("y.mcap");
    let o = limited(
        &[fsize],
        &[
            os("resume"),
            r.as_os_str(),
            os("--from-step"),
            os("20000"),
            os("--quiet"),
            os("-o"),
            y.as_os_str(),
        ],
    );
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        !y.exists() && !partial_of(&y).exists(),
        "resume left files behind"
    );
    let z = dir.join("z.mcap");
    let s = STEPS.to_string();
    let o = limited(
        &[fsize],
        &[
            os("record"),
            os("--steps"),
            os(&s),
            os("--quiet"),
            os("-o"),
            z.as_os_str(),
        ],
    );
    assert_eq!(o.code, Some(1), "{o:#?}");
    assert!(
        o.stderr.contains("File too large") && o.stderr.contains("kept"),
        "{o:#?}"
    );
    chanmix([os("resume"), partial_of(&z).as_os_str(), os("--quiet")]).ok();
    assert_same_messages(&r, &z);
    // SIGXFSZ itself, at a random moment, changes nothing.
    let w = dir.join("w.mcap");
    let mut child = Command::new(bin())
        .args(["record", "--steps", &s, "--quiet", "-o"])
        .arg(&w)
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(150));
    // SAFETY: kill(2) on our child.
    unsafe { libc::kill(child.id() as i32, libc::SIGXFSZ) };
    assert!(child.wait().unwrap().success());
    assert_eq!(std::fs::read(&w).unwrap(), std::fs::read(&r).unwrap());
}

// ------------------------------------------------- issue 21, part A
//
// `replay --verify` checks every message in the file, or says what it did
// not check; every reader refuses what verify would not vouch for.

/// Writes `msgs` as a recording with the identity records of `like`
/// (every CRC valid, as a re-encoding by another tool would be).
fn write_messages(like: &Path, dst: &Path, msgs: impl IntoIterator<Item = Msg>) {
    let (meta, toml) = identity(like);
    let file = std::fs::File::create(dst).unwrap();
    let mut rec = chanmix::record::writer::Recorder::create(
        chanmix::record::writer::SyncFile::new(file),
        &chanmix::record::writer::RunMeta { fields: meta },
        &toml,
    )
    .unwrap();
    for m in msgs {
        rec.write(&chanmix::record::observer::Message {
            topic: topic_of(&m.topic),
            step: step_of(&m),
            log_time: m.log_time,
            data: m.data.clone(),
        })
        .unwrap();
    }
    rec.finish().unwrap();
}

/// A quick-2d run of `STEPS` steps stopped on request at step `at` (a
/// `/stop` there): its `.partial`, recorded through the library.
fn stopped_at(dir: &TmpDir, at: u64) -> std::path::PathBuf {
    use chanmix::lifecycle::{RecordOptions, Recording, StopReason};
    let cfg = chanmix::config::RunConfig::preset("quick-2d", &[]).unwrap();
    cfg.validate(false).unwrap();
    let out = dir.join("stopped.mcap");
    let mut rec = Recording::create(&out, &cfg, STEPS, RecordOptions::default()).unwrap();
    rec.run_until(at, &mut |_| {}).unwrap();
    let s = rec.suspend(StopReason::Requested).unwrap();
    assert_eq!(s.step, at);
    s.partial
}

/// `info --format json`'s `error`, which must name `needle` (and the
/// file must not be complete).
fn info_refuses(p: &Path, needle: &str) {
    let v = info_json(p);
    assert_eq!(v["complete"], false, "{v}");
    let e = v["error"].as_str().unwrap_or_default();
    assert!(e.contains(needle), "info's error lacks {needle:?}: {v}");
}

// ------------------------------------------------------------ F01

#[test]
fn f01_steps_before_the_first_checkpoint_are_refused_as_unverifiable() {
    let r = reference(STEPS);
    let dir = TmpDir::new("i21-f01");
    // The step-0 checkpoint dropped, a frame and a /slices count changed
    // before the next one (every invariant kept).
    let no_ck0 = dir.join("no-ck0.mcap");
    rewrite(
        &r,
        &no_ck0,
        |m| {
            let step = step_of(m);
            if m.topic == "/checkpoint" && step == 0 {
                return false;
            }
            if m.topic == "/slices" && step == 3_000 {
                let mut s: SlicesMsg = decode(&m.data).unwrap();
                s.counts1[100] += 40;
                m.data = encode(&s);
            }
            if m.topic == "/particles" && step == 5_000 {
                let mut p: ParticlesMsg = decode(&m.data).unwrap();
                p.pos[0] *= 1.001;
                m.data = encode(&p);
            }
            true
        },
        |_| false,
    );
    // All of step 0 dropped: the recording starts at step 1000.
    let no_step0 = dir.join("no-step0.mcap");
    rewrite(&r, &no_step0, |m| step_of(m) > 0, |_| false);
    for p in [&no_ck0, &no_step0] {
        let needles = ["before any checkpoint", "checkpoint at step 0"];
        info_refuses(p, needles[0]);
        chanmix([os("replay"), p.as_os_str(), os("--verify")]).fails(3, &needles);
        chanmix([os("analyze"), p.as_os_str(), os("--from-step"), os("0")]).fails(3, &needles);
    }
    // Named with the first step that no checkpoint before it covers.
    chanmix([os("replay"), no_step0.as_os_str(), os("--verify")]).fails(
        3,
        &["at step 1000:", "steps from 0 up to its first checkpoint"],
    );
}

// ------------------------------------------------------------ F02

#[test]
fn f02_nothing_may_follow_a_stop() {
    let r = reference(STEPS);
    let dir = TmpDir::new("i21-f02");
    let partial = stopped_at(&dir, 15_000);
    // Messages of the uninterrupted run appended after the stop, one
    // /slices count changed.
    let mut msgs = messages(&partial);
    assert_eq!(msgs.last().unwrap().topic, "/stop");
    for mut m in stream(&r) {
        let step = step_of(&m);
        if step <= 15_000 || step > 25_000 {
            continue;
        }
        if m.topic == "/slices" && step == 16_000 {
            let mut s: SlicesMsg = decode(&m.data).unwrap();
            s.counts1[100] += 50;
            m.data = encode(&s);
        }
        msgs.push(m);
    }
    let forged = dir.join("forged.mcap.partial");
    write_messages(&partial, &forged, msgs);
    let needles = ["after the /stop", "nothing may follow it"];
    info_refuses(&forged, needles[0]);
    chanmix([os("replay"), forged.as_os_str(), os("--verify")]).fails(3, &needles);
    chanmix([
        os("analyze"),
        forged.as_os_str(),
        os("--from-step"),
        os("0"),
    ])
    .fails(3, &needles);
    let rec = dir.join("rec.mcap");
    let o = chanmix([os("recover"), forged.as_os_str(), os("-o"), rec.as_os_str()]).ok();
    assert!(
        o.stdout.contains("dropped everything from byte"),
        "{}",
        o.stdout
    );
    assert!(o.stdout.contains(needles[0]), "{}", o.stdout);
    assert!(!o.stdout.contains("intact"), "{}", o.stdout);
    assert_eq!(step_of(messages(&rec).last().unwrap()), 15_000);
    // resume continues from the stop, says what it left out, and carries
    // nothing appended: the result is the uninterrupted run.
    let out = dir.join("resumed.mcap");
    let o = chanmix([
        os("resume"),
        forged.as_os_str(),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ])
    .ok();
    assert!(
        o.stderr.contains("nothing from there on is copied"),
        "{}",
        o.stderr
    );
    assert!(o.stderr.contains("from step 15000"), "{}", o.stderr);
    assert_same_messages(&r, &out);
    // A stop inserted into a complete recording: the same.
    let stop = messages(&partial).pop().unwrap();
    let mut with_stop = Vec::new();
    for m in stream(&r) {
        let after = step_of(&m) > 15_000;
        if after && with_stop.last().is_some_and(|l: &Msg| step_of(l) <= 15_000) {
            with_stop.push(stop.clone());
        }
        with_stop.push(m);
    }
    let inserted = dir.join("inserted.mcap");
    write_messages(&r, &inserted, with_stop);
    info_refuses(&inserted, needles[0]);
    chanmix([os("replay"), inserted.as_os_str(), os("--verify")]).fails(3, &needles);
}

// ------------------------------------------------------------ F03

#[test]
fn f03_a_stops_state_is_hashed_wherever_it_is_read() {
    use chanmix::record::wire::StopMsg;
    let dir = TmpDir::new("i21-f03");
    let partial = stopped_at(&dir, 15_000);
    let forged = dir.join("forged.mcap.partial");
    rewrite(
        &partial,
        &forged,
        |m| {
            if m.topic == "/stop" {
                let mut s: StopMsg = decode(&m.data).unwrap();
                s.checkpoint.tracer_vel[0] = -3.97e307;
                m.data = encode(&s);
            }
            true
        },
        |_| false,
    );
    let needles = ["/stop at step 15000", "the state is damaged", "hashes to"];
    info_refuses(&forged, needles[1]);
    chanmix([os("replay"), forged.as_os_str(), os("--verify")]).fails(3, &needles);
    // resume continues from the last intact resume point, and says why.
    let out = dir.join("out.mcap");
    let o = chanmix([
        os("resume"),
        forged.as_os_str(),
        os("--quiet"),
        os("-o"),
        out.as_os_str(),
    ])
    .ok();
    for n in needles
        .iter()
        .chain(&["nothing from there on is copied", "from step 10000"])
    {
        assert!(o.stderr.contains(n), "{n}: {}", o.stderr);
    }
    assert_same_messages(&reference(STEPS), &out);
    // The genuine stop verifies, its state included.
    let o = chanmix([os("replay"), partial.as_os_str(), os("--verify")]).ok();
    assert!(
        o.stdout.contains("stopped early at step 15000"),
        "{}",
        o.stdout
    );
}

// ------------------------------------------------------------ F17

#[test]
fn f17_complete_includes_every_messages_invariants() {
    use chanmix::record::wire::{CheckpointMsg, TracersMsg};
    let r = reference(STEPS);
    let dir = TmpDir::new("i21-f17");
    type Edit = Box<dyn Fn(&mut Msg)>;
    let cases: Vec<(&str, u64, Edit, &str)> = vec![
        (
            "/particles",
            5_000,
            Box::new(|m: &mut Msg| {
                let mut p: ParticlesMsg = decode(&m.data).unwrap();
                p.pos.pop();
                m.data = encode(&p);
            }),
            "pos has",
        ),
        (
            "/particles",
            5_000,
            Box::new(|m: &mut Msg| {
                let mut p: ParticlesMsg = decode(&m.data).unwrap();
                p.species[3] = 7;
                m.data = encode(&p);
            }),
            "species[3] = 7, must be 1 or 2",
        ),
        (
            "/slices",
            5_000,
            Box::new(|m: &mut Msg| {
                let mut s: SlicesMsg = decode(&m.data).unwrap();
                s.counts1.pop();
                m.data = encode(&s);
            }),
            "counts1 has 799 entries, expected 800",
        ),
        (
            "/tracers",
            10_000,
            Box::new(|m: &mut Msg| {
                let mut t: TracersMsg = decode(&m.data).unwrap();
                t.chi[0] = f64::NAN;
                m.data = encode(&t);
            }),
            "chi[0] = NaN is not finite",
        ),
        (
            "/checkpoint",
            20_000,
            Box::new(|m: &mut Msg| {
                let mut c: CheckpointMsg = decode(&m.data).unwrap();
                c.tracer_chi[1] = f64::INFINITY;
                m.data = encode(&c);
            }),
            "tracer_chi[1] = inf is not finite",
        ),
    ];
    for (k, (topic, step, edit, needle)) in cases.iter().enumerate() {
        let bad = dir.join(&format!("bad{k}.mcap"));
        rewrite(
            &r,
            &bad,
            |m| {
                if m.topic == *topic && step_of(m) == *step {
                    edit(m);
                }
                true
            },
            |_| false,
        );
        let at = format!("{topic} at step {step}");
        info_refuses(&bad, needle);
        info_refuses(&bad, &at);
        // The study's view of a point comes from the same scan.
        let s = chanmix::record::scan(&bad).unwrap();
        assert!(!s.complete && s.missing[0].contains(needle), "{s:?}");
        chanmix([os("analyze"), bad.as_os_str(), os("--from-step"), os("0")])
            .fails(3, &[&at, needle]);
    }
}

// ------------------------------------------------------------ F16

/// A `/particles` payload whose `pos` is `n` msgpack zeros (one byte each,
/// eight once decoded as f64), the rest as recorded.
fn pos_of_zeros(data: &[u8], n: usize) -> Vec<u8> {
    use serde::ser::{SerializeSeq, Serializer};
    struct Zeros(usize);
    impl serde::Serialize for Zeros {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            let mut q = s.serialize_seq(Some(self.0))?;
            for _ in 0..self.0 {
                q.serialize_element(&0u8)?;
            }
            q.end()
        }
    }
    #[derive(serde::Serialize)]
    struct Bomb<'a> {
        step: u64,
        time: f64,
        id: &'a [u64],
        species: &'a [u8],
        tracer: &'a [u32],
        pos: Zeros,
        vel: &'a [f64],
        entry_step: &'a [u64],
        entry_pos: &'a [f64],
        reflections: &'a [u32],
    }
    let p: ParticlesMsg = decode(data).unwrap();
    rmp_serde::to_vec_named(&Bomb {
        step: p.step,
        time: p.time,
        id: &p.id,
        species: &p.species,
        tracer: &p.tracer,
        pos: Zeros(n),
        vel: &p.vel,
        entry_step: &p.entry_step,
        entry_pos: &p.entry_pos,
        reflections: &p.reflections,
    })
    .unwrap()
}

#[test]
fn f16_decoded_arrays_are_bounded_by_the_channels_invariants() {
    let r = reference(STEPS);
    let dir = TmpDir::new("i21-f16");
    let bomb = |n: usize, name: &str| {
        let p = dir.join(name);
        rewrite(
            &r,
            &p,
            |m| {
                if m.topic == "/particles" && step_of(m) == 5_000 {
                    m.data = pos_of_zeros(&m.data, n);
                }
                true
            },
            |_| false,
        );
        p
    };
    // 2.5e8 zeros: a few hundred kB on disk, 2 GB once decoded.
    let big = bomb(250_000_000, "bomb.mcap");
    assert!(std::fs::metadata(&big).unwrap().len() < 2_000_000);
    let rec = dir.join("rec.mcap");
    let xyz = dir.join("xyz");
    for args in [
        vec![os("info"), big.as_os_str()],
        vec![os("replay"), big.as_os_str(), os("--verify")],
        vec![os("analyze"), big.as_os_str(), os("--from-step"), os("0")],
        vec![os("recover"), big.as_os_str(), os("-o"), rec.as_os_str()],
        vec![
            os("export"),
            big.as_os_str(),
            os("--format"),
            os("xyz"),
            os("-o"),
            xyz.as_os_str(),
        ],
    ] {
        let o = limited(&["--as=2000000000"], &args);
        let cmd = args[0].to_str().unwrap();
        let out = format!("{}{}", o.stdout, o.stderr);
        let ok = match o.code {
            Some(0) => matches!(cmd, "info" | "recover"),
            Some(3) => true,
            _ => false,
        };
        assert!(ok, "{cmd}: {o:#?}");
        assert!(!out.contains("memory allocation"), "{cmd}: {o:#?}");
        assert!(
            out.contains("the limit for a decompressed chunk"),
            "{cmd}: {o:#?}"
        );
    }
    assert_eq!(info_json(&big)["complete"], false);
    // An array just longer than the channel allows, in a chunk of a size
    // the recording may have: refused at its header, before decoding.
    let cfg = chanmix::config::RunConfig::preset("quick-2d", &[]).unwrap();
    let n = 2 * chanmix::record::check::max_particles(&cfg) + 1;
    let long = bomb(n, "long.mcap");
    let needles = ["/particles at step 5000", "refused before decoding"];
    info_refuses(&long, needles[1]);
    chanmix([os("analyze"), long.as_os_str(), os("--from-step"), os("0")]).fails(3, &needles);
    // verify names the difference without decoding the forged array.
    chanmix([os("replay"), long.as_os_str(), os("--verify")]).fails(
        4,
        &[
            "MISMATCH at step 5000",
            &format!("holds an array of {n} entries"),
        ],
    );
}

// ------------------------------------------------------------ F04

#[test]
fn f04_analysis_refuses_a_range_made_with_two_configurations() {
    let r = reference(STEPS);
    let dir = TmpDir::new("i21-f04");
    let forced = dir.join("forced.mcap");
    chanmix([
        os("resume"),
        r.as_os_str(),
        os("--from-step"),
        os("10000"),
        os("--set"),
        os("turbulence.reynolds=350"),
        os("--force"),
        os("--quiet"),
        os("-o"),
        forced.as_os_str(),
    ])
    .ok();
    let analyze = |p: &Path, extra: &[&str]| {
        let mut a = vec![os("analyze"), p.as_os_str(), os("--format"), os("json")];
        a.extend(extra.iter().map(|x| os(x)));
        chanmix(a)
    };
    let json = |o: Run| -> serde_json::Value { serde_json::from_str(&o.ok().stdout).unwrap() };
    analyze(&forced, &["--from-step", "0"]).fails(
        2,
        &[
            "more than one configuration",
            "after step 10000",
            "turbulence.reynolds",
            "--until-step 10000",
            "--from-step 10000",
            "--mixed-configs",
        ],
    );
    // Within one configuration: that configuration's parameters.
    let before = json(analyze(
        &forced,
        &["--from-step", "0", "--until-step", "10000"],
    ));
    assert_eq!(before["reynolds"], 300.0, "{}", before["notes"]);
    let after = json(analyze(&forced, &["--from-step", "10000"]));
    assert_eq!(after["reynolds"], 350.0);
    let base = json(analyze(&r, &["--from-step", "0", "--until-step", "10000"]));
    assert_eq!(before["mean_velocity"], base["mean_velocity"]);
    assert_eq!(before["taylor_diffusivity"], base["taylor_diffusivity"]);
    // Asked for: analysed across, and said so.
    let mixed = json(analyze(&forced, &["--from-step", "0", "--mixed-configs"]));
    let notes = mixed["notes"].to_string();
    assert!(
        notes.contains("--mixed-configs") && notes.contains("after step 10000"),
        "{notes}"
    );
    // A force at the target step relabels nothing.
    let relabelled = dir.join("relabelled.mcap");
    chanmix([
        os("resume"),
        r.as_os_str(),
        os("--from-step"),
        os("30000"),
        os("--set"),
        os("turbulence.reynolds=350"),
        os("--force"),
        os("--quiet"),
        os("-o"),
        relabelled.as_os_str(),
    ])
    .ok();
    let v = json(analyze(&relabelled, &["--from-step", "0"]));
    assert_eq!(v["reynolds"], 300.0);
    assert!(
        v["notes"].to_string().contains("earlier configuration"),
        "{}",
        v["notes"]
    );
}
