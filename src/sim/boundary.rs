//! Updaters at the channel's boundaries (physics-notes §4): the inflow at
//! x = 0 and the initial fill. Side walls and the outflow act inside the
//! integrator's drift pass (see `Simulation::step`), as they touch every
//! particle anyway.
//!
//! Inflow: particles are owed at the rate rho_v A <u_s> / v_p (A the
//! cross-section, v_p the particle area or volume), kept in a fractional
//! accumulator. Each is placed at x in [r, r + <u_s> dt), y (and z) uniform
//! over the whole width [0, L_y) (and [0, L_z)): the side boundaries are
//! virtual and act on centres (physics-notes §4), so keeping centres r away
//! from them would leave a depleted layer at the inlet. Species 1 if
//! y < L_y/2, velocity
//! (<u_s>, 0[, 0]), a tracer drawn uniformly from the pool, and no overlap
//! with any particle. A spot that stays blocked after `INSERT_TRIES`
//! attempts is retried at the next step (counted as an insertion failure).

use super::{Simulation, State};
use crate::error::SimError;
use crate::math::Vector;
use crate::rng::{Purpose, Stream};

/// Attempts per owed particle and step.
pub const INSERT_TRIES: usize = 16;

pub(super) fn species_of(y: f64, ly: f64) -> u8 {
    if y < 0.5 * ly {
        1
    } else {
        2
    }
}

pub(super) fn tracer_for(seed: u64, id: u64, pool: usize) -> u32 {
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
                x[d] = rs.range(0.0, lengths[d]);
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
                    // (Placed during step `step`: first held by the state of step + 1.)
                    step + 1,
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

/// The cells of the initial fill: cells of one diameter, each listing the
/// particles placed in it, so that an overlap test looks at 3^D cells.
struct FillGrid<const D: usize> {
    cells: [usize; D],
    lengths: [f64; D],
    grid: Vec<Vec<u32>>,
}

impl<const D: usize> FillGrid<D> {
    fn new(lengths: [f64; D], side: f64) -> Self {
        let mut cells = [1usize; D];
        for d in 0..D {
            cells[d] = ((lengths[d] / side).floor() as usize).max(1);
        }
        let total: usize = cells.iter().product();
        FillGrid {
            cells,
            lengths,
            grid: vec![Vec::new(); total],
        }
    }

    fn cell_of(&self, x: &Vector<D>) -> [usize; D] {
        let mut c = [0usize; D];
        for d in 0..D {
            c[d] = ((x[d] / self.lengths[d] * self.cells[d] as f64)
                .floor()
                .max(0.0) as usize)
                .min(self.cells[d] - 1);
        }
        c
    }

    fn lin(&self, c: &[usize; D]) -> usize {
        let mut k = 0;
        for d in (0..D).rev() {
            k = k * self.cells[d] + c[d];
        }
        k
    }

    /// Whether `x` keeps a distance of at least `side` from every placed
    /// particle (`pos`) in its own and the neighbouring cells.
    fn fits(&self, x: &Vector<D>, pos: &[Vector<D>], side: f64) -> bool {
        let c = self.cell_of(x);
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for d in 0..D {
            lo[d] = c[d].saturating_sub(1);
            hi[d] = (c[d] + 1).min(self.cells[d] - 1);
        }
        let mut cur = lo;
        loop {
            for &j in &self.grid[self.lin(&cur)] {
                let dx = x - pos[j as usize];
                if dx.dot(&dx) < side * side {
                    return false;
                }
            }
            // The next cell of the block lo..=hi (odometer order).
            let mut d = 0;
            while d < D && cur[d] == hi[d] {
                cur[d] = lo[d];
                d += 1;
            }
            if d == D {
                return true;
            }
            cur[d] += 1;
        }
    }

    fn insert(&mut self, x: &Vector<D>, index: u32) {
        let k = self.lin(&self.cell_of(x));
        self.grid[k].push(index);
    }
}

/// Fills the empty box with `n` non-overlapping particles at random
/// (random sequential placement, streams `(seed, Fill, k, 0)`): centres in
/// x at least r inside the inlet and outlet, in y (and z) over the whole
/// width, the side boundaries' convention (see the module doc).
pub fn fill<const D: usize>(
    setup: &super::Setup<D>,
    st: &mut State<D>,
    n: usize,
) -> Result<(), SimError> {
    let r = setup.radius;
    let side = 2.0 * r;
    let mut grid = FillGrid::new(setup.lengths, side);
    let mut pos: Vec<Vector<D>> = Vec::with_capacity(n);
    for k in 0..n {
        let mut rs = Stream::new(setup.seed, Purpose::Fill, k as u64, 0);
        let placed = (0..FILL_TRIES).find_map(|_| {
            let mut x = Vector::<D>::zeros();
            x[0] = rs.range(r, setup.lengths[0] - r);
            for d in 1..D {
                x[d] = rs.range(0.0, setup.lengths[d]);
            }
            grid.fits(&x, &pos, side).then_some(x)
        });
        let Some(x) = placed else {
            return Err(SimError::FillFailed {
                placed: k,
                wanted: n,
            });
        };
        grid.insert(&x, pos.len() as u32);
        pos.push(x);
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
            0,
        );
        st.next_id += 1;
        st.counters.inserted += 1;
    }
    Ok(())
}
