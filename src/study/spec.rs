//! The study file: a base configuration, the axes of the sweep, the run
//! length in transits, the recording cadences and the analysis geometry;
//! expanded into its points, each a full [`RunConfig`] with its state point.

use super::statepoint::{StatePoint, Value};
use crate::analysis::geometry::GeometrySpec;
use crate::analysis::Options;
use crate::config::RunConfig;
use crate::error::StudyError;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A study as written in its TOML file (unknown keys are errors).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// A short name (for job names and the report).
    pub name: String,
    /// What the study is for.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The configuration every point starts from.
    pub base: Base,
    /// How long each point runs.
    pub run: RunLength,
    /// Recording cadences (steps, `"2 ms"` or `"0.05 transit"`), merged into
    /// every point's `[record]`.
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub record: toml::Table,
    /// The analysis written to each point's `analysis.json`.
    #[serde(default)]
    pub analysis: AnalysisSpec,
    /// How the generated row workflow groups and sizes jobs.
    #[serde(default)]
    pub jobs: JobsSpec,
    /// The axes: one table (a full grid) or several `[[axes]]` tables (the
    /// study is the union of their grids, e.g. 2D at four densities and 3D
    /// at one).
    pub axes: Axes,
}

/// Where a point's configuration comes from, before its axes are applied.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BaseSpec {
    /// A built-in preset (quick-2d, paper-2d, paper-3d).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// A config file, relative to the study file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<PathBuf>,
    /// `--set`-style overrides, e.g. `"domain.lx=0.005"`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub set: Vec<String>,
}

/// The base, with an optional own base for the 2D and the 3D points (the
/// paper's boxes differ by dimension).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Base {
    /// Preset, config and overrides of every point.
    #[serde(flatten)]
    pub common: BaseSpec,
    /// Used instead of `common` for points with dim = 2.
    #[serde(rename = "2d", default, skip_serializing_if = "Option::is_none")]
    pub two: Option<BaseSpec>,
    /// Used instead of `common` for points with dim = 3.
    #[serde(rename = "3d", default, skip_serializing_if = "Option::is_none")]
    pub three: Option<BaseSpec>,
}

/// The run length of every point.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunLength {
    /// Run length in transits L_x/<u_s> (a point's steps follow from its R and box).
    pub transits: f64,
    /// The analysis starts after this many transits (the channel must first
    /// fill; steady state after the first).
    #[serde(default = "one")]
    pub steady_after: f64,
}

fn one() -> f64 {
    1.0
}

/// The analysis geometry of `analysis.json` (the `chanmix analyze` options).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AnalysisSpec {
    /// Slice centres [m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slices_at: Option<Vec<f64>>,
    /// Slices every this many metres from x = 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slice_spacing: Option<f64>,
    /// Slice width [m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slice_width: Option<f64>,
    /// Lateral intervals n_s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ny: Option<usize>,
    /// Intervals across z (3D).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nz: Option<usize>,
    /// Reference position of D(x)/D(x_ref) [m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_ref: Option<f64>,
}

/// Job sizing of the generated row workflow.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct JobsSpec {
    /// Threads per point (row's `threads_per_process`).
    #[serde(default = "d_threads")]
    pub threads: usize,
    /// Points estimated below this many minutes are grouped into one job.
    #[serde(default = "d_short")]
    pub short_minutes: f64,
    /// A group of short points is at most this many minutes of work.
    #[serde(default = "d_group")]
    pub group_minutes: f64,
    /// Longest walltime asked for; a longer point stops before it and is
    /// resumed by the next submission.
    #[serde(default = "d_max")]
    pub max_walltime_hours: f64,
    /// Walltime asked for = estimate x this factor (the estimate assumes
    /// this machine's speed) + 5 minutes.
    #[serde(default = "d_factor")]
    pub walltime_factor: f64,
}

fn d_threads() -> usize {
    1
}
fn d_short() -> f64 {
    10.0
}
fn d_group() -> f64 {
    60.0
}
fn d_max() -> f64 {
    24.0
}
fn d_factor() -> f64 {
    2.0
}

impl Default for JobsSpec {
    fn default() -> Self {
        JobsSpec {
            threads: d_threads(),
            short_minutes: d_short(),
            group_minutes: d_group(),
            max_walltime_hours: d_max(),
            walltime_factor: d_factor(),
        }
    }
}

/// One grid of axes or several.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Axes {
    /// One grid.
    One(toml::Table),
    /// The union of several grids.
    Many(Vec<toml::Table>),
}

impl Axes {
    fn grids(&self) -> Vec<&toml::Table> {
        match self {
            Axes::One(t) => vec![t],
            Axes::Many(v) => v.iter().collect(),
        }
    }
}

/// The named axes: (axis key, state-point key, config key).
const NAMED: [(&str, &str, &str); 4] = [
    ("dim", "dim", "dim"),
    ("reynolds", "reynolds", "turbulence.reynolds"),
    (
        "volume_fraction",
        "volume_fraction",
        "particles.volume_fraction",
    ),
    ("seeds", "seed", "seed"),
];

/// Config keys that have a named axis (so that a point has one name for them).
const RESERVED: [(&str, &str); 3] = [
    ("seed", "seeds"),
    ("turbulence.reynolds", "reynolds"),
    ("particles.volume_fraction", "volume_fraction"),
];

/// One point of a study.
#[derive(Clone, Debug)]
pub struct Point {
    /// Its identifying values.
    pub statepoint: StatePoint,
    /// Its signac job id (its directory's name).
    pub id: String,
    /// Its configuration.
    pub cfg: RunConfig,
    /// Steps to run.
    pub target: u64,
    /// The analysis starts after this step.
    pub steady_from: u64,
}

impl Point {
    /// Particle-steps to run from step 0 (the fill of an empty channel
    /// counted as half a transit of half the particles).
    pub fn particle_steps(&self) -> f64 {
        self.particle_steps_between(0, self.target)
    }

    /// Particle-steps between two steps of the run.
    pub fn particle_steps_between(&self, from: u64, to: u64) -> f64 {
        let n = self.cfg.expected_particles();
        let fill = match self.cfg.particles.initial {
            crate::config::Initial::Empty => self.cfg.transit_steps() as f64,
            _ => 0.0,
        };
        // N(s) = n min(1, s / fill): integrate from `from` to `to`.
        let integral = |s: f64| {
            if fill <= 0.0 {
                n * s
            } else if s <= fill {
                n * s * s / (2.0 * fill)
            } else {
                n * (s - fill / 2.0)
            }
        };
        (integral(to as f64) - integral(from.min(to) as f64)).max(0.0)
    }
}

impl StudyFile {
    /// Parses a study file (unknown keys are errors naming the key).
    pub fn parse(text: &str) -> Result<StudyFile, StudyError> {
        let s: StudyFile = toml::from_str(text).map_err(|e| StudyError::Parse(e.to_string()))?;
        s.check()?;
        Ok(s)
    }

    /// Reads and parses a study file.
    pub fn read(path: &Path) -> Result<StudyFile, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|e| StudyError::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        StudyFile::parse(&text).map_err(|e| e.in_file(path))
    }

    fn check(&self) -> Result<(), StudyError> {
        let bad = |field: &str, value: String, limit: &str| {
            Err(StudyError::Range(crate::error::OutOfRange::new(
                field, value, limit,
            )))
        };
        if self.name.trim().is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return bad(
                "name",
                format!("{:?}", self.name),
                "must be non-empty ASCII letters, digits, '-', '_' or '.' (it names jobs)",
            );
        }
        let r = &self.run;
        if !(r.transits.is_finite() && r.transits > 0.0 && r.transits <= 1000.0) {
            return bad(
                "run.transits",
                r.transits.to_string(),
                "must be in (0, 1000]",
            );
        }
        if !(r.steady_after.is_finite() && r.steady_after >= 0.0 && r.steady_after < r.transits) {
            return bad(
                "run.steady_after",
                r.steady_after.to_string(),
                &format!("must be >= 0 and below run.transits = {}", r.transits),
            );
        }
        let j = &self.jobs;
        for (f, v) in [
            ("jobs.short_minutes", j.short_minutes),
            ("jobs.group_minutes", j.group_minutes),
            ("jobs.max_walltime_hours", j.max_walltime_hours),
            ("jobs.walltime_factor", j.walltime_factor),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, v.to_string(), "must be a number > 0");
            }
        }
        if j.threads == 0 || j.threads > 1024 {
            return bad("jobs.threads", j.threads.to_string(), "must be in 1..=1024");
        }
        if j.walltime_factor < 1.0 {
            return bad(
                "jobs.walltime_factor",
                j.walltime_factor.to_string(),
                "must be >= 1 (the walltime asked for covers the estimate)",
            );
        }
        for spec in [
            Some(&self.base.common),
            self.base.two.as_ref(),
            self.base.three.as_ref(),
        ]
        .into_iter()
        .flatten()
        {
            if spec.preset.is_some() && spec.config.is_some() {
                return bad(
                    "base.config",
                    spec.config
                        .as_ref()
                        .map(|c| c.display().to_string())
                        .unwrap_or_default(),
                    "give either base.preset or base.config, not both",
                );
            }
        }
        let grids = self.axes.grids();
        if grids.is_empty() {
            return bad("axes", "[]".into(), "needs at least one table of axes");
        }
        for (g, t) in grids.iter().enumerate() {
            let at = |k: &str| {
                if grids.len() > 1 {
                    format!("axes[{g}].{k}")
                } else {
                    format!("axes.{k}")
                }
            };
            for (k, v) in t.iter() {
                if let Some((_, named)) = RESERVED.iter().find(|(c, _)| c == k) {
                    return bad(
                        &at(k),
                        v.to_string(),
                        &format!("use the named axis `{named}` for this key"),
                    );
                }
                match v {
                    toml::Value::Array(a) if !a.is_empty() => {
                        let mut seen = Vec::new();
                        for x in a {
                            if seen.contains(&x) {
                                return bad(&at(k), v.to_string(), &format!("{x} appears twice"));
                            }
                            seen.push(x);
                        }
                    }
                    _ => {
                        return bad(
                            &at(k),
                            v.to_string(),
                            "an axis is a non-empty array of values, e.g. [300.0, 1000.0]",
                        )
                    }
                }
            }
        }
        Ok(())
    }

    /// The values the axes give `key`, as state-point values, in the order
    /// the study file lists them (first appearance over the `[[axes]]`
    /// tables): what a comparison along that key takes as its reference
    /// (the first) unless told otherwise.
    pub fn axis_values(&self, key: &str) -> Vec<Value> {
        let mut out: Vec<Value> = Vec::new();
        for t in self.axes.grids() {
            let Some(toml::Value::Array(vs)) = t.get(key) else {
                continue;
            };
            for v in vs {
                let v = Value::from_toml(v);
                if !out.contains(&v) {
                    out.push(v);
                }
            }
        }
        out
    }

    /// The keys of every axis, named ones first (in [`NAMED`] order) then
    /// the others sorted: the columns of the study's tables.
    pub fn axis_keys(&self) -> Vec<String> {
        let mut other = BTreeSet::new();
        for t in self.axes.grids() {
            for k in t.keys() {
                if !NAMED.iter().any(|(a, _, _)| a == k) {
                    other.insert(k.clone());
                }
            }
        }
        let mut keys: Vec<String> = NAMED.iter().map(|(_, sp, _)| sp.to_string()).collect();
        // `seed` last: points that differ only by seed sit together.
        let seed = keys.pop().expect("seed is named");
        keys.extend(other);
        keys.push(seed);
        keys
    }

    /// The analysis options of a point.
    pub fn analysis_options(&self, p: &Point) -> Options {
        let a = &self.analysis;
        Options {
            geometry: GeometrySpec {
                slices_at: a.slices_at.clone(),
                slice_spacing: a.slice_spacing,
                slice_width: a.slice_width,
                ny: a.ny,
                nz: a.nz,
            },
            from_step: Some(p.steady_from),
            until_step: None,
            resimulate: false,
            base_only: false,
            sample_every: None,
            x_ref: a.x_ref,
            mixed_configs: false,
        }
    }

    /// Every point of the study, in a stable order, each configuration
    /// validated (an error names the point). `dir` is the study file's
    /// directory (for `base.config`).
    pub fn points(&self, dir: &Path) -> Result<Vec<Point>, StudyError> {
        let other_keys: Vec<String> = self
            .axis_keys()
            .into_iter()
            .filter(|k| !NAMED.iter().any(|(_, sp, _)| sp == k))
            .collect();
        let mut out: Vec<Point> = Vec::new();
        let mut ids = BTreeMap::new();
        for grid in self.axes.grids() {
            // Axis order: dim first (it picks the base), others, seeds last.
            let order = ["dim", "reynolds", "volume_fraction"]
                .into_iter()
                .chain(other_keys.iter().map(String::as_str))
                .chain(["seeds"]);
            let axes: Vec<(&str, &Vec<toml::Value>)> = order
                .filter_map(|k| match grid.get_key_value(k) {
                    Some((key, toml::Value::Array(a))) => Some((key.as_str(), a)),
                    _ => None,
                })
                .collect();
            for chosen in product(&axes) {
                let p = self.point(dir, &chosen, &other_keys, None)?;
                // The same point from two grids is kept once.
                if !ids.contains_key(&p.id) {
                    ids.insert(p.id.clone(), out.len());
                    out.push(p);
                }
            }
        }
        Ok(out)
    }

    /// The state point of the study's base for dimension `dim` (every
    /// other axis key at the base configuration's value): what a control
    /// is compared against. `dir` as for [`StudyFile::points`].
    pub fn base_statepoint(&self, dir: &Path, dim: i64) -> Option<StatePoint> {
        let other_keys: Vec<String> = self
            .axis_keys()
            .into_iter()
            .filter(|k| !NAMED.iter().any(|(_, sp, _)| sp == k))
            .collect();
        let d = toml::Value::Integer(dim);
        self.point(dir, &[("dim", &d)], &other_keys, None)
            .ok()
            .map(|p| p.statepoint)
    }

    /// A point's run length and the step its analysis starts after, from
    /// its configuration's transit time.
    pub fn lengths(&self, cfg: &RunConfig) -> (u64, u64) {
        let transit = cfg.transit_time();
        let dt = cfg.numerics.dt;
        let target = (self.run.transits * transit / dt).ceil() as u64;
        let steady_from = (self.run.steady_after * transit / dt).round() as u64;
        (target, steady_from)
    }

    /// The base of a point of dimension `dim` (if the grid names one).
    fn base_for(&self, dim: Option<i64>) -> &BaseSpec {
        match dim {
            Some(2) => self.base.two.as_ref().unwrap_or(&self.base.common),
            Some(3) => self.base.three.as_ref().unwrap_or(&self.base.common),
            _ => &self.base.common,
        }
    }

    /// The point that state point `sp` names, made as [`StudyFile::points`]
    /// makes it: every value of the state point applied to the study's
    /// base, with the study's overrides and `[record]` cadences. This is
    /// what a point's `config.toml` must be, so that a point is what its
    /// label says (`run-point` refuses one that differs). A `base.config`
    /// is read relative to `dir`; when it is not found there (the workspace
    /// keeps a copy of the study file, not of its base), `fallback_base`
    /// (the point's own `config.toml`) is the base, and only what the study
    /// itself sets is checked: the state point's values, `base.set` and
    /// `[record]`.
    pub fn point_of(
        &self,
        dir: &Path,
        sp: &StatePoint,
        fallback_base: Option<&str>,
    ) -> Result<Point, StudyError> {
        let other_keys: Vec<String> = self
            .axis_keys()
            .into_iter()
            .filter(|k| !NAMED.iter().any(|(_, sp, _)| sp == k))
            .collect();
        // `dim` picks the base only where the study has per-dimension bases
        // or a dim axis (as in `points`).
        let dim_matters = self.base.two.is_some()
            || self.base.three.is_some()
            || self.axes.grids().iter().any(|g| g.contains_key("dim"));
        let mut values: Vec<(String, toml::Value)> = Vec::new();
        for (key, v) in sp.flat() {
            let axis = match NAMED.iter().find(|(_, s, _)| *s == key) {
                Some(("dim", _, _)) if !dim_matters => continue,
                Some((axis, _, _)) => axis.to_string(),
                None => key,
            };
            values.push((axis, v.to_toml()));
        }
        let chosen: Vec<(&str, &toml::Value)> =
            values.iter().map(|(k, v)| (k.as_str(), v)).collect();
        self.point(dir, &chosen, &other_keys, fallback_base)
    }

    fn point(
        &self,
        dir: &Path,
        chosen: &[(&str, &toml::Value)],
        other_keys: &[String],
        fallback_base: Option<&str>,
    ) -> Result<Point, StudyError> {
        let label = chosen
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(" ");
        let in_point = |e: StudyError| StudyError::InPoint {
            point: label.clone(),
            source: Box::new(e),
        };
        let dim = match chosen.iter().find(|(k, _)| *k == "dim") {
            Some((_, toml::Value::Integer(d))) if *d == 2 || *d == 3 => Some(*d),
            Some((_, v)) => {
                return Err(in_point(StudyError::Range(crate::error::OutOfRange::new(
                    "axes.dim",
                    v.to_string(),
                    "must be 2 or 3",
                ))))
            }
            None => None,
        };
        let base = self.base_for(dim);
        let mut overrides = base.set.clone();
        for (k, v) in &self.record {
            overrides.push(format!("record.{k}={v}"));
        }
        for (k, v) in chosen {
            let key = match NAMED.iter().find(|(a, _, _)| a == k) {
                Some((_, _, "dim")) => continue,
                Some((_, _, cfg_key)) => *cfg_key,
                None => k,
            };
            let v = match (key, v) {
                // A whole number where a float belongs.
                ("turbulence.reynolds" | "particles.volume_fraction", toml::Value::Integer(i)) => {
                    toml::Value::Float(*i as f64)
                }
                _ => (*v).clone(),
            };
            overrides.push(format!("{key}={v}"));
        }
        let cfg = match (&base.preset, &base.config) {
            (_, Some(f)) => {
                let path = dir.join(f);
                let text = match (std::fs::read_to_string(&path), fallback_base) {
                    (Ok(t), _) => t,
                    (Err(e), Some(t)) if e.kind() == std::io::ErrorKind::NotFound => t.to_string(),
                    (Err(e), _) => {
                        return Err(StudyError::Io {
                            path: path.clone(),
                            source: e,
                        })
                    }
                };
                RunConfig::from_toml_with(&text, &overrides)
            }
            (p, None) => RunConfig::preset(p.as_deref().unwrap_or("quick-2d"), &overrides),
        }
        .map_err(|e| in_point(StudyError::Config(e)))?;
        if let Some(d) = dim {
            if cfg.dim().n() as i64 != d {
                return Err(in_point(StudyError::Range(crate::error::OutOfRange::new(
                    "axes.dim",
                    d,
                    format!(
                        "the base of this point is a {}D box; give a [base.{d}d] with a {d}D preset or config",
                        cfg.dim().n()
                    ),
                ))));
            }
        }
        cfg.validate(false)
            .map_err(|e| in_point(StudyError::Config(e)))?;
        // The state point: the values as the configuration holds them.
        let table = toml::Value::try_from(&cfg).expect("config to toml");
        let lookup = |key: &str| -> Option<toml::Value> {
            let mut v = &table;
            for p in key.split('.') {
                v = v.get(p)?;
            }
            Some(v.clone())
        };
        let mut sp = StatePoint::default();
        for (_, sp_key, cfg_key) in NAMED {
            let v = lookup(cfg_key).expect("named keys exist in every config");
            sp.insert(sp_key, Value::from_toml(&v));
        }
        for k in other_keys {
            // A key that one grid varies and another leaves at the base
            // value: every point carries it, so that ids compare alike.
            if let Some(v) = lookup(k) {
                sp.insert(k, Value::from_toml(&v));
            } else if let Some((_, v)) = chosen.iter().find(|(c, _)| c == k) {
                sp.insert(k, Value::from_toml(v));
            }
        }
        let (target, steady_from) = self.lengths(&cfg);
        if target == 0 || target > crate::record::MAX_STEPS {
            return Err(in_point(StudyError::Range(crate::error::OutOfRange::new(
                "run.transits",
                self.run.transits,
                format!(
                    "gives {target} steps for this point; a run has 1 to {:e} steps",
                    crate::record::MAX_STEPS as f64
                ),
            ))));
        }
        Ok(Point {
            id: sp.id(),
            statepoint: sp,
            cfg,
            target,
            steady_from,
        })
    }
}

/// The cartesian product of the axes, the last axis varying fastest.
fn product<'a>(axes: &[(&'a str, &'a Vec<toml::Value>)]) -> Vec<Vec<(&'a str, &'a toml::Value)>> {
    let mut out: Vec<Vec<(&str, &toml::Value)>> = vec![Vec::new()];
    for (k, values) in axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                values.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push((*k, v));
                    p
                })
            })
            .collect();
    }
    out
}
