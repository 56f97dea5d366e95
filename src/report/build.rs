//! Building the report from a workspace: each point's `analysis.json`
//! read into a [`PointRow`] (it re-runs nothing), the points grouped over
//! seeds, the controls compared with the base, the paper's missing points
//! costed, and the claims applied. This is the one place the report meets
//! the sweep ([`crate::study`]); everything above it reads the model.

use super::claims;
use super::model::{ControlRow, Group, Missing, PointRow, Scales, StudyReport, TABLE_R};
use super::stats::{combine, Z};
use crate::analysis::Report as Analysis;
use crate::error::{AnalysisFileError, StudyError};
use crate::study::cost::{point_cost, Rate};
use crate::study::statepoint::Value;
use crate::study::workspace::{point_state, PointState, Workspace};
use std::collections::BTreeMap;

/// Reads the workspace and builds the report, claims and all: the model
/// every output is drawn from (the figures are drawn when it is written).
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
        .filter(|k| !NUMERICS_KEYS.contains(&k.as_str()))
        .cloned()
        .collect();
    let mut base_sp: BTreeMap<i64, Option<crate::study::StatePoint>> = BTreeMap::new();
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
            integrator: p.point.cfg.numerics.integrator.name().to_string(),
            state: state.word().to_string(),
            core_hours_left: cost.core_seconds * left_frac / 3600.0,
            scales: scales_of(&p.point.cfg),
            // Nothing measured until its analysis is read (`fill`).
            ..PointRow::default()
        };
        match &state {
            PointState::Complete => match read_analysis(p) {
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
    set_aside_duplicates(&mut points);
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
        made: crate::study::workspace::utc_now(),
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
    if let Some(n) = integrator_note(&r.points) {
        r.notes.push(n);
    }
    r.controls = controls(&r);
    if let Some(n) = dt_note(&r.controls) {
        r.notes.push(n);
    }
    attach_snapshot(&mut r, &dirs);
    r.claims = claims::all(&r);
    Ok(r)
}

/// Reads the last frame of Fig. 1's point from its recording into its
/// analysis (kept in memory only), when the point has one; a results copy
/// has none, and the figure is then left out.
fn attach_snapshot(r: &mut StudyReport, dirs: &[crate::study::workspace::PointDir]) {
    let Some(i) = super::figures::fig1_point(r) else {
        return;
    };
    let Some(dir) = dirs.iter().find(|d| d.point.id == r.points[i].id) else {
        return;
    };
    let run = dir.file(crate::study::workspace::RUN_FILE);
    if !run.is_file() {
        return;
    }
    let Some(a) = r.points[i].analysis.as_mut() else {
        return;
    };
    let dim = a.dim;
    let mut last = None;
    let read = crate::export::recorded_frames(&run, 0, u64::MAX, 1, &mut |m| {
        last = Some(crate::analysis::source::Snapshot {
            step: m.step,
            time: m.time,
            x: (0..m.id.len()).map(|k| m.pos[k * dim]).collect(),
            y: (0..m.id.len()).map(|k| m.pos[k * dim + 1]).collect(),
            species: m.species.clone(),
            x_window: None,
        });
        Ok(())
    });
    // The end of the channel, as the paper shows it: the last tenth of
    // the box (a figure of every particle of the paper's 2D box would be
    // megabytes of SVG).
    let lx = a.lengths[0];
    let window = (0.9 * lx, lx);
    match read {
        Ok(()) => {
            a.snapshot = last.map(|mut s| {
                let keep: Vec<usize> = (0..s.x.len())
                    .filter(|&k| s.x[k] >= window.0 && s.x[k] <= window.1)
                    .collect();
                s.x = keep.iter().map(|&k| s.x[k]).collect();
                s.y = keep.iter().map(|&k| s.y[k]).collect();
                s.species = keep.iter().map(|&k| s.species[k]).collect();
                s.x_window = Some(window);
                s
            })
        }
        Err(e) => r.notes.push(format!(
            "Fig. 1 is left out: the last frame of {} cannot be read: {e}",
            run.display()
        )),
    }
}

/// State-point keys that choose how the model is integrated, not which
/// model runs: points that differ only by them are the same state (one
/// group, not a control). Only the integrator, whose two values the
/// convergence study (`studies/integrator.toml`, docs/convergence) shows
/// to agree on every measure; `numerics.dt` stays a control, since a
/// coarser step is a coarser model of the contact.
pub const NUMERICS_KEYS: [&str; 1] = ["numerics.integrator"];

/// Where one seed of one state was run with both integrators (the
/// convergence study's pairs), the fixed step's point is used and the
/// other set aside, saying so: the two share their random streams, so
/// they are not independent seeds, and pooling them would halve the error
/// bar without cause.
pub(super) fn set_aside_duplicates(points: &mut [PointRow]) {
    let mut first: BTreeMap<(usize, u64, u64, String, i64), usize> = BTreeMap::new();
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].excluded.is_none())
        .collect();
    // The fixed step first, then by id: the choice does not depend on
    // the order of the directories.
    order.sort_by(|&a, &b| {
        let k = |p: &PointRow| (p.integrator != "fixed", p.id.clone());
        k(&points[a]).cmp(&k(&points[b]))
    });
    for i in order {
        let p = &points[i];
        let k = (
            p.dim,
            p.reynolds.to_bits(),
            p.volume_fraction.to_bits(),
            p.condition.clone(),
            p.seed,
        );
        match first.get(&k) {
            Some(&j) => {
                let why = format!(
                    "the same state and seed was run with the {} integrator (point {}), which is used; this {} point is its convergence check (`chanmix study compare --by numerics.integrator`)",
                    points[j].integrator,
                    &points[j].id[..8.min(points[j].id.len())],
                    points[i].integrator
                );
                points[i].excluded = Some(why);
            }
            None => {
                first.insert(k, i);
            }
        }
    }
}

/// Which integrator the points used, when any used the multistep one: a
/// reader must know which numbers rest on the convergence table.
pub(super) fn integrator_note(points: &[PointRow]) -> Option<String> {
    let used: Vec<&PointRow> = points.iter().filter(|p| p.excluded.is_none()).collect();
    let multi: Vec<&&PointRow> = used.iter().filter(|p| p.integrator != "fixed").collect();
    if multi.is_empty() {
        return None;
    }
    let mut states: BTreeMap<(usize, String, u64, u64), usize> = BTreeMap::new();
    for p in &multi {
        *states
            .entry((
                p.dim,
                p.condition.clone(),
                p.volume_fraction.to_bits(),
                p.reynolds.to_bits(),
            ))
            .or_default() += 1;
    }
    let list: Vec<String> = states
        .iter()
        .map(|((dim, cond, rho, r), n)| {
            let c = if cond.is_empty() {
                String::new()
            } else {
                format!(", {}", super::model::condition_label(cond))
            };
            format!(
                "{dim}D R = {} (rho_v {}{c}; {n} seed(s))",
                f64::from_bits(*r),
                f64::from_bits(*rho)
            )
        })
        .collect();
    Some(format!(
        "Integrator: {} of the {} points used are run with the individual-time-step integrator (numerics.integrator = \"multistep\"; the convergence study, docs/convergence, shows it the same model as the fixed step), the others with the fixed step: {}",
        multi.len(),
        used.len(),
        list.join("; ")
    ))
}

pub(super) fn scales_of(cfg: &crate::config::RunConfig) -> Scales {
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
        sigma_u: d.sigma_u2.sqrt(),
        mean_velocity: d.mean_velocity,
        beta,
        lx: cfg.domain.lx,
        ly: cfg.domain.ly,
    }
}

/// A point's analysis (`analysis.json`, or the compressed copy of a
/// results-only point).
pub(super) fn read_analysis(
    p: &crate::study::workspace::PointDir,
) -> Result<Analysis, AnalysisFileError> {
    let text = crate::study::workspace::analysis_text(p)
        .map_err(|e| AnalysisFileError::Read(std::io::Error::other(e)))?
        .ok_or_else(|| {
            AnalysisFileError::Read(std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "no analysis.json",
            ))
        })?;
    serde_json::from_str(&text).map_err(AnalysisFileError::Parse)
}

fn fill(row: &mut PointRow, mut a: Analysis) {
    // An analysis written before the saturation rule is judged by the
    // current one (a no-op on a new analysis).
    a.measures.apply_fit_rule();
    let m = &a.measures;
    row.fit_range = m.fit_range();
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

pub(super) fn group(points: &[PointRow]) -> Vec<Group> {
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

pub(super) fn controls(r: &StudyReport) -> Vec<ControlRow> {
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
        .map(|(c, z)| {
            format!(
                "{} at R = {}: {z:+.1} SE",
                super::model::condition_label(&c.condition),
                c.reynolds
            )
        })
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
    dirs: &[crate::study::workspace::PointDir],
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
