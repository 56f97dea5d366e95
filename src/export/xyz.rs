//! Extended XYZ: one file, one frame after another, as OVITO and ASE read
//! it. Each frame is a count line, a comment line of `key=value` pairs
//! (`Lattice`, `Properties`, `Time`, `Step`, `pbc`) and one line per
//! particle. 2D runs are written with z = 0 and a lattice one particle
//! diameter deep, so that viewers that need a 3D cell get a flat one.
//! Floats are written in the shortest form that reads back as the same f64.

use super::{f64_text, PartialFile, RunInfo, Sink};
use crate::error::Result;
use crate::record::wire::ParticlesMsg;
use std::path::{Path, PathBuf};

/// The per-particle columns, in the extended-XYZ `Properties` syntax.
///
/// The species column is named `type`, not `species`: ASE reserves
/// `species` for chemical symbols and fails on an integer column of that
/// name (`'numpy.int32' object has no attribute 'capitalize'`, ASE 3.30),
/// while OVITO maps `type` to its Particle Type exactly as it would map
/// `species`. So `type` is the name both viewers read.
pub const PROPERTIES: &str = "id:I:1:type:I:1:tracer:I:1:pos:R:3:velo:R:3";

/// Writes `DIR/<stem>.xyz`.
pub struct XyzSink {
    file: PartialFile,
    info: RunInfo,
    text: String,
    bytes: u64,
}

impl XyzSink {
    /// Opens `dir/<stem>.xyz` for writing (as a `.partial` until finished;
    /// the directory exists).
    pub fn create(dir: &Path, info: &RunInfo, overwrite: bool) -> Result<Self> {
        let out = dir.join(format!("{}.xyz", info.stem));
        Ok(XyzSink {
            file: PartialFile::create(&out, overwrite)?,
            info: info.clone(),
            text: String::new(),
            bytes: 0,
        })
    }
}

/// The comment line of a frame: the box, the columns, the time and step.
pub fn header(info: &RunInfo, m: &ParticlesMsg) -> String {
    let l = &info.lengths;
    let lz = l.get(2).copied().unwrap_or(2.0 * info.radius);
    format!(
        "Lattice=\"{} 0 0 0 {} 0 0 0 {}\" Properties={PROPERTIES} Time={} Step={} pbc=\"F F F\"",
        f64_text(l[0]),
        f64_text(l[1]),
        f64_text(lz),
        f64_text(m.time),
        m.step
    )
}

impl Sink for XyzSink {
    fn frame(&mut self, m: &ParticlesMsg) -> Result<()> {
        use std::fmt::Write as _;
        let d = self.info.dim;
        let n = m.id.len();
        let s = &mut self.text;
        s.clear();
        let _ = writeln!(s, "{n}");
        let _ = writeln!(s, "{}", header(&self.info, m));
        for i in 0..n {
            let _ = write!(s, "{} {} {}", m.id[i], m.species[i], m.tracer[i]);
            for v in [&m.pos, &m.vel] {
                for k in 0..3 {
                    let x = if k < d { v[i * d + k] } else { 0.0 };
                    let _ = write!(s, " {}", f64_text(x));
                }
            }
            s.push('\n');
        }
        self.bytes += s.len() as u64;
        Ok(self.file.write(self.text.as_bytes())?)
    }

    fn finish(self: Box<Self>) -> Result<(Vec<PathBuf>, u64)> {
        let bytes = self.bytes;
        Ok((vec![self.file.commit()?], bytes))
    }
}
