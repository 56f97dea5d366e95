//! Studies end to end through the binary: the workspace is a signac
//! project (checked with the real signac package), the dry run prices every
//! point, bad study files are refused naming the key, a changed study is
//! refused unless forced (and then nothing is lost), and points stopped any
//! number of times, by a wall-time limit or a signal, with two runners or a
//! damaged recording, end byte-identical to an uninterrupted recording.

use crate::{cli, python, rec};
use cli::{cm, ok, rate_file, repo, s};
use rec::{bin, TmpDir};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A small study on quick-2d (318 particles, pre-filled).
fn tiny_study(t: &TmpDir, name: &str, body: &str) -> PathBuf {
    let p = t.join(&format!("{name}.toml"));
    std::fs::write(
        &p,
        format!("name = \"{name}\"\n[base]\npreset = \"quick-2d\"\n{body}"),
    )
    .unwrap();
    p
}

fn status_json(t: &TmpDir, ws: &Path) -> serde_json::Value {
    let r = ok(t, &["study", "status", s(ws), "--format", "json"]);
    serde_json::from_str(&r.stdout).unwrap()
}

fn point_dirs(ws: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(ws.join("workspace"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_dir())
        .collect();
    v.sort();
    v
}

fn target_of(dir: &Path) -> u64 {
    let st: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("status.json")).unwrap()).unwrap();
    st["target"].as_u64().unwrap()
}

/// Records the point's config uninterrupted into `out`.
fn reference(t: &TmpDir, dir: &Path, steps: u64, out: &Path) {
    ok(
        t,
        &[
            "record",
            "--config",
            s(&dir.join("config.toml")),
            "--steps",
            &steps.to_string(),
            "-o",
            s(out),
            "--quiet",
            "--overwrite",
        ],
    );
}

fn same_bytes(a: &Path, b: &Path) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(
        x == y,
        "{} and {} differ ({} vs {} bytes; first difference: {:?})",
        a.display(),
        b.display(),
        x.len(),
        y.len(),
        rec::first_difference(a, b)
    );
}

#[test]
fn signac_opens_the_workspace_and_finds_every_point_by_its_values() {
    let t = TmpDir::new("study-signac");
    let ws = t.join("quick");
    ok(
        &t,
        &[
            "study",
            "init",
            s(&repo().join("studies/quick.toml")),
            "-w",
            s(&ws),
        ],
    );
    let py = python::venv().join("bin/python");
    let out = Command::new(py)
        .arg(repo().join("tests/python/check_signac.py"))
        .arg(&ws)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "signac check failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // 40 points of the sweep, 20 of the controls.
    assert_eq!(v["count"], 60);
    // The same ids and values as chanmix's own listing.
    let dry = ok(
        &t,
        &[
            "study",
            "init",
            s(&repo().join("studies/quick.toml")),
            "--dry-run",
            "--format",
            "json",
        ],
    );
    let d: serde_json::Value = serde_json::from_str(&dry.stdout).unwrap();
    let pts = d["points"].as_array().unwrap();
    assert_eq!(pts.len(), 60);
    for p in pts {
        let id = p["id"].as_str().unwrap();
        assert_eq!(v["jobs"][id], p["statepoint"], "point {id}");
        assert!(ws.join("workspace").join(id).join("config.toml").is_file());
    }
}

#[test]
fn the_dry_run_prices_every_point_at_the_measured_rate() {
    let t = TmpDir::new("study-dry");
    let r = ok(
        &t,
        &[
            "study",
            "init",
            s(&repo().join("studies/paper.toml")),
            "--dry-run",
            "--format",
            "json",
        ],
    );
    let d: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    let pts = d["points"].as_array().unwrap();
    // 2D and 3D rho_v 0.2 at Table I's 12 R (24), 2D contacts off (12),
    // the density at R = 800 (3 in 2D, 1 in 3D), the contact's parameters
    // (2 x 2), the drag law (4), the box (5): 53 states, 3 seeds each.
    assert_eq!(pts.len(), 53 * 3);
    let mut total = 0.0;
    let mut multistep = 0;
    for p in pts {
        let sp = &p["statepoint"];
        let dim = sp["dim"].as_u64().unwrap();
        let rate = if dim == 2 { 1.0e7 } else { 5.0e6 };
        // The point's configuration: the preset with every state-point
        // value applied (as `study init` makes it).
        let mut set = vec![
            format!("turbulence.reynolds={:?}", sp["reynolds"].as_f64().unwrap()),
            format!(
                "particles.volume_fraction={:?}",
                sp["volume_fraction"].as_f64().unwrap()
            ),
        ];
        for (table, keys) in sp.as_object().unwrap() {
            if let Some(keys) = keys.as_object() {
                for (k, v) in keys {
                    set.push(format!("{table}.{k}={v}"));
                }
            }
        }
        let cfg = chanmix::config::RunConfig::preset(
            if dim == 2 { "paper-2d" } else { "paper-3d" },
            &set,
        )
        .unwrap();
        if !cfg.numerics.integrator.is_fixed() {
            multistep += 1;
        }
        let ps = p["particle_steps"].as_f64().unwrap();
        let ch = p["core_hours"].as_f64().unwrap();
        let speed = rate * cfg.integrator_speedup();
        assert!((ch - ps / speed / 3600.0).abs() <= 1e-12 * ch, "{p}");
        // Three transits of L_x / <u_s> at dt = 1e-7 s.
        let steps = (3.0 * cfg.transit_time() / 1e-7).ceil() as u64;
        assert_eq!(p["steps"].as_u64().unwrap(), steps, "{p}");
        // The empty channel fills during the first transit.
        let n = p["particles"].as_f64().unwrap();
        assert!(ps < n * steps as f64 && ps > n * steps as f64 * 0.8, "{p}");
        total += ch;
    }
    // 2D and 3D R < 200 (18) and 2D contacts off (36) on the multistep
    // integrator, priced by its measured speed-up.
    assert_eq!(multistep, 18 + 36);
    let t_all = d["total_core_hours"].as_f64().unwrap();
    assert!((t_all - total).abs() <= 1e-9 * total);
    // The text form has one row per point and the per-dimension totals.
    let txt = ok(
        &t,
        &[
            "study",
            "init",
            s(&repo().join("studies/paper.toml")),
            "--dry-run",
        ],
    );
    assert_eq!(
        txt.stdout.lines().filter(|l| l.starts_with("| ")).count(),
        159 + 1
    );
    assert!(txt.stdout.contains("2D: 120 points"), "{}", txt.stdout);
    assert!(txt.stdout.contains("3D: 39 points"), "{}", txt.stdout);
    assert!(txt.stdout.contains("test rates"), "{}", txt.stdout);
}

/// `chanmix args` with no measured rate cached (the rate file is absent).
fn without_rate(args: &[&str], missing: &Path) -> std::process::Output {
    Command::new(bin())
        .args(args)
        .env("CHANMIX_RATE_FILE", missing)
        .output()
        .expect("chanmix runs")
}

#[test]
fn a_bad_study_file_is_refused_before_the_machine_is_measured() {
    let t = TmpDir::new("study-parse-first");
    let missing = t.join("no-rate.json");
    let f = tiny_study(&t, "bad", "[run]\ntransits = 0\n[axes]\nseeds = [1]\n");
    for extra in [&["-w", s(&t.join("ws"))][..], &["--dry-run"][..]] {
        let mut args = vec!["study", "init", s(&f)];
        args.extend_from_slice(extra);
        let o = without_rate(&args, &missing);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("run.transits = 0"), "{args:?}: {err}");
        // Refused on reading, not after a benchmark of the machine.
        assert!(!err.contains("measuring"), "{args:?} measured first: {err}");
        assert!(!missing.exists(), "{args:?} cached a measurement");
    }
}

#[test]
fn status_and_report_price_the_remaining_work_at_one_rate() {
    let t = TmpDir::new("study-one-rate");
    let f = tiny_study(&t, "price", "[run]\ntransits = 2\n[axes]\nseeds = [1, 2]\n");
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    // Nothing cached: both fall back on the one nominal rate.
    let missing = t.join("no-rate.json");
    let o = without_rate(&["study", "status", s(&ws), "--format", "json"], &missing);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let st: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let out = t.join("report");
    let o = without_rate(&["study", "report", s(&ws), "-o", s(&out)], &missing);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rep: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let nominal = chanmix::config::Rate::nominal();
    assert_eq!(
        st["rate"]["rate_2d"].as_f64(),
        Some(nominal.rate_2d),
        "{st}"
    );
    assert_eq!(rep["rate"].as_str(), Some(nominal.source.as_str()), "{rep}");
    let (a, b) = (
        st["core_hours_left"].as_f64().unwrap(),
        rep["core_hours_left"].as_f64().unwrap(),
    );
    assert!(
        a > 0.0 && (a - b).abs() <= 1e-12 * a,
        "status {a} vs report {b} core-hours"
    );
}

#[test]
fn bad_study_files_are_refused_naming_the_key_the_value_and_the_point() {
    let t = TmpDir::new("study-bad");
    let run = "[run]\ntransits = 2\n";
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "unknown",
            format!("{run}colour = \"red\"\n[axes]\nseeds = [1]\n"),
            vec!["unknown field `colour`"],
        ),
        (
            "axiskey",
            format!("{run}[axes]\n\"physics.contact\" = [true, false]\n"),
            vec!["physics.contact=true", "unknown field `contact`"],
        ),
        (
            "range",
            format!("{run}[axes]\nreynolds = [300.0, -5.0]\n"),
            vec!["point reynolds=-5.0", "turbulence.reynolds", "-5"],
        ),
        (
            "reserved",
            format!("{run}[axes]\nseed = [1, 2]\n"),
            vec!["axes.seed", "use the named axis `seeds`"],
        ),
        (
            "scalar",
            format!("{run}[axes]\nreynolds = 300.0\n"),
            vec!["axes.reynolds", "non-empty array"],
        ),
        (
            "twice",
            format!("{run}[axes]\nseeds = [1, 1]\n"),
            vec!["axes.seeds", "appears twice"],
        ),
        (
            "dim3",
            format!("{run}[axes]\ndim = [3]\n"),
            vec!["point dim=3", "axes.dim", "[base.3d]"],
        ),
        (
            "transits",
            "[run]\ntransits = 0\n[axes]\nseeds = [1]\n".to_string(),
            vec!["run.transits = 0", "(0, 1000]"],
        ),
        (
            "steady",
            "[run]\ntransits = 2\nsteady_after = 2\n[axes]\nseeds = [1]\n".to_string(),
            vec!["run.steady_after = 2", "below run.transits"],
        ),
    ];
    for (name, body, needles) in cases {
        let f = tiny_study(&t, name, &body);
        let ws = t.join(&format!("ws-{name}"));
        let r = cm(&t, &["study", "init", s(&f), "-w", s(&ws)]);
        assert_eq!(r.code, Some(2), "{name}: {}", r.stderr);
        assert!(
            r.stderr.contains(&format!("{name}.toml")),
            "{name}: {}",
            r.stderr
        );
        for n in needles {
            assert!(
                r.stderr.contains(n),
                "{name}: stderr lacks {n:?}:\n{}",
                r.stderr
            );
        }
        assert!(
            !ws.join("workspace").exists(),
            "{name}: a workspace was made"
        );
    }
    // Not a workspace.
    let r = cm(&t, &["study", "status", s(&t.0)]);
    assert_eq!(r.code, Some(2));
    assert!(r.stderr.contains("not a study workspace"), "{}", r.stderr);
}

#[test]
fn another_study_is_refused_unless_forced_and_then_nothing_is_lost() {
    let t = TmpDir::new("study-other");
    let body = "[run]\ntransits = 2\n[axes]\nreynolds = [1000.0]\nseeds = [1, 2]\n";
    let f = tiny_study(&t, "tiny", body);
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    // Same study again: nothing to do.
    let again = ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    assert!(
        again.stderr.contains("0 new, 2 unchanged"),
        "{}",
        again.stderr
    );
    let dirs = point_dirs(&ws);
    ok(&t, &["study", "run-point", s(&dirs[0])]);
    let before = std::fs::read(dirs[0].join("run.mcap")).unwrap();
    // A longer run and a third seed: refused, with the differences.
    let f2 = tiny_study(
        &t,
        "tiny",
        "[run]\ntransits = 3\n[axes]\nreynolds = [1000.0]\nseeds = [1, 2, 3]\n",
    );
    let r = cm(&t, &["study", "init", s(&f2), "-w", s(&ws)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    for n in [
        "different study",
        "run.transits: was 2.0, now 3.0",
        "new point",
        "seed=3",
        "--force",
    ] {
        assert!(r.stderr.contains(n), "lacks {n:?}:\n{}", r.stderr);
    }
    assert_eq!(point_dirs(&ws).len(), 2);
    // Forced: the new point is added; the recorded point's products move
    // aside (its run length changed), nothing is deleted.
    let r = ok(&t, &["study", "init", s(&f2), "-w", s(&ws), "--force"]);
    assert!(
        r.stderr.contains("3 points (1 new, 0 unchanged, 2 changed"),
        "{}",
        r.stderr
    );
    assert_eq!(
        std::fs::read(dirs[0].join("superseded-1/run.mcap")).unwrap(),
        before
    );
    assert!(!dirs[0].join("run.mcap").exists());
    ok(&t, &["study", "run-point", s(&dirs[0])]);
    let after = std::fs::read(dirs[0].join("run.mcap")).unwrap();
    // A changed configuration supersedes the products.
    let f3 = tiny_study(
        &t,
        "tiny",
        "[run]\ntransits = 3\n[record]\nframe_every = 2000\n[axes]\nreynolds = [1000.0]\nseeds = [1, 2, 3]\n",
    );
    let r = ok(&t, &["study", "init", s(&f3), "-w", s(&ws), "--force"]);
    assert!(r.stderr.contains("3 changed"), "{}", r.stderr);
    assert_eq!(
        std::fs::read(dirs[0].join("superseded-2/run.mcap")).unwrap(),
        after
    );
    assert!(dirs[0].join("superseded-2/config.toml").is_file());
    ok(&t, &["study", "run-point", s(&dirs[0])]);
    assert!(std::fs::read(dirs[0].join("run.mcap")).unwrap() != after);
}

#[test]
fn stopped_points_resume_to_the_uninterrupted_recording_byte_for_byte() {
    let t = TmpDir::new("study-stop");
    // quick-2d at R = 300: 4 transits are about 2.1e5 steps, a few seconds.
    let f = tiny_study(
        &t,
        "stop",
        "[run]\ntransits = 4\n[axes]\nreynolds = [300.0]\nseeds = [7]\n",
    );
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let dir = point_dirs(&ws).remove(0);
    let mut stops = Vec::new();
    for round in 0..40 {
        let r = cm(
            &t,
            &[
                "study",
                "run-point",
                s(&dir),
                "--max-wall",
                "0.7",
                "--stop-margin",
                "0",
            ],
        );
        match r.code {
            Some(0) => break,
            Some(75) => {
                let st = status_json(&t, &ws);
                let p = &st["points"][0];
                assert_eq!(p["state"], "stopped", "{st}");
                let step = p["step"].as_u64().unwrap();
                assert!(
                    stops.last().is_none_or(|&l| step > l),
                    "no progress: {stops:?} {step}"
                );
                stops.push(step);
            }
            c => panic!("round {round}: exit {c:?}:\n{}", r.stderr),
        }
    }
    assert!(
        stops.len() >= 2,
        "the point was not stopped twice: {stops:?}"
    );
    let st = status_json(&t, &ws);
    assert_eq!(st["points"][0]["state"], "complete", "{st}");
    assert_eq!(st["totals"]["complete"], 1);
    let target = target_of(&dir);
    let reference_file = t.join("ref.mcap");
    reference(&t, &dir, target, &reference_file);
    same_bytes(&dir.join("run.mcap"), &reference_file);
    // Every stop resumed exactly where it stopped: no step was run twice.
    let log = std::fs::read_to_string(dir.join("point.log")).unwrap();
    for s in &stops {
        assert!(log.contains(&format!("stopped at step {s} ")), "{log}");
        assert!(log.contains(&format!("resumed at step {s} of")), "{log}");
    }
    // The analysis is there, relative to the point, from the steady state.
    let a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("analysis.json")).unwrap()).unwrap();
    assert_eq!(a["file"], "run.mcap");
    assert!(a["from_step"].as_u64().unwrap() > 0);
    assert!(a["measures"].is_object() || a["measures"].is_array());
    // Safe to run again on a finished point.
    let r = ok(&t, &["study", "run-point", s(&dir)]);
    assert!(r.stderr.contains("complete already"), "{}", r.stderr);
    same_bytes(&dir.join("run.mcap"), &reference_file);
}

/// Waits until `f` holds (or panics after `secs`).
fn wait_for(secs: u64, what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(secs),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn state_of(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("status.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["state"].as_str().map(String::from))
        .unwrap_or_default()
}

#[test]
fn a_second_runner_skips_a_busy_point_and_a_signalled_study_run_resumes() {
    let t = TmpDir::new("study-busy");
    let f = tiny_study(
        &t,
        "busy",
        "[run]\ntransits = 6\n[axes]\nreynolds = [300.0]\nseeds = [1, 2]\n",
    );
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let dirs = point_dirs(&ws);
    let child = Command::new(bin())
        .args(["study", "run", s(&ws), "--jobs", "2", "--quiet"])
        .env("CHANMIX_RATE_FILE", rate_file(&t))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(60, "both points running", || {
        dirs.iter().all(|d| state_of(d) == "running")
    });
    // A second runner on a running point leaves it alone and says so (exit 5:
    // busy, not done).
    let r = cm(&t, &["study", "run-point", s(&dirs[0])]);
    assert_eq!(r.code, Some(5), "{}", r.stderr);
    assert!(
        r.stderr.contains("another runner holds its lock"),
        "{}",
        r.stderr
    );
    let st = status_json(&t, &ws);
    assert_eq!(st["totals"]["running"], 2, "{st}");
    std::thread::sleep(Duration::from_millis(300));
    // SIGTERM to the study runner: every point stops resumably, exit 75.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(75), "{err}");
    assert!(err.contains("stopped resumably"), "{err}");
    let st = status_json(&t, &ws);
    assert_eq!(st["totals"]["stopped"], 2, "{st}");
    // Run again: both complete, each identical to an uninterrupted recording.
    ok(&t, &["study", "run", s(&ws), "--quiet"]);
    let st = status_json(&t, &ws);
    assert_eq!(st["totals"]["complete"], 2, "{st}");
    for (k, d) in dirs.iter().enumerate() {
        let refp = t.join(&format!("ref-{k}.mcap"));
        reference(&t, d, target_of(d), &refp);
        same_bytes(&d.join("run.mcap"), &refp);
        let log = std::fs::read_to_string(d.join("point.log")).unwrap();
        assert!(log.contains("(SIGTERM)"), "{log}");
    }
    // Nothing left to run.
    let r = ok(&t, &["study", "run", s(&ws), "--quiet"]);
    assert!(r.stderr.contains("0 of 2 points to run"), "{}", r.stderr);
}

#[test]
fn a_damaged_recording_is_shown_then_recovered_and_finished_saying_so() {
    let t = TmpDir::new("study-damaged");
    let f = tiny_study(
        &t,
        "dmg",
        "[run]\ntransits = 3\n[axes]\nreynolds = [300.0]\nseeds = [3]\n",
    );
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let dir = point_dirs(&ws).remove(0);
    ok(&t, &["study", "run-point", s(&dir)]);
    let good = std::fs::read(dir.join("run.mcap")).unwrap();
    // Flip bytes in the middle of the data (inside a chunk).
    let mut bad = good.clone();
    let mid = bad.len() / 2;
    for b in &mut bad[mid..mid + 8] {
        *b ^= 0x5a;
    }
    std::fs::write(dir.join("run.mcap"), &bad).unwrap();
    let st = status_json(&t, &ws);
    assert_eq!(st["points"][0]["state"], "corrupt", "{st}");
    let txt = ok(&t, &["study", "status", s(&ws)]);
    assert!(txt.stdout.contains("CORRUPT"), "{}", txt.stdout);
    let r = ok(&t, &["study", "run-point", s(&dir)]);
    for n in [
        "damaged",
        "run.mcap.damaged-1",
        "recovered its intact part",
        "resumed",
    ] {
        assert!(
            r.stderr.contains(n)
                || std::fs::read_to_string(dir.join("point.log"))
                    .unwrap()
                    .contains(n),
            "lacks {n:?}:\n{}",
            r.stderr
        );
    }
    assert_eq!(std::fs::read(dir.join("run.mcap.damaged-1")).unwrap(), bad);
    assert!(
        std::fs::read(dir.join("run.mcap")).unwrap() == good,
        "the repaired run differs from the original"
    );
    let st = status_json(&t, &ws);
    assert_eq!(st["points"][0]["state"], "complete", "{st}");
    // A partial cut mid-chunk (a runner killed hard) resumes from its last checkpoint.
    std::fs::remove_file(dir.join("run.mcap")).unwrap();
    std::fs::remove_file(dir.join("analysis.json")).unwrap();
    std::fs::write(dir.join("run.mcap.partial"), &good[..good.len() * 2 / 3]).unwrap();
    let st = status_json(&t, &ws);
    assert_eq!(st["points"][0]["state"], "stopped", "{st}");
    ok(&t, &["study", "run-point", s(&dir)]);
    assert!(std::fs::read(dir.join("run.mcap")).unwrap() == good);
}

/// Unmounts the test's small file system when the test ends.
struct Mount(PathBuf);

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_stops_a_point_resumably_and_the_runner_goes_on() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        let msg = "*** DISK-FULL TEST NOT RUN: mounting a small tmpfs needs root ***";
        eprintln!("\n\n{msg}\n\n");
        assert!(std::env::var("CI").as_deref() != Ok("true"), "{msg}");
        return;
    }
    let t = TmpDir::new("study-full");
    let f = tiny_study(
        &t,
        "full",
        "[run]\ntransits = 4\n[axes]\nreynolds = [300.0]\nseeds = [1, 2]\n",
    );
    let m = t.join("small");
    std::fs::create_dir_all(&m).unwrap();
    // Room for the workspace and about half of one point's recording.
    let st = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=1m", "tmpfs"])
        .arg(&m)
        .status()
        .unwrap();
    assert!(st.success(), "mount tmpfs failed");
    let _mount = Mount(m.clone());
    let ws = m.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let r = cm(&t, &["study", "run", s(&ws), "--jobs", "1", "--quiet"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(r.stderr.contains("2 points failed"), "{}", r.stderr);
    let dirs = point_dirs(&ws);
    // The runner went on to the second point after the first failed (both
    // are named), the error says why, and the first kept what it had
    // written, resumably.
    for d in &dirs {
        let id = d.file_name().unwrap().to_str().unwrap();
        assert!(r.stderr.contains(id), "{id} not attempted:\n{}", r.stderr);
    }
    let logs: String = dirs
        .iter()
        .map(|d| std::fs::read_to_string(d.join("point.log")).unwrap_or_default())
        .collect();
    assert!(logs.contains("No space left on device"), "{logs}");
    let partials: Vec<&PathBuf> = dirs
        .iter()
        .filter(|d| d.join("run.mcap.partial").exists())
        .collect();
    assert!(!partials.is_empty(), "no partial kept");
    // (A point whose directory had no room even for its status is, as far
    // as the workspace can tell, not started.)
    let stj = status_json(&t, &ws);
    for p in stj["points"].as_array().unwrap() {
        assert!(
            ["stopped", "failed", "not_started"].contains(&p["state"].as_str().unwrap()),
            "{stj}"
        );
    }
    assert!(
        stj["points"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["step"].as_u64().unwrap_or(0) > 0),
        "nothing kept: {stj}"
    );
    // More room: the same command finishes both, as if nothing had happened.
    let st = Command::new("mount")
        .args(["-o", "remount,size=64m"])
        .arg(&m)
        .status()
        .unwrap();
    assert!(st.success());
    ok(&t, &["study", "run", s(&ws), "--quiet"]);
    let stj = status_json(&t, &ws);
    assert_eq!(stj["totals"]["complete"], 2, "{stj}");
    for (k, d) in dirs.iter().enumerate() {
        let refp = t.join(&format!("ref-{k}.mcap"));
        reference(&t, d, target_of(d), &refp);
        same_bytes(&d.join("run.mcap"), &refp);
    }
}

/// Whether row's condition `[pointer, op, value]` holds for a state point.
fn holds(cond: &toml::Value, sp: &serde_json::Value) -> bool {
    let c = cond.as_array().unwrap();
    let (ptr, op, want) = (c[0].as_str().unwrap(), c[1].as_str().unwrap(), &c[2]);
    assert_eq!(op, "==");
    let have = sp
        .pointer(ptr)
        .unwrap_or_else(|| panic!("{ptr} missing in {sp}"));
    match want {
        toml::Value::Float(f) => have.as_f64() == Some(*f) && have.is_f64(),
        toml::Value::Integer(i) => have.as_i64() == Some(*i) && have.is_i64(),
        toml::Value::Boolean(b) => have.as_bool() == Some(*b),
        toml::Value::String(s) => have.as_str() == Some(s.as_str()),
        other => panic!("unexpected condition value {other}"),
    }
}

#[test]
fn the_workflow_groups_short_points_and_gives_every_point_one_record_job_class() {
    let t = TmpDir::new("study-workflow");
    let ws = t.join("paper");
    ok(
        &t,
        &[
            "study",
            "init",
            s(&repo().join("studies/paper.toml")),
            "-w",
            s(&ws),
        ],
    );
    let wf: toml::Table = std::fs::read_to_string(ws.join("workflow.toml"))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(
        wf["workspace"]["value_file"].as_str(),
        Some("signac_statepoint.json")
    );
    let actions = wf["action"].as_array().unwrap();
    let records: Vec<&toml::Value> = actions
        .iter()
        .filter(|a| {
            a.get("name").and_then(|n| n.as_str()) == Some("record") || a.get("from").is_some()
        })
        .collect();
    let analyze = actions
        .iter()
        .find(|a| a.get("name").and_then(|n| n.as_str()) == Some("analyze"))
        .unwrap();
    assert_eq!(
        analyze["previous_actions"].as_array().unwrap()[0].as_str(),
        Some("record")
    );
    assert_eq!(
        analyze["products"].as_array().unwrap()[0].as_str(),
        Some("analysis.json")
    );
    assert!(records.len() >= 3, "{records:?}");
    assert_eq!(
        records[0]["products"].as_array().unwrap()[0].as_str(),
        Some("run.mcap")
    );
    assert!(records[0]["command"]
        .as_str()
        .unwrap()
        .contains("study run-point --record-only"));
    // The first element groups the short points, the others run alone.
    assert!(records[0]["group"]["maximum_size"].as_integer().unwrap() > 1);
    for r in &records[1..] {
        assert_eq!(r["group"]["maximum_size"].as_integer(), Some(1));
        assert!(r["resources"]["walltime"]["per_submission"].is_str());
    }
    // Every point is in exactly one element; R = 1000 at rho_v = 0.1 in 2D
    // is short, R = 50 long.
    for d in point_dirs(&ws) {
        let sp: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join("signac_statepoint.json")).unwrap(),
        )
        .unwrap();
        let matching: Vec<usize> = records
            .iter()
            .enumerate()
            .filter(|(_, r)| {
                r["group"]["include"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|inc| inc["all"].as_array().unwrap().iter().all(|c| holds(c, &sp)))
            })
            .map(|(k, _)| k)
            .collect();
        assert_eq!(matching.len(), 1, "{sp}: {matching:?}");
        // (At 1e7 particle-steps/s: about 4 minutes.)
        if sp["dim"] == 2 && sp["reynolds"] == 1000.0 && sp["volume_fraction"] == 0.1 {
            assert_eq!(matching[0], 0, "{sp}");
        }
        if sp["reynolds"] == 50.0 {
            assert_ne!(matching[0], 0, "{sp}");
        }
    }
}

#[test]
fn a_base_config_file_with_overrides_is_found_next_to_the_study_file() {
    let t = TmpDir::new("study-base");
    let sub = t.join("studies");
    std::fs::create_dir_all(&sub).unwrap();
    std::fs::write(
        sub.join("base.toml"),
        chanmix::config::RunConfig::preset_text("quick-2d").unwrap(),
    )
    .unwrap();
    let f = sub.join("b.toml");
    std::fs::write(
        &f,
        "name = \"b\"\n[base]\nconfig = \"base.toml\"\nset = [\"numerics.skin=0.5\"]\n[run]\ntransits = 1.5\nsteady_after = 0.5\n[record]\nframe_every = \"0.25 transit\"\n[axes]\nreynolds = [1000]\n\"numerics.dt\" = [1e-7, 5e-8]\n",
    )
    .unwrap();
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let dirs = point_dirs(&ws);
    assert_eq!(dirs.len(), 2);
    let mut dts = Vec::new();
    for d in &dirs {
        let cfg = chanmix::config::RunConfig::from_toml_with(
            &std::fs::read_to_string(d.join("config.toml")).unwrap(),
            &[],
        )
        .unwrap();
        assert_eq!(cfg.numerics.skin, 0.5);
        assert_eq!(cfg.turbulence.reynolds, 1000.0);
        let sp: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join("signac_statepoint.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(sp["numerics"]["dt"].as_f64(), Some(cfg.numerics.dt));
        assert_eq!(sp["reynolds"], 1000.0);
        dts.push(cfg.numerics.dt);
    }
    dts.sort_by(f64::total_cmp);
    assert_eq!(dts, vec![5e-8, 1e-7]);
    // A missing base file is named.
    std::fs::remove_file(sub.join("base.toml")).unwrap();
    let r = cm(&t, &["study", "init", s(&f), "-w", s(&t.join("ws2"))]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("base.toml"), "{}", r.stderr);
}

/// The base of the small studies below: a 1 mm x 0.5 mm quick-2d box,
/// one transit (a point records and analyses in about a second).
const SMALL: &str = "set = [\"domain.lx=0.001\", \"domain.ly=0.0005\", \"record.grid=[20, 10]\"]\n";

/// A small study with `seeds`, analysis lateral intervals `ny` and
/// `steady_after` transits; `record` is extra `[record]` text.
fn small_study(t: &TmpDir, name: &str, seeds: &str, ny: u32, steady: f64, record: &str) -> PathBuf {
    tiny_study(
        t,
        name,
        &format!(
            "{SMALL}[run]\ntransits = 1\nsteady_after = {steady:?}\n[record]\ncheckpoint_every = \"0.25 transit\"\n{record}[analysis]\nny = {ny}\n[axes]\nreynolds = [300.0]\nseeds = {seeds}\n"
        ),
    )
}

/// The point directory whose state point has this seed.
fn point_with_seed(ws: &Path, seed: i64) -> PathBuf {
    point_dirs(ws)
        .into_iter()
        .find(|d| {
            let sp: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(d.join("signac_statepoint.json")).unwrap(),
            )
            .unwrap();
            sp["seed"].as_i64() == Some(seed)
        })
        .unwrap()
}

/// The state of the point `dir` in `study status --format json`.
fn point_status(t: &TmpDir, ws: &Path, dir: &Path) -> serde_json::Value {
    let id = dir.file_name().unwrap().to_str().unwrap();
    status_json(t, ws)["points"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["id"] == id)
        .cloned()
        .unwrap()
}

/// Holds a point's lock from this process, as a runner elsewhere would.
fn hold_lock(dir: &Path) -> std::fs::File {
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(dir.join(".lock"))
        .unwrap();
    f.try_lock().expect("the point's lock is free");
    f
}

fn report_points(t: &TmpDir, ws: &Path) -> Vec<serde_json::Value> {
    let out = t.join("report");
    ok(t, &["study", "report", s(ws), "-o", s(&out)]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    v["points"].as_array().unwrap().clone()
}

fn report_row(rows: &[serde_json::Value], dir: &Path) -> serde_json::Value {
    let id = dir.file_name().unwrap().to_str().unwrap();
    rows.iter().find(|r| r["id"] == id).cloned().unwrap()
}

#[test]
fn a_point_whose_config_disagrees_with_its_state_point_or_the_study_is_refused() {
    let t = TmpDir::new("study-inconsistent");
    let f = small_study(
        &t,
        "incons",
        "[1, 2]",
        10,
        0.5,
        "frame_every = \"0.25 transit\"\n",
    );
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let p1 = point_with_seed(&ws, 1);
    let cfg_path = p1.join("config.toml");
    let original = std::fs::read_to_string(&cfg_path).unwrap();
    // Labelled seed 1, rho_v 0.2; edited to seed 2, rho_v 0.1.
    let mut cfg: toml::Table = original.parse().unwrap();
    let rho = cfg["particles"]["volume_fraction"].as_float().unwrap();
    cfg.insert("seed".into(), toml::Value::Integer(2));
    cfg["particles"]
        .as_table_mut()
        .unwrap()
        .insert("volume_fraction".into(), toml::Value::Float(rho / 2.0));
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let r = cm(&t, &["study", "run-point", s(&p1)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    for n in [
        "config.toml has seed = 2".to_string(),
        "make it 1".to_string(),
        format!(
            "config.toml has particles.volume_fraction = {:?}",
            rho / 2.0
        ),
        format!("make it {rho:?}"),
        "study init".to_string(),
        "--force".to_string(),
    ] {
        assert!(r.stderr.contains(&n), "lacks {n:?}:\n{}", r.stderr);
    }
    assert!(!p1.join("run.mcap").exists() && !p1.join("run.mcap.partial").exists());
    let st = point_status(&t, &ws, &p1);
    assert_eq!(st["state"], "inconsistent", "{st}");
    assert!(st["error"].as_str().unwrap().contains("seed = 2"), "{st}");
    let txt = ok(&t, &["study", "status", s(&ws)]);
    assert!(txt.stdout.contains("INCONSISTENT"), "{}", txt.stdout);
    // The runner runs the other point and fails this one.
    let r = cm(&t, &["study", "run", s(&ws), "--quiet"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(!p1.join("run.mcap").exists());
    let rows = report_points(&t, &ws);
    let row = report_row(&rows, &p1);
    assert_eq!(row["state"], "inconsistent", "{row}");
    assert!(
        row["excluded"].as_str().unwrap().contains("inconsistent"),
        "{row}"
    );
    assert_eq!(
        report_row(&rows, &point_with_seed(&ws, 2))["excluded"],
        serde_json::Value::Null
    );
    // A value that only the study file sets (a [record] cadence) is checked too.
    let mut cfg: toml::Table = original.parse().unwrap();
    cfg["record"]
        .as_table_mut()
        .unwrap()
        .insert("frame_every".into(), toml::Value::Integer(777));
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let r = cm(&t, &["study", "run-point", s(&p1)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("config.toml has record.frame_every = 777"),
        "{}",
        r.stderr
    );
    // The repair the message names: the study rewrites the configuration.
    ok(&t, &["study", "init", s(&f), "-w", s(&ws), "--force"]);
    assert_eq!(std::fs::read_to_string(&cfg_path).unwrap(), original);
    ok(&t, &["study", "run-point", s(&p1)]);
    assert_eq!(point_status(&t, &ws, &p1)["state"], "complete");
}

#[test]
fn a_changed_analysis_or_steady_start_makes_the_points_analyse_again_from_their_recordings() {
    let t = TmpDir::new("study-reanalyse");
    let f = small_study(&t, "rean", "[1, 2]", 10, 0.5, "");
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    ok(&t, &["study", "run", s(&ws), "--quiet"]);
    let read = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(d.join("analysis.json")).unwrap()).unwrap()
    };
    let intervals = |a: &serde_json::Value| {
        let mut v: Vec<u64> = a["measures"]["intervals"]
            .as_array()
            .unwrap()
            .iter()
            .map(|i| i["interval"].as_u64().unwrap())
            .collect();
        v.sort();
        v.dedup();
        v.len()
    };
    let dirs = point_dirs(&ws);
    let before: Vec<(Vec<u8>, serde_json::Value)> = dirs
        .iter()
        .map(|d| (std::fs::read(d.join("run.mcap")).unwrap(), read(d)))
        .collect();
    for (_, a) in &before {
        assert_eq!(intervals(a), 10);
    }
    // ny 10 -> 5 and steady_after 0.5 -> 0.25: the configurations are the same.
    // The first point is held by a runner meanwhile: init leaves its files alone.
    let f2 = small_study(&t, "rean", "[1, 2]", 5, 0.25, "");
    let lock = hold_lock(&dirs[0]);
    let r = ok(&t, &["study", "init", s(&f2), "-w", s(&ws), "--force"]);
    lock.unlock().unwrap();
    drop(lock);
    assert!(r.stderr.contains("2 unchanged"), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("1 point(s) were analysed with another [analysis]"),
        "{}",
        r.stderr
    );
    // The other's analysis is moved aside by init; the held one's is found out of date.
    assert!(!dirs[1].join("analysis.json").exists());
    assert!(dirs[1].join("analysis.json.old-1").is_file());
    let st = point_status(&t, &ws, &dirs[1]);
    assert_eq!(st["state"], "recorded", "{st}");
    let st = point_status(&t, &ws, &dirs[0]);
    assert_eq!(st["state"], "recorded", "{st}");
    let note = st["note"].as_str().unwrap();
    assert!(
        note.contains("out of date") && note.contains("ny = 10"),
        "{st}"
    );
    assert!(note.contains("run.steady_after"), "{st}");
    let txt = ok(&t, &["study", "status", s(&ws)]);
    assert!(txt.stdout.contains("needs analysis"), "{}", txt.stdout);
    // The report shows no analysis of the old geometry beside the new study file.
    let rows = report_points(&t, &ws);
    for row in &rows {
        assert!(row["excluded"].is_string(), "{row}");
        assert_eq!(row["slope"], serde_json::Value::Null, "{row}");
    }
    let row = report_row(&rows, &dirs[0]);
    assert!(
        row["excluded"].as_str().unwrap().contains("out of date"),
        "{row}"
    );
    ok(&t, &["study", "run", s(&ws), "--quiet"]);
    for (d, (mcap, old)) in dirs.iter().zip(&before) {
        let a = read(d);
        assert_eq!(intervals(&a), 5, "{}", d.display());
        // The analysis starts after half as many steps (on the sampling grid).
        let step = |v: &serde_json::Value, k: &str| v.pointer(k).unwrap().as_u64().unwrap();
        let (f_old, f_new) = (step(old, "/from_step"), step(&a, "/from_step"));
        let (s_old, s_new) = (
            step(old, "/study_inputs/from_step"),
            step(&a, "/study_inputs/from_step"),
        );
        assert!((2 * s_new).abs_diff(s_old) <= 1, "{s_old} -> {s_new}");
        assert!(f_new < f_old, "{f_old} -> {f_new}");
        // Analysed again from the same recording, not recorded again.
        assert!(std::fs::read(d.join("run.mcap")).unwrap() == *mcap);
        let log = std::fs::read_to_string(d.join("point.log")).unwrap();
        assert_eq!(log.matches("started at step 0").count(), 1, "{log}");
        // The old analysis is kept aside.
        let kept: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("analysis.json.old-1")).unwrap())
                .unwrap();
        assert_eq!(kept["from_step"], old["from_step"]);
        assert_eq!(point_status(&t, &ws, d)["state"], "complete");
    }
    let r = ok(&t, &["study", "run", s(&ws), "--quiet"]);
    assert!(r.stderr.contains("0 of 2 points to run"), "{}", r.stderr);
}

#[test]
fn a_truncated_analysis_is_shown_as_needing_analysis_and_redone_from_the_recording() {
    let t = TmpDir::new("study-badanalysis");
    let f = small_study(&t, "trunc", "[1]", 10, 0.5, "");
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    ok(&t, &["study", "run", s(&ws), "--quiet"]);
    let d = point_dirs(&ws).remove(0);
    let good = std::fs::read(d.join("analysis.json")).unwrap();
    let mcap = std::fs::read(d.join("run.mcap")).unwrap();
    std::fs::write(d.join("analysis.json"), &good[..1000]).unwrap();
    let st = point_status(&t, &ws, &d);
    assert_eq!(st["state"], "recorded", "{st}");
    assert!(
        st["note"].as_str().unwrap().contains("cannot be used"),
        "{st}"
    );
    let txt = ok(&t, &["study", "status", s(&ws)]);
    assert!(txt.stdout.contains("needs analysis"), "{}", txt.stdout);
    let row = report_row(&report_points(&t, &ws), &d);
    assert!(
        row["excluded"].as_str().unwrap().contains("run-point"),
        "{row}"
    );
    // What the report tells the user to do works: the analysis is redone,
    // the recording kept, the damaged file moved aside.
    let r = ok(&t, &["study", "run-point", s(&d)]);
    assert!(!r.stderr.contains("nothing to do"), "{}", r.stderr);
    assert!(r.stderr.contains("analysis.json.old-1"), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("analysed; the recording was complete already"),
        "{}",
        r.stderr
    );
    assert_eq!(
        std::fs::read(d.join("analysis.json.old-1")).unwrap(),
        &good[..1000]
    );
    assert!(std::fs::read(d.join("run.mcap")).unwrap() == mcap);
    assert!(std::fs::read(d.join("analysis.json")).unwrap() == good);
    assert_eq!(point_status(&t, &ws, &d)["state"], "complete");
    assert_eq!(
        report_row(&report_points(&t, &ws), &d)["excluded"],
        serde_json::Value::Null
    );
}

#[test]
fn a_recording_without_mcap_magic_is_moved_aside_and_the_point_restarted() {
    let t = TmpDir::new("study-nomagic");
    let f = small_study(&t, "nomagic", "[1, 2]", 10, 0.5, "");
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let (a, b) = (point_with_seed(&ws, 1), point_with_seed(&ws, 2));
    // A zero-filled complete file and an empty partial (a crash before the
    // data reached the disk).
    std::fs::write(a.join("run.mcap"), vec![0u8; 300_000]).unwrap();
    std::fs::write(b.join("run.mcap.partial"), b"").unwrap();
    for d in [&a, &b] {
        let st = point_status(&t, &ws, d);
        assert_eq!(st["state"], "corrupt", "{st}");
    }
    let txt = ok(&t, &["study", "status", s(&ws)]);
    assert!(
        txt.stdout.contains("run-point recovers or restarts it"),
        "{}",
        txt.stdout
    );
    // As the status promises: moved aside (kept) and started again.
    for (d, name, bytes) in [(&a, "run.mcap", 300_000u64), (&b, "run.mcap.partial", 0)] {
        let r = ok(&t, &["study", "run-point", s(d)]);
        assert!(r.stderr.contains("not an MCAP file"), "{}", r.stderr);
        let aside = d.join(format!("{name}.damaged-1"));
        assert_eq!(std::fs::metadata(&aside).unwrap().len(), bytes);
        assert_eq!(point_status(&t, &ws, d)["state"], "complete");
        let r = ok(&t, &["study", "run-point", s(d)]);
        assert!(r.stderr.contains("complete already"), "{}", r.stderr);
    }
}

#[test]
fn nothing_is_written_outside_the_workspace_through_a_link_in_a_point() {
    let t = TmpDir::new("study-links");
    let f = small_study(&t, "links", "[1]", 10, 0.5, "");
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let d = point_dirs(&ws).remove(0);
    let outside = t.join("outside");
    std::fs::create_dir_all(&outside).unwrap();
    let notes = outside.join("notes.txt");
    std::fs::write(&notes, "precious line\n").unwrap();
    // A log linked elsewhere: refused, by run-point and by the runner.
    std::os::unix::fs::symlink(&notes, d.join("point.log")).unwrap();
    let r = cm(&t, &["study", "run-point", s(&d)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("point.log") && r.stderr.contains("symbolic link"),
        "{}",
        r.stderr
    );
    let r = cm(&t, &["study", "run", s(&ws), "--quiet"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert!(
        r.stderr.contains("point.log") && r.stderr.contains("symbolic link"),
        "{}",
        r.stderr
    );
    assert_eq!(point_status(&t, &ws, &d)["state"], "inconsistent");
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "precious line\n");
    assert!(!d.join("run.mcap").exists() && !d.join("run.mcap.partial").exists());
    std::fs::remove_file(d.join("point.log")).unwrap();
    // A lock linked to a file elsewhere: its target is not created.
    let target = outside.join("created-by-lock");
    let _ = std::fs::remove_file(d.join(".lock"));
    std::os::unix::fs::symlink(&target, d.join(".lock")).unwrap();
    let r = cm(&t, &["study", "run-point", s(&d)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains(".lock") && r.stderr.contains("symbolic link"),
        "{}",
        r.stderr
    );
    assert!(
        std::fs::symlink_metadata(&target).is_err(),
        "the lock's target was created"
    );
    std::fs::remove_file(d.join(".lock")).unwrap();
    // The partial of an atomic write (the one output protocol's
    // `<name>.partial`) linked elsewhere: refused naming it, never written
    // through; once it is gone the point runs.
    std::os::unix::fs::symlink(&notes, d.join("status.json.partial")).unwrap();
    let r = cm(&t, &["study", "run-point", s(&d)]);
    assert_ne!(r.code, Some(0), "{}", r.stderr);
    assert!(
        r.stderr.contains("status.json.partial") && r.stderr.contains("symbolic link"),
        "{}",
        r.stderr
    );
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "precious line\n");
    std::fs::remove_file(d.join("status.json.partial")).unwrap();
    ok(&t, &["study", "run-point", s(&d)]);
    assert_eq!(std::fs::read_to_string(&notes).unwrap(), "precious line\n");
    assert!(std::fs::symlink_metadata(d.join("status.json"))
        .unwrap()
        .is_file());
    assert_eq!(point_status(&t, &ws, &d)["state"], "complete");
    assert_eq!(std::fs::read_dir(&outside).unwrap().count(), 1);
}

#[test]
fn a_point_locked_by_another_process_is_running_elsewhere_never_complete() {
    let t = TmpDir::new("study-elsewhere");
    let f = small_study(&t, "elsewhere", "[1, 2]", 10, 0.5, "");
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let (a, b) = (point_with_seed(&ws, 1), point_with_seed(&ws, 2));
    let lock = hold_lock(&a);
    let r = cm(&t, &["study", "run", s(&ws), "--quiet"]);
    assert_eq!(r.code, Some(5), "{}", r.stderr);
    assert!(
        r.stderr
            .contains("1 of 2 points complete, 1 running elsewhere"),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains(a.file_name().unwrap().to_str().unwrap()),
        "{}",
        r.stderr
    );
    assert!(!a.join("run.mcap").exists());
    assert_eq!(point_status(&t, &ws, &a)["state"], "running");
    assert_eq!(point_status(&t, &ws, &b)["state"], "complete");
    // run-point (row's command) says so in its exit code too.
    let r = cm(&t, &["study", "run-point", s(&a), s(&b)]);
    assert_eq!(r.code, Some(5), "{}", r.stderr);
    assert!(
        r.stderr.contains("another runner holds its lock"),
        "{}",
        r.stderr
    );
    lock.unlock().unwrap();
    drop(lock);
    let r = ok(&t, &["study", "run", s(&ws), "--quiet"]);
    assert!(
        r.stderr
            .contains("2 of 2 points complete, 0 running elsewhere"),
        "{}",
        r.stderr
    );
}

#[test]
fn init_force_changes_nothing_while_a_runner_holds_a_point_it_would_move_aside() {
    let t = TmpDir::new("study-initbusy");
    let f = small_study(
        &t,
        "initbusy",
        "[1, 2]",
        10,
        0.5,
        "frame_every = \"0.25 transit\"\n",
    );
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    ok(&t, &["study", "run", s(&ws), "--quiet"]);
    let (a, b) = (point_with_seed(&ws, 1), point_with_seed(&ws, 2));
    let study_before = std::fs::read(ws.join("study.toml")).unwrap();
    let cfg_before = std::fs::read(b.join("config.toml")).unwrap();
    let f2 = small_study(
        &t,
        "initbusy",
        "[1, 2]",
        10,
        0.5,
        "frame_every = \"0.2 transit\"\n",
    );
    let lock = hold_lock(&a);
    let r = cm(&t, &["study", "init", s(&f2), "-w", s(&ws), "--force"]);
    assert_eq!(r.code, Some(5), "{}", r.stderr);
    assert!(r.stderr.contains("being run"), "{}", r.stderr);
    assert!(
        r.stderr.contains(a.file_name().unwrap().to_str().unwrap()),
        "{}",
        r.stderr
    );
    // Nothing moved, nothing rewritten, in either point.
    for d in [&a, &b] {
        assert!(!d.join("superseded-1").exists(), "{}", d.display());
        assert!(d.join("run.mcap").is_file() && d.join("analysis.json").is_file());
    }
    assert_eq!(std::fs::read(ws.join("study.toml")).unwrap(), study_before);
    assert_eq!(std::fs::read(b.join("config.toml")).unwrap(), cfg_before);
    lock.unlock().unwrap();
    drop(lock);
    let r = ok(&t, &["study", "init", s(&f2), "-w", s(&ws), "--force"]);
    assert!(r.stderr.contains("2 changed"), "{}", r.stderr);
    for d in [&a, &b] {
        assert!(d.join("superseded-1/run.mcap").is_file(), "{}", d.display());
    }
}

#[test]
fn a_dropped_point_lock_is_free_at_once_while_other_threads_spawn_processes() {
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    use std::sync::Arc;
    let t = TmpDir::new("study-lockspawn");
    let f = small_study(&t, "lockspawn", "[1]", 10, 0.5, "");
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    let dir = point_dirs(&ws).remove(0);
    let (_, p) = chanmix::study::Workspace::of_point(&dir).unwrap();
    // Each spawn forks this process: the child holds a duplicate of every
    // descriptor open at that moment, a held lock's included, until exec.
    let stop = Arc::new(AtomicBool::new(false));
    let spawned = Arc::new(AtomicU64::new(0));
    let spawners: Vec<_> = (0..2)
        .map(|_| {
            let stop = stop.clone();
            let spawned = spawned.clone();
            std::thread::spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let _ = Command::new("true").stdin(Stdio::null()).status();
                    spawned.fetch_add(1, Ordering::Relaxed);
                }
            })
        })
        .collect();
    // The rounds must overlap the spawning: go on until both spawners have
    // forked a good many children (a loaded machine starts threads late;
    // counting rounds alone once let all 400 finish before the first fork).
    let mut held_on = Vec::new();
    let mut rounds = 0u64;
    let t0 = std::time::Instant::now();
    while rounds < 400 || spawned.load(Ordering::Relaxed) < 200 {
        assert!(
            t0.elapsed().as_secs() < 120,
            "the spawners forked only {} children in 120 s",
            spawned.load(Ordering::Relaxed)
        );
        let lock = chanmix::study::workspace::try_lock_point(&p)
            .unwrap()
            .expect("the lock is free");
        drop(lock);
        if chanmix::study::workspace::try_lock_point(&p)
            .unwrap()
            .is_none()
        {
            held_on.push(rounds);
        }
        rounds += 1;
    }
    stop.store(true, Ordering::Relaxed);
    for h in spawners {
        h.join().unwrap();
    }
    assert!(
        held_on.is_empty(),
        "a dropped lock was still held (by a child forked meanwhile) in rounds {held_on:?} of {rounds}"
    );
}

#[test]
fn compare_tables_one_axis_against_its_reference_from_the_points_own_numbers() {
    let t = TmpDir::new("study-compare");
    let f = tiny_study(
        &t,
        "cmp",
        "[run]\ntransits = 2\n[axes]\nreynolds = [1000.0]\n\"numerics.integrator\" = [\"fixed\", \"multistep\"]\nseeds = [1, 2, 3]\n",
    );
    let ws = t.join("ws");
    ok(&t, &["study", "init", s(&f), "-w", s(&ws)]);
    ok(&t, &["study", "run", s(&ws), "--jobs", "2", "--quiet"]);
    let out = t.join("cmp-out");
    let r = ok(
        &t,
        &[
            "study",
            "compare",
            s(&ws),
            "--by",
            "numerics.integrator",
            "-o",
            s(&out),
        ],
    );
    assert!(
        r.stdout.contains("numerics.integrator against \"fixed\""),
        "{}",
        r.stdout
    );
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("compare.json")).unwrap()).unwrap();
    assert_eq!(c["used"], 6);
    assert_eq!(c["values"], serde_json::json!(["\"multistep\""]));
    let rows = c["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 9, "one group, nine quantities");
    // The table's numbers are the points' own: the mean and the seeds'
    // standard error of each value's analysis.json, recomputed here.
    let mut slopes: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    let mut collisions: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    for d in point_dirs(&ws) {
        let sp: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(d.join("signac_statepoint.json")).unwrap(),
        )
        .unwrap();
        let a: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("analysis.json")).unwrap())
                .unwrap();
        let which = sp["numerics"]["integrator"].as_str().unwrap().to_string();
        slopes
            .entry(which.clone())
            .or_default()
            .push(a["measures"]["lambda_fit"]["slope"].as_f64().unwrap());
        let dy = &a["dynamics"];
        // A box of particles that is replaced once per transit, and collides.
        let outflow = dy["outflow_per_particle_per_transit"].as_f64().unwrap();
        assert!((0.5..1.5).contains(&outflow), "{outflow}");
        collisions
            .entry(which)
            .or_default()
            .push(dy["collisions_per_particle_per_transit"].as_f64().unwrap());
    }
    let mean_se = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
        (m, (var / n).sqrt())
    };
    let row = |q: &str| rows.iter().find(|r| r["quantity"] == q).unwrap().clone();
    for (q, by) in [
        ("dLambda/dx", &slopes),
        ("collisions per particle per transit", &collisions),
    ] {
        let r = row(q);
        for (side, which) in [("reference", "fixed"), ("other", "multistep")] {
            let (m, se) = mean_se(&by[which]);
            let v = r[side]["value"].as_f64().unwrap();
            let e = r[side]["se"].as_f64().unwrap();
            assert!((v - m).abs() <= 1e-12 * m.abs(), "{q} {side}: {v} vs {m}");
            assert!(
                (e - se).abs() <= 1e-9 * se.abs().max(1e-300),
                "{q} {side}: {e} vs {se}"
            );
        }
        assert_eq!(r["seeds"], serde_json::json!([3, 3]));
        let z = r["z"].as_f64().unwrap();
        assert_eq!(r["agree"].as_bool().unwrap(), z.abs() <= 2.0);
    }
    // The cost row is reported, never judged.
    let cost = row("wall time per transit");
    assert!(cost["reference"]["value"].as_f64().unwrap() > 0.0 && cost["agree"].is_null());
    assert!(
        std::fs::read_to_string(out.join("compare.csv"))
            .unwrap()
            .lines()
            .count()
            == 10
    );
    // An analysis written before the counter rates: read from the
    // recording, the same numbers.
    let d0 = &point_dirs(&ws)[0];
    let mut a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d0.join("analysis.json")).unwrap()).unwrap();
    a.as_object_mut().unwrap().remove("dynamics");
    std::fs::write(d0.join("analysis.json"), serde_json::to_string(&a).unwrap()).unwrap();
    let r2 = ok(
        &t,
        &[
            "study",
            "compare",
            s(&ws),
            "--by",
            "numerics.integrator",
            "--format",
            "json",
        ],
    );
    let c2: serde_json::Value = serde_json::from_str(&r2.stdout).unwrap();
    assert_eq!(c2["rows"], c["rows"]);
    assert!(
        r2.stdout.contains("1 analysis.json file(s) predate"),
        "{}",
        r2.stdout
    );
    // Bad axes and references are named.
    let r = cm(&t, &["study", "compare", s(&ws), "--by", "reynolds"]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("--by") && r.stderr.contains("two or more"),
        "{}",
        r.stderr
    );
    let r = cm(
        &t,
        &[
            "study",
            "compare",
            s(&ws),
            "--by",
            "numerics.integrator",
            "--reference",
            "rk4",
        ],
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(
        r.stderr.contains("--reference = rk4") && r.stderr.contains("\"multistep\""),
        "{}",
        r.stderr
    );
}
