//! The inlet (physics-notes §4): the steady-state density it sustains, its
//! exact rate in a deterministic control, and the species it labels.

use crate::common;

use chanmix::config::RunConfig;
use chanmix::sim::Simulation;
use common::*;

/// DEM steps of one transit L_x / <u_s>.
fn transit_steps(c: &RunConfig) -> u64 {
    (c.domain.lx / c.derived().mean_velocity / c.numerics.dt).ceil() as u64
}

/// The steady-state area fraction the inlet sustains when every particle
/// moves at <u_s>: the inlet owes rho_v Ly <u_s> / (pi r^2) particles per
/// unit time and places their centres at x in [r, r + <u_s> dt), so each
/// stays (L_x - r - <u_s> dt / 2) / <u_s>: the box is short of rho_v by the
/// empty strip x < r at the inlet, a factor 1 - r/L_x (0.5 % in quick-2d).
fn expected_fraction(c: &RunConfig) -> f64 {
    let (lx, r) = (c.domain.lx, c.material.radius);
    let u_dt = c.derived().mean_velocity * c.numerics.dt;
    c.particles.volume_fraction * (lx - r - 0.5 * u_dt) / lx
}

/// Runs `skip` steps, then samples the area fraction every `every` steps
/// for `steps` more steps.
fn sample_fraction(c: &RunConfig, skip: u64, steps: u64, every: u64) -> Vec<f64> {
    let mut sim = Simulation::<2>::new(c).unwrap();
    sim.run(skip).unwrap();
    let mut out = Vec::new();
    for _ in 0..steps / every {
        sim.run(every).unwrap();
        out.push(fraction::<2>(c, sim.particle_count()));
    }
    out
}

fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, v.sqrt())
}

/// Tolerance in standard errors.
const Z: f64 = 4.0;

/// Residual systematic of the turbulent runs, relative. The expected value
/// assumes every particle crosses at <u_s>. With the quadratic drag,
/// 1/tau = beta |u_t| ~ 2.4 /s at R = 300, a particle's axial speed drifts by
/// ~ beta u_t^2 t_tr ~ 5e-3 m/s (1.3 % of <u_s>) within a transit, equally
/// often up and down; what remains in the mean residence time is the Jensen
/// term <(dv/v)^2> ~ 2e-4, and contacts and wall reflections shift the
/// axial speed less than that. We allow 1e-3.
const SYSTEMATIC: f64 = 1.0e-3;

fn check_density(name: &str, c: &RunConfig, samples: &[f64]) -> f64 {
    let want = expected_fraction(c);
    let (m, sd) = mean_sd(samples);
    // Standard error: the count decorrelates only once its particles have
    // been replaced, i.e. over about one transit, and the samples span one
    // transit, so we count them as ONE independent value (SE = sd), which
    // is conservative.
    let tol = Z * sd + SYSTEMATIC * want;
    println!(
        "{name}: {} samples, mean fraction {m:.5} (sd {sd:.5}), expected {want:.5} (rho_v {}), tol {tol:.5} ({:.2} %)",
        samples.len(),
        c.particles.volume_fraction,
        100.0 * tol / want
    );
    assert!(sd > 0.0, "{name}: the count never fluctuated");
    assert!(
        (m - want).abs() <= tol,
        "{name}: mean fraction {m} vs {want} (tol {tol})"
    );
    // "Within a few percent" of rho_v itself.
    assert!((m - c.particles.volume_fraction).abs() <= 0.03 * c.particles.volume_fraction);
    m
}

#[test]
fn steady_state_density_from_filled_and_empty_starts() {
    let filled = cfg("quick-2d", &[]);
    let t = transit_steps(&filled);
    assert!((51_000..53_000).contains(&t), "transit = {t} steps");
    let a = sample_fraction(&filled, t, t, 500);
    let ma = check_density("filled", &filled, &a);

    // From an empty channel the inlet fills the box in one transit; after
    // 1.5 transits it holds the same density.
    let empty = cfg("quick-2d", &["particles.initial=\"empty\""]);
    let b = sample_fraction(&empty, t + t / 2, t, 500);
    let mb = check_density("empty", &empty, &b);
    let (_, sa) = mean_sd(&a);
    let (_, sb) = mean_sd(&b);
    assert!((ma - mb).abs() <= Z * (sa * sa + sb * sb).sqrt() + 2.0 * SYSTEMATIC * ma);
}

#[test]
fn inflow_rate_is_exact_and_species_stay_apart_without_turbulence_and_contacts() {
    // Turbulence and contacts off: every particle moves at <u_s> exactly,
    // so the count is fixed by the inflow rate alone.
    let c = cfg(
        "quick-2d",
        &["turbulence.enabled=false", "physics.contacts=false"],
    );
    let t = transit_steps(&c);
    let ly = c.domain.ly;
    let mut sim = Simulation::<2>::new(&c).unwrap();
    // After 1.05 transits all pre-filled particles have left.
    sim.run(t + t / 20).unwrap();
    let first_inserted = sim.state().particles.id[0];
    let n0 = (c.expected_particles()).round() as u64;
    assert!(
        first_inserted >= n0,
        "pre-filled particle {first_inserted} still in the box"
    );
    let want = expected_fraction(&c) / c.particles.volume_fraction * c.expected_particles();
    for _ in 0..10 {
        sim.run(1000).unwrap();
        let s = sim.state();
        let n = s.particles.len() as f64;
        // One particle of slack for the fractional accumulator and the
        // whole-step residence.
        assert!((n - want).abs() <= 1.0, "{n} particles, want {want:.2}");
        let ok1 = s
            .particles
            .species
            .iter()
            .zip(&s.particles.pos)
            .all(|(&sp, x)| {
                if sp == 1 {
                    x[1] < 0.5 * ly
                } else {
                    x[1] >= 0.5 * ly
                }
            });
        assert!(ok1, "a particle crossed the midline without turbulence");
        let [n1, n2] = s.species_counts();
        assert!(n1 > 0 && n2 > 0);
        // Both halves are fed equally: binomial spread 4 sigma.
        let sd = (n / 4.0).sqrt();
        assert!((n1 as f64 - n / 2.0).abs() <= Z * sd, "{n1} vs {n2}");
    }
    assert_eq!(sim.state().counters.wall_hits, 0);
}

#[test]
fn species_cross_the_midline_with_turbulence_and_contacts() {
    // The control of the test above: the same check must fail here.
    // The paper's quadratic drag is weak (1/tau = beta |u_s - v| ~ 2.4 /s at
    // R = 300, against a transit of 5.2 ms), so a particle's lateral
    // displacement grows as ~ beta sigma_u^2 t^2 / 2 and reaches only ~ r
    // over quick-2d's 2 mm: just a handful of particles near the midline
    // cross it (4 of 635 at seed 1). In a box twice as long the displacement
    // is 4x and the particles 2x as many: some 8x more cross.
    let c = cfg("quick-2d", &["domain.lx=0.004"]);
    let t = transit_steps(&c);
    let ly = c.domain.ly;
    let mut sim = Simulation::<2>::new(&c).unwrap();
    sim.run(t + t / 20).unwrap();
    let s = sim.state();
    let crossed = s
        .particles
        .species
        .iter()
        .zip(&s.particles.pos)
        .filter(|(&sp, x)| (sp == 1) != (x[1] < 0.5 * ly))
        .count();
    println!(
        "{crossed} of {} particles are in the other species' half after a transit",
        s.particles.len()
    );
    assert!(
        crossed >= 10,
        "only {crossed} particles crossed the midline"
    );
}

#[test]
fn inlet_spans_the_whole_width_and_each_particle_keeps_its_exact_entry() {
    // physics-notes §4: the side boundaries act on centres, so the inlet
    // draws centres over the whole width. Without turbulence and contacts
    // every particle moves at (<u_s>, 0) from its entry, which gives
    // exact expectations for the entry records.
    let c = cfg(
        "quick-2d",
        &["turbulence.enabled=false", "physics.contacts=false"],
    );
    let t = transit_steps(&c);
    let (ly, r, dt) = (c.domain.ly, c.material.radius, c.numerics.dt);
    let u = c.derived().mean_velocity;
    let mut sim = Simulation::<2>::new(&c).unwrap();
    sim.run(t + t / 20).unwrap();
    let mut in_band = 0usize;
    let mut n = 0usize;
    for _ in 0..5 {
        sim.run(t / 5).unwrap();
        let s = sim.state();
        let p = &s.particles;
        for i in 0..p.len() {
            let (e, x0, x) = (p.entry_step[i], p.entry_pos[i], p.pos[i]);
            assert!(e >= 1 && e <= s.step, "entry step {e} at step {}", s.step);
            // Placed at x in [r, r + <u_s> dt) during step e - 1.
            assert!(
                x0[0] >= r && x0[0] < r + u * dt * (1.0 + 1e-12),
                "entry x {}",
                x0[0]
            );
            assert_eq!(
                x[1].to_bits(),
                x0[1].to_bits(),
                "y moved without turbulence"
            );
            let travelled = u * dt * (s.step - e) as f64;
            assert!(
                (x[0] - x0[0] - travelled).abs() <= 1e-9 * (travelled + r),
                "id {}: x - x0 = {}, {} steps at <u_s> give {travelled}",
                p.id[i],
                x[0] - x0[0],
                s.step - e
            );
            assert_eq!(p.reflections[i], 0);
        }
        // Fresh entries only (each particle counted once over the samples).
        let fresh: Vec<usize> = (0..p.len())
            .filter(|&i| p.entry_step[i] + t / 5 > s.step)
            .collect();
        n += fresh.len();
        in_band += fresh
            .iter()
            .filter(|&&i| p.entry_pos[i][1] < r || p.entry_pos[i][1] > ly - r)
            .count();
    }
    // Uniform over [0, L_y): a fraction 2r/L_y lies within r of a boundary
    // (0 with the old inlet, which kept centres r away). Binomial, 4 sigma.
    let q = 2.0 * r / ly;
    let want = q * n as f64;
    let sd = (n as f64 * q * (1.0 - q)).sqrt();
    println!("{in_band} of {n} entries within r of a side boundary, expected {want:.1} +- {sd:.1}");
    assert!((in_band as f64 - want).abs() <= Z * sd);
}

#[test]
fn reflections_are_counted_per_particle() {
    // Step by step, the wall hits of a step are the reflection counts it
    // added to the particles still in the box, plus at most the hits of the
    // particles it removed.
    let c = cfg("quick-2d", &["turbulence.reynolds=1000"]);
    let mut sim = Simulation::<2>::new(&c).unwrap();
    let mut before: std::collections::HashMap<u64, u32> = Default::default();
    let (mut hits, mut removed) = (0u64, 0u64);
    let mut reflected = 0usize;
    for _ in 0..4000 {
        sim.run(1).unwrap();
        let s = sim.state();
        let p = &s.particles;
        let added: u64 = (0..p.len())
            .map(|i| (p.reflections[i] - before.get(&p.id[i]).copied().unwrap_or(0)) as u64)
            .sum();
        let dh = s.counters.wall_hits - hits;
        let dr = s.counters.removed - removed;
        assert!(
            added <= dh && dh <= added + dr,
            "step {}: {added} added, {dh} hits, {dr} removed",
            s.step
        );
        hits = s.counters.wall_hits;
        removed = s.counters.removed;
        before =
            p.id.iter()
                .copied()
                .zip(p.reflections.iter().copied())
                .collect();
        reflected = p.reflections.iter().filter(|&&k| k > 0).count();
    }
    println!("{hits} wall hits in 4000 steps; {reflected} particles now carry a reflection");
    assert!(hits > 0 && reflected > 0);
}
