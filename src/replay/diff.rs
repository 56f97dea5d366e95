//! Field-by-field differences between two encodings of one message, so a
//! failed verification names the particle and the field.

use crate::record::wire::{
    decode, CheckpointMsg, DiagnosticsMsg, ParticlesMsg, SlicesMsg, StopMsg, Topic, TracersMsg,
};

fn first_diff_f64(
    name: &str,
    a: &[f64],
    b: &[f64],
    per: usize,
    ids: Option<&[u64]>,
) -> Option<String> {
    if a.len() != b.len() {
        return Some(format!(
            "{name} has {} values recorded, {} replayed",
            a.len(),
            b.len()
        ));
    }
    for k in 0..a.len() {
        if a[k].to_bits() != b[k].to_bits() {
            let i = k / per.max(1);
            let who = ids
                .and_then(|ids| ids.get(i))
                .map_or(format!("index {i}"), |id| format!("particle {id}"));
            return Some(format!(
                "{who}, field {name}[{}]: recorded {:e}, replayed {:e}",
                k % per.max(1),
                a[k],
                b[k]
            ));
        }
    }
    None
}

fn first_diff<T: PartialEq + std::fmt::Debug>(
    name: &str,
    a: &[T],
    b: &[T],
    ids: Option<&[u64]>,
) -> Option<String> {
    if a.len() != b.len() {
        return Some(format!(
            "{name} has {} entries recorded, {} replayed",
            a.len(),
            b.len()
        ));
    }
    for k in 0..a.len() {
        if a[k] != b[k] {
            let who = ids
                .and_then(|ids| ids.get(k))
                .map_or(format!("index {k}"), |id| format!("particle {id}"));
            return Some(format!(
                "{who}, field {name}: recorded {:?}, replayed {:?}",
                a[k], b[k]
            ));
        }
    }
    None
}

/// Describes how two payloads of `topic` differ.
pub fn describe(t: Topic, recorded: &[u8], replayed: &[u8]) -> String {
    let fallback = || {
        format!(
            "payloads differ ({} vs {} bytes)",
            recorded.len(),
            replayed.len()
        )
    };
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
                    .or_else(|| first_diff_f64("tracer_chi", &a.tracer_chi, &b.tracer_chi, 1, None))
                    .or_else(|| first_diff_f64("tracer_vel", &a.tracer_vel, &b.tracer_vel, d, None))
                    .or_else(|| first_diff_f64("tracer_acc", &a.tracer_acc, &b.tracer_acc, d, None))
                    .or_else(|| {
                        (a.counters != b.counters).then(|| {
                            format!(
                                "counters: recorded {:?}, replayed {:?}",
                                a.counters, b.counters
                            )
                        })
                    })
                    .or_else(|| {
                        (a.state_hash != b.state_hash).then(|| {
                            format!(
                                "state_hash: recorded {}, replayed {}",
                                a.state_hash, b.state_hash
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
            (Ok(a), Ok(b)) => format!("recorded {a:?}, replayed {b:?}"),
            _ => fallback(),
        },
        Topic::Stop => match (decode::<StopMsg>(recorded), decode::<StopMsg>(replayed)) {
            (Ok(a), Ok(b)) if a.checkpoint.state_hash != b.checkpoint.state_hash => format!(
                "state_hash: recorded {}, replayed {}",
                a.checkpoint.state_hash, b.checkpoint.state_hash
            ),
            _ => fallback(),
        },
    }
}
