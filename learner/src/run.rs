//! The learner's service loop: tuples in (into the replay), weights out; training runs on a thread
//! of its own (train.rs) so an update never stalls the receive path.

use crate::checkpoint;
use crate::cli::Cli;
use crate::ingest::Ingest;
use crate::replay::Replay;
use crate::train::{admitted_env_steps, Shared, Trainer};
use crate::writer::EpisodeWriter;
use anyhow::{Context, Result};
use common::episode_file::{list_episodes, read_episode};
use common::service::{idle, Services, TupleReceiver};
use common::shutdown::Shutdown;
use common::stats::write_json;
use std::path::Path;
use std::sync::atomic::Ordering;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

const LOG_PERIOD: Duration = Duration::from_secs(5);
const STATS_PERIOD: Duration = Duration::from_secs(1);
const ARENA_PERIOD: Duration = Duration::from_millis(50);
/// Messages handled between two looks at the clock and the finished-episode list.
const DRAIN_BATCH: usize = 1024;

pub fn serve(cli: Cli) -> Result<()> {
    let cfg = cli.config.load()?;
    nets::alloc::tune_for_training();
    tch::set_num_threads(cfg.learner.torch_threads as i32);
    let shutdown = Shutdown::install()?;
    let stats_file = cli.stats_file.clone().unwrap_or_else(|| cfg.run.dir.join("stats").join("learner.json"));
    let episodes_dir = cfg.run.dir.join("episodes");
    let checkpoint_dir = cfg.run.checkpoint_dir();
    std::fs::create_dir_all(&cfg.run.dir).with_context(|| format!("cannot create run dir {}", cfg.run.dir.display()))?;
    std::fs::write(cfg.run.dir.join("config.toml"), cfg.to_toml())?;

    let replay = if cfg.transport.shared_slots {
        let slots = shared_slots(&cfg);
        Replay::with_shared_slots(cfg.replay.capacity_steps, slots, cfg.actor.count, rand::random::<u64>())?
    } else {
        Replay::new(cfg.replay.capacity_steps)
    };
    let shared = Arc::new(Shared { replay: Mutex::new(replay), counters: Default::default() });
    let mut reloaded_steps = 0;
    if cli.reload || cli.resume {
        let mut replay = shared.replay.lock().expect("replay lock");
        let n = reload(&mut replay, &episodes_dir)?;
        reloaded_steps = replay.num_steps() as u64;
        tracing::info!(episodes = n, steps = reloaded_steps, "replay reloaded from MCAP");
        drop(replay);
    }
    if cli.resume && checkpoint::exists(&checkpoint_dir) {
        let state = checkpoint::load_state(&checkpoint_dir)?;
        // Episodes that finished after the last checkpoint are on disk too: count their steps.
        let env_steps = state.env_steps.max(reloaded_steps);
        shared.counters.env_steps.store(env_steps, Ordering::Relaxed);
        tracing::info!(updates = state.updates, env_steps, checkpoint_env_steps = state.env_steps, "resuming");
    }
    let mut services = Services::new("learner", &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
    // Announced before the tuple subscriber exists, so that actors starting with this learner
    // write into its slots from their first tuple.
    let info = {
        let mut replay = shared.replay.lock().expect("replay lock");
        replay.grant();
        replay.arena_info()
    };
    let arena = match info {
        Some(info) => {
            let p = services.arena_publisher()?;
            p.publish(info)?;
            Some(p)
        }
        None => None,
    };
    let mut rx = services.tuple_receiver()?;
    let mut weights = services.weights_publisher()?;
    let writer = if cfg.learner.save_episodes { Some(EpisodeWriter::start(episodes_dir.clone(), crate::writer::episode_metrics_dir(&cfg.run.dir))?) } else { None };
    let mut ingest = Ingest::default();

    let (weights_tx, weights_rx) = mpsc::channel();
    let trainer = {
        let t = Trainer {
            cfg: cfg.clone(),
            shared: shared.clone(),
            weights_tx,
            shutdown: shutdown.clone(),
            checkpoint_dir: checkpoint_dir.clone(),
            resume: cli.resume,
        };
        let stop = shutdown.clone();
        std::thread::Builder::new().name("trainer".into()).spawn(move || {
            let r = t.run();
            if r.is_err() {
                // A trainer that died must take the process down with it, not leave actors waiting.
                stop.request();
            }
            r
        })?
    };
    tracing::info!(prefix = services.prefix(), actors = cfg.actor.count, torch_threads = cfg.learner.torch_threads, "learner serving");

    let (mut last_log, mut last_stats, mut last_arena) = (Instant::now(), Instant::now(), Instant::now() - ARENA_PERIOD);
    let mut announced_at = 0;
    let mut last_total = 0;
    let mut idle_spins = 0u32;
    let mut was_waiting = false;
    while !shutdown.requested() {
        // The rate limiter: past what the train ratio admits, leave tuples queued so actors wait.
        let updates = shared.counters.updates.load(Ordering::Relaxed);
        let admitted = admitted_env_steps(&cfg, updates);
        let env_steps = shared.counters.env_steps.load(Ordering::Relaxed);
        let n = if env_steps < admitted {
            let mut replay = shared.replay.lock().expect("replay lock");
            let n = drain_counted(&mut rx, &mut ingest, &mut replay, &shared)?;
            if let Some(w) = &writer {
                let steps = shared.counters.env_steps.load(Ordering::Relaxed);
                for id in replay.take_finished() {
                    if let Some(ep) = replay.export_episode(id) {
                        w.submit(ep, steps)?;
                    }
                }
            }
            was_waiting = false;
            n
        } else {
            if !was_waiting {
                tracing::debug!(env_steps, updates, "actors ahead of the train ratio: waiting for updates");
                was_waiting = true;
            }
            0
        };
        while let Ok((version, blob)) = weights_rx.try_recv() {
            let v = weights.publish(&blob)?;
            ingest.stats.weights_version = v;
            tracing::debug!(version = v, updates = version, bytes = blob.len(), "policy weights broadcast");
        }
        idle(&mut idle_spins, n);
        // Often, so that a starting actor writes into the slots after a moment, not a second;
        // at once when whole tuples arrive (some actor has not seen the announcement).
        if let Some(a) = arena.as_ref().filter(|_| last_arena.elapsed() >= ARENA_PERIOD || ingest.whole != announced_at) {
            a.update_connections();
            (last_arena, announced_at) = (Instant::now(), ingest.whole);
        }
        if last_stats.elapsed() >= STATS_PERIOD {
            services.maybe_cleanup();
            weights.update_connections();
            let mut replay = shared.replay.lock().expect("replay lock");
            ingest.truncate_abandoned(&mut replay, Instant::now());
            fill_stats(&mut ingest, &replay, &shared, last_stats.elapsed(), &mut last_total);
            drop(replay);
            write_json(&stats_file, &ingest.stats)?;
            last_stats = Instant::now();
        }
        if last_log.elapsed() >= LOG_PERIOD {
            tracing::info!(
                per_actor = ingest.per_actor_summary(),
                env_steps = shared.counters.env_steps.load(Ordering::Relaxed),
                updates = shared.counters.updates.load(Ordering::Relaxed),
                replay_steps = ingest.stats.replay_steps,
                tuples_per_s = format!("{:.0}", ingest.stats.tuples_per_sec),
                "tuples received"
            );
            last_log = Instant::now();
        }
    }
    let trained = trainer.join().map_err(|_| anyhow::anyhow!("the trainer thread panicked"))?;
    // Flush: what is queued, then every episode still in progress, so nothing received is lost.
    // The tuples the rate limiter left queued count as env steps too.
    let mut replay = shared.replay.lock().expect("replay lock");
    while drain_counted(&mut rx, &mut ingest, &mut replay, &shared)? > 0 {}
    if let Some(w) = writer {
        let steps = shared.counters.env_steps.load(Ordering::Relaxed);
        for id in replay.take_finished().into_iter().chain(replay.in_progress().collect::<Vec<_>>()) {
            if let Some(ep) = replay.export_episode(id) {
                w.submit(ep, steps)?;
            }
        }
        ingest.stats.episodes_written = w.finish()?;
    }
    fill_stats(&mut ingest, &replay, &shared, last_stats.elapsed(), &mut last_total);
    ingest.stats.replay_digest = replay.digest();
    write_json(&stats_file, &ingest.stats)?;
    tracing::info!(per_actor = ingest.per_actor_summary(), replay_steps = replay.num_steps(), "learner stopped");
    trained.context("training failed")
}

/// One drain of the tuple queue into the replay; every short tuple received is an env step.
fn drain_counted(rx: &mut TupleReceiver, ingest: &mut Ingest, replay: &mut Replay, shared: &Shared) -> Result<usize> {
    let before = ingest.short_tuples();
    let n = rx.drain(DRAIN_BATCH, |h, m| ingest.handle(h, m, replay))?;
    replay.grant();
    shared.counters.env_steps.fetch_add(ingest.short_tuples() - before, Ordering::Relaxed);
    Ok(n)
}

/// Slots per pool: the capacity, what actors may hold granted, and the episodes the replay keeps
/// past its capacity because they are still in progress (one per actor incarnation, dead ones
/// included, each up to the longest episode).
fn shared_slots(cfg: &common::config::Config) -> usize {
    let longest = if cfg.world.max_steps > 0 { cfg.world.max_steps as usize } else { 2000 };
    let a = cfg.actor.count;
    cfg.replay.capacity_steps + a * common::service::RING + (2 * a + 8) * longest
}

fn fill_stats(ingest: &mut Ingest, replay: &Replay, shared: &Shared, dt: Duration, last_total: &mut u64) {
    let total = ingest.total();
    ingest.stats.tuples_per_sec = (total - *last_total) as f64 / dt.as_secs_f64().max(1e-9);
    *last_total = total;
    ingest.stats.replay_steps = replay.num_steps() as u64;
    ingest.stats.replay_episodes = replay.num_episodes() as u64;
    ingest.stats.env_steps = shared.counters.env_steps.load(Ordering::Relaxed);
    ingest.stats.updates = shared.counters.updates.load(Ordering::Relaxed);
}

fn reload(replay: &mut Replay, dir: &Path) -> Result<usize> {
    if !dir.exists() {
        return Ok(0);
    }
    let files = list_episodes(dir)?;
    for f in &files {
        let ep = read_episode(f)?;
        replay.import_episode(&ep).with_context(|| format!("cannot load {} into the replay", f.display()))?;
    }
    Ok(files.len())
}

/// `learner digest DIR`: the replay digest of a directory of episodes, as JSON on stdout.
pub fn digest(dir: &Path) -> Result<()> {
    let mut replay = Replay::new(usize::MAX / 2);
    let n = reload(&mut replay, dir)?;
    println!("{}", serde_json::json!({ "episodes": n, "steps": replay.num_steps(), "digest": replay.digest() }));
    Ok(())
}
