//! VTK XML unstructured grids for ParaView: one `.vtu` per frame (points
//! with one vertex cell each; point data id, species, tracer, velocity and
//! radius; the frame's time as `TimeValue` field data) and a `.pvd`
//! collection that gives each file its simulated time, so that ParaView
//! plays the series at the right times.
//!
//! Arrays are inline binary (base64 of a UInt64 byte count and the
//! little-endian values), which keeps f64 bits exact and is read by VTK,
//! ParaView and meshio alike. 2D points get z = 0.
//!
//! Layout: `DIR/<stem>.pvd` and `DIR/<stem>/<stem>_<step>.vtu`. The frames
//! are written into `DIR/<stem>.partial/` and moved into place, with the
//! `.pvd` last, when the export is complete.

use super::{f64_text, PartialFile, RunInfo, Sink};
use crate::error::{Error, OutputError, Result};
use crate::output::{check_file_target, PartialDir};
use crate::record::wire::ParticlesMsg;
use base64::Engine as _;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Writes the `.vtu` series and its `.pvd`.
pub struct VtuSink {
    dir: PathBuf,
    info: RunInfo,
    overwrite: bool,
    /// `DIR/<stem>.partial` while writing.
    partial_dir: Option<PartialDir>,
    /// (time, file name) of each frame written.
    entries: Vec<(f64, String)>,
    bytes: u64,
    xml: String,
    raw: Vec<u8>,
}

impl VtuSink {
    /// Checks that neither `DIR/<stem>.pvd` nor `DIR/<stem>/` exists
    /// (unless `overwrite`, and then only as an earlier export left them)
    /// and opens the partial directory; `DIR` exists.
    pub fn create(dir: &Path, info: &RunInfo, overwrite: bool) -> Result<Self> {
        let stem = &info.stem;
        if check_file_target(&dir.join(format!("{stem}.pvd")))? && !overwrite {
            return Err(OutputError::Exists {
                path: dir.join(format!("{stem}.pvd")),
            }
            .into());
        }
        if frames_dir(&dir.join(stem), stem)? && !overwrite {
            return Err(OutputError::Exists {
                path: dir.join(stem),
            }
            .into());
        }
        for leftover in [format!("{stem}.partial"), format!("{stem}.old")] {
            let p = dir.join(&leftover);
            if frames_dir(&p, stem)? {
                if !overwrite {
                    return Err(OutputError::Leftover { partial: p }.into());
                }
                std::fs::remove_dir_all(&p).map_err(|e| Error::io("cannot remove", &p, e))?;
            }
        }
        let partial = PartialDir::create(&dir.join(format!("{stem}.partial")))?;
        Ok(VtuSink {
            dir: dir.to_path_buf(),
            info: info.clone(),
            overwrite,
            partial_dir: Some(partial),
            entries: Vec::new(),
            bytes: 0,
            xml: String::new(),
            raw: Vec::new(),
        })
    }

    /// Appends one inline-binary `DataArray`.
    fn array(&mut self, ty: &str, name: &str, comps: usize, bytes: impl FnOnce(&mut Vec<u8>)) {
        self.raw.clear();
        self.raw.extend_from_slice(&0u64.to_le_bytes());
        bytes(&mut self.raw);
        let n = (self.raw.len() - 8) as u64;
        self.raw[..8].copy_from_slice(&n.to_le_bytes());
        // Scalars carry no NumberOfComponents (readers then give a flat
        // array, as for any VTK scalar).
        let comps = if comps > 1 {
            format!(" NumberOfComponents=\"{comps}\"")
        } else {
            String::new()
        };
        let _ = write!(
            self.xml,
            "        <DataArray type=\"{ty}\" Name=\"{name}\"{comps} format=\"binary\">"
        );
        base64::engine::general_purpose::STANDARD.encode_string(&self.raw, &mut self.xml);
        self.xml.push_str("</DataArray>\n");
    }
}

/// The values as little-endian bytes.
fn le<T: Copy>(out: &mut Vec<u8>, v: impl Iterator<Item = T>, f: impl Fn(T) -> [u8; 8]) {
    for x in v {
        out.extend_from_slice(&f(x));
    }
}

impl Sink for VtuSink {
    fn frame(&mut self, m: &ParticlesMsg) -> Result<()> {
        let d = self.info.dim;
        let n = m.id.len();
        let r = self.info.radius;
        let xyz = |v: &[f64]| -> Vec<f64> {
            (0..n)
                .flat_map(|i| (0..3).map(move |k| if k < d { v[i * d + k] } else { 0.0 }))
                .collect()
        };
        let pos = xyz(&m.pos);
        let vel = xyz(&m.vel);
        self.xml.clear();
        let _ = write!(
            self.xml,
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <UnstructuredGrid>\n    <FieldData>\n      <DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">{}</DataArray>\n      <DataArray type=\"UInt64\" Name=\"Step\" NumberOfTuples=\"1\" format=\"ascii\">{}</DataArray>\n    </FieldData>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">\n      <PointData Scalars=\"species\" Vectors=\"velocity\">\n",
            f64_text(m.time),
            m.step
        );
        self.array("UInt64", "id", 1, |b| {
            le(b, m.id.iter().copied(), u64::to_le_bytes)
        });
        self.array("Int32", "species", 1, |b| {
            for &s in &m.species {
                b.extend_from_slice(&i32::from(s).to_le_bytes());
            }
        });
        self.array("UInt32", "tracer", 1, |b| {
            for &t in &m.tracer {
                b.extend_from_slice(&t.to_le_bytes());
            }
        });
        self.array("Float64", "velocity", 3, |b| {
            le(b, vel.iter().copied(), f64::to_le_bytes)
        });
        self.array("Float64", "radius", 1, |b| {
            le(b, std::iter::repeat_n(r, n), f64::to_le_bytes)
        });
        self.xml.push_str("      </PointData>\n      <Points>\n");
        self.array("Float64", "Points", 3, |b| {
            le(b, pos.iter().copied(), f64::to_le_bytes)
        });
        self.xml.push_str("      </Points>\n      <Cells>\n");
        self.array("Int64", "connectivity", 1, |b| {
            le(b, 0..n as i64, i64::to_le_bytes)
        });
        self.array("Int64", "offsets", 1, |b| {
            le(b, 1..=n as i64, i64::to_le_bytes)
        });
        self.array("UInt8", "types", 1, |b| {
            // VTK_VERTEX = 1: one point per cell.
            b.extend(std::iter::repeat_n(1u8, n))
        });
        self.xml
            .push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
        let name = format!("{}_{:09}.vtu", self.info.stem, m.step);
        let partial = self.partial_dir.as_ref().expect("open");
        partial.write(&name, self.xml.as_bytes())?;
        self.bytes += self.xml.len() as u64;
        self.entries.push((m.time, name));
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<(Vec<PathBuf>, u64)> {
        let stem = self.info.stem.clone();
        let partial = self.partial_dir.take().expect("open");
        let frames = self.dir.join(&stem);
        let old = self.dir.join(format!("{stem}.old"));
        // Checked again: only a frames directory of ours is replaced.
        if frames_dir(&frames, &stem)? {
            if frames_dir(&old, &stem)? {
                std::fs::remove_dir_all(&old).map_err(|e| Error::io("cannot remove", &old, e))?;
            }
            std::fs::rename(&frames, &old).map_err(|e| Error::io("cannot rename", &frames, e))?;
        }
        let published = partial.publish(&frames)?;
        let mut pvd = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <Collection>\n",
        );
        for (t, name) in &self.entries {
            let _ = writeln!(
                pvd,
                "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{stem}/{name}\"/>",
                f64_text(*t)
            );
        }
        pvd.push_str("  </Collection>\n</VTKFile>\n");
        let mut f = PartialFile::create(&self.dir.join(format!("{stem}.pvd")), self.overwrite)?;
        f.write(pvd.as_bytes())?;
        let pvd_path = f.commit()?;
        published.keep();
        if frames_dir(&old, &stem)? {
            std::fs::remove_dir_all(&old).map_err(|e| Error::io("cannot remove", &old, e))?;
        }
        Ok((vec![pvd_path, frames], self.bytes + pvd.len() as u64))
    }
}

/// Whether `p` is a frames directory that an export of `stem` wrote:
/// `Ok(false)` if nothing is there, `Ok(true)` for a directory of
/// `<stem>_<step>.vtu` files only; anything else is refused, so that
/// `--overwrite` never removes what an export did not write.
fn frames_dir(p: &Path, stem: &str) -> Result<bool> {
    let m = match std::fs::symlink_metadata(p) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
        Err(e) => return Err(Error::io("cannot inspect", p, e)),
    };
    if !m.is_dir() {
        return Err(OutputError::NotDirectory {
            path: p.to_path_buf(),
            what: if m.file_type().is_symlink() {
                "a symbolic link"
            } else if m.is_file() {
                "a regular file"
            } else {
                "not a directory"
            },
        }
        .into());
    }
    let prefix = format!("{stem}_");
    for e in std::fs::read_dir(p).map_err(|e| Error::io("cannot list", p, e))? {
        let e = e.map_err(|e| Error::io("cannot list", p, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let ours = name.starts_with(&prefix)
            && name.ends_with(".vtu")
            && e.file_type().is_ok_and(|t| t.is_file());
        if !ours {
            return Err(OutputError::NotOwned {
                path: p.to_path_buf(),
                entry: name,
            }
            .into());
        }
    }
    Ok(true)
}
