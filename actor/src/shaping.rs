//! Per step, from the annotator's map of the frame: M_t at 64×64, the affordance-driven intrinsic
//! reward, the jump flag and, when it is set, the long-term tuple's zoomed observation (paper
//! §3.2.3, §3.3.1, Appendix C.1; reference §3.4, §5).

use crate::affordance::{intrinsic_reward, jump_probability, zoom_crop, zoom_image, Gaussian, GForm, JumpThreshold, Kurtosis, Map, PendingPairs, Resolution};
use anyhow::Result;
use common::service::{AffordanceClient, MapReply};
use common::shutdown::Shutdown;
use common::tuple::{MAP_BYTES, OBS_BYTES, OBS_H, OBS_W};
use image::{imageops, GrayImage, RgbImage};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// What survives an actor restart (issue: "a running Welford accumulator that survives episodes and
/// actor restarts").
#[derive(Default, Serialize, Deserialize)]
pub struct Persisted {
    pub threshold: JumpThreshold,
}

/// The long-term part of a step, when the jump flag is set.
pub struct Zoomed {
    pub obs: Vec<u8>,
    pub map: Vec<u8>,
    pub intrinsic: f32,
    pub score: f32,
}

pub struct StepMaps {
    pub map: Vec<u8>,
    pub intrinsic: f32,
    pub score: f32,
    pub p_jump: f64,
    pub zoomed: Option<Zoomed>,
}

pub struct Shaping {
    client: AffordanceClient,
    gauss: Option<Gaussian>,
    pub state: Persisted,
    state_file: PathBuf,
    pending: PendingPairs,
    alpha: f32,
    pub ready: bool,
}

fn to64_gray(map: &[u8], w: usize, h: usize) -> Vec<u8> {
    let img = GrayImage::from_raw(w as u32, h as u32, map.to_vec()).expect("map size");
    imageops::resize(&img, OBS_W as u32, OBS_H as u32, imageops::FilterType::Triangle).into_raw()
}

fn to64_rgb(img: &RgbImage) -> Vec<u8> {
    imageops::resize(img, OBS_W as u32, OBS_H as u32, imageops::FilterType::Triangle).into_raw()
}

impl Shaping {
    pub fn new(client: AffordanceClient, state_file: PathBuf, gamma: f64) -> Self {
        let state = std::fs::read(&state_file).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
        Self { client, gauss: None, state, state_file, pending: PendingPairs::new(gamma, GForm::DiscountedSum), alpha: 1.0, ready: true }
    }

    pub fn save(&self) -> Result<()> {
        common::stats::write_json(&self.state_file, &self.state)?;
        Ok(())
    }

    fn map_of(&mut self, rgb: &[u8], w: usize, h: usize, stop: &Shutdown) -> Result<Option<Map>> {
        Ok(match self.client.map(rgb, w, h, stop)? {
            MapReply::Map(m) => Some(Map::from_u8(w, h, &m)),
            MapReply::NotReady => None,
        })
    }

    /// The maps and rewards of one frame (render resolution, RGB).
    pub fn step(&mut self, rgb: &[u8], w: usize, h: usize, stop: &Shutdown) -> Result<StepMaps> {
        let Some(m) = self.map_of(rgb, w, h, stop)? else {
            if self.ready {
                tracing::warn!("the annotator has no trained U-Net for this task: acting without affordance maps");
                self.ready = false;
            }
            return Ok(StepMaps { map: vec![0; MAP_BYTES], intrinsic: 0.0, score: 0.0, p_jump: 0.0, zoomed: None });
        };
        self.ready = true;
        let g = self.gauss.get_or_insert_with(|| Gaussian::new(w, h)).clone();
        let intr = intrinsic_reward(&m, &g, false) as f32;
        let p_jump = jump_probability(&m, Kurtosis::Raw);
        let bytes: Vec<u8> = m.data.iter().map(|v| (v * 255.0).round() as u8).collect();
        let mut out = StepMaps { map: to64_gray(&bytes, w, h), intrinsic: self.alpha * intr, score: intr, p_jump, zoomed: None };
        // The paper's plain rule: a long-term tuple whenever P_jump exceeds the dynamic threshold.
        if self.state.threshold.observe(p_jump) {
            if let Some(crop) = zoom_crop(&m, &g) {
                let frame = RgbImage::from_raw(w as u32, h as u32, rgb.to_vec()).expect("frame size");
                let z = zoom_image(&frame, &crop, w, h, w as u32, h as u32);
                if let Some(mz) = self.map_of(z.as_raw(), w, h, stop)? {
                    let zi = intrinsic_reward(&mz, &g, false) as f32;
                    let zb: Vec<u8> = mz.data.iter().map(|v| (v * 255.0).round() as u8).collect();
                    out.zoomed = Some(Zoomed { obs: to64_rgb(&z), map: to64_gray(&zb, w, h), intrinsic: self.alpha * zi, score: zi });
                }
            }
        }
        debug_assert!(out.zoomed.as_ref().is_none_or(|z| z.obs.len() == OBS_BYTES));
        Ok(out)
    }

    /// A long-term tuple was sent for `step`: wait for a real step whose score reaches `score`.
    pub fn add_pair(&mut self, step: u32, score: f32) {
        self.pending.add(step, f64::from(score));
    }

    /// Pairs resolved by real step `step` (its score and its reward).
    pub fn resolve(&mut self, step: u32, score: f32, reward: f32) -> Vec<Resolution> {
        self.pending.on_step(step, f64::from(score), f64::from(reward))
    }

    /// The episode ended: what is still pending is given up (masked by the learner).
    pub fn give_up(&mut self, max_steps: u32) -> Vec<Resolution> {
        self.pending.give_up(max_steps)
    }
}
