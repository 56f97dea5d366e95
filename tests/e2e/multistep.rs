//! The multistep integrator (`numerics.integrator = "multistep"`) keeps the
//! guarantees of a recording: one run gives the same file on 1 and 2
//! threads; a run stopped, then resumed, gives the file of the run straight
//! through (the stop waits for the next synchronised step); `replay
//! --verify` re-simulates every segment bit for bit; the base-grid counts
//! that the run recorded equal those a re-simulation samples; and the run
//! is not the fixed step's.

use crate::rec;
use chanmix::analysis::geometry::{resolve, GeometrySpec};
use chanmix::analysis::source::{counts_by_resimulation, counts_from_base, scan_recording};
use chanmix::config::RunConfig;
use chanmix::lifecycle::{
    RecordOptions, Recording, ResumeOptions, RunOutcome, StopFlag, StopReason,
};
use rec::*;
use std::path::Path;

/// A target that is not a multiple of the coarse step (128), so that the
/// rounding of the end shows.
const N: u64 = 20_000;

fn multistep() -> RunConfig {
    let c = RunConfig::preset(
        "quick-2d",
        &[
            "numerics.integrator=\"multistep\"".to_string(),
            // (Not the default: a short coarse step puts several in a short
            // run, with its sub-level of 16 steps.)
            "numerics.coarse_steps=128".to_string(),
        ],
    )
    .unwrap();
    c.validate(false).unwrap();
    c
}

fn pool(n: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
}

fn straight(out: &Path, cfg: &RunConfig, threads: usize) -> Vec<u8> {
    pool(threads).install(|| {
        let mut rec = Recording::create(out, cfg, N, RecordOptions::default()).unwrap();
        assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
        let s = rec.finish().unwrap();
        assert_eq!(
            s.steps,
            N.next_multiple_of(cfg.coarse_steps()),
            "the end is rounded up"
        );
    });
    std::fs::read(out).unwrap()
}

#[test]
fn a_multistep_recording_keeps_every_guarantee() {
    let dir = TmpDir::new("multistep");
    let cfg = multistep();
    assert_eq!(cfg.coarse_steps(), 128);
    let out = dir.join("one.mcap");
    let one = straight(&out, &cfg, 1);
    assert!(
        one == straight(&dir.join("two.mcap"), &cfg, 2),
        "1 and 2 threads give different files"
    );
    // A stop requested between synchronised steps takes effect at the next one.
    let stopped = dir.join("stopped.mcap");
    let flag = StopFlag::new();
    let opts = RecordOptions {
        stop: Some(flag.clone()),
        ..Default::default()
    };
    let partial = pool(2).install(|| {
        let mut rec = Recording::create(&stopped, &cfg, N, opts).unwrap();
        assert_eq!(
            rec.run_until(7_001, &mut |_| {}).unwrap(),
            RunOutcome::Reached
        );
        assert_eq!(
            rec.step(),
            7_040,
            "run_until goes on to a synchronised step"
        );
        flag.request();
        let o = rec.run(&mut |_| {}).unwrap();
        assert_eq!(o, RunOutcome::StopRequested(StopReason::Requested));
        assert_eq!(
            rec.step(),
            7_168,
            "the stop waits for the next multiple of 128"
        );
        rec.suspend(StopReason::Requested).unwrap().partial
    });
    pool(2).install(|| {
        let mut rec = Recording::resume(&partial, ResumeOptions::default()).unwrap();
        assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
        rec.finish().unwrap();
    });
    assert!(
        std::fs::read(&stopped).unwrap() == one,
        "stop and resume give another file than the run straight through"
    );
    // Every segment re-simulates bit for bit.
    let v = pool(2).install(|| chanmix::replay::verify(&out, |_| {}).unwrap());
    assert!(v.mismatch.is_none() && v.segments >= 2, "{v:?}");
    // The recorded base-grid counts are what a re-simulation samples (the
    // samples between synchronised steps see the free particles at their
    // closed-form positions, in both).
    let info = scan_recording(&out).unwrap();
    let g = resolve(&GeometrySpec::default(), &info.base).unwrap();
    // (Whole /slices windows: the run's last 96 steps, past the requested
    // end, are in no window.)
    let window = cfg.cadences().unwrap().slice_window;
    let until = N / window * window;
    let base = counts_from_base(&out, &g, &info.base, 0, until).unwrap();
    let every = cfg.cadences().unwrap().sample_every;
    let (resim, _) =
        pool(2).install(|| counts_by_resimulation(&out, &g, &info.base, 0, until, every).unwrap());
    assert_eq!(
        (base.samples, &base.n1, &base.n2),
        (resim.samples, &resim.n1, &resim.n2)
    );
    assert!(base.samples > 100, "{} samples", base.samples);
    // And it is another integrator than the fixed step.
    let fixed = dir.join("fixed.mcap");
    record(&fixed, N, &[]);
    let hash = |p: &Path| info_json(p)["last_diagnostics"]["state_hash"].clone();
    assert!(hash(&out).is_string());
    assert_ne!(hash(&fixed), hash(&out));
}

/// `bench --from`: both integrators from a recording's checkpoint, in
/// pairs, with the multistep integrator's figures; a step without a
/// checkpoint is refused naming it.
#[test]
fn bench_from_a_recording_times_both_integrators_in_pairs() {
    let t = TmpDir::new("bench-from");
    let rec = crate::cli::repo().join("recordings/quick-2d.mcap");
    let r = crate::cli::ok(
        &t,
        &[
            "bench",
            "--from",
            crate::cli::s(&rec),
            "--steps",
            "300",
            "--threads",
            "1",
            "--repeats",
            "2",
        ],
    );
    let rates: Vec<(String, f64)> = r
        .stdout
        .lines()
        .filter_map(|l| l.strip_prefix("bench integrator="))
        .map(|l| {
            let name = l.split_whitespace().next().unwrap().to_string();
            let v: f64 = l.rsplit('=').next().unwrap().parse().unwrap();
            (name, v)
        })
        .collect();
    let names: Vec<&str> = rates.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(
        names,
        ["fixed", "multistep", "fixed", "multistep"],
        "{}",
        r.stdout
    );
    assert!(rates.iter().all(|r| r.1 > 0.0 && r.1.is_finite()));
    for l in [
        "from the checkpoint at step 30000",
        "| 2 | 1 |",
        "| multistep | 1 |",
    ] {
        assert!(r.stdout.contains(l), "lacks {l:?}:\n{}", r.stdout);
    }
    let bad = crate::cli::cm(
        &t,
        &[
            "bench",
            "--from",
            crate::cli::s(&rec),
            "--from-step",
            "7",
            "--steps",
            "10",
        ],
    );
    assert_eq!(bad.code, Some(2), "{}", bad.stderr);
    assert!(
        bad.stderr.contains("--from-step = 7") && bad.stderr.contains("no checkpoint"),
        "{}",
        bad.stderr
    );
}
