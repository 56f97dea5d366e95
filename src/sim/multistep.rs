//! The multistep integrator (individual time steps, `numerics.integrator =
//! "multistep"`): a particle takes the DEM step dt only while it is within
//! reach of a contact, a side wall or the outlet; the others fly freely
//! under drag, in closed form, through a *coarse step* of up to
//! `numerics.coarse_steps` DEM steps.
//!
//! # One coarse step, from a synchronised step b to the next one e
//! 1. Tracers: at a multiple of `sde_every` the pool advances, as in the
//!    fixed step (coarse steps end at every tracer update, so the fluid
//!    velocity of a free particle is constant through its flight).
//! 2. Classification, from the state at b (every particle synchronised,
//!    velocities at the full step). With H = (e - b) dt, a particle's drag
//!    acceleration a_i bounds its velocity change (under drag toward a
//!    constant u, |u - v| only shrinks, so |dv/dt| <= a_i at all times), and
//!    so its displacement: |x_i(t) - x_i(b) - v_i(b) t| <= a_i t^2 / 2. A
//!    pair can then close by at most
//!    `rho_ij = |v_i(b) - v_j(b)| H + (a_i + a_j) H^2 / 2`
//!    in the coarse step, and a particle is put on the fine step when, for
//!    some j, `|x_i(b) - x_j(b)| < 2r + rho_ij` (a contact now or possible),
//!    or when its own reach could take it to a side wall, past the outlet
//!    or behind the inlet (along each axis the path stays within
//!    [x_d + min(0, v_d H) - a_i H^2/2, x_d + max(0, v_d H) + a_i H^2/2]),
//!    or beyond `MAX_REACH_RADII` radii (which keeps the search grid
//!    small). Two free particles therefore cannot touch before e: the
//!    bound is a theorem of the drag law, not a tolerance. The particles
//!    put on the fine step form the *compact set*.
//!
//!    The coarse step's length is chosen here, from the state at b alone
//!    (so a resumed run chooses alike): the configured step and each of its
//!    sub-levels down to `MIN_COARSE_STEPS` are candidates
//!    (`coarse_candidates`), each tested in the same pass over the pairs,
//!    and the longest that splits well is taken (few enough within reach at
//!    its start, and few enough that its finest sub-level's test would
//!    leave on dt; see `ALL_FINE_FRACTION`); with none, the coarse step is
//!    taken with the fixed step. Where the particles move fast against each
//!    other (high R) the longest puts nearly all of them within reach while
//!    a shorter one leaves most free. A coarse step that a synchronised
//!    step cuts below `MIN_LEVEL_STEPS` is taken with the fixed step.
//! 3. Sub-levels (`MultistepSetup::levels`: the powers of 4 below the
//!    coarse step down to `MIN_LEVEL_STEPS`, 256, 64 and 16 by default;
//!    see `sub_levels`). At each multiple o of a
//!    sub-level's step h_l, the compact particles asleep at that level or a
//!    finer one wake (their free-flight state at o), and with the particles
//!    on dt they are classified again, level by level from the coarsest
//!    due, with the same bound over h_l against the other compact
//!    particles awake, those asleep at coarser levels and the free ones
//!    (the last two at their free-flight states at o): a particle clear of
//!    all of them for h_l, and of the walls, *falls asleep* at that level,
//!    flying freely from its state at o until o + h_l; the others go on to
//!    the next level, and those left after the finest take dt. A contact
//!    under way always keeps both partners on dt. Two particles asleep, or
//!    one asleep and one free, cannot touch: whichever was classified last
//!    was tested against the other over its whole sleep.
//! 4. Steps s = b .. e-1 for the particles on dt only, in the fixed step's
//!    order and with its contact law: half kick, drift, side walls (a new
//!    tracer), outflow; then each free or sleeping particle that now
//!    overlaps a particle on dt joins dt at its exact free-flight position
//!    (*promotion*; the contact begins at the first step with an overlap,
//!    as in the fixed step), a look that a particle on dt skips while a
//!    bound on its neighbours' motion (`Guard`) shows that none can reach
//!    it; the inflow (the same rate, streams and positions per step as the
//!    fixed step); contact forces among the particles on dt (fixed-point
//!    sums, so no order or thread count matters) and drag; second half
//!    kick.
//! 5. At e, each free particle takes its closed-form position and velocity
//!    at H, those asleep wake, and the compact set is written back: the state is
//!    synchronised again, in id order, with the removed particles dropped.
//!
//! Free flight under a constant fluid velocity u has a closed form: with
//! w = v - u, quadratic drag gives dw/dt = -beta |w| w, so w keeps its
//! direction and |w| = |w0| / (1 + beta |w0| t), and
//! x(t) = x0 + u t + w0 ln(1 + beta |w0| t) / (beta |w0|); Stokes drag
//! gives w = w0 e^{-t/tau} and x(t) = x0 + u t + w0 tau (1 - e^{-t/tau}).
//! They are evaluated with `libm` (log1p, expm1), the same bits everywhere.
//!
//! Synchronised steps are the multiples of the coarse step (by default the
//! `/slices` window, so that the two do not cut each other into pieces:
//! `RunConfig::coarse_steps`), of `sde_every` and of every recorded cadence
//! except the sampling one:
//! checkpoints, windows, frames, tracer frames and Foxglove frames. A run's
//! end is rounded up to a multiple of the coarse step and a stop waits for
//! the next synchronised step, so that a run stopped, resumed or extended
//! takes the same coarse steps as one run straight through. The `/slices`
//! samples, and any observation between synchronised steps (an export or
//! an analysis that re-simulates at its own cadence), see each free
//! particle at its closed-form position at that step: the very numbers a
//! synchronisation there would give, without changing the run.

use super::drag::Drag;
use super::*;
use crate::rng::{Purpose, Stream};

/// The multistep constants of a run (in [`Setup`]).
#[derive(Clone, Debug, PartialEq)]
pub struct MultistepSetup {
    /// The coarse step [DEM steps].
    pub coarse: u64,
    /// Cadences [DEM steps] whose multiples are synchronised steps (the
    /// coarse step, the tracer update, the recorded cadences).
    pub sync: Vec<u64>,
    /// The sub-levels' steps [DEM steps], coarsest first, each dividing the
    /// one before (not necessarily the coarse step): see `sub_levels`.
    pub levels: Vec<u64>,
    /// Multiplies every reach bound: 1 is the bound as stated in the module
    /// documentation. Only a test sets another value, to show that a weaker
    /// bound misses contacts.
    pub reach_factor: f64,
    /// The shares beyond which a coarse step is taken with the fixed step
    /// ([`ALL_FINE_FRACTION`], [`ALL_FINE_REACH_FRACTION`]); only a test
    /// sets others, to split coarse steps that the run would not (the
    /// bound must hold whatever they are).
    pub all_fine: [f64; 2],
}

impl MultistepSetup {
    /// The first synchronised step after `step`.
    pub fn next_sync(&self, step: u64) -> u64 {
        self.sync
            .iter()
            .map(|&c| (step / c + 1) * c)
            .min()
            .unwrap_or(step + 1)
    }
}

/// Each sub-level's step is the one above it over this.
pub const LEVEL_RATIO: u64 = 4;

/// The shortest sub-level step [DEM steps]: below it, classifying costs more
/// than the steps it spares.
pub const MIN_LEVEL_STEPS: u64 = 8;

/// The sub-levels of a coarse step of `coarse` DEM steps: the powers of
/// `LEVEL_RATIO` below it, longest first, down to `MIN_LEVEL_STEPS` (256,
/// 64, 16 for 1024 or 1000). They need not divide the coarse step: a
/// sub-level's step that the coarse step's end cuts short is taken short,
/// as at any synchronised step.
pub fn sub_levels(coarse: u64) -> Vec<u64> {
    let mut m = 1;
    while m * LEVEL_RATIO < coarse {
        m *= LEVEL_RATIO;
    }
    let mut out = Vec::new();
    while m >= MIN_LEVEL_STEPS && m < coarse {
        out.push(m);
        m /= LEVEL_RATIO;
    }
    out
}

/// The shortest coarse step [DEM steps] a coarse step is split at: below it
/// the pass over every particle at a coarse step's start and end costs
/// more than the steps it spares (a pass is a few fixed steps' work).
pub const MIN_COARSE_STEPS: u64 = 16;

/// A coarse step that `begin_coarse` may take: its end, its sub-levels and
/// its length [s], the horizon of the start's test.
#[derive(Clone, Debug)]
struct Candidate {
    end: u64,
    levels: Vec<u64>,
    h: f64,
}

/// The coarse steps tried at a coarse step's start, longest first: the
/// configured one and each of its sub-levels down to `MIN_COARSE_STEPS`,
/// each with the sub-levels below it. A coarse step starts at whichever
/// splits well, the longest first: where the particles move fast relative
/// to each other (high R), the longest puts nearly all of them within
/// reach, while a shorter one leaves most free; where they move slowly,
/// the longest spares the most. The choice is made from the state at the
/// coarse step's start alone, so a resumed run makes the same choices.
pub fn coarse_candidates(coarse: u64, levels: &[u64]) -> Vec<(u64, Vec<u64>)> {
    let mut out = vec![(coarse, levels.to_vec())];
    for (i, &m) in levels.iter().enumerate() {
        if m >= MIN_COARSE_STEPS {
            out.push((m, levels[i + 1..].to_vec()));
        }
    }
    out
}

/// The largest distance [particle radii] that a free particle may move
/// (relative to the mean flow) in one coarse step; a faster one takes the
/// fine step. It sets the search grid's cell side, 2r + 2 reaches.
pub const MAX_REACH_RADII: f64 = 0.5;

/// The fraction of particles left on dt after the classification at a coarse
/// step's start (within reach of a contact at its start, without sub-levels)
/// above which the coarse step is taken with the fixed step for every
/// particle: a particle-step on dt here costs about 5 to 7 of the fixed
/// step's (the fixed step's blocked, cell-sorted force pass against a
/// scattered set), so beyond about an eighth the split costs more than the
/// free flights save (BENCHMARKS.md "Individual time steps": 7.5 % on dt ran
/// 1.2x faster than the fixed step, 21-23 % ran 0.6-1.0x). With sub-levels
/// it is tested twice: before the compact set is built, on the share that
/// the start's test over the finest sub-level's step puts on dt (from the
/// start states alone, so that a coarse step that would fall back costs no
/// classification), and after the classification.
pub const ALL_FINE_FRACTION: f64 = 0.12;

/// With sub-levels: the fraction of particles within reach of a contact at
/// a coarse step's start above which the coarse step is taken with the
/// fixed step without classifying at the sub-levels (measured: 53-70 %
/// within reach left 7-23 % on dt; at 2D R = 1000, nearly all within reach,
/// the classification's cost made the run 0.9x the fixed step's speed).
pub const ALL_FINE_REACH_FRACTION: f64 = 0.75;

/// Compact index of a particle that flies freely.
const FREE: u32 = u32::MAX;

/// What the multistep integrator did (for `chanmix bench` and the
/// measurements of BENCHMARKS.md; never part of the state).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct MultistepStats {
    /// Coarse steps taken.
    pub coarse_steps: u64,
    /// ... of them with the fixed step for every particle.
    pub all_fine: u64,
    /// ... of them split at a shorter step than the longest (the first
    /// candidate of `coarse_candidates` that splits well).
    pub shortened: u64,
    /// Sum over coarse steps of the particles at their start.
    pub particles: u64,
    /// Sum over coarse steps of the particles within reach of a contact at
    /// their start (the compact set; all of them for a coarse step taken
    /// with the fixed step).
    pub fine_at_start: u64,
    /// ... of them, for a wall, the outlet, the inlet or a large reach.
    pub fine_for_boundary: u64,
    /// Free particles that joined the fine step in a coarse step (promotions).
    pub promoted: u64,
    /// Compact particles asleep woken by an overlap with one on dt.
    pub woken: u64,
    /// Particle classifications at the sub-levels' starts.
    pub classified: u64,
    /// Particle-steps taken on dt (inserted particles included).
    pub fine_particle_steps: u64,
    /// DEM steps covered.
    pub steps: u64,
}

impl MultistepStats {
    /// The fraction of particles within reach of a contact at a coarse
    /// step's start.
    pub fn fine_fraction(&self) -> f64 {
        self.fine_at_start as f64 / (self.particles as f64).max(1.0)
    }

    /// Particle-steps taken with dt over all particle-steps: the share of
    /// the fixed step's work that is left.
    pub fn fine_work_fraction(&self) -> f64 {
        let all = self.particles as f64 / (self.coarse_steps as f64).max(1.0) * self.steps as f64;
        self.fine_particle_steps as f64 / all.max(1.0)
    }
}

/// The compact set of a coarse step: the particles within reach of a
/// contact at its start, and those promoted or inserted since.
#[derive(Clone, Debug, Default)]
struct Fine<const D: usize> {
    p: Particles<D>,
    /// Index in the main arrays (`FREE` for a particle inserted during this
    /// coarse step, which is appended at its end).
    main: Vec<u32>,
    /// Fluid velocity <u_s> e_x + u_t of its tracer.
    fluid: Vec<Vector<D>>,
    alive: Vec<bool>,
}

impl<const D: usize> Fine<D> {
    /// Writes the fine-step particles into the main arrays `p` (those of the
    /// coarse step's start, free particles already moved): each back to its
    /// index, the removed ones dropped, the inserted ones appended (in id
    /// order, as they were inserted).
    fn write_back(&self, p: &mut Particles<D>) {
        let mut keep = vec![true; p.len()];
        for k in 0..self.main.len() {
            if self.main[k] == FREE {
                continue;
            }
            let i = self.main[k] as usize;
            keep[i] = self.alive[k];
            p.pos[i] = self.p.pos[k];
            p.vel[i] = self.p.vel[k];
            p.acc[i] = self.p.acc[k];
            p.tracer[i] = self.p.tracer[k];
            p.reflections[i] = self.p.reflections[k];
        }
        if keep.contains(&false) {
            p.retain(&keep);
        }
        let f = &self.p;
        for k in 0..self.main.len() {
            if self.main[k] == FREE && self.alive[k] {
                p.id.push(f.id[k]);
                p.species.push(f.species[k]);
                p.tracer.push(f.tracer[k]);
                p.pos.push(f.pos[k]);
                p.vel.push(f.vel[k]);
                p.acc.push(f.acc[k]);
                p.entry_step.push(f.entry_step[k]);
                p.entry_pos.push(f.entry_pos[k]);
                p.reflections.push(f.reflections[k]);
            }
        }
    }

    fn push_from(&mut self, p: &Particles<D>, i: usize, main: u32, fluid: Vector<D>) {
        self.p.id.push(p.id[i]);
        self.p.species.push(p.species[i]);
        self.p.tracer.push(p.tracer[i]);
        self.p.pos.push(p.pos[i]);
        self.p.vel.push(p.vel[i]);
        self.p.acc.push(p.acc[i]);
        self.p.entry_step.push(p.entry_step[i]);
        self.p.entry_pos.push(p.entry_pos[i]);
        self.p.reflections.push(p.reflections[i]);
        self.main.push(main);
        self.fluid.push(fluid);
        self.alive.push(true);
    }
}

/// The particles on dt between two classifications, in contiguous arrays
/// (slot `s` holds compact particle `Coarse::active[s]`): what every fine
/// step reads and writes. The compact set is far larger than the cache and
/// the particles on dt are a tenth of it, scattered through it, so a step
/// that worked on the compact arrays paid a cache miss per field and
/// particle. While a particle is on dt its state here is the truth (the
/// compact arrays hold a stale copy until `Coarse::scatter`).
#[derive(Clone, Debug, Default)]
struct Dense<const D: usize> {
    pos: Vec<Vector<D>>,
    vel: Vec<Vector<D>>,
    acc: Vec<Vector<D>>,
    fluid: Vec<Vector<D>>,
    id: Vec<u64>,
    alive: Vec<bool>,
}

/// No slot in `Dense`.
const NO_SLOT: u32 = u32::MAX;

/// A compact particle's depth: asleep at sub-level `l` (1 ..= the number of
/// sub-levels) or on dt.
const ACTIVE: u8 = u8::MAX;

/// A coarse step in progress (see the module documentation).
#[derive(Debug)]
pub(super) struct Coarse<const D: usize> {
    /// Its first step b and its end e (synchronised steps).
    start: u64,
    end: u64,
    /// Its sub-levels' steps [DEM steps], coarsest first: those of
    /// `MultistepSetup::levels` shorter than the candidate chosen at its
    /// start (see `coarse_candidates`).
    levels: Vec<u64>,
    /// Per main particle: its index in `fine`, or `FREE`.
    slot: Vec<u32>,
    /// Per main particle: the fluid velocity of its tracer.
    fluid: Vec<Vector<D>>,
    /// Per main particle: the bound of its drag acceleration [m/s^2].
    acc_bound: Vec<f64>,
    /// The main particles' positions at b, by cells of side 2r + 2 caps.
    grid: CellGrid<D>,
    /// The particles not free for the whole coarse step (the *compact set*).
    fine: Fine<D>,
    /// Per compact particle: the sub-level it sleeps at, or `ACTIVE`.
    depth: Vec<u8>,
    /// Per compact particle asleep: its position and velocity when it fell
    /// asleep, and that time [s since b]; its state at a later time t is
    /// the free flight from there for t - since.
    origin: Vec<[Vector<D>; 2]>,
    since: Vec<f64>,
    /// ... and its drag acceleration then (which bounds it through the
    /// sleep).
    origin_acc: Vec<f64>,
    /// The compact particles on dt (alive or removed at the outlet since).
    active: Vec<u32>,
    /// Their states between classifications (`active[s]` in slot `s`), and
    /// per compact particle its slot there or `NO_SLOT`.
    dense: Dense<D>,
    dslot: Vec<u32>,
    /// Per sub-level: the compact particles that fell asleep at it since its
    /// last start (some may have been woken since: their depth tells).
    sleepers: Vec<Vec<u32>>,
    /// Neighbours among the compact particles.
    list: FineList<D>,
    /// The listed pairs of particles on dt (the force pass's, as slots of
    /// `dense`), rebuilt
    /// when the particles on dt or the list have changed.
    pairs: Vec<[u32; 2]>,
    pairs_dirty: bool,
    /// Per compact particle: where (in the frame moving with <u_s>) its
    /// free neighbours were last looked up, and the free particles whose
    /// start lies within 2r + 4 caps of that point: every free particle it
    /// can come within 2r + 2 caps of while it stays within a cap of it (a
    /// free particle stays within a cap of its own start in that frame).
    /// Kept up to date for the particles on dt, and for those being
    /// classified at a sub-level's start.
    anchor: Vec<Vector<D>>,
    near_free: Vec<Vec<u32>>,
    /// Per compact particle on dt: what its last full look at its free and
    /// sleeping neighbours found (see `Guard`).
    guard: Vec<Guard<D>>,
    /// Fine-step particles removed at the outlet in this coarse step.
    removed: usize,
    /// Scratch: per slot of `dense`, force sums and contact flags; per
    /// compact particle, the classification's flags.
    sums: Vec<FixedForce<D>>,
    touched: Vec<bool>,
    flag: Vec<bool>,
    forced: Vec<bool>,
}

/// What a particle on dt needs to know to skip looking at its free and
/// sleeping neighbours at a step: at time `t` it was at `q` (in the frame
/// moving with <u_s>), the nearest of them was `gap` beyond contact, and none
/// moved faster than `w` in that frame, nor had a drag acceleration above `a`.
/// A free flight's speed in that frame grows by at most its drag
/// acceleration (which only falls) times the time, so while
/// `|q(now) - q| + w tau + a tau^2 / 2 < gap` (tau = now - t) none of them
/// can touch it: no look is needed, and none is skipped that could find
/// an overlap. Invalidated (`gap` = -inf) whenever the neighbours may have
/// changed: a new anchor, a list rebuild, a sub-level's classification.
#[derive(Clone, Copy, Debug)]
struct Guard<const D: usize> {
    q: Vector<D>,
    t: f64,
    gap: f64,
    w: f64,
    a: f64,
}

impl<const D: usize> Guard<D> {
    fn none() -> Self {
        Guard {
            q: Vector::<D>::zeros(),
            t: 0.0,
            gap: f64::NEG_INFINITY,
            w: 0.0,
            a: 0.0,
        }
    }
}

/// A neighbour list of the compact particles (indices into `Fine`): every
/// pair whose reference positions lie within 2r + skin, with skin = 6 caps,
/// valid while no particle is more than `delta` = 2 caps from its reference
/// (then rebuilt), both measured in the frame moving with <u_s> (a pair's
/// separation is the same in every frame; this one spares the rebuilds that
/// the mean flow alone would cause). Two particles within 2r + 2 caps of
/// each other (the classification's widest test) are then always listed.
/// A particle asleep is within a cap of where it fell asleep, so it stays
/// valid through its sleep if that point is within a cap of its reference:
/// `Coarse::sleep` checks that once, instead of at every step.
/// The references at the last rebuild are held by cells in `grid`; a
/// particle that joins later is registered at its position, paired by a
/// look-up in the grid and a scan of the others registered since (rebuilt
/// once there are `MAX_JOINED` of them).
#[derive(Debug)]
struct FineList<const D: usize> {
    delta: f64,
    skin: f64,
    /// <u_s> [m/s], and the time of the last rebuild in the coarse step [s].
    mean: f64,
    t_ref: f64,
    grid: CellGrid<D>,
    adj: Vec<Vec<u32>>,
    refp: Vec<Vector<D>>,
    joined: Vec<u32>,
    /// Set when some particle may have left its reference's `delta`.
    stale: bool,
}

/// Particles registered since the last rebuild beyond which the fine list is
/// rebuilt (each registration scans them).
const MAX_JOINED: usize = 256;

impl<const D: usize> FineList<D> {
    fn new(lengths: [f64; D], sigma: f64, cap: f64, mean: f64) -> Self {
        let skin = 6.0 * cap;
        FineList {
            delta: 2.0 * cap,
            skin,
            mean,
            t_ref: 0.0,
            grid: CellGrid::new(lengths, sigma + skin),
            adj: Vec::new(),
            refp: Vec::new(),
            joined: Vec::new(),
            stale: false,
        }
    }

    /// `x` at time `t` carried back to the frame of the last rebuild.
    fn back(&self, x: &Vector<D>, t: f64) -> Vector<D> {
        let mut q = *x;
        q[0] -= self.mean * (t - self.t_ref);
        q
    }

    /// How far `x` at time `t` is from particle `k`'s reference.
    fn offset2(&self, k: usize, x: &Vector<D>, t: f64) -> f64 {
        let d = self.back(x, t) - self.refp[k];
        d.dot(&d)
    }

    /// Whether particle `k` at `x` at time `t` is too far from its
    /// reference (marks the list stale).
    fn check(&mut self, k: usize, x: &Vector<D>, t: f64) {
        if self.offset2(k, x, t) > self.delta * self.delta {
            self.stale = true;
        }
    }

    fn must_rebuild(&self) -> bool {
        self.stale || self.joined.len() > MAX_JOINED
    }

    /// Calls `f(k)` for every particle whose reference may lie within
    /// 2r + skin of `x` at time `t`.
    fn for_each_near(&self, x: &Vector<D>, t: f64, mut f: impl FnMut(u32)) {
        self.grid.for_each_near(&self.back(x, t), &mut f);
        for &k in &self.joined {
            f(k);
        }
    }

    /// Registers particle `k` (the next index) at `x`: pairs with every
    /// particle whose reference is within 2r + skin.
    fn register(&mut self, k: u32, x: Vector<D>, t: f64, sigma: f64) {
        debug_assert_eq!(k as usize, self.refp.len());
        let x = self.back(&x, t);
        let lim = sigma + self.skin;
        let mut mine = Vec::new();
        let (refp, adj) = (&self.refp, &mut self.adj);
        let mut add = |j: u32| {
            let d = x - refp[j as usize];
            if d.dot(&d) < lim * lim {
                adj[j as usize].push(k);
                mine.push(j);
            }
        };
        self.grid.for_each_near(&x, &mut add);
        for &j in &self.joined {
            add(j);
        }
        self.adj.push(mine);
        self.refp.push(x);
        self.joined.push(k);
    }

    /// Rebuilds from the positions `pos` at time `t` of the alive particles.
    fn rebuild(&mut self, pos: &[Vector<D>], alive: &[bool], t: f64, sigma: f64) {
        self.t_ref = t;
        self.stale = false;
        self.grid.fill(pos, Some(alive));
        self.refp.clear();
        self.refp.extend_from_slice(pos);
        self.joined.clear();
        self.adj.resize_with(pos.len(), Vec::new);
        for a in &mut self.adj {
            a.clear();
        }
        let lim = sigma + self.skin;
        for (a, x) in pos.iter().enumerate() {
            if !alive[a] {
                continue;
            }
            let adj = &mut self.adj;
            self.grid.for_each_near(x, |b| {
                if b as usize > a {
                    let d = x - pos[b as usize];
                    if d.dot(&d) < lim * lim {
                        adj[a].push(b);
                        adj[b as usize].push(a as u32);
                    }
                }
            });
        }
    }
}

impl<const D: usize> Coarse<D> {
    /// The free particles whose start positions lie within `radius` of
    /// `q` (a point in the frame moving with <u_s>), as compact particle
    /// `k`'s free neighbours.
    fn find_free_near(&mut self, k: usize, q: Vector<D>, radius: f64, start_pos: &[Vector<D>]) {
        let mut out = std::mem::take(&mut self.near_free[k]);
        out.clear();
        let (slot, grid, pos) = (&self.slot, &self.grid, start_pos);
        grid.for_each_near_within(&q, radius, |j| {
            let d = q - pos[j as usize];
            if slot[j as usize] == FREE && d.dot(&d) < radius * radius {
                out.push(j);
            }
        });
        self.near_free[k] = out;
    }

    /// Re-anchors compact particle `k` at time `t` if it has moved more
    /// than a cap from its anchor.
    fn anchor_at(
        &mut self,
        k: usize,
        t: f64,
        mean: f64,
        radius: f64,
        cap: f64,
        start_pos: &[Vector<D>],
    ) {
        let mut q = self.own(k).0;
        q[0] -= mean * t;
        let d = q - self.anchor[k];
        if d.dot(&d) > cap * cap {
            self.anchor[k] = q;
            self.find_free_near(k, q, radius, start_pos);
            self.guard[k] = Guard::none();
        }
    }

    /// Puts compact particle `k` (on dt, just appended to `active`) into
    /// the next slot of `dense`, from the compact arrays.
    fn gather(&mut self, k: usize) {
        debug_assert_eq!(self.active.last(), Some(&(k as u32)));
        let (f, d) = (&self.fine, &mut self.dense);
        self.dslot[k] = d.pos.len() as u32;
        d.pos.push(f.p.pos[k]);
        d.vel.push(f.p.vel[k]);
        d.acc.push(f.p.acc[k]);
        d.fluid.push(f.fluid[k]);
        d.id.push(f.p.id[k]);
        d.alive.push(f.alive[k]);
    }

    /// `gather` for every particle in `active` (with `dense` empty).
    fn gather_all(&mut self) {
        debug_assert!(self.dense.pos.is_empty());
        let active = std::mem::take(&mut self.active);
        self.active.reserve(active.len());
        for (s, &k) in active.iter().enumerate() {
            self.active.push(k);
            self.gather(k as usize);
            debug_assert_eq!(self.dslot[k as usize], s as u32);
        }
        self.pairs_dirty = true;
    }

    /// Writes the states in `dense` back to the compact arrays and empties
    /// it (before a classification or the coarse step's end).
    fn scatter(&mut self) {
        let (f, d) = (&mut self.fine, &mut self.dense);
        for (s, &k) in self.active.iter().enumerate().take(d.pos.len()) {
            let k = k as usize;
            f.p.pos[k] = d.pos[s];
            f.p.vel[k] = d.vel[s];
            f.p.acc[k] = d.acc[s];
            self.dslot[k] = NO_SLOT;
        }
        d.pos.clear();
        d.vel.clear();
        d.acc.clear();
        d.fluid.clear();
        d.id.clear();
        d.alive.clear();
        self.pairs_dirty = true;
    }

    /// Compact particle `k`'s position and velocity if it is on dt.
    #[inline]
    fn own(&self, k: usize) -> (Vector<D>, Vector<D>) {
        match self.dslot[k] {
            NO_SLOT => (self.fine.p.pos[k], self.fine.p.vel[k]),
            s => (self.dense.pos[s as usize], self.dense.vel[s as usize]),
        }
    }

    /// Appends particle `i` of `p` to the compact set, on dt.
    fn push(&mut self, p: &Particles<D>, i: usize, main: u32, fluid: Vector<D>) -> usize {
        let k = self.fine.main.len();
        self.fine.push_from(p, i, main, fluid);
        self.depth.push(ACTIVE);
        self.dslot.push(NO_SLOT);
        self.guard.push(Guard::none());
        self.origin.push([p.pos[i], p.vel[i]]);
        self.since.push(0.0);
        self.origin_acc.push(0.0);
        k
    }

    /// Registers compact particle `k`, just joined at time `t` into the
    /// coarse step on dt: in the neighbour list, with its free neighbours,
    /// and among the particles on dt.
    fn joined(
        &mut self,
        k: usize,
        t: f64,
        mean: f64,
        sigma: f64,
        cap: f64,
        start_pos: &[Vector<D>],
    ) {
        let x = self.fine.p.pos[k];
        self.list.register(k as u32, x, t, sigma);
        let mut q = x;
        q[0] -= mean * t;
        self.anchor.push(q);
        self.near_free.push(Vec::new());
        self.find_free_near(k, q, sigma + 4.0 * cap, start_pos);
        self.active.push(k as u32);
        self.gather(k);
        self.pair_up(k);
    }

    /// Adds the pairs of compact particle `k`, just put on dt, with the
    /// others on dt to the force pass's list (one at a time, so that two
    /// that join together are paired once), unless it is to be rebuilt.
    fn pair_up(&mut self, k: usize) {
        if self.pairs_dirty {
            return;
        }
        let sk = self.dslot[k];
        for &j in &self.list.adj[k] {
            let ju = j as usize;
            if ju != k && self.fine.alive[ju] && self.depth[ju] == ACTIVE {
                let sj = self.dslot[ju];
                self.pairs.push([sj.min(sk), sj.max(sk)]);
            }
        }
    }

    /// Compact particle `k`'s position and velocity at time `t`: the free
    /// flight from where it fell asleep, or its own state on dt.
    #[inline]
    fn at(&self, k: usize, t: f64, drag: &Drag) -> (Vector<D>, Vector<D>) {
        if self.depth[k] == ACTIVE {
            self.own(k)
        } else {
            let [x, v] = &self.origin[k];
            free_flight(drag, &self.fine.fluid[k], x, v, t - self.since[k])
        }
    }

    /// Whether compact particle `k` (asleep) is surely at least `dist` from
    /// `x` at time `t`, by its straight-line prediction and the bound of
    /// its drag acceleration: no free-flight evaluation needed.
    #[inline]
    fn surely_beyond(&self, k: usize, x: &Vector<D>, t: f64, dist: f64) -> bool {
        let [x0, v0] = &self.origin[k];
        let tau = t - self.since[k];
        beyond(x, x0, v0, self.origin_acc[k], tau, dist)
    }

    /// The same for main particle `j` (free).
    #[inline]
    fn free_surely_beyond(
        &self,
        p: &Particles<D>,
        j: usize,
        x: &Vector<D>,
        t: f64,
        dist: f64,
    ) -> bool {
        beyond(x, &p.pos[j], &p.vel[j], self.acc_bound[j], t, dist)
    }

    /// Wakes compact particle `k` (asleep) at time `t`: its state becomes
    /// the free flight's, with the drag as its acceleration.
    fn wake(&mut self, k: usize, t: f64, drag: &Drag) {
        let (x, v) = self.at(k, t, drag);
        let f = &mut self.fine;
        f.p.pos[k] = x;
        f.p.vel[k] = v;
        f.p.acc[k] = drag.accel(&f.fluid[k], &v);
        self.depth[k] = ACTIVE;
    }

    /// Puts compact particle `k` to sleep at sub-level `level` from time
    /// `t`; marks the neighbour list stale if its sleep could take it out
    /// of its reference's reach (see `FineList`).
    fn sleep(&mut self, k: usize, level: u8, t: f64, cap: f64, drag: &Drag) {
        let f = &self.fine;
        self.origin[k] = [f.p.pos[k], f.p.vel[k]];
        self.origin_acc[k] = norm(&drag.accel(&f.fluid[k], &f.p.vel[k]));
        self.since[k] = t;
        self.depth[k] = level;
        if self.list.offset2(k, &f.p.pos[k], t) > cap * cap {
            self.list.stale = true;
        }
    }

    /// Rebuilds the neighbour list at time `t` (particles asleep at their
    /// free-flight positions).
    fn rebuild_list(&mut self, t: f64, drag: &Drag, sigma: f64) {
        let pos: Vec<Vector<D>> = (0..self.fine.main.len())
            .map(|k| {
                if self.fine.alive[k] {
                    self.at(k, t, drag).0
                } else {
                    self.fine.p.pos[k]
                }
            })
            .collect();
        self.list.rebuild(&pos, &self.fine.alive, t, sigma);
        self.guard.fill(Guard::none());
        self.pairs_dirty = true;
    }

    /// The compact set at time `t` with every particle asleep woken (what
    /// the coarse step's end would write back if it ended at `t`).
    fn woken_at(&self, t: f64, drag: &Drag) -> Fine<D> {
        let mut f = self.fine.clone();
        for (s, &k) in self.active.iter().enumerate().take(self.dense.pos.len()) {
            let k = k as usize;
            f.p.pos[k] = self.dense.pos[s];
            f.p.vel[k] = self.dense.vel[s];
            f.p.acc[k] = self.dense.acc[s];
        }
        for k in 0..f.main.len() {
            if f.alive[k] && self.depth[k] != ACTIVE {
                let (x, v) = self.at(k, t, drag);
                f.p.pos[k] = x;
                f.p.vel[k] = v;
                f.p.acc[k] = drag.accel(&f.fluid[k], &v);
            }
        }
        f
    }
}

/// Closed-form free flight for time `t` under the drag `drag` toward the
/// constant fluid velocity `u`, from position `x0` and velocity `v0`: the
/// position and the velocity at `t` (see the module documentation).
#[inline]
pub fn free_flight<const D: usize>(
    drag: &Drag,
    u: &Vector<D>,
    x0: &Vector<D>,
    v0: &Vector<D>,
    t: f64,
) -> (Vector<D>, Vector<D>) {
    match *drag {
        Drag::Quadratic { beta } => {
            let w0 = v0 - u;
            let k = beta * libm::sqrt(w0.dot(&w0));
            if k == 0.0 {
                return (x0 + u * t, *u);
            }
            let kt = k * t;
            (x0 + u * t + w0 * (libm::log1p(kt) / k), u + w0 / (1.0 + kt))
        }
        Drag::Stokes { inv_tau } => {
            let w0 = v0 - u;
            // e^{-t/tau} - 1, exact near t = 0.
            let e = libm::expm1(-t * inv_tau);
            (x0 + u * t - w0 * (e / inv_tau), u + w0 * (1.0 + e))
        }
        Drag::None => (x0 + v0 * t, *v0),
    }
}

fn norm<const D: usize>(v: &Vector<D>) -> f64 {
    libm::sqrt(v.dot(v))
}

impl<const D: usize> Simulation<D> {
    /// Whether every particle is at the current step (always, for the fixed
    /// step; between coarse steps, for the multistep integrator). Only a
    /// synchronised state can be checkpointed or stopped at.
    pub fn synchronised(&self) -> bool {
        self.work.coarse.is_none() && self.work.all_fine_until.is_none()
    }

    /// What the multistep integrator did so far (zero for the fixed step).
    pub fn multistep_stats(&self) -> MultistepStats {
        self.work.ms_stats
    }

    /// One DEM step of the multistep integrator: starts a coarse step at a
    /// synchronised step, classifies at a sub-level's start, advances the
    /// particles on dt, and ends the coarse step at its last step.
    pub(super) fn multistep(&mut self) -> Result<(), SimError> {
        // (For `chanmix bench`'s breakdown: the coarse step's start and the
        // sub-levels' classifications count as "rebuild", its end as
        // "drift", the steps on dt as "forces".)
        let clock = self.work.timing.is_some().then(std::time::Instant::now);
        let lap = |work: &mut Work<D>,
                   phase: fn(&mut PhaseTimes) -> &mut f64,
                   from: Option<std::time::Instant>| {
            if let (Some(t), Some(c)) = (work.timing.as_mut(), from) {
                *phase(t) += c.elapsed().as_secs_f64();
            }
            from.map(|_| std::time::Instant::now())
        };
        let mut clock = clock;
        if self.synchronised() {
            self.begin_coarse();
            clock = lap(&mut self.work, |t| &mut t.rebuild, clock);
        } else if let Some(mut c) = self.work.coarse.take() {
            let o = self.state.step - c.start;
            if c.levels.iter().any(|&m| o.is_multiple_of(m)) {
                self.classify_levels(&mut c, o);
                clock = lap(&mut self.work, |t| &mut t.rebuild, clock);
            }
            self.work.coarse = Some(c);
        }
        if let Some(end) = self.work.all_fine_until {
            // (The tracer update due at the start was taken by begin_coarse,
            // and none is due inside a coarse step.)
            self.fixed_step(false)?;
            let st = &mut self.work.ms_stats;
            st.steps += 1;
            st.fine_particle_steps += (self.state.particles.len() - self.work.dead) as u64;
            if self.state.step == end {
                // (Left as the fixed step leaves it, sorted by cell: the
                // next coarse step's start tests it as it is, and an
                // observer gets the canonical state from `state()`.)
                self.work.all_fine_until = None;
            }
            return Ok(());
        }
        self.fine_step()?;
        clock = lap(&mut self.work, |t| &mut t.forces, clock);
        self.state.step += 1;
        self.work.ms_stats.steps += 1;
        let end = self.work.coarse.as_ref().map(|c| c.end);
        if end == Some(self.state.step) {
            self.end_coarse();
            lap(&mut self.work, |t| &mut t.drift, clock);
        }
        Ok(())
    }

    fn ms(&self) -> &MultistepSetup {
        self.setup
            .multistep
            .as_ref()
            .expect("the multistep integrator has its setup")
    }

    /// The fluid velocity <u_s> e_x + u_t of tracer `t`.
    fn fluid_of(&self, t: u32) -> Vector<D> {
        let mut u = Vector::<D>::zeros();
        u[0] = self.setup.mean_velocity;
        if self.setup.turbulence.is_some() && !self.state.tracers.vel.is_empty() {
            u += self.state.tracers.vel[t as usize];
        }
        u
    }

    /// The start's test over `h` on the state as it is (any order, removed
    /// particles flagged in `work.alive`, the fixed step's owed half kick
    /// added as `canonical` would add it): the particles alive, those forced
    /// onto dt or within reach of another over `h` (or touching it), and of
    /// them those forced. The same numbers as on the canonical state: every
    /// test is per particle or symmetric in the pair, on the same values.
    fn raw_within_reach(&self, h: f64) -> (usize, usize, usize) {
        let s = &self.setup;
        let p = &self.state.particles;
        let alive = &self.work.alive;
        let (f, mean, lengths, drag) = (self.ms().reach_factor, s.mean_velocity, s.lengths, s.drag);
        let cap = MAX_REACH_RADII * s.radius;
        let sigma = 2.0 * s.radius;
        let tvel = &self.state.tracers.vel;
        let turbulent = s.turbulence.is_some() && !tvel.is_empty();
        let kick = self.work.pending_kick.then_some(0.5 * s.dt);
        let m = p.len();
        let is_alive = |i: usize| self.work.dead == 0 || alive[i];
        // (Velocity, drag-acceleration bound) of each particle.
        let va: Vec<(Vector<D>, f64)> = (0..m)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| {
                let mut v = p.vel[i];
                if let Some(h2) = kick {
                    v += p.acc[i] * h2;
                }
                let mut u = Vector::<D>::zeros();
                u[0] = mean;
                if turbulent {
                    u += tvel[p.tracer[i] as usize];
                }
                (v, norm(&drag.accel(&u, &v)))
            })
            .collect();
        let mut flag: Vec<bool> = (0..m)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| is_alive(i) && forced(&p.pos[i], &va[i].0, va[i].1, h, f, mean, cap, &lengths))
            .collect();
        let boundary = flag.iter().filter(|&&b| b).count();
        if s.contact.is_some() {
            let forced_now = flag.clone();
            let mut grid = CellGrid::new(lengths, sigma + 2.0 * cap);
            grid.fill(&p.pos, (self.work.dead > 0).then_some(alive.as_slice()));
            let near = sigma + 2.0 * cap;
            grid.for_each_pair(|i, j| {
                let (i, j) = (i as usize, j as usize);
                let d = p.pos[i] - p.pos[j];
                let d2 = d.dot(&d);
                if d2 >= near * near {
                    return;
                }
                if d2 < sigma * sigma
                    || (!(forced_now[i] || forced_now[j])
                        && within_reach(
                            (&p.pos[i], &va[i].0, va[i].1),
                            (&p.pos[j], &va[j].0, va[j].1),
                            h,
                            f,
                            sigma,
                            cap,
                        ))
                {
                    flag[i] = true;
                    flag[j] = true;
                }
            });
        }
        let n = m - self.work.dead;
        (n, flag.iter().filter(|&&b| b).count(), boundary)
    }

    /// Steps 1-3 (at o = 0) of the module documentation.
    #[inline(never)]
    fn begin_coarse(&mut self) {
        let step = self.state.step;
        if let Some(p) = &self.setup.turbulence {
            if step.is_multiple_of(self.setup.sde_every) {
                self.state
                    .tracers
                    .step(p, self.setup.seed, self.setup.tracer_h());
                // (The fixed step's copy of the tracer velocities, which a
                // coarse step taken with the fixed step would read.)
                self.work.fluid_ok = false;
            }
        }
        // A coarse step that falls back to the fixed step is found first,
        // on the state as the fixed step leaves it (sorted by cell, with
        // removed particles and the owed half kick): the test's outcome does
        // not depend on the order, and sorting back to id order would make
        // the fixed step rebuild its list at every coarse step.
        let ms = self.ms().clone();
        let end0 = ms.next_sync(step).min(step + ms.coarse);
        let fall_back = |work: &mut Work<D>, n: usize, boundary: usize| {
            let st = &mut work.ms_stats;
            st.coarse_steps += 1;
            st.all_fine += 1;
            st.particles += n as u64;
            st.fine_at_start += n as u64;
            st.fine_for_boundary += boundary as u64;
            work.all_fine_until = Some(end0);
        };
        if end0 - step < MIN_LEVEL_STEPS {
            // Too short to split: the passes at its start and end would
            // cost more than the steps they could spare.
            let n = self.state.particles.len() - self.work.dead;
            fall_back(&mut self.work, n, 0);
            return;
        }
        // The test that every candidate must pass: over its finest
        // sub-level's step (the shortest candidate's own step, or what a
        // synchronised step leaves), the same horizon for all of them, at
        // most `ALL_FINE_FRACTION` may be within reach. Where it fails
        // (dense or fast flows, where every coarse step falls back) this
        // one pass is all the coarse step's start costs.
        let pre_steps = ms
            .levels
            .last()
            .copied()
            .unwrap_or(ms.coarse)
            .min(end0 - step);
        let h_pre = pre_steps as f64 * self.setup.dt;
        let (n, within, boundary) = self.raw_within_reach(h_pre);
        if within as f64 > ms.all_fine[0] * n as f64 {
            fall_back(&mut self.work, n, boundary);
            return;
        }
        // (Id order, velocities at the full step.)
        self.canonical();
        let s = &self.setup;
        let f = ms.reach_factor;
        let cap = MAX_REACH_RADII * s.radius;
        let sigma = 2.0 * s.radius;
        let mean = s.mean_velocity;
        let lengths = s.lengths;
        let contacts = s.contact.is_some();
        let n = self.state.particles.len();
        let tvel = &self.state.tracers.vel;
        let turbulent = s.turbulence.is_some() && !tvel.is_empty();
        let fluid: Vec<Vector<D>> = self
            .state
            .particles
            .tracer
            .par_iter()
            .with_min_len(4096)
            .map(|&t| {
                let mut u = Vector::<D>::zeros();
                u[0] = mean;
                if turbulent {
                    u += tvel[t as usize];
                }
                u
            })
            .collect();
        let p = &self.state.particles;
        let drag = s.drag;
        let acc_bound: Vec<f64> = (0..n)
            .into_par_iter()
            .with_min_len(4096)
            .map(|i| norm(&drag.accel(&fluid[i], &p.vel[i])))
            .collect();
        // The candidate coarse steps, longest first (see `coarse_candidates`):
        // each with its end, its sub-levels and its length.
        let mut cands: Vec<Candidate> = coarse_candidates(ms.coarse, &ms.levels)
            .into_iter()
            .map(|(m, mut levels)| {
                let end = ms.next_sync(step).min(step + m);
                levels.retain(|&l| l < end - step);
                let h = (end - step) as f64 * s.dt;
                Candidate { end, levels, h }
            })
            .collect();
        // (A synchronised step cuts the longer candidates to the same end,
        // and their sub-levels to those shorter than it: one test of each
        // end is enough.)
        cands.dedup_by(|b, a| a.end == b.end);
        debug_assert_eq!(cands[0].end, end0);
        // Forced onto the fine step over h: a reach beyond the cap, or a
        // side wall, the outlet or the inlet within reach.
        let forced_at = |h: f64| -> Vec<bool> {
            (0..n)
                .into_par_iter()
                .with_min_len(4096)
                .map(|i| {
                    forced(
                        &p.pos[i],
                        &p.vel[i],
                        acc_bound[i],
                        h,
                        f,
                        mean,
                        cap,
                        &lengths,
                    )
                })
                .collect()
        };
        let count = |v: &[bool]| v.iter().filter(|&&b| b).count();
        let mut grid = CellGrid::new(lengths, sigma + 2.0 * cap);
        grid.fill(&p.pos, None);
        let pre_forced = forced_at(h_pre);
        // The pairs within 2r + 2 caps (rho_ij <= 2 caps when neither is
        // forced), cell by cell with the half stencil of forward cells, so
        // that each pair is tested once; a pair with a forced particle is
        // the promotions' to watch, unless it touches now (a contact under
        // way puts both on dt: a free particle promoted at the next step
        // would miss its half kick of this step's contact force).
        let near = sigma + 2.0 * cap;
        let pair = |i: usize, j: usize| {
            let d = p.pos[i] - p.pos[j];
            let d2 = d.dot(&d);
            (d2 < near * near).then_some(d2 < sigma * sigma)
        };
        // Then each candidate over its whole step, in one pass.
        let forced: Vec<Vec<bool>> = cands
            .iter()
            .map(|c| {
                if c.h == h_pre {
                    pre_forced.clone()
                } else {
                    forced_at(c.h)
                }
            })
            .collect();
        let mut fine_flag = forced.clone();
        if contacts {
            grid.for_each_pair(|i, j| {
                let (i, j) = (i as usize, j as usize);
                let Some(touching) = pair(i, j) else { return };
                let (pi, pj) = (
                    (&p.pos[i], &p.vel[i], acc_bound[i]),
                    (&p.pos[j], &p.vel[j], acc_bound[j]),
                );
                for (k, c) in cands.iter().enumerate() {
                    let fk = &forced[k];
                    if touching || (!(fk[i] || fk[j]) && within_reach(pi, pj, c.h, f, sigma, cap)) {
                        fine_flag[k][i] = true;
                        fine_flag[k][j] = true;
                    }
                }
            });
        }
        // The longest candidate that splits well: few enough within reach
        // at its start (with sub-levels: not most of them, as they would
        // not leave few enough on dt; without, at most `ALL_FINE_FRACTION`),
        // the first test passed; or, with none, the longest taken with the
        // fixed step.
        let chosen = cands.iter().enumerate().position(|(k, c)| {
            let top = if c.levels.is_empty() {
                ms.all_fine[0]
            } else {
                ms.all_fine[1]
            };
            count(&fine_flag[k]) as f64 <= top * n as f64
        });
        let all_fine = |work: &mut Work<D>, k: usize, end: u64| {
            let st = &mut work.ms_stats;
            st.coarse_steps += 1;
            st.all_fine += 1;
            st.particles += n as u64;
            st.fine_at_start += n as u64;
            st.fine_for_boundary += count(&forced[k]) as u64;
            work.all_fine_until = Some(end);
        };
        let Some(k) = chosen else {
            all_fine(&mut self.work, 0, cands[0].end);
            return;
        };
        if k > 0 {
            self.work.ms_stats.shortened += 1;
        }
        let Candidate { end, levels, .. } = cands[k].clone();
        let fine_flag = std::mem::take(&mut fine_flag[k]);
        let boundary = count(&forced[k]) as u64;
        let list = FineList::new(lengths, sigma, cap, mean);
        let mut c = Coarse {
            start: step,
            end,
            slot: vec![FREE; n],
            fluid,
            acc_bound,
            grid,
            fine: Fine::default(),
            depth: Vec::new(),
            origin: Vec::new(),
            since: Vec::new(),
            origin_acc: Vec::new(),
            active: Vec::new(),
            dense: Dense::default(),
            dslot: Vec::new(),
            sleepers: vec![Vec::new(); levels.len()],
            levels,
            list,
            pairs: Vec::new(),
            pairs_dirty: true,
            anchor: Vec::new(),
            near_free: Vec::new(),
            guard: Vec::new(),
            removed: 0,
            sums: Vec::new(),
            touched: Vec::new(),
            flag: Vec::new(),
            forced: Vec::new(),
        };
        // In cell order (the grid's), so that the compact particles near
        // each other in space are near each other in memory: the steps on
        // dt and the classifications walk neighbours, and the compact set
        // is far larger than the cache. (Nothing depends on the order: the
        // forces are summed in fixed point, every other choice is by id or
        // main index.)
        let order = std::mem::take(&mut c.grid.items);
        for &i in &order {
            let i = i as usize;
            if fine_flag[i] {
                c.slot[i] = c.fine.main.len() as u32;
                c.push(p, i, i as u32, c.fluid[i]);
                c.active.push(c.slot[i]);
            }
        }
        c.grid.items = order;
        c.list.rebuild(&c.fine.p.pos, &c.fine.alive, 0.0, sigma);
        for k in 0..c.fine.main.len() {
            let x = c.fine.p.pos[k];
            c.anchor.push(x);
            c.near_free.push(Vec::new());
            c.find_free_near(k, x, sigma + 4.0 * cap, &p.pos);
        }
        if !c.levels.is_empty() {
            self.classify_levels(&mut c, 0);
            if c.active.len() as f64 > ms.all_fine[0] * n as f64 {
                all_fine(&mut self.work, k, end);
                return;
            }
        } else {
            c.gather_all();
        }
        let st = &mut self.work.ms_stats;
        st.coarse_steps += 1;
        st.particles += n as u64;
        st.fine_at_start += c.fine.main.len() as u64;
        st.fine_for_boundary += boundary;
        self.work.coarse = Some(c);
    }

    /// At offset `o` (DEM steps) into the coarse step, a multiple of some
    /// sub-level's step: wakes the compact particles asleep at that level
    /// or a finer one, and classifies them with the particles on dt, level
    /// by level from the coarsest due: a particle clear of every other one
    /// for the level's step (the coarse step's bound, against the particles
    /// awake, those asleep at coarser levels and the free ones) falls
    /// asleep at that level; the others go on to the next level, and those
    /// left after the finest take dt.
    #[inline(never)]
    fn classify_levels(&mut self, c: &mut Coarse<D>, o: u64) {
        let ms = self.ms();
        let levels = c.levels.clone();
        let f = ms.reach_factor;
        let s = &self.setup;
        let Some(first) = levels.iter().position(|&m| o.is_multiple_of(m)) else {
            return;
        };
        let (dt, drag, mean, lengths) = (s.dt, s.drag, s.mean_velocity, s.lengths);
        let cap = MAX_REACH_RADII * s.radius;
        let sigma = 2.0 * s.radius;
        let contacts = s.contact.is_some();
        let t = o as f64 * dt;
        let total = c.end - c.start;
        let start_pos = &self.state.particles.pos;
        // Wake the sleepers due: those of this level and the finer ones.
        let m = c.fine.main.len();
        c.scatter();
        let mut awake: Vec<u32> = std::mem::take(&mut c.active);
        awake.retain(|&k| c.fine.alive[k as usize]);
        for l in first..levels.len() {
            let list = std::mem::take(&mut c.sleepers[l]);
            for &k in &list {
                let k = k as usize;
                if c.fine.alive[k] && c.depth[k] as usize == l + 1 {
                    c.wake(k, t, &drag);
                    awake.push(k as u32);
                }
            }
            c.sleepers[l] = list;
            c.sleepers[l].clear();
        }
        awake.sort_unstable();
        for &k in &awake {
            let k = k as usize;
            let x = c.fine.p.pos[k];
            c.list.check(k, &x, t);
        }
        if c.list.must_rebuild() {
            c.rebuild_list(t, &drag, sigma);
        }
        for &k in &awake {
            c.anchor_at(k as usize, t, mean, sigma + 4.0 * cap, cap, start_pos);
        }
        // (Grown only; the entries of the particles awake are set below.)
        if c.flag.len() < m {
            c.flag.resize(m, false);
            c.forced.resize(m, false);
        }
        let mut classified = 0u64;
        for (l, &steps) in levels.iter().enumerate().skip(first) {
            let h = steps.min(total - o) as f64 * dt;
            classified += awake.len() as u64;
            for &k in &awake {
                let k = k as usize;
                let (x, v) = (&c.fine.p.pos[k], &c.fine.p.vel[k]);
                let a = norm(&drag.accel(&c.fine.fluid[k], v));
                let fo = forced(x, v, a, h, f, mean, cap, &lengths);
                c.forced[k] = fo;
                c.flag[k] = fo;
            }
            if contacts {
                for &k in &awake {
                    let k = k as usize;
                    if c.forced[k] {
                        // (Its contacts under way keep the partners on dt;
                        // see begin_coarse.)
                        for &j in &c.list.adj[k] {
                            let j = j as usize;
                            if c.fine.alive[j] && c.depth[j] == ACTIVE && !c.forced[j] {
                                let d = c.fine.p.pos[k] - c.fine.p.pos[j];
                                if d.dot(&d) < sigma * sigma {
                                    c.flag[j] = true;
                                }
                            }
                        }
                        continue;
                    }
                    let fl = &c.fine.fluid;
                    let (xk, vk) = (c.fine.p.pos[k], c.fine.p.vel[k]);
                    let me = (&xk, &vk, norm(&drag.accel(&fl[k], &vk)));
                    let mut hit = false;
                    for &j in &c.list.adj[k] {
                        let j = j as usize;
                        if !c.fine.alive[j] {
                            continue;
                        }
                        if c.depth[j] == ACTIVE {
                            // (Awake: each pair once, from its lower index.)
                            if j < k || c.forced[j] {
                                continue;
                            }
                            let (xj, vj) = (&c.fine.p.pos[j], &c.fine.p.vel[j]);
                            let other = (xj, vj, norm(&drag.accel(&fl[j], vj)));
                            if within_reach(me, other, h, f, sigma, cap) {
                                hit = true;
                                c.flag[j] = true;
                            }
                        } else if !hit && !c.surely_beyond(j, &xk, t, sigma + 2.0 * cap) {
                            let (xj, vj) = c.at(j, t, &drag);
                            let other = (&xj, &vj, norm(&drag.accel(&fl[j], &vj)));
                            hit = within_reach(me, other, h, f, sigma, cap);
                        }
                    }
                    if !hit {
                        let p = &self.state.particles;
                        for &j in &c.near_free[k] {
                            let j = j as usize;
                            if c.slot[j] != FREE
                                || c.free_surely_beyond(p, j, &xk, t, sigma + 2.0 * cap)
                            {
                                continue;
                            }
                            let u = &c.fluid[j];
                            let (xj, vj) = free_flight(&drag, u, &p.pos[j], &p.vel[j], t);
                            let other = (&xj, &vj, norm(&drag.accel(u, &vj)));
                            if within_reach(me, other, h, f, sigma, cap) {
                                hit = true;
                                break;
                            }
                        }
                    }
                    if hit {
                        c.flag[k] = true;
                    }
                }
            }
            let level = l as u8 + 1;
            awake.retain(|&k| {
                let k = k as usize;
                if c.flag[k] {
                    return true;
                }
                c.sleep(k, level, t, cap, &drag);
                c.sleepers[l].push(k as u32);
                false
            });
        }
        if c.list.must_rebuild() {
            c.rebuild_list(t, &drag, sigma);
        }
        for &k in &awake {
            c.guard[k as usize] = Guard::none();
        }
        c.active = awake;
        c.gather_all();
        self.work.ms_stats.classified += classified;
    }

    /// Step 4 of the module documentation, for the step `self.state.step`.
    fn fine_step(&mut self) -> Result<(), SimError> {
        let mut c = self.work.coarse.take().expect("a coarse step is open");
        let r = self.fine_step_in(&mut c);
        self.work.coarse = Some(c);
        r
    }

    #[inline(never)]
    fn fine_step_in(&mut self, c: &mut Coarse<D>) -> Result<(), SimError> {
        let s = &self.setup;
        let step = self.state.step;
        let (dt, half) = (s.dt, 0.5 * s.dt);
        let t = (step + 1 - c.start) as f64 * dt;
        let lengths = s.lengths;
        let seed = s.seed;
        let pool = self.state.tracers.len() as u64;
        let tvel = &self.state.tracers.vel;
        let mean = s.mean_velocity;
        let drag = s.drag;
        let cap = MAX_REACH_RADII * s.radius;
        let sigma = 2.0 * s.radius;
        // 4a. half kick, drift, side walls, outflow.
        let fine = &mut c.fine;
        let dn = &mut c.dense;
        let mut walls = 0u64;
        let mut removed = 0u64;
        let mut bad: Option<(u64, &'static str)> = None;
        debug_assert_eq!(dn.pos.len(), c.active.len());
        for (sl, &k) in c.active.iter().enumerate() {
            let k = k as usize;
            if !dn.alive[sl] {
                continue;
            }
            let (x, v, a) = (&mut dn.pos[sl], &mut dn.vel[sl], &dn.acc[sl]);
            *v += *a * half;
            *x += *v * dt;
            let hit = super::integrate::reflect(x, v, &lengths);
            let id = dn.id[sl];
            if hit || !x.iter().sum::<f64>().is_finite() {
                if let Some(kind) = super::integrate::escaped(x, v, &lengths) {
                    if bad.is_none_or(|(b, _)| id < b) {
                        bad = Some((id, kind.what()));
                    }
                    continue;
                }
            }
            if hit {
                walls += 1;
                fine.p.reflections[k] = fine.p.reflections[k].saturating_add(1);
                if pool > 0 {
                    let mut r = Stream::new(seed, Purpose::WallTracer, id, step);
                    let tr = r.below(pool) as u32;
                    fine.p.tracer[k] = tr;
                    let mut u = tvel[tr as usize];
                    u[0] += mean;
                    fine.fluid[k] = u;
                    dn.fluid[sl] = u;
                }
            }
            if x[0] > lengths[0] || x[0] < 0.0 {
                fine.alive[k] = false;
                dn.alive[sl] = false;
                x[0] = f64::INFINITY;
                fine.p.pos[k] = *x;
                removed += 1;
            }
        }
        if let Some((id, what)) = bad {
            return Err(SimError::BlowUp {
                step,
                id,
                what: what.into(),
            });
        }
        self.state.counters.wall_hits += walls;
        self.state.counters.removed += removed;
        c.removed += removed as usize;
        let contacts = s.contact.is_some();
        if contacts {
            for (sl, &k) in c.active.iter().enumerate() {
                if c.dense.alive[sl] {
                    c.list.check(k as usize, &c.dense.pos[sl], t);
                }
            }
            if c.list.must_rebuild() {
                c.rebuild_list(t, &drag, sigma);
            }
        }
        // 4b. promotions: free particles and compact particles asleep that
        // overlap a particle on dt.
        if contacts {
            let p = &self.state.particles;
            let mut promote: Vec<u32> = Vec::new();
            let mut wake: Vec<u32> = Vec::new();
            for a in 0..c.active.len() {
                let k = c.active[a] as usize;
                if !c.dense.alive[a] {
                    continue;
                }
                c.anchor_at(k, t, mean, sigma + 4.0 * cap, cap, &p.pos);
                let xi = c.dense.pos[a];
                let mut q = xi;
                q[0] -= mean * t;
                let g = &c.guard[k];
                let tau = t - g.t;
                if norm(&(q - g.q)) + g.w * tau + 0.5 * g.a * tau * tau < g.gap {
                    continue;
                }
                // A full look: overlaps, and the guard for the next steps.
                // A neighbour surely clear by its straight-line prediction
                // (within a tau^2 / 2 of it) counts with that lower bound of
                // its distance and an upper bound of its speed, |v0 - <u_s>|
                // + a tau; only a close one takes the free-flight formula.
                let (mut gap, mut w, mut am) = (f64::INFINITY, 0.0f64, 0.0f64);
                let mut look = |x0: &Vector<D>,
                                v0: &Vector<D>,
                                a0: f64,
                                tau: f64,
                                exact: &dyn Fn() -> (Vector<D>, Vector<D>)|
                 -> bool {
                    let lb = norm(&(xi - (x0 + v0 * tau))) - 0.5 * a0 * tau * tau;
                    am = am.max(a0);
                    if lb >= sigma {
                        let mut rel = *v0;
                        rel[0] -= mean;
                        gap = gap.min(lb - sigma);
                        w = w.max(norm(&rel) + a0 * tau);
                        return false;
                    }
                    let (xj, vj) = exact();
                    let d = norm(&(xi - xj));
                    if d < sigma {
                        return true;
                    }
                    let mut rel = vj;
                    rel[0] -= mean;
                    gap = gap.min(d - sigma);
                    w = w.max(norm(&rel));
                    false
                };
                for &j in &c.near_free[k] {
                    let ju = j as usize;
                    if c.slot[ju] != FREE {
                        continue;
                    }
                    let (x0, v0, u) = (&p.pos[ju], &p.vel[ju], &c.fluid[ju]);
                    if look(x0, v0, c.acc_bound[ju], t, &|| {
                        free_flight(&drag, u, x0, v0, t)
                    }) {
                        promote.push(j);
                    }
                }
                for &j in &c.list.adj[k] {
                    let ju = j as usize;
                    if !c.fine.alive[ju] || c.depth[ju] == ACTIVE {
                        continue;
                    }
                    let [x0, v0] = &c.origin[ju];
                    let tau = t - c.since[ju];
                    let cc = &*c;
                    if look(x0, v0, c.origin_acc[ju], tau, &|| cc.at(ju, t, &drag)) {
                        wake.push(j);
                    }
                }
                // (Shrunk by a hair, for the rounding of the test.)
                c.guard[k] = Guard {
                    q,
                    t,
                    gap: gap - 1e-9 * sigma,
                    w: w * (1.0 + 1e-9),
                    a: am * (1.0 + 1e-9),
                };
            }
            wake.sort_unstable();
            wake.dedup();
            for j in wake {
                let ju = j as usize;
                let (x, _) = c.at(ju, t, &drag);
                // The velocity the force pass reads is the half-step one.
                let (_, vh) = c.at(ju, t - half, &drag);
                c.fine.p.pos[ju] = x;
                c.fine.p.vel[ju] = vh;
                c.depth[ju] = ACTIVE;
                c.active.push(j);
                c.gather(ju);
                let mut q = x;
                q[0] -= mean * t;
                c.anchor[ju] = q;
                c.find_free_near(ju, q, sigma + 4.0 * cap, &p.pos);
                c.guard[ju] = Guard::none();
                c.pair_up(ju);
                self.work.ms_stats.woken += 1;
            }
            promote.sort_unstable();
            promote.dedup();
            for j in promote {
                let ju = j as usize;
                let u = c.fluid[ju];
                let (x, _) = free_flight(&drag, &u, &p.pos[ju], &p.vel[ju], t);
                let (_, vh) = free_flight(&drag, &u, &p.pos[ju], &p.vel[ju], t - half);
                let k = c.push(p, ju, j, u);
                c.slot[ju] = k as u32;
                c.fine.p.pos[k] = x;
                c.fine.p.vel[k] = vh;
                c.joined(k, t, mean, sigma, cap, &p.pos);
                self.work.ms_stats.promoted += 1;
            }
        }
        // 4c. inflow.
        self.ms_inflow(c, t);
        // 4d. forces among the particles on dt, and drag; 4e. kick.
        let s = &self.setup;
        let m = c.active.len();
        // (Grown only: the entries are reset after their kick.)
        if c.sums.len() < m {
            c.sums.resize(m, FixedForce::default());
            c.touched.resize(m, false);
        }
        let mut total = super::forces::ContactStats::default();
        if let Some(law) = s.contact {
            let dn = &c.dense;
            let (pos, vel, ids, alive) = (&dn.pos, &dn.vel, &dn.id, &dn.alive);
            let s2 = law.sigma * law.sigma;
            if c.pairs_dirty {
                c.pairs.clear();
                for (sa, &a) in c.active.iter().enumerate() {
                    let a = a as usize;
                    if !alive[sa] {
                        continue;
                    }
                    for &b in &c.list.adj[a] {
                        let b = b as usize;
                        if b > a && c.fine.alive[b] && c.depth[b] == ACTIVE {
                            c.pairs.push([sa as u32, c.dslot[b]]);
                        }
                    }
                }
                c.pairs_dirty = false;
            }
            for &[a, b] in &c.pairs {
                let (a, b) = (a as usize, b as usize);
                if !(alive[a] && alive[b]) {
                    continue;
                }
                let d = pos[a] - pos[b];
                if d.dot(&d) >= s2 {
                    continue;
                }
                let sign = if ids[a] < ids[b] { 1.0 } else { -1.0 };
                let Some(pf) = law.pair(&pos[a], &pos[b], &vel[a], &vel[b], sign) else {
                    continue;
                };
                c.sums[a].add(&pf.f);
                c.sums[b].add(&-pf.f);
                c.touched[a] = true;
                c.touched[b] = true;
                total.pair(pf.overlap);
            }
        }
        let inv_m = 1.0 / s.mass;
        let mut alive_n = 0u64;
        let dn = &mut c.dense;
        for k in 0..m {
            if !dn.alive[k] {
                continue;
            }
            alive_n += 1;
            let mut a = drag.accel(&dn.fluid[k], &dn.vel[k]);
            if c.touched[k] {
                a += c.sums[k].value() * inv_m;
                c.sums[k] = FixedForce::default();
                c.touched[k] = false;
            }
            dn.acc[k] = a;
            dn.vel[k] += a * half;
        }
        total.add_to(&mut self.state.counters);
        self.work.ms_stats.fine_particle_steps += alive_n;
        Ok(())
    }

    /// The inflow of one fine step: the fixed step's rule (rate, streams,
    /// positions and the no-overlap test against every particle at this
    /// step), with free particles and compact particles asleep seen at
    /// their free-flight positions.
    fn ms_inflow(&mut self, c: &mut Coarse<D>, t: f64) {
        let s = &self.setup;
        let per = s.inflow_per_step;
        if per <= 0.0 {
            return;
        }
        let (seed, r, dt, u) = (s.seed, s.radius, s.dt, s.mean_velocity);
        let lengths = s.lengths;
        let contacts = s.contact.is_some();
        let pool = s.pool_size.min(self.state.tracers.len());
        let drag = s.drag;
        let cap = MAX_REACH_RADII * r;
        self.state.inflow_debt += per;
        while self.state.inflow_debt >= 1.0 {
            let (step, id) = (self.state.step, self.state.next_id);
            let mut rs = Stream::new(seed, Purpose::Insert, id, step);
            let mut placed = None;
            let lim = 4.0 * r * r;
            for _ in 0..super::boundary::INSERT_TRIES {
                let mut x = Vector::<D>::zeros();
                x[0] = r + u * dt * rs.uniform();
                for d in 1..D {
                    x[d] = rs.range(0.0, lengths[d]);
                }
                let blocked = contacts && {
                    let p = &self.state.particles;
                    let mut b = false;
                    let mut q = x;
                    q[0] -= u * t;
                    c.grid.for_each_near(&q, |j| {
                        let j = j as usize;
                        if b || c.slot[j] != FREE {
                            return;
                        }
                        if c.free_surely_beyond(p, j, &x, t, 2.0 * r) {
                            return;
                        }
                        let (xj, _) = free_flight(&drag, &c.fluid[j], &p.pos[j], &p.vel[j], t);
                        let d = x - xj;
                        b = d.dot(&d) < lim;
                    });
                    // (References lie within 2 caps of the positions, and
                    // the cells are 2r + 6 caps wide.)
                    let cc = &*c;
                    cc.list.for_each_near(&x, t, |k| {
                        let k = k as usize;
                        if b || !cc.fine.alive[k] {
                            return;
                        }
                        let (xk, _) = cc.at(k, t, &drag);
                        let d = x - xk;
                        b = d.dot(&d) < lim;
                    });
                    b
                };
                if !blocked {
                    placed = Some(x);
                    break;
                }
            }
            match placed {
                Some(x) => {
                    let mut v = Vector::<D>::zeros();
                    v[0] = u;
                    let tracer = super::boundary::tracer_for(seed, id, pool);
                    let mut one = Particles::default();
                    one.push(
                        id,
                        super::boundary::species_of(x[1], lengths[1]),
                        tracer,
                        x,
                        v,
                        step + 1,
                    );
                    let fl = self.fluid_of(tracer);
                    let k = c.push(&one, 0, FREE, fl);
                    c.joined(k, t, u, 2.0 * r, cap, &self.state.particles.pos);
                    let st = &mut self.state;
                    st.next_id += 1;
                    st.counters.inserted += 1;
                    st.inflow_debt -= 1.0;
                }
                None => {
                    self.state.counters.insert_failures += 1;
                    break;
                }
            }
        }
    }

    /// Step 5 of the module documentation.
    #[inline(never)]
    fn end_coarse(&mut self) {
        let mut c = self.work.coarse.take().expect("a coarse step is open");
        c.scatter();
        let h = (c.end - c.start) as f64 * self.setup.dt;
        let drag = self.setup.drag;
        for k in 0..c.fine.main.len() {
            if c.fine.alive[k] && c.depth[k] != ACTIVE {
                c.wake(k, h, &drag);
            }
        }
        let p = &mut self.state.particles;
        let (slot, fluid) = (&c.slot, &c.fluid);
        p.pos
            .par_iter_mut()
            .zip(p.vel.par_iter_mut())
            .zip(p.acc.par_iter_mut())
            .enumerate()
            .with_min_len(4096)
            .for_each(|(i, ((x, v), a))| {
                if slot[i] == FREE {
                    let (xe, ve) = free_flight(&drag, &fluid[i], x, v, h);
                    *x = xe;
                    *v = ve;
                    *a = drag.accel(&fluid[i], &ve);
                }
            });
        c.fine.write_back(p);
        let n = p.len();
        self.work.alive.clear();
        self.work.alive.resize(n, true);
        self.work.dead = 0;
        self.work.valid = false;
        self.work.fluid_ok = false;
    }

    /// The state at the current step while a coarse step is open: each free
    /// particle, and each compact particle asleep, at its free-flight
    /// position and velocity (and the drag there as its acceleration), the
    /// particles on dt as they are, in id order, without the removed ones.
    /// What `end_coarse` would give if the coarse step ended here; the run
    /// itself is not changed.
    pub(super) fn synchronised_view(&self) -> Option<State<D>> {
        let c = self.work.coarse.as_ref()?;
        let t = (self.state.step - c.start) as f64 * self.setup.dt;
        let drag = self.setup.drag;
        let mut st = State {
            step: self.state.step,
            particles: self.state.particles.clone(),
            tracers: self.state.tracers.clone(),
            inflow_debt: self.state.inflow_debt,
            next_id: self.state.next_id,
            counters: self.state.counters.clone(),
        };
        let p = &mut st.particles;
        for i in 0..p.len() {
            if c.slot[i] == FREE {
                let (x, v) = free_flight(&drag, &c.fluid[i], &p.pos[i], &p.vel[i], t);
                p.pos[i] = x;
                p.vel[i] = v;
                p.acc[i] = drag.accel(&c.fluid[i], &v);
            }
        }
        c.woken_at(t, &drag).write_back(p);
        Some(st)
    }

    /// Calls `f(species, position)` for every particle in the box at the
    /// current step while a coarse step is open (free particles and those
    /// asleep at their free-flight positions); whether a coarse step was
    /// open.
    pub(super) fn for_each_alive_in_coarse(&self, f: &mut dyn FnMut(u8, &Vector<D>)) -> bool {
        let Some(c) = self.work.coarse.as_ref() else {
            return false;
        };
        let t = (self.state.step - c.start) as f64 * self.setup.dt;
        let drag = self.setup.drag;
        let p = &self.state.particles;
        for i in 0..p.len() {
            if c.slot[i] == FREE {
                let (x, _) = free_flight(&drag, &c.fluid[i], &p.pos[i], &p.vel[i], t);
                f(p.species[i], &x);
            }
        }
        let fine = &c.fine;
        for k in 0..fine.main.len() {
            if fine.alive[k] {
                f(fine.p.species[k], &c.at(k, t, &drag).0);
            }
        }
        true
    }

    /// Particles in the box while a coarse step is open.
    pub(super) fn coarse_particle_count(&self) -> Option<usize> {
        let c = self.work.coarse.as_ref()?;
        let inserted = c.fine.main.iter().filter(|&&m| m == FREE).count();
        Some(self.state.particles.len() + inserted - c.removed)
    }

    /// For tests: every pair that overlaps at the current step with a free
    /// or sleeping member (the bound promises none), by testing all pairs;
    /// and every touching pair on dt missing from the neighbour list.
    #[cfg(test)]
    pub(super) fn overlaps_with_a_free_particle(&self) -> usize {
        let Some(c) = self.work.coarse.as_ref() else {
            return 0;
        };
        let t = (self.state.step - c.start) as f64 * self.setup.dt;
        let drag = self.setup.drag;
        let p = &self.state.particles;
        let sigma = 2.0 * self.setup.radius;
        let mut pts: Vec<(Vector<D>, bool)> = Vec::new();
        for i in 0..p.len() {
            if c.slot[i] == FREE {
                let (x, _) = free_flight(&drag, &c.fluid[i], &p.pos[i], &p.vel[i], t);
                pts.push((x, true));
            }
        }
        for k in 0..c.fine.main.len() {
            if c.fine.alive[k] {
                pts.push((c.at(k, t, &drag).0, c.depth[k] != ACTIVE));
            }
        }
        let mut bad = 0;
        for a in 0..pts.len() {
            for b in a + 1..pts.len() {
                if (pts[a].1 || pts[b].1) && (pts[a].0 - pts[b].0).norm() < sigma {
                    bad += 1;
                }
            }
        }
        let f = &c.fine;
        for a in 0..f.main.len() {
            for b in a + 1..f.main.len() {
                if f.alive[a]
                    && f.alive[b]
                    && c.depth[a] == ACTIVE
                    && c.depth[b] == ACTIVE
                    && (c.own(a).0 - c.own(b).0).norm() < sigma
                    && !c.list.adj[a].contains(&(b as u32))
                {
                    bad += 1;
                }
            }
        }
        bad
    }
}

/// Whether a free flight from `x0` with velocity `v0` and drag acceleration
/// at most `a` is surely at least `dist` from `x` after `tau`: it is within
/// `a tau^2 / 2` of `x0 + v0 tau`.
#[inline]
fn beyond<const D: usize>(
    x: &Vector<D>,
    x0: &Vector<D>,
    v0: &Vector<D>,
    a: f64,
    tau: f64,
    dist: f64,
) -> bool {
    let d = x - (x0 + v0 * tau);
    let lim = dist + 0.5 * a * tau * tau;
    d.dot(&d) >= lim * lim
}

/// Whether a particle at `x` with velocity `v` and drag-acceleration bound
/// `a` must take a shorter step than `h`: its reach (relative to the mean
/// flow) beyond the cap, or a side wall, the outlet or the inlet within its
/// displacement bound.
#[allow(clippy::too_many_arguments)]
#[inline]
fn forced<const D: usize>(
    x: &Vector<D>,
    v: &Vector<D>,
    a: f64,
    h: f64,
    f: f64,
    mean: f64,
    cap: f64,
    lengths: &[f64; D],
) -> bool {
    let curve = 0.5 * a * h * h;
    let mut rel = *v;
    rel[0] -= mean;
    let reach = f * (norm(&rel) * h + curve);
    let mut near = reach > cap;
    // Along each axis the path stays between x_d + min(0, v_d h) - a h^2/2
    // and x_d + max(0, v_d h) + a h^2/2 (the straight line x + v t with
    // t in [0, h], and the drag's bend): the walls and the outlet need only
    // the velocity across them, not the mean flow along the channel.
    for d in 0..D {
        let lo = f * ((v[d] * h).min(0.0) - curve);
        let hi = f * ((v[d] * h).max(0.0) + curve);
        near |= x[d] + lo < 0.0 || x[d] + hi > lengths[d];
    }
    near
}

/// Whether two particles (position, velocity, drag-acceleration bound),
/// neither forced, could touch within `h`: the bound of the module
/// documentation, after a first test against 2r + 2 caps (two reaches of
/// at most a cap each).
#[inline]
fn within_reach<const D: usize>(
    i: (&Vector<D>, &Vector<D>, f64),
    j: (&Vector<D>, &Vector<D>, f64),
    h: f64,
    f: f64,
    sigma: f64,
    cap: f64,
) -> bool {
    let d = i.0 - j.0;
    let d2 = d.dot(&d);
    let near = sigma + 2.0 * cap;
    if d2 >= near * near {
        return false;
    }
    let rho = f * (norm(&(i.1 - j.1)) * h + 0.5 * (i.2 + j.2) * h * h);
    let reach = sigma + rho;
    d2 < reach * reach
}

#[cfg(test)]
mod tests {
    //! The multistep integrator against the closed form, the fixed step and
    //! its own promises (no missed contact, the same bits for any thread
    //! count and across a resume).
    use super::*;
    use crate::config::RunConfig;
    use crate::rng::{Purpose, Stream};

    fn config(preset: &str, set: &[&str]) -> RunConfig {
        let mut all: Vec<String> = vec!["numerics.integrator=\"multistep\"".into()];
        all.extend(set.iter().map(|s| s.to_string()));
        RunConfig::preset(preset, &all).unwrap()
    }

    /// Integrates dv/dt = beta |u - v| (u - v) with many small RK4 steps.
    fn rk4_quadratic(beta: f64, u: [f64; 2], x: [f64; 2], v: [f64; 2], t: f64) -> [f64; 4] {
        let f = |s: [f64; 4]| -> [f64; 4] {
            let (wx, wy) = (u[0] - s[2], u[1] - s[3]);
            let m = (wx * wx + wy * wy).sqrt();
            [s[2], s[3], beta * m * wx, beta * m * wy]
        };
        let n = 200_000;
        let h = t / n as f64;
        let mut s = [x[0], x[1], v[0], v[1]];
        let add = |a: [f64; 4], b: [f64; 4], k: f64| -> [f64; 4] {
            [
                a[0] + k * b[0],
                a[1] + k * b[1],
                a[2] + k * b[2],
                a[3] + k * b[3],
            ]
        };
        for _ in 0..n {
            let k1 = f(s);
            let k2 = f(add(s, k1, h / 2.0));
            let k3 = f(add(s, k2, h / 2.0));
            let k4 = f(add(s, k3, h));
            for d in 0..4 {
                s[d] += h / 6.0 * (k1[d] + 2.0 * k2[d] + 2.0 * k3[d] + k4[d]);
            }
        }
        s
    }

    #[test]
    fn the_closed_form_solves_the_drag_equations() {
        let (u, x, v) = ([0.3, -0.1], [1e-3, 2e-4], [0.05, 0.2]);
        let (uu, xx, vv) = (
            Vector::<2>::from(u),
            Vector::<2>::from(x),
            Vector::<2>::from(v),
        );
        // Quadratic drag at three response times (beta |w0| t = 0.01 .. 10).
        let beta = 50.0;
        for t in [4e-4, 4e-3, 0.4] {
            let want = rk4_quadratic(beta, u, x, v, t);
            let (xe, ve) = free_flight(&Drag::Quadratic { beta }, &uu, &xx, &vv, t);
            for d in 0..2 {
                assert!(
                    (xe[d] - want[d]).abs() < 1e-12,
                    "t {t}: x {xe:?} vs {want:?}"
                );
                assert!(
                    (ve[d] - want[2 + d]).abs() < 1e-10,
                    "t {t}: v {ve:?} vs {want:?}"
                );
            }
        }
        // Stokes: w = w0 e^{-t/tau}, x = x0 + u t + w0 tau (1 - e^{-t/tau}).
        let tau = 2e-3;
        let t = 3e-3;
        let (xe, ve) = free_flight(&Drag::Stokes { inv_tau: 1.0 / tau }, &uu, &xx, &vv, t);
        for d in 0..2 {
            let w0 = v[d] - u[d];
            let want_v = u[d] + w0 * (-t / tau).exp();
            let want_x = x[d] + u[d] * t + w0 * tau * (1.0 - (-t / tau).exp());
            assert!((ve[d] - want_v).abs() < 1e-15 && (xe[d] - want_x).abs() < 1e-15);
        }
        // No drag: a straight line.
        let (xe, ve) = free_flight(&Drag::None, &uu, &xx, &vv, 0.5);
        assert_eq!((xe, ve), (xx + vv * 0.5, vv));
    }

    /// A lone particle flies freely through whole coarse steps, and its state
    /// at each synchronised step is the closed form from the last one.
    #[test]
    fn a_free_particle_follows_the_closed_form() {
        // (A coarse step short enough that the particle's reach stays
        // within the cap: it flies freely through whole coarse steps.)
        let cfg = config(
            "quick-2d",
            &[
                "particles.initial=\"empty\"",
                "physics.inflow=false",
                "numerics.coarse_steps=128",
            ],
        );
        let setup = Setup::<2>::new(&cfg);
        let mut sim = Simulation::<2>::with_setup(&cfg, setup).unwrap();
        let mut st = sim.state().clone();
        st.particles.push(
            0,
            1,
            7,
            Vector::<2>::from([2e-4, 2.5e-4]),
            Vector::<2>::from([0.3 * sim.setup.mean_velocity, 0.01]),
            0,
        );
        let mut sim = Simulation::from_state(sim.setup.clone(), st);
        sim.initialize_forces();
        let m = sim.setup.multistep.clone().unwrap();
        let mut flights = 0;
        for _ in 0..20 {
            let b = sim.step_index();
            let e = m.next_sync(b);
            let before = sim.state().clone();
            let fine_before = sim.work.ms_stats.fine_at_start;
            sim.step().unwrap();
            // (The fluid velocity after the tracer update that may begin the coarse step.)
            let u = sim
                .work
                .coarse
                .as_ref()
                .map_or_else(|| sim.fluid_of(before.particles.tracer[0]), |c| c.fluid[0]);
            let p = &before.particles;
            let (x, v) = free_flight(
                &sim.setup.drag,
                &u,
                &p.pos[0],
                &p.vel[0],
                (e - b) as f64 * sim.setup.dt,
            );
            while sim.step_index() < e {
                sim.step().unwrap();
            }
            let free = sim.work.ms_stats.fine_at_start == fine_before;
            let after = sim.state();
            assert_eq!(after.particles.len(), 1);
            if free {
                assert_eq!(after.particles.pos[0], x, "coarse step {b}..{e}");
                assert_eq!(after.particles.vel[0], v, "coarse step {b}..{e}");
                flights += 1;
            }
        }
        assert!(
            flights >= 19,
            "the particle flew freely in {flights} coarse steps of 20"
        );
    }

    /// Two particles approaching head-on: contact time and restitution as
    /// with the fixed step.
    #[test]
    fn a_head_on_collision_takes_the_fixed_steps_contact_time_and_restitution() {
        let run = |integrator: &str| -> (u64, f64, u64) {
            let cfg = RunConfig::preset(
                "quick-2d",
                &[
                    format!("numerics.integrator=\"{integrator}\""),
                    "particles.initial=\"empty\"".into(),
                    "physics.inflow=false".into(),
                    "physics.drag=\"none\"".into(),
                    "turbulence.enabled=false".into(),
                ],
            )
            .unwrap();
            let sim = Simulation::<2>::new(&cfg).unwrap();
            let mut st = sim.into_state();
            let r = cfg.material.radius;
            let u = 0.05;
            st.particles.push(
                0,
                1,
                0,
                Vector::<2>::from([5e-4, 2.5e-4]),
                Vector::<2>::from([u, 0.0]),
                0,
            );
            st.particles.push(
                1,
                2,
                0,
                // (A gap closed in 305.5 steps, so that the contact does not
                // begin on a step boundary, where rounding alone decides.)
                Vector::<2>::from([5e-4 + 2.0 * r + 3.055e-6, 2.5e-4]),
                Vector::<2>::from([-u, 0.0]),
                0,
            );
            let mut sim = Simulation::from_state(Setup::<2>::new(&cfg), st);
            sim.initialize_forces();
            let (mut first, mut last) = (None, 0);
            for _ in 0..2000 {
                sim.step().unwrap();
                if sim.counters().contacts_now > 0 {
                    first.get_or_insert(sim.step_index());
                    last = sim.step_index();
                }
            }
            let s = sim.state();
            let vrel = s.particles.vel[1][0] - s.particles.vel[0][0];
            (last - first.unwrap() + 1, vrel / (2.0 * u), first.unwrap())
        };
        let (tf, ef, sf) = run("fixed");
        let (tm, em, sm) = run("multistep");
        assert!(tf > 40, "the contact lasted {tf} steps");
        assert_eq!(sf, sm, "the contact began at another step");
        assert!(tf.abs_diff(tm) <= 1, "contact time {tm} steps against {tf}");
        assert!((ef - em).abs() < 1e-6, "restitution {em} against {ef}");
        // (The analytic one is 0.528 at the paper's k and gamma0.)
        assert!((ef - 0.528).abs() < 0.01, "restitution {ef}");
    }

    /// A granular gas where particles meet all the time: no step may ever
    /// hold an overlap with a free particle, and with the reach bound
    /// weakened to a quarter some step does (so the bound is what keeps
    /// contacts from being missed).
    fn overlaps_missed(reach_factor: f64, coarse: u64) -> (usize, MultistepStats) {
        let coarse = format!("numerics.coarse_steps={coarse}");
        let cfg = config(
            "quick-2d",
            &[
                "domain.lx=0.0008",
                "domain.ly=0.0004",
                "particles.volume_fraction=0.3",
                &coarse,
            ],
        );
        let mut setup = Setup::<2>::new(&cfg);
        let ms = setup.multistep.as_mut().unwrap();
        ms.reach_factor = reach_factor;
        // (Every coarse step split, however dense: the bound must hold.)
        ms.all_fine = [1.0, 1.0];
        let mut sim = Simulation::<2>::with_setup(&cfg, setup).unwrap();
        let su = 0.3 * sim.setup.mean_velocity;
        for (k, v) in sim.state.particles.vel.iter_mut().enumerate() {
            let mut r = Stream::new(1, Purpose::BenchVelocity, k as u64, 0);
            for d in 0..2 {
                v[d] += su * r.normal();
            }
        }
        sim.initialize_forces();
        let mut missed = 0;
        for _ in 0..1500 {
            sim.step().unwrap();
            missed += sim.overlaps_with_a_free_particle();
        }
        (missed, sim.work.ms_stats)
    }

    #[test]
    fn no_contact_is_missed_and_a_weaker_bound_would_miss_some() {
        // One sub-level (16 steps), then the default's three (256, 64, 16).
        for coarse in [32, 1024] {
            let (missed, st) = overlaps_missed(1.0, coarse);
            assert_eq!(
                missed, 0,
                "overlaps with a free or sleeping particle under the stated bound (coarse step {coarse})"
            );
            assert!(
                st.promoted + st.woken > 0 && st.classified > 0,
                "no promotion, or no sub-level: the test saw no near miss ({st:?})"
            );
        }
        let (missed, _) = overlaps_missed(0.25, 32);
        assert!(
            missed > 0,
            "a quarter of the bound missed nothing: the test cannot tell"
        );
    }

    /// Particles outside the box (across a side wall, past the outlet or
    /// behind the inlet) at the synchronised steps of a run without
    /// contacts whose particles move fast across the channel: a free flight
    /// that crossed a boundary the bound should have seen.
    fn escapes(reach_factor: f64) -> usize {
        let cfg = config(
            "quick-2d",
            &[
                "domain.lx=0.0008",
                "domain.ly=0.0004",
                "physics.contacts=false",
                "numerics.coarse_steps=1024",
            ],
        );
        let mut setup = Setup::<2>::new(&cfg);
        let ms = setup.multistep.as_mut().unwrap();
        ms.reach_factor = reach_factor;
        let mut sim = Simulation::<2>::with_setup(&cfg, setup).unwrap();
        let su = 0.05 * sim.setup.mean_velocity;
        for (k, v) in sim.state.particles.vel.iter_mut().enumerate() {
            let mut r = Stream::new(2, Purpose::BenchVelocity, k as u64, 0);
            for d in 0..2 {
                v[d] += su * r.normal();
            }
        }
        sim.initialize_forces();
        let l = sim.setup.lengths;
        let mut out = 0;
        for _ in 0..4096 {
            sim.step().unwrap();
            if sim.synchronised() {
                out += sim
                    .state
                    .particles
                    .pos
                    .iter()
                    .filter(|x| (0..2).any(|d| x[d] < 0.0 || x[d] > l[d]))
                    .count();
            }
        }
        out
    }

    #[test]
    fn the_default_coarse_step_follows_the_window_and_its_candidates_its_sub_levels() {
        assert_eq!(sub_levels(1024), vec![256, 64, 16]);
        assert_eq!(sub_levels(1000), vec![256, 64, 16]);
        assert_eq!(sub_levels(64), vec![16]);
        assert!(sub_levels(16).is_empty());
        assert_eq!(
            coarse_candidates(1000, &sub_levels(1000)),
            vec![
                (1000, vec![256, 64, 16]),
                (256, vec![64, 16]),
                (64, vec![16]),
                (16, vec![])
            ]
        );
        let ms = |set: &[&str]| config("paper-2d", set).coarse_steps();
        assert_eq!(ms(&[]), 1000, "the presets' window");
        assert_eq!(ms(&["record.slice_window=2000"]), 2000);
        assert_eq!(ms(&["record.slice_window=100"]), 1024, "outside the range");
        assert_eq!(ms(&["numerics.coarse_steps=512"]), 512, "as configured");
    }

    #[test]
    fn no_free_flight_crosses_a_boundary_and_a_weaker_bound_would_let_some() {
        assert_eq!(
            escapes(1.0),
            0,
            "particles outside the box under the stated bound"
        );
        assert!(
            escapes(0.25) > 0,
            "a quarter of the bound let nothing out: the test cannot tell"
        );
    }

    /// With every particle near a contact, each coarse step is taken with
    /// the fixed step: the run is the fixed integrator's, bit for bit
    /// (tracer updates included: they fall inside the coarse steps' first
    /// step, taken before the decision).
    #[test]
    fn coarse_steps_all_on_dt_are_the_fixed_steps_bit_for_bit() {
        let set = ["turbulence.tracer_every=1000"];
        let mut setup_cfg = config("quick-2d", &set);
        setup_cfg.numerics.coarse_steps = Some(64);
        let mut setup = Setup::<2>::new(&setup_cfg);
        // (A reach beyond any cap: every particle is put on dt.)
        setup.multistep.as_mut().unwrap().reach_factor = 1e12;
        let mut ms = Simulation::<2>::with_setup(&setup_cfg, setup).unwrap();
        let fixed_cfg = RunConfig::preset("quick-2d", &set.map(String::from)).unwrap();
        let mut fixed = Simulation::<2>::new(&fixed_cfg).unwrap();
        for k in 1..=5 {
            ms.run(640).unwrap();
            fixed.run(640).unwrap();
            assert_eq!(
                ms.state_hash(),
                fixed.state_hash(),
                "after {} steps",
                640 * k
            );
        }
        let st = ms.multistep_stats();
        assert_eq!(st.all_fine, st.coarse_steps, "{st:?}");
    }

    /// A dense packing (rho_v = 0.5, nearly every particle touching or
    /// about to): under the stated bound and the default rules every
    /// coarse step is taken with the fixed step after the one test at its
    /// start, no compact set is built or classified, and the run is the
    /// fixed integrator's bit for bit: the fixed step's work plus one pass
    /// per coarse step (its cost against the fixed step's is in
    /// BENCHMARKS.md "Dense packing"; timings are not unit tests).
    #[test]
    fn a_dense_packing_falls_back_to_the_fixed_step_bit_for_bit() {
        let set = [
            "particles.volume_fraction=0.5",
            "turbulence.tracer_every=1000",
        ];
        let ms_cfg = config("quick-2d", &set);
        let fixed_cfg = RunConfig::preset("quick-2d", &set.map(String::from)).unwrap();
        // The packed box with velocities that bring neighbours together
        // (at rest relative to each other, a packing is not near a contact).
        let mut st = Simulation::<2>::new(&fixed_cfg).unwrap().into_state();
        let su = 0.3 * Setup::<2>::new(&fixed_cfg).mean_velocity;
        for (k, v) in st.particles.vel.iter_mut().enumerate() {
            let mut r = Stream::new(3, Purpose::BenchVelocity, k as u64, 0);
            for d in 0..2 {
                v[d] += su * r.normal();
            }
        }
        let mut ms = Simulation::from_state(Setup::<2>::new(&ms_cfg), st.clone());
        let mut fixed = Simulation::from_state(Setup::<2>::new(&fixed_cfg), st);
        ms.initialize_forces();
        fixed.initialize_forces();
        let m = ms_cfg.coarse_steps();
        // (Two windows: the collisions then cool the packing, restitution
        // 0.53, until some coarse steps split, as they should.)
        for k in 1..=2 {
            ms.run(2 * m).unwrap();
            fixed.run(2 * m).unwrap();
            let st = ms.multistep_stats();
            assert_eq!(
                ms.state_hash(),
                fixed.state_hash(),
                "after {} steps: {st:?}",
                2 * m * k
            );
        }
        let st = ms.multistep_stats();
        assert!(st.coarse_steps >= 4, "{st:?}");
        assert_eq!(
            st.all_fine, st.coarse_steps,
            "a coarse step was split: {st:?}"
        );
        assert_eq!(st.classified, 0, "{st:?}");
        // (Every particle-step on dt: the share of the fixed step's work is
        // 1 up to the inflow's change of N within a coarse step.)
        assert!((st.fine_work_fraction() - 1.0).abs() < 0.01, "{st:?}");
    }

    fn run_hash(threads: usize, cut: Option<u64>, steps: u64) -> String {
        let cfg = config("quick-2d", &[]);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut sim = Simulation::<2>::new(&cfg).unwrap();
            if let Some(c) = cut {
                sim.run(c).unwrap();
                assert!(sim.synchronised(), "step {c} is not synchronised");
                let st = sim.into_state();
                sim = Simulation::from_state(Setup::<2>::new(&cfg), st);
            }
            while sim.step_index() < steps {
                sim.step().unwrap();
            }
            sim.state_hash()
        })
    }

    #[test]
    fn the_same_bits_for_any_thread_count_and_across_a_resume() {
        // (The default coarse step: the /slices window; its multiples are
        // synchronised steps.)
        let m = config("quick-2d", &[]).coarse_steps();
        let straight = run_hash(1, None, 6 * m);
        assert_eq!(run_hash(2, None, 6 * m), straight, "2 threads");
        assert_eq!(run_hash(2, Some(2 * m), 6 * m), straight, "resumed at 2 m");
        // And it is not the fixed step's run.
        let cfg = RunConfig::preset("quick-2d", &[]).unwrap();
        let mut fixed = Simulation::<2>::new(&cfg).unwrap();
        fixed.run(6 * m).unwrap();
        assert_ne!(fixed.state_hash(), straight);
    }
}
