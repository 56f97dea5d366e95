//! The reproduction report: every claim of the paper checked against a
//! study's points, each with its evidence, a criterion fixed here in the
//! code before any result was looked at, and a verdict (reproduced,
//! contradicted or inconclusive, saying why).
//!
//! The report reads each point's `analysis.json` (written by `study
//! run-point`); it re-runs nothing. Points are grouped by dimension, R,
//! density and *condition* (the values of every other axis that differ from
//! the study's base: a control such as contacts off). Within a group the
//! seeds give the error bar (standard error of the mean over seeds); a
//! group of one seed takes the within-run block error of `analysis::Blocks`
//! instead, which is a lower bound (see there). Each number says which.
//!
//! The verdicts use two-standard-error tests throughout ("differs" means
//! by more than 2 combined standard errors); a test that lacks the points
//! or the error bars it needs makes the claim inconclusive and says what is
//! missing, with the core-hours the missing points would cost.

use super::cost::{point_cost, Rate};
use super::statepoint::Value;
use super::workspace::{point_state, PointState, Workspace, ANALYSIS_FILE};
use super::StudyError;
use crate::analysis::Report as Analysis;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The paper's R_lambda values (Table I): the sweep a full reproduction needs.
pub const TABLE_R: [f64; 12] = crate::params::PAPER_R;

/// The paper's crossover R_c.
pub const PAPER_RC: f64 = 300.0;

/// The paper's R above which contacts are said to dominate.
pub const CONTACT_R: f64 = 400.0;

/// "Differs": by more than this many combined standard errors.
pub const Z: f64 = 2.0;

/// A number with its standard error and where the error comes from.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Est {
    /// The value.
    pub value: f64,
    /// Its standard error, if known.
    pub se: Option<f64>,
    /// "seeds (n)", "blocks (1 seed)", "fit (1 seed)" or "none".
    pub error_from: String,
}

impl Est {
    /// (self - o) in combined standard errors, if both have one.
    pub fn z_diff(&self, o: &Est) -> Option<f64> {
        let (a, b) = (self.se?, o.se?);
        let s = (a * a + b * b).sqrt();
        (s > 0.0).then(|| (self.value - o.value) / s)
    }

    /// "v +- se" with 3 significant digits.
    pub fn show(&self) -> String {
        match self.se {
            Some(s) => format!("{} ± {}", sig(self.value), sig2(s)),
            None => sig(self.value),
        }
    }

    /// The ratio self / o with the propagated relative error.
    pub fn ratio(&self, o: &Est) -> Option<Est> {
        if o.value == 0.0 {
            return None;
        }
        let r = self.value / o.value;
        let se = match (self.se, o.se) {
            (Some(a), Some(b)) if self.value != 0.0 => {
                Some(r.abs() * ((a / self.value).powi(2) + (b / o.value).powi(2)).sqrt())
            }
            _ => None,
        };
        Some(Est {
            value: r,
            se,
            error_from: format!("{} / {}", self.error_from, o.error_from),
        })
    }
}

fn sig(v: f64) -> String {
    crate::analysis::output::sig(v, 3)
}
fn sig2(v: f64) -> String {
    crate::analysis::output::sig(v, 2)
}

/// One point as the report sees it.
#[derive(Clone, Debug, Serialize)]
pub struct PointRow {
    /// Job id.
    pub id: String,
    /// State-point label.
    pub label: String,
    /// Dimension.
    pub dim: usize,
    /// R_lambda.
    pub reynolds: f64,
    /// rho_v.
    pub volume_fraction: f64,
    /// Seed.
    pub seed: i64,
    /// The condition: the other axes' values that differ from the base
    /// ("key=value" joined by ", "; empty for the base itself).
    pub condition: String,
    /// complete, running, stopped, failed, ...
    pub state: String,
    /// Why the point is not used, if it is not.
    pub excluded: Option<String>,
    /// dLambda/dx from the line fit [1/m].
    pub slope: Option<f64>,
    /// Its least-squares standard error [1/m].
    pub slope_fit_se: Option<f64>,
    /// Block mean and standard error of dLambda/dx [1/m].
    pub slope_blocks: Option<(f64, f64)>,
    /// R^2 of the Lambda(x) line.
    pub r2: Option<f64>,
    /// Where the fitted line crosses Lambda = 0 [m].
    pub entrance_length: Option<f64>,
    /// Sign runs of the fit residuals, the number expected at random and
    /// its standard deviation (Wald-Wolfowitz).
    pub residual_runs: Option<(usize, f64, f64)>,
    /// D(x_ref) [m^2/s].
    pub d_ref: Option<f64>,
    /// Its block standard error.
    pub d_ref_block_se: Option<f64>,
    /// MSD exponent of the free particles, and its fit standard error.
    pub msd_exponent: Option<(f64, Option<f64>)>,
    /// Particles followed, of them reflected.
    pub msd_particles: Option<(u64, u64)>,
    /// L_y / n_s [m]: dLambda/dx times this is a box-independent rate.
    pub interval_width: Option<f64>,
    /// Core-hours left to finish the point.
    pub core_hours_left: f64,
    /// The model's time scales.
    pub scales: Scales,
    #[serde(skip)]
    pub(crate) analysis: Option<Box<Analysis>>,
}

/// The model's time scales of a point (all from its configuration, as
/// `chanmix params` derives them).
#[derive(Clone, Debug, Default, Serialize, PartialEq)]
pub struct Scales {
    /// Transit time L_x / <u_s> [s].
    pub transit: f64,
    /// Lagrangian integral time T_L [s].
    pub t_lagrangian: f64,
    /// Dissipation time t_eta [s].
    pub t_eta: f64,
    /// Kolmogorov time tau_eta [s].
    pub tau_eta: f64,
    /// Stokes time tau_i [s] (the linear-drag control's response time).
    pub tau_stokes: f64,
    /// Quadratic-drag response time at a slip of sigma_u, 1/(beta sigma_u) [s].
    pub tau_quadratic: f64,
    /// Stokes number St = tau_i / tau_eta.
    pub stokes: f64,
}

fn scales_of(cfg: &crate::config::RunConfig) -> Scales {
    let d = cfg.derived();
    let m = &cfg.material;
    let beta = 0.375 * m.fluid_density * m.drag_coefficient / (m.density * m.radius);
    Scales {
        transit: cfg.transit_time(),
        t_lagrangian: d.t_lagrangian,
        t_eta: d.t_eta,
        tau_eta: d.tau_eta,
        tau_stokes: d.stokes * d.tau_eta,
        tau_quadratic: 1.0 / (beta * d.sigma_u2.sqrt()),
        stokes: d.stokes,
    }
}

/// How a table names a condition: "base" for the study's base (the empty
/// condition string), else the condition itself (e.g. "contacts=false").
pub fn condition_label(condition: &str) -> String {
    if condition.is_empty() {
        "base".into()
    } else {
        condition.to_string()
    }
}

/// The points of one (dim, R, rho, condition), over seeds.
#[derive(Clone, Debug, Serialize)]
pub struct Group {
    /// Dimension.
    pub dim: usize,
    /// R_lambda.
    pub reynolds: f64,
    /// rho_v.
    pub volume_fraction: f64,
    /// The condition ("" for the base).
    pub condition: String,
    /// Seeds analysed.
    pub seeds: Vec<i64>,
    /// dLambda/dx [1/m].
    pub slope: Option<Est>,
    /// (L_y / n_s) dLambda/dx: the rate in interval widths per unit length.
    pub rate: Option<Est>,
    /// D(x_ref) [m^2/s].
    pub d_ref: Option<Est>,
    /// MSD exponent of the free particles.
    pub msd_exponent: Option<Est>,
    /// Smallest R^2 of Lambda(x) over the seeds.
    pub r2_min: Option<f64>,
    /// Indices into the report's points.
    pub points: Vec<usize>,
}

/// Combines per-seed values: the mean with the seeds' standard error if
/// there are two or more, else the one value with its own error.
fn combine(vals: &[(f64, Option<f64>)], single_kind: &str) -> Option<Est> {
    match vals.len() {
        0 => None,
        1 => Some(Est {
            value: vals[0].0,
            se: vals[0].1,
            error_from: if vals[0].1.is_some() {
                format!("{single_kind} (1 seed)")
            } else {
                "none (1 seed)".into()
            },
        }),
        n => {
            let m = vals.iter().map(|v| v.0).sum::<f64>() / n as f64;
            let var = vals.iter().map(|v| (v.0 - m).powi(2)).sum::<f64>() / (n as f64 - 1.0);
            Some(Est {
                value: m,
                se: Some((var / n as f64).sqrt()),
                error_from: format!("seeds ({n})"),
            })
        }
    }
}

/// A claim's outcome.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Our runs agree with the claim by its criterion.
    Reproduced,
    /// Our runs disagree with it by its criterion.
    Contradicted,
    /// The evidence is not enough to decide (the reason is given).
    Inconclusive,
}

impl Verdict {
    /// The word.
    pub fn word(self) -> &'static str {
        match self {
            Verdict::Reproduced => "reproduced",
            Verdict::Contradicted => "contradicted",
            Verdict::Inconclusive => "inconclusive",
        }
    }
}

/// One claim of the paper and what the study says about it.
#[derive(Clone, Debug, Serialize)]
pub struct Claim {
    /// 1..7.
    pub number: usize,
    /// A short title.
    pub title: String,
    /// The paper's claim, paraphrased.
    pub paper: String,
    /// The paper's figure.
    pub figure: String,
    /// The criterion (fixed in the code).
    pub criterion: String,
    /// The verdict.
    pub verdict: Verdict,
    /// The one-line reason for the verdict.
    pub why: String,
    /// The measured numbers, one line each.
    pub evidence: Vec<String>,
    /// A table: header and rows.
    pub table: Option<(Vec<String>, Vec<Vec<String>>)>,
    /// Figure names (files `NAME.svg`).
    pub figures: Vec<String>,
}

/// A control compared with the base at the same (dim, R, rho).
#[derive(Clone, Debug, Serialize)]
pub struct ControlRow {
    /// The condition.
    pub condition: String,
    /// Dimension.
    pub dim: usize,
    /// R_lambda.
    pub reynolds: f64,
    /// rho_v.
    pub volume_fraction: f64,
    /// dLambda/dx of the control over that of the base.
    pub slope_ratio: Option<Est>,
    /// Its difference from the base in combined standard errors.
    pub slope_z: Option<f64>,
    /// D(x_ref) ratio.
    pub d_ref_ratio: Option<Est>,
    /// MSD exponent: control and base.
    pub msd_exponents: (Option<Est>, Option<Est>),
    /// One sentence: what changes and what does not.
    pub statement: String,
}

/// A point the claims would need but the study does not hold.
#[derive(Clone, Debug, Serialize)]
pub struct Missing {
    /// Dimension.
    pub dim: usize,
    /// R_lambda.
    pub reynolds: f64,
    /// rho_v.
    pub volume_fraction: f64,
    /// The condition.
    pub condition: String,
    /// Estimated cost of one seed [core-hours].
    pub core_hours: f64,
}

/// The whole report.
#[derive(Clone, Debug, Serialize)]
pub struct StudyReport {
    /// The study's name.
    pub study: String,
    /// Its description.
    pub description: String,
    /// The workspace, as given.
    pub workspace: String,
    /// chanmix version and commit.
    pub chanmix: String,
    /// When the report was made (UTC).
    pub made: String,
    /// Points by state.
    pub states: BTreeMap<String, usize>,
    /// Every point.
    pub points: Vec<PointRow>,
    /// The groups.
    pub groups: Vec<Group>,
    /// The claims, 1..7.
    pub claims: Vec<Claim>,
    /// The controls against the base.
    pub controls: Vec<ControlRow>,
    /// Points of the paper's sweep not in the study.
    pub missing: Vec<Missing>,
    /// Core-hours left for the study's own unfinished points.
    pub core_hours_left: f64,
    /// The rate the costs assume.
    pub rate: String,
    /// Remarks.
    pub notes: Vec<String>,
}

/// Reads the workspace and builds the report (no figures yet: see
/// [`super::report_out`]).
pub fn build(ws: &Workspace) -> Result<StudyReport, StudyError> {
    let dirs = ws.points()?;
    if dirs.is_empty() {
        return Err(StudyError::NotAWorkspace {
            path: ws.root.clone(),
            why: "it holds no points".into(),
        });
    }
    let rate = Rate::current();
    let keys = ws.study.axis_keys();
    let other: Vec<String> = keys
        .iter()
        .filter(|k| !["dim", "reynolds", "volume_fraction", "seed"].contains(&k.as_str()))
        .cloned()
        .collect();
    let mut base_sp: BTreeMap<i64, Option<super::StatePoint>> = BTreeMap::new();
    let mut points = Vec::new();
    let mut states: BTreeMap<String, usize> = BTreeMap::new();
    let mut notes = Vec::new();
    for p in &dirs {
        let sp = &p.point.statepoint;
        let dim = p.point.cfg.dim().n();
        let base = base_sp
            .entry(dim as i64)
            .or_insert_with(|| ws.study.base_statepoint(&ws.root, dim as i64));
        let condition: Vec<String> = other
            .iter()
            .filter_map(|k| {
                let v = sp.get(k)?;
                let b = base.as_ref().and_then(|b| b.get(k));
                (Some(v) != b).then(|| format!("{k}={}", v.display()))
            })
            .collect();
        let state = point_state(p);
        *states.entry(state.word().to_string()).or_default() += 1;
        let target = p.point.target;
        let left_frac = 1.0 - state.steps_done(target) as f64 / target.max(1) as f64;
        let cost = point_cost(&p.point, &rate);
        let mut row = PointRow {
            id: p.point.id.clone(),
            label: p.label(),
            dim,
            // The state point's values, as the label (the same as the
            // configuration's unless the point is inconsistent, and then
            // the row says so and is not used).
            reynolds: match sp.get("reynolds") {
                Some(Value::Float(r)) => *r,
                _ => p.point.cfg.turbulence.reynolds,
            },
            volume_fraction: match sp.get("volume_fraction") {
                Some(Value::Float(v)) => *v,
                _ => p.point.cfg.particles.volume_fraction,
            },
            seed: match sp.get("seed") {
                Some(Value::Int(s)) => *s,
                _ => p.point.cfg.seed as i64,
            },
            condition: condition.join(", "),
            state: state.word().to_string(),
            excluded: None,
            slope: None,
            slope_fit_se: None,
            slope_blocks: None,
            r2: None,
            entrance_length: None,
            residual_runs: None,
            d_ref: None,
            d_ref_block_se: None,
            msd_exponent: None,
            msd_particles: None,
            interval_width: None,
            core_hours_left: cost.core_seconds * left_frac / 3600.0,
            scales: scales_of(&p.point.cfg),
            analysis: None,
        };
        match &state {
            PointState::Complete => match read_analysis(&p.file(ANALYSIS_FILE)) {
                Ok(a) => fill(&mut row, a),
                Err(why) => row.excluded = Some(format!("its analysis.json cannot be used: {why}")),
            },
            PointState::Failed { error, .. } => row.excluded = Some(format!("failed: {error}")),
            PointState::Corrupt { error } => row.excluded = Some(format!("corrupt: {error}")),
            PointState::Inconsistent { error } => {
                row.excluded = Some(format!(
                    "inconsistent (its files disagree; not used): {error}"
                ))
            }
            PointState::Recorded { note: Some(why) } => {
                row.excluded = Some(format!(
                "its analysis is not used: {why}; `chanmix study run-point {}` analyses it again",
                p.dir.display()
            ))
            }
            s => row.excluded = Some(format!("not finished ({})", s.word())),
        }
        points.push(row);
    }
    let used = points.iter().filter(|p| p.excluded.is_none()).count();
    if used == 0 {
        notes.push("no point is complete yet: every claim is inconclusive".into());
    }
    let groups = group(&points);
    let missing = missing_points(ws, &dirs, &points, &rate);
    let core_hours_left = points.iter().map(|p| p.core_hours_left).sum();
    let mut r = StudyReport {
        study: ws.study.name.clone(),
        description: ws.study.description.clone(),
        workspace: ws.root.display().to_string(),
        chanmix: format!(
            "chanmix {} (commit {})",
            env!("CARGO_PKG_VERSION"),
            env!("CHANMIX_COMMIT")
        ),
        made: super::workspace::utc_now(),
        states,
        points,
        groups,
        claims: Vec::new(),
        controls: Vec::new(),
        missing,
        core_hours_left,
        rate: rate.source.clone(),
        notes,
    };
    r.controls = controls(&r);
    if let Some(n) = dt_note(&r.controls) {
        r.notes.push(n);
    }
    r.claims = super::claims::all(&r);
    Ok(r)
}

fn read_analysis(path: &Path) -> Result<Analysis, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| {
        format!("{e} (written by another chanmix? re-run `chanmix study run-point` on it)")
    })
}

fn fill(row: &mut PointRow, a: Analysis) {
    let m = &a.measures;
    if let Some(f) = &m.lambda_fit {
        row.slope = Some(f.slope);
        row.slope_fit_se = f.slope_se;
        row.r2 = f.r2;
        if f.slope != 0.0 {
            row.entrance_length = Some(-f.intercept / f.slope);
        }
        let res: Vec<f64> = m
            .lambda
            .iter()
            .filter(|l| l.in_fit)
            .map(|l| l.lambda - (f.intercept + f.slope * l.x))
            .collect();
        let pos = res.iter().filter(|r| **r > 0.0).count() as f64;
        let neg = res.iter().filter(|r| **r < 0.0).count() as f64;
        let n = pos + neg;
        if n >= 3.0 && pos > 0.0 && neg > 0.0 {
            let runs = 1 + res
                .windows(2)
                .filter(|w| (w[0] > 0.0) != (w[1] > 0.0))
                .count();
            let pn = 2.0 * pos * neg;
            let var = pn * (pn - n) / (n * n * (n - 1.0));
            row.residual_runs = Some((runs, 1.0 + pn / n, var.max(0.0).sqrt()));
        }
    }
    if let Some(b) = &a.blocks {
        if let (Some(mn), Some(se)) = (b.slope_mean, b.slope_se) {
            row.slope_blocks = Some((mn, se));
        }
        row.d_ref_block_se = b.d_ref_se;
    }
    row.d_ref = m.d_ref;
    if let Some(ms) = &a.msd {
        row.msd_exponent = ms.exponent.map(|e| (e, ms.exponent_se));
        row.msd_particles = Some((ms.particles, ms.reflected_particles));
    }
    row.interval_width = a
        .geometry
        .lengths
        .get(1)
        .map(|ly| ly / a.geometry.ny as f64);
    row.analysis = Some(Box::new(a));
}

fn key(p: &PointRow) -> (usize, u64, u64, String) {
    (
        p.dim,
        p.reynolds.to_bits(),
        p.volume_fraction.to_bits(),
        p.condition.clone(),
    )
}

fn group(points: &[PointRow]) -> Vec<Group> {
    let mut by: BTreeMap<(usize, u64, u64, String), Vec<usize>> = BTreeMap::new();
    for (i, p) in points.iter().enumerate() {
        if p.excluded.is_none() {
            by.entry(key(p)).or_default().push(i);
        }
    }
    let mut out: Vec<Group> = by
        .into_values()
        .map(|idx| {
            let ps: Vec<&PointRow> = idx.iter().map(|&i| &points[i]).collect();
            let slopes: Vec<(f64, Option<f64>)> = ps
                .iter()
                .filter_map(|p| p.slope.map(|s| (s, p.slope_blocks.map(|b| b.1))))
                .collect();
            let w = ps[0].interval_width.unwrap_or(f64::NAN);
            let rates: Vec<(f64, Option<f64>)> = slopes
                .iter()
                .map(|&(s, e)| (s * w, e.map(|e| e * w)))
                .collect();
            let drefs: Vec<(f64, Option<f64>)> = ps
                .iter()
                .filter_map(|p| p.d_ref.map(|d| (d, p.d_ref_block_se)))
                .collect();
            let exps: Vec<(f64, Option<f64>)> = ps.iter().filter_map(|p| p.msd_exponent).collect();
            Group {
                dim: ps[0].dim,
                reynolds: ps[0].reynolds,
                volume_fraction: ps[0].volume_fraction,
                condition: ps[0].condition.clone(),
                seeds: ps.iter().map(|p| p.seed).collect(),
                slope: combine(&slopes, "blocks"),
                rate: combine(&rates, "blocks").filter(|r| r.value.is_finite()),
                d_ref: combine(&drefs, "blocks"),
                msd_exponent: combine(&exps, "fit"),
                r2_min: ps.iter().filter_map(|p| p.r2).reduce(f64::min),
                points: idx,
            }
        })
        .collect();
    out.sort_by(|a, b| {
        (
            a.dim,
            &a.condition,
            a.volume_fraction.to_bits(),
            a.reynolds.to_bits(),
        )
            .cmp(&(
                b.dim,
                &b.condition,
                b.volume_fraction.to_bits(),
                b.reynolds.to_bits(),
            ))
    });
    out
}

impl StudyReport {
    /// The groups of the base condition in `dim` at `rho`, by R.
    pub fn base_series(&self, dim: usize, rho: f64) -> Vec<&Group> {
        self.series(dim, rho, "")
    }

    /// The groups of `condition` in `dim` at `rho`, by R.
    pub fn series(&self, dim: usize, rho: f64, condition: &str) -> Vec<&Group> {
        let mut v: Vec<&Group> = self
            .groups
            .iter()
            .filter(|g| g.dim == dim && g.volume_fraction == rho && g.condition == condition)
            .collect();
        v.sort_by(|a, b| a.reynolds.total_cmp(&b.reynolds));
        v
    }

    /// The base condition's densities in `dim`, the one with most R first.
    pub fn densities(&self, dim: usize) -> Vec<f64> {
        let mut count: BTreeMap<u64, usize> = BTreeMap::new();
        for g in self
            .groups
            .iter()
            .filter(|g| g.dim == dim && g.condition.is_empty())
        {
            *count.entry(g.volume_fraction.to_bits()).or_default() += 1;
        }
        let mut v: Vec<(usize, f64)> = count
            .into_iter()
            .map(|(b, n)| (n, f64::from_bits(b)))
            .collect();
        v.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.total_cmp(&b.1)));
        v.into_iter().map(|x| x.1).collect()
    }

    /// The conditions other than the base, in order of appearance.
    pub fn conditions(&self) -> Vec<String> {
        let mut v: Vec<String> = Vec::new();
        for g in &self.groups {
            if !g.condition.is_empty() && !v.contains(&g.condition) {
                v.push(g.condition.clone());
            }
        }
        v
    }

    /// The base group at the same (dim, R, rho) as `g`.
    pub fn base_of(&self, g: &Group) -> Option<&Group> {
        self.groups.iter().find(|b| {
            b.condition.is_empty()
                && b.dim == g.dim
                && b.reynolds == g.reynolds
                && b.volume_fraction == g.volume_fraction
        })
    }
}

fn controls(r: &StudyReport) -> Vec<ControlRow> {
    let mut out = Vec::new();
    for g in r.groups.iter().filter(|g| !g.condition.is_empty()) {
        let Some(b) = r.base_of(g) else { continue };
        let slope_ratio = match (&g.slope, &b.slope) {
            (Some(a), Some(c)) => a.ratio(c),
            _ => None,
        };
        let slope_z = match (&g.slope, &b.slope) {
            (Some(a), Some(c)) => a.z_diff(c),
            _ => None,
        };
        let d_ref_ratio = match (&g.d_ref, &b.d_ref) {
            (Some(a), Some(c)) => a.ratio(c),
            _ => None,
        };
        let statement = match (&slope_ratio, slope_z) {
            (Some(q), Some(z)) if z.abs() > Z => format!(
                "changes dLambda/dx: {} times the base ({:+.1} standard errors)",
                q.show(),
                z
            ),
            (Some(q), Some(z)) => format!(
                "does not change dLambda/dx beyond the errors: {} times the base ({z:+.1} standard errors)",
                q.show()
            ),
            (Some(q), None) => format!(
                "dLambda/dx is {} times the base (no error bar: cannot say whether that is significant)",
                q.show()
            ),
            _ => "dLambda/dx undefined in the control or the base".into(),
        };
        out.push(ControlRow {
            condition: g.condition.clone(),
            dim: g.dim,
            reynolds: g.reynolds,
            volume_fraction: g.volume_fraction,
            slope_ratio,
            slope_z,
            d_ref_ratio,
            msd_exponents: (g.msd_exponent.clone(), b.msd_exponent.clone()),
            statement,
        });
    }
    out
}

/// What the time-step controls say about convergence: whether the larger
/// dt changes dLambda/dx anywhere it was tried.
fn dt_note(controls: &[ControlRow]) -> Option<String> {
    let larger: Vec<&ControlRow> = controls
        .iter()
        .filter(|c| c.condition.starts_with("numerics.dt="))
        .collect();
    if larger.is_empty() {
        return None;
    }
    let tested: Vec<(&ControlRow, f64)> = larger
        .iter()
        .filter_map(|c| c.slope_z.map(|z| (*c, z)))
        .collect();
    let list = tested
        .iter()
        .map(|(c, z)| format!("{} at R = {}: {z:+.1} SE", c.condition, c.reynolds))
        .collect::<Vec<_>>()
        .join(", ");
    Some(if tested.is_empty() {
        "time-step controls: no error bars, so convergence in dt cannot be judged".into()
    } else if tested.iter().all(|(_, z)| z.abs() <= Z) {
        format!("time-step controls: dLambda/dx does not change beyond the errors at any dt tried ({list}); a study may use the largest of them (it halves the cost per doubling)")
    } else {
        format!("time-step controls: dLambda/dx changes with dt beyond the errors ({list}); keep the base dt")
    })
}

/// The paper's R values missing from each (dim, rho, condition) the study
/// holds, with the cost of one seed at the study's own run length.
fn missing_points(
    ws: &Workspace,
    dirs: &[super::workspace::PointDir],
    points: &[PointRow],
    rate: &Rate,
) -> Vec<Missing> {
    let mut seen: BTreeMap<(usize, u64, String), (usize, Vec<u64>)> = BTreeMap::new();
    for (i, p) in points.iter().enumerate() {
        let e = seen
            .entry((p.dim, p.volume_fraction.to_bits(), p.condition.clone()))
            .or_insert((i, Vec::new()));
        e.1.push(p.reynolds.to_bits());
    }
    let mut out = Vec::new();
    for ((dim, rho, cond), (i, have)) in seen {
        for r in TABLE_R {
            if have.contains(&r.to_bits()) {
                continue;
            }
            let mut point = dirs[i].point.clone();
            point.cfg.turbulence.reynolds = r;
            let (target, _) = ws.study.lengths(&point.cfg);
            point.target = target;
            let c = point_cost(&point, rate);
            out.push(Missing {
                dim,
                reynolds: r,
                volume_fraction: f64::from_bits(rho),
                condition: cond.clone(),
                core_hours: c.core_seconds / 3600.0,
            });
        }
    }
    out
}
