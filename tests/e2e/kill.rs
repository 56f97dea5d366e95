//! SIGKILL `chanmix record` (and, twice, the `resume` that follows) at
//! seeded random moments, then `chanmix resume` the partial: every result
//! equals the uninterrupted run, message by message and byte for byte.

use crate::rec;
use rec::*;
use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const N: u64 = 200_000;

/// Starts `chanmix args`, kills it with SIGKILL after `delay` seconds;
/// returns whether it had already finished (successfully).
fn kill_after(args: &[&OsStr], delay: f64) -> bool {
    let mut child = Command::new(bin())
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chanmix starts");
    let t0 = Instant::now();
    let until = Duration::from_secs_f64(delay);
    while t0.elapsed() < until {
        if let Some(st) = child.try_wait().unwrap() {
            assert!(st.success(), "{args:?} failed before the kill");
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    let st = child.wait().unwrap();
    if st.success() {
        return true; // it finished in between
    }
    false
}

/// Whether `p` holds a checkpoint to resume from.
fn resumable(p: &Path) -> bool {
    p.exists() && chanmix::record::scan(p).is_ok_and(|s| !s.checkpoints.is_empty())
}

#[test]
fn sigkill_during_record_then_resume_equals_the_uninterrupted_run() {
    let dir = TmpDir::new("kill");
    let full = dir.join("full.mcap");
    let t0 = Instant::now();
    record(&full, N, &[]);
    let t_run = t0.elapsed().as_secs_f64();
    let full_bytes = std::fs::read(&full).unwrap();
    let n_str = N.to_string();
    let mut g = Rng(0x00c0_ffee);
    let mut lines = Vec::new();
    for k in 0..7 {
        // One kill in each sixth of the run (up to 85 % of it), at a random
        // moment in it, and a last one right at the start, most likely
        // before the first checkpoint is durable.
        let span = (0.85 * t_run - 0.1).max(0.1) / 6.0;
        let delay = if k < 6 {
            g.range(0.1 + k as f64 * span, 0.1 + (k + 1) as f64 * span)
        } else {
            g.range(0.002, 0.02)
        };
        let out = dir.join(&format!("k{k}.mcap"));
        let partial = dir.join(&format!("k{k}.mcap.partial"));
        let rec_args = [
            OsStr::new("record"),
            "--preset".as_ref(),
            "quick-2d".as_ref(),
            "--steps".as_ref(),
            n_str.as_ref(),
            "--quiet".as_ref(),
            "-o".as_ref(),
            out.as_os_str(),
        ];
        let mut line = format!("kill {k} after {delay:.3} s:");
        if kill_after(&rec_args, delay) {
            line += " record had finished;";
        } else if !resumable(&partial) {
            // Killed before the first checkpoint was durable: resume
            // refuses clearly, and the run is recorded afresh.
            if partial.exists() {
                let name = format!("k{k}.mcap.partial");
                let o = chanmix([OsStr::new("resume"), partial.as_os_str()]);
                // A truncated (3) or empty (2: no MCAP magic yet) partial.
                let code = o.code.unwrap_or(-1);
                assert!(code == 2 || code == 3, "{o:#?}");
                let o = o.fails(code, &[&name]);
                let why = o
                    .stderr
                    .lines()
                    .next()
                    .unwrap_or("")
                    .replace(&*dir.0.to_string_lossy(), "");
                line += &format!(" no checkpoint yet, resume refused ({why}), re-recorded;");
            } else {
                line += " no partial yet, re-recorded;";
            }
            let mut again = rec_args.to_vec();
            again.push("--overwrite".as_ref());
            chanmix(&again).ok();
        } else {
            let s = chanmix::record::scan(&partial).unwrap();
            assert!(!s.complete, "a killed run left a complete file");
            line += &format!(
                " partial of {} bytes, checkpoints up to step {};",
                s.len,
                s.checkpoints.last().unwrap()
            );
            let threads = if k % 2 == 0 { "1" } else { "2" };
            let resume_args = [
                OsStr::new("resume"),
                partial.as_os_str(),
                "--quiet".as_ref(),
                "--threads".as_ref(),
                threads.as_ref(),
            ];
            let mut input = partial.clone();
            if k % 3 == 1 {
                // Kill the resume too, then resume what it left.
                let left = (N - s.checkpoints.last().unwrap()) as f64 / N as f64 * t_run;
                let d2 = g.range(0.05, (0.8 * left).max(0.1));
                if kill_after(&resume_args, d2) {
                    line += &format!(" resume finished before its kill at {d2:.2} s;");
                    input = out.clone();
                } else {
                    let second = dir.join(&format!("k{k}.mcap.resume.partial"));
                    line += &format!(" resume killed after {d2:.2} s;");
                    if resumable(&second) {
                        input = second;
                    }
                }
            }
            if input != out {
                let mut a: Vec<&OsStr> = resume_args.to_vec();
                a[1] = input.as_os_str();
                let o = chanmix(&a).ok();
                let from = o.stderr.split(" from step ").nth(1).unwrap_or("?");
                let name = input.file_name().unwrap().to_string_lossy();
                line += &format!(
                    " resumed {name} from step {}",
                    from.lines().next().unwrap_or("")
                );
            }
            assert!(!partial.exists(), "the consumed partial is removed");
        }
        assert!(out.exists(), "{line} no {}", out.display());
        assert_same_messages(&full, &out);
        let same = std::fs::read(&out).unwrap() == full_bytes;
        line += &format!(" messages identical; file byte-identical: {same}");
        println!("{line}");
        lines.push((line, same));
    }
    println!("uninterrupted run: {t_run:.2} s");
    assert!(
        lines.iter().all(|(_, same)| *same),
        "not byte-identical: {lines:#?}"
    );
}
