//! Studies: a parameter sweep defined in one file ([`spec::StudyFile`]),
//! laid out as a signac workspace with a row workflow ([`workspace`],
//! [`workflow`]), each point recorded, resumed after any stop and analysed
//! by [`point::run_point`], and its state read back from the workspace by
//! [`workspace::Workspace::status`].
//!
//! The workspace is the record: what has run, what stopped where and what
//! failed is in each point's directory (`status.json`, `point.log`, the
//! recording itself), never only in the memory of a runner, so any number
//! of runners on any machines, row, Slurm or a person can pick a study up.

pub mod cost;
pub mod point;
pub mod results;
pub mod runner;
pub mod spec;
pub mod statepoint;
pub mod workflow;
pub mod workspace;

pub use point::{run_point, PointOptions, PointOutcome};
pub use spec::{Point, StudyFile};
pub use statepoint::StatePoint;
pub use workspace::{PointState, PointStatus, Workspace};

/// Lays out (or updates) the workspace of the study file at `study_path` in
/// `root`: the signac project, every point's directory, and row's
/// `workflow.toml` with each point priced at `rate`. Refuses a workspace
/// made from another study unless `force` (then the products of changed
/// points are moved aside, never deleted). Here, not in `workspace.rs`,
/// because the workflow is written from the workspace: `workspace` and
/// `workflow` each know only what is below them.
pub fn init(
    study_path: &std::path::Path,
    root: &std::path::Path,
    force: bool,
    rate: &cost::Rate,
) -> Result<(Workspace, workspace::InitReport), StudyError> {
    let (ws, report, current) = Workspace::lay_out(study_path, root, force)?;
    let current: Vec<&workspace::PointDir> = current.iter().collect();
    workflow::write(&ws, &current, rate)?;
    Ok((ws, report))
}

pub use crate::error::{StudyError, StudyStopped};
