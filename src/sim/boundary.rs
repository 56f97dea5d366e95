//! Updaters at the channel's boundaries (physics-notes §4): the inflow at
//! x = 0 and the initial fill. Side walls and the outflow act inside the
//! integrator's drift pass (see `Simulation::step`), as they touch every
//! particle anyway.
//!
//! Inflow: particles are owed at the rate rho_v A <u_s> / v_p (A the
//! cross-section, v_p the particle area or volume), kept in a fractional
//! accumulator. Each is placed at x in [r, r + <u_s> dt), y (and z) uniform
//! with the centre at least r from the walls, species 1 if y < L_y/2, velocity
//! (<u_s>, 0[, 0]), a tracer drawn uniformly from the pool, and no overlap
//! with any particle. A spot that stays blocked after `INSERT_TRIES`
//! attempts is retried at the next step (counted as an insertion failure).

use super::{SimError, Simulation, State};
use crate::math::Vector;
use crate::rng::{Purpose, Stream};

/// Attempts per owed particle and step.
pub const INSERT_TRIES: usize = 16;

fn species_of(y: f64, ly: f64) -> u8 {
    if y < 0.5 * ly {
        1
    } else {
        2
    }
}

fn tracer_for(seed: u64, id: u64, pool: usize) -> u32 {
    if pool == 0 {
        0
    } else {
        Stream::new(seed, Purpose::InsertTracer, id, 0).below(pool as u64) as u32
    }
}

/// Inserts the particles owed to the inlet at this step.
pub fn inflow<const D: usize>(sim: &mut Simulation<D>) {
    let per = sim.setup.inflow_per_step;
    if per <= 0.0 {
        return;
    }
    let (seed, r, dt, u) = (
        sim.setup.seed,
        sim.setup.radius,
        sim.setup.dt,
        sim.setup.mean_velocity,
    );
    let lengths = sim.setup.lengths;
    let contacts = sim.setup.contact.is_some();
    let pool = sim.setup.pool_size.min(sim.raw_particles_pool());
    {
        let (_, st) = sim.parts_mut();
        st.inflow_debt += per;
    }
    loop {
        let (step, id, debt) = {
            let (_, st) = sim.parts_mut();
            (st.step, st.next_id, st.inflow_debt)
        };
        if debt < 1.0 {
            break;
        }
        let mut rs = Stream::new(seed, Purpose::Insert, id, step);
        let mut placed = None;
        for _ in 0..INSERT_TRIES {
            let mut x = Vector::<D>::zeros();
            x[0] = r + u * dt * rs.uniform();
            for d in 1..D {
                x[d] = rs.range(r, lengths[d] - r);
            }
            let blocked = contacts && {
                let mut b = false;
                let pos = &sim.raw_particles().pos;
                let lim = 4.0 * r * r;
                sim.for_each_candidate(&x, |j| {
                    let dx = x - pos[j];
                    if dx.dot(&dx) < lim {
                        b = true;
                    }
                });
                b
            };
            if !blocked {
                placed = Some(x);
                break;
            }
        }
        let (_, st) = sim.parts_mut();
        match placed {
            Some(x) => {
                let mut v = Vector::<D>::zeros();
                v[0] = u;
                st.particles.push(
                    id,
                    species_of(x[1], lengths[1]),
                    tracer_for(seed, id, pool),
                    x,
                    v,
                );
                st.next_id += 1;
                st.counters.inserted += 1;
                st.inflow_debt -= 1.0;
                let i = st.particles.len() - 1;
                sim.register_new(i);
            }
            None => {
                st.counters.insert_failures += 1;
                break;
            }
        }
    }
}

/// Random positions tried per particle of the initial fill before it gives
/// up ([`SimError::FillFailed`]): random sequential placement jams near the
/// insertion limit, and this many misses in a row mean the box is full.
pub const FILL_TRIES: usize = 20_000;

/// Fills the empty box with `n` non-overlapping particles at random
/// (random sequential placement, streams `(seed, Fill, k, 0)`).
pub fn fill<const D: usize>(
    setup: &super::Setup<D>,
    st: &mut State<D>,
    n: usize,
) -> Result<(), SimError> {
    let r = setup.radius;
    let side = 2.0 * r;
    let mut cells = [1usize; D];
    for d in 0..D {
        cells[d] = ((setup.lengths[d] / side).floor() as usize).max(1);
    }
    let total: usize = cells.iter().product();
    let mut grid: Vec<Vec<u32>> = vec![Vec::new(); total];
    let cell_of = |x: &Vector<D>| -> [usize; D] {
        let mut c = [0usize; D];
        for d in 0..D {
            c[d] = ((x[d] / setup.lengths[d] * cells[d] as f64).floor().max(0.0) as usize)
                .min(cells[d] - 1);
        }
        c
    };
    let lin = |c: &[usize; D]| -> usize {
        let mut k = 0;
        for d in (0..D).rev() {
            k = k * cells[d] + c[d];
        }
        k
    };
    let mut pos: Vec<Vector<D>> = Vec::with_capacity(n);
    for k in 0..n {
        let mut rs = Stream::new(setup.seed, Purpose::Fill, k as u64, 0);
        let mut ok = None;
        'attempt: for _ in 0..FILL_TRIES {
            let mut x = Vector::<D>::zeros();
            for d in 0..D {
                x[d] = rs.range(r, setup.lengths[d] - r);
            }
            let c = cell_of(&x);
            let mut lo = [0usize; D];
            let mut hi = [0usize; D];
            for d in 0..D {
                lo[d] = c[d].saturating_sub(1);
                hi[d] = (c[d] + 1).min(cells[d] - 1);
            }
            let mut cur = lo;
            loop {
                for &j in &grid[lin(&cur)] {
                    let dx = x - pos[j as usize];
                    if dx.dot(&dx) < side * side {
                        continue 'attempt;
                    }
                }
                let mut d = 0;
                loop {
                    if d == D {
                        break;
                    }
                    if cur[d] < hi[d] {
                        cur[d] += 1;
                        break;
                    }
                    cur[d] = lo[d];
                    d += 1;
                }
                if d == D {
                    break;
                }
            }
            ok = Some((x, lin(&c)));
            break;
        }
        match ok {
            Some((x, cell)) => {
                grid[cell].push(pos.len() as u32);
                pos.push(x);
            }
            None => {
                return Err(SimError::FillFailed {
                    placed: k,
                    wanted: n,
                })
            }
        }
    }
    // Ids (and so storage order) follow x, as they do for particles that
    // came through the inlet: neighbours then sit close in memory.
    pos.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let pool = setup.pool_size.min(st.tracers.len());
    for x in pos {
        let id = st.next_id;
        let mut v = Vector::<D>::zeros();
        v[0] = setup.mean_velocity;
        st.particles.push(
            id,
            species_of(x[1], setup.lengths[1]),
            tracer_for(setup.seed, id, pool),
            x,
            v,
        );
        st.next_id += 1;
        st.counters.inserted += 1;
    }
    Ok(())
}
