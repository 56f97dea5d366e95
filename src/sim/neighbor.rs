//! Neighbour search: a linked-cell grid (counting sort) and a Verlet list
//! with a skin, so that the cost per particle-step stays flat as N grows.
//!
//! Why this cannot change results: contact forces are summed in fixed point
//! (see `contact`), so a particle's total force does not depend on which
//! extra non-touching candidates its list holds nor on their order. The list
//! must only be a superset of the touching pairs, which the skin criterion
//! guarantees: it is rebuilt once some particle has moved more than skin/2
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
            c[d] = ((x[d] * self.inv[d]) as usize).min(self.n[d] - 1);
        }
        c
    }

    /// Linear index of cell coordinates.
    #[inline]
    pub fn linear(&self, c: &[usize; D]) -> usize {
        let mut k = 0;
        for d in (0..D).rev() {
            k = k * self.n[d] + c[d];
        }
        k
    }

    /// Total number of cells.
    pub fn cells(&self) -> usize {
        self.n.iter().product()
    }

    /// Rebuilds the grid from positions (counting sort; stable, so cells
    /// list their particles in index order).
    pub fn fill(&mut self, pos: &[Vector<D>]) {
        let cells = self.cells();
        self.start.clear();
        self.start.resize(cells + 1, 0);
        let mut keys = std::mem::take(&mut self.keys);
        keys.clear();
        keys.extend(pos.iter().map(|x| self.linear(&self.coords(x)) as u32));
        for &k in &keys {
            self.start[k as usize + 1] += 1;
        }
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        let mut next = std::mem::take(&mut self.next);
        next.clear();
        next.extend_from_slice(&self.start);
        self.items.clear();
        self.items.resize(pos.len(), 0);
        for (i, &k) in keys.iter().enumerate() {
            let slot = &mut next[k as usize];
            self.items[*slot as usize] = i as u32;
            *slot += 1;
        }
        self.keys = keys;
        self.next = next;
    }

    /// Calls `f(j)` for every particle index in the 3^D block of cells
    /// around the cell of `x` (cells clamped, never repeated). x is the
    /// fastest index, so each row of 3 cells is one contiguous run of
    /// `items`: 3 runs in 2D, 9 in 3D.
    #[inline]
    pub fn for_each_near(&self, x: &Vector<D>, mut f: impl FnMut(u32)) {
        let c = self.coords(x);
        let n0 = self.n[0];
        let x0 = c[0].saturating_sub(1);
        let x1 = (c[0] + 1).min(n0 - 1);
        let mut run = |row: usize| {
            let a = self.start[row + x0] as usize;
            let b = self.start[row + x1 + 1] as usize;
            for &j in &self.items[a..b] {
                f(j);
            }
        };
        let y0 = c[1].saturating_sub(1);
        let y1 = (c[1] + 1).min(self.n[1] - 1);
        if D == 2 {
            for iy in y0..=y1 {
                run(iy * n0);
            }
        } else {
            let n1 = self.n[1];
            let z0 = c[2].saturating_sub(1);
            let z1 = (c[2] + 1).min(self.n[2] - 1);
            for iz in z0..=z1 {
                for iy in y0..=y1 {
                    run((iz * n1 + iy) * n0);
                }
            }
        }
    }
}

/// A full Verlet list in padded rows: row i holds `count[i]` neighbour
/// indices (both directions of every pair are listed, so forces can be
/// gathered per particle without write conflicts between threads).
#[derive(Clone, Debug, Default)]
pub struct VerletList {
    /// Row width.
    pub width: usize,
    /// Neighbours per particle.
    pub count: Vec<u32>,
    /// Neighbour indices, `width` per particle.
    pub idx: Vec<u32>,
}

impl VerletList {
    /// Builds the list of all pairs closer than `cutoff` using `grid`
    /// (already filled from `pos`). Grows the row width until every row fits.
    pub fn build<const D: usize>(&mut self, grid: &CellGrid<D>, pos: &[Vector<D>], cutoff: f64) {
        let n = pos.len();
        let c2 = cutoff * cutoff;
        // Rows start narrow (most pairs at rho_v ~ 0.2 have 0-2 candidates,
        // and a narrow row keeps the force pass cache-friendly); they widen
        // when a build or an insertion overflows them.
        if self.width == 0 {
            self.width = if D == 2 { 6 } else { 10 };
        }
        loop {
            let w = self.width;
            self.count.clear();
            self.count.resize(n, 0);
            self.idx.clear();
            self.idx.resize(n * w, 0);
            let overflow = self
                .idx
                .par_chunks_mut(w)
                .zip(self.count.par_iter_mut())
                .enumerate()
                .with_min_len(512)
                .map(|(i, (row, cnt))| {
                    let xi = pos[i];
                    let mut k = 0usize;
                    let mut need = 0usize;
                    grid.for_each_near(&xi, |j| {
                        if j as usize != i {
                            let d = xi - pos[j as usize];
                            if d.dot(&d) < c2 {
                                if k < w {
                                    row[k] = j;
                                    k += 1;
                                }
                                need += 1;
                            }
                        }
                    });
                    *cnt = k as u32;
                    need
                })
                .max()
                .unwrap_or(0);
            if overflow <= w {
                return;
            }
            self.width = (overflow + 2).max(w * 2);
        }
    }

    /// Appends an empty row (for a particle inserted since the build).
    pub fn push_row(&mut self) {
        self.count.push(0);
        self.idx.resize(self.idx.len() + self.width, 0);
    }

    /// Adds j to row i; false if the row is full (the list must be rebuilt).
    pub fn add(&mut self, i: usize, j: u32) -> bool {
        let c = self.count[i] as usize;
        if c >= self.width {
            return false;
        }
        self.idx[i * self.width + c] = j;
        self.count[i] += 1;
        true
    }

    /// Neighbours of particle i.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.idx[i * self.width..i * self.width + self.count[i] as usize]
    }
}
