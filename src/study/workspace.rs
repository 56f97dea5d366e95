//! The workspace of a study on disk, in signac's layout (so that signac,
//! signac-dashboard and row read it as they are):
//!
//! ```text
//! DIR/.signac/config             schema_version = 2 (a signac 2 project)
//! DIR/study.toml                 the study file it was made from
//! DIR/workflow.toml              row's workflow (actions record, analyze)
//! DIR/workspace/<id>/            one point; <id> = signac job id of its state point
//!     signac_statepoint.json     its identifying values
//!     config.toml                its full configuration
//!     run.mcap                   the recording (run.mcap.partial until complete)
//!     analysis.json              Lambda(x), the fit, D(x), the MSD, the window
//!     status.json                what happened last (running/stopped/failed/...)
//!     point.log                  every attempt, one line per event
//! ```

use super::cost::Rate;
use super::spec::{Point, StudyFile};
use super::statepoint::StatePoint;
use crate::config::RunConfig;
use crate::error::StudyError;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The study file's copy in the workspace.
pub const STUDY_FILE: &str = "study.toml";
/// The directory of the points (signac's default).
pub const WORKSPACE_DIR: &str = "workspace";
/// signac's state-point file.
pub const STATEPOINT_FILE: &str = "signac_statepoint.json";
/// A point's configuration.
pub const CONFIG_FILE: &str = "config.toml";
/// A point's recording (the product of action `record`).
pub const RUN_FILE: &str = "run.mcap";
/// A point's analysis (the product of action `analyze`).
pub const ANALYSIS_FILE: &str = "analysis.json";
/// A point's last state.
pub const STATUS_FILE: &str = "status.json";
/// A point's log.
pub const LOG_FILE: &str = "point.log";
/// The lock a runner holds on a point.
pub const LOCK_FILE: &str = ".lock";
/// A point's analysis compressed (zstd), as `study results` copies it: read
/// where `analysis.json` is absent.
pub const ANALYSIS_ZST_FILE: &str = "analysis.json.zst";
/// The key of `analysis.json` that records what it was computed from.
pub const INPUTS_KEY: &str = "study_inputs";

/// Every file name a point's directory holds or a runner writes in it
/// (checked not to be a symbolic link: a point's files must be its own).
pub const POINT_FILES: [&str; 11] = [
    STATEPOINT_FILE,
    CONFIG_FILE,
    RUN_FILE,
    "run.mcap.partial",
    "run.mcap.resume.partial",
    "recovered.mcap",
    ANALYSIS_FILE,
    ANALYSIS_ZST_FILE,
    STATUS_FILE,
    LOG_FILE,
    LOCK_FILE,
];

/// Opens `path` without following a symbolic link at its last component
/// (`O_NOFOLLOW`): a point's files are written only inside its directory,
/// never through a link planted there to a file elsewhere. A link is
/// refused with [`StudyError::Link`], naming the file.
pub(crate) fn open_nofollow(
    path: &Path,
    opts: &mut std::fs::OpenOptions,
) -> Result<File, StudyError> {
    use std::os::unix::fs::OpenOptionsExt as _;
    opts.custom_flags(libc::O_NOFOLLOW)
        .open(path)
        .map_err(|e| link_or_io(path, e))
}

/// ELOOP from an `O_NOFOLLOW` open (or a link found by `symlink_metadata`)
/// as the error that says so; any other error as I/O on the file.
fn link_or_io(path: &Path, e: std::io::Error) -> StudyError {
    if e.raw_os_error() == Some(libc::ELOOP) || is_link(path) {
        StudyError::Link {
            path: path.to_path_buf(),
        }
    } else {
        StudyError::io(path, e)
    }
}

/// Whether `path` itself is a symbolic link (not what it points to).
pub fn is_link(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.file_type().is_symlink())
}

/// A point's lock, held: `flock` on its `.lock` file, released explicitly
/// with [`File::unlock`] when dropped. Closing the descriptor is not enough:
/// a child process that another thread forks in the meantime holds a
/// duplicate of it until its `exec`, and the lock (which belongs to the
/// open file, not to the descriptor) would outlive this guard.
#[derive(Debug)]
pub struct PointLock {
    file: File,
}

impl Drop for PointLock {
    fn drop(&mut self) {
        let _ = self.file.unlock();
    }
}

/// Takes the point's lock, or `None` if another process holds it. The lock
/// file is opened without following a link ([`open_nofollow`]).
pub fn try_lock_point(p: &PointDir) -> Result<Option<PointLock>, StudyError> {
    let path = p.file(LOCK_FILE);
    let file = open_nofollow(
        &path,
        std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true),
    )?;
    match file.try_lock() {
        Ok(()) => Ok(Some(PointLock { file })),
        Err(std::fs::TryLockError::WouldBlock) => Ok(None),
        Err(std::fs::TryLockError::Error(e)) => Err(StudyError::io(&path, e)),
    }
}

/// A study workspace.
#[derive(Clone, Debug)]
pub struct Workspace {
    /// Its root directory.
    pub root: PathBuf,
    /// The study it was made from.
    pub study: StudyFile,
}

/// One point's directory and what it holds.
#[derive(Clone, Debug)]
pub struct PointDir {
    /// The directory.
    pub dir: PathBuf,
    /// The point.
    pub point: Point,
    /// The study's axis keys (the order of labels).
    pub keys: Vec<String>,
    /// Where the point's files disagree with each other or with the study
    /// (`config.toml` against its state point and the study file; a point
    /// file that is a symbolic link), one line each: such a point is
    /// [`PointState::Inconsistent`], and `run-point` refuses it.
    pub problems: Vec<String>,
    /// What an analysis of this point is computed from, but for the
    /// recording itself (the study's `[analysis]`, the step it starts
    /// after, the configuration and run length): `analysis.json` keeps it
    /// under [`INPUTS_KEY`], and an analysis made from other inputs is out
    /// of date.
    pub analysis_key: serde_json::Value,
}

impl PointDir {
    /// A file of the point.
    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    /// The point's one-line label (its state point, in axis order).
    pub fn label(&self) -> String {
        self.point.statepoint.label_in(&self.keys)
    }
}

/// What `init` did.
#[derive(Clone, Debug, Default)]
pub struct InitReport {
    /// Points created.
    pub created: usize,
    /// Points that were there already, unchanged.
    pub unchanged: usize,
    /// Points whose configuration changed (with --force); their earlier
    /// products moved aside.
    pub changed: Vec<String>,
    /// Directories of the workspace that are not points of the study (kept).
    pub extra: Vec<String>,
    /// Points whose analysis was made from other inputs than the study now
    /// asks for (its `[analysis]` or `run.steady_after` changed): the
    /// analysis was moved aside (`analysis.json.old-K`), to be redone from
    /// the recording.
    pub reanalyse: Vec<String>,
}

/// The last state a runner wrote into a point's `status.json`.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct StatusRecord {
    /// running, stopped, failed, recorded or complete.
    pub state: String,
    /// The step reached (for a stopped run: its resume point).
    #[serde(default)]
    pub step: u64,
    /// The point's target.
    #[serde(default)]
    pub target: u64,
    /// Why it stopped (a stopped run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// The error (a failed run), in full.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Length of the recording when written (a status is trusted for a
    /// file of that length only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file_len: Option<u64>,
    /// Host and process of the runner.
    #[serde(default)]
    pub host: String,
    /// Process id.
    #[serde(default)]
    pub pid: u32,
    /// When (seconds since the epoch).
    #[serde(default)]
    pub time: u64,
    /// Attempts so far (runs of `run-point` that did work on the point).
    #[serde(default)]
    pub attempts: u64,
    /// Wall time spent recording, over all attempts [s].
    #[serde(default)]
    pub wall_seconds: f64,
}

/// Where a point stands, as `study status` reports it.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "snake_case")]
pub enum PointState {
    /// Nothing has run.
    NotStarted,
    /// A runner holds the point's lock.
    Running {
        /// The last step it reported.
        step: u64,
    },
    /// Stopped early, resumable from `step`.
    Stopped {
        /// The resume point.
        step: u64,
        /// Why, if known.
        reason: Option<String>,
    },
    /// The last attempt failed.
    Failed {
        /// Where, if known.
        step: Option<u64>,
        /// The error's first line.
        error: String,
    },
    /// The recording is damaged (`run-point` recovers or restarts it).
    Corrupt {
        /// The damage.
        error: String,
    },
    /// Recorded, not analysed yet, or its analysis is out of date or
    /// unreadable (`note` says which; `run-point` redoes it from the
    /// recording).
    Recorded {
        /// Why the analysis there is not used, if there is one.
        #[serde(skip_serializing_if = "Option::is_none")]
        note: Option<String>,
    },
    /// The point's files disagree with each other or with the study (its
    /// `config.toml` is not what its state point and the study make, or a
    /// file is a symbolic link): nothing of it is used until repaired.
    Inconsistent {
        /// What disagrees, and how to repair it.
        error: String,
    },
    /// Recorded and analysed, from the inputs the study now asks for.
    Complete,
}

/// The kind of a [`PointState`], without its details: what a caller counts
/// and branches on (rather than on the words of a table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum StateKind {
    /// Recorded and analysed.
    Complete,
    /// Recorded, not (or no longer) analysed.
    Recorded,
    /// A runner holds the point's lock.
    Running,
    /// Stopped early, resumable.
    Stopped,
    /// The last attempt failed.
    Failed,
    /// The recording is damaged.
    Corrupt,
    /// The point's files disagree.
    Inconsistent,
    /// Nothing has run.
    NotStarted,
}

impl StateKind {
    /// Every kind, in the order of `study status`'s totals.
    pub const ALL: [StateKind; 8] = [
        StateKind::Complete,
        StateKind::Recorded,
        StateKind::Running,
        StateKind::Stopped,
        StateKind::Failed,
        StateKind::Corrupt,
        StateKind::Inconsistent,
        StateKind::NotStarted,
    ];

    /// A short word for tables: complete, running, stopped, ...
    pub fn word(self) -> &'static str {
        match self {
            StateKind::NotStarted => "not started",
            StateKind::Running => "running",
            StateKind::Stopped => "stopped",
            StateKind::Failed => "failed",
            StateKind::Corrupt => "corrupt",
            StateKind::Recorded => "recorded",
            StateKind::Inconsistent => "inconsistent",
            StateKind::Complete => "complete",
        }
    }
}

impl PointState {
    /// Its kind.
    pub fn kind(&self) -> StateKind {
        match self {
            PointState::NotStarted => StateKind::NotStarted,
            PointState::Running { .. } => StateKind::Running,
            PointState::Stopped { .. } => StateKind::Stopped,
            PointState::Failed { .. } => StateKind::Failed,
            PointState::Corrupt { .. } => StateKind::Corrupt,
            PointState::Recorded { .. } => StateKind::Recorded,
            PointState::Inconsistent { .. } => StateKind::Inconsistent,
            PointState::Complete => StateKind::Complete,
        }
    }

    /// A short word for tables: complete, running, stopped, ...
    pub fn word(&self) -> &'static str {
        self.kind().word()
    }

    /// Steps done (what is kept and will not be run again).
    pub fn steps_done(&self, target: u64) -> u64 {
        match self {
            PointState::Running { step } | PointState::Stopped { step, .. } => *step,
            PointState::Failed { step, .. } => step.unwrap_or(0),
            PointState::Recorded { .. } | PointState::Complete => target,
            _ => 0,
        }
    }
}

/// One point's status.
#[derive(Clone, Debug, Serialize)]
pub struct PointStatus {
    /// Job id.
    pub id: String,
    /// State-point label.
    pub label: String,
    /// Where it stands.
    #[serde(flatten)]
    pub state: PointState,
    /// Steps to run.
    pub target: u64,
    /// Particle-steps left.
    pub particle_steps_left: f64,
    /// Core-seconds left at the rate.
    pub core_seconds_left: f64,
}

/// Writes a workspace file whole or not at all, by the one output protocol
/// ([`crate::output::write_file`]: beside it as `<name>.partial` under a
/// lock, synced, renamed into place; a link or anything but a regular file
/// at either name is refused, never replaced or written through).
pub(crate) fn write_file(path: &Path, text: &str) -> Result<(), StudyError> {
    crate::output::write_file(path, text.as_bytes())?;
    Ok(())
}

fn read(path: &Path) -> Result<String, StudyError> {
    std::fs::read_to_string(path).map_err(|e| StudyError::io(path, e))
}

impl Workspace {
    /// Opens the workspace at `root` (made by [`super::init`]).
    pub fn open(root: &Path) -> Result<Workspace, StudyError> {
        let sf = root.join(STUDY_FILE);
        if !root.join(".signac").join("config").is_file() || !sf.is_file() {
            return Err(StudyError::NotAWorkspace {
                path: root.to_path_buf(),
                why: format!("no .signac/config or no {STUDY_FILE}"),
            });
        }
        let study = StudyFile::read(&sf)?;
        Ok(Workspace {
            root: root.to_path_buf(),
            study,
        })
    }

    /// The workspace of a point directory (`ROOT/workspace/<id>`) and the point.
    pub fn of_point(dir: &Path) -> Result<(Workspace, PointDir), StudyError> {
        // A point directory that is a link would put its files elsewhere.
        if is_link(dir) {
            return Err(StudyError::Link {
                path: dir.to_path_buf(),
            });
        }
        let dir = std::fs::canonicalize(dir).map_err(|e| StudyError::io(dir, e))?;
        let not = |why: &str| StudyError::NotAPoint {
            path: dir.clone(),
            why: why.to_string(),
        };
        let ws_dir = dir.parent().ok_or_else(|| not("it has no parent"))?;
        if ws_dir.file_name().and_then(|n| n.to_str()) != Some(WORKSPACE_DIR) {
            return Err(not(&format!(
                "it is not inside a `{WORKSPACE_DIR}` directory"
            )));
        }
        let root = ws_dir.parent().ok_or_else(|| not("no workspace root"))?;
        let ws = Workspace::open(root)?;
        let p = ws.point_dir(&dir)?;
        Ok((ws, p))
    }

    /// The directory of the points.
    pub fn points_dir(&self) -> PathBuf {
        self.root.join(WORKSPACE_DIR)
    }

    /// Loads the point in `dir`, checking that its directory is named by
    /// its state point's id.
    pub fn point_dir(&self, dir: &Path) -> Result<PointDir, StudyError> {
        let not = |why: String| StudyError::NotAPoint {
            path: dir.to_path_buf(),
            why,
        };
        let sp_text = read(&dir.join(STATEPOINT_FILE))?;
        let sp =
            StatePoint::from_json(&sp_text).map_err(|e| not(format!("{STATEPOINT_FILE}: {e}")))?;
        let id = sp.id();
        let name = dir.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if id != name {
            return Err(not(format!(
                "its state point's id is {id}, the directory is named {name}"
            )));
        }
        let cfg_text = read(&dir.join(CONFIG_FILE))?;
        let cfg = RunConfig::from_toml_with(&cfg_text, &[])
            .map_err(|e| not(format!("{CONFIG_FILE}: {e}")))?;
        let (target, steady_from) = self.study.lengths(&cfg);
        let mut problems: Vec<String> = POINT_FILES
            .iter()
            .filter(|n| is_link(&dir.join(n)))
            .map(|n| {
                format!(
                    "{n} is a symbolic link{}: a point's files must be regular files in its directory (replace the link by the file)",
                    std::fs::read_link(dir.join(n))
                        .map(|t| format!(" (to {})", t.display()))
                        .unwrap_or_default()
                )
            })
            .collect();
        if is_link(dir) {
            problems.push(
                "the point's directory is a symbolic link: its files would be written outside the workspace (replace the link by the directory)"
                    .into(),
            );
        }
        // What the study and the state point make of this point.
        match self.study.point_of(&self.root, &sp, Some(&cfg_text)) {
            Ok(want) => {
                let (have, want_v) = (
                    toml::Value::try_from(&cfg).expect("config to toml"),
                    toml::Value::try_from(&want.cfg).expect("config to toml"),
                );
                problems.extend(crate::config::toml_diff(&have, &want_v, &|key, x, y| {
                    let word = |v: Option<&toml::Value>| {
                        v.map_or("nothing".to_string(), |v| v.to_string())
                    };
                    format!(
                        "{CONFIG_FILE} has {key} = {}, but the study and the state point ({}) make it {}",
                        word(x),
                        sp.label_in(&self.study.axis_keys()),
                        word(y)
                    )
                }));
            }
            Err(e) => problems.push(format!(
                "the study cannot make this point's configuration from its state point: {e}"
            )),
        }
        let point = Point {
            statepoint: sp,
            id,
            cfg,
            target,
            steady_from,
        };
        let analysis_key = serde_json::json!({
            "analysis": serde_json::to_value(&self.study.analysis).expect("analysis spec to json"),
            "from_step": steady_from,
            "config_hash": point.cfg.hash_hex(),
            "target_steps": target,
        });
        Ok(PointDir {
            dir: dir.to_path_buf(),
            point,
            keys: self.study.axis_keys(),
            problems,
            analysis_key,
        })
    }

    /// Every point directory of the workspace, sorted by state point.
    pub fn points(&self) -> Result<Vec<PointDir>, StudyError> {
        let pd = self.points_dir();
        let mut out = Vec::new();
        for e in std::fs::read_dir(&pd).map_err(|e| StudyError::io(&pd, e))? {
            let e = e.map_err(|e| StudyError::io(&pd, e))?;
            if e.path().is_dir() {
                out.push(self.point_dir(&e.path())?);
            }
        }
        let keys = self.study.axis_keys();
        out.sort_by(|a, b| {
            let ka: Vec<String> = keys
                .iter()
                .map(|k| sort_key(a.point.statepoint.get(k)))
                .collect();
            let kb: Vec<String> = keys
                .iter()
                .map(|k| sort_key(b.point.statepoint.get(k)))
                .collect();
            ka.cmp(&kb).then(a.point.id.cmp(&b.point.id))
        });
        Ok(out)
    }

    /// Lays out (or updates) the workspace of `study` at `root`: the signac
    /// project, one directory per point, the study file and row's
    /// workflow. Refuses a workspace made from another study unless
    /// `force`; with `force`, the products of a point whose configuration
    /// changed are moved into `superseded-N/` inside its directory (nothing
    /// is deleted).
    pub fn lay_out(
        study_path: &Path,
        root: &Path,
        force: bool,
    ) -> Result<(Workspace, InitReport, Vec<PointDir>), StudyError> {
        let text = read(study_path)?;
        let study = StudyFile::parse(&text).map_err(|e| e.in_file(study_path))?;
        let dir = study_path.parent().unwrap_or(Path::new("."));
        let points = study.points(dir).map_err(|e| e.in_file(study_path))?;
        let mut report = InitReport::default();
        let sf = root.join(STUDY_FILE);
        let existing = if sf.is_file() {
            Some(Workspace::open(root)?)
        } else {
            if root.is_dir()
                && std::fs::read_dir(root)
                    .map_err(|e| StudyError::io(root, e))?
                    .next()
                    .is_some()
                && !force
            {
                return Err(StudyError::NotAWorkspace {
                    path: root.to_path_buf(),
                    why: "the directory is not empty; choose a new one, or pass --force to lay the workspace out in it".into(),
                });
            }
            None
        };
        let ws = Workspace {
            root: root.to_path_buf(),
            study: study.clone(),
        };
        // What differs from the workspace as it is.
        let mut differences = Vec::new();
        let mut old_points = Vec::new();
        if let Some(old) = &existing {
            let a = toml::Value::try_from(&old.study).expect("study to toml");
            let b = toml::Value::try_from(&study).expect("study to toml");
            let (mut a, mut b) = (a, b);
            // Points are compared one by one below, not as axis tables.
            for v in [&mut a, &mut b] {
                if let toml::Value::Table(t) = v {
                    t.remove("axes");
                }
            }
            differences.extend(crate::config::toml_diff(&a, &b, &|key, x, y| {
                let word =
                    |v: Option<&toml::Value>| v.map_or("absent".to_string(), |v| v.to_string());
                format!("{key}: was {}, now {}", word(x), word(y))
            }));
            old_points = old.points()?;
            for op in &old_points {
                match points.iter().find(|p| p.id == op.point.id) {
                    None => {
                        report.extra.push(op.point.id.clone());
                        differences.push(format!(
                            "point {} ({}) is not in the new study (it would be kept)",
                            op.point.id,
                            op.label()
                        ))
                    }
                    Some(p) => {
                        for d in op.point.cfg.diff(&p.cfg) {
                            differences.push(format!("point {}: {d}", op.label()));
                        }
                        if op.point.target != p.target {
                            differences.push(format!(
                                "point {}: run length was {} steps, now {}",
                                op.label(),
                                op.point.target,
                                p.target
                            ));
                        }
                    }
                }
            }
            for p in &points {
                if !old_points.iter().any(|o| o.point.id == p.id) {
                    differences.push(format!(
                        "new point {} ({})",
                        p.id,
                        p.statepoint.label_in(&study.axis_keys())
                    ));
                }
            }
            if !differences.is_empty() && !force {
                return Err(StudyError::OtherStudy {
                    dir: root.to_path_buf(),
                    differences,
                });
            }
        }
        // The points whose products are moved aside are locked first, all of
        // them, so that no runner writes one while it is moved (and none
        // starts on one until its new configuration is there); if a runner
        // holds one, nothing is changed.
        let mut locks = Vec::new();
        let mut busy = Vec::new();
        for o in &old_points {
            if let Some(p) = points.iter().find(|p| p.id == o.point.id) {
                if o.point.cfg != p.cfg || o.point.target != p.target {
                    match try_lock_point(o)? {
                        Some(l) => locks.push(l),
                        None => busy.push(format!("{} ({})", o.point.id, o.label())),
                    }
                }
            }
        }
        if !busy.is_empty() {
            return Err(StudyError::Busy {
                what: format!(
                    "{}: not changed: {} point(s) whose configuration changes are being run (a runner holds their lock); their products cannot be moved aside while they are written. Stop or wait for the runner, then run `chanmix study init --force` again",
                    root.display(),
                    busy.len()
                ),
                points: busy,
            });
        }
        let pd = ws.points_dir();
        std::fs::create_dir_all(root.join(".signac")).map_err(|e| StudyError::io(root, e))?;
        std::fs::create_dir_all(&pd).map_err(|e| StudyError::io(&pd, e))?;
        let signac_cfg = root.join(".signac").join("config");
        if !signac_cfg.is_file() {
            write_file(&signac_cfg, "schema_version = 2\n")?;
        }
        for p in &points {
            let d = pd.join(&p.id);
            let cfg_text = p.cfg.to_toml();
            let old = old_points.iter().find(|o| o.point.id == p.id);
            match old {
                Some(o) if o.point.cfg == p.cfg && o.point.target == p.target => {
                    report.unchanged += 1;
                    continue;
                }
                Some(o) => {
                    supersede(o)?;
                    report.changed.push(o.label());
                }
                None => report.created += 1,
            }
            std::fs::create_dir_all(&d).map_err(|e| StudyError::io(&d, e))?;
            write_file(&d.join(STATEPOINT_FILE), &p.statepoint.to_json())?;
            write_file(&d.join(CONFIG_FILE), &cfg_text)?;
        }
        write_file(&sf, &text)?;
        drop(locks);
        let pdirs = ws.points()?;
        // Analyses of other inputs are moved aside now, so that nothing
        // (row's `analyze` action judges by the file's presence, the report
        // by its content) takes them for the study's; a point a runner holds
        // is left to it (its own analysis is keyed by what it used).
        if existing.is_some() {
            for d in &pdirs {
                if let AnalysisCheck::Stale(why) = check_analysis(d) {
                    if let Some(_lock) = try_lock_point(d)? {
                        let aside = set_aside_as(&d.file(ANALYSIS_FILE), "old")?;
                        log(
                            d,
                            &format!("{why} (`study init --force`); moved to {}", aside.display()),
                        );
                        report.reanalyse.push(d.label());
                    }
                }
            }
        }
        let current: Vec<PointDir> = pdirs
            .into_iter()
            .filter(|d| points.iter().any(|p| p.id == d.point.id))
            .collect();
        Ok((ws, report, current))
    }

    /// The status of every point, read from the workspace (the locks, the
    /// recordings, `status.json`), with the cost left at `rate`.
    pub fn status(&self, rate: &Rate) -> Result<Vec<PointStatus>, StudyError> {
        Ok(self
            .points()?
            .iter()
            .map(|p| {
                let state = point_state(p);
                let done = state.steps_done(p.point.target);
                let left = match state {
                    PointState::Complete | PointState::Recorded { .. } => 0.0,
                    _ => p.point.particle_steps_between(done, p.point.target),
                };
                PointStatus {
                    id: p.point.id.clone(),
                    label: p.label(),
                    state,
                    target: p.point.target,
                    particle_steps_left: left,
                    core_seconds_left: left
                        / (rate.of(p.point.cfg.dim()) * p.point.cfg.integrator_speedup()),
                }
            })
            .collect())
    }
}

/// A sortable text of a state-point value (numbers by value).
fn sort_key(v: Option<&super::statepoint::Value>) -> String {
    use super::statepoint::Value;
    match v {
        Some(Value::Int(i)) => format!("n{:+030.10e}", *i as f64),
        Some(Value::Float(f)) => format!("n{:+030.10e}", f),
        Some(v) => format!("s{}", v.display()),
        None => String::new(),
    }
    .replace("e-", "e!")
}

/// Moves a point's products (recording, partial, analysis, status) into
/// `superseded-N/` inside its directory.
fn supersede(p: &PointDir) -> Result<(), StudyError> {
    let names = [
        RUN_FILE.to_string(),
        format!("{RUN_FILE}.partial"),
        ANALYSIS_FILE.to_string(),
        STATUS_FILE.to_string(),
    ];
    let present: Vec<&String> = names.iter().filter(|n| p.file(n).exists()).collect();
    if present.is_empty() {
        return Ok(());
    }
    let mut k = 1;
    let dest = loop {
        let d = p.dir.join(format!("superseded-{k}"));
        if !d.exists() {
            break d;
        }
        k += 1;
    };
    std::fs::create_dir(&dest).map_err(|e| StudyError::io(&dest, e))?;
    for n in present {
        std::fs::rename(p.file(n), dest.join(n)).map_err(|e| StudyError::io(p.file(n), e))?;
    }
    // The old configuration goes with its products.
    std::fs::copy(p.file(CONFIG_FILE), dest.join(CONFIG_FILE))
        .map_err(|e| StudyError::io(p.file(CONFIG_FILE), e))?;
    log(
        p,
        &format!(
            "configuration changed by `study init --force`: products moved into {}",
            dest.display()
        ),
    );
    Ok(())
}

/// The last status a runner wrote, if any.
pub fn read_status(p: &PointDir) -> Option<StatusRecord> {
    serde_json::from_str(&std::fs::read_to_string(p.file(STATUS_FILE)).ok()?).ok()
}

/// Writes a point's status.
pub fn write_status(p: &PointDir, s: &StatusRecord) -> Result<(), StudyError> {
    write_file(
        &p.file(STATUS_FILE),
        &serde_json::to_string_pretty(s).expect("status serialises"),
    )
}

/// Appends one line to a point's log (best effort: a log that cannot be
/// written must not stop a run).
/// The log is never opened through a link ([`open_nofollow`]).
pub fn log(p: &PointDir, line: &str) {
    if let Ok(mut f) = open_nofollow(
        &p.file(LOG_FILE),
        std::fs::OpenOptions::new().create(true).append(true),
    ) {
        let _ = writeln!(
            f,
            "{} [{} pid {}] {line}",
            utc_now(),
            host(),
            std::process::id()
        );
    }
}

/// Moves a file aside as `NAME.TAG-K`, the first K free (nothing is
/// deleted or replaced, a dangling link included).
pub(crate) fn set_aside_as(path: &Path, tag: &str) -> Result<PathBuf, StudyError> {
    let mut k = 1;
    loop {
        let mut s = path.as_os_str().to_owned();
        s.push(format!(".{tag}-{k}"));
        let dest = PathBuf::from(s);
        if std::fs::symlink_metadata(&dest).is_err() {
            std::fs::rename(path, &dest).map_err(|e| StudyError::io(path, e))?;
            return Ok(dest);
        }
        k += 1;
    }
}

/// Opens the point's log for appending (the output of `study run`'s
/// child), never through a link ([`open_nofollow`]).
pub fn open_point_log(p: &PointDir) -> Result<File, StudyError> {
    open_nofollow(
        &p.file(LOG_FILE),
        std::fs::OpenOptions::new().create(true).append(true),
    )
}

/// This machine's host name.
pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// Seconds since the epoch.
pub fn now_secs() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// The time now in UTC, ISO 8601 (`2026-12-15T21:30:00Z`).
pub fn utc_now() -> String {
    let t = now_secs();
    let (days, rem) = ((t / 86400) as i64, t % 86400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Whether another process holds the point's lock. The probe's own shared
/// lock is released explicitly (see [`PointLock`]), so that it never
/// outlives the probe in a process forked meanwhile; the lock file is not
/// followed through a link.
pub fn is_locked(p: &PointDir) -> bool {
    match open_nofollow(&p.file(LOCK_FILE), std::fs::OpenOptions::new().read(true)) {
        Ok(f) => match f.try_lock_shared() {
            Ok(()) => {
                let _ = f.unlock();
                false
            }
            Err(std::fs::TryLockError::WouldBlock) => true,
            Err(std::fs::TryLockError::Error(_)) => false,
        },
        Err(_) => false,
    }
}

/// What an analysis of the point's recording, as it is now, is computed
/// from: [`PointDir::analysis_key`] and the recording's length (a run is
/// deterministic, so a recording of the same configuration and length is
/// the same recording, byte for byte; a different one has another length
/// or another configuration).
pub fn analysis_inputs(p: &PointDir) -> serde_json::Value {
    let mut k = p.analysis_key.clone();
    k["recording_bytes"] = std::fs::symlink_metadata(p.file(RUN_FILE))
        .map(|m| m.len())
        .ok()
        .into();
    k
}

/// The text of a point's analysis: `analysis.json`, or where it is absent
/// the compressed `analysis.json.zst` of a results-only point; `Ok(None)`
/// when there is neither.
pub fn analysis_text(p: &PointDir) -> Result<Option<String>, String> {
    let plain = p.file(ANALYSIS_FILE);
    if std::fs::symlink_metadata(&plain).is_ok() {
        return std::fs::read_to_string(&plain)
            .map(Some)
            .map_err(|e| format!("{ANALYSIS_FILE} cannot be read: {e}"));
    }
    let zst = p.file(ANALYSIS_ZST_FILE);
    if std::fs::symlink_metadata(&zst).is_err() {
        return Ok(None);
    }
    let bytes =
        std::fs::read(&zst).map_err(|e| format!("{ANALYSIS_ZST_FILE} cannot be read: {e}"))?;
    let raw = zstd::stream::decode_all(&bytes[..])
        .map_err(|e| format!("{ANALYSIS_ZST_FILE} cannot be decompressed: {e}"))?;
    String::from_utf8(raw)
        .map(Some)
        .map_err(|e| format!("{ANALYSIS_ZST_FILE} is not text: {e}"))
}

/// Whether a point holds its results only: no recording (complete or
/// partial), a status that says complete, and an analysis. `study
/// results` makes such points; the report reads them as complete.
pub fn results_only(p: &PointDir) -> bool {
    !p.file(RUN_FILE).exists()
        && !p.file(&format!("{RUN_FILE}.partial")).exists()
        && read_status(p).is_some_and(|r| r.state == "complete")
        && (p.file(ANALYSIS_FILE).exists() || p.file(ANALYSIS_ZST_FILE).exists())
}

/// Whether a point's `analysis.json` can be used.
#[derive(Clone, Debug, PartialEq)]
pub enum AnalysisCheck {
    /// There, readable, and computed from [`analysis_inputs`].
    Current,
    /// Not there.
    Missing,
    /// There but unreadable, or not saying what it was computed from (why).
    Unusable(String),
    /// Computed from other inputs than the study asks for now (which).
    Stale(String),
}

/// Checks the point's `analysis.json`: it must parse as a chanmix analysis
/// and carry, under [`INPUTS_KEY`], the inputs the study asks for now
/// (otherwise the report would show an analysis of another geometry, start
/// or recording beside the study file).
pub fn check_analysis(p: &PointDir) -> AnalysisCheck {
    let text = match analysis_text(p) {
        Ok(Some(t)) => t,
        Ok(None) => return AnalysisCheck::Missing,
        Err(e) => return AnalysisCheck::Unusable(e),
    };
    let v: serde_json::Value = match serde_json::from_str(&text) {
        Ok(v) => v,
        Err(e) => {
            return AnalysisCheck::Unusable(format!(
                "{ANALYSIS_FILE} cannot be used: {e} (truncated or damaged)"
            ))
        }
    };
    if let Err(e) = serde_json::from_value::<crate::analysis::Report>(v.clone()) {
        return AnalysisCheck::Unusable(format!(
            "{ANALYSIS_FILE} cannot be used: {e} (not an analysis of this chanmix)"
        ));
    }
    let Some(had) = v.get(INPUTS_KEY) else {
        return AnalysisCheck::Unusable(format!(
            "{ANALYSIS_FILE} does not say what it was computed from (made by an older chanmix)"
        ));
    };
    let mut want = analysis_inputs(p);
    if results_only(p) {
        // The recording is gone: its length cannot be checked, the rest can.
        want["recording_bytes"] = had.get("recording_bytes").cloned().unwrap_or_default();
    }
    if *had == want {
        return AnalysisCheck::Current;
    }
    let get = |v: &serde_json::Value, k: &str| v.get(k).cloned().unwrap_or_default();
    let mut why = Vec::new();
    let (ha, wa) = (get(had, "analysis"), get(&want, "analysis"));
    if ha != wa {
        let mut keys: Vec<String> = [&ha, &wa]
            .iter()
            .filter_map(|v| v.as_object())
            .flat_map(|m| m.keys().cloned())
            .collect();
        keys.sort();
        keys.dedup();
        for k in keys {
            let (x, y) = (get(&ha, &k), get(&wa, &k));
            if x != y {
                let word = |v: &serde_json::Value| {
                    if v.is_null() {
                        "unset".to_string()
                    } else {
                        v.to_string()
                    }
                };
                why.push(format!(
                    "made with [analysis] {k} = {}, the study now has {}",
                    word(&x),
                    word(&y)
                ));
            }
        }
    }
    let (hf, wf) = (get(had, "from_step"), get(&want, "from_step"));
    if hf != wf {
        why.push(format!(
            "made from step {hf}, the study now starts the analysis at step {wf} (run.steady_after)"
        ));
    }
    for (k, what) in [
        ("config_hash", "another configuration"),
        ("target_steps", "another run length"),
        ("recording_bytes", "another recording (of another length)"),
    ] {
        if get(had, k) != get(&want, k) {
            why.push(format!(
                "made from {what}: {k} was {}, now {}",
                get(had, k),
                get(&want, k)
            ));
        }
    }
    if why.is_empty() {
        why.push("made from other inputs".into());
    }
    AnalysisCheck::Stale(format!(
        "{ANALYSIS_FILE} is out of date: {}",
        why.join("; ")
    ))
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or("").to_string()
}

/// Where a point stands, from its files.
pub fn point_state(p: &PointDir) -> PointState {
    if is_locked(p) {
        return PointState::Running {
            step: read_status(p).as_ref().map_or(0, |r| r.step),
        };
    }
    state_of_files(p)
}

/// Where a point stands from its files alone, whoever holds its lock: what
/// the holder of the lock reads (to [`point_state`] the holder's own lock
/// says running).
pub fn state_of_files(p: &PointDir) -> PointState {
    let rec = read_status(p);
    if !p.problems.is_empty() {
        return PointState::Inconsistent {
            error: p.problems.join("; "),
        };
    }
    let failed = rec.as_ref().filter(|r| r.state == "failed");
    let run = p.file(RUN_FILE);
    if run.exists() {
        match crate::record::scan(&run) {
            Ok(s) if s.complete => {}
            Ok(s) => {
                return PointState::Corrupt {
                    error: s.error.unwrap_or_else(|| s.missing.join("; ")),
                }
            }
            Err(e) => {
                return PointState::Corrupt {
                    error: first_line(&e.to_string()),
                }
            }
        }
        if let Some(f) = failed {
            return PointState::Failed {
                step: Some(f.step),
                error: first_line(f.error.as_deref().unwrap_or("")),
            };
        }
        return match check_analysis(p) {
            AnalysisCheck::Current => PointState::Complete,
            AnalysisCheck::Missing => PointState::Recorded { note: None },
            AnalysisCheck::Unusable(why) | AnalysisCheck::Stale(why) => {
                PointState::Recorded { note: Some(why) }
            }
        };
    }
    if results_only(p) && failed.is_none() {
        return match check_analysis(p) {
            AnalysisCheck::Current => PointState::Complete,
            AnalysisCheck::Missing => PointState::NotStarted,
            AnalysisCheck::Unusable(why) | AnalysisCheck::Stale(why) => PointState::Inconsistent {
                error: format!("results only (no recording), and {why}"),
            },
        };
    }
    let partial = p.file(&format!("{RUN_FILE}.partial"));
    if partial.exists() {
        let len = std::fs::metadata(&partial).map(|m| m.len()).ok();
        if let Some(f) = failed {
            return PointState::Failed {
                step: Some(f.step),
                error: first_line(f.error.as_deref().unwrap_or("")),
            };
        }
        // A status written for this very file is trusted; else read the file.
        if let Some(r) = rec
            .as_ref()
            .filter(|r| r.state == "stopped" && r.file_len == len)
        {
            return PointState::Stopped {
                step: r.step,
                reason: r.reason.clone(),
            };
        }
        return match crate::record::scan(&partial) {
            Ok(s) => match s.last_resume_point() {
                Some(step) => PointState::Stopped {
                    step,
                    reason: s.stopped.map(|sp| sp.reason).or_else(|| {
                        Some(if s.truncated {
                            "interrupted (truncated; resumes from its last checkpoint)".into()
                        } else {
                            "interrupted".into()
                        })
                    }),
                },
                None => PointState::Corrupt {
                    error: "no checkpoint to resume from".into(),
                },
            },
            Err(e) if e.is_truncation() => PointState::Stopped {
                step: 0,
                reason: Some("interrupted before its first checkpoint".into()),
            },
            Err(e) => PointState::Corrupt {
                error: first_line(&e.to_string()),
            },
        };
    }
    match failed {
        Some(f) => PointState::Failed {
            step: None,
            error: first_line(f.error.as_deref().unwrap_or("")),
        },
        None => PointState::NotStarted,
    }
}
