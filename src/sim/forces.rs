//! The forces of step 6: spring-dashpot contacts summed in fixed point over
//! the blocked Verlet half list, and the drag toward <u_s> + u_t of each
//! particle's tracer. They know nothing of time stepping: they read
//! positions and half-step velocities and write accelerations.

use super::*;

/// Per-step contact statistics (order-independent reductions). Each
/// overlap is converted to units of 2^-64 m as u64 (a cheap conversion;
/// overlaps are < 2r) and summed in u128, then added to the run's counter
/// in its 2^-80 m units.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ContactStats {
    pub(super) pairs: u64,
    pub(super) overlap_sum: u128,
    pub(super) overlap_max: f64,
}

impl ContactStats {
    /// Counts one touching pair of overlap `overlap` [m].
    #[inline]
    pub(super) fn pair(&mut self, overlap: f64) {
        self.pairs += 1;
        self.overlap_sum += ((overlap * OVERLAP_SCALE) as u64) as u128;
        self.overlap_max = self.overlap_max.max(overlap);
    }

    /// Adds one step's statistics to the run's counters.
    pub(super) fn add_to(&self, c: &mut Counters) {
        c.contact_pair_steps += self.pairs;
        c.contacts_now = self.pairs;
        c.overlap_sum_fixed += self.overlap_sum << 16;
        if self.overlap_max > c.overlap_max() {
            c.overlap_max_bits = self.overlap_max.to_bits();
        }
    }

    fn merge(a: Self, b: Self) -> Self {
        ContactStats {
            pairs: a.pairs + b.pairs,
            overlap_sum: a.overlap_sum + b.overlap_sum,
            overlap_max: a.overlap_max.max(b.overlap_max),
        }
    }
}

impl<const D: usize> Simulation<D> {
    /// Step 6: accelerations at (x_{n+1}, v_{n+1/2}): contacts summed in
    /// fixed point over the Verlet row, plus drag. `count` adds the
    /// contact statistics to the counters.
    pub(super) fn forces(&mut self, count: bool) {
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
                                st.pair(pf.overlap);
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
            stats.add_to(&mut self.state.counters);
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
