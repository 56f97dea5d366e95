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

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    /// Points that took another workspace's results: (this workspace's
    /// point id, the source point's id).
    pub imported: Vec<(String, String)>,
    /// Points already complete here (left as they are).
    pub complete: usize,
    /// Points with no complete point of the same inputs in the source.
    pub unmatched: usize,
    /// Points that were left alone because they hold a run of their own
    /// (stopped, failed, running, a recording), one line each: an import
    /// never replaces what it did not make.
    pub refused: Vec<String>,
}

/// Gives the not-started points of `into` the results of the complete
/// points of `src` that ran the same inputs: the same configuration, run
/// length, analysis start and `[analysis]` geometry (a point's analysis
/// key, which its analysis carries and the report checks), whatever the
/// two studies' axes and state points. A run is deterministic, so a point
/// of the same inputs is the same run, bit for bit; studies that share
/// points (the integrator convergence study's fixed-step points are points
/// of the paper's sweep) need not run them twice. `src` may be a workspace
/// or a results copy. The imported point is results-only (no recording):
/// its state point, configuration and directory stay its own; it takes the
/// source's status (with the original run's host, time and wall time),
/// its log with a line saying where it came from, and its analysis,
/// compressed. A point that holds anything of a run of its own is refused
/// and named; a point another process holds is refused too.
pub fn import_results(src: &Workspace, into: &Workspace) -> Result<ImportReport, StudyError> {
    if src.root.canonicalize().ok() == into.root.canonicalize().ok() {
        return Err(StudyError::RefusedOutput {
            path: into.root.clone(),
            why: "it is the workspace the results would come from".into(),
        });
    }
    let mut by_inputs: std::collections::BTreeMap<String, super::workspace::PointDir> =
        std::collections::BTreeMap::new();
    for p in src.points()? {
        if matches!(point_state(&p), PointState::Complete) {
            by_inputs.entry(p.analysis_key.to_string()).or_insert(p);
        }
    }
    let mut r = ImportReport::default();
    for p in into.points()? {
        let short = |id: &str| id[..8.min(id.len())].to_string();
        let Some(from) = by_inputs.get(&p.analysis_key.to_string()) else {
            match point_state(&p) {
                PointState::Complete => r.complete += 1,
                _ => r.unmatched += 1,
            }
            continue;
        };
        match point_state(&p) {
            PointState::Complete => {
                r.complete += 1;
                continue;
            }
            PointState::NotStarted => {}
            s => {
                r.refused.push(format!(
                    "{} {}: it is {} here; an import only fills a point that has not started",
                    short(&p.point.id),
                    p.label(),
                    s.word()
                ));
                continue;
            }
        }
        let Some(_lock) = super::workspace::try_lock_point(&p)? else {
            r.refused.push(format!(
                "{} {}: another process holds it",
                short(&p.point.id),
                p.label()
            ));
            continue;
        };
        // Checked again under the lock: a runner may have started it.
        if !matches!(super::workspace::state_of_files(&p), PointState::NotStarted) {
            r.refused.push(format!(
                "{} {}: it started while the import ran",
                short(&p.point.id),
                p.label()
            ));
            continue;
        }
        let text = analysis_text(from)
            .map_err(|e| StudyError::io(&from.dir, std::io::Error::other(e)))?
            .ok_or_else(|| {
                StudyError::io(
                    &from.dir,
                    std::io::Error::new(std::io::ErrorKind::NotFound, "no analysis"),
                )
            })?;
        let z = zstd::stream::encode_all(text.as_bytes(), 19)
            .map_err(|e| StudyError::io(&from.dir, e))?;
        let read = |f: &str| -> Result<Option<Vec<u8>>, StudyError> {
            let path = from.file(f);
            if !path.is_file() {
                return Ok(None);
            }
            std::fs::read(&path)
                .map(Some)
                .map_err(|e| StudyError::io(&path, e))
        };
        // This point's own log (if any) is kept, the source's follows.
        let mut log_text = std::fs::read(p.file(LOG_FILE)).unwrap_or_default();
        log_text.extend(read(LOG_FILE)?.unwrap_or_default());
        log_text.extend_from_slice(
            format!(
                "{} [{} pid {}] imported: the results of point {} of {} (the same configuration, run length and analysis), without its recording\n",
                super::workspace::utc_now(),
                super::workspace::host(),
                std::process::id(),
                from.point.id,
                src.root.display()
            )
            .as_bytes(),
        );
        // The analysis first, the status last: a point is complete only
        // once its status says so, so an import cut short leaves a point
        // that is still not started (with a stray analysis beside it).
        crate::output::write_file(&p.file(ANALYSIS_ZST_FILE), &z)?;
        crate::output::write_file(&p.file(LOG_FILE), &log_text)?;
        let status = read(STATUS_FILE)?.ok_or_else(|| {
            StudyError::io(
                &from.dir,
                std::io::Error::new(std::io::ErrorKind::NotFound, "no status.json"),
            )
        })?;
        crate::output::write_file(&p.file(STATUS_FILE), &status)?;
        r.imported.push((p.point.id.clone(), from.point.id.clone()));
    }
    Ok(r)
}
