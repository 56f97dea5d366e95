//! Run configuration: TOML (serde) with presets, `--set key=value`
//! overrides, and validation whose errors name the field, the value and the
//! limit.

use crate::math::particle_measure;
use crate::params::{Derived, Material};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The built-in presets: (name, TOML text).
pub const PRESETS: [(&str, &str); 3] = [
    ("quick-2d", include_str!("../presets/quick-2d.toml")),
    ("paper-2d", include_str!("../presets/paper-2d.toml")),
    ("paper-3d", include_str!("../presets/paper-3d.toml")),
];

/// A configuration problem, always naming the field, the value and the limit.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ConfigError {
    /// A value outside its allowed range.
    #[error("{field} = {value} is out of range: {limit}")]
    OutOfRange {
        /// Dotted key, e.g. `material.radius`.
        field: String,
        /// The offending value as text.
        value: String,
        /// The limit it violates, in words.
        limit: String,
    },
    /// Text that is not valid TOML or does not match the schema (unknown key, wrong type).
    #[error("invalid configuration: {0}")]
    Parse(String),
    /// An unknown preset name.
    #[error("unknown preset '{0}' (known: quick-2d, paper-2d, paper-3d)")]
    UnknownPreset(String),
    /// A malformed `--set` override.
    #[error("bad override '{0}': expected key=value, e.g. turbulence.reynolds=300")]
    BadOverride(String),
}

fn range_err(field: &str, value: impl std::fmt::Display, limit: impl Into<String>) -> ConfigError {
    ConfigError::OutOfRange {
        field: field.to_string(),
        value: value.to_string(),
        limit: limit.into(),
    }
}

/// How the channel starts.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Initial {
    /// Empty channel, filled by the inflow (the paper's set-up).
    Empty,
    /// Pre-filled random non-overlapping state at rho_v, to reach steady state sooner.
    Filled,
}

/// Drag law between particle and fluid.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum DragLaw {
    /// The paper's quadratic drag, 1/tau = (3/8) rho_f C_D |u_s - v| / (rho_i r).
    Quadratic,
    /// Linear Stokes drag with tau = tau_i (a control).
    Stokes,
    /// No drag at all (a control; particles fly ballistically).
    None,
}

/// The simulated box [m]; `lz` only in 3D.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Domain {
    /// Channel length along the flow, L_x.
    pub lx: f64,
    /// Lateral width, L_y (species 1 enters in y < L_y/2).
    pub ly: f64,
    /// Depth L_z (3D only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lz: Option<f64>,
}

/// Turbulence-model settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TurbulenceConfig {
    /// Taylor-scale Reynolds number R_lambda.
    pub reynolds: f64,
    /// Whether the stochastic fluid velocity is on (off: u_s = <u_s>).
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Whether eps fluctuates (false sets sigma_chi = 0: Sawford's model).
    #[serde(default = "yes")]
    pub dissipation_fluctuations: bool,
    /// Tracers in the pool; at least 2N (N the steady-state particle count).
    /// Default: 2N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pool_size: Option<usize>,
    /// Tracer step as a multiple of the DEM step; default: the largest
    /// multiple not above 0.1 t_eta(<eps>).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracer_every: Option<u64>,
    /// Burn-in of the tracer pool before the first step, in units of T_chi (>= 3).
    #[serde(default = "three")]
    pub burn_in: f64,
}

/// Particle settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParticlesConfig {
    /// Target volume (2D: area) fraction rho_v.
    pub volume_fraction: f64,
    /// Empty channel or pre-filled.
    #[serde(default = "empty")]
    pub initial: Initial,
}

/// Switches for control runs.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Particle-particle contacts on or off.
    #[serde(default = "yes")]
    pub contacts: bool,
    /// The drag law.
    #[serde(default = "quadratic")]
    pub drag: DragLaw,
    /// Inflow at x = 0 on or off (off: a closed population, for controls and tests).
    #[serde(default = "yes")]
    pub inflow: bool,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        PhysicsConfig {
            contacts: true,
            drag: DragLaw::Quadratic,
            inflow: true,
        }
    }
}

/// Numerical settings.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NumericsConfig {
    /// DEM time step [s]; at most t_c/10 unless forced.
    pub dt: f64,
    /// Verlet-list skin in particle radii. It changes speed only, never results.
    #[serde(default = "skin")]
    pub skin: f64,
}

fn yes() -> bool {
    true
}
fn three() -> f64 {
    3.0
}
fn empty() -> Initial {
    Initial::Empty
}
fn quadratic() -> DragLaw {
    DragLaw::Quadratic
}
fn skin() -> f64 {
    0.4
}

/// What a recording contains and how often (all in DEM steps).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// `/particles` frames every this many steps.
    #[serde(default = "d_frame")]
    pub frame_every: u64,
    /// `/tracers` frames every this many steps.
    #[serde(default = "d_frame")]
    pub tracer_every: u64,
    /// `/slices` and `/diagnostics` once per window of this many steps.
    #[serde(default = "d_window")]
    pub slice_window: u64,
    /// Base-grid counts sampled every this many steps. The default, 50
    /// steps (5 us at dt = 1e-7 s: a particle moves 0.2 r at <u_s>), keeps
    /// samples close against any box width while the sampling pass, which
    /// visits every particle, stays a small part of a recorded run.
    #[serde(default = "d_sample")]
    pub sample_every: u64,
    /// `/checkpoint` every this many steps (a multiple of `slice_window`,
    /// so that no accumulator is ever half full at a checkpoint).
    #[serde(default = "d_frame")]
    pub checkpoint_every: u64,
    /// Base grid of the slice counts: boxes along x, y (and z in 3D).
    #[serde(default = "d_grid")]
    pub grid: Vec<u32>,
}

fn d_frame() -> u64 {
    10_000
}
fn d_window() -> u64 {
    1_000
}
fn d_sample() -> u64 {
    50
}
fn d_grid() -> Vec<u32> {
    vec![50, 20, 4]
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            frame_every: d_frame(),
            tracer_every: d_frame(),
            slice_window: d_window(),
            sample_every: d_sample(),
            checkpoint_every: d_frame(),
            grid: d_grid(),
        }
    }
}

impl RecordConfig {
    /// Checks cadences and the grid for dimension `dim`.
    pub fn validate(&self, dim: usize) -> Result<(), ConfigError> {
        for (f, v) in [
            ("record.frame_every", self.frame_every),
            ("record.tracer_every", self.tracer_every),
            ("record.slice_window", self.slice_window),
            ("record.sample_every", self.sample_every),
            ("record.checkpoint_every", self.checkpoint_every),
        ] {
            if v == 0 {
                return Err(range_err(f, v, "must be >= 1"));
            }
        }
        if !self.slice_window.is_multiple_of(self.sample_every) {
            return Err(range_err(
                "record.slice_window",
                self.slice_window,
                format!(
                    "must be a multiple of record.sample_every = {}",
                    self.sample_every
                ),
            ));
        }
        if !self.checkpoint_every.is_multiple_of(self.slice_window) {
            return Err(range_err(
                "record.checkpoint_every",
                self.checkpoint_every,
                format!(
                    "must be a multiple of record.slice_window = {}",
                    self.slice_window
                ),
            ));
        }
        if self.grid.len() < dim {
            return Err(range_err(
                "record.grid",
                format!("{:?}", self.grid),
                format!(
                    "needs {dim} entries (boxes along x, y{})",
                    if dim == 3 { ", z" } else { "" }
                ),
            ));
        }
        for (k, &g) in self.grid.iter().take(dim).enumerate() {
            if g == 0 || g > 100_000 {
                return Err(range_err(
                    &format!("record.grid[{k}]"),
                    g,
                    "must be in [1, 100000]",
                ));
            }
        }
        let boxes: u64 = self.grid.iter().take(dim).map(|&g| g as u64).product();
        if boxes > 10_000_000 {
            return Err(range_err(
                "record.grid",
                format!("{:?}", self.grid),
                "at most 1e7 boxes",
            ));
        }
        Ok(())
    }
}

/// A complete run configuration.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Dimension, 2 or 3.
    pub dim: usize,
    /// Master seed of every random stream.
    pub seed: u64,
    /// The box.
    pub domain: Domain,
    /// Material constants (default: the paper's).
    #[serde(default)]
    pub material: Material,
    /// Turbulence model.
    pub turbulence: TurbulenceConfig,
    /// Particles.
    pub particles: ParticlesConfig,
    /// Control switches.
    #[serde(default)]
    pub physics: PhysicsConfig,
    /// Numerics.
    pub numerics: NumericsConfig,
    /// Recording cadences (used by `record`, ignored by `run`).
    #[serde(default)]
    pub record: RecordConfig,
}

/// Parses a `--set` value: a TOML literal if it is one (number, bool,
/// quoted string, array), otherwise a bare string.
fn parse_value(text: &str) -> toml::Value {
    let wrapped = format!("v = {text}");
    match wrapped.parse::<toml::Table>() {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(text.into())),
        Err(_) => toml::Value::String(text.to_string()),
    }
}

/// Applies `key.path=value` to a TOML table, creating tables on the way.
fn apply_override(table: &mut toml::Table, item: &str) -> Result<(), ConfigError> {
    let (key, value) = item
        .split_once('=')
        .ok_or_else(|| ConfigError::BadOverride(item.to_string()))?;
    let parts: Vec<&str> = key.trim().split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(ConfigError::BadOverride(item.to_string()));
    }
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(tt) => tt,
            _ => {
                return Err(ConfigError::BadOverride(format!(
                    "{item} ({p} is not a table)"
                )))
            }
        };
    }
    t.insert(
        parts[parts.len() - 1].to_string(),
        parse_value(value.trim()),
    );
    Ok(())
}

impl RunConfig {
    /// The TOML of a named preset.
    pub fn preset_text(name: &str) -> Result<&'static str, ConfigError> {
        PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, t)| *t)
            .ok_or_else(|| ConfigError::UnknownPreset(name.to_string()))
    }

    /// Parses TOML text, applies overrides, and deserialises strictly
    /// (unknown keys are an error).
    pub fn from_toml_with(text: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ConfigError::Parse(e.to_string()))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        // A partial [material] table (e.g. `--set material.radius=...` on a
        // preset that has none) takes the paper's values for the keys it
        // omits; `Material` itself has no per-field defaults.
        if let Some(toml::Value::Table(mt)) = table.get_mut("material") {
            if let Ok(toml::Value::Table(def)) = toml::Value::try_from(Material::default()) {
                for (k, v) in def {
                    mt.entry(k).or_insert(v);
                }
            }
        }
        let cfg: RunConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse(e.to_string()))?;
        Ok(cfg)
    }

    /// A preset with overrides.
    pub fn preset(name: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        Self::from_toml_with(Self::preset_text(name)?, overrides)
    }

    /// The configuration as TOML (round-trips through `from_toml_with`).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// Parameters derived from R_lambda.
    pub fn derived(&self) -> Derived {
        Derived::new(self.turbulence.reynolds, &self.material)
    }

    /// BLAKE3 of the canonical TOML of the configuration (hex, 16 bytes):
    /// recordings carry it, and resume compares it.
    pub fn hash_hex(&self) -> String {
        let h = blake3::hash(self.to_toml().as_bytes());
        h.as_bytes()[..16]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Box volume (2D: area) Lx Ly [Lz].
    pub fn box_measure(&self) -> f64 {
        self.domain.lx
            * self.domain.ly
            * if self.dim == 3 {
                self.domain.lz.unwrap_or(0.0)
            } else {
                1.0
            }
    }

    /// Inflow cross-section: Ly in 2D, Ly Lz in 3D.
    pub fn cross_section(&self) -> f64 {
        self.domain.ly
            * if self.dim == 3 {
                self.domain.lz.unwrap_or(0.0)
            } else {
                1.0
            }
    }

    /// Expected steady-state particle count N = rho_v V / v_p.
    pub fn expected_particles(&self) -> f64 {
        self.particles.volume_fraction * self.box_measure()
            / particle_measure(self.dim, self.material.radius)
    }

    /// Tracer pool size in use: the configured one or 2N.
    pub fn pool_size(&self) -> usize {
        self.turbulence
            .pool_size
            .unwrap_or_else(|| (2.0 * self.expected_particles()).ceil() as usize)
            .max(1)
    }

    /// Tracer cadence in DEM steps: configured, or the largest k with
    /// k dt <= 0.1 t_eta(<eps>).
    pub fn tracer_every(&self) -> u64 {
        self.turbulence.tracer_every.unwrap_or_else(|| {
            let te = self.derived().t_eta;
            ((0.1 * te / self.numerics.dt).floor() as u64).max(1)
        })
    }

    /// Insertion density limit of random non-overlapping insertion
    /// (physics-notes §4): 0.55 in 2D, 0.38 in 3D.
    pub fn insertion_limit(&self) -> f64 {
        if self.dim == 2 {
            0.55
        } else {
            0.38
        }
    }

    /// Checks every value; returns warnings for what `force` allowed.
    pub fn validate(&self, force: bool) -> Result<Vec<String>, ConfigError> {
        let mut warnings = Vec::new();
        let finite = |field: &str, v: f64| -> Result<(), ConfigError> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(range_err(field, v, "must be a finite number"))
            }
        };
        let positive = |field: &str, v: f64| -> Result<(), ConfigError> {
            finite(field, v)?;
            if v > 0.0 {
                Ok(())
            } else {
                Err(range_err(field, v, "must be > 0"))
            }
        };
        if self.dim != 2 && self.dim != 3 {
            return Err(range_err("dim", self.dim, "must be 2 or 3"));
        }
        let m = &self.material;
        positive("material.radius", m.radius)?;
        positive("material.density", m.density)?;
        positive("material.stiffness", m.stiffness)?;
        finite("material.damping", m.damping)?;
        if m.damping < 0.0 {
            return Err(range_err("material.damping", m.damping, "must be >= 0"));
        }
        positive("material.viscosity", m.viscosity)?;
        positive("material.fluid_density", m.fluid_density)?;
        finite("material.drag_coefficient", m.drag_coefficient)?;
        if m.drag_coefficient < 0.0 {
            return Err(range_err(
                "material.drag_coefficient",
                m.drag_coefficient,
                "must be >= 0",
            ));
        }
        positive("turbulence.reynolds", self.turbulence.reynolds)?;
        if self.turbulence.dissipation_fluctuations && self.derived().sigma_chi2 < 0.0 {
            return Err(range_err(
                "turbulence.reynolds",
                self.turbulence.reynolds,
                "must be >= 3.41 so that sigma_chi^2 = -0.354 + 0.289 ln R >= 0 (or set turbulence.dissipation_fluctuations = false)",
            ));
        }
        finite("turbulence.burn_in", self.turbulence.burn_in)?;
        if self.turbulence.burn_in < 3.0 {
            return Err(range_err(
                "turbulence.burn_in",
                self.turbulence.burn_in,
                "must be >= 3 (units of T_chi)",
            ));
        }
        let d = 2.0 * m.radius;
        positive("domain.lx", self.domain.lx)?;
        positive("domain.ly", self.domain.ly)?;
        let min_len = 4.0 * d;
        for (f, v) in [("domain.lx", self.domain.lx), ("domain.ly", self.domain.ly)] {
            if v < min_len {
                return Err(range_err(
                    f,
                    v,
                    format!("must be at least 4 particle diameters ({min_len:e} m)"),
                ));
            }
        }
        match (self.dim, self.domain.lz) {
            (3, None) => return Err(range_err("domain.lz", "missing", "required in 3D")),
            (3, Some(lz)) => {
                positive("domain.lz", lz)?;
                if lz < min_len {
                    return Err(range_err(
                        "domain.lz",
                        lz,
                        format!("must be at least 4 particle diameters ({min_len:e} m)"),
                    ));
                }
            }
            (2, Some(lz)) => {
                return Err(range_err("domain.lz", lz, "only allowed in 3D (dim = 3)"));
            }
            _ => {}
        }
        let rv = self.particles.volume_fraction;
        finite("particles.volume_fraction", rv)?;
        let lim = self.insertion_limit();
        if !(rv > 0.0 && rv <= lim) {
            return Err(range_err(
                "particles.volume_fraction",
                rv,
                format!("must be in (0, {lim}] (random non-overlapping insertion jams above {lim} in {}D)", self.dim),
            ));
        }
        positive("numerics.dt", self.numerics.dt)?;
        positive("numerics.skin", self.numerics.skin)?;
        if self.physics.contacts {
            let tc = m.contact_time().ok_or_else(|| {
                range_err(
                    "material.damping",
                    m.damping,
                    "contact is overdamped: need (gamma0/m)^2 < 2k/m",
                )
            })?;
            let limit = tc / 10.0;
            if self.numerics.dt > limit {
                let msg = format!(
                    "numerics.dt = {:e} exceeds t_c/10 = {:e} s (t_c = {:e} s)",
                    self.numerics.dt, limit, tc
                );
                if force {
                    warnings.push(format!("warning: {msg}; continuing because of --force"));
                } else {
                    return Err(range_err(
                        "numerics.dt",
                        self.numerics.dt,
                        format!("must be <= t_c/10 = {limit:e} s (t_c = {tc:e} s); use --force to run anyway"),
                    ));
                }
            }
        }
        self.record.validate(self.dim)?;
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
        if let Some(k) = self.turbulence.tracer_every {
            let te = self.derived().t_eta;
            if k == 0 {
                return Err(range_err("turbulence.tracer_every", k, "must be >= 1"));
            }
            if k as f64 * self.numerics.dt > 0.1 * te * (1.0 + 1e-12) {
                return Err(range_err(
                    "turbulence.tracer_every",
                    k,
                    format!(
                        "tracer step {:e} s must be <= 0.1 t_eta = {:e} s",
                        k as f64 * self.numerics.dt,
                        0.1 * te
                    ),
                ));
            }
        }
        Ok(warnings)
    }
}
