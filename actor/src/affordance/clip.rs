//! The stand-in for the MineCLIP reward (paper §3.2.3's r_MineCLIP, reference §5.2) on the built-in
//! world: the annotator's `semantic` scorer applied to the clip of the last 16 real frames.
//!
//! Like MineCLIP in the paper, this reads knowledge the agent does not have: the world's semantic
//! map of each real frame. It only shapes the reward, as the reference's ClipWrapper does from the
//! environment side; the agent's networks see pixels and affordance maps only.

use common::config::AnnotatorConfig;
use std::collections::VecDeque;

pub struct ClipReward {
    /// Target fill of the clip's frames, oldest first; missing frames at an episode's start count
    /// as empty (the reference's zero features).
    fills: VecDeque<f64>,
    len: usize,
    from_frame: usize,
    cfg: AnnotatorConfig,
}

impl ClipReward {
    pub fn new(cfg: &AnnotatorConfig) -> Self {
        Self {
            fills: VecDeque::with_capacity(cfg.zoom_frames),
            len: cfg.zoom_frames,
            from_frame: cfg.semantic_from_frame.min(cfg.zoom_frames - 1),
            cfg: cfg.clone(),
        }
    }

    pub fn reset(&mut self) {
        self.fills.clear();
    }

    /// Push this frame's semantic map and return r_clip ∈ (0, 1) of the clip ending at it: the
    /// scorer's MineCLIP-like logit, through the reference's sigmoid(gain·(logit − centre)).
    pub fn step(&mut self, semantic: &[u8], target_class: u8) -> f64 {
        let fill = semantic.iter().filter(|&&c| c == target_class).count() as f64 / semantic.len().max(1) as f64;
        if self.fills.len() == self.len {
            self.fills.pop_front();
        }
        self.fills.push_back(fill);
        // Frame i of the clip is fills[i − (len − have)]; frames before the episode are empty.
        let missing = self.len - self.fills.len();
        let later: f64 = (self.from_frame..self.len).map(|i| if i < missing { 0.0 } else { self.fills[i - missing] }).sum();
        let mean = later / (self.len - self.from_frame) as f64;
        let logit = self.cfg.semantic_logit(mean);
        1.0 / (1.0 + (-self.cfg.sigmoid_gain * (logit - self.cfg.sigmoid_center)).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sem(fill_px: usize) -> Vec<u8> {
        let mut s = vec![0u8; 100];
        s[..fill_px].iter_mut().for_each(|c| *c = 4);
        s
    }

    #[test]
    fn reward_follows_the_later_frames_of_the_clip() {
        let cfg = AnnotatorConfig::default();
        let mut c = ClipReward::new(&cfg);
        let sig = |logit: f64| 1.0 / (1.0 + (-cfg.sigmoid_gain * (logit - cfg.sigmoid_center)).exp());
        // An empty view: the logit is the base.
        assert!((c.step(&sem(0), 4) - sig(cfg.semantic_logit_base)).abs() < 1e-12);
        // One full frame at the end of a 16-frame clip: of the later frames (from_frame..16) only
        // the last is full, the rest are before the episode.
        c.reset();
        let r = c.step(&sem(100), 4);
        let later = (cfg.zoom_frames - cfg.semantic_from_frame) as f64;
        let want = sig(cfg.semantic_logit_base + cfg.semantic_logit_scale * (1.0 / later).powf(cfg.semantic_fill_power));
        assert!((r - want).abs() < 1e-12, "{r} vs {want}");
        // After 16 full frames the clip is full: the maximum.
        for _ in 0..14 {
            c.step(&sem(100), 4);
        }
        let full = c.step(&sem(100), 4);
        assert!((full - sig(cfg.semantic_logit_base + cfg.semantic_logit_scale)).abs() < 1e-12);
        // Other classes do not count.
        c.reset();
        assert!((c.step(&sem(100), 7) - sig(cfg.semantic_logit_base)).abs() < 1e-12);
        // With the reference's later frames 12..16, one full frame at the end fills a quarter.
        let old = AnnotatorConfig { semantic_from_frame: 12, ..cfg.clone() };
        let mut c = ClipReward::new(&old);
        let want = sig(old.semantic_logit_base + old.semantic_logit_scale * 0.25f64.powf(old.semantic_fill_power));
        assert!((c.step(&sem(100), 4) - want).abs() < 1e-12);
    }
}
