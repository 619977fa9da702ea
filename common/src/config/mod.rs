//! One TOML config drives every process. A config is built in layers — the built-in defaults, a
//! preset (`paper`, `cpu`, `tiny`), the user's file, then `--set key=value` overrides — and every
//! value is validated at start-up with a message naming the key, the value and what is allowed.

mod annotator;
mod cli;
mod merge;
mod validate;

pub use annotator::AnnotatorConfig;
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
    pub model: ModelConfig,
    pub behaviour: BehaviourConfig,
    pub annotator: AnnotatorConfig,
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
    /// Episode length limit; 0 = the task's own (the paper's: 1000, iron 2000).
    pub max_steps: u32,
}

/// The policy's weights alone in a checkpoint dir, in the broadcast format, for evaluation.
pub const POLICY_FILE: &str = "policy.bin";

impl RunConfig {
    /// The learner's last checkpoint: agent, counters and [`POLICY_FILE`].
    pub fn checkpoint_dir(&self) -> PathBuf {
        self.dir.join("checkpoint")
    }
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActorConfig {
    /// Number of actor processes.
    pub count: usize,
    /// Ask the annotator for affordance maps (false: zero maps, no annotator needed).
    pub use_annotator: bool,
    /// How the shaping terms are paid (paper: every step; reference: 0.01 scale, gated).
    pub reward_form: RewardForm,
    /// α, the weight of the affordance-driven intrinsic reward in the paper's form.
    pub alpha: f64,
    /// Add the MineCLIP stand-in r_clip (the annotator's scorer over the last 16 real frames).
    pub clip_reward: bool,
    /// K_r inside P_jump: the paper's raw fourth moment or the reference's excess kurtosis.
    pub kurtosis: KurtosisForm,
    /// When a zoom becomes a long-term tuple and carries the jump label.
    pub zoom_rule: ZoomRule,
    /// G′ as the paper's discounted sum or the reference's discounted average.
    pub g_form: GForm,
    /// Keep acting past done until the episode's pending pairs resolve (reference), instead of
    /// marking them unresolved at the end (paper's setting, default).
    pub extend_past_done: bool,
    /// Mark the success step terminal (c = 0) as well as death. The reference marks only death,
    /// so its model imagines the agent going on, and rewarded, after a success (default false).
    pub terminal_on_success: bool,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RewardForm {
    /// r = r_env + r_clip + α·r_intr every step (paper §3.2.3).
    Paper,
    /// 0.01·r_clip + 0.01·r_intr, each paid only when it sets a new episode maximum (reference §5).
    Reference,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KurtosisForm {
    Raw,
    Excess,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ZoomRule {
    /// Every zoom above the threshold is a long-term tuple with j = 1 (paper).
    Paper,
    /// Stored only if gauss(o′) ≥ gauss(o) + 2σ of all past scores; j = 1 only if a blob is central.
    Reference,
}

#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum GForm {
    DiscountedSum,
    ReferenceAverage,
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
    /// Actors write tuples' pixels straight into the learner's replay slots (shared memory the
    /// learner owns) and send only the rest; false sends whole tuples, copied on arrival.
    pub shared_slots: bool,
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
    /// Share of a batch's chunks drawn around a step with a task reward (reference: 0, uniform
    /// chunks). With a sparse success reward, uniform chunks show the reward head a success so
    /// rarely that it never predicts one (docs/end-to-end.md, "What the model predicted").
    pub reward_share: f64,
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
    /// Updates made at once when prefill ends (reference: 100).
    pub pretrain_updates: u64,
    /// Broadcast the policy weights every this many updates.
    pub weights_every: u64,
    /// Save a checkpoint every this many updates (and at shutdown).
    pub checkpoint_every: u64,
    /// Env steps the actors may run ahead of what the train ratio allows before they wait.
    pub max_ahead_steps: u64,
    /// Stop the run after this many updates (0 = no limit).
    pub max_updates: u64,
}

/// Sizes and losses of the long short-term world model (paper §3.3, reference §2).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// GRU (deterministic) state size.
    pub deter: usize,
    /// Hidden size of the RSSM's input/prior/posterior layers.
    pub hidden: usize,
    /// Number of categorical latents and classes per latent.
    pub stoch: usize,
    pub classes: usize,
    /// Units and layers of the MLP heads (reward, end, jump, intrinsic, Δ, G, actor).
    pub units: usize,
    pub layers: usize,
    /// Layers of the critic (the reference's torch port really uses 2, see reference §2.4).
    pub critic_layers: usize,
    /// Channels of the first CNN stage (doubles per stage).
    pub cnn_depth: usize,
    /// Units and layers of the `obs_reward` MLP encoder (0 layers = none).
    pub mlp_enc_units: usize,
    pub mlp_enc_layers: usize,
    pub unimix: f64,
    pub free_nats: f64,
    pub dyn_scale: f64,
    pub rep_scale: f64,
    /// β_long: weight of the long-term branch's head losses.
    pub long_term_weight: f64,
    pub lr: f64,
    pub eps: f64,
    pub grad_clip: f64,
    /// Ablation: pure DreamerV3, no jumps and no long-term branch.
    pub no_long_term: bool,
}

/// Behaviour learning over mixed long/short imagination (paper §3.4, reference §5.5, §6).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BehaviourConfig {
    /// Imagined states including the start (reference 15).
    pub horizon: usize,
    pub gamma: f64,
    pub lambda: f64,
    pub entropy: f64,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub eps: f64,
    pub grad_clip: f64,
    pub slow_critic_tau: f64,
    /// Divide advantages by the 5th–95th percentile range (DreamerV3); false = the torch port's
    /// unnormalised REINFORCE.
    pub return_norm: bool,
    /// Take the long-term step when p·(1−e) > 0.5 and U < jump_prob (Appendix C.4: 0.7).
    pub jump_prob: f64,
    /// "series" (default) or "parallel" imagination pathway.
    pub pathway: String,
    /// Ablation: drop the intrinsic (affordance) reward.
    pub no_intrinsic: bool,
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
                max_steps: 0,
            },
            actor: ActorConfig {
                count: 1,
                use_annotator: true,
                reward_form: RewardForm::Reference,
                alpha: 1.0,
                clip_reward: true,
                kurtosis: KurtosisForm::Raw,
                zoom_rule: ZoomRule::Paper,
                g_form: GForm::DiscountedSum,
                extend_past_done: false,
                terminal_on_success: false,
            },
            transport: TransportConfig {
                prefix: String::new(),
                subscriber_buffer: 256,
                verify_checksums: true,
                shm_dir: "/dev/shm".into(),
                max_weights_mib: 64,
                shared_slots: true,
            },
            replay: ReplayConfig { capacity_steps: 100_000, batch: 16, seq_len: 32, reward_share: 0.0 },
            learner: LearnerConfig {
                train_ratio: 16.0,
                prefill_steps: 2500,
                device: "cpu".into(),
                torch_threads: 1,
                save_episodes: true,
                pretrain_updates: 100,
                weights_every: 10,
                checkpoint_every: 100,
                max_ahead_steps: 2048,
                max_updates: 0,
            },
            model: ModelConfig {
                deter: 512,
                hidden: 512,
                stoch: 32,
                classes: 32,
                units: 512,
                layers: 2,
                critic_layers: 2,
                cnn_depth: 32,
                mlp_enc_units: 256,
                mlp_enc_layers: 2,
                unimix: 0.01,
                free_nats: 1.0,
                dyn_scale: 0.5,
                rep_scale: 0.1,
                long_term_weight: 1.0,
                lr: 1e-4,
                eps: 1e-8,
                grad_clip: 1000.0,
                no_long_term: false,
            },
            behaviour: BehaviourConfig {
                horizon: 15,
                gamma: 0.997,
                lambda: 0.95,
                entropy: 3e-4,
                actor_lr: 3e-5,
                critic_lr: 3e-5,
                eps: 1e-5,
                grad_clip: 100.0,
                slow_critic_tau: 0.02,
                return_norm: true,
                jump_prob: 0.7,
                pathway: "series".into(),
                no_intrinsic: false,
            },
            annotator: AnnotatorConfig::default(),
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

    /// A hash of every setting that shapes the annotator's collected frames, labels and U-Net
    /// (the world and annotator sections, less how the U-Net is served and on how many threads):
    /// `deploy/local.sh` names its cache of them by it, so a changed setting or default trains a
    /// new U-Net instead of reusing one made otherwise.
    pub fn annotator_fingerprint(&self) -> String {
        let defaults = AnnotatorConfig::default();
        let a = AnnotatorConfig {
            torch_threads: defaults.torch_threads,
            strip_frames: defaults.strip_frames,
            serve_max_batch: defaults.serve_max_batch,
            serve_max_wait_us: defaults.serve_max_wait_us,
            serve_workers: defaults.serve_workers,
            serve_reload_s: defaults.serve_reload_s,
            ..self.annotator.clone()
        };
        let text = format!("{}{}", toml::to_string(&self.world).expect("world serialises"), toml::to_string(&a).expect("annotator serialises"));
        format!("{:08x}{:04x}", crc32fast::hash(text.as_bytes()), text.len() & 0xffff)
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
