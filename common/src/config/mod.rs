//! One TOML config drives every process. A config is built in layers — the built-in defaults, a
//! preset (`paper`, `cpu`, `tiny`), the user's file, then `--set key=value` overrides — and every
//! value is validated at start-up with a message naming the key, the value and what is allowed.

mod cli;
mod merge;
mod validate;

pub use cli::ConfigArgs;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The presets, as TOML overrides of [`Config::default`].
pub const PRESETS: &[(&str, &str)] = &[
    ("paper", include_str!("../../presets/paper.toml")),
    ("cpu", include_str!("../../presets/cpu.toml")),
    ("tiny", include_str!("../../presets/tiny.toml")),
];

/// A config value that is wrong; the message names the key, the value and what is allowed.
#[derive(Debug, thiserror::Error)]
#[error("config: {0}")]
pub struct ConfigError(pub String);

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Name of the preset these values started from (informational once loaded).
    pub preset: String,
    pub run: RunConfig,
    pub world: WorldSection,
    pub actor: ActorConfig,
    pub transport: TransportConfig,
    pub replay: ReplayConfig,
    pub learner: LearnerConfig,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Where episodes, checkpoints, logs and stats go.
    pub dir: PathBuf,
    /// Base seed; actor K uses its own stream derived from it.
    pub seed: u64,
    /// Stop after this many env steps in total (0 = run until stopped).
    pub max_env_steps: u64,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WorldSection {
    /// One of log, water, sand, wool, iron.
    pub task: String,
    pub size_x: usize,
    pub size_z: usize,
    pub height: usize,
    pub render_width: usize,
    pub render_height: usize,
    pub fov_deg: f32,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActorConfig {
    /// Number of actor processes.
    pub count: usize,
    /// Environments stepped by one actor process.
    pub envs_per_actor: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TransportConfig {
    /// Prefix of every iceoryx2 service name; empty = derived from the run dir. Parallel runs and
    /// tests must use distinct prefixes so they never meet.
    pub prefix: String,
    /// Tuples a subscriber queues per actor before the actor waits (backpressure, never loss).
    pub subscriber_buffer: usize,
    /// Verify the CRC-32 of every received body.
    pub verify_checksums: bool,
    /// Where the shared memory lives (its free space is checked at start-up).
    pub shm_dir: PathBuf,
    /// Largest policy-weights blob the learner may broadcast, in MiB (reserved once).
    pub max_weights_mib: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReplayConfig {
    /// Capacity in steps; whole oldest episodes are dropped past it (FIFO).
    pub capacity_steps: usize,
    /// Sequences per batch (reference: 16).
    pub batch: usize,
    /// Steps per sequence (reference: 32).
    pub seq_len: usize,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LearnerConfig {
    /// Replayed steps per env step (reference: 16).
    pub train_ratio: f64,
    /// Random-policy env steps before the first update (reference: 2500).
    pub prefill_steps: u64,
    /// cpu or cuda.
    pub device: String,
    /// libtorch intra-op threads (1 whenever anything else shares the machine).
    pub torch_threads: usize,
    /// Write each finished episode as MCAP under run.dir/episodes.
    pub save_episodes: bool,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            preset: "cpu".into(),
            run: RunConfig { dir: "runs/default".into(), seed: 0, max_env_steps: 0 },
            world: WorldSection {
                task: "log".into(),
                size_x: 192,
                size_z: 192,
                height: 48,
                render_width: 256,
                render_height: 160,
                fov_deg: 70.0,
            },
            actor: ActorConfig { count: 1, envs_per_actor: 1 },
            transport: TransportConfig {
                prefix: String::new(),
                subscriber_buffer: 256,
                verify_checksums: true,
                shm_dir: "/dev/shm".into(),
                max_weights_mib: 64,
            },
            replay: ReplayConfig { capacity_steps: 100_000, batch: 16, seq_len: 32 },
            learner: LearnerConfig {
                train_ratio: 16.0,
                prefill_steps: 2500,
                device: "cpu".into(),
                torch_threads: 1,
                save_episodes: true,
            },
        }
    }
}

impl Config {
    /// Build a config from the layers: defaults ← preset ← file ← `key=value` overrides.
    /// The preset comes from `preset` if given, else the file's top-level `preset`, else `cpu`.
    pub fn load(preset: Option<&str>, file: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        let file_table = match file {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| ConfigError(format!("cannot read config file {}: {e}", p.display())))?;
                Some(merge::parse_table(&text).map_err(|e| ConfigError(format!("{}: {e}", p.display())))?)
            }
            None => None,
        };
        let preset_name = preset
            .map(str::to_owned)
            .or_else(|| file_table.as_ref().and_then(|t| t.get("preset")).and_then(|v| v.as_str()).map(str::to_owned))
            .unwrap_or_else(|| "cpu".to_owned());
        let preset_text = PRESETS.iter().find(|(n, _)| *n == preset_name).map(|(_, t)| *t).ok_or_else(|| {
            let names: Vec<_> = PRESETS.iter().map(|(n, _)| *n).collect();
            ConfigError(format!("preset = {preset_name:?} is unknown; allowed: {}", names.join(", ")))
        })?;
        let mut table = merge::to_table(&Config::default());
        merge::merge(&mut table, merge::parse_table(preset_text).expect("built-in presets parse"));
        if let Some(t) = file_table {
            merge::merge(&mut table, t);
        }
        for o in overrides {
            merge::apply_override(&mut table, o)?;
        }
        table.insert("preset".into(), toml::Value::String(preset_name));
        let cfg: Config = merge::from_table(table)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The config as TOML, as written beside a run for reproducibility.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("config serialises")
    }

    /// The iceoryx2 service-name prefix of this run.
    pub fn service_prefix(&self) -> String {
        if !self.transport.prefix.is_empty() {
            return self.transport.prefix.clone();
        }
        // Derive from the run dir so every process of one run agrees without passing anything.
        let dir = std::fs::canonicalize(&self.run.dir).unwrap_or_else(|_| self.run.dir.clone());
        format!("run-{:08x}", crc32fast::hash(dir.to_string_lossy().as_bytes()))
    }
}

#[cfg(test)]
mod tests;
