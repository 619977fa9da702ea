//! The JSON messages of the file and their JSON schemas.

use base64::Engine;
use image::{ExtendedColorType, ImageEncoder};
use serde::{Deserialize, Serialize};

use crate::tuple::{flags, ShortTuple, OBS_H, OBS_W};

pub const IMAGE_SCHEMA_NAME: &str = "foxglove.CompressedImage";
pub const STEP_SCHEMA_NAME: &str = "lsi.Step";

/// Foxglove's own schema, so its Image panel shows the channels without configuration.
pub const IMAGE_SCHEMA: &str = r#"{
  "title": "foxglove.CompressedImage",
  "description": "A compressed image",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object", "title": "time", "description": "Timestamp of image",
      "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}
      }
    },
    "frame_id": {"type": "string", "description": "Frame of reference for the image"},
    "data": {"type": "string", "contentEncoding": "base64", "description": "Compressed image data"},
    "format": {"type": "string", "description": "Image format: png"}
  }
}"#;

pub const STEP_SCHEMA: &str = r#"{
  "title": "lsi.Step",
  "description": "The scalars of one LS-Imagine tuple (a real step on /step, the long-term tuple attached to real step `step` on /long/step). The floats are readable copies; f32_bits holds their exact bits [reward, intrinsic, score, delta, g] and is what a reader loads.",
  "type": "object",
  "properties": {
    "actor": {"type": "integer", "minimum": 0},
    "episode": {"type": "integer", "minimum": 0, "description": "u64 episode id (above 2^53 JavaScript rounds it: see episode_hex)"},
    "episode_hex": {"type": "string"},
    "step": {"type": "integer", "minimum": 0},
    "action": {"type": "integer", "minimum": 0, "description": "4294967295 = no action (first step); 12 = jump"},
    "flags": {"type": "integer", "minimum": 0},
    "is_first": {"type": "boolean"},
    "is_last": {"type": "boolean"},
    "is_terminal": {"type": "boolean"},
    "jump": {"type": "boolean"},
    "is_zoomed": {"type": "boolean"},
    "is_calculated": {"type": "boolean"},
    "unresolved": {"type": "boolean"},
    "success": {"type": "boolean"},
    "reward": {"type": ["number", "null"]},
    "intrinsic": {"type": ["number", "null"]},
    "score": {"type": ["number", "null"]},
    "delta": {"type": ["number", "null"]},
    "g": {"type": ["number", "null"]},
    "f32_bits": {"type": "array", "items": {"type": "integer", "minimum": 0}, "minItems": 5, "maxItems": 5}
  },
  "required": ["actor", "episode", "step", "action", "flags", "f32_bits"]
}"#;

#[derive(Serialize, Deserialize)]
pub struct Time {
    pub sec: u32,
    pub nsec: u32,
}

impl Time {
    pub fn from_ns(ns: u64) -> Self {
        Self { sec: (ns / 1_000_000_000) as u32, nsec: (ns % 1_000_000_000) as u32 }
    }
}

#[derive(Serialize)]
pub struct ImageOut<'a> {
    pub timestamp: Time,
    pub frame_id: &'a str,
    pub data: String,
    pub format: &'static str,
}

#[derive(Deserialize)]
pub struct ImageIn {
    pub data: String,
    pub format: String,
}

#[derive(Serialize)]
pub struct StepOut {
    actor: u32,
    episode: u64,
    episode_hex: String,
    step: u32,
    action: u32,
    flags: u32,
    is_first: bool,
    is_last: bool,
    is_terminal: bool,
    jump: bool,
    is_zoomed: bool,
    is_calculated: bool,
    unresolved: bool,
    success: bool,
    // serde_json writes a non-finite float as null, hence the bits below.
    reward: f32,
    intrinsic: f32,
    score: f32,
    delta: f32,
    g: f32,
    f32_bits: [u32; 5],
}

impl StepOut {
    pub fn new(t: &ShortTuple) -> Self {
        let f = t.flags;
        let on = |bit: u32| f & bit != 0;
        Self {
            actor: t.key.actor,
            episode: t.key.episode,
            episode_hex: format!("{:016x}", t.key.episode),
            step: t.key.step,
            action: t.action,
            flags: f,
            is_first: on(flags::IS_FIRST),
            is_last: on(flags::IS_LAST),
            is_terminal: on(flags::IS_TERMINAL),
            jump: on(flags::JUMP),
            is_zoomed: on(flags::IS_ZOOMED),
            is_calculated: on(flags::IS_CALCULATED),
            unresolved: on(flags::UNRESOLVED),
            success: on(flags::SUCCESS),
            reward: t.reward,
            intrinsic: t.intrinsic,
            score: t.score,
            delta: t.delta,
            g: t.g,
            f32_bits: [t.reward, t.intrinsic, t.score, t.delta, t.g].map(f32::to_bits),
        }
    }
}

/// What a reader needs of a step message; the readable copies are ignored.
#[derive(Deserialize)]
pub struct StepIn {
    pub actor: u32,
    pub episode: u64,
    pub step: u32,
    pub action: u32,
    pub flags: u32,
    pub f32_bits: [u32; 5],
}

impl StepIn {
    /// Writes the scalars into `t` (its images are set separately).
    pub fn apply(&self, t: &mut ShortTuple) {
        let [reward, intrinsic, score, delta, g] = self.f32_bits.map(f32::from_bits);
        t.key.actor = self.actor;
        t.key.episode = self.episode;
        t.key.step = self.step;
        t.action = self.action;
        t.flags = self.flags;
        (t.reward, t.intrinsic, t.score, t.delta, t.g) = (reward, intrinsic, score, delta, g);
    }
}

/// A 64×64 PNG, RGB for 3-byte pixels and grey for 1-byte ones, base64-encoded.
pub fn encode_png(pixels: &[u8]) -> Result<String, image::ImageError> {
    let color = if pixels.len() == OBS_H * OBS_W { ExtendedColorType::L8 } else { ExtendedColorType::Rgb8 };
    let mut png = Vec::with_capacity(pixels.len() / 2);
    image::codecs::png::PngEncoder::new(&mut png).write_image(pixels, OBS_W as u32, OBS_H as u32, color)?;
    Ok(base64::engine::general_purpose::STANDARD.encode(png))
}

/// Decodes an [`ImageIn`] payload into `out`, which must be 64×64 of the expected channel count.
pub fn decode_png(msg: &ImageIn, out: &mut [u8]) -> Result<(), String> {
    if msg.format != "png" {
        return Err(format!("format is {:?}, expected \"png\"", msg.format));
    }
    let png = base64::engine::general_purpose::STANDARD.decode(&msg.data).map_err(|e| format!("base64: {e}"))?;
    let img = image::load_from_memory_with_format(&png, image::ImageFormat::Png).map_err(|e| e.to_string())?;
    let grey = out.len() == OBS_H * OBS_W;
    let want_color = if grey { image::ColorType::L8 } else { image::ColorType::Rgb8 };
    if (img.width(), img.height()) != (OBS_W as u32, OBS_H as u32) || img.color() != want_color {
        return Err(format!(
            "{}×{} {:?}, expected {OBS_W}×{OBS_H} {want_color:?}",
            img.width(),
            img.height(),
            img.color()
        ));
    }
    out.copy_from_slice(img.as_bytes());
    Ok(())
}
