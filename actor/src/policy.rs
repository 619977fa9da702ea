//! Acting with the learned policy: the world model's encoder and recurrent state plus the actor
//! head, run per step in the actor process with the newest weights the learner has broadcast.
//! Training samples from π; evaluation takes the argmax, as the reference does (§6).

use anyhow::Result;
use common::config::Config;
use nets::{LatentState, Policy, PolicyInput};
use tch::Device;

pub struct Acting {
    policy: Policy,
    state: Option<LatentState>,
    pub version: u64,
    pub greedy: bool,
}

impl Acting {
    pub fn new(cfg: &Config) -> Self {
        // Actors share the machine with everything else: one libtorch thread (docs/libtorch).
        tch::set_num_threads(1);
        Self { policy: Policy::new(&cfg.model, Device::Cpu), state: None, version: 0, greedy: false }
    }

    /// Take a newer weights blob; a bad one is refused with the reason, the old weights stay.
    pub fn load(&mut self, version: u64, blob: &[u8]) -> Result<()> {
        self.policy.load_weights(blob)?;
        self.version = version;
        Ok(())
    }

    pub fn ready(&self) -> bool {
        self.version > 0
    }

    /// a_t from o_t, M_t and r_t; `prev_action` is a_{t−1} (None at an episode's first step).
    pub fn act(&mut self, obs: &[u8], map: &[u8], reward: f32, prev_action: Option<u32>) -> Result<u32> {
        let first = prev_action.is_none();
        let prev = prev_action.map_or(-1, i64::from);
        let input = PolicyInput::from_slices(obs, map, &[reward], &[first], &[prev], Device::Cpu)?;
        let (a, state) = self.policy.step(&input, self.state.as_ref(), self.greedy);
        self.state = Some(state);
        Ok(a.int64_value(&[0]) as u32)
    }
}
