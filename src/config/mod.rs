//! Run configuration: TOML (serde) with presets, `--set key=value`
//! overrides, and validation whose errors name the field, the value and the
//! limit.
//!
//! The dimension of a run is carried by its [`Domain`] (two lengths or
//! three), so a 3D run without L_z, or a 2D one with it, cannot be built:
//! the TOML's `dim` key and `[domain]` table are checked against each other
//! once, when the text is read ([`RunConfig::from_toml_with`]).

mod cadence;
mod resources;
mod validate;

pub use cadence::{Cadence, Cadences, TimeUnit, CADENCE_FORMS};
pub use resources::{available_memory, Cost, Rate};
pub use validate::{MAX_CELLS, MAX_PARTICLES, MAX_POOL, MAX_SKIN};

use crate::error::OutOfRange;
use crate::math::particle_measure;
use crate::params::{Derived, Material};
use serde::{Deserialize, Serialize};

/// The built-in presets: (name, TOML text).
pub const PRESETS: [(&str, &str); 3] = [
    ("quick-2d", include_str!("../../presets/quick-2d.toml")),
    ("paper-2d", include_str!("../../presets/paper-2d.toml")),
    ("paper-3d", include_str!("../../presets/paper-3d.toml")),
];

pub use crate::error::ConfigError;

fn range_err(field: &str, value: impl std::fmt::Display, limit: impl Into<String>) -> ConfigError {
    ConfigError::OutOfRange(OutOfRange::new(field, value, limit))
}

/// The dimension of a run. Generic code is written once over `const D:
/// usize` and instantiated for 2 and 3 by [`with_dim!`](crate::with_dim), the
/// one place where the dimension is turned into a type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dim {
    /// A monolayer in x-y.
    Two,
    /// A 3D box.
    Three,
}

impl Dim {
    /// 2 or 3.
    pub fn n(self) -> usize {
        match self {
            Dim::Two => 2,
            Dim::Three => 3,
        }
    }

    /// The dimension with `n` axes, if there is one.
    pub fn from_n(n: usize) -> Option<Dim> {
        match n {
            2 => Some(Dim::Two),
            3 => Some(Dim::Three),
            _ => None,
        }
    }
}

impl std::fmt::Display for Dim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.n())
    }
}

/// Evaluates `body` with `D` bound to the dimension as a const generic:
/// `with_dim!(cfg.dim(), D => Simulation::<D>::new(&cfg))`. The one
/// dimension dispatch of the crate; the match is exhaustive, so there is no
/// fallback arm that could silently run a 3D code on something else.
#[macro_export]
macro_rules! with_dim {
    ($dim:expr, $D:ident => $body:expr) => {
        match $dim {
            $crate::config::Dim::Two => {
                const $D: usize = 2;
                $body
            }
            $crate::config::Dim::Three => {
                const $D: usize = 3;
                $body
            }
        }
    };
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

/// The simulated box [m]: L_x along the flow, L_y across it, and the depth
/// L_z in 3D. Its dimension is the number of its lengths.
#[derive(Clone, Debug, PartialEq)]
pub struct Domain {
    /// Channel length along the flow, L_x.
    pub lx: f64,
    /// Lateral width, L_y (species 1 enters in y < L_y/2).
    pub ly: f64,
    /// Depth L_z, 3D only (private: it decides the dimension).
    lz: Option<f64>,
}

impl Domain {
    /// A 2D box L_x x L_y.
    pub fn two(lx: f64, ly: f64) -> Self {
        Domain { lx, ly, lz: None }
    }

    /// A 3D box L_x x L_y x L_z.
    pub fn three(lx: f64, ly: f64, lz: f64) -> Self {
        Domain {
            lx,
            ly,
            lz: Some(lz),
        }
    }

    /// The dimension.
    pub fn dim(&self) -> Dim {
        if self.lz.is_some() {
            Dim::Three
        } else {
            Dim::Two
        }
    }

    /// L_z in 3D.
    pub fn lz(&self) -> Option<f64> {
        self.lz
    }

    /// L_x, L_y[, L_z].
    pub fn lengths(&self) -> Vec<f64> {
        let mut v = vec![self.lx, self.ly];
        v.extend(self.lz);
        v
    }

    /// The lengths as an array of the run's dimension (`D` must be it).
    pub fn lengths_of<const D: usize>(&self) -> [f64; D] {
        assert_eq!(D, self.dim().n(), "a {D}D view of a {}D box", self.dim());
        let l = self.lengths();
        std::array::from_fn(|d| l[d])
    }

    /// Inflow cross-section: L_y in 2D, L_y L_z in 3D.
    pub fn cross_section(&self) -> f64 {
        self.ly * self.lz.unwrap_or(1.0)
    }

    /// Box volume (2D: area) L_x L_y [L_z].
    pub fn measure(&self) -> f64 {
        self.lx * self.cross_section()
    }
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
    /// The tracer SDE's step h as a multiple of the DEM step (config key
    /// `turbulence.tracer_every`; not the `/tracers` frame cadence); default:
    /// the largest multiple not above 0.1 t_eta(<eps>).
    #[serde(
        rename = "tracer_every",
        default,
        skip_serializing_if = "Option::is_none"
    )]
    pub sde_every: Option<u64>,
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
    /// The integrator: `"fixed"` (every particle takes dt at every step, the
    /// default) or `"multistep"` (individual time steps: a particle takes
    /// dt only near a contact, a wall or the outlet, and otherwise flies
    /// freely, in closed form, for up to `coarse_steps` steps). Left out of
    /// a fixed-step configuration's text, so that its hash, and every
    /// recording made before the choice existed, stay what they were.
    #[serde(default, skip_serializing_if = "Integrator::is_fixed")]
    pub integrator: Integrator,
    /// The multistep integrator's coarse step in DEM steps: the longest free
    /// flight between two synchronised steps (default: the `/slices` window,
    /// see [`RunConfig::coarse_steps`]). Only with `integrator = "multistep"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coarse_steps: Option<u64>,
}

/// How the particles are advanced in time.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    /// Velocity Verlet with one step dt for every particle (the paper's).
    #[default]
    Fixed,
    /// Individual time steps: velocity Verlet with dt for the particles
    /// within reach of a contact, a side wall or the outlet within the
    /// coarse step, the exact solution of free flight under drag for the
    /// others (`sim/multistep.rs`).
    Multistep,
}

impl Integrator {
    /// Whether this is the default fixed step (then it is not written out).
    pub fn is_fixed(&self) -> bool {
        *self == Integrator::Fixed
    }

    /// The name used in the configuration.
    pub fn name(&self) -> &'static str {
        match self {
            Integrator::Fixed => "fixed",
            Integrator::Multistep => "multistep",
        }
    }
}

/// The multistep integrator's speed against the fixed step (dimension,
/// R_lambda, ratio of particle-steps per second) with contacts on, measured
/// on this 2-core VM with one thread, pairs of equal length run in turn, the
/// lower of the pairs and never below 1 (a coarse step where splitting does
/// not pay is taken with the fixed step; the pairs below 1 are listed in
/// BENCHMARKS.md "Individual time steps"). Where the convergence study has
/// a developed flow (2D R = 200, 300, 500, 1000; 3D R = 500), the pairs are
/// `chanmix bench --from` its fixed-step recordings (`benches/integrators.sh`,
/// the machine otherwise quiet); at R = 50 and 3D R = 200, the bench's
/// pre-filled box. Only the cost estimates read it.
pub const MULTISTEP_SPEEDUP: [(Dim, f64, f64); 9] = [
    (Dim::Two, 50.0, 9.06),
    (Dim::Two, 200.0, 4.44),
    (Dim::Two, 300.0, 2.60),
    (Dim::Two, 500.0, 1.39),
    (Dim::Two, 1000.0, 1.0),
    (Dim::Three, 50.0, 1.70),
    (Dim::Three, 200.0, 1.0),
    (Dim::Three, 500.0, 1.0),
    (Dim::Three, 1000.0, 1.0),
];

/// The multistep integrator's speed against the fixed step without
/// contacts (`physics.contacts = false`: every particle flies freely
/// between wall hits), by dimension: 2D R = 300 from the developed flow
/// (`bench --from`, pairs 23.0 and 20.6, the lower), applied at every R
/// (the free flight's cost does not depend on R); 3D unmeasured, priced
/// as with contacts. Only the cost estimates read it.
pub const MULTISTEP_SPEEDUP_NO_CONTACTS: [(Dim, f64); 1] = [(Dim::Two, 20.6)];

/// The multistep integrator's default coarse step [DEM steps] when the
/// `/slices` window is outside [`DEFAULT_COARSE_RANGE`] (see BENCHMARKS.md
/// "Individual time steps" for the measurement behind it).
pub const DEFAULT_COARSE_STEPS: u64 = 1024;

/// The windows [DEM steps] that the default coarse step follows.
pub const DEFAULT_COARSE_RANGE: std::ops::RangeInclusive<u64> = 256..=4096;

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

/// What a recording contains and how often: each cadence in DEM steps, in
/// simulated time (`"2 ms"`) or in transits (`"0.05 transit"`), resolved to
/// steps by [`RecordConfig::resolve`].
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// `/particles` frames.
    #[serde(default = "d_frame")]
    pub frame_every: Cadence,
    /// `/tracers` frames (config key `record.tracer_every`; not the SDE step).
    #[serde(rename = "tracer_every", default = "d_frame")]
    pub tracer_frame_every: Cadence,
    /// `/slices` and `/diagnostics` once per window.
    #[serde(default = "d_window")]
    pub slice_window: Cadence,
    /// Base-grid counts sampled this often. The default, 50 steps (5 us at
    /// dt = 1e-7 s: a particle moves 0.2 r at <u_s>), keeps samples close
    /// against any box width while the sampling pass, which visits every
    /// particle, stays a small part of a recorded run.
    #[serde(default = "d_sample")]
    pub sample_every: Cadence,
    /// `/checkpoint` this often (a multiple of `slice_window`, so that no
    /// accumulator is ever half full at a checkpoint).
    #[serde(default = "d_frame")]
    pub checkpoint_every: Cadence,
    /// Base grid of the slice counts: boxes along x, y (and z in 3D).
    #[serde(default = "d_grid")]
    pub grid: Vec<u32>,
    /// Records `/foxglove/particles` (a `foxglove.PointCloud` per frame, in
    /// JSON) so that Foxglove shows the run as it is recorded. Off by
    /// default and then not written out at all, so that configurations,
    /// their hashes and recordings made before the channel existed stay
    /// bit for bit what they were.
    #[serde(default, skip_serializing_if = "is_false")]
    pub foxglove: bool,
    /// The `/foxglove/particles` cadence (default: `frame_every`). Its own
    /// cadence because a viewer wants many more frames than the analysis
    /// does, and a point-cloud frame costs about 13 B per particle against
    /// a `/particles` frame's 80-odd.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub foxglove_every: Option<Cadence>,
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn d_frame() -> Cadence {
    Cadence::Steps(10_000)
}
fn d_window() -> Cadence {
    Cadence::Steps(1_000)
}
fn d_sample() -> Cadence {
    Cadence::Steps(50)
}
fn d_grid() -> Vec<u32> {
    vec![50, 20, 4]
}

impl Default for RecordConfig {
    fn default() -> Self {
        RecordConfig {
            frame_every: d_frame(),
            tracer_frame_every: d_frame(),
            slice_window: d_window(),
            sample_every: d_sample(),
            checkpoint_every: d_frame(),
            grid: d_grid(),
            foxglove: false,
            foxglove_every: None,
        }
    }
}

impl RecordConfig {
    /// Whether every cadence is given in steps (then the metadata needs no
    /// record of the derived step counts).
    pub fn all_in_steps(&self) -> bool {
        [
            self.frame_every,
            self.tracer_frame_every,
            self.slice_window,
            self.sample_every,
            self.checkpoint_every,
        ]
        .iter()
        .chain(self.foxglove_every.iter())
        .all(Cadence::is_steps)
    }

    /// The cadences in steps for DEM step `dt` and transit time `transit`
    /// [s]. Cadences in steps must nest exactly (sample | window |
    /// checkpoint); one given in time or transits is rounded to the nearest
    /// multiple (at least one) of the cadence it must nest in.
    pub fn resolve(&self, dt: f64, transit: f64) -> Result<Cadences, ConfigError> {
        let raw = |field: &str, c: &Cadence| c.raw_steps(field, dt, transit);
        let sample_every = raw("record.sample_every", &self.sample_every)?;
        let nest = |field: &str, c: &Cadence, of: u64, of_name: &str| {
            let n = raw(field, c)?;
            if c.is_steps() {
                if !n.is_multiple_of(of) {
                    return Err(range_err(
                        field,
                        n,
                        format!("must be a multiple of {of_name} = {of}"),
                    ));
                }
                Ok(n)
            } else {
                Ok(((n as f64 / of as f64).round() as u64).max(1) * of)
            }
        };
        let slice_window = nest(
            "record.slice_window",
            &self.slice_window,
            sample_every,
            "record.sample_every",
        )?;
        let checkpoint_every = nest(
            "record.checkpoint_every",
            &self.checkpoint_every,
            slice_window,
            "record.slice_window",
        )?;
        let frame_every = raw("record.frame_every", &self.frame_every)?;
        let foxglove_every = match (self.foxglove, &self.foxglove_every) {
            (false, None) => None,
            (false, Some(c)) => {
                return Err(ConfigError::Parse(format!(
                    "record.foxglove_every = {c} is set, but record.foxglove is false; set record.foxglove = true to record /foxglove/particles"
                )))
            }
            (true, None) => Some(frame_every),
            (true, Some(c)) => Some(raw("record.foxglove_every", c)?),
        };
        Ok(Cadences {
            frame_every,
            tracer_frame_every: raw("record.tracer_every", &self.tracer_frame_every)?,
            slice_window,
            sample_every,
            checkpoint_every,
            foxglove_every,
        })
    }
}

/// A complete run configuration.
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(into = "RawConfig")]
pub struct RunConfig {
    /// Master seed of every random stream.
    pub seed: u64,
    /// The box; it decides the dimension.
    pub domain: Domain,
    /// Material constants (default: the paper's).
    pub material: Material,
    /// Turbulence model.
    pub turbulence: TurbulenceConfig,
    /// Particles.
    pub particles: ParticlesConfig,
    /// Control switches.
    pub physics: PhysicsConfig,
    /// Numerics.
    pub numerics: NumericsConfig,
    /// Recording cadences (used by `record`, ignored by `run`).
    pub record: RecordConfig,
}

/// The TOML shape of a configuration (`dim` beside a `[domain]` with an
/// optional `lz`), read and written by serde; checked into a [`RunConfig`]
/// by [`RunConfig::from_raw`]. Field order and attributes are the file
/// format: they fix the canonical TOML and so every config hash.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawConfig {
    dim: usize,
    seed: u64,
    domain: RawDomain,
    #[serde(default)]
    material: Material,
    turbulence: TurbulenceConfig,
    particles: ParticlesConfig,
    #[serde(default)]
    physics: PhysicsConfig,
    numerics: NumericsConfig,
    #[serde(default)]
    record: RecordConfig,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDomain {
    lx: f64,
    ly: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    lz: Option<f64>,
}

impl From<RunConfig> for RawConfig {
    fn from(c: RunConfig) -> Self {
        RawConfig {
            dim: c.domain.dim().n(),
            seed: c.seed,
            domain: RawDomain {
                lx: c.domain.lx,
                ly: c.domain.ly,
                lz: c.domain.lz,
            },
            material: c.material,
            turbulence: c.turbulence,
            particles: c.particles,
            physics: c.physics,
            numerics: c.numerics,
            record: c.record,
        }
    }
}

/// How [`toml_diff`] words one difference: `(dotted key, old, new)`, `None`
/// for an absent key.
pub type DiffWording<'a> = &'a dyn Fn(&str, Option<&toml::Value>, Option<&toml::Value>) -> String;

/// Differences between two TOML values, one line per differing dotted key
/// in key order, worded by `say(key, old, new)` (`None`: absent). One walk
/// for a resume's config diff and a study's changed settings.
pub fn toml_diff(a: &toml::Value, b: &toml::Value, say: DiffWording<'_>) -> Vec<String> {
    fn walk(
        prefix: &str,
        a: &toml::Value,
        b: &toml::Value,
        say: DiffWording<'_>,
        out: &mut Vec<String>,
    ) {
        match (a, b) {
            (toml::Value::Table(ta), toml::Value::Table(tb)) => {
                let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    match (ta.get(k), tb.get(k)) {
                        (Some(x), Some(y)) => walk(&p, x, y, say, out),
                        (None, None) => {}
                        (x, y) => out.push(say(&p, x, y)),
                    }
                }
            }
            (x, y) if x != y => out.push(say(prefix, Some(x), Some(y))),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", a, b, say, &mut out);
    out
}

/// A float as a TOML literal for a `--set` override: the shortest form
/// that reads back to the same bits (`1e308`, not 309 digits, which TOML
/// would take for an integer out of range), and `nan`, `inf`, `-inf` as
/// TOML spells them.
pub fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v:?}")
    }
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
    /// (unknown keys are an error); checks `dim` against the box.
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
        let raw: RawConfig = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse(e.to_string()))?;
        Self::from_raw(raw)
    }

    fn from_raw(r: RawConfig) -> Result<Self, ConfigError> {
        let dim = Dim::from_n(r.dim).ok_or_else(|| range_err("dim", r.dim, "must be 2 or 3"))?;
        let domain = match (dim, r.domain.lz) {
            (Dim::Two, None) => Domain::two(r.domain.lx, r.domain.ly),
            (Dim::Three, Some(lz)) => Domain::three(r.domain.lx, r.domain.ly, lz),
            (Dim::Three, None) => return Err(range_err("domain.lz", "missing", "required in 3D")),
            (Dim::Two, Some(lz)) => {
                return Err(range_err("domain.lz", lz, "only allowed in 3D (dim = 3)"))
            }
        };
        Ok(RunConfig {
            seed: r.seed,
            domain,
            material: r.material,
            turbulence: r.turbulence,
            particles: r.particles,
            physics: r.physics,
            numerics: r.numerics,
            record: r.record,
        })
    }

    /// A preset with overrides.
    pub fn preset(name: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        Self::from_toml_with(Self::preset_text(name)?, overrides)
    }

    /// The configuration as TOML (round-trips through `from_toml_with`).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }

    /// Field-by-field differences from `other` (dotted keys), e.g.
    /// `turbulence.reynolds: recorded 300.0, now 500.0`: what a resume with
    /// changed settings would change.
    pub fn diff(&self, other: &RunConfig) -> Vec<String> {
        let va = toml::Value::try_from(self).expect("config to toml");
        let vb = toml::Value::try_from(other).expect("config to toml");
        toml_diff(&va, &vb, &|key, a, b| match (a, b) {
            (Some(x), Some(y)) => format!("{key}: recorded {x}, now {y}"),
            (Some(x), None) => format!("{key}: recorded {x}, now absent"),
            (None, y) => format!(
                "{key}: absent in the recording, now {}",
                y.map(|v| v.to_string()).unwrap_or_default()
            ),
        })
    }

    /// The dimension (that of the box).
    pub fn dim(&self) -> Dim {
        self.domain.dim()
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
        self.domain.measure()
    }

    /// Inflow cross-section: Ly in 2D, Ly Lz in 3D.
    pub fn cross_section(&self) -> f64 {
        self.domain.cross_section()
    }

    /// One transit L_x/<u_s> [s]: the time a particle carried by the mean
    /// flow takes from inlet to outlet.
    pub fn transit_time(&self) -> f64 {
        self.domain.lx / self.derived().mean_velocity
    }

    /// One transit in DEM steps, rounded up: the default run length and the
    /// time the channel needs to fill before its statistics are steady.
    pub fn transit_steps(&self) -> u64 {
        (self.transit_time() / self.numerics.dt).ceil() as u64
    }

    /// The recording cadences in steps (see [`RecordConfig::resolve`]).
    pub fn cadences(&self) -> Result<Cadences, ConfigError> {
        self.record.resolve(self.numerics.dt, self.transit_time())
    }

    /// Expected steady-state particle count N = rho_v V / v_p.
    pub fn expected_particles(&self) -> f64 {
        self.particles.volume_fraction * self.box_measure()
            / particle_measure(self.dim().n(), self.material.radius)
    }

    /// Tracer pool size in use: the configured one or 2N.
    pub fn pool_size(&self) -> usize {
        self.turbulence
            .pool_size
            .unwrap_or_else(|| (2.0 * self.expected_particles()).ceil() as usize)
            .max(1)
    }

    /// The tracer SDE's cadence in DEM steps: configured, or the largest k
    /// with k dt <= 0.1 t_eta(<eps>).
    pub fn sde_every(&self) -> u64 {
        self.turbulence.sde_every.unwrap_or_else(|| {
            let te = self.derived().t_eta;
            ((0.1 * te / self.numerics.dt).floor() as u64).max(1)
        })
    }

    /// The multistep integrator's coarse step in DEM steps (1 for the fixed
    /// step, where every step is synchronised).
    pub fn coarse_steps(&self) -> u64 {
        match self.numerics.integrator {
            Integrator::Fixed => 1,
            Integrator::Multistep => self
                .numerics
                .coarse_steps
                .unwrap_or_else(|| self.default_coarse_steps()),
        }
    }

    /// The coarse step when the configuration leaves it out: the `/slices`
    /// window when it lies within [`DEFAULT_COARSE_RANGE`], else
    /// [`DEFAULT_COARSE_STEPS`]. Every window's end is a synchronised step,
    /// so a coarse step of another length is cut into pieces at them (1024
    /// against a window of 1000 leaves steps of 24, 976, 48, ... DEM steps,
    /// and each piece pays the pass over every particle at its start and
    /// end).
    fn default_coarse_steps(&self) -> u64 {
        match self.cadences() {
            Ok(c) if DEFAULT_COARSE_RANGE.contains(&c.slice_window) => c.slice_window,
            _ => DEFAULT_COARSE_STEPS,
        }
    }

    /// How many times faster than the fixed step this configuration's
    /// integrator runs, for the cost estimates (`study init --dry-run`, a
    /// run's wall-time warning, `study status`): 1 for the fixed step; for
    /// the multistep integrator, the speed-ups measured on this 2-core VM
    /// ([`MULTISTEP_SPEEDUP`]), interpolated in log R and held constant
    /// beyond the measured range. A price, not a promise: the speed-up
    /// depends on the collision rate, hence on the flow's state.
    pub fn integrator_speedup(&self) -> f64 {
        if self.numerics.integrator.is_fixed() {
            return 1.0;
        }
        if !self.physics.contacts {
            if let Some(&(_, x)) = MULTISTEP_SPEEDUP_NO_CONTACTS
                .iter()
                .find(|(d, _)| *d == self.dim())
            {
                return x;
            }
        }
        let table: Vec<(f64, f64)> = MULTISTEP_SPEEDUP
            .iter()
            .filter(|(d, _, _)| *d == self.dim())
            .map(|&(_, r, x)| (r.ln(), x))
            .collect();
        let r = self.turbulence.reynolds.max(1e-9).ln();
        let (first, last) = (table[0], table[table.len() - 1]);
        if r <= first.0 {
            return first.1;
        }
        if r >= last.0 {
            return last.1;
        }
        let k = table.windows(2).position(|w| r <= w[1].0).unwrap_or(0);
        let (a, b) = (table[k], table[k + 1]);
        a.1 + (b.1 - a.1) * (r - a.0) / (b.0 - a.0)
    }

    /// The first step at or after `step` at which every particle is
    /// synchronised by construction, wherever the run started: a multiple
    /// of the coarse step (every step for the fixed integrator). A run's end
    /// is rounded up to one, so that a run extended from its end takes the
    /// same steps as a longer run.
    pub fn synchronised_at_or_after(&self, step: u64) -> u64 {
        step.next_multiple_of(self.coarse_steps())
    }

    /// Insertion density limit of random non-overlapping insertion
    /// (physics-notes §4): 0.55 in 2D, 0.38 in 3D.
    pub fn insertion_limit(&self) -> f64 {
        match self.dim() {
            Dim::Two => 0.55,
            Dim::Three => 0.38,
        }
    }
}
