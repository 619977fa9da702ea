//! The learner's service loop.

use crate::cli::Cli;
use crate::ingest::Ingest;
use crate::replay::Replay;
use crate::writer::EpisodeWriter;
use anyhow::{Context, Result};
use common::episode_file::{list_episodes, read_episode};
use common::service::{idle, Services};
use common::shutdown::Shutdown;
use common::stats::write_json;
use std::path::Path;
use std::time::{Duration, Instant};

const LOG_PERIOD: Duration = Duration::from_secs(5);
const STATS_PERIOD: Duration = Duration::from_secs(1);
/// Messages handled between two looks at the clock and the finished-episode list.
const DRAIN_BATCH: usize = 1024;

pub fn serve(cli: Cli) -> Result<()> {
    let cfg = cli.config.load()?;
    tch::set_num_threads(cfg.learner.torch_threads as i32);
    let shutdown = Shutdown::install()?;
    let stats_file = cli.stats_file.clone().unwrap_or_else(|| cfg.run.dir.join("stats").join("learner.json"));
    let episodes_dir = cfg.run.dir.join("episodes");
    std::fs::create_dir_all(&cfg.run.dir).with_context(|| format!("cannot create run dir {}", cfg.run.dir.display()))?;
    std::fs::write(cfg.run.dir.join("config.toml"), cfg.to_toml())?;

    let mut replay = Replay::new(cfg.replay.capacity_steps);
    if cli.reload {
        let n = reload(&mut replay, &episodes_dir)?;
        tracing::info!(episodes = n, steps = replay.num_steps(), "replay reloaded from MCAP");
    }
    let mut services = Services::new("learner", &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
    let mut rx = services.tuple_receiver()?;
    let _weights = services.weights_publisher()?;
    let writer = if cfg.learner.save_episodes { Some(EpisodeWriter::start(episodes_dir.clone())?) } else { None };
    let mut ingest = Ingest::default();
    tracing::info!(prefix = services.prefix(), actors = cfg.actor.count, torch_threads = cfg.learner.torch_threads, "learner serving");

    let (mut last_log, mut last_stats) = (Instant::now(), Instant::now());
    let mut last_total = 0;
    let mut idle_spins = 0u32;
    while !shutdown.requested() {
        let n = rx.drain(DRAIN_BATCH, |h, m| ingest.handle(h, m, &mut replay))?;
        if let Some(w) = &writer {
            for id in replay.take_finished() {
                if let Some(ep) = replay.export_episode(id) {
                    w.submit(ep)?;
                }
            }
        }
        idle(&mut idle_spins, n);
        if last_stats.elapsed() >= STATS_PERIOD {
            services.maybe_cleanup();
            fill_stats(&mut ingest, &replay, last_stats.elapsed(), &mut last_total);
            write_json(&stats_file, &ingest.stats)?;
            last_stats = Instant::now();
        }
        if last_log.elapsed() >= LOG_PERIOD {
            tracing::info!(
                per_actor = ingest.per_actor_summary(),
                replay_steps = replay.num_steps(),
                episodes = replay.num_episodes(),
                tuples_per_s = format!("{:.0}", ingest.stats.tuples_per_sec),
                "tuples received"
            );
            last_log = Instant::now();
        }
    }
    // Flush: what is queued, then every episode still in progress, so nothing received is lost.
    while rx.drain(DRAIN_BATCH, |h, m| ingest.handle(h, m, &mut replay))? > 0 {}
    if let Some(w) = writer {
        for id in replay.take_finished().into_iter().chain(replay.in_progress()) {
            if let Some(ep) = replay.export_episode(id) {
                w.submit(ep)?;
            }
        }
        ingest.stats.episodes_written = w.finish()?;
    }
    fill_stats(&mut ingest, &replay, last_stats.elapsed(), &mut last_total);
    ingest.stats.replay_digest = replay.digest();
    write_json(&stats_file, &ingest.stats)?;
    tracing::info!(per_actor = ingest.per_actor_summary(), replay_steps = replay.num_steps(), "learner stopped");
    Ok(())
}

fn fill_stats(ingest: &mut Ingest, replay: &Replay, dt: Duration, last_total: &mut u64) {
    let total = ingest.total();
    ingest.stats.tuples_per_sec = (total - *last_total) as f64 / dt.as_secs_f64().max(1e-9);
    *last_total = total;
    ingest.stats.replay_steps = replay.num_steps() as u64;
    ingest.stats.replay_episodes = replay.num_episodes() as u64;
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
    println!(
        "{}",
        serde_json::json!({ "episodes": n, "steps": replay.num_steps(), "digest": replay.digest() })
    );
    Ok(())
}
