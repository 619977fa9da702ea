//! The actor process: set-up, the loop over episodes, counters.

use crate::cli::Cli;
use crate::env::{Environment, WorldEnv};
use crate::fake_long::FakeLong;
use crate::policy::Acting;
use crate::shaping::{MapSource, Shaping};
use anyhow::{Context, Result};
use common::config::Config;
use common::metrics::{actor_metrics_dir, MetricsLog};
use common::service::{Services, TupleSender, WeightsSubscriber};
use common::shutdown::Shutdown;
use common::stats::{write_json, ActorStats};
use rand::{Rng, SeedableRng};
use std::path::PathBuf;
use std::time::{Duration, Instant};

const STATS_PERIOD: Duration = Duration::from_secs(1);
const LOG_PERIOD: Duration = Duration::from_secs(10);

/// Everything one actor process steps with.
pub(crate) struct Actor {
    pub cfg: Config,
    pub id: u32,
    /// Stop after this many env steps (0 = never).
    pub max_steps: u64,
    pub services: Services,
    pub sender: TupleSender,
    pub weights: WeightsSubscriber,
    pub env: WorldEnv,
    pub shaping: Shaping,
    /// False without the annotator: zero maps, and long-term tuples only from the test hook.
    pub use_maps: bool,
    pub fake: FakeLong,
    pub rng: rand::rngs::StdRng,
    pub acting: Acting,
    /// This actor's share of the learner's random prefill.
    pub prefill: u64,
    pub stats: ActorStats,
    /// Env steps of this actor's earlier incarnations (from its saved state).
    pub earlier_steps: u64,
    pub stats_file: PathBuf,
    pub shutdown: Shutdown,
    /// Per-episode values for the learner's curves, opened at the first finished episode so an
    /// actor with none leaves no empty log behind.
    metrics: Option<MetricsLog>,
    started: Instant,
    last_stats: Instant,
    last_log: Instant,
}

pub fn run(cli: Cli) -> Result<()> {
    let id = cli.id.context("--id K is required to run an actor (or use `actor eval`)")?;
    let mut actor = Actor::new(&cli, id)?;
    tracing::info!(actor = id, task = %actor.cfg.world.task, prefix = actor.services.prefix(), "actor started");
    while !actor.shutdown.requested() && !actor.budget_spent() {
        let world_seed = actor.cfg.run.seed.wrapping_mul(1_000_003) ^ (u64::from(id) << 40) ^ actor.stats.episodes;
        actor.episode(world_seed)?;
    }
    actor.refresh();
    actor.save_state()?;
    write_json(&actor.stats_file, &actor.stats)?;
    tracing::info!(actor = id, steps = actor.stats.env_steps, sent_short = actor.stats.sent_short, "actor stopped");
    Ok(())
}

impl Actor {
    fn new(cli: &Cli, id: u32) -> Result<Self> {
        let cfg = cli.config.load()?;
        let shutdown = Shutdown::install()?;
        let stats_file = cli.stats_file.clone().unwrap_or_else(|| cfg.run.dir.join("stats").join(format!("actor-{}.json", id)));
        // A fresh incarnation id per process start keeps a restarted actor's episodes and sequence
        // numbers apart from those of the run it replaces.
        let incarnation = rand::rng().random::<u64>();
        let services = Services::new(&format!("actor-{}", id), &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
        let sender = services.tuple_sender(id, incarnation, shutdown.clone())?;
        let weights = services.weights_subscriber()?;
        let env = WorldEnv::new(&cfg.world)?;
        let client: Option<Box<dyn MapSource>> =
            if cfg.actor.use_annotator { Some(Box::new(services.affordance_client(id, env.task_index())?)) } else { None };
        let state = cfg.run.dir.join("state").join(format!("actor-{}.json", id));
        let shaping = Shaping::new(client, state, &cfg, env.target_class());
        let rng = rand::rngs::StdRng::seed_from_u64(cfg.run.seed ^ (u64::from(id) << 32) ^ incarnation);
        let acting = Acting::new(&cfg);
        let prefill = cfg.learner.prefill_steps / cfg.actor.count as u64;
        let earlier_steps = shaping.state.env_steps;
        let stats = ActorStats { actor: id, incarnation, restored_threshold_samples: shaping.state.threshold.stats.count, ..Default::default() };
        if earlier_steps > 0 {
            let t = &shaping.state.threshold;
            tracing::info!(actor = id, earlier_steps, samples = t.stats.count, threshold = t.threshold(), "restored this actor's state");
        }
        let max_steps = budget_share(cli.max_steps, cfg.run.max_env_steps, cfg.actor.count);
        let now = Instant::now();
        Ok(Self {
            use_maps: cfg.actor.use_annotator,
            cfg,
            id: id,
            max_steps,
            services,
            sender,
            weights,
            env,
            shaping,
            fake: FakeLong::new(cli.fake_long_every),
            rng,
            acting,
            prefill,
            stats,
            earlier_steps,
            stats_file,
            shutdown,
            metrics: None,
            started: now,
            last_stats: now,
            last_log: now,
        })
    }

    pub fn budget_spent(&self) -> bool {
        self.max_steps > 0 && self.earlier_steps + self.stats.env_steps >= self.max_steps
    }

    /// One record per finished episode, against this actor's env steps over all its incarnations.
    pub fn log_episode(&mut self) -> Result<()> {
        let dir = actor_metrics_dir(&self.cfg.run.dir, self.id);
        let log = match &mut self.metrics {
            Some(log) => log,
            None => self.metrics.insert(MetricsLog::open(&dir)?),
        };
        let t = &self.shaping.state.threshold;
        log.log("actor", self.earlier_steps + self.stats.env_steps, &[("jump_threshold", t.threshold()), ("threshold_samples", t.stats.count as f64)])?;
        log.flush().with_context(|| format!("cannot write the metrics in {}", dir.display()))
    }

    fn save_state(&mut self) -> Result<()> {
        self.shaping.state.env_steps = self.earlier_steps + self.stats.env_steps;
        self.shaping.save()
    }

    /// Between steps: newer policy weights, counters on disk, a log line now and then.
    pub fn housekeeping(&mut self) -> Result<()> {
        if let Some((v, blob)) = self.weights.poll()? {
            match self.acting.load(v, &blob) {
                Ok(()) => self.stats.weights_version = v,
                Err(e) => tracing::warn!(version = v, "refused a weights blob: {e:#}"),
            }
        }
        if self.last_stats.elapsed() >= STATS_PERIOD {
            self.services.maybe_cleanup();
            self.save_state()?;
            self.refresh();
            write_json(&self.stats_file, &self.stats).with_context(|| format!("cannot write {}", self.stats_file.display()))?;
            self.last_stats = Instant::now();
        }
        if self.last_log.elapsed() >= LOG_PERIOD {
            let s = &self.stats;
            tracing::info!(actor = self.id, steps = s.env_steps, episodes = s.episodes, sps = format!("{:.0}", s.steps_per_sec), "acting");
            self.last_log = Instant::now();
        }
        Ok(())
    }

    fn refresh(&mut self) {
        let (s, tx) = (&mut self.stats, &self.sender.stats);
        s.sent_short = tx.sent[1];
        s.sent_long = tx.sent[2];
        s.sent_patch = tx.sent[3];
        s.sent_in_slots = tx.in_slots;
        s.send_retries = tx.retries;
        s.jump_threshold = self.shaping.state.threshold.threshold();
        s.steps_per_sec = s.env_steps as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
    }
}

/// An actor's env-step budget: `--max-steps` when given, else its share of the run's total
/// (rounded up, so the actors together never fall short of it); 0 = no end.
fn budget_share(given: u64, run_total: u64, actors: usize) -> u64 {
    if given > 0 { given } else { run_total.div_ceil(actors.max(1) as u64) }
}

#[cfg(test)]
mod tests {
    #[test]
    fn budget_share_prefers_the_flag_then_splits_the_run_total() {
        assert_eq!(super::budget_share(500, 30_000, 2), 500);
        assert_eq!(super::budget_share(0, 30_000, 2), 15_000);
        assert_eq!(super::budget_share(0, 30_001, 2), 15_001);
        assert_eq!(super::budget_share(0, 0, 3), 0);
    }
}
