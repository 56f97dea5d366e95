//! Recording cadences in DEM steps, simulated time or transits.
//!
//! A study across R_lambda = 50 ... 1000 spans a factor of about 400 in the
//! steps of one transit, so a fixed step count gives recordings of very
//! different sizes. A cadence may therefore also be written as simulated
//! time (`"2 ms"`, `"500 us"`, `"0.01 s"`) or as a fraction of a transit
//! L_x/<u_s> (`"0.05 transit"`); the step count is derived once per run
//! ([`super::RecordConfig::resolve`]) and recorded in the metadata. A plain
//! integer is a step count, written back as an integer, so configurations
//! in steps (and the hashes of their recordings) are unchanged.

use crate::error::OutOfRange;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// The unit of a time cadence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeUnit {
    /// Seconds.
    S,
    /// Milliseconds.
    Ms,
    /// Microseconds.
    Us,
}

impl TimeUnit {
    /// Seconds per unit.
    pub fn seconds(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
        }
    }
    fn name(self) -> &'static str {
        match self {
            TimeUnit::S => "s",
            TimeUnit::Ms => "ms",
            TimeUnit::Us => "us",
        }
    }
}

/// How often a recorder event happens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cadence {
    /// Every this many DEM steps.
    Steps(u64),
    /// Every this much simulated time (value in `unit`).
    Time {
        /// The number as written.
        value: f64,
        /// Its unit.
        unit: TimeUnit,
    },
    /// Every this fraction of a transit L_x/<u_s>.
    Transits(f64),
}

/// What a cadence may look like, for error messages.
pub const CADENCE_FORMS: &str =
    "a step count >= 1, or a positive time such as \"2 ms\", \"500 us\", \"0.01 s\", or a fraction of a transit such as \"0.05 transit\"";

impl Cadence {
    /// Whether it is given in steps.
    pub fn is_steps(&self) -> bool {
        matches!(self, Cadence::Steps(_))
    }

    /// Parses the text form (`"2 ms"`, `"0.05 transit"`, `"1000 steps"`).
    pub fn parse(text: &str) -> Option<Cadence> {
        let t = text.trim();
        let split = t
            .find(|c: char| c.is_ascii_alphabetic() || c == 'µ')
            .unwrap_or(t.len());
        let (num, unit) = (t[..split].trim(), t[split..].trim());
        let steps = || num.parse::<u64>().ok().map(Cadence::Steps);
        let value: f64 = num.parse().ok()?;
        match unit {
            "" | "step" | "steps" => steps(),
            "s" => Some(Cadence::Time {
                value,
                unit: TimeUnit::S,
            }),
            "ms" => Some(Cadence::Time {
                value,
                unit: TimeUnit::Ms,
            }),
            "us" | "µs" => Some(Cadence::Time {
                value,
                unit: TimeUnit::Us,
            }),
            "transit" | "transits" => Some(Cadence::Transits(value)),
            _ => None,
        }
    }

    /// The cadence for an error message: as written, with its number in
    /// exponent form when the plain one would be long (`1e-300 s`).
    fn shown(&self) -> String {
        match *self {
            Cadence::Steps(n) => n.to_string(),
            Cadence::Time { value, unit } => {
                format!("{} {}", crate::error::num(value), unit.name())
            }
            Cadence::Transits(x) => format!("{} transit", crate::error::num(x)),
        }
    }

    /// The cadence in steps, before any rounding to a multiple: `dt` is the
    /// DEM step and `transit` the transit time [s]. `field` names it in errors.
    pub fn raw_steps(&self, field: &str, dt: f64, transit: f64) -> Result<u64, OutOfRange> {
        let seconds = match *self {
            Cadence::Steps(0) => return Err(OutOfRange::new(field, 0, "must be >= 1")),
            Cadence::Steps(n) => return Ok(n),
            Cadence::Time { value, unit } => value * unit.seconds(),
            Cadence::Transits(f) => f * transit,
        };
        let steps = seconds / dt;
        if !(seconds.is_finite() && seconds > 0.0) {
            return Err(OutOfRange::new(field, self.shown(), CADENCE_FORMS));
        }
        if steps > 1e15 {
            return Err(OutOfRange::new(
                field,
                self.shown(),
                format!("gives {steps:e} steps of dt = {dt:e} s; at most 1e15"),
            ));
        }
        Ok((steps.round() as u64).max(1))
    }
}

impl fmt::Display for Cadence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Cadence::Steps(n) => write!(f, "{n}"),
            Cadence::Time { value, unit } => write!(f, "{value} {}", unit.name()),
            Cadence::Transits(x) => write!(f, "{x} transit"),
        }
    }
}

impl From<u64> for Cadence {
    fn from(n: u64) -> Self {
        Cadence::Steps(n)
    }
}

impl Serialize for Cadence {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Cadence::Steps(n) => s.serialize_u64(*n),
            other => s.serialize_str(&other.to_string()),
        }
    }
}

impl<'de> Deserialize<'de> for Cadence {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Cadence;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str(CADENCE_FORMS)
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Cadence, E> {
                Ok(Cadence::Steps(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Cadence, E> {
                u64::try_from(v)
                    .map(Cadence::Steps)
                    .map_err(|_| E::custom(format!("cadence {v}: expected {CADENCE_FORMS}")))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Cadence, E> {
                Cadence::parse(v)
                    .ok_or_else(|| E::custom(format!("cadence \"{v}\": expected {CADENCE_FORMS}")))
            }
        }
        d.deserialize_any(V)
    }
}

/// The cadences of a recording resolved to DEM steps: what the observer
/// uses and what the metadata records.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cadences {
    /// `/particles` frames every this many steps.
    pub frame_every: u64,
    /// `/tracers` frames every this many steps (config key `record.tracer_every`).
    #[serde(rename = "tracer_every")]
    pub tracer_frame_every: u64,
    /// `/slices` and `/diagnostics` once per window of this many steps.
    pub slice_window: u64,
    /// Base-grid samples every this many steps.
    pub sample_every: u64,
    /// `/checkpoint` every this many steps.
    pub checkpoint_every: u64,
    /// `/foxglove/particles` every this many steps, if recorded. Left out
    /// of the metadata when off, so that older recordings' `cadence_steps`
    /// read and compare as written.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub foxglove_every: Option<u64>,
}
