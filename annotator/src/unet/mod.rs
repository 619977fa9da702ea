//! The multimodal U-Net (paper §3.2.2 and appendix, reference §4.2): a Swin-Unet whose encoder
//! features are fused with the instruction at every scale, and a sigmoid affordance map out.

mod detector;
mod detector_cpu;
pub mod explore;
mod fusion;
pub(crate) mod smooth;
mod swin;

pub use fusion::TextFusion;

use crate::text::{TextEncoder, TextFeatures};
use common::config::Config;
use detector::Detector;
use explore::{ExploreHead, ExploreHeadConfig, Q_OFFSET};
use serde::{Deserialize, Serialize};
use smooth::Smooth;
use swin::{PatchExpand, PatchMerging, SwinBlock};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

fn one() -> i64 {
    1
}

fn five() -> i64 {
    5
}

fn one_f64() -> f64 {
    1.0
}

/// MineCLIP's image statistics, which the reference normalises the U-Net's input with.
pub const MEAN: [f64; 3] = [0.3331, 0.3245, 0.3051];
pub const STD: [f64; 3] = [0.2439, 0.2493, 0.2873];

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct UNetConfig {
    pub input: i64,
    pub patch: i64,
    pub embed: i64,
    /// Channels of the full-resolution pixel path, 0 = none (checkpoints from before it have none).
    #[serde(default)]
    pub pixel: i64,
    /// Channels of a stride-2 3×3 convolution that reads the frame at twice `input` before the
    /// patch embedding, 0 = none (checkpoints from before it have none).
    #[serde(default)]
    pub stem: i64,
    /// Stride-2 convolutions in the stem: it reads the frame at `input`·2^this (checkpoints from
    /// before it have one).
    #[serde(default = "one")]
    pub stem_layers: i64,
    /// Channels of the learned position map the pixel path reads, 0 = none (checkpoints from
    /// before it have none).
    #[serde(default)]
    pub pos: i64,
    /// σ of the logits' fixed blur in map pixels, 0 = none (checkpoints from before it have none).
    #[serde(default)]
    pub smooth: f64,
    /// The exploration head's geometry, None = a plain sigmoid map (checkpoints from before it
    /// have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub explore: Option<ExploreHeadConfig>,
    /// Channels of the target detector over the frame at the head's frame size, 0 = none
    /// (checkpoints from before it have none); only with `explore`.
    #[serde(default)]
    pub detector: i64,
    /// The U-Net's logits gate the detector's pixels instead of adding to them (checkpoints from
    /// before it add).
    #[serde(default)]
    pub detector_gate: bool,
    /// Side of the detector's context window of frame pixels, 0 = none (checkpoints from before
    /// it have none).
    #[serde(default)]
    pub detector_context: i64,
    /// Power of the detector's pixel probabilities before the cell means (checkpoints from
    /// before it have 1).
    #[serde(default = "one_f64")]
    pub detector_power: f64,
    /// Bits kept of each colour channel by the detector (checkpoints from before it have 5).
    #[serde(default = "five")]
    pub detector_bits: i64,
    pub depths: Vec<i64>,
    pub heads: Vec<i64>,
    pub window: i64,
    pub text_dim: i64,
    pub max_tokens: i64,
}

impl UNetConfig {
    /// Side of the U-Net's square input: `input`, or `input`·2^`stem_layers` with a stem; the map is `input`.
    pub fn image_side(&self) -> i64 {
        if self.stem > 0 {
            self.input << self.stem_layers
        } else {
            self.input
        }
    }

    /// Height and width of the network's input: the head's frame with a detector (it reads every
    /// pixel; the U-Net resizes to [`Self::image_side`] itself), else the U-Net's square.
    pub fn image_size(&self) -> (i64, i64) {
        match (&self.explore, self.detector > 0) {
            (Some(e), true) => (e.frame[1] as i64, e.frame[0] as i64),
            _ => (self.image_side(), self.image_side()),
        }
    }

    /// Channels of what the patch embedding and the pixel path read: the image's 3, or the stem's.
    fn pixel_channels(&self) -> i64 {
        if self.stem > 0 {
            self.stem
        } else {
            3
        }
    }

    /// A one-stage network on 32×32 maps for unit tests, smaller than any preset.
    #[cfg(test)]
    pub(crate) fn unit_test() -> Self {
        Self { input: 32, patch: 4, embed: 16, pixel: 0, stem: 0, stem_layers: 1, pos: 0, smooth: 0.0, explore: None, detector: 0, detector_gate: false, detector_context: 0, detector_power: 1.0, detector_bits: 5, depths: vec![1], heads: vec![1], window: 4, text_dim: 16, max_tokens: 8 }
    }

    /// The annotator's network; the exploration head's windows lie on the world's render size.
    pub fn new(cfg: &Config) -> Self {
        let c = &cfg.annotator;
        Self {
            input: c.unet_input as i64,
            patch: c.unet_patch as i64,
            embed: c.unet_embed as i64,
            pixel: c.unet_pixel as i64,
            smooth: c.unet_smooth,
            stem: c.unet_stem as i64,
            stem_layers: c.unet_stem_layers as i64,
            pos: c.unet_pos as i64,
            explore: c.unet_explore.then(|| ExploreHeadConfig::new(c, cfg.world.render_width, cfg.world.render_height)),
            // The config refuses a detector without the head and a gate without a detector.
            detector: c.unet_detector as i64,
            detector_gate: c.unet_detector_gate,
            detector_context: c.unet_detector_context as i64,
            detector_power: c.unet_detector_power,
            detector_bits: c.unet_detector_bits as i64,
            depths: c.unet_depths.iter().map(|&d| d as i64).collect(),
            heads: c.unet_heads.iter().map(|&d| d as i64).collect(),
            window: c.unet_window as i64,
            text_dim: c.text_dim as i64,
            max_tokens: c.text_max_tokens as i64,
        }
    }
}

/// One forward pass: the map's logits [B, S, S]; with the exploration head its input q
/// [B, S, S]; with the detector every frame pixel's logit [B, H, W].
pub struct Forward {
    pub map: Tensor,
    pub share: Option<Tensor>,
    pub pixels: Option<Tensor>,
}

#[derive(Debug)]
pub struct UNet {
    pub cfg: UNetConfig,
    text: TextEncoder,
    /// The stem's convolutions, first to last (none without a stem).
    stem: Vec<nn::Conv2D>,
    embed: nn::Conv2D,
    embed_norm: nn::LayerNorm,
    enc: Vec<Vec<SwinBlock>>,
    fusions: Vec<TextFusion>,
    merges: Vec<PatchMerging>,
    bottleneck_norm: nn::LayerNorm,
    expands: Vec<PatchExpand>,
    concat: Vec<nn::Linear>,
    dec: Vec<Vec<SwinBlock>>,
    final_norm: nn::LayerNorm,
    final_expand: PatchExpand,
    pixel: Option<PixelPath>,
    head: nn::Linear,
    smooth: Option<Smooth>,
    explore: Option<ExploreHead>,
    detector: Option<Detector>,
}

/// Two 3×3 convolutions on the input at full resolution, and a join of their features with the
/// decoder's output: the Swin tokens see a 4×4 patch as one vector, so a target of a few pixels
/// (a distant sheep, an ore block at 64×64) cannot place the map's peak inside its patch from the
/// tokens alone.
#[derive(Debug)]
struct PixelPath {
    /// [1, P, S, S], read beside the input; None without `pos`.
    pos: Option<Tensor>,
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
    join: nn::Linear,
}

impl PixelPath {
    /// `inputs`: the channels it reads, the image's 3 or a stem's; `pos` channels of a learned
    /// position map of side `side`.
    fn new(p: nn::Path, inputs: i64, channels: i64, embed: i64, pos: i64, side: i64) -> Self {
        let c = nn::ConvConfig { padding: 1, ..Default::default() };
        Self {
            pos: (pos > 0).then(|| p.var("pos", &[1, pos, side, side], nn::Init::Randn { mean: 0.0, stdev: 0.02 })),
            conv1: nn::conv2d(&p / "conv1", inputs + pos, channels, 3, c),
            conv2: nn::conv2d(&p / "conv2", channels, channels, 3, c),
            join: nn::linear(&p / "join", embed + channels, embed, Default::default()),
        }
    }

    /// `images` [B, 3 or the stem's channels, S, S], `x` the decoder's output [B, S, S, C] → [B, S, S, C].
    fn forward(&self, images: &Tensor, x: &Tensor) -> Tensor {
        let h = match &self.pos {
            // conv1 over the images with the map beside them, split by input channel: the map's
            // share is the same for every frame, so it is computed once and broadcast.
            Some(pos) => {
                let (w, n) = (&self.conv1.ws, images.size()[1]);
                let conv = |x: &Tensor, w: &Tensor, b: Option<&Tensor>| x.conv2d(w, b, [1, 1], [1, 1], [1, 1], 1);
                conv(images, &w.narrow(1, 0, n), self.conv1.bs.as_ref()) + conv(pos, &w.narrow(1, n, w.size()[1] - n), None)
            }
            None => self.conv1.forward(images),
        };
        let f = self.conv2.forward(&h.gelu("none")).gelu("none").permute([0, 2, 3, 1]);
        self.join.forward(&Tensor::cat(&[x, &f], 3)).gelu("none")
    }
}

impl UNet {
    pub fn new(p: &nn::Path, cfg: &UNetConfig) -> Self {
        let stages = cfg.depths.len();
        let dim = |s: usize| cfg.embed << s;
        let res = |s: usize| cfg.input / cfg.patch >> s;
        let blocks = |p: nn::Path, s: usize| -> Vec<SwinBlock> {
            (0..cfg.depths[s]).map(|i| SwinBlock::new(&p / i, dim(s), cfg.heads[s], res(s), cfg.window, i % 2 == 1)).collect()
        };
        let ln = |p: nn::Path, d| nn::layer_norm(p, vec![d], Default::default());
        let conv = nn::ConvConfig { stride: cfg.patch, ..Default::default() };
        Self {
            cfg: cfg.clone(),
            text: TextEncoder::new(p / "text", cfg.text_dim, cfg.max_tokens),
            // A stride-2 convolution with a nonlinearity sees each input pixel before the tokens
            // average it away: an ore block's spots are one or two pixels at 128 and a tint at 64.
            stem: (0..if cfg.stem > 0 { cfg.stem_layers } else { 0 })
                .map(|k| {
                    let c = nn::ConvConfig { stride: 2, padding: 1, ..Default::default() };
                    // The first keeps its name, so checkpoints from before the layers still load.
                    let name = if k == 0 { "stem".to_string() } else { format!("stem{k}") };
                    nn::conv2d(p / name.as_str(), if k == 0 { 3 } else { cfg.stem }, cfg.stem, 3, c)
                })
                .collect(),
            embed: nn::conv2d(p / "embed", cfg.pixel_channels(), cfg.embed, cfg.patch, conv),
            embed_norm: ln(p / "embed_norm", cfg.embed),
            enc: (0..stages).map(|s| blocks(p / "enc" / s, s)).collect(),
            fusions: (0..stages).map(|s| TextFusion::new(p / "fuse" / s, dim(s), cfg.text_dim, cfg.heads[s])).collect(),
            merges: (0..stages - 1).map(|s| PatchMerging::new(p / "merge" / s, dim(s))).collect(),
            bottleneck_norm: ln(p / "bottleneck_norm", dim(stages - 1)),
            expands: (0..stages - 1).map(|s| PatchExpand::new(p / "expand" / s, dim(s + 1), 2, dim(s))).collect(),
            concat: (0..stages - 1).map(|s| nn::linear(p / "concat" / s, 2 * dim(s), dim(s), Default::default())).collect(),
            dec: (0..stages - 1).map(|s| blocks(p / "dec" / s, s)).collect(),
            final_norm: ln(p / "final_norm", cfg.embed),
            final_expand: PatchExpand::new(p / "final_expand", cfg.embed, cfg.patch, cfg.embed),
            // With a stem it reads the stem's features, which are at the map's size and have seen
            // the frame at twice it.
            pixel: (cfg.pixel > 0).then(|| PixelPath::new(p / "pixel", cfg.pixel_channels(), cfg.pixel, cfg.embed, cfg.pos, cfg.input)),
            head: nn::linear(p / "head", cfg.embed, 1, nn::LinearConfig { bias: false, ..Default::default() }),
            smooth: Smooth::new(cfg.smooth, p.device()),
            explore: cfg.explore.as_ref().map(|e| ExploreHead::new(e, cfg.input, p.device())),
            detector: match &cfg.explore {
                Some(e) if cfg.detector > 0 => Some(Detector::new(p / "detector", cfg, e.frame)),
                _ => None,
            },
        }
    }

    pub fn encode_text(&self, ids: &Tensor) -> TextFeatures {
        self.text.forward(ids)
    }

    /// `frames`: [B, 3, H, W] in 0..=255 (u8, or floats from [`crate::train::augment`]), (H, W) =
    /// [`UNetConfig::image_size`]; `ids`: [B, T] from [`crate::text::tokenize`].
    /// Returns the map [B, S, S] in (0, 1).
    pub fn forward(&self, frames: &Tensor, ids: &Tensor) -> Tensor {
        self.forward_logits(frames, ids).sigmoid()
    }

    /// The map before its sigmoid, [B, S, S].
    pub fn forward_logits(&self, frames: &Tensor, ids: &Tensor) -> Tensor {
        self.run(frames, ids, false).map
    }

    /// The map's logits and what training's share loss reads.
    pub fn forward_all(&self, frames: &Tensor, ids: &Tensor) -> Forward {
        self.run(frames, ids, true)
    }

    /// With `pixels`, the detector's pixel logits too (a logit of every frame pixel, which only
    /// the training loss reads).
    fn run(&self, frames: &Tensor, ids: &Tensor, pixels: bool) -> Forward {
        let device = self.head.ws.device();
        let t = self.encode_text(&ids.to_device(device));
        let frames = frames.to_device(device);
        // With the detector the frame is resized to the square as the service resizes it
        // without one (in u8), so the U-Net sees the same input either way.
        let square = match &self.detector {
            Some(_) => normalize(&resize(&frames, self.cfg.image_side(), self.cfg.image_side()), device),
            None => normalize(&frames, device),
        };
        let logits = self.trunk_logits(&square, &t);
        match (&self.explore, &self.detector) {
            (Some(e), Some(d)) => {
                let (q, pixels) = d.forward(&frames, &t, &logits, Q_OFFSET, pixels);
                Forward { map: e.map_logits(&q), share: Some(q), pixels }
            }
            (Some(e), None) => {
                let q = e.share(&logits);
                Forward { map: e.map_logits(&q), share: Some(q), pixels: None }
            }
            (None, _) => Forward { map: logits, share: None, pixels: None },
        }
    }

    /// The network before the exploration head, [B, S, S], from its square input.
    fn trunk_logits(&self, images: &Tensor, t: &TextFeatures) -> Tensor {
        let pixels = self.stem.iter().fold(images.shallow_clone(), |x, conv| conv.forward(&x).gelu("none"));
        let mut x = self.embed_norm.forward(&self.embed.forward(&pixels).permute([0, 2, 3, 1]));
        let stages = self.enc.len();
        let mut skips = Vec::with_capacity(stages);
        for s in 0..stages {
            for b in &self.enc[s] {
                x = b.forward(&x);
            }
            x = self.fusions[s].forward(&x, t);
            if s + 1 < stages {
                skips.push(x.shallow_clone());
                x = self.merges[s].forward(&x);
            }
        }
        x = self.bottleneck_norm.forward(&x);
        for s in (0..stages - 1).rev() {
            x = self.expands[s].forward(&x);
            x = self.concat[s].forward(&Tensor::cat(&[&x, &skips[s]], 3));
            for b in &self.dec[s] {
                x = b.forward(&x);
            }
        }
        let mut x = self.final_expand.forward(&self.final_norm.forward(&x));
        if let Some(p) = &self.pixel {
            x = p.forward(&pixels, &x);
        }
        let mut logits = self.head.forward(&x).squeeze_dim(3);
        if let Some(s) = &self.smooth {
            logits = s.forward(&logits);
        }
        logits
    }
}

/// H×W×3 u8 frames → [B, 3, S, S] u8, resized (antialiased bilinear, aspect distorted like the
/// reference's cv2 resize to 224×224). libtorch resizes u8 channels-last images in fixed point,
/// 6–15× faster than through floats and within one level of them; through floats this resize
/// took a tenth of the cpu preset's time per map.
pub fn resize_frames(frames: &[(&[u8], usize, usize)], size: (i64, i64)) -> Tensor {
    // Frames of one size (the render size, the usual case) go through one resize call.
    if let Some(&(_, w, h)) = frames.first() {
        if frames.len() > 1 && frames.iter().all(|f| (f.1, f.2) == (w, h)) {
            let mut bytes = Vec::with_capacity(frames.len() * w * h * 3);
            for f in frames {
                bytes.extend_from_slice(&f.0[..w * h * 3]);
            }
            return resize_u8(&Tensor::from_slice(&bytes).view([frames.len() as i64, h as i64, w as i64, 3]), size);
        }
    }
    let parts: Vec<Tensor> = frames
        .iter()
        .map(|&(rgb, w, h)| resize_u8(&Tensor::from_slice(rgb).view([1, h as i64, w as i64, 3]), size))
        .collect();
    Tensor::cat(&parts, 0)
}

/// [B, h, w, 3] u8 → [B, 3, H, W] u8: contiguous when resized. At the frames' own size (the
/// detector's input) they stay in channels-last order: the U-Net's resize to its square is
/// 2.8× faster from there, and the detector reads that order as it is (no 4 MB copy a batch).
fn resize_u8(frames: &Tensor, (h, w): (i64, i64)) -> Tensor {
    let s = frames.size();
    let chw = frames.permute([0, 3, 1, 2]);
    if (s[1], s[2]) == (h, w) {
        chw
    } else {
        resize(&chw, h, w).contiguous()
    }
}

/// [B, C, h, w] float or u8 → [B, C, H, W], antialiased bilinear (the same for frames, labels and maps).
pub fn resize(x: &Tensor, h: i64, w: i64) -> Tensor {
    let s = x.size();
    if s[2] == h && s[3] == w {
        return x.shallow_clone();
    }
    x.internal_upsample_bilinear2d_aa([h, w], false, None, None)
}

/// [B, 3, S, S] in 0..=255 → the network's normalised float input.
fn normalize(x: &Tensor, device: Device) -> Tensor {
    let mean = Tensor::from_slice(&MEAN).to_kind(Kind::Float).view([1, 3, 1, 1]).to_device(device);
    let std = Tensor::from_slice(&STD).to_kind(Kind::Float).view([1, 3, 1, 1]).to_device(device);
    (x.to_device(device).to_kind(Kind::Float) / 255.0 - mean) / std
}

/// A model with its weights in a fresh VarStore.
pub struct Model {
    pub vs: nn::VarStore,
    pub net: UNet,
}

impl Model {
    pub fn new(cfg: &UNetConfig, device: Device) -> Self {
        let vs = nn::VarStore::new(device);
        let net = UNet::new(&vs.root(), cfg);
        Self { vs, net }
    }

    /// Maps [B, S, S] for u8 inputs [B, 3, S, S] and token ids [B, T], without gradients.
    pub fn predict(&self, images_u8: &Tensor, ids: &Tensor) -> Tensor {
        tch::no_grad(|| self.net.forward(images_u8, ids))
    }
}

#[cfg(test)]
mod tests;
