//! The spring-dashpot contact (physics-notes §4) against its analytic
//! binary collision, exact momentum conservation, the bitwise antisymmetry
//! of pair forces, and the independence of results from the Verlet skin.

use crate::common;

use chanmix::config::RunConfig;
use chanmix::math::Vector;
use chanmix::sim::contact::{ContactLaw, FixedForce};
use chanmix::sim::{Setup, Simulation};
use common::*;

/// Unit roundoff of f64.
const U: f64 = f64::EPSILON / 2.0;

/// A closed box with contacts only: no drag, no turbulence, no inflow.
fn contacts_only(initial: &str, extra: &[&str]) -> RunConfig {
    let init = format!("particles.initial=\"{initial}\"");
    let mut ov = vec![
        "physics.contacts=true",
        "physics.drag=\"none\"",
        "physics.inflow=false",
        "turbulence.enabled=false",
        init.as_str(),
    ];
    ov.extend_from_slice(extra);
    cfg("quick-2d", &ov)
}

/// What one head-on collision measured.
#[derive(Debug)]
struct Collision {
    /// Steps whose end-of-step positions overlap.
    contact_steps: u64,
    /// |v_rel after| / |v_rel before|.
    restitution: f64,
    /// Largest sampled overlap [m].
    peak_overlap: f64,
    /// The largest overlap the simulation's own counter recorded [m].
    counter_peak: f64,
    /// Transverse velocity left after the collision [m/s] (must be 0).
    transverse: f64,
}

/// Two particles on the line y = Ly/2 approaching head-on at relative speed `v`.
fn collide(c: &RunConfig, v: f64) -> Collision {
    let (lx, ly, r, dt) = (c.domain.lx, c.domain.ly, c.material.radius, c.numerics.dt);
    // A gap of 10.37 steps of approach, so that contact starts between steps.
    let gap = 10.37 * v * dt;
    let pos = [
        Vector::<2>::new(0.5 * lx - r - 0.5 * gap, 0.5 * ly),
        Vector::<2>::new(0.5 * lx + r + 0.5 * gap, 0.5 * ly),
    ];
    let vel = [
        Vector::<2>::new(0.5 * v, 0.0),
        Vector::<2>::new(-0.5 * v, 0.0),
    ];
    let mut sim = hand_sim(c, hand_state(0, ly, &pos, &vel));
    let overlap = |s: &chanmix::sim::State<2>| {
        let d = s.particles.pos[0] - s.particles.pos[1];
        2.0 * r - d.dot(&d).sqrt()
    };
    let (mut steps, mut peak, mut started) = (0u64, 0.0f64, false);
    for _ in 0..10_000 {
        sim.step().unwrap();
        let o = overlap(sim.state());
        if o > 0.0 {
            started = true;
            steps += 1;
            peak = peak.max(o);
        } else if started {
            break;
        }
    }
    assert!(started, "no contact at v = {v}");
    // A few more free steps: the velocities no longer change.
    sim.run(5).unwrap();
    let s = sim.state();
    assert_eq!(s.particles.len(), 2);
    let w = s.particles.vel[0] - s.particles.vel[1];
    assert!(
        w[0] < 0.0,
        "the particles must move apart after the collision"
    );
    Collision {
        contact_steps: steps,
        restitution: w.norm() / v,
        peak_overlap: peak,
        counter_peak: s.counters.overlap_max(),
        transverse: w[1].abs(),
    }
}

#[test]
fn binary_collision_matches_the_spring_dashpot_solution() {
    // The default step (t_c/80) at three speeds, and a 4x finer step, whose
    // (4x tighter) tolerance checks that the error really is O(dt).
    for (dt, speeds) in [("1.0e-7", &[0.01, 0.1, 1.0][..]), ("2.5e-8", &[0.1][..])] {
        let c = contacts_only("empty", &[&format!("numerics.dt={dt}")]);
        check_collisions(&c, speeds);
    }
}

fn check_collisions(c: &RunConfig, speeds: &[f64]) {
    let m = &c.material;
    let (mass, k, g, r, dt) = (m.mass(), m.stiffness, m.damping, m.radius, c.numerics.dt);
    // Relative coordinate: delta'' + 2 beta delta' + w0^2 delta = 0 with
    // beta = gamma0/m, w0^2 = 2k/m (reduced mass m/2).
    let beta = g / mass;
    let w0 = (2.0 * k / mass).sqrt();
    let w = (w0 * w0 - beta * beta).sqrt();
    let tc = std::f64::consts::PI / w;
    let e = (-beta * tc).exp();
    assert!((m.contact_time().unwrap() - tc).abs() <= 1e-12 * tc);
    assert!((m.restitution().unwrap() - e).abs() <= 1e-12);
    assert!(
        (tc - 8.0e-6).abs() < 0.1e-6,
        "t_c = {tc:e}, notes say ~8.0e-6 s"
    );
    assert!((e - 0.53).abs() < 0.01, "e = {e}, notes say ~0.53");
    // delta(t) = (v/w) e^(-beta t) sin(w t): the peak where tan(w t) = w/beta.
    let t_peak = (w / beta).atan() / w;
    let peak_per_speed = (-beta * t_peak).exp() * (w * t_peak).sin() / w;

    // Error budget of the discrete scheme (velocity Verlet, forces at
    // (x_{n+1}, v_{n+1/2})), all O(dt/t_c):
    // * entry and exit fall between steps: the force, whose damping part
    //   jumps to gamma0 w at first touch, is applied for a whole dt instead
    //   of the true fraction: impulse error <= beta dt |w| per end, in
    //   relative speed, i.e. <= beta dt (1 + e) on e;
    // * in contact the leapfrog map has determinant 1 - 2 beta dt, so the
    //   amplitude decays at beta (1 + beta dt): relative error
    //   beta t_c * beta dt on e (beta t_peak * beta dt on the peak);
    // * the spring part at entry/exit and the phase error are
    //   O((w0 dt)^2) relative.
    let bdt = beta * dt;
    let w0dt2 = (w0 * dt).powi(2);
    let tol_e = bdt * (1.0 + e) + e * beta * tc * bdt + w0dt2 * (1.0 + e);
    let tol_peak = bdt + beta * t_peak * bdt + w0dt2;
    println!(
        "t_c = {tc:e} s = {:.1} dt, e = {e:.5}, peak/v = {peak_per_speed:e} s = {:.4} r per m/s; tol e {tol_e:.4}, tol peak {tol_peak:.4}",
        tc / dt,
        peak_per_speed / r
    );
    // physics-notes §4: about 0.19 r per m/s.
    assert!((peak_per_speed / r - 0.19).abs() <= 0.1 * 0.19);

    for &v in speeds {
        let col = collide(c, v);
        let dur = col.contact_steps as f64 * dt;
        println!(
            "dt = {dt:e}, v = {v}: {} contact steps ({:.4e} s, t_c {:.4e}), e = {:.5} (analytic {e:.5}), peak = {:.5} r (analytic {:.5} r, 0.19 r per m/s)",
            col.contact_steps,
            dur,
            tc,
            col.restitution,
            col.peak_overlap / r,
            peak_per_speed * v / r
        );
        // The steps inside (t_entry, t_entry + t_c) number t_c/dt rounded
        // either way; the scheme's own t_c is off by O(beta dt) t_c < 1 dt.
        assert!(
            (dur - tc).abs() <= 2.0 * dt,
            "v = {v}: contact {dur:e} s vs t_c = {tc:e} s"
        );
        assert!(
            (col.restitution - e).abs() <= tol_e,
            "v = {v}: restitution {} vs {e} (tol {tol_e})",
            col.restitution
        );
        let want = peak_per_speed * v;
        assert!(
            (col.peak_overlap - want).abs() <= tol_peak * want,
            "v = {v}: peak overlap {:e} vs {want:e}",
            col.peak_overlap
        );
        assert!((col.peak_overlap / (v * r) - 0.19).abs() <= 0.1 * 0.19);
        // The counter sees the same positions (its distance may round differently).
        assert!((col.counter_peak - col.peak_overlap).abs() <= 1e-9 * col.peak_overlap);
        // Head-on: no transverse velocity appears.
        assert_eq!(col.transverse, 0.0);
    }
}

#[test]
fn contacts_conserve_momentum_to_rounding() {
    let c = contacts_only("filled", &[]);
    let dt = c.numerics.dt;
    let h = 0.5 * dt;
    let mut st = Simulation::<2>::new(&c).unwrap().into_state();
    let mut rng = Rng(0x00c0_ffee);
    for v in st.particles.vel.iter_mut() {
        *v = Vector::<2>::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5));
    }
    let mut sim = Simulation::from_state(Setup::<2>::new(&c), st);
    sim.initialize_forces();
    let (mut quiet, mut quiet_with_contacts, mut worst) = (0u64, 0u64, 0.0f64);
    for _ in 0..3000 {
        let (p0, abs0, c0) = {
            let s = sim.state();
            let p = &s.particles;
            let sums: Vec<f64> = (0..2)
                .map(|d| exact_sum(p.vel.iter().map(|v| v[d])))
                .collect();
            // sum_i |v_i| + |a_i| h bounds |v_n| and |v_{n+1/2}|.
            let abs: Vec<f64> = (0..2)
                .map(|d| {
                    p.vel.iter().map(|v| v[d].abs()).sum::<f64>()
                        + 4.0 * h * p.acc.iter().map(|a| a[d].abs()).sum::<f64>()
                })
                .collect();
            (sums, abs, s.counters.clone())
        };
        sim.step().unwrap();
        let s = sim.state();
        let c1 = &s.counters;
        if c1.wall_hits != c0.wall_hits || c1.removed != c0.removed {
            continue;
        }
        quiet += 1;
        if c1.contacts_now > 0 {
            quiet_with_contacts += 1;
        }
        let p = &s.particles;
        for d in 0..2 {
            let p1 = exact_sum(p.vel.iter().map(|v| v[d]));
            let abs1 = p.vel.iter().map(|v| v[d].abs()).sum::<f64>()
                + 4.0 * h * p.acc.iter().map(|a| a[d].abs()).sum::<f64>();
            // Sum_i a_i is exactly 0 before rounding (fixed-point pair
            // forces cancel in pairs); what remains is, per particle and
            // kick, the conversion of the fixed-point total to f64, the
            // products with 1/m and dt/2 (<= 3u |a h|) and the addition to
            // v (<= u |v|); two kicks per step; plus the compensated sums'
            // own error (<= 2u |S| each).
            let bound = (U * (abs0[d] + abs1) + 2.0 * U * (p0[d].abs() + p1.abs())) * (1.0 + 1e-9);
            let change = (p1 - p0[d]).abs();
            worst = worst.max(change / bound);
            assert!(
                change <= bound,
                "step {}: sum v_{d} changed by {change:e} > rounding bound {bound:e}",
                s.step
            );
        }
    }
    println!(
        "momentum: {quiet} quiet steps ({quiet_with_contacts} with contacts), largest change / bound = {worst:.3}"
    );
    // The test must exercise contacts.
    assert!(
        quiet >= 2000,
        "only {quiet} steps without wall hits or removals"
    );
    assert!(quiet_with_contacts >= quiet / 2, "too few contacts");
    // The accelerations themselves sum to zero up to their conversion
    // rounding (<= 2u |a_i| each).
    let s = sim.state();
    for d in 0..2 {
        let sa = exact_sum(s.particles.acc.iter().map(|a| a[d]));
        let abs: f64 = s.particles.acc.iter().map(|a| a[d].abs()).sum();
        assert!(sa.abs() <= 3.0 * U * abs + 1e-300, "sum a_{d} = {sa:e}");
    }
}

#[test]
fn pair_forces_are_exactly_antisymmetric() {
    let law = ContactLaw {
        k: 1.0,
        gamma: 1.0e-6,
        sigma: 2.0e-5,
    };
    let mut rng = Rng(42);
    let mut touching = 0;
    for t in 0..100_000 {
        let xi = Vector::<3>::new(
            rng.range(0.0, 1e-3),
            rng.range(0.0, 1e-3),
            rng.range(0.0, 1e-3),
        );
        // Partners within 1.2 sigma, and every 1000th exactly coincident.
        let mut xj = xi
            + Vector::<3>::new(
                rng.range(-1.2, 1.2),
                rng.range(-1.2, 1.2),
                rng.range(-1.2, 1.2),
            ) * (law.sigma / 3f64.sqrt());
        if t % 1000 == 0 {
            xj = xi;
        }
        let vi = Vector::<3>::new(
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
        );
        let vj = Vector::<3>::new(
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
        );
        let a = law.pair(&xi, &xj, &vi, &vj, 1.0);
        let b = law.pair(&xj, &xi, &vj, &vi, -1.0);
        match (a, b) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                touching += 1;
                for d in 0..3 {
                    // Bitwise, except for the sign of a zero: a component of
                    // x_i - x_j that is exactly 0 is +0 from both sides, so
                    // its force component is +0 on both (harmless: the fixed
                    // point image of either zero is 0, checked below).
                    if a.f[d] == 0.0 {
                        assert_eq!(b.f[d], 0.0, "pair {t}");
                    } else {
                        assert_eq!(a.f[d].to_bits(), (-b.f[d]).to_bits(), "pair {t}");
                    }
                }
                assert_eq!(a.overlap.to_bits(), b.overlap.to_bits());
                let mut acc = FixedForce::<3>::default();
                acc.add(&a.f);
                acc.add(&b.f);
                assert_eq!(acc, FixedForce::default(), "pair {t}: i and j sides cancel");
            }
            _ => panic!("pair {t}: contact seen from one side only"),
        }
    }
    assert!(touching > 20_000, "only {touching} touching pairs");
    // Coincident centres: a finite force along +-x, never a division by 0.
    let x = Vector::<2>::new(1e-4, 1e-4);
    let z = Vector::<2>::zeros();
    let f = law.pair(&x, &x, &z, &z, 1.0).unwrap();
    assert_eq!(f.f, Vector::<2>::new(law.k * law.sigma, 0.0));
}

#[test]
fn fixed_force_add_and_sub_cancel_exactly() {
    let mut rng = Rng(7);
    let forces: Vec<Vector<2>> = (0..5000)
        .map(|_| {
            let mag = 10f64.powf(rng.range(-14.0, -3.0));
            Vector::<2>::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)) * mag
        })
        .collect();
    let mut acc = FixedForce::<2>::default();
    for f in &forces {
        let mut one = FixedForce::<2>::default();
        one.add(f);
        // One force is represented to 2^-92 N (plus its own f64 rounding).
        let v = one.value();
        for d in 0..2 {
            assert!((v[d] - f[d]).abs() <= 2f64.powi(-92) + U * f[d].abs());
        }
        one.sub(f);
        assert_eq!(one, FixedForce::default());
        acc.add(f);
    }
    // Subtracting in another order cancels too: the sum is order-free.
    for f in forces
        .iter()
        .rev()
        .step_by(2)
        .chain(forces.iter().step_by(2))
    {
        acc.sub(f);
    }
    let _ = acc.value();
    // step_by(2) over reversed and forward covers every index once when
    // the length is even.
    assert_eq!(forces.len() % 2, 0);
    assert_eq!(acc, FixedForce::default());
}

/// Runs `steps` steps and returns (hash, rebuilds).
fn run_hash(c: &RunConfig, st: Option<chanmix::sim::State<2>>, steps: u64) -> (String, u64) {
    let mut sim = match st {
        None => Simulation::<2>::new(c).unwrap(),
        Some(s) => {
            let mut sim = Simulation::from_state(Setup::<2>::new(c), s);
            sim.initialize_forces();
            sim
        }
    };
    sim.run(steps).unwrap();
    (sim.state_hash(), sim.rebuilds())
}

#[test]
fn verlet_skin_never_changes_a_result() {
    // The quick-2d run (turbulence, contacts, inflow).
    let mut hashes = Vec::new();
    for skin in ["0.2", "0.4", "1.5"] {
        let c = cfg("quick-2d", &[&format!("numerics.skin={skin}")]);
        hashes.push(run_hash(&c, None, 3000));
    }
    println!("quick-2d: {hashes:?}");
    assert!(hashes.iter().all(|h| h.0 == hashes[0].0), "{hashes:?}");

    // A stirred box (random velocities up to 0.5 m/s) where the lists are
    // rebuilt often, and at different times for different skins.
    let base = contacts_only("filled", &[]);
    let mut st = Simulation::<2>::new(&base).unwrap().into_state();
    let mut rng = Rng(99);
    for v in st.particles.vel.iter_mut() {
        *v = Vector::<2>::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5));
    }
    let mut stirred = Vec::new();
    for skin in ["0.2", "0.4", "1.5"] {
        let c = contacts_only("filled", &[&format!("numerics.skin={skin}")]);
        stirred.push(run_hash(&c, Some(st.clone()), 3000));
    }
    println!("stirred: {stirred:?}");
    assert!(stirred.iter().all(|h| h.0 == stirred[0].0), "{stirred:?}");
    // The lists really differed: the rebuild counts are not all equal.
    assert!(stirred[0].1 > stirred[2].1, "{stirred:?}");
}
