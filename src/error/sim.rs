//! Errors of the simulation ([`crate::sim`]): defined here, below every
//! module, so that the simulation and all that reports on it import the
//! type downward.

use thiserror::Error;

/// A run that cannot go on.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A particle's state became NaN/infinite or left the domain.
    #[error("simulation blew up at step {step}: particle {id} {what}")]
    BlowUp {
        /// Step at which it was detected.
        step: u64,
        /// Particle id.
        id: u64,
        /// What went wrong.
        what: String,
    },
    /// The initial fill could not place all particles.
    #[error("initial fill failed: placed {placed} of {wanted} particles without overlap (rho_v too high for random placement)")]
    FillFailed {
        /// Particles placed.
        placed: usize,
        /// Particles wanted.
        wanted: usize,
    },
}
