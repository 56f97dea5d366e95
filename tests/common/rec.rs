//! Helpers of the recording tests (tests/e2e/, faults.rs, mutations.rs, slurm.rs):
//! running the binary, temporary directories, streaming comparison of two
//! recordings, rewriting a recording through a `Recorder`, and walking the
//! top-level records of a file. Included with
//! `#[path = "common/rec.rs"] mod rec;` (`../common/rec.rs` from tests/e2e/).
#![allow(dead_code)]

use chanmix::record::observer::Message;
use chanmix::record::reader::{Event, Reader};
use chanmix::record::wire::Topic;
use chanmix::record::writer::{Recorder, RunMeta};
use std::collections::BTreeMap;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The binary under test: this build's, or `CHANMIX_TEST_BIN` (to show
/// that a test fails on an older build, e.g. the one before a fix).
pub fn bin() -> PathBuf {
    std::env::var_os("CHANMIX_TEST_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_BIN_EXE_chanmix")))
}

/// Root of this process's temporary directories (stale roots of dead
/// processes are removed on first use).
fn root() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        let base = Path::new(env!("CARGO_TARGET_TMPDIR")).join("rec-tests");
        std::fs::create_dir_all(&base).unwrap();
        for e in std::fs::read_dir(&base).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if let Some(pid) = name.rsplit('-').next().and_then(|p| p.parse::<u32>().ok()) {
                if !Path::new(&format!("/proc/{pid}")).exists() {
                    std::fs::remove_dir_all(e.path()).ok();
                }
            }
        }
        let exe = std::env::current_exe().unwrap();
        let stem = exe.file_stem().unwrap().to_string_lossy().into_owned();
        let stem = stem.split('-').next().unwrap_or("t").to_string();
        let r = base.join(format!("{stem}-{}", std::process::id()));
        std::fs::create_dir_all(&r).unwrap();
        r
    })
}

/// A fresh temporary directory, removed when dropped unless the test failed.
pub struct TmpDir(pub PathBuf);

impl TmpDir {
    /// A fresh directory `name` (emptied if it exists), under a folder
    /// named after the calling test file: the tests of several files share
    /// one binary and so one root, and two of them may pick one name.
    #[track_caller]
    pub fn new(name: &str) -> Self {
        let file = Path::new(std::panic::Location::caller().file());
        let file = file.file_stem().unwrap_or(OsStr::new("t"));
        let d = root().join(file).join(name);
        std::fs::remove_dir_all(&d).ok();
        std::fs::create_dir_all(&d).unwrap();
        TmpDir(d)
    }
    /// A path inside it.
    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            std::fs::remove_dir_all(&self.0).ok();
        }
    }
}

/// What a run of the binary did.
#[derive(Debug)]
pub struct Run {
    /// Exit code (None: killed by a signal).
    pub code: Option<i32>,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

impl Run {
    /// Asserts success.
    pub fn ok(self) -> Self {
        assert_eq!(self.code, Some(0), "chanmix failed: {self:#?}");
        self
    }
    /// Asserts a clean failure with exit code `code` (see the README's
    /// table) whose stderr contains every one of `needles`.
    pub fn fails(self, code: i32, needles: &[&str]) -> Self {
        assert_eq!(self.code, Some(code), "expected a clean failure: {self:#?}");
        for n in needles {
            assert!(
                self.stderr.contains(n),
                "stderr lacks {n:?}:\n{}",
                self.stderr
            );
        }
        self
    }
}

/// Runs the binary; asserts it neither panicked nor died of a signal.
pub fn chanmix<I, S>(args: I) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let args: Vec<std::ffi::OsString> = args.into_iter().map(|a| a.as_ref().to_owned()).collect();
    let out = Command::new(bin())
        .args(&args)
        .output()
        .expect("chanmix runs");
    let r = Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    };
    assert!(
        r.code.is_some() && r.code != Some(101) && !r.stderr.contains("panicked"),
        "chanmix {args:?} panicked or died: {r:#?}"
    );
    r
}

/// Records `steps` steps of quick-2d into `out`.
pub fn record(out: &Path, steps: u64, extra: &[&str]) {
    let s = steps.to_string();
    let mut a: Vec<&OsStr> = vec![
        "record".as_ref(),
        "--preset".as_ref(),
        "quick-2d".as_ref(),
        "--steps".as_ref(),
        s.as_ref(),
        "--quiet".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ];
    a.extend(extra.iter().map(|x| OsStr::new(*x)));
    chanmix(a).ok();
}

/// `chanmix info --format json`.
pub fn info_json(p: &Path) -> serde_json::Value {
    let r = chanmix([
        OsStr::new("info"),
        p.as_os_str(),
        "--format".as_ref(),
        "json".as_ref(),
    ])
    .ok();
    serde_json::from_str(&r.stdout).expect("info prints JSON")
}

/// One message as stored.
#[derive(Clone, Debug, PartialEq)]
pub struct Msg {
    /// Topic.
    pub topic: String,
    /// Sequence.
    pub sequence: u32,
    /// log_time.
    pub log_time: u64,
    /// Payload.
    pub data: Vec<u8>,
}

/// A streaming iterator over the messages of a recording (panics on damage).
pub struct Messages(Reader);

impl Iterator for Messages {
    type Item = Msg;
    fn next(&mut self) -> Option<Msg> {
        loop {
            match self.0.next_event().expect("readable recording") {
                Some(Event::Message {
                    topic,
                    sequence,
                    log_time,
                    data,
                }) => {
                    return Some(Msg {
                        topic,
                        sequence,
                        log_time,
                        data,
                    })
                }
                Some(Event::DataEnd) | None => return None,
                Some(_) => {}
            }
        }
    }
}

/// Streams the messages of `p`.
pub fn stream(p: &Path) -> Messages {
    Messages(Reader::open(p).expect("opens"))
}

/// All messages of `p` (small files only).
pub fn messages(p: &Path) -> Vec<Msg> {
    stream(p).collect()
}

/// Step of a message (every payload carries its `step`).
pub fn step_of(m: &Msg) -> u64 {
    topic_of(&m.topic).step_of(&m.data).expect("a step")
}

/// Compares two recordings message by message (streaming both); `None` if
/// all (topic, log_time, sequence, payload) are identical.
pub fn first_difference(a: &Path, b: &Path) -> Option<String> {
    let (mut ia, mut ib) = (stream(a), stream(b));
    let mut k = 0usize;
    loop {
        match (ia.next(), ib.next()) {
            (None, None) => return None,
            (Some(x), Some(y)) => {
                if x != y {
                    return Some(format!(
                        "message {k} differs: {} step {} ({} bytes) vs {} step {} ({} bytes)",
                        x.topic,
                        step_of(&x),
                        x.data.len(),
                        y.topic,
                        step_of(&y),
                        y.data.len()
                    ));
                }
            }
            (Some(x), None) => {
                return Some(format!(
                    "{} ends after {k} messages; {} has {} at step {}",
                    b.display(),
                    a.display(),
                    x.topic,
                    step_of(&x)
                ))
            }
            (None, Some(y)) => {
                return Some(format!(
                    "{} ends after {k} messages; {} has {} at step {}",
                    a.display(),
                    b.display(),
                    y.topic,
                    step_of(&y)
                ))
            }
        }
        k += 1;
    }
}

/// Asserts the two recordings hold the same messages.
pub fn assert_same_messages(a: &Path, b: &Path) {
    if let Some(d) = first_difference(a, b) {
        panic!("{} and {} differ: {d}", a.display(), b.display());
    }
}

/// The metadata and config of a recording.
pub fn identity(p: &Path) -> (BTreeMap<String, String>, String) {
    let (_, head) = chanmix::record::open_recording(p).expect("a chanmix recording");
    (head.meta, head.config_toml)
}

/// The topic of a topic name.
pub fn topic_of(t: &str) -> Topic {
    Topic::from_name(t).expect("a chanmix topic")
}

/// Rewrites `src` into `dst` through a `Recorder`, passing every message
/// through `f` (which may change it, or drop it by returning false).
/// `sync_after` ends a chunk after the message for which it returns true.
pub fn rewrite(
    src: &Path,
    dst: &Path,
    mut f: impl FnMut(&mut Msg) -> bool,
    mut sync_after: impl FnMut(&Msg) -> bool,
) {
    let (meta, toml) = identity(src);
    let file = std::fs::File::create(dst).unwrap();
    let mut rec = Recorder::create(
        chanmix::record::writer::SyncFile::new(file),
        &RunMeta { fields: meta },
        &toml,
    )
    .unwrap();
    for mut m in stream(src) {
        let step = step_of(&m);
        if !f(&mut m) {
            continue;
        }
        rec.write(&Message {
            topic: topic_of(&m.topic),
            step,
            log_time: m.log_time,
            data: m.data.clone(),
        })
        .unwrap();
        if sync_after(&m) {
            rec.checkpoint_sync().unwrap();
        }
    }
    rec.finish().unwrap();
}

/// A top-level record of an MCAP file.
#[derive(Clone, Debug)]
pub struct Rec {
    /// Opcode.
    pub op: u8,
    /// Offset of the record (its opcode).
    pub offset: u64,
    /// Body length.
    pub len: u64,
}

impl Rec {
    /// Offset just past the record.
    pub fn end(&self) -> u64 {
        self.offset + 9 + self.len
    }
}

/// Walks the top-level records of a complete file (after the magic).
pub fn records(bytes: &[u8]) -> Vec<Rec> {
    let mut out = Vec::new();
    let mut p = 8usize;
    while p + 9 <= bytes.len() {
        let op = bytes[p];
        let len = u64::from_le_bytes(bytes[p + 1..p + 9].try_into().unwrap());
        out.push(Rec {
            op,
            offset: p as u64,
            len,
        });
        if op == 0x02 {
            break; // footer
        }
        p += 9 + len as usize;
    }
    out
}

/// Opcode of a chunk.
pub const OP_CHUNK: u8 = 0x06;

/// Where the compressed data of the chunk record `r` lies (start, length).
pub fn chunk_data(bytes: &[u8], r: &Rec) -> (usize, usize) {
    assert_eq!(r.op, OP_CHUNK);
    // start time, end time, uncompressed size (u64 each), crc (u32),
    // compression (u32 length + bytes), compressed size (u64), data.
    let mut p = r.offset as usize + 9 + 8 + 8 + 8 + 4;
    let clen = u32::from_le_bytes(bytes[p..p + 4].try_into().unwrap()) as usize;
    p += 4 + clen;
    let dlen = u64::from_le_bytes(bytes[p..p + 8].try_into().unwrap()) as usize;
    (p + 8, dlen)
}

/// The deterministic generator of test inputs (splitmix64).
#[allow(unused_imports)]
pub use chanmix::rng::SplitMix64 as Rng;

/// A reference recording of `steps` quick-2d steps, made once per test
/// process and shared by its tests.
pub fn reference(steps: u64) -> PathBuf {
    static REFS: OnceLock<std::sync::Mutex<BTreeMap<u64, PathBuf>>> = OnceLock::new();
    let m = REFS.get_or_init(Default::default);
    let mut g = m.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = g.get(&steps) {
        return p.clone();
    }
    let dir = root().join(format!("ref{steps}"));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("ref.mcap");
    std::fs::remove_file(&p).ok();
    record(&p, steps, &[]);
    g.insert(steps, p.clone());
    p
}

/// The `.partial` a recording of `out` is written as.
pub fn partial_of(out: &Path) -> PathBuf {
    PathBuf::from(format!("{}.partial", out.display()))
}

/// Rewrites `src` into `dst` through a `Recorder` with edited identity
/// records and messages (valid CRCs throughout): `meta` and `toml` edit the
/// metadata and the config text, `f` each message (return false to drop
/// it); the header's sequence follows the (possibly edited) payload step.
pub fn rewrite_identity(
    src: &Path,
    dst: &Path,
    meta: impl FnOnce(&mut BTreeMap<String, String>),
    toml: impl FnOnce(String) -> String,
    mut f: impl FnMut(&mut Msg) -> bool,
) {
    let (mut m0, t0) = identity(src);
    meta(&mut m0);
    let t1 = toml(t0);
    let file = std::fs::File::create(dst).unwrap();
    let mut rec = Recorder::create(
        chanmix::record::writer::SyncFile::new(file),
        &RunMeta { fields: m0 },
        &t1,
    )
    .unwrap();
    for mut m in stream(src) {
        if !f(&mut m) {
            continue;
        }
        rec.write(&Message {
            topic: topic_of(&m.topic),
            step: step_of(&m),
            log_time: m.log_time,
            data: m.data.clone(),
        })
        .unwrap();
    }
    rec.finish().unwrap();
}

/// Offsets of the data end record and of the footer in a complete file.
pub fn data_end_and_footer(bytes: &[u8]) -> (Rec, Rec) {
    let recs = records(bytes);
    let de = recs.iter().find(|r| r.op == 0x0f).unwrap().clone();
    let ft = recs.iter().find(|r| r.op == 0x02).unwrap().clone();
    (de, ft)
}

/// `bytes` cut after `keep` bytes and closed with a data end record (its
/// CRC computed over the kept bytes if `crc`, else 0), no summary, and a
/// footer with a correct summary CRC: a file that looks finished.
pub fn close_at(bytes: &[u8], keep: usize, crc: bool) -> Vec<u8> {
    let mut b = bytes[..keep].to_vec();
    let c = if crc { crc32fast::hash(&b) } else { 0 };
    b.push(0x0f);
    b.extend_from_slice(&4u64.to_le_bytes());
    b.extend_from_slice(&c.to_le_bytes());
    let mut footer = vec![0x02];
    footer.extend_from_slice(&20u64.to_le_bytes());
    footer.extend_from_slice(&0u64.to_le_bytes());
    footer.extend_from_slice(&0u64.to_le_bytes());
    let sc = crc32fast::hash(&footer);
    b.extend_from_slice(&footer);
    b.extend_from_slice(&sc.to_le_bytes());
    b.extend_from_slice(b"\x89MCAP0\r\n");
    b
}
