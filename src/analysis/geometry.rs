//! Slice geometry: which slices (x ranges) and how many lateral intervals,
//! chosen after the run; how they map onto the recorded base grid; and the
//! binning of positions (the same integer arithmetic as the recorder's, so
//! that both sources give identical counts where both apply).

use crate::error::{metres, num, OutOfRange};
use crate::math::grid_cell;
use serde::{Deserialize, Serialize};

/// Relative tolerance for "on a base-grid box edge" (in units of a box).
pub const ALIGN_TOL: f64 = 1e-6;

/// The requested geometry, as given on the command line (all optional).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GeometrySpec {
    /// Slice centres x_s [m].
    pub slices_at: Option<Vec<f64>>,
    /// Distance between consecutive slices [m]; slices start at x = 0.
    pub slice_spacing: Option<f64>,
    /// Slice width along x [m].
    pub slice_width: Option<f64>,
    /// Lateral intervals n_s across y.
    pub ny: Option<usize>,
    /// Intervals across z (3D only).
    pub nz: Option<usize>,
}

/// The recorded base grid: boxes along x, y[, z] over the whole box.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BaseGrid {
    /// Boxes per axis (2 or 3 entries).
    pub n: Vec<usize>,
    /// Box lengths L_x, L_y[, L_z] [m].
    pub lengths: Vec<f64>,
}

impl BaseGrid {
    /// Dimension.
    pub fn dim(&self) -> usize {
        self.n.len()
    }
    /// Box size along axis `d` [m].
    pub fn cell(&self, d: usize) -> f64 {
        self.lengths[d] / self.n[d] as f64
    }
}

/// One slice: the x range [x_lo, x_hi).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Slice {
    /// Lower edge [m].
    pub x_lo: f64,
    /// Upper edge [m].
    pub x_hi: f64,
}

impl Slice {
    /// Centre x_s [m].
    pub fn center(&self) -> f64 {
        0.5 * (self.x_lo + self.x_hi)
    }
}

/// A resolved geometry: slices (sorted by x, all of one width) and the
/// lateral intervals (ny across y, nz across z; nz = 1 in 2D).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// Dimension of the recording.
    pub dim: usize,
    /// Box lengths [m].
    pub lengths: Vec<f64>,
    /// Slice width [m].
    pub width: f64,
    /// The slices.
    pub slices: Vec<Slice>,
    /// Intervals across y (n_s).
    pub ny: usize,
    /// Intervals across z (1 in 2D).
    pub nz: usize,
}

impl Geometry {
    /// Boxes in total (slices x ny x nz).
    pub fn boxes(&self) -> usize {
        self.slices.len() * self.ny * self.nz
    }
    /// Index of box (slice, iy, iz).
    pub fn index(&self, s: usize, iy: usize, iz: usize) -> usize {
        (s * self.ny + iy) * self.nz + iz
    }
    /// Centre of interval `iy` measured from the channel centre, y - L_y/2 [m].
    pub fn y_from_center(&self, iy: usize) -> f64 {
        let ly = self.lengths[1];
        (iy as f64 + 0.5) * ly / self.ny as f64 - 0.5 * ly
    }
}

fn finite_positive(option: &str, v: f64, limit_hi: Option<(f64, &str)>) -> Result<(), OutOfRange> {
    if !v.is_finite() || v <= 0.0 {
        return Err(OutOfRange::new(
            option,
            num(v),
            "must be a finite length > 0 m",
        ));
    }
    if let Some((hi, what)) = limit_hi {
        if v > hi * (1.0 + 1e-9) {
            return Err(OutOfRange::new(
                option,
                num(v),
                format!("must be at most {what} = {hi} m"),
            ));
        }
    }
    Ok(())
}

/// Resolves a spec against the recording's base grid (its defaults: one
/// slice per base column, the base grid's intervals across y and z).
pub fn resolve(spec: &GeometrySpec, base: &BaseGrid) -> Result<Geometry, OutOfRange> {
    let lx = base.lengths[0];
    if spec.slices_at.is_some() && spec.slice_spacing.is_some() {
        return Err(OutOfRange::new(
            "--slices-at",
            "(given together with --slice-spacing)",
            "give either --slices-at or --slice-spacing, not both",
        ));
    }
    if let Some(w) = spec.slice_width {
        finite_positive("--slice-width", w, Some((lx, "L_x")))?;
    }
    let width = match (spec.slice_width, spec.slice_spacing) {
        (Some(w), _) => w,
        (None, Some(dx)) => dx.min(lx),
        (None, None) => base.cell(0),
    };
    let slices = match (&spec.slices_at, spec.slice_spacing) {
        (Some(xs), _) => slices_at(xs, width, base)?,
        (None, Some(dx)) => slices_every(dx, width, base)?,
        (None, None) => base_columns(base),
    };
    if slices.is_empty() {
        return Err(OutOfRange::new(
            "--slice-width",
            width,
            format!("no slice of this width fits in L_x = {lx} m"),
        ));
    }
    let (ny, nz) = intervals(spec, base)?;
    let boxes = slices.len() as u64 * ny as u64 * nz as u64;
    if boxes > 50_000_000 {
        return Err(OutOfRange::new(
            "--ny",
            ny,
            format!(
                "{} slices x {ny} x {nz} boxes is more than 5e7",
                slices.len()
            ),
        ));
    }
    Ok(Geometry {
        dim: base.dim(),
        lengths: base.lengths.clone(),
        width,
        slices,
        ny,
        nz,
    })
}

/// Slices of `width` centred at `xs` (sorted, duplicates dropped); each
/// must lie inside the box.
fn slices_at(xs: &[f64], width: f64, base: &BaseGrid) -> Result<Vec<Slice>, OutOfRange> {
    let lx = base.lengths[0];
    let tol = ALIGN_TOL * base.cell(0);
    if xs.is_empty() {
        return Err(OutOfRange::new(
            "--slices-at",
            "(empty)",
            "needs at least one x",
        ));
    }
    let mut slices = Vec::with_capacity(xs.len());
    for &x in xs {
        if !x.is_finite() {
            return Err(OutOfRange::new(
                "--slices-at",
                x,
                "must be a finite position [m]",
            ));
        }
        let (lo, hi) = (x - 0.5 * width, x + 0.5 * width);
        if lo < -tol || hi > lx + tol {
            return Err(OutOfRange::new(
                "--slices-at",
                x,
                format!(
                    "the slice [{}, {}] m (width {} m) must lie inside the box [0, L_x = {lx}] m",
                    metres(lo),
                    metres(hi),
                    metres(width)
                ),
            ));
        }
        slices.push(Slice {
            x_lo: lo.max(0.0),
            x_hi: hi.min(lx),
        });
    }
    slices.sort_by(|a, b| a.x_lo.total_cmp(&b.x_lo));
    slices.dedup();
    Ok(slices)
}

/// Slices of `width` starting every `dx` from x = 0, as long as they fit.
fn slices_every(dx: f64, width: f64, base: &BaseGrid) -> Result<Vec<Slice>, OutOfRange> {
    let lx = base.lengths[0];
    let tol = ALIGN_TOL * base.cell(0);
    finite_positive("--slice-spacing", dx, Some((lx, "L_x")))?;
    let mut slices = Vec::new();
    for k in 0u64.. {
        let lo = k as f64 * dx;
        let hi = lo + width;
        if hi > lx + tol {
            break;
        }
        if k >= 1_000_000 {
            return Err(OutOfRange::new(
                "--slice-spacing",
                dx,
                "gives more than 1e6 slices",
            ));
        }
        slices.push(Slice {
            x_lo: lo,
            x_hi: hi.min(lx),
        });
    }
    Ok(slices)
}

/// One slice per base-grid column (the last one ends exactly at L_x).
fn base_columns(base: &BaseGrid) -> Vec<Slice> {
    let nx = base.n[0];
    (0..nx)
        .map(|i| Slice {
            x_lo: i as f64 * base.cell(0),
            x_hi: if i + 1 == nx {
                base.lengths[0]
            } else {
                (i + 1) as f64 * base.cell(0)
            },
        })
        .collect()
}

/// The intervals across y (n_s) and z (1 in 2D), defaulting to the base grid's.
fn intervals(spec: &GeometrySpec, base: &BaseGrid) -> Result<(usize, usize), OutOfRange> {
    let ny = spec.ny.unwrap_or(base.n[1]);
    if ny < 2 {
        return Err(OutOfRange::new(
            "--ny",
            ny,
            "n_s must be >= 2 (mu_i compares intervals across the channel)",
        ));
    }
    if ny > 100_000 {
        return Err(OutOfRange::new("--ny", ny, "must be <= 100000"));
    }
    if base.dim() != 3 {
        return match spec.nz {
            Some(nz) => Err(OutOfRange::new(
                "--nz",
                nz,
                "a 3D option, but this recording is 2D (no z axis)",
            )),
            None => Ok((ny, 1)),
        };
    }
    let nz = spec.nz.unwrap_or(base.n[2]);
    if nz == 0 || nz > 100_000 {
        return Err(OutOfRange::new("--nz", nz, "must be in [1, 100000]"));
    }
    Ok((ny, nz))
}

/// How a geometry maps onto the base grid: per slice the base columns
/// [ia, ib), and the base boxes per interval along y and z.
#[derive(Clone, Debug, PartialEq)]
pub struct BaseMap {
    /// Base columns of each slice.
    pub columns: Vec<(usize, usize)>,
    /// Base boxes per y interval.
    pub per_y: usize,
    /// Base boxes per z interval (1 in 2D).
    pub per_z: usize,
}

pub use crate::error::OffGrid;

/// How a geometry maps onto the base grid, or why it does not.
pub fn base_map(g: &Geometry, base: &BaseGrid) -> Result<BaseMap, OffGrid> {
    let cell = base.cell(0);
    let mut columns = Vec::with_capacity(g.slices.len());
    for (k, s) in g.slices.iter().enumerate() {
        let a = s.x_lo / cell;
        let b = s.x_hi / cell;
        let (ia, ib) = (a.round(), b.round());
        if (a - ia).abs() > ALIGN_TOL || (b - ib).abs() > ALIGN_TOL || ib <= ia {
            return Err(OffGrid::Slice {
                index: k,
                center: s.center(),
                lo: s.x_lo,
                hi: s.x_hi,
                cell,
                boxes: base.n[0],
            });
        }
        columns.push((ia as usize, (ib as usize).min(base.n[0])));
    }
    // Base boxes per interval along axis `d`, if the intervals group whole boxes.
    let per = |option: &'static str, axis: &'static str, d: usize, n: usize| {
        let nb = base.n[d];
        if nb.is_multiple_of(n) {
            Ok(nb / n)
        } else {
            Err(OffGrid::Intervals {
                option,
                n,
                base: nb,
                axis,
            })
        }
    };
    let per_y = per("--ny", "y", 1, g.ny)?;
    let per_z = if g.dim == 3 {
        per("--nz", "z", 2, g.nz)?
    } else {
        1
    };
    Ok(BaseMap {
        columns,
        per_y,
        per_z,
    })
}

/// Bins positions into a geometry's boxes with the recorder's arithmetic:
/// the base-grid index of a coordinate is [`grid_cell`]`(x, n / L, n)`;
/// slices and intervals on base-grid edges are decided on that index, others
/// on the coordinate in base-grid units.
#[derive(Clone, Debug)]
pub struct Binner {
    dim: usize,
    nb: Vec<usize>,
    scale: Vec<f64>,
    /// Slice bounds in base-x units, and whether they are integers.
    bounds: Vec<(f64, f64, bool)>,
    ny: usize,
    nz: usize,
    /// Base boxes per interval, if the intervals align; else the interval scale.
    y_map: AxisMap,
    z_map: AxisMap,
}

#[derive(Clone, Copy, Debug)]
enum AxisMap {
    PerBase(usize),
    Scale(f64),
}

impl Binner {
    /// A binner for `g` against the base grid `base` (same lengths).
    pub fn new(g: &Geometry, base: &BaseGrid) -> Self {
        let dim = g.dim;
        let nb = base.n.clone();
        let scale: Vec<f64> = (0..dim).map(|d| nb[d] as f64 / g.lengths[d]).collect();
        let cell = base.cell(0);
        let bounds = g
            .slices
            .iter()
            .map(|s| {
                let (a, b) = (s.x_lo / cell, s.x_hi / cell);
                let aligned =
                    (a - a.round()).abs() <= ALIGN_TOL && (b - b.round()).abs() <= ALIGN_TOL;
                if aligned {
                    (a.round(), b.round(), true)
                } else {
                    (a, b, false)
                }
            })
            .collect();
        let axis = |d: usize, n: usize| {
            if nb[d].is_multiple_of(n) {
                AxisMap::PerBase(nb[d] / n)
            } else {
                AxisMap::Scale(n as f64 / g.lengths[d])
            }
        };
        Binner {
            dim,
            y_map: axis(1, g.ny),
            z_map: if dim == 3 {
                axis(2, g.nz)
            } else {
                AxisMap::PerBase(1)
            },
            nb,
            scale,
            bounds,
            ny: g.ny,
            nz: g.nz,
        }
    }

    fn lateral(&self, d: usize, v: f64, map: AxisMap, n: usize) -> usize {
        match map {
            AxisMap::PerBase(k) => grid_cell(v, self.scale[d], self.nb[d]) / k,
            AxisMap::Scale(s) => grid_cell(v, s, n),
        }
    }

    /// Calls `f(box index)` for every box holding the point `pos` (a
    /// point lies in several slices where slices overlap).
    pub fn for_each_box(&self, pos: &[f64], mut f: impl FnMut(usize)) {
        let u = (pos[0] * self.scale[0]).clamp(0.0, self.nb[0] as f64);
        let cb = grid_cell(pos[0], self.scale[0], self.nb[0]) as f64;
        // Slices are sorted and of equal width: find the first whose upper
        // edge may exceed u (with one unit of slack) and scan.
        let lo_key = u - 1.0;
        let start = self.bounds.partition_point(|b| b.1 <= lo_key);
        let mut lateral: Option<usize> = None;
        for (s, &(a, b, aligned)) in self.bounds.iter().enumerate().skip(start) {
            if a > u + 1.0 {
                break;
            }
            let v = if aligned {
                cb
            } else {
                u.min(self.nb[0] as f64 - 0.5 * ALIGN_TOL)
            };
            if v >= a && v < b {
                let l = *lateral.get_or_insert_with(|| {
                    let iy = self.lateral(1, pos[1], self.y_map, self.ny);
                    let iz = if self.dim == 3 {
                        self.lateral(2, pos[2], self.z_map, self.nz)
                    } else {
                        0
                    };
                    iy * self.nz + iz
                });
                f(s * self.ny * self.nz + l);
            }
        }
    }
}
