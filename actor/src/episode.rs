//! One episode: per step, the maps and rewards of o_t, D_t in shared memory, the long-term tuple
//! D′ when the jump flag is set, and the Δ′/G′ patches of pairs that resolve.

use crate::env::Environment;
use crate::run::Actor;
use crate::shaping::{Frame, StepMaps};
use anyhow::{Context, Result};
use common::tuple::{flags, LabelPatch, LongTuple, ShortTuple, StepKey, JUMP_ACTION, MAP_BYTES, NO_ACTION};
use rand::Rng;
use std::time::Instant;

/// How an episode's step loop ended.
enum Stop {
    Done,
    Shutdown,
}

/// Time a closure into one of the actor's counters.
fn timed<T>(secs: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    *secs += t.elapsed().as_secs_f64();
    out
}

impl Actor {
    pub fn episode(&mut self, world_seed: u64) -> Result<()> {
        timed(&mut self.stats.secs_world, || self.env.reset(world_seed))?;
        self.shaping.reset();
        let stop = self.steps()?;
        if matches!(stop, Stop::Done) {
            self.stats.episodes += 1;
            self.log_episode()?;
        }
        Ok(())
    }

    fn maps(&mut self) -> Result<StepMaps> {
        let (rgb, w, h) = self.env.frame();
        let f = Frame { rgb, semantic: self.env.semantic(), width: w, height: h };
        let t = Instant::now();
        let m = self.shaping.step(&f, &self.shutdown);
        self.stats.secs_annotator += t.elapsed().as_secs_f64();
        m
    }

    fn send_patch(&mut self, key: StepKey, step: u32, delta: f64, g: f64, resolved: bool) -> Result<()> {
        let patch = LabelPatch {
            key: StepKey { step, ..key },
            delta: delta as f32,
            g: g as f32,
            flags: if resolved { flags::IS_CALCULATED } else { flags::UNRESOLVED },
            _pad: 0,
        };
        timed(&mut self.stats.secs_send, || self.sender.send(&patch))
    }

    fn steps(&mut self) -> Result<Stop> {
        let mut key = StepKey { episode: self.rng.random(), actor: self.id, step: 0 };
        let mut prev_action = NO_ACTION;
        let mut step_flags = flags::IS_FIRST;
        let mut reward = 0.0f32;
        // Past done, waiting for pending pairs (reference): no new pairs, no second success.
        let mut extending = 0u32;
        loop {
            let maps = match self.maps() {
                Ok(m) => m,
                Err(_) if self.shutdown.requested() => return Ok(Stop::Shutdown),
                Err(e) => return Err(e),
            };
            let mut resolved = self.shaping.resolve(key.step, maps.score, reward + maps.shaping);
            if extending > 0 && !self.shaping.has_pending() {
                step_flags |= flags::IS_LAST;
            }
            let is_last = step_flags & flags::IS_LAST != 0;
            if is_last {
                resolved.extend(self.shaping.give_up(self.env.max_steps()));
            }
            for r in resolved {
                self.send_patch(key, r.step, r.delta, r.g, r.resolved)?;
            }
            if !self.use_maps {
                if let Some(p) = self.fake.due_patch(key.step, is_last) {
                    timed(&mut self.stats.secs_send, || self.sender.send(&p))?;
                }
            }
            let may_jump = !is_last && extending == 0;
            let zoomed = maps.zoomed.as_ref().filter(|_| may_jump);
            let fake_zoom = !self.use_maps && may_jump && self.fake.attach_at(key.step);
            let zoom_flags = match zoomed {
                Some(z) => flags::IS_ZOOMED | if z.jump { flags::JUMP } else { 0 },
                None if fake_zoom => flags::IS_ZOOMED | flags::JUMP,
                None => 0,
            };
            let obs = self.env.obs();
            let t = Instant::now();
            let sent = self.sender.send_with(|t: &mut ShortTuple| {
                t.key = key;
                t.obs.copy_from_slice(obs);
                t.action = prev_action;
                t.flags = step_flags | zoom_flags;
                t.reward = reward;
                t.delta = 1.0;
                t.g = reward;
                t.affordance.copy_from_slice(&maps.map);
                t.intrinsic = maps.shaping;
                t.score = maps.score;
            });
            self.stats.secs_send += t.elapsed().as_secs_f64();
            if let Err(e) = sent {
                return if self.shutdown.requested() { Ok(Stop::Shutdown) } else { Err(e) };
            }
            if let Some(z) = zoomed {
                let max_steps = self.env.max_steps() as f32;
                timed(&mut self.stats.secs_send, || {
                    self.sender.send_with(|t: &mut LongTuple| {
                        t.key = key;
                        t.obs.copy_from_slice(&z.obs);
                        t.affordance.copy_from_slice(&z.map);
                        t.action = JUMP_ACTION;
                        // r′ is the env reward of step t (reference `reward_on_zoomed`).
                        t.reward = reward;
                        t.intrinsic = z.shaping;
                        t.score = z.score;
                        t.delta = max_steps;
                    })
                })?;
                self.stats.long_tuples += 1;
                self.shaping.add_pair(key.step, z.score);
            } else if fake_zoom {
                let long = self.fake.make_long(key, self.env.obs(), reward);
                timed(&mut self.stats.secs_send, || self.sender.send(&long))?;
            }
            self.stats.jump_steps += u64::from(zoom_flags & flags::JUMP != 0);
            if is_last {
                return Ok(Stop::Done);
            }
            if self.shutdown.requested() {
                return Ok(Stop::Shutdown);
            }
            let action = self.act(&maps.map, reward, prev_action)?;
            let out = timed(&mut self.stats.secs_world, || {
                if extending > 0 {
                    self.env.step_past_done(action)
                } else {
                    self.env.step(action)
                }
            })
            .with_context(|| format!("env step {} of actor {}", key.step, self.id))?;
            self.stats.env_steps += 1;
            key.step += 1;
            prev_action = action;
            reward = out.reward;
            step_flags = 0;
            if extending > 0 {
                extending += 1;
                self.stats.extended_steps += 1;
                // A pair that waited max steps is given up, as the reference times it out.
                if out.terminal || extending > self.env.max_steps() || self.budget_spent() {
                    step_flags |= flags::IS_LAST;
                }
            } else {
                let ended = out.done || self.budget_spent();
                let extend = self.cfg.actor.extend_past_done && out.done && !out.terminal && self.shaping.has_pending();
                if extend && !self.budget_spent() {
                    extending = 1;
                } else if ended {
                    step_flags |= flags::IS_LAST;
                }
                if out.success {
                    step_flags |= flags::SUCCESS;
                    self.stats.successes += 1;
                }
            }
            if out.is_terminal(self.cfg.actor.terminal_on_success) {
                step_flags |= flags::IS_TERMINAL;
            }
            self.housekeeping()?;
        }
    }

    /// a_t: the random prefill, then the learned policy once weights have arrived. The prefill
    /// counts this actor's earlier incarnations: a restarted actor (after a crash or `--resume`)
    /// must not feed the replay another share of random steps.
    fn act(&mut self, map: &[u8], reward: f32, prev_action: u32) -> Result<u32> {
        let prefill = self.earlier_steps + self.stats.env_steps < self.prefill;
        if prefill || !self.acting.ready() {
            self.stats.prefill_steps += u64::from(prefill);
            return Ok(self.rng.random_range(0..self.env.num_actions()));
        }
        let map = if map.len() == MAP_BYTES { map } else { &[0u8; MAP_BYTES][..] };
        let prev = (prev_action != NO_ACTION).then_some(prev_action);
        self.stats.policy_steps += 1;
        let t = Instant::now();
        let a = self.acting.act(self.env.obs(), map, reward, prev);
        self.stats.secs_policy += t.elapsed().as_secs_f64();
        a
    }
}
