//! Validation of a parsed configuration, one section at a time. Every error
//! names the field, the value and the limit; what `--force` allows comes
//! back as a warning instead.

use super::{range_err, ConfigError, Dim, RunConfig};
use crate::error::num;

type Check = Result<(), ConfigError>;

fn finite(field: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        Err(range_err(field, v, "must be a finite number"))
    }
}

fn positive(field: &str, v: f64) -> Check {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(range_err(field, num(v), "must be > 0"))
    }
}

fn non_negative(field: &str, v: f64) -> Check {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(range_err(field, num(v), "must be >= 0"))
    }
}

/// The largest R_lambda accepted (see `validate_turbulence`).
const MAX_REYNOLDS: f64 = 1e5;
/// The smallest DEM step [s]: a recording's log_time is in whole ns.
const MIN_DT: f64 = 1e-9;
/// The most tracer steps a burn-in may take before the first DEM step.
const MAX_BURN_IN_STEPS: f64 = 1e8;

/// Largest number of base-grid boxes per axis.
const MAX_GRID_PER_AXIS: u32 = 100_000;
/// Largest number of base-grid boxes in all.
const MAX_GRID_BOXES: u64 = 10_000_000;

impl RunConfig {
    /// Checks every value; returns warnings for what `force` allowed.
    pub fn validate(&self, force: bool) -> Result<Vec<String>, ConfigError> {
        let mut warnings = Vec::new();
        self.validate_material()?;
        self.validate_turbulence()?;
        self.validate_domain()?;
        self.validate_particles()?;
        self.validate_numerics(force, &mut warnings)?;
        self.validate_record()?;
        self.validate_tracers()?;
        Ok(warnings)
    }

    fn validate_material(&self) -> Check {
        let m = &self.material;
        positive("material.radius", m.radius)?;
        positive("material.density", m.density)?;
        positive("material.stiffness", m.stiffness)?;
        non_negative("material.damping", m.damping)?;
        positive("material.viscosity", m.viscosity)?;
        positive("material.fluid_density", m.fluid_density)?;
        non_negative("material.drag_coefficient", m.drag_coefficient)
    }

    fn validate_turbulence(&self) -> Check {
        let t = &self.turbulence;
        positive("turbulence.reynolds", t.reynolds)?;
        if t.reynolds > MAX_REYNOLDS {
            return Err(range_err(
                "turbulence.reynolds",
                num(t.reynolds),
                format!("must be at most {MAX_REYNOLDS:e}: the tracer model's constants are fitted to R_lambda up to ~1e3, and t_eta falls as R^-3 (the paper's sweep is 50 ... 1000)"),
            ));
        }
        if t.dissipation_fluctuations && self.derived().sigma_chi2 < 0.0 {
            return Err(range_err(
                "turbulence.reynolds",
                t.reynolds,
                "must be >= 3.41 so that sigma_chi^2 = -0.354 + 0.289 ln R >= 0 (or set turbulence.dissipation_fluctuations = false)",
            ));
        }
        finite("turbulence.burn_in", t.burn_in)?;
        if t.burn_in < 3.0 {
            return Err(range_err(
                "turbulence.burn_in",
                t.burn_in,
                "must be >= 3 (units of T_chi)",
            ));
        }
        if !t.enabled {
            return Ok(());
        }
        let d = self.derived();
        let dt = self.numerics.dt;
        if t.sde_every.is_none() && 0.1 * d.t_eta < dt {
            return Err(range_err(
                "turbulence.reynolds",
                num(t.reynolds),
                format!(
                    "the tracer SDE needs a step h <= 0.1 t_eta = {:e} s at this R_lambda, below numerics.dt = {dt:e} s; lower numerics.dt",
                    0.1 * d.t_eta
                ),
            ));
        }
        let h = self.sde_every() as f64 * dt;
        let burn = (t.burn_in * d.t_chi / h).ceil();
        if burn > MAX_BURN_IN_STEPS {
            return Err(range_err(
                "turbulence.burn_in",
                num(t.burn_in),
                format!(
                    "the burn-in of {} T_chi = {:e} s takes {burn:e} tracer steps of h = {h:e} s; at most {MAX_BURN_IN_STEPS:e} (raise numerics.dt or turbulence.tracer_every)",
                    t.burn_in,
                    t.burn_in * d.t_chi
                ),
            ));
        }
        Ok(())
    }

    fn validate_domain(&self) -> Check {
        let min_len = 4.0 * 2.0 * self.material.radius;
        let mut lengths = vec![("domain.lx", self.domain.lx), ("domain.ly", self.domain.ly)];
        lengths.extend(self.domain.lz().map(|z| ("domain.lz", z)));
        for &(f, v) in &lengths {
            positive(f, v)?;
        }
        for (f, v) in lengths {
            if v < min_len {
                return Err(range_err(
                    f,
                    num(v),
                    format!("must be at least 4 particle diameters ({min_len:e} m)"),
                ));
            }
        }
        Ok(())
    }

    fn validate_particles(&self) -> Check {
        let rv = self.particles.volume_fraction;
        finite("particles.volume_fraction", rv)?;
        let lim = self.insertion_limit();
        if !(rv > 0.0 && rv <= lim) {
            return Err(range_err(
                "particles.volume_fraction",
                rv,
                format!(
                    "must be in (0, {lim}] (random non-overlapping insertion jams above {lim} in {}D)",
                    self.dim()
                ),
            ));
        }
        Ok(())
    }

    fn validate_numerics(&self, force: bool, warnings: &mut Vec<String>) -> Check {
        let dt = self.numerics.dt;
        positive("numerics.dt", dt)?;
        if dt < MIN_DT {
            return Err(range_err(
                "numerics.dt",
                num(dt),
                format!("must be at least {MIN_DT:e} s: recordings time their messages in whole nanoseconds, so finer steps cannot be told apart"),
            ));
        }
        positive("numerics.skin", self.numerics.skin)?;
        if !self.physics.contacts {
            return Ok(());
        }
        let m = &self.material;
        let tc = m.contact_time().ok_or_else(|| {
            range_err(
                "material.damping",
                m.damping,
                "contact is overdamped: need (gamma0/m)^2 < 2k/m",
            )
        })?;
        let limit = tc / 10.0;
        if dt > limit {
            if !force {
                return Err(range_err(
                    "numerics.dt",
                    dt,
                    format!("must be <= t_c/10 = {limit:e} s (t_c = {tc:e} s); use --force to run anyway"),
                ));
            }
            warnings.push(format!(
                "warning: numerics.dt = {dt:e} exceeds t_c/10 = {limit:e} s (t_c = {tc:e} s); continuing because of --force"
            ));
        }
        Ok(())
    }

    fn validate_record(&self) -> Check {
        self.cadences()?;
        let dim = self.dim().n();
        let grid = &self.record.grid;
        if grid.len() < dim {
            return Err(range_err(
                "record.grid",
                format!("{grid:?}"),
                format!(
                    "needs {dim} entries (boxes along x, y{})",
                    if self.dim() == Dim::Three { ", z" } else { "" }
                ),
            ));
        }
        for (k, &g) in grid.iter().take(dim).enumerate() {
            if g == 0 || g > MAX_GRID_PER_AXIS {
                return Err(range_err(
                    &format!("record.grid[{k}]"),
                    g,
                    format!("must be in [1, {MAX_GRID_PER_AXIS}]"),
                ));
            }
        }
        let boxes: u64 = grid.iter().take(dim).map(|&g| g as u64).product();
        if boxes > MAX_GRID_BOXES {
            return Err(range_err(
                "record.grid",
                format!("{grid:?}"),
                "at most 1e7 boxes",
            ));
        }
        Ok(())
    }

    fn validate_tracers(&self) -> Check {
        let n = self.expected_particles();
        if let Some(p) = self.turbulence.pool_size {
            if (p as f64) < 2.0 * n {
                return Err(range_err(
                    "turbulence.pool_size",
                    p,
                    format!("must be at least 2N = {}", (2.0 * n).ceil()),
                ));
            }
        }
        if let Some(k) = self.turbulence.sde_every {
            let te = self.derived().t_eta;
            if k == 0 {
                return Err(range_err("turbulence.tracer_every", k, "must be >= 1"));
            }
            let h = k as f64 * self.numerics.dt;
            if h > 0.1 * te * (1.0 + 1e-12) {
                return Err(range_err(
                    "turbulence.tracer_every",
                    k,
                    format!(
                        "tracer step {h:e} s must be <= 0.1 t_eta = {:e} s",
                        0.1 * te
                    ),
                ));
            }
        }
        Ok(())
    }
}
