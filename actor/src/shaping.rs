//! Per step, from the annotator's map of the frame: M_t at 64×64, the composite reward's shaping
//! part, the jump flag and, when it is set, the long-term tuple's zoomed observation (paper
//! §3.2.3, §3.3.1, Appendix C.1; reference §3.4, §5). Which of the paper's and the reference's
//! forms is used is the `[actor]` config.

use crate::affordance::{
    intrinsic_reward, jump_probability, zoom_crop, zoom_image, ClipReward, GForm, Gaussian, JumpThreshold, Kurtosis, Map, PendingPairs,
    Resolution, RewardForm, RewardGate, Welford,
};
use anyhow::Result;
use common::config::{self, Config, ZoomRule};
use common::service::{AffordanceClient, MapReply};
use common::shutdown::Shutdown;
use common::tuple::{MAP_BYTES, OBS_BYTES, OBS_H, OBS_W};
use image::{imageops, GrayImage, RgbImage};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::rc::Rc;
use world::zoom::{crop_resize_labels, Rect};

/// What survives an actor restart (issue: "a running Welford accumulator that survives episodes and
/// actor restarts").
#[derive(Default, Serialize, Deserialize)]
pub struct Persisted {
    pub threshold: JumpThreshold,
    /// Every real frame's affordance score: the 2σ margin of the reference's zoom rule.
    #[serde(default)]
    pub scores: Welford,
    /// Env steps of every incarnation of this actor, so that a restarted actor's `--max-steps`
    /// counts what its predecessors already did.
    #[serde(default)]
    pub env_steps: u64,
}

/// The long-term part of a step, when the jump flag is set.
pub struct Zoomed {
    pub obs: Vec<u8>,
    pub map: Vec<u8>,
    /// r′'s shaping part.
    pub shaping: f32,
    /// gauss(o′): the score a later real step must reach to resolve the pair.
    pub score: f32,
    /// j′ = 1: the jump predictor's label (the reference also asks for a central blob).
    pub jump: bool,
}

pub struct StepMaps {
    pub map: Vec<u8>,
    /// The shaping part of r_t (r_clip + α·r_intr, or the reference's gated form).
    pub shaping: f32,
    /// gauss(M_t), the affordance score Δ′ resolution compares.
    pub score: f32,
    pub clip: f32,
    pub p_jump: f64,
    pub zoomed: Option<Zoomed>,
}

/// Where M_t comes from: the annotator service in the actor process; tests and reports may plug in
/// the annotator's virtual exploration directly.
pub trait MapSource {
    /// The map of a frame in [0, 1] at its resolution; None while no map can be made (the
    /// annotator has no trained U-Net for the task).
    fn map(&mut self, f: &Frame, stop: &Shutdown) -> Result<Option<Map>>;
}

impl MapSource for AffordanceClient {
    fn map(&mut self, f: &Frame, stop: &Shutdown) -> Result<Option<Map>> {
        Ok(match AffordanceClient::map(self, f.rgb, f.width, f.height, stop)? {
            MapReply::Map(m) => Some(Map::from_u8(f.width, f.height, &m)),
            MapReply::NotReady => None,
        })
    }
}

/// The frame the shaping reads: RGB at render resolution and its semantic map (read by r_clip,
/// and by map sources that annotate from it; never by the agent's networks).
pub struct Frame<'a> {
    pub rgb: &'a [u8],
    pub semantic: &'a [u8],
    pub width: usize,
    pub height: usize,
}

pub struct Shaping {
    client: Option<Box<dyn MapSource>>,
    /// G at the frame's size, made once (shared, so a step does not copy its weights).
    gauss: Option<Rc<Gaussian>>,
    pub state: Persisted,
    state_file: PathBuf,
    pending: PendingPairs,
    gate: RewardGate,
    clip: Option<ClipReward>,
    target_class: u8,
    kurtosis: Kurtosis,
    zoom_rule: ZoomRule,
    long_term: bool,
    pub ready: bool,
}

fn to64_gray(map: Vec<u8>, w: usize, h: usize) -> Vec<u8> {
    let img = GrayImage::from_raw(w as u32, h as u32, map).expect("map size");
    imageops::resize(&img, OBS_W as u32, OBS_H as u32, imageops::FilterType::Triangle).into_raw()
}

fn to64_rgb(img: &RgbImage) -> Vec<u8> {
    imageops::resize(img, OBS_W as u32, OBS_H as u32, imageops::FilterType::Triangle).into_raw()
}

fn map_bytes(m: &Map) -> Vec<u8> {
    m.data.iter().map(|v| (v * 255.0).round() as u8).collect()
}

impl Shaping {
    /// `client` is None when the actor runs without the annotator: zero maps, no jumps, r_clip only.
    pub fn new(client: Option<Box<dyn MapSource>>, state_file: PathBuf, cfg: &Config, target_class: u8) -> Self {
        let state = std::fs::read(&state_file).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
        let a = &cfg.actor;
        let g_form = match a.g_form {
            config::GForm::DiscountedSum => GForm::DiscountedSum,
            config::GForm::ReferenceAverage => GForm::ReferenceAverage,
        };
        let form = match a.reward_form {
            config::RewardForm::Paper => RewardForm::Paper { alpha: a.alpha },
            config::RewardForm::Reference => RewardForm::Reference,
        };
        let kurtosis = match a.kurtosis {
            config::KurtosisForm::Raw => Kurtosis::Raw,
            config::KurtosisForm::Excess => Kurtosis::Excess,
        };
        Self {
            client,
            gauss: None,
            state,
            state_file,
            pending: PendingPairs::new(cfg.behaviour.gamma, g_form),
            gate: RewardGate::new(form),
            clip: a.clip_reward.then(|| ClipReward::new(&cfg.annotator)),
            target_class,
            kurtosis,
            zoom_rule: a.zoom_rule,
            long_term: !cfg.model.no_long_term,
            ready: true,
        }
    }

    pub fn save(&self) -> Result<()> {
        common::stats::write_json(&self.state_file, &self.state)?;
        Ok(())
    }

    /// A new episode: the reward gates and the clip start afresh (pending pairs were settled).
    pub fn reset(&mut self) {
        self.gate.reset();
        if let Some(c) = self.clip.as_mut() {
            c.reset();
        }
        debug_assert!(self.pending.is_empty());
    }

    fn map_of(&mut self, f: &Frame, stop: &Shutdown) -> Result<Option<Map>> {
        match self.client.as_mut() {
            Some(c) => c.map(f, stop),
            None => Ok(None),
        }
    }

    /// The maps and rewards of one real frame.
    pub fn step(&mut self, f: &Frame, stop: &Shutdown) -> Result<StepMaps> {
        let (w, h) = (f.width, f.height);
        let clip = self.clip.as_mut().map_or(0.0, |c| c.step(f.semantic, self.target_class));
        let Some(m) = self.map_of(f, stop)? else {
            if self.ready && self.client.is_some() {
                tracing::warn!("the annotator has no trained U-Net for this task: acting without affordance maps");
                self.ready = false;
            }
            let shaping = self.gate.reward(clip, 0.0) as f32;
            return Ok(StepMaps { map: vec![0; MAP_BYTES], shaping, score: 0.0, clip: clip as f32, p_jump: 0.0, zoomed: None });
        };
        self.ready = true;
        let g = Rc::clone(self.gauss.get_or_insert_with(|| Rc::new(Gaussian::new(w, h))));
        let score = intrinsic_reward(&m, &g, false);
        let p_jump = jump_probability(&m, self.kurtosis);
        let mut out = StepMaps {
            map: to64_gray(map_bytes(&m), w, h),
            shaping: self.gate.reward(clip, score) as f32,
            score: score as f32,
            clip: clip as f32,
            p_jump,
            zoomed: None,
        };
        // The 2σ margin is over all past scores, this one included (reference §5.4).
        self.state.scores.push(score);
        if self.state.threshold.observe(p_jump) && self.long_term {
            out.zoomed = self.zoom(f, &m, &g, score, stop)?;
        }
        debug_assert!(out.zoomed.as_ref().is_none_or(|z| z.obs.len() == OBS_BYTES));
        Ok(out)
    }

    /// o′ from o_t around its high-affordance region, M′ from the annotator, and whether it becomes
    /// a long-term tuple under the configured rule.
    fn zoom(&mut self, f: &Frame, m: &Map, g: &Gaussian, score: f64, stop: &Shutdown) -> Result<Option<Zoomed>> {
        let (w, h) = (f.width, f.height);
        let Some(crop) = zoom_crop(m, g) else { return Ok(None) };
        let frame = RgbImage::from_raw(w as u32, h as u32, f.rgb.to_vec()).expect("frame size");
        let z = zoom_image(&frame, &crop, w, h, w as u32, h as u32);
        let zsem = crop_resize_labels(f.semantic, w, h, Rect { x: crop.x, y: crop.y, w: crop.w, h: crop.h });
        let Some(mz) = self.map_of(&Frame { rgb: z.as_raw(), semantic: &zsem, width: w, height: h }, stop)? else { return Ok(None) };
        let zscore = intrinsic_reward(&mz, g, false);
        let jump = match self.zoom_rule {
            ZoomRule::Paper => true,
            ZoomRule::Reference => {
                if zscore < score + 2.0 * self.state.scores.std() {
                    return Ok(None);
                }
                crop.have_center
            }
        };
        Ok(Some(Zoomed {
            obs: to64_rgb(&z),
            map: to64_gray(map_bytes(&mz), w, h),
            shaping: self.gate.zoomed_reward(if self.clip.is_some() { crop.window_mean } else { 0.0 }, zscore) as f32,
            score: zscore as f32,
            jump,
        }))
    }

    /// A long-term tuple was sent for `step`: wait for a real step whose score reaches `score`.
    pub fn add_pair(&mut self, step: u32, score: f32) {
        self.pending.add(step, f64::from(score));
    }

    pub fn has_pending(&self) -> bool {
        !self.pending.is_empty()
    }

    /// Pairs resolved by real step `step` (its score and its reward r_env + shaping).
    pub fn resolve(&mut self, step: u32, score: f32, reward: f32) -> Vec<Resolution> {
        self.pending.on_step(step, f64::from(score), f64::from(reward))
    }

    /// The episode ended: what is still pending is given up (masked by the learner).
    pub fn give_up(&mut self, max_steps: u32) -> Vec<Resolution> {
        self.pending.give_up(max_steps)
    }
}
