//! The lateral mean-squared displacement <(y - y_entry)^2> of single
//! particles since their entry at the inlet, against the time since entry
//! and against the distance travelled x - x_entry.
//!
//! Every particle carries its exact entry step and entry position (state
//! format 2, physics-notes §4), so each frame gives one sample per particle
//! that came through the inlet, at its own lag: the lags are not tied to the
//! frame cadence, and they are binned (logarithmically in time, linearly in
//! distance). Particles of the initial fill (entry step 0) are not
//! followed: they did not enter through the inlet.
//!
//! The side boundaries reflect y, which folds a displacement back; a
//! particle's samples count as *free* until its first reflection and as
//! *reflected* after it, in separate tables. The free MSD is conditioned on
//! not having reached a boundary yet, which biases it low once the spread
//! approaches the distance to the boundaries; the exponent is fitted where
//! the MSD is below a quarter of the saturation value L_y^2/6.

use super::stats::{finite, fit_line, LineFit};
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// Time bins per decade of lag / transit.
const PER_DECADE: f64 = 8.0;
/// The first time bin starts at 10^FIRST_DECADE transits.
const FIRST_DECADE: f64 = -3.0;
/// Time bins: up to 10^(FIRST_DECADE + TIME_BINS / PER_DECADE) = 10^0.5 transits.
const TIME_BINS: usize = 28;
/// Distance bins over [0, L_x).
const DIST_BINS: usize = 40;

#[derive(Clone, Copy, Debug, Default)]
struct Bin {
    n: u64,
    lag: f64,
    dx: f64,
    d2: f64,
    d4: f64,
}

impl Bin {
    fn add(&mut self, lag: f64, dx: f64, d2: f64) {
        self.n += 1;
        self.lag += lag;
        self.dx += dx;
        self.d2 += d2;
        self.d4 += d2 * d2;
    }
}

/// One frame's particles, as the accumulator reads them (flat n x D
/// arrays, as in a `/particles` message).
pub struct FrameView<'a> {
    /// Step of the frame.
    pub step: u64,
    /// Dimension D.
    pub dim: usize,
    /// Particle ids.
    pub id: &'a [u64],
    /// Positions, n x D [m].
    pub pos: &'a [f64],
    /// Entry steps.
    pub entry_step: &'a [u64],
    /// Entry positions, n x D [m].
    pub entry_pos: &'a [f64],
    /// Reflections since entry.
    pub reflections: &'a [u32],
}

/// Accumulates squared lateral displacements since entry, frame by frame.
#[derive(Clone, Debug)]
pub struct MsdAccumulator {
    transit_steps: f64,
    lx: f64,
    /// [free, reflected] x time bins.
    time: [Vec<Bin>; 2],
    /// [free, reflected] x distance bins.
    dist: [Vec<Bin>; 2],
    followed: HashSet<u64>,
    reflected: HashSet<u64>,
}

impl MsdAccumulator {
    /// An empty accumulator for a channel of length `lx` [m] crossed in
    /// `transit_steps` steps at <u_s> (sets the bins' scale).
    pub fn new(transit_steps: u64, lx: f64) -> Self {
        MsdAccumulator {
            transit_steps: transit_steps.max(1) as f64,
            lx,
            time: [
                vec![Bin::default(); TIME_BINS],
                vec![Bin::default(); TIME_BINS],
            ],
            dist: [
                vec![Bin::default(); DIST_BINS],
                vec![Bin::default(); DIST_BINS],
            ],
            followed: HashSet::new(),
            reflected: HashSet::new(),
        }
    }

    /// Adds one frame (frames may come in any order: every sample is
    /// measured from the particle's own entry).
    pub fn frame(&mut self, f: &FrameView<'_>) {
        let d = f.dim;
        for i in 0..f.id.len() {
            let e = f.entry_step[i];
            if e == 0 || e >= f.step {
                continue;
            }
            let lag = (f.step - e) as f64;
            let dy = f.pos[i * d + 1] - f.entry_pos[i * d + 1];
            let dx = f.pos[i * d] - f.entry_pos[i * d];
            let c = usize::from(f.reflections[i] > 0);
            self.followed.insert(f.id[i]);
            if c == 1 {
                self.reflected.insert(f.id[i]);
            }
            let t = lag / self.transit_steps;
            let kt = ((libm::log10(t) - FIRST_DECADE) * PER_DECADE).floor();
            if kt >= 0.0 && (kt as usize) < TIME_BINS {
                self.time[c][kt as usize].add(lag, dx, dy * dy);
            }
            let kx = (dx / self.lx * DIST_BINS as f64).floor();
            if kx >= 0.0 && (kx as usize) < DIST_BINS {
                self.dist[c][kx as usize].add(lag, dx, dy * dy);
            }
        }
    }

    /// Particles followed (entered through the inlet, seen in a frame).
    pub fn followed(&self) -> u64 {
        self.followed.len() as u64
    }
}

/// One row of an MSD table (one bin).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct MsdRow {
    /// Mean lag since entry [steps].
    pub lag_steps: f64,
    /// Mean lag since entry [s].
    pub lag: f64,
    /// Mean distance travelled since entry, x - x_entry [m].
    pub distance: f64,
    /// <(y - y_entry)^2> [m^2].
    pub msd: f64,
    /// Its standard error over the samples [m^2] (samples of one particle
    /// in different frames fall in different bins, so a bin's samples are
    /// nearly independent).
    pub msd_se: Option<f64>,
    /// Samples (particle-frames) averaged.
    pub particles: u64,
}

/// The MSD tables, the fitted exponent and the local exponents.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Msd {
    /// Where the positions come from.
    pub source: String,
    /// Particles followed (entered through the inlet).
    pub particles: u64,
    /// Of these, particles reflected at a side boundary at least once.
    pub reflected_particles: u64,
    /// Free particles (not reflected yet) against the time since entry
    /// (bins of 1/8 decade in lag / transit).
    pub rows: Vec<MsdRow>,
    /// Reflected particles against the time since entry.
    pub reflected_rows: Vec<MsdRow>,
    /// Free particles against the distance travelled (bins of L_x / 40).
    pub distance_rows: Vec<MsdRow>,
    /// Reflected particles against the distance travelled.
    pub reflected_distance_rows: Vec<MsdRow>,
    /// Local exponents d ln MSD / d ln t of the free particles between
    /// neighbouring bins: (geometric mean lag [s], exponent).
    pub local_exponents: Vec<(f64, f64)>,
    /// Saturation value L_y^2/6 for reflecting walls [m^2].
    pub saturation: f64,
    /// One transit L_x/<u_s> [s].
    pub transit_time: f64,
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

fn rows(bins: &[Bin], dt: f64) -> Vec<MsdRow> {
    bins.iter()
        .filter(|b| b.n > 0)
        .map(|b| {
            let n = b.n as f64;
            let m = b.d2 / n;
            let var = (b.d4 / n - m * m).max(0.0);
            MsdRow {
                lag_steps: b.lag / n,
                lag: b.lag / n * dt,
                distance: b.dx / n,
                msd: m,
                msd_se: (b.n > 1).then(|| (var / (n - 1.0)).sqrt()),
                particles: b.n,
            }
        })
        .collect()
}

/// Builds the tables and fits the exponent of the free particles over the
/// bins whose MSD is below a quarter of the wall saturation L_y^2/6 and
/// that average at least 10 samples (at least 3 bins).
pub fn msd_table(acc: &MsdAccumulator, dt: f64, ly: f64, source: &str) -> Msd {
    let free = rows(&acc.time[0], dt);
    let saturation = ly * ly / 6.0;
    let usable: Vec<&MsdRow> = free
        .iter()
        .filter(|r| r.msd > 0.0 && r.particles >= 10)
        .collect();
    let rule = "free particles, bins with MSD < L_y^2/24 (a quarter of the wall saturation) and >= 10 samples".to_string();
    let pick: Vec<&MsdRow> = usable
        .iter()
        .copied()
        .take_while(|r| r.msd < saturation / 4.0)
        .collect();
    let fit = if pick.len() >= 3 {
        let x: Vec<f64> = pick.iter().map(|r| libm::log(r.lag)).collect();
        let y: Vec<f64> = pick.iter().map(|r| libm::log(r.msd)).collect();
        fit_line(&x, &y)
    } else {
        None
    };
    let fit_range = fit
        .as_ref()
        .map(|_| (pick[0].lag, pick[pick.len() - 1].lag));
    let local_exponents = usable
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            (
                libm::sqrt(a.lag * b.lag),
                libm::log(b.msd / a.msd) / libm::log(b.lag / a.lag),
            )
        })
        .filter(|(_, e)| e.is_finite())
        .collect();
    Msd {
        source: source.to_string(),
        particles: acc.followed(),
        reflected_particles: acc.reflected.len() as u64,
        reflected_rows: rows(&acc.time[1], dt),
        distance_rows: rows(&acc.dist[0], dt),
        reflected_distance_rows: rows(&acc.dist[1], dt),
        local_exponents,
        saturation,
        transit_time: acc.transit_steps * dt,
        exponent: fit.as_ref().and_then(|f| finite(f.slope)),
        exponent_se: fit.as_ref().and_then(|f| f.slope_se),
        fit,
        fit_range,
        fit_rule: if pick.len() >= 3 {
            rule
        } else {
            format!("{rule}: fewer than 3 such bins, no fit")
        },
        rows: free,
    }
}
