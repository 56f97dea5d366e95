//! What the claims share: the cells and phrases their tables and reasons
//! have in common and the way a claim's parts combine into one verdict,
//! so that every claim words and decides these the same way.

use crate::report::model::{condition_label, ClaimResult, Group, StudyReport, SubTest, Verdict};
use crate::report::stats::{holm, show_p, sig3 as fmt, Est, ALPHA};

/// What a claim is, apart from any result: its number, title, the paper's
/// text and figure, and the file that holds its criterion. Each claim file
/// writes one as a constant, so that every path of the claim (an early
/// "no points" as much as the full test) reports the same claim.
#[derive(Clone, Copy, Debug)]
pub struct ClaimSpec {
    /// 1..7.
    pub number: usize,
    /// A short title.
    pub title: &'static str,
    /// The paper's claim, paraphrased.
    pub paper: &'static str,
    /// The paper's figure.
    pub figure: &'static str,
    /// The claim's file (from the repository root), which the report names
    /// as where the criterion is fixed.
    pub source: &'static str,
}

impl ClaimSpec {
    /// The claim's result with this claim's description, the criterion and
    /// the verdict; no evidence, table or figure (a claim adds those with
    /// `ClaimResult { evidence, ..spec.result(..) }`).
    pub fn result(&self, criterion: String, verdict: Verdict, why: String) -> ClaimResult {
        ClaimResult {
            number: self.number,
            title: self.title.into(),
            paper: self.paper.into(),
            figure: self.figure.into(),
            criterion,
            source: self.source,
            verdict,
            why,
            evidence: Vec::new(),
            tests: Vec::new(),
            table: None,
            figures: Vec::new(),
        }
    }
}

/// An estimate as "v ± se", or "-" where there is none: a table cell.
pub fn est_or_dash(e: &Option<Est>) -> String {
    e.as_ref().map(Est::show).unwrap_or_else(|| "-".into())
}

/// The study's missing points of (dim, rho, condition) whose R passes
/// `pred`, with their cost: the line a claim adds to say what it would need.
pub fn missing_r(
    r: &StudyReport,
    dim: usize,
    rho: f64,
    cond: &str,
    pred: impl Fn(f64) -> bool,
) -> String {
    let m: Vec<String> = r
        .missing
        .iter()
        .filter(|m| {
            m.dim == dim && m.volume_fraction == rho && m.condition == cond && pred(m.reynolds)
        })
        .map(|m| format!("R = {} ({} core-h)", m.reynolds, fmt(m.core_hours)))
        .collect();
    if m.is_empty() {
        String::new()
    } else {
        format!("missing {}D points: {}", dim, m.join(", "))
    }
}

/// The two-regime fit of dLambda/dx against R of the base series of (dim,
/// rho), over the groups with an error bar (reported by claims 2 and 4,
/// never tested).
pub fn hinge_of(r: &StudyReport, dim: usize, rho: f64) -> Option<crate::report::stats::Hinge> {
    let gs = r.base_series(dim, rho);
    let (pts, _) = points_of(&gs, |g| g.slope.clone());
    crate::report::stats::hinge(&pts)
}

/// (R, value, se) of the groups with an error bar.
pub fn points_of(
    gs: &[&Group],
    f: impl Fn(&Group) -> Option<Est>,
) -> (Vec<(f64, f64, f64)>, usize) {
    let mut out = Vec::new();
    let mut no_err = 0;
    for g in gs {
        if let Some(e) = f(g) {
            match e.se {
                Some(s) if s > 0.0 => out.push((g.reynolds, e.value, s)),
                _ => no_err += 1,
            }
        }
    }
    (out, no_err)
}

/// Sets each test's Holm-corrected p against the claim and its outcome,
/// and returns the claim's verdict: contradicted if any test is against it
/// (Holm over the tests with a p_against), reproduced if there are tests
/// and every one supports it, else inconclusive.
pub fn decide(tests: &mut [SubTest]) -> Verdict {
    let idx: Vec<usize> = (0..tests.len())
        .filter(|&i| tests[i].p_against.is_some_and(|p| p.is_finite()))
        .collect();
    let adj = holm(
        &idx.iter()
            .map(|&i| tests[i].p_against.unwrap())
            .collect::<Vec<_>>(),
    );
    for (&i, a) in idx.iter().zip(adj) {
        tests[i].p_against_holm = Some(a);
    }
    for t in tests.iter_mut() {
        t.outcome = if t.p_against_holm.is_some_and(|p| p < ALPHA) {
            Verdict::Contradicted
        } else if t.p_for.is_some_and(|p| p < ALPHA) {
            Verdict::Reproduced
        } else {
            Verdict::Inconclusive
        };
    }
    if tests.iter().any(|t| t.outcome == Verdict::Contradicted) {
        Verdict::Contradicted
    } else if !tests.is_empty() && tests.iter().all(|t| t.outcome == Verdict::Reproduced) {
        Verdict::Reproduced
    } else {
        Verdict::Inconclusive
    }
}

/// A test's outcome in a reason's words, with its numbers.
pub fn test_phrase(t: &SubTest) -> String {
    let est = t
        .estimate
        .as_ref()
        .map(|e| format!(" ({})", show_with_dof(e)))
        .unwrap_or_default();
    match t.outcome {
        Verdict::Reproduced => format!(
            "{}: shown{est}, p = {}",
            t.what,
            show_p(t.p_for.unwrap_or(f64::NAN))
        ),
        Verdict::Contradicted => format!(
            "{}: the opposite is shown{est}, Holm p = {}",
            t.what,
            show_p(t.p_against_holm.unwrap_or(f64::NAN))
        ),
        Verdict::Inconclusive if t.p_for.is_none() && t.p_against.is_none() => {
            format!("{}: not testable ({})", t.what, t.note)
        }
        Verdict::Inconclusive => format!(
            "{}: neither shown{est}, p = {} for, {} against",
            t.what,
            t.p_for.map(show_p).unwrap_or("-".into()),
            t.p_against_holm.map(show_p).unwrap_or("-".into())
        ),
    }
}

/// "v ± se (d dof)" or "v ± se (diagnostic)" for an estimate a test used.
pub fn show_with_dof(e: &Est) -> String {
    match e.dof {
        Some(d) => format!("{}, {} dof", e.show(), fmt(d)),
        None => e.show(),
    }
}

/// The verdict and a short reason of a claim from its tests (after
/// [`decide`]): the tests that decided it, or the tally of an undecided
/// claim with its distinct reasons for not testing; every test's numbers
/// are in the claim's tests table.
pub fn verdict_of(tests: &mut [SubTest]) -> (Verdict, String) {
    let v = decide(tests);
    let n = tests.len();
    let count = |o: Verdict| tests.iter().filter(|t| t.outcome == o).count();
    let why = match v {
        _ if n == 0 => "no test could be set up".to_string(),
        Verdict::Contradicted => tests
            .iter()
            .filter(|t| t.outcome == v)
            .map(test_phrase)
            .collect::<Vec<_>>()
            .join("; "),
        Verdict::Reproduced if n <= 3 => {
            tests.iter().map(test_phrase).collect::<Vec<_>>().join("; ")
        }
        Verdict::Reproduced => {
            let worst = tests.iter().filter_map(|t| t.p_for).fold(0.0, f64::max);
            format!("all {n} tests support it (largest p = {})", show_p(worst))
        }
        Verdict::Inconclusive => {
            let untestable: Vec<&SubTest> = tests
                .iter()
                .filter(|t| t.p_for.is_none() && t.p_against.is_none())
                .collect();
            let neither = count(Verdict::Inconclusive) - untestable.len();
            let mut notes: Vec<String> = Vec::new();
            for t in &untestable {
                let note = t.note.split(':').next().unwrap_or("").to_string();
                if !notes.contains(&note) {
                    notes.push(note);
                }
            }
            let mut parts = vec![format!(
                "{} of {n} tests support it, none is against it",
                count(Verdict::Reproduced)
            )];
            if neither > 0 {
                parts.push(format!("{neither} shown neither way"));
            }
            if !untestable.is_empty() {
                parts.push(format!(
                    "{} not testable ({})",
                    untestable.len(),
                    notes.join("; ")
                ));
            }
            if n == 1 {
                test_phrase(&tests[0])
            } else {
                parts.join(", ")
            }
        }
    };
    (v, why)
}

/// The first four cells of a row about a group (dimension, R_lambda,
/// rho_v, condition), the same in every claim's table.
pub fn group_cells(g: &Group) -> Vec<String> {
    vec![
        format!("{}D", g.dim),
        fmt(g.reynolds),
        fmt(g.volume_fraction),
        condition_label(&g.condition),
    ]
}
