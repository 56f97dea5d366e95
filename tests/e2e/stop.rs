//! The library API records, stops, resumes and finishes a run without the
//! CLI; a graceful stop (a stop request, a deadline, SIGTERM, SIGINT,
//! SIGUSR1, `--max-wall`, row's and Slurm's wall-time variables) at seeded
//! random moments, then a resume, gives a recording byte-identical to the
//! uninterrupted run; a SIGINT after a stop signal aborts at once.

use crate::rec;
use chanmix::config::RunConfig;
use chanmix::lifecycle::{
    parse_duration, Deadline, RecordOptions, Recording, ResumeOptions, RunOutcome, StopFlag,
    StopReason, Until,
};
use chanmix::record::scan;
use chanmix::ErrorKind;
use rec::*;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const N: u64 = 60_000;

fn quick() -> RunConfig {
    let c = RunConfig::preset("quick-2d", &[]).unwrap();
    c.validate(false).unwrap();
    c
}

fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
}

/// The uninterrupted run, recorded through the library.
fn uninterrupted(dir: &TmpDir) -> Vec<u8> {
    let out = dir.join("full.mcap");
    pool().install(|| {
        let mut rec = Recording::create(&out, &quick(), N, RecordOptions::default()).unwrap();
        assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
        let s = rec.finish().unwrap();
        assert_eq!(
            (s.path.as_path(), s.steps, s.from_step),
            (out.as_path(), N, 0)
        );
    });
    std::fs::read(&out).unwrap()
}

/// Runs to `at`, asks for a stop, and suspends where the run stops: one
/// step later (the step in progress is finished first).
fn stop_after(rec: &mut Recording, flag: &StopFlag, at: u64) -> u64 {
    assert_eq!(rec.run_until(at, &mut |_| {}).unwrap(), RunOutcome::Reached);
    assert_eq!(rec.step(), at);
    flag.request();
    let o = rec.run(&mut |_| {}).unwrap();
    assert_eq!(o, RunOutcome::StopRequested(StopReason::Requested));
    assert_eq!(rec.step(), at + 1);
    at + 1
}

#[test]
fn library_api_records_stops_resumes_and_finishes() {
    let dir = TmpDir::new("api");
    let full = uninterrupted(&dir);
    let cfg = quick();
    // Mid-window, just before and on window and checkpoint steps, and a
    // second stop during the resume.
    for (k, &(first, second)) in [
        (0, None),
        (998, None),
        (999, Some(1_500)),
        (9_999, None),
        (10_000, Some(30_000)),
        (23_456, Some(49_999)),
        (N - 2, None),
    ]
    .iter()
    .enumerate()
    {
        let out = dir.join(&format!("run{k}.mcap"));
        let flag = StopFlag::new();
        let opts = RecordOptions {
            stop: Some(flag.clone()),
            ..Default::default()
        };
        let stopped = pool().install(|| {
            let mut rec = Recording::create(&out, &cfg, N, opts).unwrap();
            assert_eq!(rec.partial(), rec::partial_of(&out));
            let at = stop_after(&mut rec, &flag, first);
            let s = rec.suspend(StopReason::Requested).unwrap();
            assert_eq!(s.step, at);
            s
        });
        assert!(!out.exists() && stopped.partial.exists());
        let sc = scan(&stopped.partial).unwrap();
        assert!(!sc.complete && sc.error.is_none(), "{sc:?}");
        assert_eq!(sc.stopped.as_ref().map(|s| s.step), Some(first + 1));
        let v = pool().install(|| chanmix::replay::verify(&stopped.partial, |_| {}).unwrap());
        assert!(v.mismatch.is_none(), "{v:?}");
        assert_eq!(v.stopped.map(|s| s.1), Some(first + 1));
        let mut input = stopped.partial.clone();
        if let Some(second) = second {
            let flag = StopFlag::new();
            let opts = ResumeOptions {
                record: RecordOptions {
                    stop: Some(flag.clone()),
                    ..Default::default()
                },
                ..Default::default()
            };
            input = pool().install(|| {
                let mut rec = Recording::resume(&input, opts).unwrap();
                assert_eq!(rec.from_step(), first + 1);
                stop_after(&mut rec, &flag, second);
                rec.suspend(StopReason::Requested).unwrap().partial
            });
            assert!(input.to_string_lossy().ends_with(".resume.partial"));
        }
        pool().install(|| {
            let mut rec = Recording::resume(&input, ResumeOptions::default()).unwrap();
            assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
            let s = rec.finish().unwrap();
            assert_eq!(s.path, out);
        });
        assert!(
            std::fs::read(&out).unwrap() == full,
            "stop at {first} (then {second:?}): not byte-identical"
        );
        assert!(!input.exists(), "the consumed partial is removed");
    }
}

#[test]
fn api_contract_deadline_and_durations() {
    let dir = TmpDir::new("api-contract");
    let cfg = quick();
    // finish() before the target is a usage error; the partial is kept.
    let out = dir.join("early.mcap");
    pool().install(|| {
        let mut rec = Recording::create(&out, &cfg, 1_000, RecordOptions::default()).unwrap();
        rec.run_until(10, &mut |_| {}).unwrap();
        let e = rec.finish().unwrap_err();
        assert_eq!(e.kind(), ErrorKind::BadInput, "{e}");
        assert!(e.to_string().contains("before the target step 1000"), "{e}");
    });
    assert!(!out.exists());
    // A deadline that has passed stops at the next look (every 64 steps).
    let out = dir.join("deadline.mcap");
    let opts = RecordOptions {
        deadline: Some(Deadline {
            at: Instant::now(),
            source: "test".into(),
        }),
        ..Default::default()
    };
    pool().install(|| {
        let mut rec = Recording::create(&out, &cfg, 1_000, opts).unwrap();
        let o = rec.run(&mut |_| {}).unwrap();
        assert_eq!(
            o,
            RunOutcome::StopRequested(StopReason::WallTime("test".into()))
        );
        assert_eq!(rec.step(), 64);
        let s = rec.suspend(StopReason::WallTime("test".into())).unwrap();
        assert!(s.to_string().contains("wall-time limit (test)"), "{s}");
        // Resuming to the stop step itself closes the run there.
        let opts = ResumeOptions {
            until: Until::Step(64),
            ..Default::default()
        };
        let mut rec = Recording::resume(&s.partial, opts).unwrap();
        rec.run(&mut |_| {}).unwrap();
        rec.finish().unwrap();
    });
    let sc = scan(&out).unwrap();
    assert!(sc.complete && sc.stopped.is_none());
    assert_eq!(sc.checkpoints, vec![0, 64]);
    let v = pool().install(|| chanmix::replay::verify(&out, |_| {}).unwrap());
    assert!(v.mismatch.is_none(), "{v:?}");
    for (text, secs) in [
        ("23h30m", 84_600.0),
        ("90m", 5_400.0),
        ("1d", 86_400.0),
        ("45s", 45.0),
        ("1.5h", 5_400.0),
        ("3600", 3_600.0),
        ("0.25", 0.25),
    ] {
        assert_eq!(
            parse_duration(text),
            Some(Duration::from_secs_f64(secs)),
            "{text}"
        );
    }
    for bad in ["", "h", "1x", "-5", "1h-2m", "m30"] {
        assert_eq!(parse_duration(bad), None, "{bad}");
    }
}

// ------------------------------------------------------------ the binary

fn spawn(args: &[&OsStr], env: &[(&str, String)]) -> Child {
    let mut c = Command::new(bin());
    c.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    for (k, v) in env {
        c.env(k, v);
    }
    c.spawn().expect("chanmix starts")
}

fn send(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a child we own; no memory is involved.
    let r = unsafe { libc::kill(child.id() as i32, sig) };
    assert_eq!(r, 0, "kill failed");
}

/// Waits for the child; returns (exit code, stderr).
fn finish(child: Child) -> (Option<i32>, String) {
    let out = child.wait_with_output().unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The step named by "stopped at step S (" in a stop message.
fn stopped_step(stderr: &str) -> u64 {
    let s = stderr
        .split("stopped at step ")
        .nth(1)
        .unwrap_or_else(|| panic!("no stop message in {stderr}"));
    s.split(' ').next().unwrap().parse().unwrap()
}

#[derive(Clone, Copy, Debug)]
enum How {
    Signal(i32, &'static str),
    MaxWall,
    RowWalltime,
    SlurmEnd,
}

/// Checks a graceful stop's exit and message, and the partial it left.
fn check_stopped(code: Option<i32>, stderr: &str, partial: &Path, why: &str) -> u64 {
    assert_eq!(code, Some(75), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.contains("stopped at step"))
        .unwrap();
    let step = stopped_step(line);
    assert!(line.contains(why), "{line}");
    let cmd = format!("chanmix resume {}", partial.display());
    assert!(line.contains(&cmd), "{line} lacks `{cmd}`");
    let s = scan(partial).unwrap();
    assert_eq!(s.stopped.as_ref().map(|p| p.step), Some(step));
    step
}

#[test]
fn signals_and_wall_time_at_random_moments_then_resume_is_byte_identical() {
    let dir = TmpDir::new("signals");
    const STEPS: u64 = 150_000;
    let n = STEPS.to_string();
    let full = dir.join("full.mcap");
    let t0 = Instant::now();
    record(&full, STEPS, &[]);
    let t_run = t0.elapsed().as_secs_f64();
    let full_bytes = std::fs::read(&full).unwrap();
    use libc::{SIGINT, SIGTERM, SIGUSR1};
    let hows = [
        How::Signal(SIGTERM, "SIGTERM"),
        How::Signal(SIGINT, "SIGINT"),
        How::Signal(SIGUSR1, "SIGUSR1"),
        How::MaxWall,
        How::Signal(SIGTERM, "SIGTERM"),
        How::RowWalltime,
        How::Signal(SIGINT, "SIGINT"),
        How::SlurmEnd,
        How::Signal(SIGUSR1, "SIGUSR1"),
        How::MaxWall,
        How::Signal(SIGTERM, "SIGTERM"),
        How::Signal(SIGUSR1, "SIGUSR1"),
        How::Signal(SIGINT, "SIGINT"),
        How::MaxWall,
    ];
    let mut g = Rng(0x0057_0b5e);
    let mut lines = Vec::new();
    for (k, how) in hows.into_iter().enumerate() {
        // Moments spread over the run (the first ones early, in its set-up).
        // One that came after the attempt's end is tried again at half the
        // delay: the machine may run an attempt faster than it ran the
        // uninterrupted run that scales the moments (a loaded machine once
        // took 10 times longer for that run than for the attempts, and most
        // moments fell after their runs had finished).
        let span = 0.75 * t_run / hows.len() as f64;
        let mut delay = g.range(0.05 + k as f64 * span, 0.05 + (k + 1) as f64 * span);
        let out = dir.join(&format!("s{k}.mcap"));
        let partial = partial_of(&out);
        let (mut code, mut stderr, mut why);
        let mut tries = 0;
        loop {
            tries += 1;
            let wall = format!("{delay:.3}");
            let mut args: Vec<&OsStr> = vec![
                "record".as_ref(),
                "--preset".as_ref(),
                "quick-2d".as_ref(),
                "--steps".as_ref(),
                n.as_ref(),
                "--quiet".as_ref(),
                "-o".as_ref(),
                out.as_os_str(),
            ];
            let mut env = Vec::new();
            why = match how {
                How::Signal(_, name) => name.to_string(),
                How::MaxWall => {
                    args.extend(["--max-wall".as_ref(), wall.as_ref() as &OsStr]);
                    "wall-time limit (--max-wall".into()
                }
                How::RowWalltime => {
                    env.push(("ACTION_WALLTIME_IN_MINUTES", format!("{}", delay / 60.0)));
                    "wall-time limit (ACTION_WALLTIME_IN_MINUTES=".into()
                }
                How::SlurmEnd => {
                    // Whole seconds since the epoch: at least 1 s from now.
                    let now = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .unwrap()
                        .as_secs_f64();
                    env.push(("SLURM_JOB_END_TIME", format!("{}", (now + 1.0).ceil())));
                    "wall-time limit (SLURM_JOB_END_TIME=".into()
                }
            };
            let child = spawn(&args, &env);
            if let How::Signal(sig, _) = how {
                std::thread::sleep(Duration::from_secs_f64(delay));
                send(&child, sig);
            }
            (code, stderr) = finish(child);
            if code == Some(0) && tries < 5 {
                delay /= 2.0;
                std::fs::remove_file(&out).unwrap();
                continue;
            }
            break;
        }
        let mut line = format!("{k}: {how:?} after {delay:.3} s (attempt {tries}):");
        if code == Some(0) {
            line += " the run had finished;";
        } else {
            let step = check_stopped(code, &stderr, &partial, &why);
            line += &format!(" stopped at step {step};");
            let mut input = partial.clone();
            if k % 4 == 1 {
                // Stop the resume too.
                let child = spawn(
                    &["resume".as_ref(), input.as_os_str(), "--quiet".as_ref()],
                    &[],
                );
                let d2 = g.range(0.05, 0.3);
                std::thread::sleep(Duration::from_secs_f64(d2));
                send(&child, SIGTERM);
                let (code, stderr) = finish(child);
                if code == Some(0) {
                    line += " its resume finished before SIGTERM;";
                    input = out.clone();
                } else {
                    let second = PathBuf::from(format!("{}.resume.partial", out.display()));
                    let s2 = check_stopped(code, &stderr, &second, "SIGTERM");
                    line += &format!(" its resume stopped at step {s2};");
                    input = second;
                }
            }
            if input != out {
                let r = chanmix([
                    "resume".as_ref(),
                    input.as_os_str(),
                    "--quiet".as_ref() as &OsStr,
                ])
                .ok();
                assert!(r.stderr.contains("resuming"), "{r:?}");
                line += " resumed;";
            }
            assert!(!partial.exists(), "{line} left {}", partial.display());
        }
        let same = std::fs::read(&out).unwrap() == full_bytes;
        line += &format!(" byte-identical: {same}");
        println!("{line}");
        lines.push((line, same));
    }
    println!("uninterrupted run: {t_run:.2} s");
    assert!(lines.iter().all(|(_, s)| *s), "{lines:#?}");
    let stopped = lines
        .iter()
        .filter(|(l, _)| l.contains("stopped at"))
        .count();
    assert!(
        stopped >= 10,
        "only {stopped} of the moments stopped the run: {lines:#?}"
    );
}

#[test]
fn a_sigint_after_a_stop_signal_aborts_at_once() {
    let dir = TmpDir::new("abort");
    // paper-2d spends seconds burning in its tracer pool before the first
    // step, so a stop asked for then cannot complete before the SIGINT.
    let out = dir.join("p.mcap");
    let child = spawn(
        &[
            "record".as_ref(),
            "--preset".as_ref(),
            "paper-2d".as_ref(),
            "--steps".as_ref(),
            "1000".as_ref(),
            "--quiet".as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
        ],
        &[],
    );
    std::thread::sleep(Duration::from_millis(300));
    send(&child, libc::SIGTERM);
    std::thread::sleep(Duration::from_millis(200));
    let t = Instant::now();
    send(&child, libc::SIGINT);
    let (code, stderr) = finish(child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        t.elapsed() < Duration::from_secs(2),
        "took {:?}",
        t.elapsed()
    );
    assert!(!out.exists());

    // Mid-run: SIGTERM then SIGINT at once. Either the stop completed first
    // (75) or the run was aborted (130); the file is resumable either way
    // and its resume is the uninterrupted run.
    let full = dir.join("full.mcap");
    record(&full, 60_000, &[]);
    let out = dir.join("q.mcap");
    let child = spawn(
        &[
            "record".as_ref(),
            "--preset".as_ref(),
            "quick-2d".as_ref(),
            "--steps".as_ref(),
            "60000".as_ref(),
            "--quiet".as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
        ],
        &[],
    );
    std::thread::sleep(Duration::from_millis(250));
    send(&child, libc::SIGTERM);
    send(&child, libc::SIGINT);
    let (code, stderr) = finish(child);
    assert!(matches!(code, Some(0 | 75 | 130)), "{code:?} {stderr}");
    println!("SIGTERM + SIGINT mid-run: exit {code:?}");
    if code != Some(0) {
        let partial = partial_of(&out);
        let s = scan(&partial).unwrap();
        if s.checkpoints.is_empty() {
            record(&out, 60_000, &["--overwrite"]);
        } else {
            chanmix([
                "resume".as_ref(),
                partial.as_os_str(),
                "--quiet".as_ref() as &OsStr,
            ])
            .ok();
        }
    }
    assert_same_messages(&full, &out);
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&full).unwrap());
}

#[test]
fn a_forced_resume_from_a_stop_point_verifies_across_the_change() {
    // A run stopped mid-window between checkpoints and resumed with another
    // configuration: the segment around the stop was made by two configs,
    // and re-simulation switches at the stop step as the resumed run did
    // (the open /slices window carried over), so every message verifies.
    let dir = TmpDir::new("forced-stop");
    let out = dir.join("run.mcap");
    let flag = StopFlag::new();
    let opts = RecordOptions {
        stop: Some(flag.clone()),
        ..Default::default()
    };
    let stopped = pool().install(|| {
        let mut rec = Recording::create(&out, &quick(), 40_000, opts).unwrap();
        stop_after(&mut rec, &flag, 23_456);
        rec.suspend(StopReason::Requested).unwrap()
    });
    let forced = dir.join("forced.mcap");
    pool().install(|| {
        let opts = ResumeOptions {
            output: Some(forced.clone()),
            overrides: vec!["turbulence.reynolds=310".into()],
            force: true,
            ..Default::default()
        };
        let mut rec = Recording::resume(&stopped.partial, opts).unwrap();
        assert_eq!(rec.from_step(), 23_457);
        assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
        rec.finish().unwrap();
    });
    let v = pool().install(|| chanmix::replay::verify(&forced, |_| {}).unwrap());
    assert!(v.mismatch.is_none() && v.unverified.is_empty(), "{v:?}");
    assert_eq!(v.segments, 4, "{v:?}");
    assert!(v.missing.is_empty(), "{v:?}");
    // The switch matters: the steps after the stop differ from the
    // unchanged run's, so a replay with one config could not match them.
    let plain = dir.join("plain.mcap");
    pool().install(|| {
        let opts = ResumeOptions {
            output: Some(plain.clone()),
            ..Default::default()
        };
        let mut rec = Recording::resume(&stopped.partial, opts).unwrap();
        assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
        rec.finish().unwrap();
    });
    let (a, b) = (messages(&forced), messages(&plain));
    assert_eq!(a.len(), b.len());
    let first_diff = a.iter().zip(&b).position(|(x, y)| x.data != y.data);
    let step = first_diff.map(|k| step_of(&a[k]));
    assert!(step.is_some_and(|s| s > 23_457 && s <= 24_000), "{step:?}");
}

/// A library user who spawns processes while recording: a child between
/// fork and exec holds duplicates of every descriptor of the parent, the
/// output's lock among them. `suspend()` and `finish()` must release the
/// lock themselves, so that the `resume()` right after them is never
/// refused as busy because some other thread's child had not exec'd yet
/// (the random failure of `library_api_records_stops_resumes_and_finishes`).
#[test]
fn suspend_and_resume_under_concurrent_spawning() {
    use std::os::unix::process::CommandExt;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let dir = TmpDir::new("spawn-stress");
    let cfg = quick();
    let done = Arc::new(AtomicBool::new(false));
    // Children that linger between fork and exec (a pre_exec hook, as
    // setsid or a signal reset would be), and plain posix_spawn children.
    let spawners: Vec<_> = (0..3)
        .map(|k| {
            let done = done.clone();
            std::thread::spawn(move || {
                let mut n = 0u64;
                while !done.load(Ordering::Relaxed) {
                    let mut c = Command::new("true");
                    if k > 0 {
                        unsafe {
                            c.pre_exec(|| {
                                std::thread::sleep(Duration::from_millis(3));
                                Ok(())
                            });
                        }
                    }
                    if let Ok(mut ch) = c.spawn() {
                        let _ = ch.wait();
                        n += 1;
                    }
                }
                n
            })
        })
        .collect();
    let mut refused = Vec::new();
    for k in 0..15 {
        let out = dir.join(&format!("s{k}.mcap"));
        let flag = StopFlag::new();
        let opts = RecordOptions {
            stop: Some(flag.clone()),
            ..Default::default()
        };
        let result = pool().install(|| {
            let mut rec = Recording::create(&out, &cfg, 400, opts).unwrap();
            stop_after(&mut rec, &flag, 100);
            let s = rec.suspend(StopReason::Requested).unwrap();
            // Resume at once, stop again, resume again, finish.
            let flag = StopFlag::new();
            let opts = ResumeOptions {
                record: RecordOptions {
                    stop: Some(flag.clone()),
                    ..Default::default()
                },
                ..Default::default()
            };
            let mut rec = Recording::resume(&s.partial, opts)?;
            stop_after(&mut rec, &flag, 200);
            let s = rec.suspend(StopReason::Requested).unwrap();
            let mut rec = Recording::resume(&s.partial, ResumeOptions::default())?;
            assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
            rec.finish()?;
            // A finished file is resumed (extended) at once as well.
            let opts = ResumeOptions {
                until: Until::Step(500),
                output: Some(dir.join(&format!("s{k}-ext.mcap"))),
                ..Default::default()
            };
            let mut rec = Recording::resume(&out, opts)?;
            rec.run(&mut |_| {}).unwrap();
            rec.finish()
        });
        if let Err(e) = result {
            refused.push(format!("round {k}: {e}"));
        }
    }
    done.store(true, Ordering::Relaxed);
    let spawned: u64 = spawners.into_iter().map(|t| t.join().unwrap()).sum();
    assert!(spawned > 15, "the spawners ran ({spawned} children)");
    assert!(
        refused.is_empty(),
        "{} of 15 rounds refused: {refused:#?}",
        refused.len()
    );
}
