//! One axis of a study against its reference value: for every combination
//! of the other axes, each measured quantity with its seed error under each
//! value of the axis, the difference in combined standard errors, and
//! whether they agree (within [`Z`]).
//!
//! Why a table of its own: the claims compare R against R within one model;
//! a convergence check (two integrators, two time steps) asks the opposite
//! question, whether two ways of running the same point give the same
//! numbers, on every quantity a difference would show in (the mixing, and
//! the collisions, overlaps, wall hits and outflow that drive it), and what
//! each way cost. `chanmix study compare WS --by numerics.integrator` is the
//! issue-23 table; any axis works (`physics.contacts`, `numerics.dt`).

use super::build::read_analysis;
use super::stats::{combine, sig3, Est, Z};
use crate::analysis::dynamics::dynamics;
use crate::analysis::Report as Analysis;
use crate::error::{OutOfRange, StudyError};
use crate::study::statepoint::Value;
use crate::study::workspace::{
    point_state, read_status, PointDir, PointState, Workspace, RUN_FILE,
};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// What a quantity is for the comparison.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// A measurement the two values must agree on.
    Measure,
    /// What the point cost (reported, never judged).
    Cost,
}

/// The quantities, in table order: (name, unit, kind).
pub const QUANTITIES: [(&str, &str, Kind); 9] = [
    ("dLambda/dx", "1/m", Kind::Measure),
    ("D(x_ref)", "m^2/s", Kind::Measure),
    ("MSD exponent", "", Kind::Measure),
    ("collisions per particle per transit", "", Kind::Measure),
    ("mean overlap", "m", Kind::Measure),
    ("largest overlap", "m", Kind::Measure),
    ("wall hits per particle per transit", "", Kind::Measure),
    ("outflow per particle per transit", "", Kind::Measure),
    ("wall time per transit", "s", Kind::Cost),
];

/// One quantity of one group under the reference and one other value.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// The other axes' values where they vary ("dim=2 reynolds=300.0";
    /// "all" when nothing else varies).
    pub group: String,
    /// The compared value (the reference is [`Comparison::reference`]).
    pub value: String,
    /// The quantity ([`QUANTITIES`]).
    pub quantity: String,
    /// Its unit.
    pub unit: String,
    /// Measure or cost.
    pub kind: Kind,
    /// Under the reference: mean over seeds and the seeds' standard error.
    pub reference: Option<Est>,
    /// Under the compared value.
    pub other: Option<Est>,
    /// Seeds with the quantity under each.
    pub seeds: (usize, usize),
    /// other / reference.
    pub ratio: Option<f64>,
    /// (other - reference) in combined standard errors.
    pub z: Option<f64>,
    /// |z| <= Z (measures only; none without two error bars).
    pub agree: Option<bool>,
}

/// The whole comparison.
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The study's name.
    pub study: String,
    /// The axis compared.
    pub by: String,
    /// Its reference value.
    pub reference: String,
    /// The other values found.
    pub values: Vec<String>,
    /// The rows, group by group.
    pub rows: Vec<Row>,
    /// Complete points used.
    pub used: usize,
    /// Points left out, with why (not complete, no analysis, no such key).
    pub left_out: Vec<(String, String)>,
    /// Remarks (where the collision and overlap figures came from).
    pub notes: Vec<String>,
    /// Judged measure rows, and of them those within Z.
    pub judged: (usize, usize),
}

/// The per-point numbers, in [`QUANTITIES`] order. An analysis written
/// before the counter rates existed has them read from its recording over
/// the same range (counted in `scanned`); a recording that cannot be read
/// leaves them out, said in `notes`.
fn quantities(
    p: &PointDir,
    a: &Analysis,
    scanned: &mut usize,
    notes: &mut Vec<String>,
) -> [Option<f64>; 9] {
    let m = &a.measures;
    let dy = match &a.dynamics {
        Some(d) => Some(d.clone()),
        None => {
            *scanned += 1;
            match crate::analysis::source::scan_recording(&p.file(RUN_FILE)) {
                Ok(info) => dynamics(&info.counters, (a.from_step, a.until_step), &p.point.cfg),
                Err(e) => {
                    notes.push(format!(
                        "{}: no collision, overlap, wall or outflow figures (its recording: {e})",
                        p.label()
                    ));
                    None
                }
            }
        }
    };
    let wall = read_status(p).and_then(|s| {
        let cfg = &p.point.cfg;
        let transits = p.point.target as f64 * cfg.numerics.dt / cfg.transit_time();
        (s.wall_seconds > 0.0 && transits > 0.0).then(|| s.wall_seconds / transits)
    });
    [
        m.lambda_fit.as_ref().map(|f| f.slope),
        m.d_ref,
        a.msd.as_ref().and_then(|s| s.exponent),
        dy.as_ref()
            .and_then(|d| d.collisions_per_particle_per_transit),
        dy.as_ref().and_then(|d| d.overlap_mean),
        dy.as_ref().map(|d| d.overlap_max).filter(|&o| o > 0.0),
        dy.as_ref().map(|d| d.wall_hits_per_particle_per_transit),
        dy.as_ref().map(|d| d.outflow_per_particle_per_transit),
        wall,
    ]
}

/// Compares the points of `ws` along `by` against `reference` (default:
/// the first value the study file lists for it).
pub fn compare(
    ws: &Workspace,
    by: &str,
    reference: Option<&str>,
) -> Result<Comparison, StudyError> {
    let listed = ws.study.axis_values(by);
    if listed.len() < 2 {
        return Err(OutOfRange::new(
            "--by",
            by,
            format!(
                "the study gives it {} value(s); a comparison needs an axis with two or more (the study's axes: {})",
                listed.len(),
                ws.study.axis_keys().join(", ")
            ),
        )
        .into());
    }
    let names: Vec<String> = listed.iter().map(Value::display).collect();
    let reference = match reference {
        None => names[0].clone(),
        Some(r) => {
            // Accept the value with or without its JSON quotes.
            let found = names
                .iter()
                .find(|n| n.as_str() == r || n.trim_matches('"') == r)
                .cloned();
            found.ok_or_else(|| {
                OutOfRange::new(
                    "--reference",
                    r,
                    format!(
                        "must be a value of {by} in this study: {}",
                        names.join(", ")
                    ),
                )
            })?
        }
    };
    let mut dirs = ws.points()?;
    // The group's label: the other axes that vary (a key every point
    // shares says nothing).
    let keys: Vec<String> = ws
        .study
        .axis_keys()
        .into_iter()
        .filter(|k| k != by && k != "seed")
        .filter(|k| {
            let mut seen = dirs
                .iter()
                .map(|p| p.point.statepoint.get(k).map(Value::display));
            let first = seen.next().flatten();
            seen.any(|v| v != first)
        })
        .collect();
    // group label -> value -> per-point quantities
    type Cell = Vec<[Option<f64>; 9]>;
    let mut groups: BTreeMap<String, BTreeMap<String, Cell>> = BTreeMap::new();
    let mut order: Vec<String> = Vec::new();
    let mut left_out = Vec::new();
    let mut used = 0;
    let mut scanned = 0usize;
    let mut notes = Vec::new();
    dirs.sort_by(|a, b| {
        sort_key(a, &keys)
            .partial_cmp(&sort_key(b, &keys))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    for p in &dirs {
        let sp = &p.point.statepoint;
        let Some(v) = sp.get(by) else {
            left_out.push((p.label(), format!("its state point has no {by}")));
            continue;
        };
        if !matches!(point_state(p), PointState::Complete) {
            left_out.push((
                p.label(),
                format!("not complete ({})", point_state(p).word()),
            ));
            continue;
        }
        let a = match read_analysis(p) {
            Ok(a) => a,
            Err(e) => {
                left_out.push((p.label(), format!("its analysis.json cannot be used: {e}")));
                continue;
            }
        };
        let q = quantities(p, &a, &mut scanned, &mut notes);
        let label = match sp.label_in(&keys) {
            l if l.is_empty() => "all".to_string(),
            l => l,
        };
        if !groups.contains_key(&label) {
            order.push(label.clone());
        }
        groups
            .entry(label)
            .or_default()
            .entry(v.display())
            .or_default()
            .push(q);
        used += 1;
    }
    let values: Vec<String> = names.iter().filter(|n| **n != reference).cloned().collect();
    let mut rows = Vec::new();
    for g in &order {
        let cells = &groups[g];
        for v in &values {
            if !cells.contains_key(v) && !cells.contains_key(&reference) {
                continue;
            }
            for (qi, (name, unit, kind)) in QUANTITIES.iter().enumerate() {
                let est = |val: &str| -> (Option<Est>, usize) {
                    let vals: Vec<(f64, Option<f64>)> = cells
                        .get(val)
                        .map(|c| c.iter().filter_map(|q| q[qi]).map(|x| (x, None)).collect())
                        .unwrap_or_default();
                    (combine(&vals, "none"), vals.len())
                };
                let (r, nr) = est(&reference);
                let (o, no) = est(v);
                let z = match (&o, &r) {
                    (Some(o), Some(r)) => o.z_diff(r),
                    _ => None,
                };
                let ratio = match (&o, &r) {
                    (Some(o), Some(r)) if r.value != 0.0 => Some(o.value / r.value),
                    _ => None,
                };
                let agree = (*kind == Kind::Measure)
                    .then_some(z.map(|z| z.abs() <= Z))
                    .flatten();
                rows.push(Row {
                    group: g.clone(),
                    value: v.clone(),
                    quantity: name.to_string(),
                    unit: unit.to_string(),
                    kind: *kind,
                    reference: r,
                    other: o,
                    seeds: (nr, no),
                    ratio,
                    z,
                    agree,
                });
            }
        }
    }
    let judged = rows.iter().filter(|r| r.agree.is_some()).count();
    let within = rows.iter().filter(|r| r.agree == Some(true)).count();
    let mut head = vec![
        format!("each value is the mean over seeds with the seeds' standard error (sd / sqrt(n)); z = (other - reference) / sqrt(se_o^2 + se_r^2); agree: |z| <= {Z}"),
        "collisions per particle per transit: touching pair-steps over t_c/dt (an estimate of the number of collisions; the pair-steps themselves are exact); wall hits and outflow per particle in the box; the largest overlap is the run's, filling transit included".into(),
        "wall time per transit: the recording's wall time (status.json, all attempts, analysis excluded) over the run's transits; points run side by side on a shared machine, so a ratio of these is a price, not a benchmark".into(),
    ];
    if scanned > 0 {
        head.push(format!(
            "{scanned} analysis.json file(s) predate the counter rates: read from their recordings over the analysed range"
        ));
    }
    head.extend(notes);
    let notes = head;
    Ok(Comparison {
        study: ws.study.name.clone(),
        by: by.to_string(),
        reference,
        values,
        rows,
        used,
        left_out,
        notes,
        judged: (judged, within),
    })
}

/// Numeric keys sort by value, so that R = 1000 comes after 300.
fn sort_key(p: &PointDir, keys: &[String]) -> Vec<(f64, String)> {
    keys.iter()
        .map(|k| match p.point.statepoint.get(k) {
            Some(Value::Int(i)) => (*i as f64, String::new()),
            Some(Value::Float(f)) => (*f, String::new()),
            Some(v) => (0.0, v.display()),
            None => (f64::NEG_INFINITY, String::new()),
        })
        .collect()
}

fn show(e: &Option<Est>) -> String {
    e.as_ref().map(Est::show).unwrap_or_else(|| "-".into())
}

fn zs(z: Option<f64>) -> String {
    z.map(|z| format!("{z:+.2}")).unwrap_or_else(|| "-".into())
}

fn verdict(r: &Row) -> &'static str {
    match (r.kind, r.agree) {
        (Kind::Cost, _) => "(cost)",
        (_, Some(true)) => "agree",
        (_, Some(false)) => "DIFFER",
        (_, None) => "no error bar",
    }
}

/// The comparison as a Markdown page: a table per compared value.
pub fn markdown(c: &Comparison) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# {}: {} against {}\n", c.study, c.by, c.reference);
    let (j, w) = c.judged;
    let _ = writeln!(
        s,
        "{} complete points; {w} of {j} judged rows agree within {Z} combined standard errors.\n",
        c.used
    );
    for v in &c.values {
        let _ = writeln!(
            s,
            "| point | quantity | {} | {} | seeds | ratio | z | |\n|---|---|---|---|---|---|---|---|",
            c.reference, v
        );
        for r in c.rows.iter().filter(|r| &r.value == v) {
            let unit = if r.unit.is_empty() {
                String::new()
            } else {
                format!(" [{}]", r.unit)
            };
            let _ = writeln!(
                s,
                "| {} | {}{} | {} | {} | {}, {} | {} | {} | {} |",
                r.group,
                r.quantity,
                unit,
                show(&r.reference),
                show(&r.other),
                r.seeds.0,
                r.seeds.1,
                r.ratio.map(sig3).unwrap_or_else(|| "-".into()),
                zs(r.z),
                verdict(r)
            );
        }
        s.push('\n');
    }
    for n in &c.notes {
        let _ = writeln!(s, "- {n}");
    }
    if !c.left_out.is_empty() {
        let _ = writeln!(s, "\nLeft out:\n");
        for (l, why) in &c.left_out {
            let _ = writeln!(s, "- {l}: {why}");
        }
    }
    s
}

/// The rows as CSV (one line per group, value and quantity).
pub fn csv(c: &Comparison) -> String {
    let mut s = String::from(
        "group,value,quantity,unit,kind,reference,reference_se,other,other_se,seeds_reference,seeds_other,ratio,z,agree\n",
    );
    let num = |x: Option<f64>| x.map(|x| format!("{x:e}")).unwrap_or_default();
    for r in &c.rows {
        let _ = writeln!(
            s,
            "\"{}\",\"{}\",{},{},{},{},{},{},{},{},{},{},{},{}",
            r.group.replace('"', "\"\""),
            r.value.replace('"', "\"\""),
            r.quantity,
            r.unit,
            match r.kind {
                Kind::Measure => "measure",
                Kind::Cost => "cost",
            },
            num(r.reference.as_ref().map(|e| e.value)),
            num(r.reference.as_ref().and_then(|e| e.se)),
            num(r.other.as_ref().map(|e| e.value)),
            num(r.other.as_ref().and_then(|e| e.se)),
            r.seeds.0,
            r.seeds.1,
            num(r.ratio),
            num(r.z),
            r.agree.map(|a| a.to_string()).unwrap_or_default()
        );
    }
    s
}
