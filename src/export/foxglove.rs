//! Frames as Foxglove shows them: an MCAP file with `/foxglove/particles`
//! (schema `foxglove.PointCloud`, JSON messages built by
//! [`crate::record::foxglove`], the same bytes a recording made with
//! `record.foxglove = true` holds) and one `/foxglove/transforms` message
//! (`foxglove.FrameTransform`) that roots the points' frame in `world`.

use super::{PartialFile, RunInfo, Sink};
use crate::error::{Error, Result};
pub use crate::record::foxglove::{
    frame_transform, point_cloud, point_stride, FRAME_ID, FRAME_TRANSFORM_SCHEMA, PARTICLES_TOPIC,
    POINT_CLOUD_SCHEMA, SCHEMAS_VERSION, TRANSFORMS_TOPIC,
};
use crate::record::wire::ParticlesMsg;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One recorded frame as a point-cloud message.
pub fn of_frame(dim: usize, m: &ParticlesMsg, buf: &mut Vec<u8>) -> Vec<u8> {
    fn row(v: &[f64], dim: usize, i: usize) -> &[f64] {
        &v[i * dim..(i + 1) * dim]
    }
    point_cloud(
        m.step,
        m.time,
        dim,
        &m.species,
        |i| (row(&m.pos, dim, i), row(&m.vel, dim, i)),
        buf,
    )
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
    Error::io("cannot write", out, std::io::Error::other(e.to_string()))
}

impl FoxgloveSink {
    /// Opens `out` (an `.mcap` file) for writing, as a `.partial` until
    /// finished (its directory exists).
    pub fn create(out: &Path, info: &RunInfo, overwrite: bool) -> Result<Self> {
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
        let msg = of_frame(self.dim, m, &mut self.buf);
        w.write_to_known_channel(&header(self.particles, self.frames), &msg)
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
            .map_err(|e| Error::io("cannot inspect", &out, e))?
            .len();
        Ok((vec![out], bytes))
    }
}
