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
        range("actor.envs_per_actor", self.actor.envs_per_actor, 1, 64)?;
        let t = &self.transport;
        range("transport.subscriber_buffer", t.subscriber_buffer, 1, 1 << 20)?;
        range("transport.max_weights_mib", t.max_weights_mib, 1, 16 * 1024)?;
        if t.prefix.contains(['/', ' ']) {
            return Err(bad("transport.prefix", format!("{:?}", t.prefix), "no '/' or spaces"));
        }
        let r = &self.replay;
        range("replay.batch", r.batch, 1, 4096)?;
        range("replay.seq_len", r.seq_len, 2, 4096)?;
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
        Ok(())
    }
}
