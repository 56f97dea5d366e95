//! A study through row, locally and on a real Slurm cluster.
//!
//! The test installs what it needs itself (tests/cluster/: Debian's
//! slurm-wlm and munge, a single-node cluster on localhost with its own
//! slurm.conf, and row via `cargo install --locked row`), submits points of
//! `studies/quick.toml` with `row submit`, preempts one running job
//! (`scontrol requeue`), cancels another mid-run (`scancel --signal=TERM
//! --full`: row's batch script has no job step, so the signal must reach the
//! batch shell's children), resubmits, and checks that every point
//! completes with a recording byte-identical to the same point recorded
//! locally without interruption. Where Slurm cannot run (no root, no
//! apt-get) it says so loudly, and fails when CI=true.

use crate::rec;
use rec::{bin, TmpDir};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

thread_local! {
    /// The environment this test's commands get beyond the process's own
    /// (SLURM_CONF, PATH with the Slurm daemons, row's cluster, the rate
    /// file): per test thread, never `set_var`, because this test shares its
    /// process with the other end-to-end tests, which run beside it.
    static ENV: std::cell::RefCell<Vec<(String, String)>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Adds `key=value` to the environment of this test's later commands.
fn set_env(key: &str, value: impl Into<String>) {
    ENV.with(|e| e.borrow_mut().push((key.to_string(), value.into())));
}

/// A command with this test's environment ([`set_env`]); a PATH set there
/// is also where the program is looked up.
fn cmd(program: impl AsRef<std::ffi::OsStr>) -> Command {
    let mut c = Command::new(program);
    ENV.with(|e| {
        for (k, v) in e.borrow().iter() {
            c.env(k, v);
        }
    });
    c
}

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Runs a command, returning stdout; panics with its output if it fails.
fn sh(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap_or_else(|e| panic!("{cmd:?}: {e}"));
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn last_line(s: &str) -> String {
    s.lines().last().unwrap_or("").trim().to_string()
}

/// row, installed once per machine (tests/cluster/row-install.sh).
fn row_binary() -> PathBuf {
    PathBuf::from(last_line(&sh(
        cmd("bash").arg(repo().join("tests/cluster/row-install.sh"))
    )))
}

fn rate_file(t: &TmpDir) -> PathBuf {
    let p = t.join("rate.json");
    std::fs::write(
        &p,
        r#"{"rate_2d": 2.0e7, "rate_3d": 8.0e6, "source": "test rates"}"#,
    )
    .unwrap();
    p
}

/// A `row` command in project `proj` with its own ROW_HOME.
fn row(rowbin: &Path, proj: &Path, home: &Path, args: &[&str]) -> Command {
    let mut c = cmd(rowbin);
    c.args(args)
        .current_dir(proj)
        .env("ROW_HOME", home)
        .env("ROW_NO_PROGRESS", "true")
        .env("ROW_COLOR", "never");
    c
}

/// The sum of column `col` (1: completed, 2: submitted, 3: eligible,
/// 4: waiting) over the lines of `row show status` for `action` (one line
/// per action element).
fn row_column(status: &str, action: &str, col: usize) -> u64 {
    status
        .lines()
        .filter(|l| l.starts_with(action))
        .map(|l| {
            l.split_whitespace()
                .nth(col)
                .unwrap()
                .parse::<u64>()
                .unwrap()
        })
        .sum()
}

/// Whether Slurm's queue is empty.
fn queue_empty() -> bool {
    String::from_utf8_lossy(&cmd("squeue").args(["-h"]).output().unwrap().stdout)
        .trim()
        .is_empty()
}

fn chanmix(t: &TmpDir, args: &[&str]) -> String {
    sh(cmd(bin()).args(args).env("CHANMIX_RATE_FILE", rate_file(t)))
}

fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn state_of(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("status.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["state"].as_str().map(String::from))
        .unwrap_or_default()
}

fn wait_for(secs: u64, what: &str, mut f: impl FnMut() -> bool) -> f64 {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "timed out after {secs} s waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    t0.elapsed().as_secs_f64()
}

/// Records the point's config uninterrupted and compares byte for byte.
fn assert_uninterrupted(t: &TmpDir, dir: &Path, k: usize) {
    let target = read_json(&dir.join("status.json"))["target"]
        .as_u64()
        .unwrap();
    let refp = t.join(&format!("ref-{k}.mcap"));
    chanmix(
        t,
        &[
            "record",
            "--config",
            s(&dir.join("config.toml")),
            "--steps",
            &target.to_string(),
            "-o",
            s(&refp),
            "--quiet",
            "--overwrite",
        ],
    );
    let (a, b) = (
        std::fs::read(dir.join("run.mcap")).unwrap(),
        std::fs::read(&refp).unwrap(),
    );
    assert!(
        a == b,
        "{}: the recording differs from the uninterrupted one ({:?})",
        dir.display(),
        rec::first_difference(&dir.join("run.mcap"), &refp)
    );
}

/// The point directories of `ws` whose state point matches `pred`.
fn points_where(ws: &Path, pred: impl Fn(&serde_json::Value) -> bool) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(ws.join("workspace"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|d| pred(&read_json(&d.join("signac_statepoint.json"))))
        .collect();
    v.sort();
    v
}

fn name(d: &Path) -> &str {
    d.file_name().unwrap().to_str().unwrap()
}

#[test]
fn row_runs_a_study_locally_with_cluster_none() {
    let t = TmpDir::new("row-local");
    let rowbin = row_binary();
    let study = t.join("tiny.toml");
    std::fs::write(
        &study,
        "name = \"tiny\"\n[base]\npreset = \"quick-2d\"\n[run]\ntransits = 2\n[axes]\nreynolds = [500.0, 1000.0]\nseeds = [1, 2]\n",
    )
    .unwrap();
    let ws = t.join("ws");
    chanmix(&t, &["study", "init", s(&study), "-w", s(&ws)]);
    let home = t.join("home");
    std::fs::create_dir_all(&home).unwrap();
    let st = sh(&mut row(
        &rowbin,
        &ws,
        &home,
        &["show", "status", "--cluster=none"],
    ));
    assert_eq!(row_column(&st, "record", 3), 4, "{st}");
    // Two submissions: record, then (its previous action done) analyze.
    for _ in 0..2 {
        sh(&mut row(
            &rowbin,
            &ws,
            &home,
            &["submit", "--cluster=none", "--yes"],
        ));
    }
    let st = sh(&mut row(
        &rowbin,
        &ws,
        &home,
        &["show", "status", "--cluster=none"],
    ));
    for action in ["record", "analyze"] {
        assert_eq!(row_column(&st, action, 1), 4, "{action}: {st}");
    }
    let cs: serde_json::Value = serde_json::from_str(&chanmix(
        &t,
        &["study", "status", s(&ws), "--format", "json"],
    ))
    .unwrap();
    assert_eq!(cs["totals"]["complete"], 4, "{cs}");
    // row reads the paper's workflow as it is: every point eligible for
    // exactly one record element, short points grouped, long ones alone.
    let paper = t.join("paper");
    chanmix(
        &t,
        &[
            "study",
            "init",
            s(&repo().join("studies/paper.toml")),
            "-w",
            s(&paper),
        ],
    );
    let st = sh(&mut row(
        &rowbin,
        &paper,
        &home,
        &["show", "status", "--cluster=none"],
    ));
    assert_eq!(row_column(&st, "record", 3), 159, "{st}");
    let dry = sh(&mut row(
        &rowbin,
        &paper,
        &home,
        &["submit", "--dry-run", "--cluster=none", "-a", "record"],
    ));
    let scripts = dry.matches("directories=(").count();
    assert!(
        scripts > 1 && scripts < 159,
        "short points are grouped: {scripts} jobs"
    );
    assert!(dry.contains("ACTION_WALLTIME_IN_MINUTES"), "{dry}");
}

/// Stops the daemons of the test cluster when the test ends.
struct Cluster(PathBuf);

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = cmd("bash")
            .arg(repo().join("tests/cluster/slurm-down.sh"))
            .arg(&self.0)
            .status();
    }
}

fn can_run_slurm() -> Result<(), String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Err("not root (slurmd and the munge key need root)".into());
    }
    let has = |c: &str| {
        cmd("sh")
            .args(["-c", &format!("command -v {c}")])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !has("apt-get") && !Path::new("/usr/sbin/slurmd").exists() {
        return Err("no apt-get to install slurm-wlm, and no slurmd".into());
    }
    Ok(())
}

fn squeue_state(job: &str) -> String {
    let out = cmd("squeue")
        .args(["-h", "-j", job, "-o", "%T"])
        .output()
        .unwrap();
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

fn job_of(dir: &Path) -> Option<String> {
    // squeue lists each job's name and id; row names jobs after the action
    // and its first directory, so find the job whose record point is running.
    let out = cmd("squeue")
        .args(["-h", "-o", "%A %.200j"])
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    text.lines()
        .find(|l| l.contains(name(dir)))
        .and_then(|l| l.split_whitespace().next().map(String::from))
}

#[test]
fn slurm_preemption_and_cancellation_lose_nothing_and_change_no_bit() {
    if let Err(why) = can_run_slurm() {
        let msg = format!(
            "\n\n*** SLURM TEST NOT RUN: {why}. This test needs root and apt-get to install and start a single-node Slurm cluster. ***\n\n"
        );
        eprintln!("{msg}");
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "{msg}(CI=true: refusing to pass without running)"
        );
        return;
    }
    let t0 = Instant::now();
    let t = TmpDir::new("slurm");
    let scratch = Path::new(env!("CARGO_TARGET_TMPDIR")).join("slurm-cluster");
    let up = sh(cmd("bash")
        .arg(repo().join("tests/cluster/slurm-up.sh"))
        .arg(&scratch));
    let _cluster = Cluster(scratch.clone());
    let conf = last_line(&up)
        .strip_prefix("export SLURM_CONF=")
        .expect("slurm-up.sh prints the SLURM_CONF line")
        .to_string();
    set_env("SLURM_CONF", conf.clone());
    set_env(
        "PATH",
        format!("{}:/usr/sbin:/sbin", std::env::var("PATH").unwrap()),
    );
    let t_cluster = t0.elapsed().as_secs_f64();
    let rowbin = row_binary();
    let t_row = t0.elapsed().as_secs_f64() - t_cluster;
    // row's cluster: this Slurm, chosen by an environment variable.
    let home = t.join("home");
    std::fs::create_dir_all(home.join(".config/row")).unwrap();
    std::fs::write(
        home.join(".config/row/clusters.toml"),
        "[[cluster]]\nname = \"chanmix-test\"\nidentify.by_environment = [\"CHANMIX_ROW_CLUSTER\", \"chanmix-test\"]\nscheduler = \"slurm\"\n[[cluster.partition]]\nname = \"test\"\nmaximum_cpus_per_job = 2\n",
    )
    .unwrap();
    set_env("CHANMIX_ROW_CLUSTER", "chanmix-test");
    set_env(
        "CHANMIX_RATE_FILE",
        rate_file(&t).to_string_lossy().into_owned(),
    );
    let ws = t.join("quick");
    chanmix(
        &t,
        &[
            "study",
            "init",
            s(&repo().join("studies/quick.toml")),
            "-w",
            s(&ws),
        ],
    );
    // The smallest points that run long enough to be interrupted: R = 500,
    // rho_v = 0.2, contacts on and off, two seeds (about 7 s each).
    let pts = points_where(&ws, |sp| {
        sp["reynolds"] == 500.0 && sp["volume_fraction"] == 0.2
    });
    assert_eq!(pts.len(), 4);
    let (a, b) = (&pts[..2], &pts[2..]);
    let submit = |dirs: &[PathBuf], action: &str| {
        let mut args = vec!["submit", "--yes", "-a", action];
        args.extend(dirs.iter().map(|d| name(d)));
        sh(&mut row(&rowbin, &ws, &home, &args))
    };
    submit(a, "record");
    submit(b, "record");
    // Both jobs run their first point.
    let t_start = wait_for(120, "both jobs' first points running", || {
        state_of(&a[0]) == "running" && state_of(&b[0]) == "running"
    });
    let (ja, jb) = (
        job_of(&a[0]).expect("job A in squeue"),
        job_of(&b[0]).expect("job B in squeue"),
    );
    assert_ne!(ja, jb);
    std::thread::sleep(Duration::from_millis(1500));
    // Preempt A, cancel B, mid-run.
    sh(cmd("scontrol").args(["requeue", &ja]));
    sh(cmd("scancel").args(["--signal=TERM", "--full", &jb]));
    wait_for(60, "both first points stopped", || {
        state_of(&a[0]) == "stopped" && state_of(&b[0]) == "stopped"
    });
    // The requeued job waits for Slurm's requeue delay (cred_expire, 10 s in
    // this cluster's slurm.conf) and starts again by itself: releasing it
    // earlier (`scontrol update starttime=now`) makes Slurm kill it as
    // "non-startable: job credential revoked". Row still counts it as
    // submitted meanwhile.
    wait_for(60, "job A pending again", || squeue_state(&ja) == "PENDING");
    // B's job is gone: its points are eligible again and are resubmitted.
    wait_for(60, "job B gone", || squeue_state(&jb).is_empty());
    submit(b, "record");
    wait_for(300, "every record job done", || {
        squeue_state(&ja).is_empty() && pts.iter().all(|d| d.join("run.mcap").exists())
    });
    wait_for(60, "the queue to drain", queue_empty);
    submit(&pts, "analyze");
    wait_for(120, "the analyses", || {
        pts.iter().all(|d| d.join("analysis.json").exists())
    });
    wait_for(60, "the queue to drain", queue_empty);
    let t_jobs = t0.elapsed().as_secs_f64() - t_cluster - t_row;
    // row agrees: 4 points recorded and analysed.
    let st = sh(&mut row(&rowbin, &ws, &home, &["show", "status"]));
    for action in ["record", "analyze"] {
        assert_eq!(row_column(&st, action, 1), 4, "{action}: {st}");
    }
    // Each interrupted point stopped on the SIGTERM and resumed where it stopped.
    for d in [&a[0], &b[0]] {
        let log = std::fs::read_to_string(d.join("point.log")).unwrap();
        let stop = log
            .lines()
            .find(|l| l.contains("stopped at step") && l.contains("SIGTERM"))
            .unwrap_or_else(|| panic!("{}: no SIGTERM stop in its log:\n{log}", d.display()));
        let step = stop
            .split("stopped at step ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap();
        assert!(log.contains(&format!("resumed at step {step} of")), "{log}");
    }
    for (k, d) in pts.iter().enumerate() {
        assert_uninterrupted(&t, d, k);
    }
    eprintln!(
        "slurm test timings: cluster up {t_cluster:.1} s, row ready {t_row:.1} s, first points running after {t_start:.1} s, jobs (submit, requeue, cancel, resubmit, analyse) {t_jobs:.1} s, total {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}
