//! Vectors generic over the dimension, and the few facts that differ
//! between 2D and 3D.
//!
//! One code serves both dimensions through const generics (`D = 2` or `3`);
//! the dimension is chosen once at the top (`match dim { 2 => .., 3 => .. }`).

/// A D-dimensional vector of f64 (nalgebra, stack allocated).
pub type Vector<const D: usize> = nalgebra::SVector<f64, D>;

/// Volume of one sphere of radius `r`: 2D is a monolayer of spheres, so the
/// mass is always that of a sphere (physics-notes §4).
pub fn sphere_volume(r: f64) -> f64 {
    4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

/// The "occupied measure" of one particle used by the volume fraction
/// rho_v: the disk area pi r^2 in 2D, the sphere volume in 3D.
pub fn particle_measure(dim: usize, r: f64) -> f64 {
    if dim == 2 {
        std::f64::consts::PI * r * r
    } else {
        sphere_volume(r)
    }
}

/// Euclidean norm through `libm::sqrt` (identical bits everywhere).
#[inline]
pub fn norm<const D: usize>(v: &Vector<D>) -> f64 {
    libm::sqrt(v.dot(v))
}

/// The cell of a uniform grid of `n` cells that holds coordinate `x`, at
/// `scale` = n / L: `floor(x * scale)`, the upper edge (and anything
/// beyond, or a rounding just past it) in the last cell, and a negative
/// coordinate in the first (the cast saturates). The one binning rule of
/// the base grid: the recorder counts particles with it and the analyser
/// re-bins frames with it, so a re-simulated count equals the recorded one
/// bit for bit.
#[inline]
pub fn grid_cell(x: f64, scale: f64, n: usize) -> usize {
    ((x * scale) as usize).min(n - 1)
}

#[cfg(test)]
mod tests {
    use super::grid_cell;

    #[test]
    fn a_coordinate_on_or_past_an_edge_falls_in_the_nearest_cell() {
        let (n, l) = (8, 2e-3);
        let scale = n as f64 / l;
        assert_eq!(grid_cell(0.0, scale, n), 0);
        assert_eq!(grid_cell(l / 8.0, scale, n), 1);
        assert_eq!(grid_cell(l - 1e-12, scale, n), 7);
        // The upper wall, beyond it, below zero and NaN: the last or first cell.
        assert_eq!(grid_cell(l, scale, n), 7);
        assert_eq!(grid_cell(3.0 * l, scale, n), 7);
        assert_eq!(grid_cell(-1e-6, scale, n), 0);
        assert_eq!(grid_cell(f64::NAN, scale, n), 0);
    }
}
