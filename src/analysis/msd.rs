//! The lateral mean-squared displacement <(y(t) - y(0))^2> of individual
//! particles (by id) against the time since their first appearance in a
//! frame, and its log-log exponent (2 ballistic, 1 diffusive).
//!
//! Only particles that entered during the analysed frames are followed
//! (ids are handed out in increasing order, so a particle is new when its
//! id exceeds every id of the earlier frames); y(0) is the lateral position
//! in the first frame that shows it, at most one frame interval after it
//! entered. The side walls reflect y, so the MSD saturates near L_y^2/6
//! (two independent uniform positions); the exponent is fitted before that.

use super::stats::{finite, fit_line, LineFit};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, HashSet};

/// Accumulates squared lateral displacements frame by frame.
#[derive(Clone, Debug, Default)]
pub struct MsdAccumulator {
    started: bool,
    max_id: u64,
    origin: HashMap<u64, (u64, f64)>,
    sums: BTreeMap<u64, (f64, u64)>,
    followed: u64,
}

impl MsdAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a frame at `step` with particle `ids` (`y(i)` the lateral
    /// position of the i-th). Frames must come in step order.
    pub fn frame(&mut self, step: u64, ids: &[u64], y: impl Fn(usize) -> f64) {
        let frame_max = ids.iter().copied().max();
        if !self.started {
            self.started = true;
            self.max_id = frame_max.unwrap_or(0);
            return;
        }
        let mut present = HashSet::with_capacity(ids.len());
        for (i, &id) in ids.iter().enumerate() {
            let yi = y(i);
            if id > self.max_id {
                self.origin.insert(id, (step, yi));
                self.followed += 1;
            } else if let Some(&(s0, y0)) = self.origin.get(&id) {
                let d = yi - y0;
                let e = self.sums.entry(step - s0).or_insert((0.0, 0));
                e.0 += d * d;
                e.1 += 1;
            }
            present.insert(id);
        }
        if let Some(m) = frame_max {
            self.max_id = self.max_id.max(m);
        }
        self.origin.retain(|id, _| present.contains(id));
    }

    /// Particles followed (entered during the frames).
    pub fn followed(&self) -> u64 {
        self.followed
    }
}

/// One row of the MSD table.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MsdRow {
    /// Lag since first appearance [steps].
    pub lag_steps: u64,
    /// Lag [s].
    pub lag: f64,
    /// <(y - y0)^2> [m^2].
    pub msd: f64,
    /// Particles averaged.
    pub particles: u64,
}

/// The MSD table and its exponent.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Msd {
    /// Where the positions come from.
    pub source: String,
    /// Particles followed.
    pub particles: u64,
    /// The table (lags with at least one particle).
    pub rows: Vec<MsdRow>,
    /// Saturation value L_y^2/6 for reflecting walls [m^2].
    pub saturation: f64,
    /// Log-log fit ln MSD = ln c + alpha ln t over the fitted lags.
    pub fit: Option<LineFit>,
    /// Fitted exponent alpha.
    pub exponent: Option<f64>,
    /// Its standard error.
    pub exponent_se: Option<f64>,
    /// Lags fitted [s]: first and last.
    pub fit_range: Option<(f64, f64)>,
    /// How the fit range was chosen.
    pub fit_rule: String,
}

/// Builds the table and fits the exponent over the lags whose MSD is below
/// a quarter of the wall saturation L_y^2/6 and that average at least 10
/// particles (at least 3 lags; otherwise the first 3 lags with data).
pub fn msd_table(acc: &MsdAccumulator, dt: f64, ly: f64, source: &str) -> Msd {
    let rows: Vec<MsdRow> = acc
        .sums
        .iter()
        .filter(|(_, (_, n))| *n > 0)
        .map(|(&lag, &(s, n))| MsdRow {
            lag_steps: lag,
            lag: lag as f64 * dt,
            msd: s / n as f64,
            particles: n,
        })
        .collect();
    let saturation = ly * ly / 6.0;
    let usable: Vec<&MsdRow> = rows
        .iter()
        .filter(|r| r.msd > 0.0 && r.particles >= 10)
        .collect();
    let mut rule =
        "lags with MSD < L_y^2/24 (a quarter of the wall saturation) and >= 10 particles"
            .to_string();
    let mut pick: Vec<&MsdRow> = usable
        .iter()
        .copied()
        .take_while(|r| r.msd < saturation / 4.0)
        .collect();
    if pick.len() < 3 {
        pick = usable.iter().copied().take(3).collect();
        rule = "the first 3 lags with >= 10 particles (fewer than 3 lie below L_y^2/24: the frames are too sparse to resolve the pre-saturation regime)".to_string();
    }
    let fit = if pick.len() >= 2 {
        let x: Vec<f64> = pick.iter().map(|r| libm::log(r.lag)).collect();
        let y: Vec<f64> = pick.iter().map(|r| libm::log(r.msd)).collect();
        fit_line(&x, &y)
    } else {
        None
    };
    let fit_range = (pick.len() >= 2).then(|| (pick[0].lag, pick[pick.len() - 1].lag));
    Msd {
        source: source.to_string(),
        particles: acc.followed(),
        saturation,
        exponent: fit.as_ref().and_then(|f| finite(f.slope)),
        exponent_se: fit.as_ref().and_then(|f| f.slope_se),
        fit,
        fit_range,
        fit_rule: rule,
        rows,
    }
}
