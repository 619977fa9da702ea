//! The actor's main loop: reset/step the environment, build D_t in shared memory, send it.

use crate::cli::Cli;
use crate::env::{Environment, WorldEnv};
use crate::policy::Acting;
use crate::shaping::Shaping;
use anyhow::{Context, Result};
use common::service::Services;
use common::shutdown::Shutdown;
use common::stats::{write_json, ActorStats};
use common::tuple::{flags, LabelPatch, LongTuple, ShortTuple, StepKey, JUMP_ACTION, MAP_BYTES, NO_ACTION, OBS_H, OBS_W};
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};

const STATS_PERIOD: Duration = Duration::from_secs(1);
const LOG_PERIOD: Duration = Duration::from_secs(10);

pub fn run(cli: Cli) -> Result<()> {
    let cfg = cli.config.load()?;
    let shutdown = Shutdown::install()?;
    let stats_file = cli.stats_file.clone().unwrap_or_else(|| cfg.run.dir.join("stats").join(format!("actor-{}.json", cli.id)));
    // A fresh incarnation id per process start keeps a restarted actor's episodes and sequence
    // numbers apart from those of the run it replaces.
    let incarnation = rand::rng().random::<u64>();
    let mut services = Services::new(&format!("actor-{}", cli.id), &cfg.service_prefix(), cfg.actor.count, &cfg.transport)?;
    let mut sender = services.tuple_sender(cli.id, incarnation, shutdown.clone())?;
    let mut weights = services.weights_subscriber()?;
    let mut env = WorldEnv::new(&cfg.world)?;
    let mut shaping = if cfg.actor.use_annotator {
        let client = services.affordance_client(cli.id, env.task_index())?;
        let state = cfg.run.dir.join("state").join(format!("actor-{}.json", cli.id));
        Some(Shaping::new(client, state, cfg.behaviour.gamma))
    } else {
        None
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(cfg.run.seed ^ (u64::from(cli.id) << 32) ^ incarnation);
    let mut acting = Acting::new(&cfg);
    // The reference's prefill: uniform random actions for the first prefill steps (shared out).
    let prefill = cfg.learner.prefill_steps / cfg.actor.count as u64;
    let mut stats = ActorStats { actor: cli.id, incarnation, ..Default::default() };
    tracing::info!(actor = cli.id, task = %cfg.world.task, prefix = services.prefix(), "actor started");

    let started = Instant::now();
    let (mut last_stats, mut last_log) = (Instant::now(), Instant::now());
    let mut fake = FakeLong::new(cli.fake_long_every);
    'episodes: while !shutdown.requested() {
        let episode: u64 = rng.random();
        let world_seed = cfg.run.seed.wrapping_mul(1_000_003) ^ (u64::from(cli.id) << 40) ^ stats.episodes;
        env.reset(world_seed)?;
        let mut key = StepKey { episode, actor: cli.id, step: 0 };
        let mut prev_action = NO_ACTION;
        let mut step_flags = flags::IS_FIRST;
        let mut reward = 0.0;
        loop {
            let is_last = step_flags & flags::IS_LAST != 0;
            // M_t, the intrinsic reward and the jump decision come from the annotator's map.
            let maps = match shaping.as_mut() {
                Some(sh) => {
                    let (rgb, w, h) = env.frame();
                    let m = match sh.step(rgb, w, h, &shutdown) {
                        Ok(m) => m,
                        Err(_) if shutdown.requested() => break 'episodes,
                        Err(e) => return Err(e),
                    };
                    let mut done = sh.resolve(key.step, m.score, reward + m.intrinsic);
                    if is_last {
                        done.extend(sh.give_up(env.max_steps()));
                    }
                    for r in done {
                        sender.send(&LabelPatch {
                            key: StepKey { step: r.step, ..key },
                            delta: r.delta as f32,
                            g: r.g as f32,
                            flags: if r.resolved { flags::IS_CALCULATED } else { flags::UNRESOLVED },
                            _pad: 0,
                        })?;
                    }
                    Some(m)
                }
                None => {
                    if let Some(p) = fake.due_patch(key.step, is_last) {
                        sender.send(&p)?;
                    }
                    None
                }
            };
            let real_zoom = maps.as_ref().is_some_and(|m| m.zoomed.is_some()) && !is_last;
            let zoom = real_zoom || (maps.is_none() && !is_last && fake.attach_at(key.step));
            let obs = env.obs();
            let sent = sender.send_with(|t: &mut ShortTuple| {
                t.key = key;
                t.obs.copy_from_slice(obs);
                t.action = prev_action;
                t.flags = step_flags | if zoom { flags::IS_ZOOMED | flags::JUMP } else { 0 };
                t.reward = reward;
                t.delta = 1.0;
                t.g = reward;
                if let Some(m) = &maps {
                    t.affordance.copy_from_slice(&m.map);
                    t.intrinsic = m.intrinsic;
                    t.score = m.score;
                }
            });
            if let Err(e) = sent {
                if shutdown.requested() {
                    break 'episodes;
                }
                return Err(e);
            }
            if real_zoom {
                let z = maps.as_ref().and_then(|m| m.zoomed.as_ref()).expect("zoomed");
                sender.send_with(|t: &mut LongTuple| {
                    t.key = key;
                    t.obs.copy_from_slice(&z.obs);
                    t.affordance.copy_from_slice(&z.map);
                    t.action = JUMP_ACTION;
                    // r′ is the env reward of step t (reference `reward_on_zoomed`).
                    t.reward = reward;
                    t.intrinsic = z.intrinsic;
                    t.score = z.score;
                    t.delta = env.max_steps() as f32;
                })?;
                stats.long_tuples += 1;
                if let Some(sh) = shaping.as_mut() {
                    sh.add_pair(key.step, z.score);
                }
            } else if zoom {
                let long = fake.make_long(key, obs, reward);
                sender.send(&long)?;
            }
            stats.jump_steps += u64::from(zoom);
            if is_last || shutdown.requested() {
                break;
            }
            let action = if acting.ready() && stats.env_steps >= prefill {
                let map = maps.as_ref().map_or(&[0u8; MAP_BYTES][..], |m| &m.map[..]);
                let prev = (prev_action != NO_ACTION).then_some(prev_action);
                stats.policy_steps += 1;
                acting.act(env.obs(), map, reward, prev)?
            } else {
                rng.random_range(0..env.num_actions())
            };
            let out = env.step(action).with_context(|| format!("env step {} of actor {}", key.step, cli.id))?;
            stats.env_steps += 1;
            key.step += 1;
            prev_action = action;
            reward = out.reward;
            step_flags = 0;
            if out.done || (cli.max_steps > 0 && stats.env_steps >= cli.max_steps) {
                step_flags |= flags::IS_LAST;
            }
            if out.terminal {
                step_flags |= flags::IS_TERMINAL;
            }
            if out.success {
                step_flags |= flags::SUCCESS;
                stats.successes += 1;
            }
            if let Some((v, blob)) = weights.poll()? {
                match acting.load(v, &blob) {
                    Ok(()) => stats.weights_version = v,
                    Err(e) => tracing::warn!(version = v, "refused a weights blob: {e:#}"),
                }
            }
            if last_stats.elapsed() >= STATS_PERIOD {
                services.maybe_cleanup();
                if let Some(sh) = &shaping {
                    sh.save()?;
                    stats.jump_threshold = sh.state.threshold.threshold();
                }
                refresh(&mut stats, &sender, started);
                write_json(&stats_file, &stats).with_context(|| format!("cannot write {}", stats_file.display()))?;
                last_stats = Instant::now();
            }
            if last_log.elapsed() >= LOG_PERIOD {
                tracing::info!(actor = cli.id, steps = stats.env_steps, episodes = stats.episodes, sps = format!("{:.0}", stats.steps_per_sec), "acting");
                last_log = Instant::now();
            }
        }
        stats.episodes += 1;
        if cli.max_steps > 0 && stats.env_steps >= cli.max_steps {
            break;
        }
    }
    refresh(&mut stats, &sender, started);
    if let Some(sh) = &shaping {
        sh.save()?;
    }
    write_json(&stats_file, &stats)?;
    tracing::info!(actor = cli.id, steps = stats.env_steps, sent_short = stats.sent_short, "actor stopped");
    Ok(())
}

fn refresh(stats: &mut ActorStats, sender: &common::service::TupleSender, started: Instant) {
    stats.sent_short = sender.stats.sent[1];
    stats.sent_long = sender.stats.sent[2];
    stats.sent_patch = sender.stats.sent[3];
    stats.send_retries = sender.stats.retries;
    stats.steps_per_sec = stats.env_steps as f64 / started.elapsed().as_secs_f64().max(1e-9);
}

/// Until the affordance-driven long-term tuples land, this exercises the same path: a centre zoom of
/// o_t every K steps, resolved K/2 steps later (or marked unresolved when the episode ends first).
struct FakeLong {
    every: u32,
    pending: Option<(StepKey, u32)>,
}

impl FakeLong {
    fn new(every: u32) -> Self {
        Self { every, pending: None }
    }
    fn attach_at(&mut self, step: u32) -> bool {
        self.every > 0 && self.pending.is_none() && step % self.every == self.every / 2
    }
    fn make_long(&mut self, key: StepKey, obs: &[u8], reward: f32) -> LongTuple {
        let mut t: LongTuple = bytemuck::Zeroable::zeroed();
        t.key = key;
        centre_zoom(obs, &mut t.obs);
        t.action = JUMP_ACTION;
        t.reward = reward;
        t.delta = 1000.0;
        self.pending = Some((key, key.step + (self.every / 2).max(1)));
        t
    }
    fn due_patch(&mut self, step: u32, is_last: bool) -> Option<LabelPatch> {
        let (key, due) = self.pending?;
        if step < due && !is_last {
            return None;
        }
        self.pending = None;
        let resolved = step >= due;
        Some(LabelPatch {
            key,
            delta: if resolved { (due - key.step) as f32 } else { 1000.0 },
            g: 0.0,
            flags: if resolved { flags::IS_CALCULATED } else { flags::UNRESOLVED },
            _pad: 0,
        })
    }
}

/// Crop the centre 50 % of a 64×64 RGB image and resize it back (nearest, test hook only).
fn centre_zoom(src: &[u8], dst: &mut [u8]) {
    for y in 0..OBS_H {
        for x in 0..OBS_W {
            let (sy, sx) = (OBS_H / 4 + y / 2, OBS_W / 4 + x / 2);
            let (d, s) = ((y * OBS_W + x) * 3, (sy * OBS_W + sx) * 3);
            dst[d..d + 3].copy_from_slice(&src[s..s + 3]);
        }
    }
}
