//! Output of a report: a readable summary, CSV tables (one per table) and
//! JSON. Undefined values are empty CSV fields and JSON nulls.

use super::Report;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::text::{sig, table as num, table_opt as opt};

fn osig(v: Option<f64>, digits: usize) -> String {
    v.map(|x| sig(x, digits)).unwrap_or_else(|| "-".into())
}

/// The CSV tables: (name, text).
pub fn tables(r: &Report) -> Vec<(&'static str, String)> {
    let m = &r.measures;
    let mut slices = String::from(
        "slice,x_m,interval,y_from_center_m,n1_mean,n2_mean,rho1,rho2,mu,erfinv_1m2rho1,dispersion_index\n",
    );
    for i in &m.intervals {
        let _ = writeln!(
            slices,
            "{},{},{},{},{},{},{},{},{},{},{}",
            i.slice,
            num(i.x),
            i.interval,
            num(i.y),
            num(i.n1),
            num(i.n2),
            opt(i.rho1),
            opt(i.rho2),
            opt(i.mu),
            opt(i.erfinv),
            opt(i.dispersion_index)
        );
    }
    let mut lambda = String::from(
        "slice,x_m,x_lo_m,x_hi_m,lambda,lambda_per_ns,empty_intervals,particles_mean,in_fit,dispersion_index,fit_lambda\n",
    );
    for l in &m.lambda {
        let fitv = m.lambda_fit.as_ref().map(|f| f.intercept + f.slope * l.x);
        let _ = writeln!(
            lambda,
            "{},{},{},{},{},{},{},{},{},{},{}",
            l.slice,
            num(l.x),
            num(l.x_lo),
            num(l.x_hi),
            num(l.lambda),
            num(l.lambda_per_ns),
            l.empty,
            num(l.particles),
            l.in_fit,
            opt(l.dispersion_index),
            opt(fitv)
        );
    }
    let mut disp = String::from(
        "slice,x_m,slope_per_m,d_m2_s,d_se_m2_s,points,saturated,d_over_dref,d_over_dref_se,d_taylor_m2_s\n",
    );
    for d in &m.dispersion {
        let _ = writeln!(
            disp,
            "{},{},{},{},{},{},{},{},{},{}",
            d.slice,
            num(d.x),
            opt(d.slope),
            opt(d.d),
            opt(d.d_se),
            d.points,
            d.saturated,
            opt(d.d_over_ref),
            opt(d.d_over_ref_se),
            num(r.taylor_diffusivity)
        );
    }
    let mut msd =
        String::from("particles,binned_by,lag_steps,lag_s,distance_m,msd_m2,msd_se_m2,samples\n");
    if let Some(ms) = &r.msd {
        for (class, by, rows) in [
            ("free", "time", &ms.rows),
            ("reflected", "time", &ms.reflected_rows),
            ("free", "distance", &ms.distance_rows),
            ("reflected", "distance", &ms.reflected_distance_rows),
        ] {
            for row in rows {
                let _ = writeln!(
                    msd,
                    "{class},{by},{},{},{},{},{},{}",
                    num(row.lag_steps),
                    num(row.lag),
                    num(row.distance),
                    num(row.msd),
                    opt(row.msd_se),
                    row.particles
                );
            }
        }
    }
    vec![
        ("slices", slices),
        ("lambda", lambda),
        ("dispersion", disp),
        ("msd", msd),
    ]
}

/// All tables as one CSV stream (each preceded by `# table: NAME`).
pub fn csv(r: &Report) -> String {
    let mut s = String::new();
    for (name, t) in tables(r) {
        let _ = writeln!(s, "# table: {name}");
        s.push_str(&t);
        s.push('\n');
    }
    s
}

/// The report as JSON.
pub fn json(r: &Report) -> String {
    serde_json::to_string_pretty(r).expect("report serialises")
}

/// The readable summary.
pub fn summary(r: &Report) -> String {
    let mut s = String::new();
    let g = &r.geometry;
    let m = &r.measures;
    let dims = if r.dim == 3 {
        format!("{} x {} x {} m", r.lengths[0], r.lengths[1], r.lengths[2])
    } else {
        format!("{} x {} m", r.lengths[0], r.lengths[1])
    };
    let _ = writeln!(s, "analysis of {}", r.file);
    let _ = writeln!(
        s,
        "  {}D box {dims}, R_lambda = {}, rho_v = {}, <u_s> = {} m/s, dt = {:e} s",
        r.dim,
        r.reynolds,
        r.volume_fraction,
        sig(r.mean_velocity, 4),
        r.dt
    );
    let _ = writeln!(
        s,
        "  steps ({}, {}]: {} samples; start: {}",
        r.from_step, r.until_step, r.samples, r.start_rule
    );
    match (&r.resimulation, &r.resimulation_reason) {
        (Some(ri), reason) => {
            let _ = writeln!(
                s,
                "  source: re-simulation of {} segments ({} steps, sampled every {} steps, {:.2} s), each verified bit for bit against its closing checkpoint{}",
                ri.segments,
                ri.steps,
                ri.sample_every,
                ri.seconds,
                reason
                    .as_ref()
                    .map(|w| format!("; because {w}"))
                    .unwrap_or_default()
            );
        }
        _ => {
            let _ = writeln!(s, "  source: {}", r.source);
        }
    }
    let _ = writeln!(
        s,
        "  geometry: {} slices of width {} m, n_s = {} intervals across y{}",
        g.slices.len(),
        sig(g.width, 4),
        g.ny,
        if g.dim == 3 {
            format!(", {} across z (averaged over z)", g.nz)
        } else {
            String::new()
        }
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "  {:>10} {:>8} {:>9} {:>6} {:>11} {:>11} {:>8} {:>8}",
        "x [m]", "Lambda", "Lambda/ns", "empty", "D [m^2/s]", "+-", "D/Dref", "var/mean"
    );
    for (l, d) in m.lambda.iter().zip(&m.dispersion) {
        let _ = writeln!(
            s,
            "  {:>10} {:>8} {:>9} {:>6} {:>11} {:>11} {:>8} {:>8}",
            sig(l.x, 4),
            sig(l.lambda, 4),
            sig(l.lambda_per_ns, 3),
            l.empty,
            osig(d.d, 3),
            osig(d.d_se, 2),
            osig(d.d_over_ref, 3),
            osig(l.dispersion_index, 3)
        );
    }
    let _ = writeln!(s);
    match &m.lambda_fit {
        Some(f) => {
            let _ = writeln!(
                s,
                "  Lambda(x) = {} + {} x: dLambda/dx = {} +- {} 1/m, R^2 = {} ({} slices)",
                sig(f.intercept, 4),
                sig(f.slope, 4),
                sig(f.slope, 4),
                osig(f.slope_se, 2),
                osig(f.r2, 3),
                f.n
            );
        }
        None => {
            let _ = writeln!(
                s,
                "  Lambda(x): no fit (fewer than 2 slices without empty intervals)"
            );
        }
    }
    match (m.x_ref, m.d_ref) {
        (Some(x), Some(dr)) => {
            let _ = writeln!(
                s,
                "  D(x_ref = {} m) = {} m^2/s; Taylor D_E = sigma_u^2 T_L = {} m^2/s (D_ref/D_E = {})",
                sig(x, 4),
                sig(dr, 3),
                sig(r.taylor_diffusivity, 3),
                sig(dr / r.taylor_diffusivity, 3)
            );
        }
        _ => {
            let _ = writeln!(
                s,
                "  D: no slice gives a dispersion coefficient; Taylor D_E = {} m^2/s",
                sig(r.taylor_diffusivity, 3)
            );
        }
    }
    if let Some(c) = &r.clustering {
        let _ = writeln!(
            s,
            "  clustering: var/mean of box counts = {} over {} boxes (Poisson 1; < 1 more regular, > 1 clustered), from {}",
            osig(c.index, 3),
            c.boxes,
            c.source
        );
    }
    if let Some(ms) = &r.msd {
        let _ = writeln!(
            s,
            "  lateral MSD since entry: {} particles followed, {} of them reflected at a side boundary ({}); free particles: exponent alpha = {} +- {} (4: accelerated from rest by the drag, 2 ballistic, 1 diffusive) over lags {}; saturation L_y^2/6 = {} m^2",
            ms.particles,
            ms.reflected_particles,
            ms.source,
            osig(ms.exponent, 3),
            osig(ms.exponent_se, 2),
            ms.fit_range
                .map(|(a, b)| format!("{} .. {} s", sig(a, 3), sig(b, 3)))
                .unwrap_or_else(|| "-".into()),
            sig(ms.saturation, 3)
        );
    }
    if let Some(d) = &r.dynamics {
        let _ = writeln!(
            s,
            "  dynamics over {} transits (steps ({}, {}], {} particles on average): {} collisions per particle per transit (touching pair-steps over t_c/dt), mean overlap {} m (largest of the run {} m), {} wall hits per particle per transit, outflow {} per transit ({} of the box)",
            sig(d.transits, 3),
            d.from_step,
            d.until_step,
            sig(d.mean_particles, 4),
            osig(d.collisions_per_particle_per_transit, 3),
            osig(d.overlap_mean, 3),
            sig(d.overlap_max, 3),
            sig(d.wall_hits_per_particle_per_transit, 3),
            sig(d.outflow_per_transit, 4),
            sig(d.outflow_per_particle_per_transit, 3)
        );
    }
    for n in &r.notes {
        let _ = writeln!(s, "  note: {n}");
    }
    s
}

/// Writes the tables (CSV), the summary and the JSON into `dir`, each by
/// the output protocol ([`crate::output::write_file`]: an earlier regular
/// file is replaced whole, anything else at a name is refused).
pub fn write_tables(r: &Report, dir: &Path) -> Result<Vec<PathBuf>, crate::error::OutputError> {
    use crate::output::write_file;
    crate::output::OutputDir::make(dir)?.keep();
    let mut out = Vec::new();
    for (name, t) in tables(r) {
        out.push(write_file(&dir.join(format!("{name}.csv")), t.as_bytes())?);
    }
    out.push(write_file(&dir.join("summary.txt"), summary(r).as_bytes())?);
    out.push(write_file(&dir.join("analysis.json"), json(r).as_bytes())?);
    Ok(out)
}
