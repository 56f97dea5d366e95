//! The `/foxglove/particles` channel: a frame of the particles as Foxglove
//! shows it, one `foxglove.PointCloud` in JSON. Written into a recording
//! when `record.foxglove = true`, and by `chanmix export --format foxglove`
//! for a recording made without it; both build the message here, so an
//! export of recorded frames holds the very bytes the channel would have.
//!
//! The schemas are Foxglove's own JSON Schemas, vendored verbatim from the
//! npm package `@foxglove/schemas` (`schemas/foxglove/`, refreshed by
//! `schemas/foxglove/update.sh`; tests/e2e/viewers.rs checks the copies against
//! the package), so every message validates against what Foxglove
//! publishes.
//!
//! Units: Foxglove's 3D panel is built for scenes metres across, where a
//! 25 mm channel would be a dot, so positions are written in millimetres
//! in the frame `channel_mm` (named so that nobody reads them as metres).
//! Each point packs its coordinates (float32, mm: x, y in 2D, x, y, z in
//! 3D; Foxglove needs two at least), speed |v| (float32, m/s) and species
//! (uint8): 13 bytes in 2D, 17 in 3D. The timestamp is the simulated time, as the
//! message's log_time is; Foxglove's playback speed slows the
//! millisecond-scale run down to be seen.
//!
//! Every chanmix message carries its step, which the reader checks against
//! the MCAP header. The PointCloud schema allows properties beyond its own
//! (it has no `additionalProperties: false`), so the JSON carries `step`
//! too; Foxglove ignores it, and its raw-message panel shows it.

use super::wire::log_time;
use crate::error::MessageError;
use crate::sim::State;
use base64::Engine as _;

/// Foxglove's JSON Schema of `foxglove.PointCloud` (from `@foxglove/schemas`).
pub const POINT_CLOUD_SCHEMA: &str = super::wire::FOXGLOVE_SCHEMA;
/// Foxglove's JSON Schema of `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM_SCHEMA: &str = include_str!("../../schemas/foxglove/FrameTransform.json");
/// The `@foxglove/schemas` version the two schemas come from.
pub const SCHEMAS_VERSION: &str = include_str!("../../schemas/foxglove/VERSION");

/// The point-cloud topic.
pub const PARTICLES_TOPIC: &str = super::wire::FOXGLOVE_TOPIC;
/// The transform topic (exports only).
pub const TRANSFORMS_TOPIC: &str = "/foxglove/transforms";
/// The frame the points are in (millimetres).
pub const FRAME_ID: &str = "channel_mm";
/// Bytes per point in `dim` dimensions.
pub fn point_stride(dim: usize) -> usize {
    4 * dim + 5
}

/// The packed fields of a point in `dim` dimensions: (name, offset, type).
fn layout(dim: usize) -> Vec<(&'static str, usize, u8)> {
    let mut f: Vec<_> = ["x", "y", "z"][..dim]
        .iter()
        .enumerate()
        .map(|(k, &n)| (n, 4 * k, FLOAT32))
        .collect();
    f.push(("speed", 4 * dim, FLOAT32));
    f.push(("species", 4 * dim + 4, UINT8));
    f
}

/// foxglove.NumericType values used here.
const FLOAT32: u8 = 7;
const UINT8: u8 = 1;

fn stamp(t: f64) -> serde_json::Value {
    let ns = (t * 1e9).round().max(0.0) as u64;
    serde_json::json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// One frame as a `foxglove.PointCloud` JSON message: point `i` at
/// `point(i)` = (position [m], velocity [m/s]), each `dim` long, with
/// species `species[i]`. `buf` is scratch space kept between frames.
pub fn point_cloud<'a>(
    step: u64,
    time: f64,
    dim: usize,
    species: &[u8],
    point: impl Fn(usize) -> (&'a [f64], &'a [f64]),
    buf: &mut Vec<u8>,
) -> Vec<u8> {
    buf.clear();
    buf.reserve(species.len() * point_stride(dim));
    for (i, &s) in species.iter().enumerate() {
        let (x, v) = point(i);
        for &x in &x[..dim] {
            buf.extend_from_slice(&((x * 1e3) as f32).to_le_bytes());
        }
        let speed2: f64 = v[..dim].iter().map(|v| v * v).sum();
        buf.extend_from_slice(&(speed2.sqrt() as f32).to_le_bytes());
        buf.push(s);
    }
    let fields: Vec<_> = layout(dim)
        .into_iter()
        .map(|(name, offset, ty)| serde_json::json!({"name": name, "offset": offset, "type": ty}))
        .collect();
    serde_json::to_vec(&serde_json::json!({
        "step": step,
        "timestamp": stamp(time),
        "frame_id": FRAME_ID,
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
        },
        "point_stride": point_stride(dim),
        "fields": fields,
        "data": base64::engine::general_purpose::STANDARD.encode(buf),
    }))
    .expect("a point cloud serialises")
}

/// The frame of a state (what the recorder writes).
pub fn of_state<const D: usize>(st: &State<D>, dt: f64, buf: &mut Vec<u8>) -> Vec<u8> {
    let p = &st.particles;
    point_cloud(
        st.step,
        st.step as f64 * dt,
        D,
        &p.species,
        |i| (p.pos[i].as_slice(), p.vel[i].as_slice()),
        buf,
    )
}

/// The `foxglove.FrameTransform` that places `channel_mm` in `world`
/// (identity: the channel's origin is the inlet's lower corner). Exports
/// carry one; a recording does not need it, since a frame that no transform
/// names is a root frame Foxglove's 3D panel can display in.
pub fn frame_transform(t: f64) -> String {
    serde_json::json!({
        "timestamp": stamp(t),
        "parent_frame_id": "world",
        "child_frame_id": FRAME_ID,
        "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
        "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    })
    .to_string()
}

pub use super::wire::json_step as message_step;

#[derive(serde::Deserialize)]
struct Stamp {
    sec: u64,
    nsec: u64,
}

#[derive(serde::Deserialize)]
struct Field {
    name: String,
    offset: u64,
    #[serde(rename = "type")]
    ty: u8,
}

/// The parts of a point cloud the checks read.
#[derive(serde::Deserialize)]
struct Head {
    step: u64,
    timestamp: Stamp,
    frame_id: String,
    point_stride: u64,
    fields: Vec<Field>,
    data: String,
}

/// Checks a point cloud of a recording with expectations `e`: the layout
/// chanmix writes (frame, stride, fields), the timestamp equal to step x dt,
/// whole points, finite coordinates and speeds, species in {1, 2}. Takes
/// the recording's `dt` and dimension (not `check::Expect`, which is above
/// this channel's format).
pub fn check(data: &[u8], dt: f64, dim: usize) -> Result<(), MessageError> {
    let bad = |step, detail: String| Err(MessageError::new(PARTICLES_TOPIC, step, detail));
    let h: Head = match serde_json::from_slice(data) {
        Ok(h) => h,
        Err(err) => {
            return bad(
                message_step(data),
                format!("not a chanmix point cloud: {err}"),
            )
        }
    };
    let step = Some(h.step);
    let ns = h.timestamp.sec as u128 * 1_000_000_000 + h.timestamp.nsec as u128;
    if h.timestamp.nsec >= 1_000_000_000 || ns != log_time(h.step, dt) as u128 {
        return bad(
            step,
            format!(
                "timestamp = {} s {} ns, but step {} x dt = {} ns",
                h.timestamp.sec,
                h.timestamp.nsec,
                h.step,
                log_time(h.step, dt)
            ),
        );
    }
    if h.frame_id != FRAME_ID {
        return bad(
            step,
            format!("frame_id = {:?}, expected {FRAME_ID:?}", h.frame_id),
        );
    }
    let stride = point_stride(dim);
    if h.point_stride != stride as u64 {
        return bad(
            step,
            format!(
                "point_stride = {}, expected {stride} in {}D",
                h.point_stride, dim
            ),
        );
    }
    let want = layout(dim);
    let same = h.fields.len() == want.len()
        && h.fields
            .iter()
            .zip(&want)
            .all(|(f, &(n, o, t))| f.name == n && f.offset == o as u64 && f.ty == t);
    if !same {
        return bad(
            step,
            format!(
                "fields differ from chanmix's {:?} (name, offset, foxglove.NumericType)",
                want
            ),
        );
    }
    let bytes = match base64::engine::general_purpose::STANDARD.decode(h.data.as_bytes()) {
        Ok(b) => b,
        Err(err) => return bad(step, format!("data is not base64: {err}")),
    };
    if !bytes.len().is_multiple_of(stride) {
        return bad(
            step,
            format!(
                "data has {} bytes, not a whole number of {stride}-byte points",
                bytes.len()
            ),
        );
    }
    let d = dim;
    for (i, p) in bytes.chunks_exact(stride).enumerate() {
        let f = |k: usize| f32::from_le_bytes(p[4 * k..4 * k + 4].try_into().expect("4 bytes"));
        for (k, axis) in ["x", "y", "z"][..d].iter().enumerate() {
            if !f(k).is_finite() {
                return bad(step, format!("point {i}: {axis} = {}", f(k)));
            }
        }
        if !(f(d).is_finite() && f(d) >= 0.0) {
            return bad(step, format!("point {i}: speed = {}", f(d)));
        }
        if !matches!(p[4 * d + 4], 1 | 2) {
            return bad(
                step,
                format!("point {i}: species = {}, not 1 or 2", p[4 * d + 4]),
            );
        }
    }
    Ok(())
}

/// The points of a message as their packed bytes, for comparing two
/// versions of one frame point by point.
pub fn points(data: &[u8]) -> Option<Vec<Vec<u8>>> {
    let h: Head = serde_json::from_slice(data).ok()?;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(h.data.as_bytes())
        .ok()?;
    let stride = usize::try_from(h.point_stride).ok().filter(|&s| s > 0)?;
    Some(bytes.chunks(stride).map(<[u8]>::to_vec).collect())
}
