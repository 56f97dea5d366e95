//! `chanmix demo`: the README's first command. Runs the quick-2d preset,
//! printing the parameters and the diagnostics.

use super::run::{print_diagnostics, progress, simulate, steps_for};
use crate::config::RunConfig;
use anyhow::Result;
use clap::Args;

/// Options of `chanmix demo`.
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let cfg = RunConfig::preset("quick-2d", &[])?;
    cfg.validate(false)?;
    let d = cfg.derived();
    let n = steps_for(&cfg, None, Some(2.0 * cfg.domain.lx / d.mean_velocity))?;
    println!(
        "chanmix demo: preset quick-2d ({} x {} m, R_lambda = {}, rho_v = {})",
        cfg.domain.lx, cfg.domain.ly, d.reynolds, cfg.particles.volume_fraction
    );
    println!(
        "  <u_s> = {:.4} m/s, sigma_u^2 = {:.4} m^2/s^2, <eps> = {:.4} m^2/s^3, St = {:.4}, T_L = {:.3e} s, t_eta = {:.3e} s",
        d.mean_velocity, d.sigma_u2, d.mean_dissipation, d.stokes, d.t_lagrangian, d.t_eta
    );
    println!(
        "  N ~ {:.0} particles, {} steps of {:e} s (two transits)",
        cfg.expected_particles(),
        n,
        cfg.numerics.dt
    );
    let pool = super::thread_pool(a.threads)?;
    let pb = progress(n, false, "demo");
    let out = pool.install(|| simulate::<2>(&cfg, n, &pb))?;
    println!("  simulated {} steps in {:.2} s", out.steps, out.seconds);
    print_diagnostics(&out.diagnostics, cfg.material.radius);
    Ok(())
}
