//! The reproduction report: every claim of the paper checked against a
//! study's points, each with its evidence, a criterion fixed in the code
//! before any result was looked at (one file per claim in [`claims`]), and
//! a verdict (reproduced, contradicted or inconclusive, saying why).
//!
//! The report reads each point's `analysis.json` (written by `study
//! run-point`); it re-runs nothing. Points are grouped by dimension, R,
//! density and *condition* (the values of every other axis that differ from
//! the study's base: a control such as contacts off). Within a group the
//! seeds give the error bar (standard error of the mean over seeds, n - 1
//! degrees of freedom); a group of one seed shows the within-run block
//! error of `analysis::Blocks` instead, a diagnostic that no test uses (a
//! lower bound, see there). Each number says which.
//!
//! Each claim is a set of tests ([`model::SubTest`]): one-sided t tests for
//! a direction, two one-sided t tests for an equivalence within a stated
//! margin, each with the Welch-Satterthwaite degrees of freedom of what it
//! tests. A claim is reproduced when every test supports it (an
//! intersection-union test, each at level [`stats::ALPHA`]), contradicted
//! when any test is against it after Holm's correction over the claim's
//! tests, and inconclusive otherwise; a test that lacks the points or the
//! seeds it needs says what is missing, with the core-hours the missing
//! points would cost.
//!
//! Layers, each importing only those below it: [`stats`] and [`model`]
//! (the numbers), [`claims`] (the criteria and verdicts), [`build`] (from
//! a workspace), then [`figures`], [`page`] and [`tables`] (the outputs),
//! and [`write`] here, which puts them all into a directory.

pub mod build;
pub mod claims;
pub mod compare;
pub mod figures;
pub mod model;
pub mod page;
pub mod stats;
pub mod tables;
#[cfg(test)]
mod tests;

pub use build::build;
pub use model::{ClaimResult, ControlRow, Group, Missing, PointRow, Scales, StudyReport, Verdict};
pub use stats::Est;

use crate::error::StudyError;
use std::path::{Path, PathBuf};

/// Writes the report into `out` (created if needed); returns the files.
pub fn write(r: &StudyReport, study_toml: &str, out: &Path) -> Result<Vec<PathBuf>, StudyError> {
    std::fs::create_dir_all(out).map_err(|e| StudyError::io(out, e))?;
    let figs = figures::figures(r);
    let mut files = Vec::new();
    let mut put = |name: &str, text: &str| -> Result<(), StudyError> {
        let p = out.join(name);
        crate::study::workspace::write_file(&p, text)?;
        files.push(p);
        Ok(())
    };
    for f in &figs {
        put(&format!("{}.svg", f.name), &f.svg)?;
    }
    put("report.md", &page::markdown(r, &figs, study_toml))?;
    put("report.html", &page::html(r, &figs, study_toml))?;
    for (name, text) in tables::csv(r) {
        put(&name, &text)?;
    }
    put(
        "report.json",
        &serde_json::to_string_pretty(r).expect("report to json"),
    )?;
    Ok(files)
}
