//! Start-up checks of values that parse but cannot work.

use super::{Config, ConfigError};

const TASKS: &[&str] = &["log", "water", "sand", "wool", "iron"];
const DEVICES: &[&str] = &["cpu", "cuda"];

fn bad(key: &str, value: impl std::fmt::Display, allowed: &str) -> ConfigError {
    ConfigError(format!("{key} = {value} is not allowed: {allowed}"))
}

fn range<T: PartialOrd + std::fmt::Display + Copy>(key: &str, v: T, lo: T, hi: T) -> Result<(), ConfigError> {
    if v < lo || v > hi {
        return Err(bad(key, v, &format!("must be between {lo} and {hi}")));
    }
    Ok(())
}

impl Config {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let w = &self.world;
        if !TASKS.contains(&w.task.as_str()) {
            return Err(bad("world.task", format!("{:?}", w.task), &format!("one of {}", TASKS.join(", "))));
        }
        range("world.size_x", w.size_x, 64, 2048)?;
        range("world.size_z", w.size_z, 64, 2048)?;
        range("world.height", w.height, 32, 256)?;
        range("world.render_width", w.render_width, 16, 4096)?;
        range("world.render_height", w.render_height, 16, 4096)?;
        range("world.fov_deg", w.fov_deg, 10.0, 170.0)?;
        range("actor.count", self.actor.count, 1, 256)?;
        if !(self.actor.alpha.is_finite() && self.actor.alpha >= 0.0) {
            return Err(bad("actor.alpha", self.actor.alpha, "must be a number ≥ 0"));
        }
        if self.actor.terminal_on_success && self.actor.extend_past_done {
            // A terminal step cannot be followed by more steps of the same episode.
            return Err(bad("actor.terminal_on_success", true, "not with actor.extend_past_done = true, which acts on after a success"));
        }
        let t = &self.transport;
        range("transport.subscriber_buffer", t.subscriber_buffer, 1, 1 << 20)?;
        range("transport.max_weights_mib", t.max_weights_mib, 1, 16 * 1024)?;
        if t.prefix.contains(['/', ' ']) {
            return Err(bad("transport.prefix", format!("{:?}", t.prefix), "no '/' or spaces"));
        }
        let r = &self.replay;
        range("replay.batch", r.batch, 1, 4096)?;
        range("replay.seq_len", r.seq_len, 2, 4096)?;
        if !(0.0..=1.0).contains(&r.reward_share) {
            return Err(bad("replay.reward_share", r.reward_share, "a share in [0, 1]"));
        }
        if r.capacity_steps < r.batch * r.seq_len {
            return Err(bad(
                "replay.capacity_steps",
                r.capacity_steps,
                &format!("must hold at least one batch (replay.batch × replay.seq_len = {})", r.batch * r.seq_len),
            ));
        }
        let l = &self.learner;
        if !(l.train_ratio.is_finite() && l.train_ratio > 0.0) {
            return Err(bad("learner.train_ratio", l.train_ratio, "must be a positive number"));
        }
        if !DEVICES.contains(&l.device.as_str()) {
            return Err(bad("learner.device", format!("{:?}", l.device), "one of cpu, cuda"));
        }
        range("learner.torch_threads", l.torch_threads, 1, 256)?;
        range("learner.weights_every", l.weights_every, 1, u64::MAX)?;
        range("learner.checkpoint_every", l.checkpoint_every, 1, u64::MAX)?;
        let m = &self.model;
        range("model.deter", m.deter, 8, 16384)?;
        range("model.hidden", m.hidden, 8, 16384)?;
        range("model.stoch", m.stoch, 1, 256)?;
        range("model.classes", m.classes, 2, 256)?;
        range("model.units", m.units, 8, 16384)?;
        range("model.layers", m.layers, 1, 16)?;
        range("model.critic_layers", m.critic_layers, 1, 16)?;
        range("model.cnn_depth", m.cnn_depth, 4, 512)?;
        range("model.mlp_enc_layers", m.mlp_enc_layers, 0, 16)?;
        range("model.unimix", m.unimix, 0.0, 0.5)?;
        range("model.free_nats", m.free_nats, 0.0, 100.0)?;
        range("model.lr", m.lr, 1e-8, 1.0)?;
        let b = &self.behaviour;
        range("behaviour.horizon", b.horizon, 2, 1024)?;
        range("behaviour.gamma", b.gamma, 0.0, 1.0)?;
        range("behaviour.lambda", b.lambda, 0.0, 1.0)?;
        range("behaviour.jump_prob", b.jump_prob, 0.0, 1.0)?;
        range("behaviour.actor_lr", b.actor_lr, 1e-8, 1.0)?;
        range("behaviour.critic_lr", b.critic_lr, 1e-8, 1.0)?;
        if !["series", "parallel"].contains(&b.pathway.as_str()) {
            return Err(bad("behaviour.pathway", format!("{:?}", b.pathway), "one of series, parallel"));
        }
        self.annotator.validate()?;
        Ok(())
    }
}
