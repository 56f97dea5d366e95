//! The complete simulation state: everything the next step depends on, and
//! nothing derived (neighbour lists are rebuilt on demand and cannot change
//! a result, see `neighbor`). Serialisable, and hashed over its exact bits.

use super::turbulence::TracerPool;
use crate::math::Vector;
use serde::{Deserialize, Serialize};

/// Version of the state layout; part of the hash and of every checkpoint.
pub const STATE_FORMAT_VERSION: u32 = 2;

/// The particles, in increasing `id` order (new particles are appended,
/// removal preserves order), so storage order is canonical.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Particles<const D: usize> {
    /// Unique id, the insertion number (entity of the particle's random streams).
    pub id: Vec<u64>,
    /// Species 1 (entered in y < L_y/2) or 2.
    pub species: Vec<u8>,
    /// Index of the assigned tracer in the pool.
    pub tracer: Vec<u32>,
    /// Centre positions [m].
    pub pos: Vec<Vector<D>>,
    /// Velocities [m/s] at the full step.
    pub vel: Vec<Vector<D>>,
    /// Accelerations [m/s^2] from the last force evaluation (velocity Verlet needs them).
    pub acc: Vec<Vector<D>>,
    /// The first step whose state holds the particle: 0 for the initial
    /// fill, s + 1 for a particle the inlet placed during step s. Kept so
    /// that displacements since entry are exact (physics-notes §4), not
    /// taken from the first frame that happens to show the particle.
    pub entry_step: Vec<u64>,
    /// Where the particle was placed [m] (see `entry_step`).
    pub entry_pos: Vec<Vector<D>>,
    /// Reflections at the side boundaries since entry (saturating): the
    /// lateral MSD of reflected particles is folded back by the walls, so
    /// the analysis reports them apart from the free ones.
    pub reflections: Vec<u32>,
}

impl<const D: usize> Particles<D> {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Appends one particle that enters at `pos` with the state of step
    /// `entry_step` (zero acceleration, no reflections yet).
    pub fn push(
        &mut self,
        id: u64,
        species: u8,
        tracer: u32,
        pos: Vector<D>,
        vel: Vector<D>,
        entry_step: u64,
    ) {
        self.id.push(id);
        self.species.push(species);
        self.tracer.push(tracer);
        self.pos.push(pos);
        self.vel.push(vel);
        self.acc.push(Vector::<D>::zeros());
        self.entry_step.push(entry_step);
        self.entry_pos.push(pos);
        self.reflections.push(0);
    }

    /// Reorders the particles so that new index k holds old index
    /// `perm[k]` (distinct indices: a permutation, or a subset, which drops
    /// the particles it leaves out), gathering into `scratch`'s arrays and
    /// swapping them in (no allocation once the scratch has grown).
    pub(crate) fn permute(&mut self, perm: &[u32], scratch: &mut Particles<D>) {
        debug_assert!(perm.len() <= self.len());
        gather(&mut self.id, perm, &mut scratch.id);
        gather(&mut self.species, perm, &mut scratch.species);
        gather(&mut self.tracer, perm, &mut scratch.tracer);
        gather(&mut self.pos, perm, &mut scratch.pos);
        gather(&mut self.vel, perm, &mut scratch.vel);
        gather(&mut self.acc, perm, &mut scratch.acc);
        gather(&mut self.entry_step, perm, &mut scratch.entry_step);
        gather(&mut self.entry_pos, perm, &mut scratch.entry_pos);
        gather(&mut self.reflections, perm, &mut scratch.reflections);
    }

    /// Keeps the particles whose flag is true, preserving order.
    pub fn retain(&mut self, keep: &[bool]) {
        fn r<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = 0;
            for i in 0..v.len() {
                if keep[i] {
                    v[k] = v[i];
                    k += 1;
                }
            }
            v.truncate(k);
        }
        r(&mut self.id, keep);
        r(&mut self.species, keep);
        r(&mut self.tracer, keep);
        r(&mut self.pos, keep);
        r(&mut self.vel, keep);
        r(&mut self.acc, keep);
        r(&mut self.entry_step, keep);
        r(&mut self.entry_pos, keep);
        r(&mut self.reflections, keep);
    }
}

/// Replaces `v` by `v[perm[0]], v[perm[1]], ...`, gathered in parallel into
/// `tmp`, which is swapped in (the old array becomes the next scratch).
pub(crate) fn gather<T: Copy + Send + Sync>(v: &mut Vec<T>, perm: &[u32], tmp: &mut Vec<T>) {
    use rayon::prelude::*;
    tmp.clear();
    tmp.par_extend(perm.par_iter().with_min_len(4096).map(|&k| v[k as usize]));
    std::mem::swap(v, tmp);
}

/// Cumulative counters since the start of the run.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct Counters {
    /// Particles inserted by the inflow (or the initial fill).
    pub inserted: u64,
    /// Particles removed at the outflow (x > L_x) or behind the inlet (x < 0).
    pub removed: u64,
    /// Reflections at the side walls.
    pub wall_hits: u64,
    /// Insertion attempts that found no free spot (retried next step).
    pub insert_failures: u64,
    /// Sum over steps of the number of touching pairs.
    pub contact_pair_steps: u64,
    /// Sum over steps and touching pairs of the overlap, in units of 2^-80 m
    /// (fixed point, so that the sum is independent of thread count).
    pub overlap_sum_fixed: u128,
    /// Touching pairs at the last step.
    pub contacts_now: u64,
    /// Largest overlap seen, as the bits of a non-negative f64 [m].
    pub overlap_max_bits: u64,
}

impl Counters {
    /// Largest overlap seen [m].
    pub fn overlap_max(&self) -> f64 {
        f64::from_bits(self.overlap_max_bits)
    }

    /// Mean overlap over all contact-pair-steps [m].
    pub fn overlap_mean(&self) -> f64 {
        if self.contact_pair_steps == 0 {
            0.0
        } else {
            (self.overlap_sum_fixed as f64) * OVERLAP_UNIT / self.contact_pair_steps as f64
        }
    }
}

/// Fixed-point unit of overlap sums [m] (2^-80).
pub const OVERLAP_UNIT: f64 = 1.0 / (1u128 << 80) as f64;

/// The whole state of a run at one step.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct State<const D: usize> {
    /// Steps taken; simulated time is `step * dt`.
    pub step: u64,
    /// The particles.
    pub particles: Particles<D>,
    /// The tracer pool.
    pub tracers: TracerPool<D>,
    /// Fractional inflow accumulator (particles owed to the inlet).
    pub inflow_debt: f64,
    /// Next particle id.
    pub next_id: u64,
    /// Cumulative counters.
    pub counters: Counters,
}

/// Feeds the exact bits of values into a BLAKE3 hasher.
/// Feeds numbers to BLAKE3 through a buffer: the hash is the same as
/// feeding them one by one, but one `update` per 8 bytes costs more than
/// the hashing itself (it made the per-window state hash of a recording
/// several percent of the run).
struct BitHasher {
    h: blake3::Hasher,
    buf: Vec<u8>,
}

impl BitHasher {
    const CAP: usize = 16 * 1024;

    fn new() -> Self {
        BitHasher {
            h: blake3::Hasher::new(),
            buf: Vec::with_capacity(Self::CAP),
        }
    }
    fn bytes(&mut self, b: &[u8]) {
        if self.buf.len() + b.len() > Self::CAP {
            self.h.update(&self.buf);
            self.buf.clear();
        }
        self.buf.extend_from_slice(b);
    }
    fn u64(&mut self, x: u64) {
        self.bytes(&x.to_le_bytes());
    }
    fn f64(&mut self, x: f64) {
        self.u64(x.to_bits());
    }
    fn tag(&mut self, t: &str) {
        self.bytes(t.as_bytes());
    }
    fn finalize(mut self) -> blake3::Hash {
        self.h.update(&self.buf);
        self.h.finalize()
    }
}

impl<const D: usize> State<D> {
    /// The documented state hash: BLAKE3 over, in order, the format
    /// version, D, the step, the inflow debt, next id, the counters, then per
    /// particle (id order) id, species, tracer, pos, vel, acc, entry step,
    /// reflections, entry position, then the tracer
    /// pool (step count, then per tracer chi, acc, vel), every number as its
    /// little-endian bits. Printed as the first 16 bytes in hex.
    pub fn hash_hex(&self) -> String {
        self.hash_view(None, None, None)
    }

    /// The hash of the canonical state that this raw one stands for: only
    /// the particles flagged alive (if `alive`), with velocities v + a h
    /// (if `kick` = h: the owed half kick, computed exactly as
    /// `Simulation` applies it). Lets diagnostics hash without compacting,
    /// which would force a neighbour-list rebuild.
    ///
    /// `order`, if given, lists the storage indices of the canonical view in
    /// id order (for particles stored in another order); `alive` is then
    /// ignored.
    pub(crate) fn hash_view(
        &self,
        alive: Option<&[bool]>,
        order: Option<&[u32]>,
        kick: Option<f64>,
    ) -> String {
        let mut h = BitHasher::new();
        h.tag("chanmix-state");
        h.u64(STATE_FORMAT_VERSION as u64);
        h.u64(D as u64);
        h.u64(self.step);
        h.f64(self.inflow_debt);
        h.u64(self.next_id);
        let c = &self.counters;
        for x in [
            c.inserted,
            c.removed,
            c.wall_hits,
            c.insert_failures,
            c.contact_pair_steps,
        ] {
            h.u64(x);
        }
        h.bytes(&c.overlap_sum_fixed.to_le_bytes());
        h.u64(c.contacts_now);
        h.u64(c.overlap_max_bits);
        h.tag("particles");
        let p = &self.particles;
        h.u64(self.kept(alive, order).count() as u64);
        for i in self.kept(alive, order) {
            h.u64(p.id[i]);
            h.u64(p.species[i] as u64);
            h.u64(p.tracer[i] as u64);
            let v = self.kicked_vel(i, kick);
            for w in [&p.pos[i], &v, &p.acc[i]] {
                for d in 0..D {
                    h.f64(w[d]);
                }
            }
            h.u64(p.entry_step[i]);
            h.u64(p.reflections[i] as u64);
            for d in 0..D {
                h.f64(p.entry_pos[i][d]);
            }
        }
        h.tag("tracers");
        let t = &self.tracers;
        h.u64(t.steps);
        h.u64(t.len() as u64);
        for k in 0..t.len() {
            h.f64(t.chi[k]);
            for d in 0..D {
                h.f64(t.acc[k][d]);
            }
            for d in 0..D {
                h.f64(t.vel[k][d]);
            }
        }
        let out = h.finalize();
        out.as_bytes()[..16]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Indices of the particles of the canonical view in id order: `order`
    /// if given, else all particles or those flagged alive.
    fn kept<'a>(
        &'a self,
        alive: Option<&'a [bool]>,
        order: Option<&'a [u32]>,
    ) -> impl Iterator<Item = usize> + 'a {
        let n = if order.is_some() {
            0
        } else {
            self.particles.len()
        };
        let listed = order.unwrap_or(&[]).iter().map(|&k| k as usize);
        listed.chain((0..n).filter(move |&i| alive.is_none_or(|a| a[i])))
    }

    /// Velocity of particle i in the canonical view: v + a h with the owed
    /// half kick h (the same operations as `Simulation` applies it).
    fn kicked_vel(&self, i: usize, kick: Option<f64>) -> Vector<D> {
        let p = &self.particles;
        match kick {
            Some(h) => p.vel[i] + p.acc[i] * h,
            None => p.vel[i],
        }
    }

    /// Kinetic energy sum (1/2) m v^2 in id order [J].
    pub fn kinetic_energy(&self, mass: f64) -> f64 {
        self.kinetic_energy_view(mass, None, None, None)
    }

    /// Kinetic energy of the canonical view (see `hash_view`).
    pub(crate) fn kinetic_energy_view(
        &self,
        mass: f64,
        alive: Option<&[bool]>,
        order: Option<&[u32]>,
        kick: Option<f64>,
    ) -> f64 {
        let mut e = 0.0;
        for i in self.kept(alive, order) {
            let v = self.kicked_vel(i, kick);
            e += v.dot(&v);
        }
        0.5 * mass * e
    }

    /// Particles per species (1, 2).
    pub fn species_counts(&self) -> [u64; 2] {
        self.species_counts_view(None)
    }

    /// Particles per species of the canonical view (see `hash_view`).
    pub(crate) fn species_counts_view(&self, alive: Option<&[bool]>) -> [u64; 2] {
        let mut c = [0u64; 2];
        for i in self.kept(alive, None) {
            c[(self.particles.species[i] as usize).clamp(1, 2) - 1] += 1;
        }
        c
    }
}
