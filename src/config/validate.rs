//! Validation of a parsed configuration. Every error names the field, the
//! value and the limit; what `--force` allows comes back as a warning
//! instead.
//!
//! The checks run in dependency order: first each input's own range, then
//! every derived quantity once all of its inputs have passed. So an error
//! names the input at fault, not a later quantity that merely uses it (a
//! tracer step of zero is `turbulence.tracer_every`, not the burn-in it
//! would make infinite; a radius so small that the mass underflows is
//! `material.radius`, not the damping of a contact that then looks
//! overdamped), and its advice is one that can work. Numbers in messages
//! go through [`num`], so no error prints three hundred digits.

use super::{range_err, Dim, RunConfig};
use crate::error::{num, ConfigError};
use crate::params::{Derived, Material};

type Check = Result<(), ConfigError>;

fn finite(field: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        Err(range_err(field, num(v), "must be a finite number"))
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

/// Whether a derived quantity can be computed with: positive, finite and
/// normal (not underflowed to zero or a subnormal, where every further
/// product and quotient loses its meaning).
fn usable(x: f64) -> bool {
    x.is_normal() && x > 0.0
}

/// The largest R_lambda accepted (see `validate_turbulence`).
const MAX_REYNOLDS: f64 = 1e5;
/// The smallest DEM step [s]: a recording's log_time is in whole ns.
const MIN_DT: f64 = 1e-9;
/// The most tracer steps a burn-in may take before the first DEM step.
const MAX_BURN_IN_STEPS: f64 = 1e8;

/// The longest coarse step of the multistep integrator [DEM steps].
pub const MAX_COARSE_STEPS: u64 = 1 << 20;

/// The largest Verlet skin [particle radii]. The skin never changes a
/// result; it trades list rebuilds (one whenever a particle has moved
/// skin/2) for candidates, about rho_v (2 + skin)^D per particle. The speed
/// is best near 1 (BENCHMARKS.md, flat from 0.6 to 1.2) and falls beyond:
/// at 10 the list already holds 25 (2D) to 125 (3D) times the candidates
/// of the default 0.4, and at 1e308 it held every pair (N^2, 2.7 GB for
/// 20,000 particles).
pub const MAX_SKIN: f64 = 10.0;
/// The most particles a box may hold at steady state: particle indices in
/// the neighbour structures are 32-bit, and the default pool of 2N tracers
/// (32-bit indices too) must fit as well.
pub const MAX_PARTICLES: f64 = (u32::MAX / 2) as f64;
/// The largest tracer pool: particles refer to their tracer by a 32-bit index.
pub const MAX_POOL: usize = u32::MAX as usize;
/// The most cells of the neighbour grid: cell indices are 32-bit, one
/// value reserved for removed particles.
pub const MAX_CELLS: f64 = (u32::MAX - 1) as f64;

/// Largest number of base-grid boxes per axis.
const MAX_GRID_PER_AXIS: u32 = 100_000;
/// Largest number of base-grid boxes in all.
const MAX_GRID_BOXES: u64 = 10_000_000;

/// The material field `field` of `m` (for the fields [`blame`] weighs).
fn material_value(m: &Material, field: &str) -> f64 {
    match field {
        "material.radius" => m.radius,
        "material.density" => m.density,
        "material.stiffness" => m.stiffness,
        "material.damping" => m.damping,
        "material.viscosity" => m.viscosity,
        _ => f64::NAN,
    }
}

/// `m` with the paper's value of `field`.
fn with_paper_value(m: &Material, field: &str) -> Material {
    let p = Material::default();
    let mut x = m.clone();
    match field {
        "material.radius" => x.radius = p.radius,
        "material.density" => x.density = p.density,
        "material.stiffness" => x.stiffness = p.stiffness,
        "material.damping" => x.damping = p.damping,
        "material.viscosity" => x.viscosity = p.viscosity,
        _ => {}
    }
    x
}

/// Which of the material `fields` a failed derived quantity is blamed on:
/// the first whose paper value alone would make `ok` hold (the one the
/// user moved out of range), else the first. A derived quantity depends on
/// several inputs, each within its own range, so this names the one to
/// change rather than the last one the formula happens to use.
fn blame<'a>(m: &Material, fields: &[&'a str], ok: impl Fn(&Material) -> bool) -> &'a str {
    fields
        .iter()
        .copied()
        .find(|f| ok(&with_paper_value(m, f)))
        .unwrap_or(fields[0])
}

/// The contact time t_c of `m`, if it is a usable number.
fn usable_contact_time(m: &Material) -> Option<f64> {
    m.contact_time().filter(|&t| usable(t))
}

/// Whether the Reynolds-dependent scales of `d` can be computed with.
fn usable_scales(d: &Derived) -> bool {
    [
        d.mean_velocity,
        d.sigma_u2,
        d.mean_dissipation,
        d.tau_eta,
        d.t_eta,
        d.t_chi,
    ]
    .iter()
    .all(|&x| usable(x))
}

impl RunConfig {
    /// Checks every value; returns warnings for what `force` allowed.
    pub fn validate(&self, force: bool) -> Result<Vec<String>, ConfigError> {
        let mut warnings = Vec::new();
        self.validate_material()?;
        self.validate_turbulence()?;
        self.validate_domain()?;
        self.validate_particles()?;
        self.validate_numerics()?;
        self.validate_tracers()?;
        self.validate_contact_step(force, &mut warnings)?;
        self.validate_tracer_step()?;
        self.validate_record()?;
        Ok(warnings)
    }

    /// The material's own ranges, then the particle mass and (with
    /// contacts) the contact time they give.
    fn validate_material(&self) -> Check {
        let m = &self.material;
        positive("material.radius", m.radius)?;
        positive("material.density", m.density)?;
        positive("material.stiffness", m.stiffness)?;
        non_negative("material.damping", m.damping)?;
        positive("material.viscosity", m.viscosity)?;
        positive("material.fluid_density", m.fluid_density)?;
        non_negative("material.drag_coefficient", m.drag_coefficient)?;
        let mass = m.mass();
        if !usable(mass) {
            let f = blame(m, &["material.radius", "material.density"], |x| {
                usable(x.mass())
            });
            return Err(range_err(
                f,
                num(material_value(m, f)),
                format!(
                    "gives a particle mass rho_i (4/3) pi r^3 = {} kg, which must be a positive normal number (every force is divided by it)",
                    num(mass)
                ),
            ));
        }
        if !self.physics.contacts || usable_contact_time(m).is_some() {
            return Ok(());
        }
        let w2 = 2.0 * m.stiffness / mass - (m.damping / mass).powi(2);
        let ok = |x: &Material| usable_contact_time(x).is_some();
        if w2.is_finite() && w2 <= 0.0 {
            // Overdamped: the damping's fault unless the paper's damping
            // is overdamped too (then the mass or stiffness moved).
            let fields = [
                "material.damping",
                "material.radius",
                "material.density",
                "material.stiffness",
            ];
            let f = blame(m, &fields, ok);
            return Err(range_err(
                f,
                num(material_value(m, f)),
                format!(
                    "the contact is overdamped: gamma0 must be < sqrt(2 k m) = {:e} kg/s (material.damping = {} kg/s, material.stiffness = {} kg/s^2, particle mass m = {mass:e} kg)",
                    libm::sqrt(2.0 * m.stiffness * mass),
                    num(m.damping),
                    num(m.stiffness),
                ),
            ));
        }
        let fields = [
            "material.stiffness",
            "material.radius",
            "material.density",
            "material.damping",
        ];
        let f = blame(m, &fields, ok);
        Err(range_err(
            f,
            num(material_value(m, f)),
            format!(
                "gives no usable contact time t_c = pi / sqrt(2k/m - (gamma0/m)^2) (2k/m = {:e}, (gamma0/m)^2 = {:e} with m = {mass:e} kg)",
                2.0 * m.stiffness / mass,
                (m.damping / mass).powi(2)
            ),
        ))
    }

    /// R_lambda and the burn-in, then the scales R_lambda gives.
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
                num(t.reynolds),
                "must be >= 3.41 so that sigma_chi^2 = -0.354 + 0.289 ln R >= 0 (or set turbulence.dissipation_fluctuations = false)",
            ));
        }
        finite("turbulence.burn_in", t.burn_in)?;
        if t.burn_in < 3.0 {
            return Err(range_err(
                "turbulence.burn_in",
                num(t.burn_in),
                "must be >= 3 (units of T_chi)",
            ));
        }
        // <u_s> sets the inflow and the transit time even without the
        // tracers, so the scales must be numbers in every run.
        let d = self.derived();
        if !usable_scales(&d) {
            let viscosity_only = usable_scales(&Derived::new(
                t.reynolds,
                &with_paper_value(&self.material, "material.viscosity"),
            ));
            let (f, v) = if viscosity_only {
                ("material.viscosity", self.material.viscosity)
            } else {
                ("turbulence.reynolds", t.reynolds)
            };
            return Err(range_err(
                f,
                num(v),
                format!(
                    "gives <u_s> = {:e} m/s, <eps> = {:e} m^2/s^3, t_eta = {:e} s, T_chi = {:e} s: each must be a positive normal number",
                    d.mean_velocity, d.mean_dissipation, d.t_eta, d.t_chi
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

    /// The box's lengths for a message, `0.002 x 0.0005 m`.
    pub(super) fn lengths_text(&self) -> String {
        let l: Vec<String> = self.domain.lengths().into_iter().map(num).collect();
        format!("{} m", l.join(" x "))
    }

    fn validate_particles(&self) -> Check {
        let rv = self.particles.volume_fraction;
        finite("particles.volume_fraction", rv)?;
        let lim = self.insertion_limit();
        if !(rv > 0.0 && rv <= lim) {
            return Err(range_err(
                "particles.volume_fraction",
                num(rv),
                format!(
                    "must be in (0, {lim}] (random non-overlapping insertion jams above {lim} in {}D)",
                    self.dim()
                ),
            ));
        }
        let n = self.expected_particles();
        if n.is_nan() || n > MAX_PARTICLES {
            let limit = format!(
                "holds N = {n:.3e} particles of radius {} m at rho_v = {}; at most {MAX_PARTICLES:.3e} (particle and tracer indices are 32-bit)",
                num(self.material.radius),
                num(rv)
            );
            let mut paper_radius = self.clone();
            paper_radius.material.radius = Material::default().radius;
            if paper_radius.expected_particles() <= MAX_PARTICLES {
                return Err(range_err(
                    "material.radius",
                    num(self.material.radius),
                    format!("the box {} {limit}", self.lengths_text()),
                ));
            }
            return Err(range_err(
                "domain",
                self.lengths_text(),
                format!("{limit}: use a smaller box"),
            ));
        }
        Ok(())
    }

    /// The DEM step and the skin, then the neighbour grid they give.
    fn validate_numerics(&self) -> Check {
        let dt = self.numerics.dt;
        positive("numerics.dt", dt)?;
        if dt < MIN_DT {
            return Err(range_err(
                "numerics.dt",
                num(dt),
                format!("must be at least {MIN_DT:e} s: recordings time their messages in whole nanoseconds, so finer steps cannot be told apart"),
            ));
        }
        let skin = self.numerics.skin;
        positive("numerics.skin", skin)?;
        let r = self.material.radius;
        let names = ["L_x", "L_y", "L_z"];
        let (k, shortest) =
            self.domain
                .lengths()
                .into_iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |a, (k, l)| if l < a.1 { (k, l) } else { a },
                );
        // The list's cutoff (2 + skin) r beyond the shortest side would
        // make that side one cell wide: every pair across it a candidate.
        let in_box = shortest / r - 2.0;
        if skin > MAX_SKIN.min(in_box) {
            let why = if in_box < MAX_SKIN {
                format!(
                    "must be at most {} particle radii here, so that the neighbour cutoff (2 + skin) r stays within the shortest box side {} = {} m",
                    num(in_box),
                    names[k],
                    num(shortest)
                )
            } else {
                format!(
                    "must be at most {MAX_SKIN} particle radii: the skin never changes a result, it only trades list rebuilds for neighbour candidates (about rho_v (2 + skin)^D per particle), and the speed is best near 1 (BENCHMARKS.md)"
                )
            };
            return Err(range_err("numerics.skin", num(skin), why));
        }
        match (self.numerics.integrator, self.numerics.coarse_steps) {
            (super::Integrator::Fixed, Some(m)) => {
                return Err(range_err(
                    "numerics.coarse_steps",
                    m,
                    "is only used by the multistep integrator: set numerics.integrator = \"multistep\" or leave it out",
                ))
            }
            (super::Integrator::Multistep, Some(m)) if !(1..=MAX_COARSE_STEPS).contains(&m) => {
                return Err(range_err(
                    "numerics.coarse_steps",
                    m,
                    format!("must be between 1 and {MAX_COARSE_STEPS} DEM steps (a free flight longer than that saves nothing: every recorded cadence and tracer update ends one)"),
                ))
            }
            _ => {}
        }
        if self.physics.contacts {
            let cells = self.neighbour_cells();
            if cells > MAX_CELLS {
                return Err(range_err(
                    "domain",
                    self.lengths_text(),
                    format!(
                        "its neighbour grid of cells at least (2 + numerics.skin) r = {:e} m wide has {cells:.3e} cells; at most {MAX_CELLS:.3e} (cell indices are 32-bit): use a smaller box or a larger numerics.skin (up to {MAX_SKIN})",
                        (2.0 + skin) * r
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The tracer inputs: the SDE's cadence and the pool.
    fn validate_tracers(&self) -> Check {
        if self.turbulence.sde_every == Some(0) {
            return Err(range_err("turbulence.tracer_every", 0, "must be >= 1"));
        }
        let n = self.expected_particles();
        if let Some(p) = self.turbulence.pool_size {
            if (p as f64) < 2.0 * n {
                return Err(range_err(
                    "turbulence.pool_size",
                    p,
                    format!("must be at least 2N = {}", num((2.0 * n).ceil())),
                ));
            }
            if p > MAX_POOL {
                return Err(range_err(
                    "turbulence.pool_size",
                    p,
                    format!("must be at most {MAX_POOL} (particles refer to their tracer by a 32-bit index)"),
                ));
            }
        }
        Ok(())
    }

    /// The DEM step against the contact time t_c (with contacts).
    fn validate_contact_step(&self, force: bool, warnings: &mut Vec<String>) -> Check {
        if !self.physics.contacts {
            return Ok(());
        }
        let dt = self.numerics.dt;
        let m = &self.material;
        // validate_material made sure it is a number.
        let Some(tc) = usable_contact_time(m) else {
            return Ok(());
        };
        let limit = tc / 10.0;
        if dt <= limit {
            return Ok(());
        }
        if force {
            warnings.push(format!(
                "warning: numerics.dt = {} exceeds t_c/10 = {limit:e} s (t_c = {tc:e} s); continuing because of --force",
                num(dt)
            ));
            return Ok(());
        }
        if limit < MIN_DT {
            // No step can be lowered that far: the material is at fault.
            let fields = [
                "material.radius",
                "material.stiffness",
                "material.density",
                "material.damping",
            ];
            let f = blame(m, &fields, |x| {
                usable_contact_time(x).is_some_and(|t| t / 10.0 >= MIN_DT)
            });
            return Err(range_err(
                f,
                num(material_value(m, f)),
                format!(
                    "gives a contact time t_c = {tc:e} s: numerics.dt must be <= t_c/10 = {limit:e} s, below its smallest value {MIN_DT:e} s, so no step resolves the contact; change the material, set physics.contacts = false, or use --force"
                ),
            ));
        }
        Err(range_err(
            "numerics.dt",
            num(dt),
            format!("must be <= t_c/10 = {limit:e} s (t_c = {tc:e} s); use --force to run anyway"),
        ))
    }

    /// The tracer step h = tracer_every dt against 0.1 t_eta, and the
    /// number of such steps the burn-in takes.
    fn validate_tracer_step(&self) -> Check {
        let t = &self.turbulence;
        let d = self.derived();
        let dt = self.numerics.dt;
        let h_max = 0.1 * d.t_eta;
        let tol = 1.0 + 1e-12;
        // Not even a tracer step of one DEM step is fine enough (the
        // error of the R_lambda that sets t_eta, or of the dt).
        let too_coarse = || {
            let advice = if h_max < MIN_DT {
                format!(
                    "below the smallest numerics.dt {MIN_DT:e} s (with material.viscosity = {} m^2/s); lower turbulence.reynolds or set turbulence.enabled = false",
                    num(self.material.viscosity)
                )
            } else {
                format!(
                    "below numerics.dt = {} s; lower numerics.dt to at most {h_max:e} s",
                    num(dt)
                )
            };
            range_err(
                "turbulence.reynolds",
                num(t.reynolds),
                format!("the tracer SDE needs a step h <= 0.1 t_eta = {h_max:e} s at this R_lambda, {advice}"),
            )
        };
        match t.sde_every {
            None if t.enabled && h_max < dt => return Err(too_coarse()),
            Some(k) if k as f64 * dt > h_max * tol => {
                if dt > h_max * tol {
                    return Err(too_coarse());
                }
                let h = k as f64 * dt;
                return Err(range_err(
                    "turbulence.tracer_every",
                    k,
                    format!(
                        "tracer step {h:e} s must be <= 0.1 t_eta = {h_max:e} s: at most {} at numerics.dt = {} s",
                        num((h_max * tol / dt).floor()),
                        num(dt)
                    ),
                ));
            }
            _ => {}
        }
        if !t.enabled {
            return Ok(());
        }
        let h = self.sde_every() as f64 * dt;
        let burn_time = t.burn_in * d.t_chi;
        let burn = (burn_time / h).ceil();
        if burn > MAX_BURN_IN_STEPS {
            // The tracer_every that would fit, if one within 0.1 t_eta does.
            let need = (burn_time / (MAX_BURN_IN_STEPS * dt)).ceil();
            let most = (h_max * tol / dt).floor();
            if t.sde_every.is_some() && need <= most {
                return Err(range_err(
                    "turbulence.tracer_every",
                    t.sde_every.unwrap_or(1),
                    format!(
                        "gives a tracer step h = {h:e} s, and the burn-in of {} T_chi = {burn_time:e} s would take {burn:e} of them; at most {MAX_BURN_IN_STEPS:e}: raise turbulence.tracer_every to at least {} (h <= 0.1 t_eta allows up to {})",
                        num(t.burn_in),
                        num(need),
                        num(most)
                    ),
                ));
            }
            return Err(range_err(
                "turbulence.burn_in",
                num(t.burn_in),
                format!(
                    "the burn-in of {} T_chi = {burn_time:e} s takes {burn:e} tracer steps of h = {h:e} s; at most {MAX_BURN_IN_STEPS:e}: lower turbulence.burn_in to at most {} T_chi",
                    num(t.burn_in),
                    num(((MAX_BURN_IN_STEPS * h / d.t_chi) * 1e3).floor() / 1e3)
                ),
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
}
