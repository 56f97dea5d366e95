//! `chanmix demo`: the README's first command. Records the quick-2d preset
//! (about 2.5 transits), prints the parameters and the diagnostics, verifies
//! the replay bit for bit, and analyses the recording at two geometries (one
//! from the base grid, one by re-simulation), writing tables and figures.

use super::analyze::{write_outputs, AnalysisArgs};
use super::run::{print_diagnostics, progress};
use super::thread_pool;
use crate::analysis::Report;
use crate::config::RunConfig;
use crate::lifecycle::{RecordOptions, Recording};
use crate::text::sig;
use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Options of `chanmix demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Worker threads (default: all cores).
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize)]
    pub threads: Option<usize>,
    /// Where the recording, tables and figures go.
    #[arg(long, default_value = "runs/demo")]
    pub out: PathBuf,
}

/// Overrides of the demo's recording: denser frames for the MSD.
const DEMO_SET: [&str; 1] = ["record.frame_every=1000"];

fn finding(r: &Report) -> String {
    let m = &r.measures;
    let lam = m
        .lambda_fit
        .as_ref()
        .map(|f| {
            format!(
                "dLambda/dx = {}{} 1/m (R^2 = {})",
                sig(f.slope, 4),
                f.slope_se
                    .map(|s| format!(" +- {}", sig(s, 2)))
                    .unwrap_or_default(),
                f.r2.map(|v| sig(v, 3)).unwrap_or_else(|| "-".into())
            )
        })
        .unwrap_or_else(|| "no Lambda(x) fit".into());
    let d = match (m.x_ref, m.d_ref) {
        (Some(x), Some(d)) => {
            let se = m
                .dispersion
                .iter()
                .find(|row| row.x == x)
                .and_then(|row| row.d_se)
                .map(|s| format!(" +- {}", sig(s, 2)))
                .unwrap_or_default();
            format!("D(x = {} mm) = {}{se} m^2/s", sig(x * 1e3, 3), sig(d, 3))
        }
        _ => "no D".into(),
    };
    format!("{lam}, {d}")
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let t_all = Instant::now();
    let set: Vec<String> = DEMO_SET.iter().map(|s| s.to_string()).collect();
    let cfg = RunConfig::preset("quick-2d", &set)?;
    cfg.validate(false)?;
    let n = demo_steps(&cfg)?;
    print_header(&cfg, n);
    std::fs::create_dir_all(&a.out).map_err(|e| crate::Error::io("cannot create", &a.out, e))?;
    let pool = thread_pool(a.threads)?;
    let rec = pool.install(|| record(&cfg, n, &a.out.join("quick-2d.mcap")))?;
    pool.install(|| verify_replay(&rec))?;
    // 3. Analyse on the base grid (the recording's 40 x 20 boxes).
    let base = AnalysisArgs {
        threads: a.threads,
        ..Default::default()
    };
    let (rb, files_b, base_dir) = analyse(&rec, &base, &a.out.join("base-grid"))?;
    println!(
        "3. analysed from the base grid ({} slices x n_s = {}, steps ({}, {}], {:.2} s): {}",
        rb.geometry.slices.len(),
        rb.geometry.ny,
        rb.from_step,
        rb.until_step,
        rb.seconds,
        finding(&rb.report)
    );
    println!("   steady state: {}", rb.start_rule);
    // 4. Analyse at a geometry off the base grid: narrower slices, n_s = 16.
    let fine = AnalysisArgs {
        slice_spacing: Some(1.0e-4),
        slice_width: Some(2.5e-5),
        ny: Some(16),
        threads: a.threads,
        ..Default::default()
    };
    let (rr, files_r, resim_dir) = analyse(&rec, &fine, &a.out.join("resimulated"))?;
    let ri = rr.resimulation.as_ref().ok_or_else(|| {
        crate::Error::Usage("the second geometry was expected to need re-simulation".into())
    })?;
    println!(
        "4. analysed by re-simulation ({} slices of width {} mm x n_s = {}; {} segments, {} steps, each verified against its checkpoint; {:.2} s): {}",
        rr.geometry.slices.len(),
        sig(rr.geometry.width * 1e3, 3),
        rr.geometry.ny,
        ri.segments,
        ri.steps,
        rr.seconds,
        finding(&rr.report)
    );
    print_findings(&rb.report, cfg.derived().reynolds);
    print_files("base grid", &base_dir, &files_b);
    print_files("re-simulation", &resim_dir, &files_r);
    println!(
        "demo done in {:.1} s; the recording is {}",
        t_all.elapsed().as_secs_f64(),
        rec.display()
    );
    Ok(())
}

/// About 2.5 transits, ending on a checkpoint.
fn demo_steps(cfg: &RunConfig) -> Result<u64> {
    let transit = cfg.transit_time() / cfg.numerics.dt;
    let ck = cfg.cadences()?.checkpoint_every;
    Ok(((2.5 * transit / ck as f64).round() as u64).max(1) * ck)
}

fn print_header(cfg: &RunConfig, n: u64) {
    let d = cfg.derived();
    let transit = cfg.transit_time() / cfg.numerics.dt;
    println!(
        "chanmix demo: preset quick-2d ({} x {} m, R_lambda = {}, rho_v = {})",
        cfg.domain.lx, cfg.domain.ly, d.reynolds, cfg.particles.volume_fraction
    );
    println!(
        "  <u_s> = {:.4} m/s, sigma_u^2 = {:.4} m^2/s^2, <eps> = {:.4} m^2/s^3, St = {:.4}, T_L = {:.3e} s, t_eta = {:.3e} s",
        d.mean_velocity, d.sigma_u2, d.mean_dissipation, d.stokes, d.t_lagrangian, d.t_eta
    );
    println!(
        "  N ~ {:.0} particles, {} steps of {:e} s ({:.2} transits of {:.0} steps)",
        cfg.expected_particles(),
        n,
        cfg.numerics.dt,
        n as f64 / transit,
        transit
    );
}

/// 1. Records the run (through the library API), prints its last diagnostics.
fn record(cfg: &RunConfig, n: u64, out: &Path) -> Result<PathBuf> {
    let opts = RecordOptions {
        overwrite: true,
        ..Default::default()
    };
    let pb = progress(n, false, "record");
    let mut rec = Recording::create(out, cfg, n, opts)?;
    rec.run(&mut |s| pb.set_position(s))?;
    pb.finish_and_clear();
    let s = rec.finish()?;
    eprintln!(
        "recorded {} steps in {:.2} s into {} ({:.2} MB)",
        s.steps,
        s.seconds,
        s.path.display(),
        s.bytes as f64 / 1e6
    );
    println!("1. recorded {} in {:.2} s", s.path.display(), s.seconds);
    print_diagnostics(&s.diagnostics, cfg.material.radius);
    Ok(s.path)
}

/// 2. Verifies the replay bit for bit.
fn verify_replay(rec: &Path) -> Result<()> {
    let t0 = Instant::now();
    let v = crate::replay::verify(rec, |_| {})?;
    if let Some(m) = v.mismatch {
        return Err(crate::Error::Mismatch(m).into());
    }
    println!(
        "2. replay --verify: {} segments, {} messages match bit for bit ({:.2} s)",
        v.segments,
        v.messages,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// An analysis with its wall time.
struct Timed {
    report: Report,
    seconds: f64,
}

impl std::ops::Deref for Timed {
    type Target = Report;
    fn deref(&self) -> &Report {
        &self.report
    }
}

/// Analyses `rec` with `args` and writes tables and figures into `dir`.
fn analyse(rec: &Path, args: &AnalysisArgs, dir: &Path) -> Result<(Timed, Vec<PathBuf>, PathBuf)> {
    let t0 = Instant::now();
    let report = args.run(rec)?;
    let files = write_outputs(&report, dir)?;
    let seconds = t0.elapsed().as_secs_f64();
    Ok((Timed { report, seconds }, files, dir.to_path_buf()))
}

/// What the base-grid analysis found, in words.
fn print_findings(rb: &Report, reynolds: f64) {
    println!();
    println!("what it found (quick-2d, R_lambda = {reynolds}):");
    if let Some(f) = &rb.measures.lambda_fit {
        println!(
            "  the mixing zone grows linearly along the channel: dLambda/dx = {} +- {} 1/m (n_s = {}), Lambda/n_s reaches {} at the outlet",
            sig(f.slope, 4),
            f.slope_se.map(|s| sig(s, 2)).unwrap_or_else(|| "-".into()),
            rb.geometry.ny,
            rb.measures
                .lambda
                .last()
                .map(|l| sig(l.lambda_per_ns, 3))
                .unwrap_or_default()
        );
    }
    if let Some(dr) = rb.measures.d_ref {
        println!(
            "  lateral dispersion D(x_ref) = {} m^2/s, {} times the Taylor value D_E = sigma_u^2 T_L = {} m^2/s (the paper too finds D orders of magnitude below D_E)",
            sig(dr, 3),
            sig(dr / rb.taylor_diffusivity, 3),
            sig(rb.taylor_diffusivity, 3)
        );
    }
    if let Some(ms) = &rb.msd {
        println!(
            "  lateral MSD of single particles ~ t^alpha with alpha = {} +- {} over {} particles ({}): {}",
            ms.exponent.map(|v| sig(v, 3)).unwrap_or_else(|| "-".into()),
            ms.exponent_se.map(|v| sig(v, 2)).unwrap_or_else(|| "-".into()),
            ms.particles,
            ms.fit_range
                .map(|(a, b)| format!("{} .. {} ms", sig(a * 1e3, 2), sig(b * 1e3, 2)))
                .unwrap_or_default(),
            msd_regime(ms.exponent)
        );
    }
    if let Some(c) = &rb.clustering {
        println!(
            "  clustering: variance/mean of box counts = {} (Poisson 1), from {}",
            c.index.map(|v| sig(v, 3)).unwrap_or_else(|| "-".into()),
            c.source
        );
    }
    println!();
}

/// The regime an MSD exponent indicates.
fn msd_regime(exponent: Option<f64>) -> &'static str {
    match exponent {
        Some(x) if x > 2.2 => "faster than ballistic: particles enter with the mean flow's velocity and are still being accelerated laterally by the drag within one transit",
        Some(x) if x > 1.5 => "close to ballistic",
        Some(x) if x > 0.7 => "close to diffusive",
        Some(_) => "sub-diffusive",
        None => "-",
    }
}

fn print_files(what: &str, dir: &Path, files: &[PathBuf]) {
    let names: Vec<String> = files
        .iter()
        .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
        .collect();
    println!("  {what}: {}/ {}", dir.display(), names.join(" "));
}
