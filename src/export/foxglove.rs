//! Frames as Foxglove shows them: an MCAP file with `/foxglove/particles`
//! (schema `foxglove.PointCloud`, JSON messages) and one
//! `/foxglove/transforms` message (`foxglove.FrameTransform`) that roots the
//! points' frame in `world`.
//!
//! The schemas are Foxglove's own JSON Schemas, vendored verbatim from the
//! npm package `@foxglove/schemas` (`schemas/foxglove/`, refreshed by
//! `schemas/foxglove/update.sh`; tests/viewers.rs checks the copies against
//! the package), so every message here validates against what Foxglove
//! publishes.
//!
//! Units: Foxglove's 3D panel is built for scenes metres across, where a
//! 25 mm channel would be a dot, so positions are written in millimetres
//! in the frame `channel_mm` (named so that nobody reads them as metres).
//! Each point packs x, y, z (float32, mm), speed |v| (float32, m/s) and
//! species (uint8): 17 bytes. Timestamps are the simulated time; Foxglove's
//! playback speed setting slows the millisecond-scale run down to be seen.

use super::{PartialFile, RunInfo, Sink};
use crate::error::{Error, Result};
use crate::record::wire::ParticlesMsg;
use base64::Engine as _;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Foxglove's JSON Schema of `foxglove.PointCloud` (from `@foxglove/schemas`).
pub const POINT_CLOUD_SCHEMA: &str = include_str!("../../schemas/foxglove/PointCloud.json");
/// Foxglove's JSON Schema of `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM_SCHEMA: &str = include_str!("../../schemas/foxglove/FrameTransform.json");
/// The `@foxglove/schemas` version the two schemas come from.
pub const SCHEMAS_VERSION: &str = include_str!("../../schemas/foxglove/VERSION");

/// The point-cloud topic.
pub const PARTICLES_TOPIC: &str = "/foxglove/particles";
/// The transform topic.
pub const TRANSFORMS_TOPIC: &str = "/foxglove/transforms";
/// The frame the points are in (millimetres).
pub const FRAME_ID: &str = "channel_mm";
/// Bytes per point.
pub const POINT_STRIDE: usize = 17;

/// foxglove.NumericType values used here.
const FLOAT32: u8 = 7;
const UINT8: u8 = 1;

fn stamp(t: f64) -> serde_json::Value {
    let ns = (t * 1e9).round().max(0.0) as u64;
    serde_json::json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

/// One frame as a `foxglove.PointCloud` JSON message.
pub fn point_cloud(dim: usize, m: &ParticlesMsg, buf: &mut Vec<u8>) -> String {
    let n = m.id.len();
    buf.clear();
    buf.reserve(n * POINT_STRIDE);
    for i in 0..n {
        let mut speed2 = 0.0;
        for k in 0..3 {
            let x = if k < dim {
                m.pos[i * dim + k] * 1e3
            } else {
                0.0
            };
            buf.extend_from_slice(&(x as f32).to_le_bytes());
        }
        for k in 0..dim {
            speed2 += m.vel[i * dim + k] * m.vel[i * dim + k];
        }
        buf.extend_from_slice(&(speed2.sqrt() as f32).to_le_bytes());
        buf.push(m.species[i]);
    }
    let field = |name: &str, offset: usize, ty: u8| serde_json::json!({"name": name, "offset": offset, "type": ty});
    serde_json::json!({
        "timestamp": stamp(m.time),
        "frame_id": FRAME_ID,
        "pose": {
            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
        },
        "point_stride": POINT_STRIDE,
        "fields": [
            field("x", 0, FLOAT32),
            field("y", 4, FLOAT32),
            field("z", 8, FLOAT32),
            field("speed", 12, FLOAT32),
            field("species", 16, UINT8),
        ],
        "data": base64::engine::general_purpose::STANDARD.encode(buf),
    })
    .to_string()
}

/// The `foxglove.FrameTransform` that places `channel_mm` in `world`
/// (identity: the channel's origin is the inlet's lower corner).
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

/// Writes a Foxglove MCAP file.
pub struct FoxgloveSink {
    mcap: Option<mcap::Writer<PartialWriter>>,
    out: PathBuf,
    dim: usize,
    particles: u16,
    transforms: u16,
    frames: u32,
    buf: Vec<u8>,
}

/// The partial file as the `Write + Seek` the MCAP writer needs.
struct PartialWriter(PartialFile);

impl std::io::Write for PartialWriter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.writer().write(b)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.writer().flush()
    }
}

impl std::io::Seek for PartialWriter {
    fn seek(&mut self, p: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.writer().seek(p)
    }
}

fn mcap_err(out: &Path, e: mcap::McapError) -> Error {
    Error::io(out, std::io::Error::other(e.to_string()))
}

impl FoxgloveSink {
    /// Opens `out` (an `.mcap` file) for writing, as a `.partial` until finished.
    pub fn create(out: &Path, info: &RunInfo, overwrite: bool) -> Result<Self> {
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            super::make_dir(dir)?;
        }
        let file = PartialFile::create(out, overwrite)?;
        let e = |e| mcap_err(out, e);
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("chanmix {}", env!("CARGO_PKG_VERSION")))
            .create(PartialWriter(file))
            .map_err(e)?;
        let mut meta = BTreeMap::new();
        meta.insert("source".to_string(), info.stem.clone());
        meta.insert("dim".to_string(), info.dim.to_string());
        meta.insert(
            "lengths_m".to_string(),
            info.lengths
                .iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(" "),
        );
        meta.insert("radius_m".to_string(), info.radius.to_string());
        meta.insert("units".to_string(), "positions in mm, speed in m/s".into());
        meta.insert(
            "foxglove_schemas".to_string(),
            SCHEMAS_VERSION.trim().to_string(),
        );
        w.write_metadata(&mcap::records::Metadata {
            name: "chanmix.export".into(),
            metadata: meta,
        })
        .map_err(e)?;
        let sp = w
            .add_schema(
                "foxglove.PointCloud",
                "jsonschema",
                POINT_CLOUD_SCHEMA.as_bytes(),
            )
            .map_err(e)?;
        let st = w
            .add_schema(
                "foxglove.FrameTransform",
                "jsonschema",
                FRAME_TRANSFORM_SCHEMA.as_bytes(),
            )
            .map_err(e)?;
        let particles = w
            .add_channel(sp, PARTICLES_TOPIC, "json", &BTreeMap::new())
            .map_err(e)?;
        let transforms = w
            .add_channel(st, TRANSFORMS_TOPIC, "json", &BTreeMap::new())
            .map_err(e)?;
        Ok(FoxgloveSink {
            mcap: Some(w),
            out: out.to_path_buf(),
            dim: info.dim,
            particles,
            transforms,
            frames: 0,
            buf: Vec::new(),
        })
    }
}

impl Sink for FoxgloveSink {
    fn frame(&mut self, m: &ParticlesMsg) -> Result<()> {
        let out = self.out.clone();
        let w = self.mcap.as_mut().expect("open");
        let lt = (m.time * 1e9).round().max(0.0) as u64;
        let header = |channel_id, sequence| mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: lt,
            publish_time: lt,
        };
        if self.frames == 0 {
            w.write_to_known_channel(
                &header(self.transforms, 0),
                frame_transform(m.time).as_bytes(),
            )
            .map_err(|e| mcap_err(&out, e))?;
        }
        let msg = point_cloud(self.dim, m, &mut self.buf);
        w.write_to_known_channel(&header(self.particles, self.frames), msg.as_bytes())
            .map_err(|e| mcap_err(&out, e))?;
        self.frames += 1;
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<(Vec<PathBuf>, u64)> {
        let mut w = self.mcap.take().expect("open");
        w.finish().map_err(|e| mcap_err(&self.out, e))?;
        let PartialWriter(file) = w.into_inner();
        let out = file.commit()?;
        let bytes = std::fs::metadata(&out)
            .map_err(|e| Error::io(&out, e))?
            .len();
        Ok((vec![out], bytes))
    }
}
