//! The reproduction report end to end: a tiny study is run, reported, and
//! the page is opened in a real browser (Debian chromium, headless, driven
//! by selenium from PyPI; both installed by the test): every figure
//! renders, no console error, one claims row per claim, a non-blank
//! screenshot. Then the bad inputs: a single-R study, a failed analysis, a
//! study still running, an empty workspace.

use crate::{apt, cli, python, rec};
use cli::{cm, ok, repo, s};
use rec::TmpDir;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A 2 x 0.5 mm channel of the paper's model (about 320 particles): R = 300,
/// 500, 1000 and the contacts-off control at 1000, one seed; `reynolds`
/// replaces the R list.
fn tiny(t: &TmpDir, name: &str, reynolds: &str) -> PathBuf {
    let p = t.join(&format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            r#"name = "{name}"
[base]
preset = "paper-2d"
set = ["domain.lx=0.002", "domain.ly=0.0005", "record.grid=[20, 10]"]
[run]
transits = 3
steady_after = 1
[record]
frame_every = "0.1 transit"
tracer_every = "0.5 transit"
checkpoint_every = "0.5 transit"
[analysis]
ny = 10
[[axes]]
reynolds = {reynolds}
volume_fraction = [0.2]
seeds = [1]
[[axes]]
reynolds = [1000.0]
volume_fraction = [0.2]
"physics.contacts" = [false]
seeds = [1]
"#
        ),
    )
    .unwrap();
    p
}

fn run_study(t: &TmpDir, name: &str, reynolds: &str) -> PathBuf {
    let ws = t.join(name);
    ok(
        t,
        &["study", "init", s(&tiny(t, name, reynolds)), "-w", s(&ws)],
    );
    ok(t, &["study", "run", s(&ws), "--quiet"]);
    ws
}

fn report_json(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

fn verdicts(v: &serde_json::Value) -> Vec<String> {
    v["claims"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["verdict"].as_str().unwrap().to_string())
        .collect()
}

/// `study results` copies the points' small files without recordings; the
/// report of the copy is the report of the workspace, number for number;
/// it refuses a directory it did not make.
fn results_copy_gives_the_same_report(t: &TmpDir, ws: &Path, full: &serde_json::Value) {
    let res = t.join("results");
    let r = ok(t, &["study", "results", s(ws), "-o", s(&res)]);
    assert!(r.stdout.contains("4 complete point(s)"), "{}", r.stdout);
    let mcaps = walk(&res)
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(".mcap"))
        .count();
    assert_eq!(mcaps, 0, "no recording is copied");
    let st = ok(t, &["study", "status", s(&res)]);
    assert!(st.stdout.contains("4 complete"), "{}", st.stdout);
    let out2 = t.join("out-results");
    ok(t, &["study", "report", s(&res), "-o", s(&out2)]);
    let strip = |v: &serde_json::Value| {
        let mut v = v.clone();
        for k in ["made", "workspace"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    assert_eq!(strip(&report_json(&out2)), strip(full));
    assert!(out2.join("fig2_mu.svg").is_file());
    assert!(
        !out2.join("fig1_snapshot.svg").exists(),
        "no frame in a results copy"
    );
    // Again: refreshes its own copy.
    ok(t, &["study", "results", s(ws), "-o", s(&res)]);
    // Never into a directory it did not make.
    let other = t.join("other");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let e = cm(t, &["study", "results", s(ws), "-o", s(&other)]);
    assert_eq!(e.code, Some(2), "{}", e.stderr);
    assert!(e.stderr.contains("not a results copy"), "{}", e.stderr);
    assert_eq!(
        std::fs::read_to_string(other.join("notes.txt")).unwrap(),
        "mine"
    );
}

/// `study import`: a study with other axes (hence other state points and
/// ids) takes the results of the points it shares with `ws` (the same
/// configuration, run length and analysis), refuses a point that holds a
/// run of its own (and keeps its file), leaves the point with no twin to
/// run, and reports the shared points with the same numbers.
fn import_fills_the_shared_points(t: &TmpDir, ws: &Path, full: &serde_json::Value) {
    let text = std::fs::read_to_string(tiny(t, "tiny", "[300.0, 500.0, 1000.0]"))
        .unwrap()
        .replace("name = \"tiny\"", "name = \"other\"")
        .replace(
            "reynolds = [300.0, 500.0, 1000.0]\nvolume_fraction = [0.2]\n",
            "reynolds = [300.0, 500.0, 1000.0]\nvolume_fraction = [0.2]\n\"numerics.integrator\" = [\"fixed\"]\n",
        )
        + "[[axes]]\nreynolds = [300.0]\nvolume_fraction = [0.2]\n\"physics.drag\" = [\"stokes\"]\nseeds = [1]\n";
    let file = t.join("other.toml");
    std::fs::write(&file, text).unwrap();
    let other = t.join("shared");
    ok(t, &["study", "init", s(&file), "-w", s(&other)]);
    // One shared point holds a (damaged) run of its own: left alone.
    let dirs: Vec<PathBuf> = std::fs::read_dir(other.join("workspace"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let busy = dirs
        .iter()
        .find(|d| {
            let sp = std::fs::read_to_string(d.join("signac_statepoint.json")).unwrap();
            sp.contains("500.0")
        })
        .unwrap();
    std::fs::write(busy.join("run.mcap.partial"), b"mine").unwrap();
    let r = ok(t, &["study", "import", s(ws), "--into", s(&other)]);
    assert!(
        r.stdout.contains("imported 3 point(s)") && r.stdout.contains("1 with no point"),
        "{}",
        r.stdout
    );
    assert!(r.stdout.contains("1 left alone"), "{}", r.stdout);
    assert!(r.stderr.contains("left alone"), "{}", r.stderr);
    assert_eq!(
        std::fs::read(busy.join("run.mcap.partial")).unwrap(),
        b"mine"
    );
    // Again: nothing new, nothing replaced.
    let r = ok(t, &["study", "import", s(ws), "--into", s(&other)]);
    assert!(
        r.stdout.contains("imported 0 point(s)") && r.stdout.contains("3 complete already"),
        "{}",
        r.stdout
    );
    let st = ok(t, &["study", "status", s(&other)]);
    assert!(st.stdout.contains("3 complete"), "{}", st.stdout);
    // The imported points' numbers are the source's.
    std::fs::remove_file(busy.join("run.mcap.partial")).unwrap();
    let out = t.join("out-other");
    ok(t, &["study", "report", s(&other), "-o", s(&out)]);
    let o = report_json(&out);
    let slopes = |v: &serde_json::Value| -> Vec<(f64, String, f64)> {
        let mut x: Vec<(f64, String, f64)> = v["points"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["excluded"].is_null())
            .map(|p| {
                (
                    p["reynolds"].as_f64().unwrap(),
                    p["condition"].as_str().unwrap().to_string(),
                    p["slope"].as_f64().unwrap(),
                )
            })
            .collect();
        x.sort_by(|a, b| a.partial_cmp(b).unwrap());
        x
    };
    let mine = slopes(&o);
    assert_eq!(mine.len(), 3, "{mine:?}");
    let theirs = slopes(full);
    for m in &mine {
        assert!(theirs.contains(m), "{m:?} not in {theirs:?}");
    }
    let log = std::fs::read_dir(other.join("workspace"))
        .unwrap()
        .map(|e| e.unwrap().path().join("point.log"))
        .filter(|p| p.is_file())
        .map(|p| std::fs::read_to_string(p).unwrap())
        .collect::<Vec<_>>()
        .join("");
    assert!(log.contains("imported: the results of point"), "{log}");
}

/// Every file under `d`.
fn walk(d: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(d).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

#[test]
fn report_of_a_tiny_study_in_a_real_browser() {
    let t = TmpDir::new("report-browser");
    let ws = run_study(&t, "tiny", "[300.0, 500.0, 1000.0]");
    let out = t.join("out");
    let r = ok(&t, &["study", "report", s(&ws), "-o", s(&out)]);
    println!("{}", r.stdout);
    for f in [
        "report.html",
        "report.md",
        "report.json",
        "claims.csv",
        "tests.csv",
        "groups.csv",
        "points.csv",
        "controls.csv",
        "missing.csv",
        "fig1_snapshot.svg",
        "fig2_mu.svg",
        "fig3a_lambda.svg",
        "fig4_slope.svg",
        "fig5_dispersion.svg",
        "fig6_msd.svg",
        "fig7_controls.svg",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let v = report_json(&out);
    // Fig. 1 is drawn from a recording: a results copy has none, and its
    // report leaves the figure out (checked below).
    let snap = std::fs::read_to_string(out.join("fig1_snapshot.svg")).unwrap();
    assert!(snap.matches("<circle").count() > 10, "particles drawn");
    assert_eq!(v["claims"].as_array().unwrap().len(), 7);
    assert_eq!(v["points"].as_array().unwrap().len(), 4);
    results_copy_gives_the_same_report(&t, &ws, &v);
    import_fills_the_shared_points(&t, &ws, &v);
    assert!(v["points"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p["excluded"].is_null()));
    // Every analysed point has its slope with a block error bar, and the
    // control is compared with its base.
    for p in v["points"].as_array().unwrap() {
        assert!(p["slope"].as_f64().unwrap() > 0.0, "{p}");
        assert!(p["slope_blocks"][1].as_f64().unwrap() > 0.0, "{p}");
    }
    assert_eq!(v["controls"].as_array().unwrap().len(), 1);
    // Only 2D at one density: claims 3 and 4 cannot be decided.
    let vd = verdicts(&v);
    assert_eq!(vd[2], "inconclusive");
    assert_eq!(vd[3], "inconclusive");
    // The paper's other R values are listed with their cost.
    let missing = v["missing"].as_array().unwrap();
    assert!(missing
        .iter()
        .any(|m| m["reynolds"] == 50.0 && m["core_hours"].as_f64().unwrap() > 0.0));
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("| 1 |")
            && md.contains("| 7 |")
            && md.contains("![fig4_slope](fig4_slope.svg)")
    );

    // The browser.
    if let Err(why) = apt::install(
        &["chromium", "chromium-driver"],
        &["/usr/bin/chromium", "/usr/bin/chromedriver"],
        true,
    ) {
        return apt::not_run("BROWSER CHECK", &why);
    }
    let py = python::venv().join("bin/python");
    let shot = t.join("shot.png");
    let o = Command::new(py)
        .arg(repo().join("tests/python/check_report_browser.py"))
        .arg(out.join("report.html"))
        .arg(&shot)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "browser check failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let b: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    println!("browser: {b}");
    assert_eq!(b["claim_rows"], 7);
    assert!(b["console_errors"].as_array().unwrap().is_empty(), "{b}");
    let figs = b["figures"].as_array().unwrap();
    let svgs = std::fs::read_dir(&out)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "svg")
        })
        .count();
    assert_eq!(figs.len(), svgs, "every figure is on the page");
    for f in figs {
        assert!(
            f["width"].as_f64().unwrap() > 300.0 && f["height"].as_f64().unwrap() > 200.0,
            "{f}"
        );
        assert!(
            f["elements"].as_u64().unwrap() > 50,
            "figure {f} looks empty"
        );
    }
    assert!(b["screenshot_non_white"].as_f64().unwrap() > 0.02, "{b}");
    assert!(b["screenshot_colours"].as_u64().unwrap() > 20, "{b}");
}

#[test]
fn bad_inputs_give_inconclusive_claims_listed_points_and_clear_errors() {
    let t = TmpDir::new("report-bad");
    // A single R: the trends over R cannot be decided, which is not an error.
    let ws = run_study(&t, "one", "[1000.0]");
    let out = t.join("one-out");
    ok(&t, &["study", "report", s(&ws), "-o", s(&out)]);
    let vd = verdicts(&report_json(&out));
    for k in [1, 3, 4] {
        assert_eq!(vd[k], "inconclusive", "claim {}", k + 1);
    }
    // A point whose analysis.json is damaged is listed and left out.
    let points: Vec<PathBuf> = std::fs::read_dir(ws.join("workspace"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    std::fs::write(points[0].join("analysis.json"), "{ not json").unwrap();
    // And one that has not run yet: its recording gone (moved aside) and its
    // status with it (a complete status and an analysis without a recording
    // are a results-only point, `study results`' kind, which is complete).
    std::fs::rename(points[1].join("run.mcap"), t.join("aside.mcap")).unwrap();
    std::fs::remove_file(points[1].join("status.json")).unwrap();
    let r = ok(&t, &["study", "report", s(&ws), "-o", s(&out)]);
    assert!(r.stdout.contains("2 point(s) left out"), "{}", r.stdout);
    let v = report_json(&out);
    let ex: Vec<String> = v["points"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|p| p["excluded"].as_str().map(String::from))
        .collect();
    assert_eq!(ex.len(), 2, "{ex:?}");
    assert!(
        ex.iter()
            .any(|e| e.contains("analysis.json cannot be used")),
        "{ex:?}"
    );
    assert!(ex.iter().any(|e| e.contains("not finished")), "{ex:?}");
    assert!(v["core_hours_left"].as_f64().unwrap() > 0.0);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("analysis.json cannot be used"));
    // An empty workspace: a clear error naming it.
    for p in &points {
        std::fs::remove_dir_all(p).unwrap();
    }
    let r = cm(&t, &["study", "report", s(&ws), "-o", s(&out)]);
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("holds no points"), "{}", r.stderr);
    // Not a workspace at all.
    let r = cm(
        &t,
        &["study", "report", s(&t.join("nowhere")), "-o", s(&out)],
    );
    assert_eq!(r.code, Some(2), "{}", r.stderr);
    assert!(r.stderr.contains("not a study workspace"), "{}", r.stderr);
}

/// The committed quick report is what the committed results give with the
/// code as it is: its claims, tests, groups and controls regenerate from
/// `docs/reproduction/quick/results` (no recording needed). A change to a
/// criterion must regenerate the report
/// (`chanmix study report docs/reproduction/quick/results -o docs/reproduction/quick`).
#[test]
fn the_committed_quick_report_regenerates_from_its_committed_results() {
    let t = TmpDir::new("report-committed");
    let out = t.join("out");
    let res = repo().join("docs/reproduction/quick/results");
    ok(&t, &["study", "report", s(&res), "-o", s(&out)]);
    let got = report_json(&out);
    let want = report_json(&repo().join("docs/reproduction/quick"));
    for k in ["groups", "controls"] {
        assert_eq!(got[k], want[k], "{k} differs from the committed report");
    }
    // The claims' verdicts, reasons and tests (their evidence also prices
    // the missing points at this machine's rate, which differs).
    let claims = |v: &serde_json::Value| -> Vec<serde_json::Value> {
        v["claims"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| serde_json::json!([c["number"], c["verdict"], c["why"], c["tests"]]))
            .collect()
    };
    assert_eq!(claims(&got), claims(&want));
}
