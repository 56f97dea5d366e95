//! A study's results without its recordings: `chanmix study results WS -o
//! DIR` copies every complete point's small files (state point,
//! configuration, status, log, and its analysis compressed) into a
//! workspace of their own, which `study status` and `study report` read as
//! they read the full one. It is what a repository keeps of a sweep too
//! large to keep (a recording is megabytes, these files some tens of
//! kilobytes), and what a user sends a colleague: the report regenerates
//! from it with no recording at all. Run it again as more points complete;
//! it adds them and refreshes the ones it copied before.

use super::workspace::{
    analysis_text, point_state, PointState, Workspace, ANALYSIS_ZST_FILE, CONFIG_FILE, LOG_FILE,
    STATEPOINT_FILE, STATUS_FILE, STUDY_FILE, WORKSPACE_DIR,
};
use crate::error::StudyError;
use std::path::Path;

/// The file that marks a directory as a results copy made here: `study
/// results` writes only into a directory that is new or holds it, so that
/// it never replaces files it did not write.
pub const MARKER_FILE: &str = "RESULTS.md";

/// The workspace files copied beside the points (the signac project's
/// configuration, the study file, row's workflow).
const TOP_FILES: [&str; 3] = [".signac/config", STUDY_FILE, "workflow.toml"];

/// What a copy did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ResultsCopy {
    /// Complete points copied (new or refreshed).
    pub copied: usize,
    /// Points not complete, left for a later copy.
    pub left: usize,
    /// Bytes written for the points.
    pub bytes: u64,
}

/// Copies the complete points' results of `ws` into `out` (see the module
/// documentation). Refuses an `out` that exists, is not empty and was not
/// made by this function, naming it.
pub fn copy_results(ws: &Workspace, out: &Path) -> Result<ResultsCopy, StudyError> {
    let marker = out.join(MARKER_FILE);
    if out.exists() {
        let empty = std::fs::read_dir(out)
            .map_err(|e| StudyError::io(out, e))?
            .next()
            .is_none();
        if !empty && !marker.is_file() {
            return Err(StudyError::RefusedOutput {
                path: out.to_path_buf(),
                why: format!(
                    "it exists and is not a results copy (no {MARKER_FILE}); `study results` writes only into a new directory or one it made before"
                ),
            });
        }
        if out.canonicalize().ok() == ws.root.canonicalize().ok() {
            return Err(StudyError::RefusedOutput {
                path: out.to_path_buf(),
                why: "it is the workspace itself".into(),
            });
        }
    }
    let put = |path: &Path, bytes: &[u8]| -> Result<u64, StudyError> {
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(|e| StudyError::io(d, e))?;
        }
        crate::output::write_file(path, bytes)?;
        Ok(bytes.len() as u64)
    };
    for f in TOP_FILES {
        let src = ws.root.join(f);
        if src.is_file() {
            let b = std::fs::read(&src).map_err(|e| StudyError::io(&src, e))?;
            put(&out.join(f), &b)?;
        }
    }
    let mut c = ResultsCopy::default();
    for p in ws.points()? {
        if !matches!(point_state(&p), PointState::Complete) {
            c.left += 1;
            continue;
        }
        let name = p
            .dir
            .file_name()
            .expect("a point directory has a name")
            .to_owned();
        let dest = out.join(WORKSPACE_DIR).join(name);
        for f in [STATEPOINT_FILE, CONFIG_FILE, STATUS_FILE, LOG_FILE] {
            let src = p.file(f);
            if src.is_file() {
                let b = std::fs::read(&src).map_err(|e| StudyError::io(&src, e))?;
                c.bytes += put(&dest.join(f), &b)?;
            }
        }
        let text = analysis_text(&p)
            .map_err(|e| StudyError::io(&p.dir, std::io::Error::other(e)))?
            .ok_or_else(|| {
                StudyError::io(
                    &p.dir,
                    std::io::Error::new(std::io::ErrorKind::NotFound, "no analysis"),
                )
            })?;
        let z =
            zstd::stream::encode_all(text.as_bytes(), 19).map_err(|e| StudyError::io(&p.dir, e))?;
        c.bytes += put(&dest.join(ANALYSIS_ZST_FILE), &z)?;
        c.copied += 1;
    }
    put(
        &marker,
        format!(
            "# Results of study `{}` without its recordings\n\nMade by `chanmix study results` from a workspace of {} points ({} complete copied, {} left for a later copy). Each point keeps its state point, configuration, status, log and its analysis (`{ANALYSIS_ZST_FILE}`, zstd); `chanmix study status` and `chanmix study report` read this directory as they read the workspace. Run `study results` again to add the points completed since.\n",
            ws.study.name,
            c.copied + c.left,
            c.copied,
            c.left
        )
        .as_bytes(),
    )?;
    Ok(c)
}
