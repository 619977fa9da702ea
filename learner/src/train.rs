//! The training thread: keeps the train ratio (replayed steps per env step), updates the world model
//! and the actor-critic, hands policy weights to the broadcaster and saves checkpoints.

use crate::checkpoint::{self, Counters};
use crate::replay::{Batch, Replay};
use anyhow::{Context, Result};
use common::config::Config;
use common::shutdown::Shutdown;
use nets::batch::TrainBatch;
use nets::Agent;
use rand::SeedableRng;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Shared with the receive loop.
pub struct Shared {
    pub replay: Mutex<Replay>,
    pub counters: Counters,
}

/// How many updates the env steps received so far allow (reference §6: prefill, then a burst of
/// pretrain updates, then one update per batch·seq_len / train_ratio env steps).
pub fn allowed_updates(cfg: &Config, env_steps: u64) -> u64 {
    let l = &cfg.learner;
    if env_steps < l.prefill_steps {
        return 0;
    }
    let per_update = (cfg.replay.batch * cfg.replay.seq_len) as f64 / l.train_ratio;
    l.pretrain_updates + ((env_steps - l.prefill_steps) as f64 / per_update) as u64
}

/// How many env steps may be taken in before the trainer catches up: the rate limiter that makes
/// actors wait instead of outrunning the learner (their tuples wait in the queues, never dropped).
pub fn admitted_env_steps(cfg: &Config, updates: u64) -> u64 {
    let l = &cfg.learner;
    if l.max_updates > 0 && updates >= l.max_updates {
        // Training is over; data keeps flowing (for the replay and the episode files).
        return u64::MAX;
    }
    let per_update = (cfg.replay.batch * cfg.replay.seq_len) as f64 / l.train_ratio;
    let after_prefill = updates.saturating_sub(l.pretrain_updates) as f64 * per_update;
    l.prefill_steps + after_prefill as u64 + l.max_ahead_steps
}

pub struct Trainer {
    pub cfg: Config,
    pub shared: Arc<Shared>,
    pub weights_tx: Sender<(u64, Vec<u8>)>,
    pub shutdown: Shutdown,
    pub checkpoint_dir: PathBuf,
    pub resume: bool,
}

impl Trainer {
    pub fn run(self) -> Result<()> {
        tch::set_num_threads(self.cfg.learner.torch_threads as i32);
        let device = match self.cfg.learner.device.as_str() {
            "cuda" if tch::Cuda::is_available() => tch::Device::Cuda(0),
            "cuda" => anyhow::bail!("learner.device = \"cuda\" but libtorch sees no CUDA device"),
            _ => tch::Device::Cpu,
        };
        let mut agent = Agent::new(&self.cfg, device)?;
        if self.resume && checkpoint::exists(&self.checkpoint_dir) {
            checkpoint::load_agent(&self.checkpoint_dir, &mut agent)?;
            tracing::info!(updates = agent.updates, "agent restored from checkpoint");
        }
        self.shared.counters.updates.store(agent.updates, Ordering::Relaxed);
        let mut metrics = common::metrics::MetricsLog::open(&self.cfg.run.dir.join("metrics"))?;
        let mut rng = rand::rngs::StdRng::seed_from_u64(self.cfg.run.seed ^ 0x5eed_1ea2);
        let mut batch = Batch::default();
        let (b, t) = (self.cfg.replay.batch, self.cfg.replay.seq_len);
        // Broadcast the initial weights so actors can act with the (untrained) policy at once.
        self.publish(&agent)?;
        let mut last_log = Instant::now();
        while !self.shutdown.requested() {
            let env_steps = self.shared.counters.env_steps.load(Ordering::Relaxed);
            let max = self.cfg.learner.max_updates;
            if agent.updates >= allowed_updates(&self.cfg, env_steps) || (max > 0 && agent.updates >= max) {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
            let sampled = self.shared.replay.lock().expect("replay lock").sample_rewarded_into(&mut rng, b, t, self.cfg.replay.reward_share, &mut batch);
            if !sampled {
                std::thread::sleep(Duration::from_millis(20));
                continue;
            }
            let started = Instant::now();
            let tb = TrainBatch::from_slices(&batch.slices(), device)?;
            let m = agent.update(&tb);
            let secs = started.elapsed().as_secs_f64();
            self.shared.counters.updates.store(agent.updates, Ordering::Relaxed);
            let mut values = m.named();
            values.push(("update_secs", secs));
            values.push(("env_steps", env_steps as f64));
            metrics.log("train", agent.updates, &values)?;
            // An update takes far longer than a flush; readers (plots, tests) see every record.
            metrics.flush()?;
            if agent.updates % self.cfg.learner.weights_every == 0 {
                self.publish(&agent)?;
            }
            if agent.updates % self.cfg.learner.checkpoint_every == 0 {
                self.checkpoint(&agent)?;
            }
            if last_log.elapsed() > Duration::from_secs(10) {
                tracing::info!(
                    updates = agent.updates,
                    env_steps,
                    model_loss = format!("{:.3}", m.model_loss),
                    image_loss = format!("{:.1}", m.image_loss),
                    reward_loss = format!("{:.3}", m.reward_loss),
                    jump_rate = format!("{:.3}", m.jump_rate),
                    update_s = format!("{secs:.2}"),
                    "trained"
                );
                last_log = Instant::now();
            }
        }
        self.checkpoint(&agent)?;
        metrics.flush()?;
        Ok(())
    }

    fn publish(&self, agent: &Agent) -> Result<()> {
        let blob = agent.policy_weights()?;
        // The receive loop owns the iceoryx2 ports; it publishes what arrives here.
        let _ = self.weights_tx.send((agent.updates, blob));
        Ok(())
    }

    fn checkpoint(&self, agent: &Agent) -> Result<()> {
        crate::plots::draw(&self.cfg.run.dir);
        let c = &self.shared.counters;
        checkpoint::save(&self.checkpoint_dir, agent, c.env_steps.load(Ordering::Relaxed))
            .with_context(|| format!("cannot save a checkpoint in {}", self.checkpoint_dir.display()))
    }
}

