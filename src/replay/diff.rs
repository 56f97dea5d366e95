//! Field-by-field differences between two encodings of one message, so a
//! failed verification names the particle and the field.

use crate::error::Mismatch;
use crate::record::wire::{
    decode, CheckpointMsg, DiagnosticsMsg, ParticlesMsg, SlicesMsg, StopMsg, Topic, TracersMsg,
};

/// How two payloads of one message differ: the particle and the field at
/// fault, where the difference is in one, beside the words, so that the
/// replay can report a [`Mismatch`](crate::error::Mismatch) as data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// Id of the particle whose row differs.
    pub particle: Option<u64>,
    /// The differing field (`pos[1]`, `state_hash`, ...).
    pub field: Option<String>,
    /// What differs, in words.
    pub text: String,
}

impl Difference {
    /// A difference of the message as a whole.
    pub(crate) fn words(text: String) -> Self {
        Difference {
            particle: None,
            field: None,
            text,
        }
    }

    /// The mismatch this difference in a message of `topic` at `step` is.
    pub fn at(self, step: u64, topic: Topic) -> Mismatch {
        Mismatch {
            step,
            topic: Some(topic.name()),
            particle: self.particle,
            field: self.field,
            what: self.text,
        }
    }

    /// A difference in `field`, of no one particle.
    pub(crate) fn field(field: &str, text: String) -> Self {
        Difference {
            particle: None,
            field: Some(field.to_string()),
            text,
        }
    }
}

/// A value whose recorded and replayed versions are compared exactly.
trait Exact {
    /// Bitwise equality (for floats: the same bits, so -0 and NaN payloads count).
    fn same(&self, other: &Self) -> bool;
    /// The value for a message.
    fn show(&self) -> String;
}

impl Exact for f64 {
    fn same(&self, other: &Self) -> bool {
        self.to_bits() == other.to_bits()
    }
    fn show(&self) -> String {
        format!("{self:e}")
    }
}

macro_rules! exact_by_eq {
    ($($t:ty),*) => {$(
        impl Exact for $t {
            fn same(&self, other: &Self) -> bool {
                self == other
            }
            fn show(&self) -> String {
                format!("{self:?}")
            }
        }
    )*};
}
exact_by_eq!(u8, u32, u64);

/// The first entry where `a` and `b` differ, named by the particle id of
/// its row when `ids` are known; `per` entries form one row (a vector).
fn first_diff_rows<T: Exact>(
    name: &str,
    a: &[T],
    b: &[T],
    per: usize,
    ids: Option<&[u64]>,
) -> Option<Difference> {
    if a.len() != b.len() {
        return Some(Difference::field(
            name,
            format!(
                "{name} has {} values recorded, {} replayed",
                a.len(),
                b.len()
            ),
        ));
    }
    let per = per.max(1);
    let k = (0..a.len()).find(|&k| !a[k].same(&b[k]))?;
    let i = k / per;
    let particle = ids.and_then(|ids| ids.get(i)).copied();
    let who = particle.map_or(format!("index {i}"), |id| format!("particle {id}"));
    let field = if per > 1 {
        format!("{name}[{}]", k % per)
    } else {
        name.to_string()
    };
    let text = format!(
        "{who}, field {field}: recorded {}, replayed {}",
        a[k].show(),
        b[k].show()
    );
    Some(Difference {
        particle,
        field: Some(field),
        text,
    })
}

fn first_diff_f64(
    name: &str,
    a: &[f64],
    b: &[f64],
    per: usize,
    ids: Option<&[u64]>,
) -> Option<Difference> {
    first_diff_rows(name, a, b, per, ids)
}

fn first_diff<T: Exact>(name: &str, a: &[T], b: &[T], ids: Option<&[u64]>) -> Option<Difference> {
    first_diff_rows(name, a, b, 1, ids)
}

/// Describes how two payloads of `topic` differ.
pub fn describe(t: Topic, recorded: &[u8], replayed: &[u8]) -> Difference {
    let fallback = || {
        Difference::words(format!(
            "payloads differ ({} vs {} bytes)",
            recorded.len(),
            replayed.len()
        ))
    };
    // The recorded payload may be forged: no array of it is decoded that is
    // longer than the longest the replay produced.
    let longest = crate::record::check::longest_array(replayed, usize::MAX).unwrap_or(0);
    if let Err(e) = crate::record::check::bounded(recorded, longest) {
        return Difference::words(format!(
            "the recorded payload holds {e} (the longest array the replay produced)"
        ));
    }
    match t {
        Topic::Particles => match (
            decode::<ParticlesMsg>(recorded),
            decode::<ParticlesMsg>(replayed),
        ) {
            (Ok(a), Ok(b)) => {
                let d = a.pos.len() / a.id.len().max(1);
                first_diff("id", &a.id, &b.id, None)
                    .or_else(|| first_diff("species", &a.species, &b.species, Some(&a.id)))
                    .or_else(|| first_diff("tracer", &a.tracer, &b.tracer, Some(&a.id)))
                    .or_else(|| first_diff_f64("pos", &a.pos, &b.pos, d, Some(&a.id)))
                    .or_else(|| first_diff_f64("vel", &a.vel, &b.vel, d, Some(&a.id)))
                    .or_else(|| first_diff("entry_step", &a.entry_step, &b.entry_step, Some(&a.id)))
                    .or_else(|| {
                        first_diff_f64("entry_pos", &a.entry_pos, &b.entry_pos, d, Some(&a.id))
                    })
                    .or_else(|| {
                        first_diff("reflections", &a.reflections, &b.reflections, Some(&a.id))
                    })
                    .unwrap_or_else(fallback)
            }
            _ => fallback(),
        },
        Topic::Checkpoint => match (
            decode::<CheckpointMsg>(recorded),
            decode::<CheckpointMsg>(replayed),
        ) {
            (Ok(a), Ok(b)) => {
                let d = a.dim as usize;
                first_diff("id", &a.id, &b.id, None)
                    .or_else(|| first_diff("species", &a.species, &b.species, Some(&a.id)))
                    .or_else(|| first_diff("tracer", &a.tracer, &b.tracer, Some(&a.id)))
                    .or_else(|| first_diff_f64("pos", &a.pos, &b.pos, d, Some(&a.id)))
                    .or_else(|| first_diff_f64("vel", &a.vel, &b.vel, d, Some(&a.id)))
                    .or_else(|| first_diff_f64("acc", &a.acc, &b.acc, d, Some(&a.id)))
                    .or_else(|| first_diff("entry_step", &a.entry_step, &b.entry_step, Some(&a.id)))
                    .or_else(|| {
                        first_diff_f64("entry_pos", &a.entry_pos, &b.entry_pos, d, Some(&a.id))
                    })
                    .or_else(|| {
                        first_diff("reflections", &a.reflections, &b.reflections, Some(&a.id))
                    })
                    .or_else(|| first_diff_f64("tracer_chi", &a.tracer_chi, &b.tracer_chi, 1, None))
                    .or_else(|| first_diff_f64("tracer_vel", &a.tracer_vel, &b.tracer_vel, d, None))
                    .or_else(|| first_diff_f64("tracer_acc", &a.tracer_acc, &b.tracer_acc, d, None))
                    .or_else(|| {
                        (a.counters != b.counters).then(|| {
                            Difference::field(
                                "counters",
                                format!(
                                    "counters: recorded {:?}, replayed {:?}",
                                    a.counters, b.counters
                                ),
                            )
                        })
                    })
                    .or_else(|| {
                        (a.state_hash != b.state_hash).then(|| {
                            Difference::field(
                                "state_hash",
                                format!(
                                    "state_hash: recorded {}, replayed {}",
                                    a.state_hash, b.state_hash
                                ),
                            )
                        })
                    })
                    .unwrap_or_else(fallback)
            }
            _ => fallback(),
        },
        Topic::Tracers => match (
            decode::<TracersMsg>(recorded),
            decode::<TracersMsg>(replayed),
        ) {
            (Ok(a), Ok(b)) => first_diff_f64("chi", &a.chi, &b.chi, 1, None)
                .or_else(|| first_diff_f64("vel", &a.vel, &b.vel, 1, None))
                .or_else(|| first_diff_f64("acc", &a.acc, &b.acc, 1, None))
                .unwrap_or_else(fallback),
            _ => fallback(),
        },
        Topic::Slices => match (decode::<SlicesMsg>(recorded), decode::<SlicesMsg>(replayed)) {
            (Ok(a), Ok(b)) => first_diff("counts1", &a.counts1, &b.counts1, None)
                .or_else(|| first_diff("counts2", &a.counts2, &b.counts2, None))
                .unwrap_or_else(fallback),
            _ => fallback(),
        },
        Topic::Diagnostics => match (
            decode::<DiagnosticsMsg>(recorded),
            decode::<DiagnosticsMsg>(replayed),
        ) {
            (Ok(a), Ok(b)) => Difference::words(format!("recorded {a:?}, replayed {b:?}")),
            _ => fallback(),
        },
        Topic::Foxglove => match (
            crate::record::foxglove::points(recorded),
            crate::record::foxglove::points(replayed),
        ) {
            (Some(a), Some(b)) if a.len() != b.len() => {
                Difference::words(format!("{} points recorded, {} replayed", a.len(), b.len()))
            }
            (Some(a), Some(b)) => a
                .iter()
                .zip(&b)
                .position(|(p, q)| p != q)
                .map(|i| {
                    Difference::words(format!(
                        "point {i}: recorded bytes {:02x?}, replayed {:02x?} (coordinates [mm] and speed [m/s] as float32, then species)",
                        a[i], b[i]
                    ))
                })
                .unwrap_or_else(|| {
                    Difference::words(format!(
                        "the points agree, the JSON differs: {}",
                        fallback().text
                    ))
                }),
            _ => fallback(),
        },
        Topic::Stop => match (decode::<StopMsg>(recorded), decode::<StopMsg>(replayed)) {
            (Ok(a), Ok(b)) if a.checkpoint.state_hash != b.checkpoint.state_hash => {
                Difference::field(
                    "state_hash",
                    format!(
                        "state_hash: recorded {}, replayed {}",
                        a.checkpoint.state_hash, b.checkpoint.state_hash
                    ),
                )
            }
            _ => fallback(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::wire::encode;

    fn frame(x: f64) -> ParticlesMsg {
        ParticlesMsg {
            step: 9,
            time: 0.0,
            id: vec![4, 7],
            species: vec![1, 2],
            tracer: vec![0, 1],
            pos: vec![0.1, 0.2, 0.3, x],
            vel: vec![0.0; 4],
            entry_step: vec![0, 0],
            entry_pos: vec![0.0; 4],
            reflections: vec![0, 0],
        }
    }

    #[test]
    fn a_differing_position_is_named_by_particle_and_field_as_data_and_in_words() {
        let d = describe(Topic::Particles, &encode(&frame(0.4)), &encode(&frame(0.5)));
        assert_eq!(d.particle, Some(7));
        assert_eq!(d.field.as_deref(), Some("pos[1]"));
        assert_eq!(
            d.text,
            "particle 7, field pos[1]: recorded 4e-1, replayed 5e-1"
        );
        let m = d.at(9, Topic::Particles);
        assert_eq!(m.topic, Some("/particles"));
        assert_eq!(
            m.to_string(),
            "MISMATCH at step 9: particle 7, field pos[1]: recorded 4e-1, replayed 5e-1"
        );
    }
}
