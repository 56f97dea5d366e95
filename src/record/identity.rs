//! A recording's identity, checked before anything else is read.
//!
//! The `chanmix.run` metadata repeats what the `config.toml` attachment
//! implies (seed, dimension, dt, config hash, derived parameters, cadences)
//! so that tools can show it without parsing TOML, and every checkpoint
//! carries the config hash. Nothing protects these copies from an edit, so
//! every command that reads a recording checks that they agree; a
//! disagreement is an error that names each field.

use super::check::Expect;
use super::reader::Reader;
use super::scan::open_recording;
use super::wire::FORMAT_VERSION;
use crate::config::RunConfig;
use crate::error::{Error, MessageError};
use std::collections::BTreeMap;
use std::path::Path;

/// The most steps a run may have: 10^12 DEM steps is 10^5 s of simulated
/// time at dt = 1e-7 s, some 10^4 transits of the paper's slowest point, and
/// beyond any machine's patience at 10^7 particle-steps per second.
pub const MAX_STEPS: u64 = 1_000_000_000_000;

/// Metadata keys that a forced resume with a changed configuration adds:
/// checkpoints up to `forced_from_step` carry `forced_from_config_hash`.
pub const FORCED_FROM_STEP: &str = "forced_from_step";
/// See [`FORCED_FROM_STEP`].
pub const FORCED_FROM_CONFIG_HASH: &str = "forced_from_config_hash";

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
}

impl Identity {
    /// Opens a recording and checks its identity records.
    pub fn open(path: &Path) -> Result<(Reader, Identity), Error> {
        let (reader, meta, config_toml) = open_recording(path)?;
        let id = Identity::check(path, meta, config_toml)?;
        Ok((reader, id))
    }

    /// Checks metadata and configuration against each other.
    pub fn check(
        path: &Path,
        meta: BTreeMap<String, String>,
        config_toml: String,
    ) -> Result<Identity, Error> {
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
        want("tool", "chanmix".into());
        want("format_version", FORMAT_VERSION.to_string());
        want(
            "state_version",
            crate::sim::state::STATE_FORMAT_VERSION.to_string(),
        );
        want("seed", cfg.seed.to_string());
        want("dim", cfg.dim().to_string());
        want("dt", format!("{:e}", cfg.numerics.dt));
        want("config_hash", cfg.hash_hex());
        want(
            "derived",
            serde_json::to_string(&cfg.derived()).expect("derived parameters serialise"),
        );
        let cadences = cfg.cadences()?;
        if cfg.record.all_in_steps() {
            if meta.contains_key("cadence_steps") {
                problems.push(
                    "cadence_steps: in the metadata, but every cadence of the config is in steps"
                        .into(),
                );
            }
        } else {
            want(
                "cadence_steps",
                serde_json::to_string(&cadences).expect("cadences serialise"),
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
            cfg,
            target,
        })
    }

    /// The config hash a checkpoint at `step` must carry: the recording's,
    /// or, before a forced resume with a changed configuration, the earlier one.
    pub fn checkpoint_hash_ok(&self, step: u64, hash: &str) -> bool {
        if hash == self.expect.config_hash {
            return true;
        }
        let forced_step = self
            .meta
            .get(FORCED_FROM_STEP)
            .and_then(|s| s.parse::<u64>().ok());
        matches!(forced_step, Some(f) if step <= f)
            && self.meta.get(FORCED_FROM_CONFIG_HASH).map(String::as_str) == Some(hash)
    }
}
