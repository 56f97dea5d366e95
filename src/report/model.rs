//! The report's model: the paper's numbers the claims compare against,
//! one row per point ([`PointRow`]), the seeds of one (dim, R, rho,
//! condition) combined into a [`Group`], the controls, the missing points
//! and the claims' results, all in one [`StudyReport`]. It is plain data
//! (serialised as `report.json`) with the queries the claims and figures
//! share, so that both select the same groups.

use super::stats::Est;
use crate::analysis::Report as Analysis;
use serde::Serialize;
use std::collections::BTreeMap;

/// The paper's R_lambda values (Table I): the sweep a full reproduction needs.
pub const TABLE_R: [f64; 12] = crate::params::PAPER_R;

/// The paper's crossover R_c.
pub const PAPER_RC: f64 = 300.0;

/// The paper's R above which contacts are said to dominate.
pub const CONTACT_R: f64 = 400.0;

/// One point as the report sees it. `Default` is a point with nothing
/// measured, which its analysis then fills in.
#[derive(Clone, Debug, Default, Serialize)]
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
    /// How the model was integrated (`numerics.integrator`: "fixed" or
    /// "multistep"): not part of the condition, since the convergence
    /// study shows the two are the same model (docs/convergence), but
    /// said for every point.
    pub integrator: String,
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
    /// The x range of the slices the line is fitted to [m] (no empty
    /// interval, not saturated).
    pub fit_range: Option<(f64, f64)>,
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
    /// The tracers' velocity standard deviation sigma_u [m/s].
    pub sigma_u: f64,
    /// The mean flow <u_s> [m/s].
    pub mean_velocity: f64,
    /// The quadratic drag's coefficient beta = 3 rho_f C_d / (8 rho_i r)
    /// [1/m]: dv/dt = beta |u - v| (u - v).
    pub beta: f64,
    /// The channel's length and width L_x, L_y [m].
    pub lx: f64,
    /// See `lx`.
    pub ly: f64,
}

/// How a table names a condition: "base" for the study's base (the empty
/// condition string), else the condition with its numbers at 3 significant
/// digits ("material.damping=3.16e-6, material.stiffness=10"), for a reader;
/// the condition itself, in full, stays the key (and the CSV's value).
pub fn condition_label(condition: &str) -> String {
    if condition.is_empty() {
        return "base".into();
    }
    condition
        .split(", ")
        .map(|kv| match kv.split_once('=') {
            Some((k, v)) => match v.parse::<f64>() {
                Ok(x) if x.is_finite() => format!("{k}={}", crate::text::sig(x, 3)),
                _ => kv.to_string(),
            },
            None => kv.to_string(),
        })
        .collect::<Vec<_>>()
        .join(", ")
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
pub struct ClaimResult {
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
    /// The file in which the criterion is fixed, named in the report's text
    /// (not in report.json: it is where the code is, not a result).
    #[serde(skip)]
    pub source: &'static str,
    /// The verdict.
    pub verdict: Verdict,
    /// The one-line reason for the verdict.
    pub why: String,
    /// The measured numbers, one line each.
    pub evidence: Vec<String>,
    /// The tests the verdict rests on, each with its margin and p-values.
    pub tests: Vec<SubTest>,
    /// A table: header and rows.
    pub table: Option<(Vec<String>, Vec<Vec<String>>)>,
    /// Figure names (files `NAME.svg`).
    pub figures: Vec<String>,
}

/// One test of a claim: what it asks, how, and its two p-values. A claim
/// is reproduced when every one of its tests supports it (an
/// intersection-union test: each at level ALPHA, no correction needed),
/// contradicted when any test is against it after Holm's correction over
/// the claim's tests (the family whose any rejection would contradict).
#[derive(Clone, Debug, Serialize)]
pub struct SubTest {
    /// What is tested, in words ("2D ρ_v = 0.2: dΛ/dx rises over R <= 300").
    pub what: String,
    /// The test ("one-sided t on the weighted slope", "equivalence, TOST").
    pub test: String,
    /// The margin, in words ("0", "±5 % of the mean").
    pub margin: String,
    /// The estimate tested, with its error and degrees of freedom.
    pub estimate: Option<Est>,
    /// The p-value of the test for the claim (its null: the claim's
    /// statement fails here); `None` where it cannot be run.
    pub p_for: Option<f64>,
    /// The p-value of the test against the claim (null: the statement
    /// holds), before correction.
    pub p_against: Option<f64>,
    /// `p_against` after Holm's correction over the claim's tests.
    pub p_against_holm: Option<f64>,
    /// supports (p_for < ALPHA), against (p_against_holm < ALPHA), or
    /// neither.
    pub outcome: Verdict,
    /// Why it could not be run, or a remark.
    pub note: String,
}

impl SubTest {
    /// An equivalence test of `est`: it supports the claim when the
    /// estimate is shown inside [lo, hi] (two one-sided t tests) and is
    /// against it when shown outside; without a seed error it cannot be
    /// run, and says `why_not`.
    pub fn equivalence(
        what: String,
        test: &str,
        margin: &str,
        est: Option<Est>,
        (lo, hi): (f64, f64),
        why_not: String,
    ) -> SubTest {
        match est.filter(|e| e.testable().is_some()) {
            Some(e) => SubTest {
                p_for: e.p_inside(lo, hi),
                p_against: e.p_outside(lo, hi),
                estimate: Some(e),
                ..SubTest::untestable(what, test, margin, String::new())
            },
            None => SubTest::untestable(what, test, margin, why_not),
        }
    }

    /// A direction test of `est` against 0: it supports the claim when the
    /// estimate is shown above 0 (`above`) or below it, and is against it
    /// when shown the other way (one-sided t each).
    pub fn direction(
        what: String,
        test: &str,
        est: Option<Est>,
        above: bool,
        why_not: String,
    ) -> SubTest {
        match est.filter(|e| e.testable().is_some()) {
            Some(e) => {
                let (up, down) = (e.p_above(0.0), e.p_below(0.0));
                SubTest {
                    p_for: if above { up } else { down },
                    p_against: if above { down } else { up },
                    estimate: Some(e),
                    ..SubTest::untestable(what, test, "0", String::new())
                }
            }
            None => SubTest::untestable(what, test, "0", why_not),
        }
    }

    /// A test that could not be run, and why: it counts as inconclusive.
    pub fn untestable(what: String, test: &str, margin: &str, note: String) -> SubTest {
        SubTest {
            what,
            test: test.into(),
            margin: margin.into(),
            estimate: None,
            p_for: None,
            p_against: None,
            p_against_holm: None,
            outcome: Verdict::Inconclusive,
            note,
        }
    }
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
    pub claims: Vec<ClaimResult>,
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

impl Verdict {
    /// Counts of each verdict, for a one-line summary.
    pub fn tally(claims: &[ClaimResult]) -> String {
        let n = |v: Verdict| claims.iter().filter(|c| c.verdict == v).count();
        format!(
            "{} reproduced, {} contradicted, {} inconclusive",
            n(Verdict::Reproduced),
            n(Verdict::Contradicted),
            n(Verdict::Inconclusive)
        )
    }
}
