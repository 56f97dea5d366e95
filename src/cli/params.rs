//! `chanmix params`: the paper's Table I derived from R_lambda, with the
//! cells where the printed table differs from the formulas marked.

use crate::config::RunConfig;
use crate::error::{num, ConfigError, OutOfRange};
use crate::params::{paper_differences, Derived, Material, PAPER_R};
use anyhow::Result;
use clap::Args;
use serde::Serialize;

/// Options of `chanmix params`.
#[derive(Args, Debug)]
pub struct ParamsArgs {
    /// Reynolds numbers R_lambda (default: the paper's Table I rows).
    #[arg(long, allow_hyphen_values = true, value_delimiter = ',')]
    pub reynolds: Vec<f64>,
    /// Volume (area) fraction rho_v, for the particle count.
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.2)]
    pub rho_v: f64,
    /// Dimension (2: paper-2d box, 3: paper-3d box), for the box, N and transit time.
    #[arg(long, allow_hyphen_values = true, value_parser = super::count_usize, default_value_t = 2)]
    pub dim: usize,
    /// Output format.
    #[arg(long, default_value = "table", value_parser = ["table", "csv", "json"])]
    pub format: String,
    /// DEM time step [s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 1.0e-7)]
    pub dt: f64,
}

/// One row of the derived table.
#[derive(Serialize, Debug)]
pub struct Row {
    /// The derived parameters.
    #[serde(flatten)]
    pub derived: Derived,
    /// Transit time L_x / <u_s> [s].
    pub transit_time: f64,
    /// Steady-state particle count N.
    pub particles: f64,
    /// Binary contact time t_c [s].
    pub contact_time: f64,
    /// DEM time step in use [s].
    pub dt: f64,
    /// The tracer SDE's step in DEM steps (`turbulence.tracer_every`).
    #[serde(rename = "tracer_every")]
    pub sde_every: u64,
    /// Columns where the paper's printed Table I differs: (column, printed).
    pub paper_differs: Vec<(String, f64)>,
}

/// The configuration keys that `chanmix params` sets from its options.
const OPTION_KEYS: [(&str, &str); 3] = [
    ("turbulence.reynolds", "--reynolds"),
    ("particles.volume_fraction", "--rho-v"),
    ("numerics.dt", "--dt"),
];

/// A validation error of the configuration `params` built, reworded for
/// its options: the field and any advice name `--dt`, not `numerics.dt`.
fn as_options(e: ConfigError) -> ConfigError {
    match e {
        ConfigError::OutOfRange(mut o) => {
            for (key, opt) in OPTION_KEYS {
                if o.field == key {
                    o.field = opt.to_string();
                }
                o.limit = o.limit.replace(key, opt);
            }
            ConfigError::OutOfRange(o)
        }
        other => other,
    }
}

/// Runs `chanmix params`.
pub fn run(a: ParamsArgs) -> Result<()> {
    if a.dim != 2 && a.dim != 3 {
        return Err(OutOfRange::new("--dim", a.dim, "must be 2 or 3").into());
    }
    let reynolds: Vec<f64> = if a.reynolds.is_empty() {
        PAPER_R.to_vec()
    } else {
        a.reynolds.clone()
    };
    let m = Material::default();
    let preset = if a.dim == 2 { "paper-2d" } else { "paper-3d" };
    let mut rows = Vec::new();
    for &r in &reynolds {
        if !(r.is_finite() && r >= 3.41) {
            return Err(OutOfRange::new(
                "--reynolds",
                num(r),
                "must be a finite number >= 3.41 (sigma_chi^2 >= 0)",
            )
            .into());
        }
        // The options go into the configuration as numbers, not as
        // `--set` text (whose decimal form of 1e308 or NaN is no TOML
        // number), and its errors name the option that was typed.
        let mut cfg = RunConfig::preset(preset, &[])?;
        cfg.turbulence.reynolds = r;
        cfg.particles.volume_fraction = a.rho_v;
        cfg.numerics.dt = a.dt;
        cfg.validate(true).map_err(as_options)?;
        let d = Derived::new(r, &m);
        rows.push(Row {
            transit_time: cfg.transit_time(),
            particles: cfg.expected_particles(),
            contact_time: m.contact_time().unwrap_or(f64::NAN),
            dt: a.dt,
            sde_every: cfg.sde_every(),
            paper_differs: paper_differences(&d),
            derived: d,
        });
    }
    match a.format.as_str() {
        "json" => println!("{}", serde_json::to_string_pretty(&rows)?),
        "csv" => {
            println!("R_lambda,St,u_s,eps,sigma_u2,tau_eta,sigma_chi2,T_L,t_eta,T_chi,D_E,transit_time,N,t_c,dt,tracer_every,paper_differs");
            for r in &rows {
                let d = &r.derived;
                let diff: Vec<String> = r
                    .paper_differs
                    .iter()
                    .map(|(c, p)| format!("{c}={p}"))
                    .collect();
                println!(
                    "{},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:.0},{:e},{:e},{},{}",
                    d.reynolds, d.stokes, d.mean_velocity, d.mean_dissipation, d.sigma_u2, d.tau_eta,
                    d.sigma_chi2, d.t_lagrangian, d.t_eta, d.t_chi, d.taylor_diffusivity, r.transit_time,
                    r.particles, r.contact_time, r.dt, r.sde_every, diff.join(";")
                );
            }
        }
        _ => print_table(&rows, &a),
    }
    Ok(())
}

fn print_table(rows: &[Row], a: &ParamsArgs) {
    let m = Material::default();
    println!(
        "chanmix params: {}D, rho_v = {}, r = {} m, rho_i = {} kg/m^3, nu = {} m^2/s, rho_f = {} kg/m^3, dt = {:e} s",
        a.dim, a.rho_v, m.radius, m.density, m.viscosity, m.fluid_density, a.dt
    );
    println!(
        "contact: k = {} kg/s^2, gamma0 = {:e} kg/s, m = {:.4e} kg, t_c = {:.3e} s, restitution = {:.3}, dt = t_c/{:.0}",
        m.stiffness,
        m.damping,
        m.mass(),
        m.contact_time().unwrap_or(f64::NAN),
        m.restitution().unwrap_or(f64::NAN),
        m.contact_time().unwrap_or(f64::NAN) / a.dt
    );
    println!();
    let header = [
        "R_lambda",
        "St",
        "<u_s>",
        "<eps>",
        "sigma_u^2",
        "tau_eta",
        "sigma_chi^2",
        "T_L",
        "t_eta",
        "T_chi",
        "D_E",
        "transit",
        "N",
        "tracer_dt",
    ];
    let units = [
        "-", "-", "m/s", "m^2/s^3", "m^2/s^2", "s", "-", "s", "s", "s", "m^2/s", "s", "-", "steps",
    ];
    let mut table: Vec<Vec<String>> = vec![
        header.iter().map(|s| s.to_string()).collect(),
        units.iter().map(|s| s.to_string()).collect(),
    ];
    let mark = |r: &Row, col: &str, s: String| -> String {
        if r.paper_differs.iter().any(|(c, _)| c == col) {
            format!("{s}*")
        } else {
            s
        }
    };
    for r in rows {
        let d = &r.derived;
        table.push(vec![
            format!("{}", d.reynolds),
            mark(r, "St", format!("{:.4}", d.stokes)),
            mark(r, "u_s", format!("{:.4}", d.mean_velocity)),
            mark(r, "eps", format!("{:.4e}", d.mean_dissipation)),
            mark(r, "sigma_u2", format!("{:.4e}", d.sigma_u2)),
            format!("{:.3e}", d.tau_eta),
            format!("{:.4}", d.sigma_chi2),
            format!("{:.3e}", d.t_lagrangian),
            format!("{:.3e}", d.t_eta),
            format!("{:.3e}", d.t_chi),
            format!("{:.3e}", d.taylor_diffusivity),
            format!("{:.3e}", r.transit_time),
            format!("{:.0}", r.particles),
            format!("{}", r.sde_every),
        ]);
    }
    let widths: Vec<usize> = (0..header.len())
        .map(|c| table.iter().map(|row| row[c].len()).max().unwrap_or(0))
        .collect();
    for (k, row) in table.iter().enumerate() {
        let line: Vec<String> = row
            .iter()
            .enumerate()
            .map(|(c, s)| format!("{:>w$}", s, w = widths[c]))
            .collect();
        println!("{}", line.join("  "));
        if k == 1 {
            println!(
                "{}",
                "-".repeat(widths.iter().sum::<usize>() + 2 * (widths.len() - 1))
            );
        }
    }
    let diffs: Vec<String> = rows
        .iter()
        .flat_map(|r| {
            r.paper_differs.iter().map(move |(c, p)| {
                let ours = match c.as_str() {
                    "St" => r.derived.stokes,
                    "u_s" => r.derived.mean_velocity,
                    "eps" => r.derived.mean_dissipation,
                    _ => r.derived.sigma_u2,
                };
                format!(
                    "  R = {}: {} printed {} in the paper, formula gives {:.4}",
                    r.derived.reynolds, c, p, ours
                )
            })
        })
        .collect();
    if !diffs.is_empty() {
        println!();
        println!("* differs from the paper's printed Table I (misprints, physics-notes §1):");
        for d in diffs {
            println!("{d}");
        }
    }
}
