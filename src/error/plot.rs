//! Errors of drawing a figure ([`crate::plot`]): defined here, below every
//! module, so that the plots import the type downward.

use super::OutputError;

/// A figure that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The drawing backend failed (its message).
    #[error("plotting failed: {0}")]
    Draw(String),
    /// A figure (or its directory) cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}
