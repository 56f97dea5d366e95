//! The simulation core: state, forces (`forces.rs`), the integrator
//! (`integrate.rs`), updaters and the one step order, here. No I/O.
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
mod forces;
mod integrate;
pub mod multistep;
pub mod neighbor;
pub mod setup;
pub mod state;
pub mod turbulence;

use crate::config::{Initial, RunConfig};
use crate::math::Vector;
pub use any::{AnySim, Flow};
use contact::{FixedForce, OVERLAP_SCALE};
pub use multistep::{free_flight, MultistepSetup, MultistepStats};
use neighbor::{BlockList, CellGrid};
use rayon::prelude::*;
pub use setup::Setup;
pub use state::{Counters, Particles, State};
use turbulence::TracerPool;

pub use crate::error::SimError;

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
    /// The multistep integrator's open coarse step (`None` when every
    /// particle is at the current step).
    coarse: Option<multistep::Coarse<D>>,
    /// The end of a multistep coarse step taken with the fixed step for
    /// every particle (most of them were within reach of a contact).
    all_fine_until: Option<u64>,
    /// What the multistep integrator did.
    ms_stats: MultistepStats,
    /// The synchronised view of the state between synchronised steps
    /// (what `state()` returns then).
    view: Option<State<D>>,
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
            coarse: None,
            all_fine_until: None,
            ms_stats: MultistepStats::default(),
            view: None,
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
    ///
    /// Between the multistep integrator's synchronised steps, the state
    /// that a synchronisation at this step would give (see
    /// `multistep::synchronised_view`); the run is not changed.
    pub fn state(&mut self) -> &State<D> {
        if let Some(v) = self.synchronised_view() {
            return self.work.view.insert(v);
        }
        self.canonical();
        &self.state
    }

    /// Consumes the simulation, returning its canonical state (see `state`).
    pub fn into_state(mut self) -> State<D> {
        if let Some(v) = self.synchronised_view() {
            return v;
        }
        self.canonical();
        self.state
    }

    /// Particles in the box (alive).
    pub fn particle_count(&self) -> usize {
        if let Some(n) = self.coarse_particle_count() {
            return n;
        }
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
        if self.setup.multistep.is_some() {
            return self.multistep();
        }
        self.fixed_step(true)
    }

    /// One step of the fixed integrator; `tracers`: whether the tracer
    /// update due at this step is taken here (the multistep integrator
    /// takes it before it decides how to step, see `multistep`).
    pub(super) fn fixed_step(&mut self, tracers: bool) -> Result<(), SimError> {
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
        if let (true, Some(p)) = (tracers, &self.setup.turbulence) {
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

    /// Diagnostics of the current step.
    ///
    /// Computed on the canonical view of the state (alive particles, owed
    /// half kick applied on the fly, the same floating-point operations)
    /// without canonicalising it: a recording takes diagnostics every
    /// window, and compaction would cost a neighbour-list rebuild each time.
    pub fn diagnostics(&mut self) -> Diagnostics {
        if let Some(v) = self.synchronised_view() {
            return Diagnostics {
                step: v.step,
                time: v.step as f64 * self.setup.dt,
                species: v.species_counts(),
                counters: v.counters.clone(),
                kinetic_energy: v.kinetic_energy(self.setup.mass),
                state_hash: v.hash_hex(),
            };
        }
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
        if self.for_each_alive_in_coarse(&mut f) {
            return;
        }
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
