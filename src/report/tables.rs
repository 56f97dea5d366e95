//! The report's numbers as CSV tables (`claims`, `tests`, `groups`, `points`,
//! `controls`, `missing`), for a reader who wants the numbers rather than
//! the page; every value as computed, in full precision.

use super::model::StudyReport;
use super::stats::Est;
use std::fmt::Write as _;

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

use crate::text::{table, table_opt as opt};

/// The CSV tables: (file name, contents).
pub fn csv(r: &StudyReport) -> Vec<(String, String)> {
    let mut claims = String::from("number,title,verdict,why\n");
    for c in &r.claims {
        let _ = writeln!(
            claims,
            "{},{},{},{}",
            c.number,
            csv_field(&c.title),
            c.verdict.word(),
            csv_field(&c.why)
        );
    }
    let mut tests = String::from(
        "claim,test_of,test,margin,estimate,se,dof,p_for,p_against,p_against_holm,outcome,note\n",
    );
    for c in &r.claims {
        for t in &c.tests {
            let e = t.estimate.as_ref();
            let _ = writeln!(
                tests,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                c.number,
                csv_field(&t.what),
                csv_field(&t.test),
                csv_field(&t.margin),
                opt(e.map(|e| e.value)),
                opt(e.and_then(|e| e.se)),
                opt(e.and_then(|e| e.dof)),
                opt(t.p_for),
                opt(t.p_against),
                opt(t.p_against_holm),
                t.outcome.word(),
                csv_field(&t.note)
            );
        }
    }
    let mut groups = String::from("dim,reynolds,volume_fraction,condition,seeds,slope_per_m,slope_se,rate,rate_se,d_ref_m2_s,d_ref_se,msd_exponent,msd_exponent_se,error_from,r2_min,slope_dof,slope_block_se\n");
    for g in &r.groups {
        let e = |x: &Option<Est>| {
            (
                opt(x.as_ref().map(|v| v.value)),
                opt(x.as_ref().and_then(|v| v.se)),
            )
        };
        let (a, b) = e(&g.slope);
        let (c, d) = e(&g.rate);
        let (f, h) = e(&g.d_ref);
        let (i, j) = e(&g.msd_exponent);
        let _ = writeln!(
            groups,
            "{},{},{},{},{},{a},{b},{c},{d},{f},{h},{i},{j},{},{},{},{}",
            g.dim,
            g.reynolds,
            g.volume_fraction,
            csv_field(&g.condition),
            g.seeds.len(),
            csv_field(
                &g.slope
                    .as_ref()
                    .map(|s| s.error_from.clone())
                    .unwrap_or_default()
            ),
            opt(g.r2_min),
            opt(g.slope.as_ref().and_then(|e| e.dof)),
            opt(g.slope.as_ref().and_then(|e| e.block_se))
        );
    }
    let mut points = String::from("id,label,dim,reynolds,volume_fraction,seed,condition,integrator,state,slope_per_m,slope_fit_se,slope_block_mean,slope_block_se,r2,entrance_length_m,d_ref_m2_s,d_ref_block_se,msd_exponent,msd_exponent_se,core_hours_left,excluded\n");
    for p in &r.points {
        let _ = writeln!(
            points,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            p.id,
            csv_field(&p.label),
            p.dim,
            p.reynolds,
            p.volume_fraction,
            p.seed,
            csv_field(&p.condition),
            p.integrator,
            p.state,
            opt(p.slope),
            opt(p.slope_fit_se),
            opt(p.slope_blocks.map(|b| b.0)),
            opt(p.slope_blocks.map(|b| b.1)),
            opt(p.r2),
            opt(p.entrance_length),
            opt(p.d_ref),
            opt(p.d_ref_block_se),
            opt(p.msd_exponent.map(|e| e.0)),
            opt(p.msd_exponent.and_then(|e| e.1)),
            table(p.core_hours_left),
            csv_field(p.excluded.as_deref().unwrap_or(""))
        );
    }
    let mut controls = String::from("condition,dim,reynolds,volume_fraction,slope_ratio,slope_ratio_se,slope_z,d_ref_ratio,d_ref_ratio_se,statement\n");
    for c in &r.controls {
        let _ = writeln!(
            controls,
            "{},{},{},{},{},{},{},{},{},{}",
            csv_field(&c.condition),
            c.dim,
            c.reynolds,
            c.volume_fraction,
            opt(c.slope_ratio.as_ref().map(|q| q.value)),
            opt(c.slope_ratio.as_ref().and_then(|q| q.se)),
            opt(c.slope_z),
            opt(c.d_ref_ratio.as_ref().map(|q| q.value)),
            opt(c.d_ref_ratio.as_ref().and_then(|q| q.se)),
            csv_field(&c.statement)
        );
    }
    let mut missing = String::from("dim,reynolds,volume_fraction,condition,core_hours\n");
    for m in &r.missing {
        let _ = writeln!(
            missing,
            "{},{},{},{},{}",
            m.dim,
            m.reynolds,
            m.volume_fraction,
            csv_field(&m.condition),
            table(m.core_hours)
        );
    }
    vec![
        ("claims.csv".into(), claims),
        ("tests.csv".into(), tests),
        ("groups.csv".into(), groups),
        ("points.csv".into(), points),
        ("controls.csv".into(), controls),
        ("missing.csv".into(), missing),
    ]
}
