//! Neighbour search: a linked-cell grid (counting sort) and a half Verlet
//! list of candidate pairs with a skin, so that the cost per particle-step
//! stays flat as N grows.
//!
//! Why this cannot change results: contact forces are summed in fixed point
//! (see `contact`), so a particle's total force does not depend on which
//! extra non-touching candidates the list holds nor on their order, nor on
//! which side of a pair computes its force (the two sides' forces are exact
//! negations). The list must only be a superset of the touching pairs,
//! which the skin criterion guarantees: it is rebuilt once some particle has moved more than skin/2
//! (measured in the frame moving with the mean flow U, which is valid since
//! a pair's separation changes by at most the sum of the two displacements
//! relative to any common frame).

use crate::math::Vector;
use rayon::prelude::*;

/// A uniform grid of cells of side >= `cell` over the box, holding particle
/// indices sorted by cell.
#[derive(Clone, Debug)]
pub struct CellGrid<const D: usize> {
    /// Cells per dimension.
    pub n: [usize; D],
    /// Cell side per dimension [m].
    pub side: [f64; D],
    /// 1/side, so that binning multiplies (cells are made a hair wider
    /// than asked, so the rounding of x * inv can never matter).
    pub inv: [f64; D],
    /// Start of each cell's run in `items` (len = cells + 1).
    pub start: Vec<u32>,
    /// Particle indices sorted by cell.
    pub items: Vec<u32>,
    keys: Vec<u32>,
    next: Vec<u32>,
}

impl<const D: usize> Default for CellGrid<D> {
    fn default() -> Self {
        CellGrid {
            n: [1; D],
            side: [1.0; D],
            inv: [1.0; D],
            start: Vec::new(),
            items: Vec::new(),
            keys: Vec::new(),
            next: Vec::new(),
        }
    }
}

impl<const D: usize> CellGrid<D> {
    /// An empty grid of cells at least `min_side` wide over `lengths`.
    pub fn new(lengths: [f64; D], min_side: f64) -> Self {
        let mut n = [1usize; D];
        let mut side = [0.0; D];
        let mut inv = [0.0; D];
        let min_side = min_side * (1.0 + 1e-9);
        for d in 0..D {
            n[d] = ((lengths[d] / min_side).floor() as usize).max(1);
            side[d] = lengths[d] / n[d] as f64;
            inv[d] = 1.0 / side[d];
        }
        CellGrid {
            n,
            side,
            inv,
            start: Vec::new(),
            items: Vec::new(),
            keys: Vec::new(),
            next: Vec::new(),
        }
    }

    /// Cell coordinates of a point, clamped into the grid.
    #[inline]
    pub fn coords(&self, x: &Vector<D>) -> [usize; D] {
        let mut c = [0usize; D];
        for d in 0..D {
            // `as usize` saturates (negative and NaN give 0) and truncates,
            // which is floor for the non-negative values that matter.
            c[d] = crate::math::grid_cell(x[d], self.inv[d], self.n[d]);
        }
        c
    }

    /// Linear index of cell coordinates: y fastest, then z, x slowest.
    /// With x slowest, particles sorted by cell form x-slabs, so a range of
    /// indices is a slab of the channel (what a thread works on) and a
    /// particle's neighbours lie a few hundred indices away at most.
    #[inline]
    pub fn linear(&self, c: &[usize; D]) -> usize {
        let mut k = c[0];
        for d in (1..D).rev() {
            k = k * self.n[d] + c[d];
        }
        k
    }

    /// Total number of cells.
    pub fn cells(&self) -> usize {
        self.n.iter().product()
    }

    /// Rebuilds the grid from positions (counting sort; stable, so cells
    /// list their particles in index order), leaving out the particles
    /// whose `alive` flag is false (if given): `items` then holds the alive
    /// ones only.
    pub fn fill(&mut self, pos: &[Vector<D>], alive: Option<&[bool]>) {
        const DEAD: u32 = u32::MAX;
        let cells = self.cells();
        self.start.clear();
        self.start.resize(cells + 1, 0);
        let mut keys = std::mem::take(&mut self.keys);
        keys.clear();
        let this = &*self;
        keys.par_extend(pos.par_iter().enumerate().with_min_len(4096).map(|(i, x)| {
            if alive.is_none_or(|a| a[i]) {
                this.linear(&this.coords(x)) as u32
            } else {
                DEAD
            }
        }));
        let mut kept = 0;
        for &k in &keys {
            if k != DEAD {
                self.start[k as usize + 1] += 1;
                kept += 1;
            }
        }
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        let mut next = std::mem::take(&mut self.next);
        next.clear();
        next.extend_from_slice(&self.start);
        self.items.clear();
        self.items.resize(kept, 0);
        for (i, &k) in keys.iter().enumerate() {
            if k != DEAD {
                let slot = &mut next[k as usize];
                self.items[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        self.keys = keys;
        self.next = next;
    }

    /// Calls `f(j)` for every particle index in the 3^D block of cells
    /// around the cell of `x` (cells clamped, never repeated). y is the
    /// fastest index, so each row of 3 cells along y is one contiguous run
    /// of `items`: 3 runs in 2D, 9 in 3D.
    #[inline]
    pub fn for_each_near(&self, x: &Vector<D>, mut f: impl FnMut(u32)) {
        let c = self.coords(x);
        let n1 = self.n[1];
        let y0 = c[1].saturating_sub(1);
        let y1 = (c[1] + 1).min(n1 - 1);
        let mut run = |row: usize| {
            let a = self.start[row + y0] as usize;
            let b = self.start[row + y1 + 1] as usize;
            for &j in &self.items[a..b] {
                f(j);
            }
        };
        let x0 = c[0].saturating_sub(1);
        let x1 = (c[0] + 1).min(self.n[0] - 1);
        if D == 2 {
            for ix in x0..=x1 {
                run(ix * n1);
            }
        } else {
            let n2 = self.n[2];
            let z0 = c[2].saturating_sub(1);
            let z1 = (c[2] + 1).min(n2 - 1);
            for ix in x0..=x1 {
                for iz in z0..=z1 {
                    run((ix * n2 + iz) * n1);
                }
            }
        }
    }

    /// Calls `f(j)` for every particle index in the cells that a ball of
    /// `radius` around `x` can reach (a block of cells around the cell of
    /// `x`, as wide as the radius needs; `for_each_near` when the radius is
    /// at most a cell side).
    pub fn for_each_near_within(&self, x: &Vector<D>, radius: f64, mut f: impl FnMut(u32)) {
        let c = self.coords(x);
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for d in 0..D {
            let span = ((radius * self.inv[d]).ceil() as usize).max(1);
            lo[d] = c[d].saturating_sub(span);
            hi[d] = (c[d] + span).min(self.n[d] - 1);
        }
        let n1 = self.n[1];
        let mut run = |row: usize| {
            let a = self.start[row + lo[1]] as usize;
            let b = self.start[row + hi[1] + 1] as usize;
            for &j in &self.items[a..b] {
                f(j);
            }
        };
        if D == 2 {
            for ix in lo[0]..=hi[0] {
                run(ix * n1);
            }
        } else {
            let n2 = self.n[2];
            for ix in lo[0]..=hi[0] {
                for iz in lo[2]..=hi[2] {
                    run((ix * n2 + iz) * n1);
                }
            }
        }
    }
}

impl<const D: usize> CellGrid<D> {
    /// Calls `f(i, j)` once for every pair of particles in the same cell or
    /// in two neighbouring cells (the half stencil: each cell with itself
    /// and its forward neighbours), in a fixed order.
    pub fn for_each_pair(&self, mut f: impl FnMut(u32, u32)) {
        // The forward offsets: those whose first non-zero component, in the
        // order x, then z, then y of the linear index, is +1.
        let mut offsets: Vec<[i64; D]> = Vec::new();
        let total = 3usize.pow(D as u32);
        for code in 0..total {
            let mut o = [0i64; D];
            let mut c = code;
            for d in 0..D {
                o[d] = (c % 3) as i64 - 1;
                c /= 3;
            }
            // (Any rule that keeps one of o and -o for each o != 0 would do.)
            if o.iter().find(|&&v| v != 0) == Some(&1) {
                offsets.push(o);
            }
        }
        let cells = self.cells();
        for lin in 0..cells {
            let (a0, a1) = (self.start[lin] as usize, self.start[lin + 1] as usize);
            if a0 == a1 {
                continue;
            }
            for a in a0..a1 {
                for b in a + 1..a1 {
                    f(self.items[a], self.items[b]);
                }
            }
            let c = self.unlinear(lin);
            for o in &offsets {
                let mut nb = [0usize; D];
                let mut inside = true;
                for d in 0..D {
                    let v = c[d] as i64 + o[d];
                    inside &= v >= 0 && v < self.n[d] as i64;
                    nb[d] = v.max(0) as usize;
                }
                if !inside {
                    continue;
                }
                let l = self.linear(&nb);
                let (b0, b1) = (self.start[l] as usize, self.start[l + 1] as usize);
                for a in a0..a1 {
                    for b in b0..b1 {
                        f(self.items[a], self.items[b]);
                    }
                }
            }
        }
    }

    /// Cell coordinates of a linear index (the inverse of `linear`).
    fn unlinear(&self, mut k: usize) -> [usize; D] {
        let mut c = [0usize; D];
        for d in 1..D {
            c[d] = k % self.n[d];
            k /= self.n[d];
        }
        c[0] = k;
        c
    }
}

/// A Verlet list of candidate pairs (closer than the list cutoff) split
/// by blocks of consecutive particles, so that each block's contact forces
/// can be computed by one task without writing outside the block.
///
/// Block k lists the pairs (i, j) with i in the block: once (j > i) when j
/// is in the block too, and from each side when j is in another block (each
/// block then computes only its own particle's force; the two sides' forces
/// are exact negations, so the results are those of a single evaluation).
///
/// Why pairs and blocks rather than per-particle rows: in the paper's dilute
/// suspensions a particle has about one candidate and rarely touches it, so
/// a pass over per-particle rows spends its time on loop exits that the
/// branch predictor cannot guess; a pass over a block's pairs has one
/// predictable loop, tests most pairs once instead of from both sides, and
/// accumulates into a block-sized scratch that stays in the core's cache.
/// Particles sorted by cell (x slowest) make most pairs block-internal.
#[derive(Clone, Debug, Default)]
pub struct BlockList {
    /// Particles per block (fixed from one build to the next).
    pub block: usize,
    /// Per block, its candidate pairs (first index in the block).
    pub pairs: Vec<Vec<[u32; 2]>>,
}

impl BlockList {
    /// Builds the list of all pairs closer than `cutoff` using `grid`
    /// (already filled from `pos`), in blocks of `block` particles.
    pub fn build<const D: usize>(
        &mut self,
        grid: &CellGrid<D>,
        pos: &[Vector<D>],
        cutoff: f64,
        block: usize,
    ) {
        let n = pos.len();
        let c2 = cutoff * cutoff;
        self.block = block.max(1);
        let b = self.block;
        let mut lists = std::mem::take(&mut self.pairs);
        lists.resize_with(n.div_ceil(b), Vec::new);
        lists.par_iter_mut().enumerate().for_each(|(k, out)| {
            out.clear();
            let lo = k * b;
            let hi = (lo + b).min(n);
            for i in lo..hi {
                let xi = pos[i];
                grid.for_each_near(&xi, |j| {
                    let ju = j as usize;
                    let inside = ju >= lo && ju < hi;
                    if (inside && ju > i) || (!inside && ju != i) {
                        let d = xi - pos[ju];
                        if d.dot(&d) < c2 {
                            out.push([i as u32, j]);
                        }
                    }
                });
            }
        });
        self.pairs = lists;
    }

    /// Adds the candidate pair of particles i and j (i != j), e.g. for a
    /// particle inserted since the build.
    pub fn push(&mut self, i: u32, j: u32) {
        let b = self.block.max(1);
        let (bi, bj) = (i as usize / b, j as usize / b);
        if self.pairs.len() <= bi.max(bj) {
            self.pairs.resize_with(bi.max(bj) + 1, Vec::new);
        }
        if bi == bj {
            self.pairs[bi].push([i.min(j), i.max(j)]);
        } else {
            self.pairs[bi].push([i, j]);
            self.pairs[bj].push([j, i]);
        }
    }

    /// Entries over all blocks (a pair across two blocks counts twice).
    pub fn len(&self) -> usize {
        self.pairs.iter().map(Vec::len).sum()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The pairs of block k (empty beyond the last).
    #[inline]
    pub fn block_pairs(&self, k: usize) -> &[[u32; 2]] {
        self.pairs.get(k).map_or(&[], Vec::as_slice)
    }
}

#[cfg(test)]
mod pair_tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn check<const D: usize>(lengths: [f64; D], n: usize, side: f64) {
        let mut r = SplitMix64(7);
        let pos: Vec<Vector<D>> = (0..n)
            .map(|_| {
                let mut x = Vector::<D>::zeros();
                for d in 0..D {
                    x[d] = r.range(0.0, lengths[d]);
                }
                x
            })
            .collect();
        let mut g = CellGrid::new(lengths, side);
        g.fill(&pos, None);
        let mut seen = std::collections::HashMap::new();
        g.for_each_pair(|i, j| *seen.entry((i.min(j), i.max(j))).or_insert(0) += 1);
        assert!(seen.values().all(|&c| c == 1), "a pair was visited twice");
        let mut close = 0;
        for i in 0..n {
            for j in i + 1..n {
                if (pos[i] - pos[j]).norm() < side {
                    close += 1;
                    assert!(
                        seen.contains_key(&(i as u32, j as u32)),
                        "pair {i}, {j} missed"
                    );
                }
            }
        }
        assert!(close > 50, "too few close pairs ({close}) to test");
    }

    #[test]
    fn every_close_pair_is_visited_once() {
        check::<2>([1.0, 0.3], 3000, 0.03);
        check::<3>([1.0, 0.2, 0.1], 3000, 0.04);
    }
}
