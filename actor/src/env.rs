//! The environment seen by the actor loop; the built-in world is the default adapter (MineDojo or
//! other external environments plug in behind the same trait).

use anyhow::{Context, Result};
use common::config::WorldSection;
use common::tuple::OBS_BYTES;

pub struct StepResult {
    pub reward: f32,
    pub done: bool,
    /// Death: the only end that sets c_t = 0 (success and time-outs do not).
    pub terminal: bool,
    pub success: bool,
}

impl StepResult {
    /// c_t = 0 for this step: death, and with `actor.terminal_on_success` a success too. A
    /// time-out never is (the episode could have gone on).
    pub fn is_terminal(&self, terminal_on_success: bool) -> bool {
        self.terminal || (self.success && terminal_on_success)
    }
}

pub trait Environment {
    /// Start an episode in the world made from `seed`; the agent observation is then in `obs()`.
    fn reset(&mut self, seed: u64) -> Result<()>;
    fn step(&mut self, action: u32) -> Result<StepResult>;
    /// A step in the same world after done (`actor.extend_past_done`); reward 0, `done` stays set.
    fn step_past_done(&mut self, action: u32) -> Result<StepResult>;
    /// o_t, 64×64×3 RGB.
    fn obs(&self) -> &[u8];
    /// The frame at render resolution (RGB, width, height): what the annotator maps.
    fn frame(&self) -> (&[u8], usize, usize);
    /// The frame's semantic classes (H×W at render resolution), read only by the r_clip stand-in.
    fn semantic(&self) -> &[u8];
    /// The semantic class of the task's target.
    fn target_class(&self) -> u8;
    /// The task's max steps (Δ′ of a pair that never resolves).
    fn max_steps(&self) -> u32;
    /// The task's index in the world's task table (the instruction the annotator scores against).
    fn task_index(&self) -> u32;
    fn num_actions(&self) -> u32;
}

pub struct WorldEnv {
    env: world::Env,
}

impl WorldEnv {
    pub fn new(cfg: &WorldSection) -> Result<Self> {
        let task: world::TaskKind = cfg.task.parse().context("world.task")?;
        let wc = world::WorldConfig {
            size_x: cfg.size_x,
            size_z: cfg.size_z,
            height: cfg.height,
            render_width: cfg.render_width,
            render_height: cfg.render_height,
            fov_deg: cfg.fov_deg,
            max_steps: (cfg.max_steps > 0).then_some(cfg.max_steps),
            ..world::WorldConfig::default()
        };
        let env = world::Env::new(task, wc).context("cannot build the world")?;
        anyhow::ensure!(
            env.obs().obs.len() == OBS_BYTES || env.obs().obs.is_empty(),
            "the world's observation is not 64×64×3"
        );
        Ok(Self { env })
    }

    pub fn inner(&self) -> &world::Env {
        &self.env
    }
}

impl Environment for WorldEnv {
    fn reset(&mut self, seed: u64) -> Result<()> {
        let obs = self.env.reset(seed);
        anyhow::ensure!(obs.obs.len() == OBS_BYTES, "the world's observation is {} bytes, not 64×64×3", obs.obs.len());
        Ok(())
    }
    fn step(&mut self, action: u32) -> Result<StepResult> {
        Ok(result(self.env.step(action as usize)?))
    }
    fn step_past_done(&mut self, action: u32) -> Result<StepResult> {
        Ok(result(self.env.step_past_done(action as usize)?))
    }
    fn semantic(&self) -> &[u8] {
        &self.env.obs().frame.semantic
    }
    fn target_class(&self) -> u8 {
        self.env.task().target_class()
    }
    fn obs(&self) -> &[u8] {
        &self.env.obs().obs
    }
    fn num_actions(&self) -> u32 {
        world::NUM_ACTIONS as u32
    }
    fn frame(&self) -> (&[u8], usize, usize) {
        let f = &self.env.obs().frame;
        (&f.rgb, f.width, f.height)
    }
    fn max_steps(&self) -> u32 {
        self.env.max_steps()
    }
    fn task_index(&self) -> u32 {
        world::TaskKind::ALL.iter().position(|t| *t == self.env.task()).unwrap_or(0) as u32
    }
}

fn result(out: world::StepOut) -> StepResult {
    StepResult { reward: out.reward, done: out.done, terminal: out.info.death, success: out.info.success }
}

#[cfg(test)]
mod tests {
    use super::StepResult;

    #[test]
    fn death_is_terminal_success_only_when_asked_time_out_never() {
        let step = |done, terminal, success| StepResult { reward: f32::from(u8::from(success)), done, terminal, success };
        let (death, success, timeout, running) = (step(true, true, false), step(true, false, true), step(true, false, false), step(false, false, false));
        for on_success in [false, true] {
            assert!(death.is_terminal(on_success));
            assert_eq!(success.is_terminal(on_success), on_success);
            assert!(!timeout.is_terminal(on_success));
            assert!(!running.is_terminal(on_success));
        }
    }
}
