//! Errors of an analysis ([`crate::analysis`]), with [`OffGrid`], the
//! reason a geometry needs re-simulation, which one of them carries. Both
//! are defined here, below every module, so that the analysis imports them
//! downward.

use super::metres;

/// Why an analysis cannot be done on this recording with these options.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    /// The particle count never settles.
    #[error("no steady state in the recording: the particle count never stays within a few % of its later mean; pass --from-step (it ends at step {last_step})")]
    NoSteadyState {
        /// The recording's last step.
        last_step: u64,
    },
    /// The steady part is empty.
    #[error("the recording is too short: steady state starts at step {from} (particle count settled at step {count_step}, one transit = {transit_steps} steps after the first step {first_step}), but the analysis would end at step {until}; record longer or pass --from-step")]
    TooShort {
        /// Where steady state starts.
        from: u64,
        /// Where the analysis ends.
        until: u64,
        /// Where the count settled.
        count_step: u64,
        /// One transit [steps].
        transit_steps: u64,
        /// The recording's first step.
        first_step: u64,
    },
    /// No whole base-grid window in range.
    #[error("no /slices window lies within steps ({from}, {until}]: windows are {window} steps long; widen the range or use --resimulate")]
    NoWindow {
        /// Range start.
        from: u64,
        /// Range end.
        until: u64,
        /// Window length [steps].
        window: u64,
    },
    /// `base_only` with a geometry off the base grid.
    #[error("this geometry needs --resimulate: {0}")]
    NeedsResimulation(OffGrid),
    /// No sample in range.
    #[error("no sample lies within steps ({from}, {until}]")]
    NoSamples {
        /// Range start.
        from: u64,
        /// Range end.
        until: u64,
    },
    /// The range spans a forced resume with another configuration: one set
    /// of parameters (R_lambda, <u_s>, D_E) would label steps made with
    /// another.
    #[error("steps ({from}, {until}] were made with more than one configuration (the recording was resumed with --force): {changes}; analyse one configuration at a time, with --until-step {first_change} for the steps up to the first change or --from-step {last_change} for those after the last (or between two of these steps), or pass --mixed-configs to analyse across them with the last configuration's parameters")]
    MixedConfigs {
        /// Range start.
        from: u64,
        /// Range end.
        until: u64,
        /// Where and how the configuration changes, in words.
        changes: String,
        /// The first step after which it changes.
        first_change: u64,
        /// The last such step.
        last_change: u64,
    },
    /// The range holds steps whose configuration the recording lacks.
    #[error("steps ({from}, {until}] cannot be analysed with their own parameters: {why}; pick a window after them with --from-step, or pass --mixed-configs to use the recording's configuration")]
    UnknownConfig {
        /// Range start.
        from: u64,
        /// Range end.
        until: u64,
        /// Why.
        why: String,
    },
}

/// Why a geometry cannot be summed from the base grid (it needs re-simulation).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum OffGrid {
    /// A slice edge is not a base-grid box edge.
    #[error("slice {index} at x = {} m spans [{}, {}) m, which is not on the base grid's box edges (every {} m along x, {boxes} boxes)", metres(*center), metres(*lo), metres(*hi), metres(*cell))]
    Slice {
        /// Index of the slice.
        index: usize,
        /// Its centre [m].
        center: f64,
        /// Its lower edge [m].
        lo: f64,
        /// Its upper edge [m].
        hi: f64,
        /// The base grid's box width [m].
        cell: f64,
        /// The base grid's boxes along x.
        boxes: usize,
    },
    /// The intervals across an axis do not group whole base boxes.
    #[error("{option} = {n} does not divide the base grid's {base} boxes along {axis}")]
    Intervals {
        /// `--ny` or `--nz`.
        option: &'static str,
        /// The requested intervals.
        n: usize,
        /// The base grid's boxes.
        base: usize,
        /// `y` or `z`.
        axis: &'static str,
    },
}
