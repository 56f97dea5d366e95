//! A recording's identity, checked before anything else is read.
//!
//! The `chanmix.run` metadata repeats what the `config.toml` attachment
//! implies (seed, dimension, dt, config hash, derived parameters, cadences)
//! so that tools can show it without parsing TOML, and every checkpoint
//! carries the config hash. Nothing protects these copies from an edit, so
//! every command that reads a recording checks that they agree; a
//! disagreement is an error that names each field.

use super::check::Expect;
use super::reader::{Event, Reader};
use super::wire::FORMAT_VERSION;
use super::writer::RunMeta;
use crate::config::RunConfig;
use crate::error::ConfigError;
use crate::error::ReadError;
use crate::error::{Error, MessageError, MissingEra};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// The most steps a run may have: 10^12 DEM steps is 10^5 s of simulated
/// time at dt = 1e-7 s, some 10^4 transits of the paper's slowest point, and
/// beyond any machine's patience at 10^7 particle-steps per second.
pub const MAX_STEPS: u64 = 1_000_000_000_000;

/// Metadata keys that a forced resume with a changed configuration adds:
/// checkpoints up to `forced_from_step` carry `forced_from_config_hash`.
/// They name the latest such resume; [`FORCED_HISTORY`] names them all.
pub const FORCED_FROM_STEP: &str = "forced_from_step";
/// See [`FORCED_FROM_STEP`].
pub const FORCED_FROM_CONFIG_HASH: &str = "forced_from_config_hash";
/// Metadata key of every forced resume with a changed configuration, as a
/// JSON list of [`EraMeta`] in step order. A recording forced more than once
/// (or extended after it was forced) has steps of several configurations,
/// and each must be known to read, resume and re-simulate the steps it made.
/// Recordings of chanmix before it kept only the latest force, in
/// [`FORCED_FROM_STEP`] and [`FORCED_FROM_CONFIG_HASH`].
pub const FORCED_HISTORY: &str = "forced_history";

/// The attachment that holds the configuration of the steps up to
/// `until_step` (before a forced resume there): what re-simulating them needs.
pub fn era_config_name(until_step: u64) -> String {
    format!("config.until-step-{until_step}.toml")
}

/// Whether an attachment name is one of [`era_config_name`]'s.
pub fn is_era_config(name: &str) -> bool {
    name.starts_with("config.until-step-") && name.ends_with(".toml")
}

/// One entry of [`FORCED_HISTORY`]: the steps up to `until_step` (and after
/// the previous entry's) were made with the configuration of this hash.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct EraMeta {
    /// The forced resume's step (its checkpoint or stop point).
    pub until_step: u64,
    /// The hash of the configuration before it.
    pub config_hash: String,
}

/// An era: the steps of a recording made with one earlier configuration,
/// those up to `until_step` and after the previous era's (see
/// [`FORCED_HISTORY`]). A recording's configuration history is its eras,
/// in the code's every name (`eras`, `eras_for`, `eras_until`,
/// `eras_meta`, `era_config_name`); the formats keep their own words (the
/// metadata key `forced_history`, the attachments
/// `config.until-step-N.toml`, `info --json`'s `earlier_configs`).
#[derive(Clone, Debug)]
pub struct Era {
    /// See [`EraMeta`].
    pub until_step: u64,
    /// See [`EraMeta`].
    pub config_hash: String,
    /// The configuration, from its attachment; `None` in a recording made by
    /// a chanmix that did not keep it (its steps cannot be re-simulated).
    pub config: Option<(String, Arc<RunConfig>)>,
}

/// The checked identity of a recording.
#[derive(Clone, Debug)]
pub struct Identity {
    /// The `chanmix.run` metadata.
    pub meta: BTreeMap<String, String>,
    /// The configuration TOML.
    pub config_toml: String,
    /// The configuration, parsed and validated.
    pub cfg: RunConfig,
    /// The run's target step.
    pub target: u64,
    /// What its messages must look like.
    pub expect: Expect,
    /// The eras of a recording resumed with `--force` and a changed
    /// configuration, in step order (empty if it never was).
    pub eras: Vec<Era>,
    /// `cfg`, shared with re-simulation jobs.
    current: Arc<RunConfig>,
}

impl Identity {
    /// Opens a recording and checks its identity records.
    pub fn open(path: &Path) -> Result<(Reader, Identity), Error> {
        let (reader, head) = open_recording(path)?;
        let id = Identity::check(path, head)?;
        Ok((reader, id))
    }

    /// Checks metadata and configuration against each other.
    pub fn check(path: &Path, head: Head) -> Result<Identity, Error> {
        let Head {
            meta,
            config_toml,
            era_configs,
        } = head;
        let cfg = super::recording_config(&config_toml)
            .map_err(|e| MessageError::new("config.toml", None, e))?;
        let mut problems = Vec::new();
        let mut want = |key: &str, expected: String| match meta.get(key) {
            Some(v) if *v == expected => {}
            Some(v) => problems.push(format!(
                "{key}: metadata {v}, the config implies {expected}"
            )),
            None => problems.push(format!("{key}: missing from the metadata")),
        };
        // What the config implies is what a recorder of it writes: the one
        // rule is `run_meta`, compared key by key (the version of the tool
        // and the target are not implied by the config).
        let implied = super::run_meta(&cfg, 0)?;
        for (key, expected) in &implied.fields {
            if key != "tool_version" && key != "target_steps" {
                want(key, expected.clone());
            }
        }
        if !implied.fields.contains_key("cadence_steps") && meta.contains_key("cadence_steps") {
            problems.push(
                "cadence_steps: in the metadata, but every cadence of the config is in steps"
                    .into(),
            );
        }
        let target = match meta.get("target_steps").map(|t| t.parse::<u64>()) {
            Some(Ok(t)) if t <= MAX_STEPS => t,
            Some(Ok(t)) => {
                problems.push(format!(
                    "target_steps: {t}, more than the {MAX_STEPS} steps a run may have"
                ));
                0
            }
            Some(Err(_)) => {
                problems.push(format!(
                    "target_steps: '{}' is not a step count",
                    meta["target_steps"]
                ));
                0
            }
            None => {
                problems.push("target_steps: missing from the metadata".into());
                0
            }
        };
        let eras = eras_of(&meta, era_configs, &mut problems);
        if !problems.is_empty() {
            return Err(Error::Identity {
                path: path.to_path_buf(),
                problems,
            });
        }
        Ok(Identity {
            expect: Expect::of(&cfg)?,
            meta,
            config_toml,
            current: Arc::new(cfg.clone()),
            cfg,
            target,
            eras,
        })
    }

    /// The era that made `step`, `None` for the recording's own config.
    fn era_of(&self, step: u64) -> Option<&Era> {
        self.eras.iter().find(|e| step <= e.until_step)
    }

    /// The config hash a checkpoint at `step` must carry: the recording's,
    /// or, before a forced resume with a changed configuration, the one of
    /// the steps it closes.
    pub fn checkpoint_hash_ok(&self, step: u64, hash: &str) -> bool {
        hash == self.expect.config_hash || self.era_of(step).is_some_and(|e| e.config_hash == hash)
    }

    /// The configuration (TOML and parsed) that made `step`, `None` if the
    /// recording does not hold it (see [`Era::config`]).
    pub fn config_at(&self, step: u64) -> Option<(&str, &Arc<RunConfig>)> {
        match self.era_of(step) {
            None => Some((&self.config_toml, &self.current)),
            Some(e) => e.config.as_ref().map(|(t, c)| (t.as_str(), c)),
        }
    }

    /// The eras of steps `first..=last` (the current configuration's
    /// included), to re-simulate them, in order: each era's configuration
    /// with the last of these steps it made (more than one where the steps
    /// span a forced resume from a stop point, which is no segment
    /// boundary); an error that names the era if the recording lacks its
    /// configuration.
    pub fn eras_for(
        &self,
        first: u64,
        last: u64,
    ) -> Result<Vec<(u64, Arc<RunConfig>)>, MissingEra> {
        let last = last.max(first);
        let mut eras = Vec::new();
        let mut at = first;
        loop {
            let (until, cfg) = match self.era_of(at) {
                None => (last, self.current.clone()),
                Some(Era {
                    until_step,
                    config: Some((_, c)),
                    ..
                }) => ((*until_step).min(last), c.clone()),
                Some(e) => {
                    return Err(MissingEra {
                        until_step: e.until_step,
                        config_hash: e.config_hash.clone(),
                    })
                }
            };
            eras.push((until, cfg));
            if until >= last {
                return Ok(eras);
            }
            at = until + 1;
        }
    }

    /// The eras kept in a recording resumed from `from`: those that end
    /// before it, and the one it ends with `hash_now`'s configuration if
    /// the steps up to `from` were made with another.
    pub fn eras_until(&self, from: u64, hash_now: &str) -> Vec<Era> {
        let mut eras: Vec<Era> = self
            .eras
            .iter()
            .filter(|e| e.until_step < from)
            .cloned()
            .collect();
        let (hash, config) = match self.era_of(from) {
            Some(e) => (e.config_hash.clone(), e.config.clone()),
            None => (
                self.expect.config_hash.clone(),
                Some((self.config_toml.clone(), self.current.clone())),
            ),
        };
        if hash != hash_now {
            eras.push(Era {
                until_step: from,
                config_hash: hash,
                config,
            });
        }
        eras
    }
}

/// The metadata and attachments that record `eras` (see [`FORCED_HISTORY`]).
pub fn eras_meta(eras: &[Era], meta: &mut BTreeMap<String, String>) -> Vec<(String, String)> {
    let Some(last) = eras.last() else {
        return Vec::new();
    };
    meta.insert(FORCED_FROM_STEP.into(), last.until_step.to_string());
    meta.insert(FORCED_FROM_CONFIG_HASH.into(), last.config_hash.clone());
    let list: Vec<EraMeta> = eras
        .iter()
        .map(|e| EraMeta {
            until_step: e.until_step,
            config_hash: e.config_hash.clone(),
        })
        .collect();
    meta.insert(
        FORCED_HISTORY.into(),
        serde_json::to_string(&list).expect("eras serialise"),
    );
    eras.iter()
        .filter_map(|e| {
            let (toml, _) = e.config.as_ref()?;
            Some((era_config_name(e.until_step), toml.clone()))
        })
        .collect()
}

/// The eras of a recording from its metadata and attachments; what does
/// not agree is added to `problems`.
fn eras_of(
    meta: &BTreeMap<String, String>,
    mut configs: BTreeMap<String, String>,
    problems: &mut Vec<String>,
) -> Vec<Era> {
    let latest = match (
        meta.get(FORCED_FROM_STEP),
        meta.get(FORCED_FROM_CONFIG_HASH),
    ) {
        (None, None) => None,
        (Some(s), Some(h)) => match s.parse::<u64>() {
            Ok(s) => Some(EraMeta {
                until_step: s,
                config_hash: h.clone(),
            }),
            Err(_) => {
                problems.push(format!("{FORCED_FROM_STEP}: '{s}' is not a step"));
                None
            }
        },
        _ => {
            problems.push(format!(
                "{FORCED_FROM_STEP} and {FORCED_FROM_CONFIG_HASH}: one is in the metadata without the other"
            ));
            None
        }
    };
    let list: Vec<EraMeta> = match meta.get(FORCED_HISTORY) {
        None => latest.iter().cloned().collect(),
        Some(j) => match serde_json::from_str::<Vec<EraMeta>>(j) {
            Ok(l) => {
                if l.last() != latest.as_ref() {
                    problems.push(format!(
                        "{FORCED_HISTORY}: its last entry is not the one of {FORCED_FROM_STEP} and {FORCED_FROM_CONFIG_HASH}"
                    ));
                }
                if l.windows(2).any(|w| w[0].until_step >= w[1].until_step) {
                    problems.push(format!("{FORCED_HISTORY}: the steps are not in order"));
                }
                l
            }
            Err(e) => {
                problems.push(format!(
                    "{FORCED_HISTORY}: not a list of steps and hashes ({e})"
                ));
                Vec::new()
            }
        },
    };
    let mut eras = Vec::with_capacity(list.len());
    for e in list {
        let name = era_config_name(e.until_step);
        let config = configs
            .remove(&name)
            .and_then(|toml| match super::recording_config(&toml) {
                Ok(c) if c.hash_hex() == e.config_hash => Some((toml, Arc::new(c))),
                Ok(c) => {
                    problems.push(format!(
                        "{name}: the configuration hashes to {}, the metadata says {}",
                        c.hash_hex(),
                        e.config_hash
                    ));
                    None
                }
                Err(err) => {
                    problems.push(format!("{name}: {err}"));
                    None
                }
            });
        eras.push(Era {
            until_step: e.until_step,
            config_hash: e.config_hash,
            config,
        });
    }
    for name in configs.keys() {
        problems.push(format!(
            "{name}: an earlier configuration that no forced resume in the metadata names"
        ));
    }
    eras
}

/// The metadata of a new recording. Cadences given in time or transits
/// add `cadence_steps`, the step counts they were resolved to (a recording
/// whose cadences are all in steps has no such key, as before it existed).
pub fn run_meta(cfg: &RunConfig, target_steps: u64) -> Result<RunMeta, ConfigError> {
    let mut f = BTreeMap::new();
    f.insert("tool".into(), "chanmix".into());
    f.insert("tool_version".into(), env!("CARGO_PKG_VERSION").into());
    f.insert("format_version".into(), FORMAT_VERSION.to_string());
    f.insert(
        "state_version".into(),
        crate::sim::state::STATE_FORMAT_VERSION.to_string(),
    );
    f.insert("seed".into(), cfg.seed.to_string());
    f.insert("dim".into(), cfg.dim().to_string());
    f.insert("dt".into(), format!("{:e}", cfg.numerics.dt));
    f.insert("config_hash".into(), cfg.hash_hex());
    f.insert("target_steps".into(), target_steps.to_string());
    f.insert(
        "derived".into(),
        serde_json::to_string(&cfg.derived()).expect("derived parameters serialise"),
    );
    if !cfg.record.all_in_steps() {
        f.insert(
            "cadence_steps".into(),
            serde_json::to_string(&cfg.cadences()?).expect("cadences serialise"),
        );
    }
    Ok(RunMeta { fields: f })
}

/// The configuration of a recording (its `config.toml` attachment), parsed
/// and validated as recorded (a dt above t_c/10 that was forced stays
/// allowed). Its agreement with the metadata is [`Identity::check`]'s.
pub fn recording_config(toml: &str) -> Result<RunConfig, ConfigError> {
    let cfg = RunConfig::from_toml_with(toml, &[])?;
    cfg.validate(true)?;
    Ok(cfg)
}

/// The records a recording starts with: what [`open_recording`] reads
/// before the first message.
#[derive(Clone, Debug)]
pub struct Head {
    /// The `chanmix.run` metadata.
    pub meta: BTreeMap<String, String>,
    /// The configuration TOML (attachment `config.toml`).
    pub config_toml: String,
    /// The configurations of the steps before forced resumes with a changed
    /// configuration, by attachment name (`config.until-step-F.toml`; see
    /// [`Identity`]); empty for a recording that was never forced.
    pub era_configs: BTreeMap<String, String>,
}

/// Opens a recording and reads its metadata and config (the first records:
/// the metadata, then any earlier configurations, then `config.toml`).
pub fn open_recording(path: &Path) -> Result<(Reader, Head), ReadError> {
    let mut r = Reader::open(path)?;
    let mut meta = None;
    let mut config = None;
    let mut era_configs = BTreeMap::new();
    while meta.is_none() || config.is_none() {
        match r.next_event()? {
            Some(Event::Metadata { name, fields }) if name == "chanmix.run" => meta = Some(fields),
            Some(Event::Attachment { name, data, .. }) if name == "config.toml" => {
                config = Some(String::from_utf8_lossy(&data).into_owned())
            }
            Some(Event::Attachment { name, data, .. }) if is_era_config(&name) => {
                era_configs.insert(name, String::from_utf8_lossy(&data).into_owned());
            }
            Some(Event::Message { .. }) | Some(Event::DataEnd) | None => break,
            _ => {}
        }
    }
    match (meta, config) {
        (Some(meta), Some(config_toml)) => Ok((
            r,
            Head {
                meta,
                config_toml,
                era_configs,
            },
        )),
        _ => Err(ReadError::Foreign {
            path: path.to_path_buf(),
            why: "no chanmix.run metadata or config.toml attachment before the first message"
                .into(),
        }),
    }
}
