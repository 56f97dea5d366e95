//! The output protocol, where the recorder has always found it: it lives in
//! [`crate::output`], since every writer (exports, tables, figures, the
//! study's files) follows it, not only recordings.

pub use crate::output::*;
