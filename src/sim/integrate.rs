//! The integrator: velocity Verlet's half kicks and drift (steps 2-3 of
//! the step order in `sim/mod.rs`), with the side walls and the outflow
//! applied to each particle as it moves, in parallel over chunks of
//! particles. It knows nothing of forces; the fixed-step loop that calls it
//! is `Simulation::step`.

use super::*;

/// How a particle blew up in a drift.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Escape {
    /// It crossed a side wall and its reflection (moved more than the box width).
    ThroughWall,
    /// Its position or velocity is not finite.
    NonFinite,
}

impl Escape {
    /// What happened, for [`SimError::BlowUp`].
    pub(super) fn what(self) -> &'static str {
        match self {
            Escape::ThroughWall => {
                "left the domain through a side wall (moved more than the box width in one step)"
            }
            Escape::NonFinite => "has a non-finite position or velocity",
        }
    }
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
pub(super) fn reflect<const D: usize>(
    x: &mut Vector<D>,
    v: &mut Vector<D>,
    lengths: &[f64; D],
) -> bool {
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
pub(super) fn escaped<const D: usize>(
    x: &Vector<D>,
    v: &Vector<D>,
    lengths: &[f64; D],
) -> Option<Escape> {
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

impl<const D: usize> Simulation<D> {
    /// Steps 2-3: the (owed and first) half kick, the drift, the side walls
    /// and the outflow, in parallel over chunks of particles.
    pub(super) fn drift(&mut self) -> Result<(), SimError> {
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
                what: kind.what().into(),
            });
        }
        self.state.counters.wall_hits += out.walls;
        self.state.counters.removed += out.removed;
        self.work.dead += out.removed as usize;
        self.work.max_disp2 = self.work.max_disp2.max(out.disp2);
        Ok(())
    }
}
