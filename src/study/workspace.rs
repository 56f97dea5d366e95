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
use super::StudyError;
use crate::config::RunConfig;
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
    /// Recorded, not analysed yet.
    Recorded,
    /// Recorded and analysed.
    Complete,
}

impl PointState {
    /// A short word for tables: complete, running, stopped, ...
    pub fn word(&self) -> &'static str {
        match self {
            PointState::NotStarted => "not started",
            PointState::Running { .. } => "running",
            PointState::Stopped { .. } => "stopped",
            PointState::Failed { .. } => "failed",
            PointState::Corrupt { .. } => "corrupt",
            PointState::Recorded => "recorded",
            PointState::Complete => "complete",
        }
    }

    /// Steps done (what is kept and will not be run again).
    pub fn steps_done(&self, target: u64) -> u64 {
        match self {
            PointState::Running { step } | PointState::Stopped { step, .. } => *step,
            PointState::Failed { step, .. } => step.unwrap_or(0),
            PointState::Recorded | PointState::Complete => target,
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

fn write_atomic(path: &Path, text: &str) -> Result<(), StudyError> {
    let tmp = {
        let mut s = path.as_os_str().to_owned();
        s.push(".tmp");
        PathBuf::from(s)
    };
    let mut f = File::create(&tmp).map_err(|e| StudyError::io(&tmp, e))?;
    f.write_all(text.as_bytes())
        .and_then(|_| f.sync_all())
        .map_err(|e| StudyError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| StudyError::io(path, e))
}

pub(crate) fn write_file(path: &Path, text: &str) -> Result<(), StudyError> {
    write_atomic(path, text)
}

fn read(path: &Path) -> Result<String, StudyError> {
    std::fs::read_to_string(path).map_err(|e| StudyError::io(path, e))
}

impl Workspace {
    /// Opens the workspace at `root` (made by [`Workspace::init`]).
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
        Ok(PointDir {
            dir: dir.to_path_buf(),
            point: Point {
                statepoint: sp,
                id,
                cfg,
                target,
                steady_from,
            },
            keys: self.study.axis_keys(),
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
    pub fn init(
        study_path: &Path,
        root: &Path,
        force: bool,
        rate: &Rate,
    ) -> Result<(Workspace, InitReport), StudyError> {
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
        let pd = ws.points_dir();
        std::fs::create_dir_all(root.join(".signac")).map_err(|e| StudyError::io(root, e))?;
        std::fs::create_dir_all(&pd).map_err(|e| StudyError::io(&pd, e))?;
        let signac_cfg = root.join(".signac").join("config");
        if !signac_cfg.is_file() {
            write_atomic(&signac_cfg, "schema_version = 2\n")?;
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
            write_atomic(&d.join(STATEPOINT_FILE), &p.statepoint.to_json())?;
            write_atomic(&d.join(CONFIG_FILE), &cfg_text)?;
        }
        write_atomic(&sf, &text)?;
        let pdirs = ws.points()?;
        let current: Vec<&PointDir> = pdirs
            .iter()
            .filter(|d| points.iter().any(|p| p.id == d.point.id))
            .collect();
        super::workflow::write(&ws, &current, rate)?;
        Ok((ws, report))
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
                    PointState::Complete | PointState::Recorded => 0.0,
                    _ => p.point.particle_steps_between(done, p.point.target),
                };
                PointStatus {
                    id: p.point.id.clone(),
                    label: p.label(),
                    state,
                    target: p.point.target,
                    particle_steps_left: left,
                    core_seconds_left: left / rate.of(p.point.cfg.dim()),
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
    write_atomic(
        &p.file(STATUS_FILE),
        &serde_json::to_string_pretty(s).expect("status serialises"),
    )
}

/// Appends one line to a point's log (best effort: a log that cannot be
/// written must not stop a run).
pub fn log(p: &PointDir, line: &str) {
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(p.file(LOG_FILE))
    {
        let _ = writeln!(
            f,
            "{} [{} pid {}] {line}",
            utc_now(),
            host(),
            std::process::id()
        );
    }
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

/// Whether another process holds the point's lock.
pub fn is_locked(p: &PointDir) -> bool {
    match File::open(p.file(LOCK_FILE)) {
        Ok(f) => matches!(f.try_lock_shared(), Err(std::fs::TryLockError::WouldBlock)),
        Err(_) => false,
    }
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or("").to_string()
}

/// Where a point stands, from its files.
pub fn point_state(p: &PointDir) -> PointState {
    let rec = read_status(p);
    if is_locked(p) {
        return PointState::Running {
            step: rec.as_ref().map_or(0, |r| r.step),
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
        return if p.file(ANALYSIS_FILE).exists() {
            PointState::Complete
        } else {
            PointState::Recorded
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
