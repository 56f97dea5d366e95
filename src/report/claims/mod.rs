//! The paper's seven claims, one file each: the claim's number, title,
//! the paper's text and the criterion are written there once, in the code,
//! independent of any result; the report applies each criterion to
//! whatever the study holds and gives the verdict it yields.

mod claim1_linear;
mod claim2_plateau;
mod claim3_density;
mod claim4_dimensions;
mod claim5_dispersion;
mod claim6_anomalous;
mod claim7_contacts;
pub mod common;

use crate::report::model::{ClaimResult, StudyReport};

/// Every claim, 1..7, in order: the report's claims table lists them so.
pub fn all(r: &StudyReport) -> Vec<ClaimResult> {
    vec![
        claim1_linear::check(r),
        claim2_plateau::check(r),
        claim3_density::check(r),
        claim4_dimensions::check(r),
        claim5_dispersion::check(r),
        claim6_anomalous::check(r),
        claim7_contacts::check(r),
    ]
}
