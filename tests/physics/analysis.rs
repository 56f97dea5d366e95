//! The analyser: fits on synthetic data, both count sources against each
//! other and against dense frames, bad input, and outputs without NaN.

use chanmix::analysis::geometry::{resolve, Geometry, GeometrySpec, Slice};
use chanmix::analysis::measures::measure;
use chanmix::analysis::msd::{msd_table, MsdAccumulator};
use chanmix::analysis::source::{
    counts_by_resimulation, counts_from_base, detect_steady, frame_pass, scan_recording, Counts,
};
use chanmix::analysis::stats::{erfinv, fit_line, fit_origin};
use chanmix::analysis::{analyze, output, Options};
use chanmix::config::RunConfig;
use chanmix::lifecycle::{RecordOptions, Recording, RunOutcome};
use chanmix::{Error, ErrorKind};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("chanmix-analysis-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Records quick-2d with overrides through the library API (2 threads).
fn record(name: &str, steps: u64, set: &[&str]) -> PathBuf {
    let out = tmp(name);
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let cfg = RunConfig::preset("quick-2d", &set).unwrap();
    cfg.validate(false).unwrap();
    let opts = RecordOptions {
        overwrite: true,
        ..Default::default()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    pool.install(|| {
        let mut rec = Recording::create(&out, &cfg, steps, opts).unwrap();
        assert_eq!(rec.run(&mut |_| {}).unwrap(), RunOutcome::Reached);
        rec.finish().unwrap();
    });
    out
}

/// quick-2d, 12000 steps, checkpoints every 3000 (4 segments), base-grid
/// samples every 10 steps.
fn short() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        record(
            "short.mcap",
            12_000,
            &[
                "record.checkpoint_every=3000",
                "record.frame_every=1000",
                "record.sample_every=10",
            ],
        )
    })
}

/// quick-2d, 4000 steps, frames and samples every 50 steps.
fn dense() -> &'static Path {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        record(
            "dense.mcap",
            4_000,
            &[
                "record.frame_every=50",
                "record.sample_every=50",
                "record.checkpoint_every=2000",
            ],
        )
    })
}

fn opts(from: u64) -> Options {
    Options {
        from_step: Some(from),
        ..Default::default()
    }
}

// ---- fits ----

#[test]
fn erfinv_known_values_and_round_trip() {
    let known = [
        (0.0, 0.0),
        (0.5, 0.476_936_276_204_469_9),
        (-0.9, -1.163_087_153_676_674_3),
        (0.999, 2.326_753_765_513_525),
        (0.1, 0.088_855_990_494_257_69),
        (1e-10, 8.862_269_254_527_58e-11),
    ];
    for (y, x) in known {
        let v = erfinv(y).unwrap();
        assert!(
            (v - x).abs() <= 1e-14 * x.abs(),
            "erfinv({y}) = {v}, expected {x}"
        );
    }
    for k in -999..=999 {
        let y = k as f64 / 1000.0;
        let x = erfinv(y).unwrap();
        assert!(
            (libm::erf(x) - y).abs() < 1e-15,
            "erf(erfinv({y})) = {}",
            libm::erf(x)
        );
    }
    let tiny = 1.0 - 1e-12;
    let target = 1.0 - tiny; // exactly representable
    assert!((libm::erfc(erfinv(tiny).unwrap()) - target).abs() < 1e-14 * target);
    assert_eq!(erfinv(1.0), Some(f64::INFINITY));
    assert_eq!(erfinv(1.5), None);
    assert_eq!(erfinv(f64::NAN), None);
}

#[test]
fn least_squares_recovers_a_known_line() {
    let x: Vec<f64> = (0..50).map(|i| i as f64 * 0.1).collect();
    let exact: Vec<f64> = x.iter().map(|v| 3.0 + 2.0 * v).collect();
    let f = fit_line(&x, &exact).unwrap();
    assert!((f.slope - 2.0).abs() < 1e-12 && (f.intercept - 3.0).abs() < 1e-12);
    assert!(f.slope_se.unwrap() < 1e-12);
    assert!((f.r2.unwrap() - 1.0).abs() < 1e-12);
    // Deterministic "noise" with zero mean: the slope stays within 3 s.e.
    let noisy: Vec<f64> = x
        .iter()
        .enumerate()
        .map(|(i, v)| 3.0 + 2.0 * v + 0.3 * libm::sin(i as f64 * 2.7))
        .collect();
    let f = fit_line(&x, &noisy).unwrap();
    let se = f.slope_se.unwrap();
    assert!(se > 0.0 && (f.slope - 2.0).abs() < 3.0 * se, "{f:?}");
    assert!(f.r2.unwrap() > 0.95);
    // Degenerate inputs give None, not NaN.
    assert!(fit_line(&[1.0], &[2.0]).is_none());
    assert!(fit_line(&[1.0, 1.0], &[2.0, 3.0]).is_none());
    let two = fit_line(&[0.0, 1.0], &[1.0, 3.0]).unwrap();
    assert_eq!((two.slope, two.slope_se), (2.0, None));
    // Through the origin.
    let o = fit_origin(&x, &x.iter().map(|v| -1.5 * v).collect::<Vec<_>>()).unwrap();
    assert!((o.slope + 1.5).abs() < 1e-12 && o.slope_se.unwrap() < 1e-12);
    assert!(fit_origin(&[0.0], &[1.0]).is_none());
}

fn one_slice_geometry(x: f64, ny: usize) -> Geometry {
    Geometry {
        dim: 2,
        lengths: vec![0.025, 0.002],
        width: 0.001,
        slices: vec![Slice {
            x_lo: x - 0.0005,
            x_hi: x + 0.0005,
        }],
        ny,
        nz: 1,
    }
}

#[test]
fn dispersion_coefficient_recovered_from_an_erf_profile() {
    let (d, u, x, ny) = (2.0e-6, 0.4, 0.01, 40);
    let g = one_slice_geometry(x, ny);
    let mut c = Counts::new(ny, false);
    c.samples = 1;
    let n = 1.0e9;
    for iy in 0..ny {
        let y = g.y_from_center(iy);
        let rho1 = 0.5 * (1.0 - libm::erf(y / (2.0 * libm::sqrt(d * x / u))));
        c.n1[iy] = (rho1 * n).round() as u64;
        c.n2[iy] = n as u64 - c.n1[iy];
    }
    let m = measure(&g, &c, None, u, x);
    let r = &m.dispersion[0];
    let got = r.d.unwrap();
    assert!((got - d).abs() < 1e-4 * d, "D = {got}, expected {d}");
    assert!(r.points > 2 && r.points <= ny);
    assert_eq!(r.d_over_ref, Some(1.0));
    // mu_i peaks at the centre and Lambda is its sum.
    let mus: Vec<f64> = m.intervals.iter().map(|i| i.mu.unwrap()).collect();
    let lam: f64 = mus.iter().sum();
    assert!((m.lambda[0].lambda - lam).abs() < 1e-12);
    assert!((m.lambda[0].lambda_per_ns - lam / ny as f64).abs() < 1e-12);
    assert!(mus[ny / 2] > 0.9 && mus[0] < 0.01);
}

#[test]
fn empty_boxes_are_skipped_and_counted_never_nan() {
    let g = one_slice_geometry(0.01, 4);
    let mut c = Counts::new(4, false);
    c.samples = 10;
    c.n1 = vec![10, 5, 0, 0];
    c.n2 = vec![0, 5, 0, 10];
    let m = measure(&g, &c, None, 0.4, 0.01);
    assert_eq!(m.lambda[0].empty, 1);
    assert!(!m.lambda[0].in_fit);
    assert_eq!(m.intervals[2].mu, None);
    assert_eq!(m.intervals[2].rho1, None);
    assert_eq!(m.lambda[0].lambda, 0.0 + 1.0 + 0.0);
    // Only the interval with 0 < rho < 1 enters the dispersion fit; it sits
    // off the centre line here, so the fit exists.
    assert_eq!(m.dispersion[0].saturated, 2);
    assert_eq!(m.dispersion[0].points, 1);
}

#[test]
fn steady_state_detection_on_a_synthetic_count() {
    // A ramp over 10 windows, then flat at 600 with +-1 % wiggles.
    let diag: Vec<(u64, u64)> = (1..=60u64)
        .map(|i| {
            let n = if i <= 10 {
                60 * i
            } else {
                600 + (i % 3) * 6 - 6
            };
            (i * 1000, n)
        })
        .collect();
    let s = detect_steady(&diag, 0, 5000).unwrap();
    assert!(s.count_step >= 10_000 && s.count_step <= 11_000, "{s:?}");
    assert_eq!(s.step, s.count_step);
    let s = detect_steady(&diag, 0, 30_000).unwrap();
    assert_eq!(s.step, 30_000, "one transit after the start");
    assert!(detect_steady(&[], 0, 10).is_none());
}

/// Synthetic frames every 100 steps of particles entering at every step
/// (ids in entry order) and moving laterally by `dy(id, lag)`, reflected
/// after `reflect_after` steps if given. Transit: 10,000 steps, L_x = 1 m
/// crossed at 1e-4 m per step.
fn synthetic_msd(
    dy: impl Fn(u64, u64) -> f64,
    reflect_after: Option<u64>,
) -> chanmix::analysis::msd::Msd {
    use chanmix::analysis::msd::FrameView;
    let transit = 10_000u64;
    let mut acc = MsdAccumulator::new(transit, 1.0);
    for f in 1..=300u64 {
        let step = f * 100;
        // Particles that entered within the last transit (entry step >= 1).
        let first = step.saturating_sub(transit).max(1);
        let entries: Vec<u64> = (first..step).collect();
        let n = entries.len();
        let mut pos = Vec::with_capacity(2 * n);
        let mut entry_pos = Vec::with_capacity(2 * n);
        let mut refl = Vec::with_capacity(n);
        for &e in &entries {
            let lag = step - e;
            entry_pos.extend([0.0, 0.5]);
            pos.extend([1e-4 * lag as f64, 0.5 + dy(e, lag)]);
            refl.push(u32::from(reflect_after.is_some_and(|r| lag > r)));
        }
        acc.frame(&FrameView {
            step,
            dim: 2,
            id: &entries,
            pos: &pos,
            entry_step: &entries,
            entry_pos: &entry_pos,
            reflections: &refl,
        });
    }
    msd_table(&acc, 1e-7, 1.0, "synthetic")
}

#[test]
fn msd_since_entry_of_ballistic_accelerated_and_diffusive_motion() {
    // Ballistic, y = y0 + v t with v = +-1e-6 per step by parity of the
    // entry step. Lags are uniform within each log bin, so the bin means
    // of t^2 and t keep a fixed ratio and the log-log slope stays 2 up to
    // the discreteness of the smallest lags.
    let m = synthetic_msd(
        |e, lag| if e.is_multiple_of(2) { 1e-6 } else { -1e-6 } * lag as f64,
        None,
    );
    let a = m.exponent.unwrap();
    assert!((a - 2.0).abs() < 0.01, "ballistic exponent {a}");
    assert_eq!(m.reflected_particles, 0);
    assert!(m.reflected_rows.is_empty());
    // Exactly v^2 <t^2> in every bin: check one through the distance table
    // (x = 1e-4 lag), where MSD / <dx>^2 = v^2/1e-8 * <t^2>/<t>^2 >= 1e-4.
    for r in &m.distance_rows {
        assert!(r.msd >= 1e-12 * r.lag_steps * r.lag_steps * (1.0 - 1e-12));
    }
    // Accelerated from rest (y = a t^2 / 2): exponent 4.
    let m = synthetic_msd(|_, lag| 1e-9 * (lag * lag) as f64, None);
    let a = m.exponent.unwrap();
    assert!((a - 4.0).abs() < 0.02, "accelerated exponent {a}");
    // Diffusive scaling, y = +-s sqrt(t): MSD = s^2 t (the binning and the
    // fit see only the second moment, so a random walk is not needed).
    let walk =
        |e: u64, lag: u64| if e.is_multiple_of(2) { 1e-6 } else { -1e-6 } * (lag as f64).sqrt();
    let m = synthetic_msd(walk, None);
    let a = m.exponent.unwrap();
    assert!((a - 1.0).abs() < 0.01, "diffusive exponent {a}");
    // Samples after a reflection go to their own table.
    let m = synthetic_msd(|_, lag| 1e-6 * lag as f64, Some(2_000));
    assert!(m.reflected_particles > 0);
    assert!(m.reflected_rows.iter().all(|r| r.lag_steps > 2_000.0));
    assert!(m.rows.iter().all(|r| r.lag_steps <= 2_000.0 + 1e-9));
    // Fill particles (entry step 0) are not followed.
    assert!(m.particles > 0);
}

// ---- recordings ----

fn assert_same_counts(a: &Counts, b: &Counts) {
    assert_eq!(a.samples, b.samples);
    assert_eq!(a.n1, b.n1);
    assert_eq!(a.n2, b.n2);
}

#[test]
fn base_grid_and_resimulation_agree_where_both_apply() {
    let p = short();
    let info = scan_recording(p).unwrap();
    assert_eq!(info.checkpoints, vec![0, 3000, 6000, 9000, 12000]);
    for spec in [
        GeometrySpec::default(),
        GeometrySpec {
            slice_spacing: Some(1e-4),
            ny: Some(10),
            ..Default::default()
        },
        GeometrySpec {
            slices_at: Some(vec![0.0005, 0.0015]),
            slice_width: Some(5e-4),
            ny: Some(5),
            ..Default::default()
        },
    ] {
        let g = resolve(&spec, &info.base).unwrap();
        let base = counts_from_base(p, &g, &info.base, 2000, 12_000).unwrap();
        let (resim, ri) = counts_by_resimulation(p, &g, &info.base, 2000, 12_000, 10).unwrap();
        assert_eq!(ri.segments, 4);
        assert_same_counts(&base, &resim);
        assert_eq!(base.samples, 1000);
        // Through the whole analysis: identical Lambda.
        let a = analyze(
            p,
            &Options {
                geometry: spec.clone(),
                ..opts(2000)
            },
        )
        .unwrap();
        let b = analyze(
            p,
            &Options {
                geometry: spec.clone(),
                resimulate: true,
                ..opts(2000)
            },
        )
        .unwrap();
        assert_eq!(a.source, "base grid (/slices)");
        assert_eq!(b.source, "re-simulation");
        assert_eq!(
            a.measures.lambda,
            b.measures
                .lambda
                .iter()
                .map(|l| {
                    // The clustering column comes from frames on one side and from
                    // every sample on the other; everything else is identical.
                    let mut l = l.clone();
                    l.dispersion_index = a.measures.lambda[l.slice].dispersion_index;
                    l
                })
                .collect::<Vec<_>>()
        );
        assert_eq!(a.measures.lambda_fit, b.measures.lambda_fit);
        assert_eq!(
            a.measures
                .dispersion
                .iter()
                .map(|d| d.d)
                .collect::<Vec<_>>(),
            b.measures
                .dispersion
                .iter()
                .map(|d| d.d)
                .collect::<Vec<_>>()
        );
    }
}

#[test]
fn resimulation_agrees_with_dense_frames_off_the_base_grid() {
    let p = dense();
    let info = scan_recording(p).unwrap();
    let spec = GeometrySpec {
        slices_at: Some(vec![0.000_33, 0.001_01, 0.001_77]),
        slice_width: Some(0.000_13),
        ny: Some(7),
        ..Default::default()
    };
    let g = resolve(&spec, &info.base).unwrap();
    assert!(chanmix::analysis::geometry::base_map(&g, &info.base).is_err());
    let (resim, _) = counts_by_resimulation(p, &g, &info.base, 500, 4000, 50).unwrap();
    let acc = MsdAccumulator::new(info.cfg.transit_steps(), info.cfg.domain.lx);
    let frames = frame_pass(p, &g, &info.base, (500, 4000), 50, acc).unwrap();
    assert_eq!(frames.frames, 70);
    assert_same_counts(&resim, &frames.counts);
    assert_eq!(resim.sumsq, frames.counts.sumsq);
    // An off-grid geometry is re-simulated automatically, and says why.
    let r = analyze(
        p,
        &Options {
            geometry: spec,
            sample_every: Some(50),
            ..opts(500)
        },
    )
    .unwrap();
    assert_eq!(r.source, "re-simulation");
    assert!(r.resimulation_reason.unwrap().contains("base grid"));
    // ... unless told not to.
    let e = analyze(
        p,
        &Options {
            geometry: GeometrySpec {
                ny: Some(7),
                ..Default::default()
            },
            base_only: true,
            ..opts(500)
        },
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("needs --resimulate") && e.to_string().contains("--ny = 7"),
        "{e}"
    );
}

#[test]
fn a_damaged_checkpoint_chain_is_detected_by_resimulation() {
    // A checkpoint whose state was changed and hashed again (so it passes
    // its own check) is not where the segment before it leads: the
    // re-simulation fails the bit-for-bit check at that segment's end.
    use chanmix::record::observer::Message;
    use chanmix::record::wire::{decode, encode, CheckpointMsg, Topic};
    use chanmix::record::writer::{Recorder, RunMeta, SyncFile};
    use chanmix::record::{open_recording, MessageStream};
    let p = short();
    let info = scan_recording(p).unwrap();
    let bad = tmp("chain.mcap");
    let (_, head) = open_recording(p).unwrap();
    let file = std::fs::File::create(&bad).unwrap();
    let meta = RunMeta { fields: head.meta };
    let mut rec = Recorder::create(SyncFile::new(file), &meta, &head.config_toml).unwrap();
    let mut stream = MessageStream::open(p).unwrap();
    let mut changed = 0;
    while let Some(m) = stream.next_message().unwrap() {
        let mut data = m.data;
        if m.topic == Topic::Checkpoint && m.step == 3000 {
            let c: CheckpointMsg = decode(&data).unwrap();
            let mut st = c.to_state::<2>().unwrap();
            st.particles.vel[3][0] = -st.particles.vel[3][0];
            data = encode(&CheckpointMsg::of(
                &st,
                info.cfg.numerics.dt,
                &c.config_hash,
            ));
            changed += 1;
        }
        rec.write(&Message {
            topic: m.topic,
            step: m.step,
            log_time: m.log_time,
            data,
        })
        .unwrap();
    }
    rec.finish().unwrap();
    assert_eq!(changed, 1);
    let g = resolve(&GeometrySpec::default(), &info.base).unwrap();
    let e = counts_by_resimulation(&bad, &g, &info.base, 0, 3000, 10).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Mismatch, "{e}");
    assert!(
        e.to_string().contains(
            "re-simulation of the segment 0..3000 does not reproduce the recorded checkpoint"
        ),
        "{e}"
    );
    // The untouched recording re-simulates cleanly over the same steps.
    counts_by_resimulation(p, &g, &info.base, 0, 3000, 10).unwrap();
}

fn input_error(p: &Path, o: Options) -> String {
    match analyze(p, &o) {
        Err(Error::OutOfRange(e)) => e.to_string(),
        other => panic!("expected an input error, got {:?}", other.map(|r| r.source)),
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let p = short();
    let geo = |g: GeometrySpec| Options {
        geometry: g,
        ..opts(2000)
    };
    let e = input_error(
        p,
        geo(GeometrySpec {
            slices_at: Some(vec![0.0025]),
            ..Default::default()
        }),
    );
    assert!(
        e.contains("--slices-at = 0.0025") && e.contains("L_x = 0.002"),
        "{e}"
    );
    let e = input_error(
        p,
        geo(GeometrySpec {
            ny: Some(1),
            ..Default::default()
        }),
    );
    assert!(e.contains("--ny = 1") && e.contains(">= 2"), "{e}");
    let e = input_error(
        p,
        geo(GeometrySpec {
            slice_width: Some(0.0),
            ..Default::default()
        }),
    );
    assert!(e.contains("--slice-width = 0") && e.contains("> 0"), "{e}");
    let e = input_error(
        p,
        geo(GeometrySpec {
            nz: Some(2),
            ..Default::default()
        }),
    );
    assert!(e.contains("--nz = 2") && e.contains("2D"), "{e}");
    let e = input_error(
        p,
        Options {
            until_step: Some(50_000),
            ..opts(2000)
        },
    );
    assert!(
        e.contains("--until-step = 50000") && e.contains("ends at step 12000"),
        "{e}"
    );
    let e = input_error(p, opts(12_000));
    assert!(
        e.contains("--from-step = 12000") && e.contains("12000"),
        "{e}"
    );
    let e = input_error(
        p,
        Options {
            sample_every: Some(0),
            ..opts(2000)
        },
    );
    assert!(e.contains("--sample-every = 0"), "{e}");
    // Too short for the default steady-state start (one transit ~ 52000 steps).
    let e = analyze(p, &Options::default()).unwrap_err().to_string();
    assert!(e.contains("too short") && e.contains("--from-step"), "{e}");
}

#[test]
fn outputs_hold_no_nan_and_figures_are_written() {
    let p = short();
    let r = analyze(p, &opts(2000)).unwrap();
    let text = format!(
        "{}{}{}",
        output::summary(&r),
        output::csv(&r),
        output::json(&r)
    );
    for bad in ["NaN", "nan", "inf"] {
        assert!(!text.contains(bad), "output contains {bad}");
    }
    assert!(r.measures.lambda_fit.is_some());
    assert!(r.clustering.as_ref().unwrap().index.is_some());
    assert!(r.msd.as_ref().unwrap().exponent.is_some());
    let tables = output::tables(&r);
    let names: Vec<&str> = tables.iter().map(|t| t.0).collect();
    assert_eq!(names, ["slices", "lambda", "dispersion", "msd"]);
    assert_eq!(tables[1].1.lines().count(), 1 + 40);
    let dir = tmp("figs");
    let files = chanmix::plot::write_figures(&r, &dir).unwrap();
    for stem in ["fig1_snapshot", "fig2_mu", "fig3_lambda"] {
        for ext in ["svg", "png"] {
            let f = dir.join(format!("{stem}.{ext}"));
            assert!(files.contains(&f), "{} missing", f.display());
            assert!(std::fs::metadata(&f).unwrap().len() > 1000);
        }
    }
    let png = std::fs::read(dir.join("fig3_lambda.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn three_d_geometry_averages_over_z_and_checks_nz() {
    use chanmix::analysis::geometry::{base_map, BaseGrid};
    let base = BaseGrid {
        n: vec![10, 8, 4],
        lengths: vec![0.002, 0.0005, 0.0002],
    };
    let g = resolve(
        &GeometrySpec {
            ny: Some(4),
            nz: Some(2),
            ..Default::default()
        },
        &base,
    )
    .unwrap();
    assert_eq!((g.slices.len(), g.ny, g.nz), (10, 4, 2));
    assert!(base_map(&g, &base).is_ok());
    let g3 = resolve(
        &GeometrySpec {
            nz: Some(3),
            ..Default::default()
        },
        &base,
    )
    .unwrap();
    let e = base_map(&g3, &base).unwrap_err().to_string();
    assert!(
        e.contains("--nz = 3") && e.contains("4 boxes along z"),
        "{e}"
    );
    // rho from z-averaged counts: the ratio of the sums over z.
    let mut c = Counts::new(g.boxes(), false);
    c.samples = 2;
    let (s, iy) = (3, 1);
    c.n1[g.index(s, iy, 0)] = 30;
    c.n2[g.index(s, iy, 0)] = 10;
    c.n1[g.index(s, iy, 1)] = 0;
    c.n2[g.index(s, iy, 1)] = 20;
    let m = measure(&g, &c, None, 0.4, 0.0016);
    let row = m
        .intervals
        .iter()
        .find(|r| r.slice == s && r.interval == iy)
        .unwrap();
    assert_eq!(row.rho1, Some(0.5));
    assert_eq!(row.mu, Some(1.0));
    assert_eq!((row.n1, row.n2), (7.5, 7.5)); // 30 / (2 samples x 2 boxes)
}

#[test]
fn a_saturated_slice_is_left_out_of_the_lambda_fit() {
    // mu_i = 1 - |rho_1 - rho_2|: intervals of 50/50 count 1, pure ones 0.
    let g = one_slice_geometry(0.01, 4);
    let fill = |mixed: usize| {
        let mut c = Counts::new(4, false);
        c.samples = 10;
        for i in 0..4 {
            let (a, b) = if i < mixed {
                (5, 5)
            } else if i % 2 == 0 {
                (10, 0)
            } else {
                (0, 10)
            };
            c.n1[i] = a;
            c.n2[i] = b;
        }
        measure(&g, &c, None, 0.4, 0.01)
    };
    // Lambda / n_s = 2/4 is at the bound, in the fit; 3/4 is beyond it.
    let half = fill(2);
    assert_eq!(half.lambda[0].lambda_per_ns, 0.5);
    assert!(half.lambda[0].in_fit);
    let most = fill(3);
    assert_eq!(most.lambda[0].lambda_per_ns, 0.75);
    assert_eq!(most.lambda[0].empty, 0);
    assert!(!most.lambda[0].in_fit);
    // An analysis written before the rule (the slice in its fit) is
    // brought under it by the one function that holds the rule.
    let mut old = most.clone();
    old.lambda[0].in_fit = true;
    old.apply_fit_rule();
    assert!(!old.lambda[0].in_fit);
    assert_eq!(old.fit_range(), None);
    let mut again = half.clone();
    again.apply_fit_rule();
    assert_eq!(again, half);
}
