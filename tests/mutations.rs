//! The mutation campaign: the suite attacks the tool the way a fuzzing
//! campaign did. Seeded mutants of a small 2D and a small 3D recording —
//! byte flips, overwrites, truncations, insertions, deletions, zeroed
//! ranges, duplicated, swapped and dropped records, zeroed CRC fields,
//! lengths set to boundary values, and re-encodings with every CRC valid but
//! a message field changed (by our own writer and by the Python `mcap`
//! writer) — each given, in-process, to what `info`, `replay --verify`,
//! `analyze` and `recover` run. Asserted: no panic, no hang (a watchdog
//! aborts a case after 30 s of CPU or 10 min of wall time), memory under a cap (RLIMIT_AS of this test
//! process), no mutant whose data section differs from the original accepted
//! as intact by verification or analysis, and `recover` never keeping
//! damaged content without saying what it dropped. The campaign's table is
//! printed (`cargo test --profile ci --test mutations -- --nocapture`); the
//! 2D and the 3D campaigns are two tests, which the harness runs side by side.

#[path = "common/python.rs"]
mod python;
#[path = "common/rec.rs"]
mod rec;

use chanmix::analysis::{analyze, Options};
use chanmix::config::RunConfig;
use chanmix::lifecycle::{RecordOptions, Recording};
use chanmix::record::observer::Message;
use chanmix::record::wire::{
    decode, encode, CheckpointMsg, DiagnosticsMsg, ParticlesMsg, SlicesMsg, TracersMsg,
};
use chanmix::record::writer::{Recorder, RunMeta, SyncFile};
use chanmix::record::{recover::recover, scan};
use rec::*;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Byte-level mutants per base recording.
const BYTE_MUTANTS: usize = 1000;
/// Re-encoded mutants (our writer) per base recording.
const REENCODED: usize = 60;
/// Re-encoded mutants (the Python writer) per base recording.
const PYTHON: usize = 12;
/// CPU seconds (of this whole process) a case may use before the watchdog
/// aborts the campaign as hung in a loop. CPU time, not wall time: on a
/// loaded machine a case that takes 1 s of CPU can take 30 s of wall time,
/// and a wall-time limit then fails at random (it did once, under three
/// test suites and a build on 2 cores); a loop spins the CPU whatever the load.
const CASE_LIMIT: u64 = 30;
/// Wall seconds a case may take (a case blocked without using the CPU).
const CASE_WALL_LIMIT: u64 = 600;
/// The address-space cap of this process [bytes].
const MEMORY_CAP: u64 = 4 << 30;

struct Base {
    name: &'static str,
    path: PathBuf,
    bytes: Vec<u8>,
    /// End of the data end record: the data section and its CRC.
    data_end: usize,
    messages: Vec<Msg>,
}

fn base(dir: &Path, name: &'static str, preset: &str, set: &[&str], steps: u64) -> Base {
    let o: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let cfg = RunConfig::preset(preset, &o).unwrap();
    cfg.validate(false).unwrap();
    let path = dir.join(format!("{name}.mcap"));
    let opts = RecordOptions {
        overwrite: true,
        ..Default::default()
    };
    let mut r = Recording::create(&path, &cfg, steps, opts).unwrap();
    r.run(&mut |_| {}).unwrap();
    r.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let (de, _) = data_end_and_footer(&bytes);
    Base {
        name,
        data_end: de.end() as usize,
        messages: messages(&path),
        path,
        bytes,
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Flip,
    Overwrite,
    Truncate,
    Insert,
    Delete,
    Zero,
    DupRecord,
    SwapRecords,
    DropRecord,
    CrcZero,
    Length,
    Reencoded,
    Python,
}

impl Kind {
    const BYTES: [Kind; 11] = [
        Kind::Flip,
        Kind::Overwrite,
        Kind::Truncate,
        Kind::Insert,
        Kind::Delete,
        Kind::Zero,
        Kind::DupRecord,
        Kind::SwapRecords,
        Kind::DropRecord,
        Kind::CrcZero,
        Kind::Length,
    ];
    /// A valid recording with other content: only re-simulation can tell.
    fn valid_file(self) -> bool {
        matches!(self, Kind::Reencoded | Kind::Python)
    }
}

/// Byte offsets of length fields: each record's length, and inside the
/// records the string and byte-array lengths the format has.
fn length_fields(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for r in records(b) {
        let o = r.offset as usize;
        out.push((o + 1, 8));
        match r.op {
            0x01 => out.push((o + 9, 4)),
            0x06 => {
                out.push((o + 9 + 28, 4));
                let clen = u32::from_le_bytes(b[o + 37..o + 41].try_into().unwrap()) as usize;
                out.push((o + 41 + clen, 8));
            }
            0x09 => out.push((o + 9 + 16, 4)),
            0x0c => out.push((o + 9, 4)),
            _ => {}
        }
    }
    out
}

/// Offsets of the CRC fields: chunks, attachment, data end, footer.
fn crc_fields(b: &[u8]) -> Vec<usize> {
    records(b)
        .into_iter()
        .filter_map(|r| {
            let o = r.offset as usize;
            match r.op {
                0x06 => Some(o + 9 + 24),
                0x09 => Some(r.end() as usize - 4),
                0x0f => Some(o + 9),
                0x02 => Some(o + 9 + 16),
                _ => None,
            }
        })
        .collect()
}

fn mutate_bytes(b: &[u8], kind: Kind, g: &mut Rng) -> Vec<u8> {
    let mut m = b.to_vec();
    let n = b.len() as u64;
    let at = g.below(n) as usize;
    let span = |g: &mut Rng, max: u64| 1 + g.below(max) as usize;
    match kind {
        Kind::Flip => {
            for _ in 0..span(g, 4) {
                let p = g.below(n) as usize;
                m[p] ^= 1 << g.below(8);
            }
        }
        Kind::Overwrite => {
            let end = (at + span(g, 16)).min(b.len());
            for x in &mut m[at..end] {
                *x = g.next_u64() as u8;
            }
        }
        Kind::Truncate => m.truncate(at),
        Kind::Insert => {
            let k = span(g, 64);
            let ins: Vec<u8> = (0..k).map(|_| g.next_u64() as u8).collect();
            m.splice(at..at, ins);
        }
        Kind::Delete => {
            let end = (at + span(g, 64)).min(m.len());
            m.drain(at..end);
        }
        Kind::Zero => {
            let end = (at + span(g, 256)).min(m.len());
            m[at..end].fill(0);
        }
        Kind::DupRecord | Kind::SwapRecords | Kind::DropRecord => {
            let recs = records(b);
            // Records between the header and the footer.
            let k = 1 + g.below(recs.len() as u64 - 2) as usize;
            let (r, next) = (&recs[k], &recs[k + 1]);
            let (s, e) = (r.offset as usize, r.end() as usize);
            match kind {
                Kind::DupRecord => {
                    m.splice(e..e, b[s..e].to_vec());
                }
                Kind::DropRecord => {
                    m.drain(s..e);
                }
                _ => {
                    let (s2, e2) = (next.offset as usize, next.end() as usize);
                    let mut swapped = b[s2..e2].to_vec();
                    swapped.extend_from_slice(&b[s..e]);
                    m.splice(s..e2, swapped);
                }
            }
        }
        Kind::CrcZero => {
            let f = crc_fields(b);
            let p = f[g.below(f.len() as u64) as usize];
            m[p..p + 4].fill(0);
        }
        Kind::Length => {
            let f = length_fields(b);
            let (p, w) = f[g.below(f.len() as u64) as usize];
            let vals = [0u64, 1, 1 << 31, (1 << 32) - 1, 1 << 63];
            let v = vals[g.below(vals.len() as u64) as usize];
            m[p..p + w].copy_from_slice(&v.to_le_bytes()[..w]);
        }
        Kind::Reencoded | Kind::Python => unreachable!(),
    }
    m
}

/// A re-encoding by our own writer (every CRC valid) with one message's
/// field changed, duplicated, dropped or moved.
fn reencode(base: &Base, dst: &Path, g: &mut Rng) -> String {
    let (meta, toml) = identity(&base.path);
    let file = std::fs::File::create(dst).unwrap();
    let mut rec = Recorder::create(SyncFile::new(file), &RunMeta { fields: meta }, &toml).unwrap();
    let k = g.below(base.messages.len() as u64) as usize;
    let op = g.below(9);
    let mut out: Vec<Msg> = base.messages.clone();
    let t = out[k].topic.clone();
    let step = step_of(&out[k]);
    let what = match op {
        0 => {
            out.insert(k, out[k].clone());
            format!("{t} at step {step} duplicated")
        }
        1 => {
            out.remove(k);
            format!("{t} at step {step} dropped")
        }
        2 if k + 1 < out.len() => {
            out.swap(k, k + 1);
            format!("{t} at step {step} moved after the next message")
        }
        _ => {
            let f = field_edit(&mut out[k], op, g);
            format!("{t} at step {step}: {f}")
        }
    };
    for m in &out {
        rec.write(&Message {
            topic: topic_of(&m.topic),
            step: step_of(m),
            log_time: m.log_time,
            data: m.data.clone(),
        })
        .unwrap();
    }
    rec.finish().unwrap();
    what
}

/// Changes one field of a message's payload.
fn field_edit(m: &mut Msg, op: u64, g: &mut Rng) -> String {
    let i = |g: &mut Rng, n: usize| g.below(n.max(1) as u64) as usize;
    let desc;
    match m.topic.as_str() {
        "/particles" => {
            let mut p: ParticlesMsg = decode(&m.data).unwrap();
            let n = p.id.len();
            desc = match op % 6 {
                0 => {
                    p.pos.pop();
                    "pos shortened".to_string()
                }
                1 => {
                    p.species[i(g, n)] = 3;
                    "a species 3".into()
                }
                2 => {
                    let j = i(g, p.vel.len());
                    p.vel[j] = f64::NAN;
                    "a NaN velocity".into()
                }
                3 => {
                    p.time *= 1.5;
                    "time".into()
                }
                4 => {
                    let j = i(g, p.pos.len());
                    p.pos[j] *= 1.0 + 1e-9;
                    "a position, plausibly".into()
                }
                _ => {
                    p.step += 1;
                    "step".into()
                }
            };
            m.data = encode(&p);
        }
        "/slices" => {
            let mut s: SlicesMsg = decode(&m.data).unwrap();
            desc = match op % 4 {
                0 => {
                    s.counts2.truncate(s.counts2.len() / 2);
                    "counts2 halved".to_string()
                }
                1 => {
                    s.samples += 1000;
                    "samples".into()
                }
                2 => {
                    s.grid[0] += 1;
                    "grid".into()
                }
                _ => {
                    let k = i(g, s.counts1.len());
                    s.counts1[k] += 1;
                    "a count, plausibly".into()
                }
            };
            m.data = encode(&s);
        }
        "/diagnostics" => {
            let mut d: DiagnosticsMsg = decode(&m.data).unwrap();
            d.kinetic_energy = if op.is_multiple_of(2) {
                f64::INFINITY
            } else {
                d.kinetic_energy * 1.01
            };
            desc = "kinetic_energy".into();
            m.data = encode(&d);
        }
        "/tracers" => {
            let mut t: TracersMsg = decode(&m.data).unwrap();
            t.chi.pop();
            desc = "chi shortened".into();
            m.data = encode(&t);
        }
        _ => {
            let mut c: CheckpointMsg = decode(&m.data).unwrap();
            desc = match op % 3 {
                0 => {
                    c.next_id = 0;
                    "next_id".to_string()
                }
                1 => {
                    c.config_hash = "0".repeat(32);
                    "config_hash".into()
                }
                _ => {
                    c.inflow_debt += 0.25;
                    "inflow_debt (state hash kept)".into()
                }
            };
            m.data = encode(&c);
        }
    }
    desc
}

/// What the four commands made of a mutant.
#[derive(Default)]
struct Outcome {
    panicked: Vec<&'static str>,
    /// `info`: the scan read it and found it complete.
    info_complete: bool,
    /// `replay --verify` accepted it as intact (no mismatch, nothing missing).
    verify_intact: bool,
    /// `analyze` accepted it as intact (no note that it is incomplete).
    analyze_intact: bool,
    /// `recover` kept something: (dropped or summary damage said, kept messages).
    recovered: Option<(bool, Vec<Msg>)>,
}

fn attack(p: &Path, out: &Path) -> Outcome {
    let mut o = Outcome::default();
    match catch_unwind(|| scan(p)) {
        Ok(Ok(s)) => o.info_complete = s.complete,
        Ok(Err(_)) => {}
        Err(_) => o.panicked.push("info"),
    }
    match catch_unwind(|| chanmix::replay::verify(p, |_| {})) {
        Ok(Ok(r)) => o.verify_intact = r.mismatch.is_none() && r.missing.is_empty(),
        Ok(Err(_)) => {}
        Err(_) => o.panicked.push("replay --verify"),
    }
    let opts = Options {
        from_step: Some(0),
        ..Default::default()
    };
    match catch_unwind(|| analyze(p, &opts)) {
        Ok(Ok(r)) => {
            o.analyze_intact = !r
                .notes
                .iter()
                .any(|n| n.starts_with("incomplete recording"))
        }
        Ok(Err(_)) => {}
        Err(_) => o.panicked.push("analyze"),
    }
    match catch_unwind(AssertUnwindSafe(|| recover(p, out, true))) {
        Ok(Ok(r)) => {
            let said = r.dropped.is_some() || r.summary_damage.is_some();
            let clean = scan(out).map(|s| s.error.is_none()).unwrap_or(false);
            if !clean {
                o.panicked.push("recover wrote a damaged file");
            }
            o.recovered = Some((said, messages(out)));
        }
        Ok(Err(_)) => {}
        Err(_) => o.panicked.push("recover"),
    }
    o
}

#[derive(Default)]
struct Row {
    tried: usize,
    /// The data section unchanged (a change in the summary or footer only,
    /// or a re-encoding to the same messages): accepting it is right.
    intact: usize,
    /// Damage that verification and analysis both refused or flagged.
    detected: usize,
    /// Valid recordings with other content: verification caught them,
    /// analysis (which trusts CRC-valid content within its invariants) not.
    verify_only: usize,
    /// Mutants of which `recover` kept an intact prefix (saying what it dropped).
    recovered: usize,
    findings: Vec<String>,
}

/// When a campaign's current case started: wall time [ms] (0: no case
/// running) and this process's CPU time [ms], and which case it is. One per
/// campaign: the 2D and the 3D campaigns run side by side.
#[derive(Default)]
struct Clock {
    wall: AtomicU64,
    cpu: AtomicU64,
    label: std::sync::Mutex<String>,
}

fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_millis() as u64
}

/// The CPU time of this process (all threads) [ms].
fn cpu_ms() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    let r = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    assert_eq!(r, 0, "clock_gettime");
    t.tv_sec as u64 * 1000 + t.tv_nsec as u64 / 1_000_000
}

thread_local! {
    /// Whether this thread is attacking a mutant (its panics are caught and
    /// counted, and their report would only be noise).
    static IN_CASE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Silences the panic report of a thread attacking a mutant, once per
/// process; every other panic (a campaign's failed assertion) is reported
/// as usual. Set once, never restored: the two campaigns run side by side.
fn quiet_cases() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !IN_CASE.get() {
                default(info)
            }
        }));
    });
}

impl Clock {
    fn start(&self, label: String) {
        *self.label.lock().unwrap() = label;
        self.cpu.store(cpu_ms(), Ordering::Relaxed);
        self.wall.store(now_ms(), Ordering::Relaxed);
    }

    fn stop(&self) {
        self.wall.store(0, Ordering::Relaxed);
    }
}

fn watchdog(clock: std::sync::Arc<Clock>) {
    std::thread::spawn(move || loop {
        std::thread::sleep(Duration::from_secs(1));
        let s = clock.wall.load(Ordering::Relaxed);
        if s == 0 {
            continue;
        }
        // The process's CPU: with two campaigns side by side it counts
        // both, which a case of about 1 s of CPU leaves far below the limit.
        let cpu = cpu_ms().saturating_sub(clock.cpu.load(Ordering::Relaxed));
        let wall = now_ms().saturating_sub(s);
        if cpu > CASE_LIMIT * 1000 || wall > CASE_WALL_LIMIT * 1000 {
            // Straight to the process's stderr: the test harness captures
            // eprintln!, and its capture dies with the abort.
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr(),
                "HANG: case {} used {:.1} s of CPU in {:.1} s (limits {CASE_LIMIT} s of CPU, {CASE_WALL_LIMIT} s of wall time)",
                clock.label.lock().unwrap(),
                cpu as f64 / 1e3,
                wall as f64 / 1e3
            );
            std::process::abort();
        }
    });
}

/// The campaign on the small 2D recording.
#[test]
fn mutation_campaign_2d() {
    campaign(0);
}

/// The campaign on the small 3D recording (beside the 2D one: the harness
/// runs the two on the two cores).
#[test]
fn mutation_campaign_3d() {
    campaign(1);
}

fn campaign(which: usize) {
    // SAFETY: setrlimit on this process with a valid struct.
    unsafe {
        let lim = libc::rlimit {
            rlim_cur: MEMORY_CAP,
            rlim_max: MEMORY_CAP,
        };
        assert_eq!(libc::setrlimit(libc::RLIMIT_AS, &lim), 0);
    }
    let shm = Path::new("/dev/shm");
    let root = if shm.is_dir() {
        shm.join(format!("chanmix-mutations-{}-{which}", std::process::id()))
    } else {
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("mutations-{which}"))
    };
    std::fs::remove_dir_all(&root).ok();
    std::fs::create_dir_all(&root).unwrap();
    let t0 = Instant::now();
    let bases = [match which {
        0 => base(
            &root,
            "tiny-2d",
            "quick-2d",
            &[
                "turbulence.reynolds=100",
                "domain.lx=0.0004",
                "domain.ly=0.0002",
                "record.frame_every=100",
                "record.tracer_every=200",
                "record.slice_window=100",
                "record.checkpoint_every=200",
                "record.grid=[8,4]",
            ],
            600,
        ),
        _ => base(
            &root,
            "tiny-3d",
            "paper-3d",
            &[
                "turbulence.reynolds=100",
                "domain.lx=0.0003",
                "domain.ly=0.0002",
                "domain.lz=0.0001",
                "particles.initial=\"filled\"",
                "record.frame_every=100",
                "record.tracer_every=200",
                "record.slice_window=100",
                "record.checkpoint_every=100",
                "record.grid=[4,4,2]",
            ],
            300,
        ),
    }];
    let clock = std::sync::Arc::new(Clock::default());
    watchdog(clock.clone());
    quiet_cases();
    let py = python::venv().join("bin/python");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/reencode.py");
    let mut rows: BTreeMap<Kind, Row> = BTreeMap::new();
    let mut g = Rng(0x6d75_7461_6e74 ^ which as u64); // "mutant"
    let mut total = 0usize;
    for b in &bases {
        let mut cases: Vec<Kind> = (0..BYTE_MUTANTS)
            .map(|k| Kind::BYTES[k % Kind::BYTES.len()])
            .collect();
        cases.extend(std::iter::repeat_n(Kind::Reencoded, REENCODED));
        cases.extend(std::iter::repeat_n(Kind::Python, PYTHON));
        for (k, kind) in cases.into_iter().enumerate() {
            let p = root.join(format!("{}-m.mcap", b.name));
            let what = match kind {
                Kind::Reencoded => reencode(b, &p, &mut g),
                Kind::Python => {
                    let seed = g.next_u64().to_string();
                    let o = std::process::Command::new(&py)
                        .arg(&script)
                        .arg(&b.path)
                        .arg(&p)
                        .arg(&seed)
                        .output()
                        .unwrap();
                    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
                    String::from_utf8_lossy(&o.stdout).trim().to_string()
                }
                _ => {
                    std::fs::write(&p, mutate_bytes(&b.bytes, kind, &mut g)).unwrap();
                    String::new()
                }
            };
            let mutant = std::fs::read(&p).unwrap();
            let case = format!("{} #{k} {kind:?} {what}", b.name);
            clock.start(case.clone());
            let out = root.join(format!("{}-r.mcap", b.name));
            IN_CASE.set(true);
            let o = attack(&p, &out);
            IN_CASE.set(false);
            clock.stop();
            total += 1;
            let data_intact =
                mutant.len() >= b.data_end && mutant[..b.data_end] == b.bytes[..b.data_end];
            // For a re-encoding the bytes differ anyway: intact means the
            // same messages (a field edit that re-encodes to the same bytes).
            let content_same = data_intact
                || (kind.valid_file()
                    && catch_unwind(|| messages(&p)).is_ok_and(|m| m == b.messages)
                    && identity(&p) == identity(&b.path));
            let row = rows.entry(kind).or_default();
            row.tried += 1;
            let mut found = Vec::new();
            for what in &o.panicked {
                found.push(format!("{what} panicked"));
            }
            if !content_same && o.verify_intact {
                found.push("replay --verify accepted it as intact".into());
            }
            if !content_same && o.info_complete && !kind.valid_file() {
                found.push("info called it complete".into());
            }
            if !content_same && o.analyze_intact && !kind.valid_file() {
                found.push("analyze accepted it as intact".into());
            }
            if let Some((said, kept)) = &o.recovered {
                let prefix = kept.len() <= b.messages.len() && kept[..] == b.messages[..kept.len()];
                if !content_same && !said && !kind.valid_file() {
                    found.push("recover kept it without saying what it dropped".into());
                }
                if !kind.valid_file() && !prefix {
                    found.push("recover kept altered messages".into());
                }
                if prefix && !content_same {
                    row.recovered += 1;
                }
            }
            if !found.is_empty() {
                row.findings.push(format!("{case}: {}", found.join("; ")));
            } else if content_same {
                row.intact += 1;
            } else if o.analyze_intact {
                row.verify_only += 1;
            } else {
                row.detected += 1;
            }
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "mutation campaign: {total} mutants of {} in {secs:.1} s",
        bases[0].name
    );
    println!("| mutation | tried | data intact, accepted | damage refused or flagged by verify and analyze | valid re-encoding: verify caught it, analyze read it | recover kept an intact prefix | findings |");
    println!("|---|---|---|---|---|---|---|");
    let mut findings = Vec::new();
    let mut all = Row::default();
    for (kind, row) in &rows {
        println!(
            "| {kind:?} | {} | {} | {} | {} | {} | {} |",
            row.tried,
            row.intact,
            row.detected,
            row.verify_only,
            row.recovered,
            row.findings.len()
        );
        all.tried += row.tried;
        all.intact += row.intact;
        all.detected += row.detected;
        all.verify_only += row.verify_only;
        all.recovered += row.recovered;
        findings.extend(row.findings.iter().cloned());
    }
    println!(
        "| all | {} | {} | {} | {} | {} | {} |",
        all.tried,
        all.intact,
        all.detected,
        all.verify_only,
        all.recovered,
        findings.len()
    );
    std::fs::remove_dir_all(&root).ok();
    assert!(total >= 1000, "only {total} mutants");
    assert!(findings.is_empty(), "findings:\n{}", findings.join("\n"));
}
