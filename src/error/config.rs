//! Errors of a run's configuration ([`crate::config`]): defined here, below
//! every module, so that the configuration and all that reports on it
//! import the type downward.

use super::OutOfRange;
use thiserror::Error;

/// A configuration problem, always naming the field, the value and the limit.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ConfigError {
    /// A value outside its allowed range.
    #[error(transparent)]
    OutOfRange(#[from] OutOfRange),
    /// Text that is not valid TOML or does not match the schema (unknown key, wrong type).
    #[error("invalid configuration: {0}")]
    Parse(String),
    /// An unknown preset name.
    #[error("unknown preset '{0}' (known: quick-2d, paper-2d, paper-3d)")]
    UnknownPreset(String),
    /// A malformed `--set` override.
    #[error("bad override '{0}': expected key=value, e.g. turbulence.reynolds=300")]
    BadOverride(String),
}
