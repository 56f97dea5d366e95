//! The simulation core: state, forces, updaters and the step loop. No I/O.
//!
//! The order of one step, fixed here and nowhere else:
//! 1. tracers: every `sde_every` steps the pool advances by h (updater);
//! 2. integrator, first half: v += a dt/2, x += v dt (velocity Verlet);
//! 3. boundaries: reflect at the side walls (new tracer), remove past the
//!    outlet (updater);
//! 4. inflow: insert the particles owed to the inlet (updater);
//! 5. neighbour maintenance (derived data only);
//! 6. forces: contacts (fixed point) and drag toward <u_s> + u_t of the
//!    assigned tracer, both at the half-step velocity;
//! 7. integrator, second half: v += a dt/2; step += 1.

pub mod any;
pub mod boundary;
pub mod contact;
pub mod drag;
pub mod neighbor;
pub mod setup;
pub mod state;
pub mod turbulence;

use crate::config::{Initial, RunConfig};
use crate::math::Vector;
pub use any::{AnySim, Flow};
use contact::{FixedForce, OVERLAP_SCALE};
use neighbor::{BlockList, CellGrid};
use rayon::prelude::*;
pub use setup::Setup;
pub use state::{Counters, Particles, State};
use thiserror::Error;
use turbulence::TracerPool;

/// A run that cannot go on.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A particle's state became NaN/infinite or left the domain.
    #[error("simulation blew up at step {step}: particle {id} {what}")]
    BlowUp {
        /// Step at which it was detected.
        step: u64,
        /// Particle id.
        id: u64,
        /// What went wrong.
        what: String,
    },
    /// The initial fill could not place all particles.
    #[error("initial fill failed: placed {placed} of {wanted} particles without overlap (rho_v too high for random placement)")]
    FillFailed {
        /// Particles placed.
        placed: usize,
        /// Particles wanted.
        wanted: usize,
    },
}

/// Work data derived from the state; never serialised, never changes a result.
#[derive(Debug)]
struct Work<const D: usize> {
    grid: CellGrid<D>,
    list: BlockList,
    /// Whether `grid`/`list`/`ref_pos` describe the current particles.
    valid: bool,
    /// Whether the particles are stored in cell order (re-sorted at each
    /// rebuild) rather than in id order. Storage order never changes a
    /// result (fixed-point force sums, integer counters, random streams
    /// keyed by id); everything that is order-dependent (the state, its
    /// hash, the kinetic energy) is taken in id order.
    permuted: bool,
    /// Scratch arrays for re-sorting the particles.
    scratch: Particles<D>,
    /// Particles in `grid` (indices below; later ones were inserted since).
    n_grid: usize,
    /// Reference positions in the co-moving frame of the last rebuild.
    ref_pos: Vec<Vector<D>>,
    /// Time index (in steps) of the positions at the last rebuild.
    ref_time: u64,
    /// Time index of the current positions (step + 1 after the drift).
    pos_time: u64,
    /// Alive flags (removal is lazy until the next compaction).
    alive: Vec<bool>,
    dead: usize,
    /// Largest squared co-moving displacement since the rebuild.
    max_disp2: f64,
    rebuilds: u64,
    /// Whether `vel` holds v_{n-1/2}: the second half kick v += a dt/2 of
    /// the last step is still owed (applied by the next drift pass or by
    /// `canonical`, with the same floating-point operations either way).
    pending_kick: bool,
    /// Wall time per phase, when measuring (`Simulation::enable_timing`).
    timing: Option<PhaseTimes>,
    /// Per particle, the velocity u_t of its tracer: a copy made when the
    /// pool steps (every ~0.1 t_eta, thousands of DEM steps) or the order
    /// changes, kept up to date at wall hits and insertions. It spares the
    /// force pass a random read into the pool (2N tracers, megabytes) per
    /// particle and step; the values, and so the results, are identical.
    fluid: Vec<Vector<D>>,
    /// Whether `fluid` matches the particles and the pool.
    fluid_ok: bool,
}

/// Wall time spent in each phase of the step, for `chanmix bench`'s
/// breakdown (where the time goes decides what to optimise). Off by default;
/// timing never changes a result.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    /// Tracer pool updates [s].
    pub tracers: f64,
    /// Half kick, drift, walls, outflow [s].
    pub drift: f64,
    /// Inflow [s].
    pub inflow: f64,
    /// Neighbour-list rebuilds (compaction, cell grid, Verlet list) [s].
    pub rebuild: f64,
    /// Contact and drag forces [s].
    pub forces: f64,
}

impl<const D: usize> Default for Work<D> {
    fn default() -> Self {
        Work {
            grid: CellGrid::default(),
            list: BlockList::default(),
            valid: false,
            permuted: false,
            scratch: Particles::default(),
            n_grid: 0,
            ref_pos: Vec::new(),
            ref_time: 0,
            pos_time: 0,
            alive: Vec::new(),
            dead: 0,
            max_disp2: 0.0,
            rebuilds: 0,
            pending_kick: false,
            timing: None,
            fluid: Vec::new(),
            fluid_ok: false,
        }
    }
}

/// Per-step contact statistics (order-independent reductions). Each
/// overlap is converted to units of 2^-64 m as u64 (a cheap conversion;
/// overlaps are < 2r) and summed in u128, then added to the run's counter
/// in its 2^-80 m units.
#[derive(Clone, Copy, Debug, Default)]
struct ContactStats {
    pairs: u64,
    overlap_sum: u128,
    overlap_max: f64,
}

impl ContactStats {
    fn merge(a: Self, b: Self) -> Self {
        ContactStats {
            pairs: a.pairs + b.pairs,
            overlap_sum: a.overlap_sum + b.overlap_sum,
            overlap_max: a.overlap_max.max(b.overlap_max),
        }
    }
}

/// How a particle blew up in a drift.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Escape {
    /// It crossed a side wall and its reflection (moved more than the box width).
    ThroughWall,
    /// Its position or velocity is not finite.
    NonFinite,
}

/// Outcome of the drift pass over a chunk.
#[derive(Clone, Copy, Default)]
struct DriftOut {
    walls: u64,
    removed: u64,
    disp2: f64,
    /// First (lowest id) particle that blew up, and how.
    bad: Option<(u64, Escape)>,
}

/// The constants of one drift pass.
struct DriftCtx<'a, const D: usize> {
    dt: f64,
    half: f64,
    /// Whether the last step's second half kick is still owed.
    owed: bool,
    lengths: [f64; D],
    seed: u64,
    step: u64,
    /// Tracers in the pool (0: no stochastic velocity).
    pool: u64,
    tvel: &'a [Vector<D>],
    /// Whether the neighbour list is valid, so displacements are tracked.
    track: bool,
    /// The co-moving frame's shift since the list was built.
    shift: f64,
    ref_pos: &'a [Vector<D>],
}

/// One particle's mutable entries in the drift pass.
struct ParticleSlot<'a, const D: usize> {
    x: &'a mut Vector<D>,
    v: &'a mut Vector<D>,
    tracer: &'a mut u32,
    fluid: &'a mut Vector<D>,
    alive: &'a mut bool,
    reflections: &'a mut u32,
}

impl<const D: usize> DriftCtx<'_, D> {
    /// Kick and drift a particle, reflect it at the side walls (a new
    /// tracer), remove it past the outlet, and track its displacement from
    /// its reference position `r` (if the list is valid). The id is passed
    /// by reference: it is read only at a wall hit or a blow-up.
    #[inline(always)]
    fn particle(
        &self,
        id: &u64,
        a: &Vector<D>,
        r: Option<&Vector<D>>,
        p: ParticleSlot<'_, D>,
        o: &mut DriftOut,
    ) {
        let ParticleSlot {
            x,
            v,
            tracer,
            fluid,
            alive,
            reflections,
        } = p;
        if self.owed {
            *v += *a * self.half;
        }
        *v += *a * self.half;
        *x += *v * self.dt;
        let hit = reflect(x, v, &self.lengths);
        // A particle that hit no wall was inside in y (and z) already, so it
        // can only have escaped by turning non-finite, which the sum of its
        // coordinates shows: the full check only for the few others.
        if hit || !x.iter().sum::<f64>().is_finite() {
            if let Some(kind) = escaped(x, v, &self.lengths) {
                if o.bad.is_none_or(|(b, _)| *id < b) {
                    o.bad = Some((*id, kind));
                }
                return;
            }
        }
        if hit {
            o.walls += 1;
            *reflections = reflections.saturating_add(1);
            if self.pool > 0 {
                let mut r = crate::rng::Stream::new(
                    self.seed,
                    crate::rng::Purpose::WallTracer,
                    *id,
                    self.step,
                );
                *tracer = r.below(self.pool) as u32;
                *fluid = self.tvel[*tracer as usize];
            }
        }
        let lx = self.lengths[0];
        if x[0] > lx || x[0] < 0.0 {
            // Removed: parked at +inf so that no pair test can touch it
            // until the next compaction.
            *alive = false;
            x[0] = f64::INFINITY;
            o.removed += 1;
            return;
        }
        if let Some(r) = r {
            let mut dx = *x - *r;
            dx[0] -= self.shift;
            // (A plain comparison, not f64::max: the value is finite here,
            // and max's NaN handling lengthens the loop's dependency chain.)
            let d2 = dx.dot(&dx);
            if d2 > o.disp2 {
                o.disp2 = d2;
            }
        }
    }
}

/// Reflects a position (and velocity) at the side walls y = 0, L_y (and
/// z = 0, L_z); whether it hit one.
#[inline(always)]
fn reflect<const D: usize>(x: &mut Vector<D>, v: &mut Vector<D>, lengths: &[f64; D]) -> bool {
    let mut hit = false;
    for d in 1..D {
        let l = lengths[d];
        if x[d] < 0.0 {
            x[d] = -x[d];
            v[d] = -v[d];
            hit = true;
        } else if x[d] > l {
            x[d] = 2.0 * l - x[d];
            v[d] = -v[d];
            hit = true;
        }
    }
    hit
}

/// Whether a reflected particle is still outside the side walls (or not
/// finite). A non-finite velocity makes the position non-finite in the very
/// drift, so checking positions catches both.
#[inline(always)]
fn escaped<const D: usize>(x: &Vector<D>, v: &Vector<D>, lengths: &[f64; D]) -> Option<Escape> {
    let mut inside = x[0].is_finite();
    for d in 1..D {
        inside &= x[d] >= 0.0 && x[d] <= lengths[d];
    }
    if inside {
        return None;
    }
    let finite = x.iter().all(|c| c.is_finite()) && v.iter().all(|c| c.is_finite());
    Some(if finite {
        Escape::ThroughWall
    } else {
        Escape::NonFinite
    })
}

impl DriftOut {
    fn merge(a: Self, b: Self) -> Self {
        DriftOut {
            walls: a.walls + b.walls,
            removed: a.removed + b.removed,
            disp2: a.disp2.max(b.disp2),
            bad: match (a.bad, b.bad) {
                (Some(x), Some(y)) => Some(if x.0 <= y.0 { x } else { y }),
                (x, y) => x.or(y),
            },
        }
    }
}

/// A running simulation: constants, state, and derived work data.
pub struct Simulation<const D: usize> {
    /// Constants.
    pub setup: Setup<D>,
    /// The complete state (canonical once `canonical()` has been called).
    state: State<D>,
    work: Work<D>,
}

/// Particles per rayon task.
const CHUNK: usize = 2048;

/// A force task's fixed-point accumulators, one per particle of its block,
/// all zero (and untouched) between uses: a task clears what it used.
#[derive(Default)]
struct Scratch {
    sums2: Vec<FixedForce<2>>,
    sums3: Vec<FixedForce<3>>,
    touched: Vec<bool>,
    /// The touched entries, in the order they were first touched.
    list: Vec<u32>,
}

impl Scratch {
    /// At least `len` zeroed accumulators, cleared flags and an empty list
    /// of touched entries.
    #[allow(clippy::type_complexity)]
    fn get<const D: usize>(
        &mut self,
        len: usize,
    ) -> (&mut [FixedForce<D>], &mut [bool], &mut Vec<u32>) {
        if self.touched.len() < len {
            self.touched.resize(len, false);
        }
        let touched = &mut self.touched[..len];
        fn fit<T: Clone + Default>(v: &mut Vec<T>, len: usize) -> &mut [T] {
            if v.len() < len {
                v.resize(len, T::default());
            }
            &mut v[..len]
        }
        // D is 2 or 3 (the only dimensions a configuration accepts).
        let any: &mut dyn std::any::Any = if D == 2 {
            &mut self.sums2
        } else {
            &mut self.sums3
        };
        let sums = fit(
            any.downcast_mut::<Vec<FixedForce<D>>>()
                .expect("dimension is 2 or 3"),
            len,
        );
        (sums, touched, &mut self.list)
    }
}

thread_local! {
    /// Each worker thread's force scratch, kept across steps (a block's
    /// worth is a few hundred kB: allocating it per task would cost page
    /// faults every step).
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// Particles inserted since the last neighbour-list rebuild beyond which the
/// list is rebuilt: each insertion is added to the list by a brute-force
/// scan over the later insertions, which grows with their number. (Derived
/// data only: the choice changes speed, never a result.)
const MAX_INSERTED_SINCE_REBUILD: usize = 512;

impl<const D: usize> Simulation<D> {
    /// A new run from a validated configuration: tracer pool from the
    /// stationary law and burnt in, particles empty or pre-filled, initial
    /// accelerations computed.
    pub fn new(cfg: &RunConfig) -> Result<Self, SimError> {
        Self::with_setup(cfg, Setup::<D>::new(cfg))
    }

    /// As `new`, with a setup compiled (and possibly adjusted) by the caller.
    pub fn with_setup(cfg: &RunConfig, setup: Setup<D>) -> Result<Self, SimError> {
        let mut tracers = match &setup.turbulence {
            Some(p) => TracerPool::stationary(setup.pool_size, p, setup.seed),
            None => TracerPool::stationary(0, &dummy_params(), setup.seed),
        };
        if let Some(p) = &setup.turbulence {
            let h = setup.tracer_h();
            for _ in 0..setup.burn_in_steps {
                tracers.step(p, setup.seed, h);
            }
        }
        let mut state = State {
            step: 0,
            particles: Particles::default(),
            tracers,
            inflow_debt: 0.0,
            next_id: 0,
            counters: Counters::default(),
        };
        if cfg.particles.initial == Initial::Filled {
            let n = cfg.expected_particles().round() as usize;
            boundary::fill(&setup, &mut state, n)?;
        }
        let mut sim = Self::from_state(setup, state);
        // Initial accelerations from the initial forces (velocity Verlet needs a_0).
        sim.forces(false);
        Ok(sim)
    }

    /// Wraps an existing state (e.g. from a checkpoint). Accelerations are
    /// part of the state, so nothing is recomputed.
    pub fn from_state(setup: Setup<D>, state: State<D>) -> Self {
        let mut sim = Simulation {
            setup,
            state,
            work: Work::default(),
        };
        sim.work.alive = vec![true; sim.state.particles.len()];
        sim.work.pos_time = sim.state.step;
        sim
    }

    /// Recomputes the accelerations from the current positions and
    /// velocities (for a hand-built state whose `acc` is not yet known).
    pub fn initialize_forces(&mut self) {
        self.canonical();
        self.forces(false);
    }

    /// The state in canonical form: dead particles dropped (id order kept),
    /// the owed half kick applied, so velocities are at the full step.
    pub fn state(&mut self) -> &State<D> {
        self.canonical();
        &self.state
    }

    /// Consumes the simulation, returning its canonical state.
    pub fn into_state(mut self) -> State<D> {
        self.canonical();
        self.state
    }

    /// Particles in the box (alive).
    pub fn particle_count(&self) -> usize {
        self.state.particles.len() - self.work.dead
    }

    /// Current step.
    pub fn step_index(&self) -> u64 {
        self.state.step
    }

    /// Simulated time step * dt [s].
    pub fn time(&self) -> f64 {
        self.state.step as f64 * self.setup.dt
    }

    /// Neighbour-list rebuilds so far (a performance figure).
    pub fn rebuilds(&self) -> u64 {
        self.work.rebuilds
    }

    /// The run's cumulative counters (valid at any step, without the
    /// canonical form that `state` would make).
    pub fn counters(&self) -> &Counters {
        &self.state.counters
    }

    /// Candidate pairs in the neighbour list (a performance figure).
    pub fn candidate_pairs(&self) -> usize {
        self.work.list.len()
    }

    /// The state hash of the current step (see `State::hash_hex`).
    pub fn state_hash(&mut self) -> String {
        self.state().hash_hex()
    }

    fn canonical(&mut self) {
        self.compact();
        if self.work.permuted {
            // Back to id order (ids are unique); the grid, the list and the
            // tracer-velocity copy then describe the old order.
            let p = &self.state.particles;
            let mut perm: Vec<u32> = (0..p.len() as u32).collect();
            perm.par_sort_unstable_by_key(|&k| p.id[k as usize]);
            self.state.particles.permute(&perm, &mut self.work.scratch);
            self.work.permuted = false;
            self.work.valid = false;
            self.work.fluid_ok = false;
        }
        if self.work.pending_kick {
            let h = 0.5 * self.setup.dt;
            let p = &mut self.state.particles;
            p.vel
                .par_iter_mut()
                .zip(p.acc.par_iter())
                .with_min_len(CHUNK)
                .for_each(|(v, a)| *v += *a * h);
            self.work.pending_kick = false;
        }
    }

    fn compact(&mut self) {
        if self.work.dead > 0 {
            self.state.particles.retain(&self.work.alive);
            self.work.alive.clear();
            self.work.alive.resize(self.state.particles.len(), true);
            self.work.dead = 0;
            self.work.valid = false;
            self.work.fluid_ok = false;
        }
    }

    fn rebuild(&mut self) {
        let s = &self.setup;
        let cutoff = 2.0 * s.radius + s.skin;
        if self.work.grid.start.is_empty() {
            self.work.grid = CellGrid::new(s.lengths, cutoff);
        }
        // The grid leaves the removed particles out, and the re-sort into
        // its order drops them: compaction in the same pass.
        let alive = (self.work.dead > 0).then_some(self.work.alive.as_slice());
        self.work.grid.fill(&self.state.particles.pos, alive);
        self.sort_by_cell();
        let pos = &self.state.particles.pos;
        // Blocks of about 32 x-columns of cells (see `BlockList`), within
        // what a core's cache holds of fixed-point scratch.
        let per_column = pos.len() / self.work.grid.n[0].max(1);
        let block = (32 * per_column).next_power_of_two().clamp(1024, 8192);
        self.work.list.build(&self.work.grid, pos, cutoff, block);
        self.work.ref_pos.clear();
        self.work
            .ref_pos
            .par_extend(pos.par_iter().with_min_len(4096).copied());
        self.work.ref_time = self.work.pos_time;
        self.work.n_grid = pos.len();
        self.work.max_disp2 = 0.0;
        self.work.valid = true;
        self.work.rebuilds += 1;
    }

    /// Re-sorts the alive particles into the order of the freshly filled
    /// grid, dropping the removed ones: x-slabs of cells, so that the pairs
    /// of the list and the chunks of a pass touch memory that is close
    /// together. Derived order only (see `Work::permuted`).
    fn sort_by_cell(&mut self) {
        let w = &mut self.work;
        if w.dead == 0
            && w.grid
                .items
                .iter()
                .enumerate()
                .all(|(k, &i)| k == i as usize)
        {
            return;
        }
        let perm = &w.grid.items;
        self.state.particles.permute(perm, &mut w.scratch);
        if w.fluid_ok {
            // (The scratch's position array is free once `permute` is done.)
            state::gather(&mut w.fluid, perm, &mut w.scratch.pos);
        }
        w.grid
            .items
            .par_iter_mut()
            .with_min_len(4096)
            .enumerate()
            .for_each(|(k, it)| *it = k as u32);
        let m = w.grid.items.len();
        w.alive.clear();
        w.alive.resize(m, true);
        w.dead = 0;
        w.permuted = true;
    }

    /// The co-moving shift U (t - t_ref) along x of the reference frame.
    fn frame_shift(&self) -> f64 {
        self.setup.mean_velocity * (self.work.pos_time - self.work.ref_time) as f64 * self.setup.dt
    }

    /// Advances `n` steps.
    pub fn run(&mut self, n: u64) -> Result<(), SimError> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Starts measuring the wall time of each phase (zeroes the totals).
    pub fn enable_timing(&mut self) {
        self.work.timing = Some(PhaseTimes::default());
    }

    /// Wall time per phase since `enable_timing`, if enabled.
    pub fn timing(&self) -> Option<PhaseTimes> {
        self.work.timing
    }

    /// One step (see the module doc for the order).
    pub fn step(&mut self) -> Result<(), SimError> {
        let timed = self.work.timing.is_some();
        let mut clock = timed.then(std::time::Instant::now);
        // Adds the time since the last lap to one phase's total.
        let mut lap = |work: &mut Work<D>, phase: fn(&mut PhaseTimes) -> &mut f64| {
            if let (Some(t), Some(c)) = (work.timing.as_mut(), clock.as_mut()) {
                let now = std::time::Instant::now();
                *phase(t) += (now - *c).as_secs_f64();
                *c = now;
            }
        };
        let step = self.state.step;
        // 1. tracers
        if let Some(p) = &self.setup.turbulence {
            if step.is_multiple_of(self.setup.sde_every) {
                self.state
                    .tracers
                    .step(p, self.setup.seed, self.setup.tracer_h());
                self.work.fluid_ok = false;
            }
        }
        lap(&mut self.work, |t| &mut t.tracers);
        // 2-3. (owed half kick,) half kick, drift, walls, outflow
        self.drift()?;
        lap(&mut self.work, |t| &mut t.drift);
        // 4. inflow
        boundary::inflow(self);
        lap(&mut self.work, |t| &mut t.inflow);
        // 5. neighbours
        if self.setup.contact.is_some() {
            let half_skin = 0.5 * self.setup.skin;
            let new = self.state.particles.len() - self.work.n_grid.min(self.state.particles.len());
            if !self.work.valid
                || self.work.max_disp2 > half_skin * half_skin
                || new > MAX_INSERTED_SINCE_REBUILD
            {
                self.rebuild();
            }
        }
        lap(&mut self.work, |t| &mut t.rebuild);
        // 6. forces (the second half kick is owed to the next drift)
        self.forces(true);
        lap(&mut self.work, |t| &mut t.forces);
        self.work.pending_kick = true;
        self.state.step += 1;
        Ok(())
    }

    /// Steps 2-3: the (owed and first) half kick, the drift, the side walls
    /// and the outflow, in parallel over chunks of particles.
    fn drift(&mut self) -> Result<(), SimError> {
        let s = &self.setup;
        let step = self.state.step;
        self.work.pos_time = step + 1;
        let track = self.work.valid;
        let ctx = DriftCtx {
            dt: s.dt,
            half: 0.5 * s.dt,
            owed: self.work.pending_kick,
            lengths: s.lengths,
            seed: s.seed,
            step,
            pool: self.state.tracers.len() as u64,
            tvel: &self.state.tracers.vel,
            track,
            shift: if track { self.frame_shift() } else { 0.0 },
            ref_pos: &self.work.ref_pos,
        };
        let p = &mut self.state.particles;
        let (ids, acc) = (&p.id, &p.acc);
        // (Stale entries, overwritten by the force pass, when not fluid_ok.)
        self.work.fluid.resize(p.pos.len(), Vector::<D>::zeros());
        let out = p
            .pos
            .par_chunks_mut(CHUNK)
            .zip(p.vel.par_chunks_mut(CHUNK))
            .zip(p.tracer.par_chunks_mut(CHUNK))
            .zip(self.work.alive.par_chunks_mut(CHUNK))
            .zip(self.work.fluid.par_chunks_mut(CHUNK))
            .zip(p.reflections.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (((((xs, vs), trs), alives), fls), rfs))| {
                let base = c * CHUNK;
                let n = xs.len();
                let (accs, idc) = (&acc[base..base + n], &ids[base..base + n]);
                let refs = if ctx.track {
                    &ctx.ref_pos[base..base + n]
                } else {
                    &[]
                };
                // (Equal lengths, stated so that the loop needs no bounds checks.)
                assert!(
                    vs.len() == n
                        && trs.len() == n
                        && alives.len() == n
                        && fls.len() == n
                        && rfs.len() == n
                );
                let mut o = DriftOut::default();
                for k in 0..n {
                    if alives[k] {
                        let slot = ParticleSlot {
                            x: &mut xs[k],
                            v: &mut vs[k],
                            tracer: &mut trs[k],
                            fluid: &mut fls[k],
                            alive: &mut alives[k],
                            reflections: &mut rfs[k],
                        };
                        let r = ctx.track.then(|| &refs[k]);
                        ctx.particle(&idc[k], &accs[k], r, slot, &mut o);
                    }
                }
                o
            })
            .reduce(DriftOut::default, DriftOut::merge);
        self.work.pending_kick = false;
        if let Some((id, kind)) = out.bad {
            return Err(SimError::BlowUp {
                step,
                id,
                what: match kind {
                    Escape::ThroughWall => "left the domain through a side wall (moved more than the box width in one step)".into(),
                    Escape::NonFinite => "has a non-finite position or velocity".into(),
                },
            });
        }
        self.state.counters.wall_hits += out.walls;
        self.state.counters.removed += out.removed;
        self.work.dead += out.removed as usize;
        self.work.max_disp2 = self.work.max_disp2.max(out.disp2);
        Ok(())
    }

    /// Step 6: accelerations at (x_{n+1}, v_{n+1/2}): contacts summed in
    /// fixed point over the Verlet row, plus drag. `count` adds the
    /// contact statistics to the counters.
    fn forces(&mut self, count: bool) {
        if self.setup.contact.is_some() && !self.work.valid {
            self.rebuild();
        }
        let s = &self.setup;
        let inv_m = 1.0 / s.mass;
        let mut mean = Vector::<D>::zeros();
        mean[0] = s.mean_velocity;
        let use_tracer = s.turbulence.is_some();
        if use_tracer && !self.work.fluid_ok {
            let tvel = &self.state.tracers.vel;
            let tracer = &self.state.particles.tracer;
            self.work.fluid.clear();
            self.work.fluid.par_extend(
                tracer
                    .par_iter()
                    .with_min_len(CHUNK)
                    .map(|&t| tvel[t as usize]),
            );
            self.work.fluid_ok = true;
        }
        let fluid = &self.work.fluid;
        let alive = &self.work.alive;
        let list = &self.work.list;
        let block = list.block.max(1);
        let drag = s.drag;
        let law = s.contact;
        let sigma2 = law.map_or(0.0, |l| l.sigma * l.sigma);
        let p = &mut self.state.particles;
        let (pos, vel, ids) = (&p.pos, &p.vel, &p.id);
        let n = pos.len();
        let stats = p
            .acc
            .par_chunks_mut(block)
            .enumerate()
            .map(|(c, accs)| {
                let base = c * block;
                let len = accs.len();
                let mut st = ContactStats::default();
                SCRATCH.with_borrow_mut(|scratch| {
                    let (sums, touched, list_t) = scratch.get::<D>(len);
                    if let Some(law) = law {
                        for &[a, b] in list.block_pairs(c) {
                            let (i, j) = (a as usize, b as usize);
                            // SAFETY: the list holds indices < n (built from
                            // and extended with this particle set; compaction
                            // and re-sorting invalidate it), checked here in
                            // debug builds.
                            debug_assert!(i < n && j < n);
                            let (xi, xj) =
                                unsafe { (*pos.get_unchecked(i), *pos.get_unchecked(j)) };
                            let dx = xi - xj;
                            // Dead particles sit at x = +inf: never touching
                            // (two of them give NaN, which fails this too).
                            let r2 = dx.dot(&dx);
                            if r2 >= sigma2 || r2.is_nan() {
                                continue;
                            }
                            let sign = if ids[i] < ids[j] { 1.0 } else { -1.0 };
                            let Some(pf) = law.pair(&xi, &xj, &vel[i], &vel[j], sign) else {
                                continue;
                            };
                            let li = i - base;
                            sums[li].add(&pf.f);
                            if !touched[li] {
                                touched[li] = true;
                                list_t.push(li as u32);
                            }
                            let lj = j.wrapping_sub(base);
                            let inside = lj < len;
                            if inside {
                                sums[lj].add(&-pf.f);
                                if !touched[lj] {
                                    touched[lj] = true;
                                    list_t.push(lj as u32);
                                }
                            }
                            // Each pair once: a pair across blocks is listed
                            // in both, and counted from its lower index.
                            if inside || i < j {
                                st.pairs += 1;
                                st.overlap_sum += ((pf.overlap * OVERLAP_SCALE) as u64) as u128;
                                st.overlap_max = st.overlap_max.max(pf.overlap);
                            }
                        }
                    }
                    for k in 0..len {
                        let i = base + k;
                        if alive[i] {
                            let u = if use_tracer { mean + fluid[i] } else { mean };
                            accs[k] = drag.accel(&u, &vel[i]);
                        }
                    }
                    // The touching particles (alive: a removed particle
                    // touches nothing), their scratch cleared for the next
                    // block. a = drag + F/m, as one expression would give.
                    for &k in list_t.iter() {
                        let k = k as usize;
                        touched[k] = false;
                        accs[k] += std::mem::take(&mut sums[k]).value() * inv_m;
                    }
                    list_t.clear();
                });
                st
            })
            .reduce(ContactStats::default, ContactStats::merge);
        if count {
            let c = &mut self.state.counters;
            c.contact_pair_steps += stats.pairs;
            c.contacts_now = stats.pairs;
            c.overlap_sum_fixed += stats.overlap_sum << 16;
            if stats.overlap_max > c.overlap_max() {
                c.overlap_max_bits = stats.overlap_max.to_bits();
            }
        }
    }

    /// Registers particle `i` (just appended by the inflow) in the
    /// neighbour list: its reference is its position carried back to the
    /// rebuild's frame, and it is paired with every particle whose
    /// reference lies within the list cutoff, exactly as a rebuild would.
    pub(crate) fn register_new(&mut self, i: usize) {
        self.work.alive.push(true);
        if self.work.fluid_ok {
            // (fluid_ok implies a non-empty pool: it is only set by the drag.)
            let t = self.state.particles.tracer[i] as usize;
            self.work.fluid.push(self.state.tracers.vel[t]);
        }
        if !self.work.valid {
            return;
        }
        let mut probe = self.state.particles.pos[i];
        probe[0] -= self.frame_shift();
        let s = &self.setup;
        let cutoff = 2.0 * s.radius + s.skin;
        let c2 = cutoff * cutoff;
        let w = &mut self.work;
        w.ref_pos.push(probe);
        let mut partners: Vec<u32> = Vec::new();
        let ref_pos = &w.ref_pos;
        w.grid.for_each_near(&probe, |j| {
            let d = probe - ref_pos[j as usize];
            if d.dot(&d) < c2 {
                partners.push(j);
            }
        });
        for j in w.n_grid..i {
            let d = probe - ref_pos[j];
            if d.dot(&d) < c2 {
                partners.push(j as u32);
            }
        }
        for j in partners {
            w.list.push(j, i as u32);
        }
    }

    /// Diagnostics of the current step.
    ///
    /// Computed on the canonical view of the state (alive particles, owed
    /// half kick applied on the fly, the same floating-point operations)
    /// without canonicalising it: a recording takes diagnostics every
    /// window, and compaction would cost a neighbour-list rebuild each time.
    pub fn diagnostics(&mut self) -> Diagnostics {
        let (mass, dt) = (self.setup.mass, self.setup.dt);
        let st = &self.state;
        let alive = Some(self.work.alive.as_slice());
        let kick = self.work.pending_kick.then_some(0.5 * dt);
        // Particles stored in cell order are hashed and summed in id order.
        let order = self.work.permuted.then(|| {
            let a = &self.work.alive;
            let id = &st.particles.id;
            let mut o: Vec<u32> = (0..a.len() as u32).filter(|&k| a[k as usize]).collect();
            o.par_sort_unstable_by_key(|&k| id[k as usize]);
            o
        });
        let order = order.as_deref();
        Diagnostics {
            step: st.step,
            time: st.step as f64 * dt,
            species: st.species_counts_view(alive),
            counters: st.counters.clone(),
            kinetic_energy: st.kinetic_energy_view(mass, alive, order, kick),
            state_hash: st.hash_view(alive, order, kick),
        }
    }

    // Accessors for the updaters in `boundary`.
    pub(crate) fn parts_mut(&mut self) -> (&Setup<D>, &mut State<D>) {
        (&self.setup, &mut self.state)
    }

    /// Calls `f(j)` for every alive particle that may lie within a list
    /// cutoff of `x` at the current step (gridded ones looked up through
    /// the co-moving frame, later ones by brute force).
    pub(crate) fn for_each_candidate(&self, x: &Vector<D>, mut f: impl FnMut(usize)) {
        let n = self.state.particles.len();
        let alive = &self.work.alive;
        if self.work.valid {
            let mut probe = *x;
            probe[0] -= self.frame_shift();
            self.work.grid.for_each_near(&probe, |j| {
                if alive[j as usize] {
                    f(j as usize)
                }
            });
            for j in self.work.n_grid.min(n)..n {
                if alive[j] {
                    f(j)
                }
            }
        } else {
            for j in 0..n {
                if alive[j] {
                    f(j)
                }
            }
        }
    }

    /// Calls `f(species, position)` for every particle in the box, in
    /// storage order, without compacting (observers sample often).
    pub fn for_each_alive(&self, mut f: impl FnMut(u8, &Vector<D>)) {
        let p = &self.state.particles;
        for ((&alive, &species), x) in self.work.alive.iter().zip(&p.species).zip(&p.pos) {
            if alive {
                f(species, x);
            }
        }
    }

    /// Tracers in the pool (0 when the stochastic velocity is off).
    pub(crate) fn raw_particles_pool(&self) -> usize {
        self.state.tracers.len()
    }

    /// Read access to the (possibly non-canonical) particles, for updaters.
    pub(crate) fn raw_particles(&self) -> &Particles<D> {
        &self.state.particles
    }
}

fn dummy_params() -> turbulence::TurbulenceParams {
    turbulence::TurbulenceParams {
        sigma_u2: 0.0,
        mean_eps: 1.0,
        nu: 1.0,
        sigma_chi2: 0.0,
        t_chi: 1.0,
    }
}

/// What `run` prints at the end and `/diagnostics` records.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Diagnostics {
    /// Step.
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    /// Particles of species 1 and 2.
    pub species: [u64; 2],
    /// Cumulative counters.
    pub counters: Counters,
    /// Kinetic energy [J].
    pub kinetic_energy: f64,
    /// State hash.
    pub state_hash: String,
}

#[cfg(test)]
mod tests {
    //! The blocked half list against brute force: the accelerations of the
    //! force pass must equal, bit for bit, the fixed-point sum over all
    //! touching pairs found by testing every pair, with particles re-sorted,
    //! removed, inserted and spread over many blocks.
    use super::*;
    use crate::rng::{Purpose, Stream};

    /// Contact accelerations by testing all pairs (no drag: the cases below
    /// switch it off), in storage order, for the alive particles.
    fn brute_force<const D: usize>(sim: &Simulation<D>) -> Vec<Option<Vector<D>>> {
        let law = sim.setup.contact.expect("contacts on");
        let p = &sim.state.particles;
        let alive = &sim.work.alive;
        let inv_m = 1.0 / sim.setup.mass;
        (0..p.len())
            .map(|i| {
                if !alive[i] {
                    return None;
                }
                let mut sum = FixedForce::<D>::default();
                let mut touched = false;
                for j in 0..p.len() {
                    if j == i || !alive[j] {
                        continue;
                    }
                    let sign = if p.id[i] < p.id[j] { 1.0 } else { -1.0 };
                    if let Some(pf) = law.pair(&p.pos[i], &p.pos[j], &p.vel[i], &p.vel[j], sign) {
                        sum.add(&pf.f);
                        touched = true;
                    }
                }
                let mut a = Vector::<D>::zeros();
                if touched {
                    a += sum.value() * inv_m;
                }
                Some(a)
            })
            .collect()
    }

    fn check<const D: usize>(preset: &str, set: &[&str], steps: u64) {
        let mut set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        set.extend([
            "particles.initial=\"filled\"".to_string(),
            "turbulence.enabled=false".to_string(),
            "physics.drag=\"none\"".to_string(),
        ]);
        let cfg = RunConfig::preset(preset, &set).unwrap();
        let mut sim = Simulation::<D>::new(&cfg).unwrap();
        // A granular gas: random velocities, so that particles collide.
        let su = 0.3 * sim.setup.mean_velocity;
        for (k, v) in sim.state.particles.vel.iter_mut().enumerate() {
            let mut r = Stream::new(1, Purpose::BenchVelocity, k as u64, 0);
            for d in 0..D {
                v[d] += su * r.normal();
            }
        }
        sim.initialize_forces();
        let filled = sim.state.counters.inserted;
        let mut touching = 0;
        for s in 0..steps {
            sim.step().unwrap();
            if s % 37 == 0 {
                let want = brute_force(&sim);
                let got = &sim.state.particles.acc;
                for (i, w) in want.iter().enumerate() {
                    if let Some(w) = w {
                        assert_eq!(
                            w.map(f64::to_bits),
                            got[i].map(f64::to_bits),
                            "step {s}, particle {i}"
                        );
                        touching += usize::from(w.iter().any(|&c| c != 0.0));
                    }
                }
            }
        }
        assert!(sim.work.permuted, "the particles were never re-sorted");
        let list = &sim.work.list;
        let crossing: usize = (0..list.pairs.len())
            .map(|k| {
                let pairs = list.block_pairs(k);
                pairs
                    .iter()
                    .filter(|p| p[1] as usize / list.block != k)
                    .count()
            })
            .sum();
        assert!(
            list.pairs.len() >= 2 && crossing > 0,
            "no pairs across blocks to test ({} blocks)",
            list.pairs.len()
        );
        assert!(
            touching > 100,
            "too few contacts to test anything ({touching})"
        );
        let c = &sim.state.counters;
        assert!(
            c.removed > 0 && c.inserted > filled,
            "no particle was removed or inserted: {c:?}"
        );
    }

    #[test]
    fn blocked_half_list_forces_equal_brute_force_2d() {
        check::<2>(
            "quick-2d",
            &[
                "particles.volume_fraction=0.35",
                "domain.lx=0.003",
                "domain.ly=0.001",
            ],
            1500,
        );
    }

    #[test]
    fn blocked_half_list_forces_equal_brute_force_3d() {
        check::<3>(
            "paper-3d",
            &[
                "particles.volume_fraction=0.3",
                "domain.lx=0.0024",
                "domain.ly=0.00015",
                "domain.lz=0.00015",
            ],
            1500,
        );
    }
}
