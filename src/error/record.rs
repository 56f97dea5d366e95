//! Errors of writing a recording ([`crate::record::writer`]): defined here,
//! below every module, so that the writer and [`super::Error`] import it
//! downward. The MCAP writer's own error is an external crate's type.

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The underlying MCAP writer failed (e.g. disk full).
    #[error("writing the recording failed: {0}")]
    Mcap(#[from] mcap::McapError),
    /// I/O failed (e.g. fsync).
    #[error("writing the recording failed: {0}")]
    Io(#[from] std::io::Error),
    /// A previous write failed; the recorder refuses to go on.
    #[error("the recorder stopped after an earlier write error")]
    Poisoned,
}
