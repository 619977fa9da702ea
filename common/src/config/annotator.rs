//! The `[annotator]` section: data collection, virtual exploration, the relevance scorer, the
//! multimodal U-Net, its training and the map service. `Default` is the cpu preset.
//!
//! Where the paper and the reference code disagree, the field says which one the default follows
//! and which value gives the other (docs/annotator.md has the table).

use super::ConfigError;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AnnotatorConfig {
    /// "semantic" (default, privileged ground truth for labels) or "torchscript".
    pub scorer: String,
    /// TorchScript video-text model for the "torchscript" scorer.
    pub torchscript_path: String,
    /// Random-agent frames collected per task for annotation (paper: 2,000).
    pub frames_per_task: usize,
    /// Frames per task collected from a disjoint seed range, for eval only.
    pub heldout_frames_per_task: usize,
    /// Random-agent steps per episode, and keep every `collect_every`-th frame of it.
    pub collect_episode_steps: usize,
    pub collect_every: usize,
    /// Share of kept frames whose camera is turned toward the nearest target (a random offset
    /// keeps it anywhere in the view); 0 = the paper's plain random-agent frames. A random agent
    /// rarely has a sheep in view (wool: 8 of 200 held-out frames), so its U-Net learns a dark map.
    pub collect_face_target: f64,
    /// Frames per MCAP part file: the unit of resumption of collect and annotate.
    pub part_frames: usize,

    /// Sliding box side as a share of the frame's width and height (paper: 15 %).
    pub window_frac: f64,
    /// Box positions per axis (paper: 9).
    pub grid: usize,
    /// A second, finer level of windows: boxes of this share of the frame (default 7.5 %, half the
    /// paper's) at `fine_grid`² positions, scored and fused with the 15 % ones. The 15 % grid alone
    /// averages to cells 6–7 px wide at 128×80 and misses thin trunks (81 % of peaks on a target
    /// pixel, 95 % with this level; docs/annotator.md). 0 = the paper's single 9×9 level: use it
    /// with a MineCLIP-cost `torchscript` scorer (81 clips a frame instead of 370).
    pub fine_window_frac: f64,
    pub fine_grid: usize,
    /// Coarse to fine: 0 (default) scores every window of both levels. k > 0 scores the fine
    /// windows only where they overlap one of the k best-scoring windows of the first level, and
    /// gives every other fine window the score of the first-level window whose centre is nearest
    /// its own: for a MineCLIP-cost `torchscript` scorer; k = 4 scores ≈ 110 clips a frame
    /// instead of 370 with the same accuracy on the built-in world (docs/annotator.md). Left out of the config file while 0, so that it does not change the annotator's
    /// fingerprint (and the U-Nets cached by it).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fine_top_k: usize,
    /// Window positions spread evenly, every window the same size (default). false = the
    /// reference's integer stride with the last row and column stretched to the border.
    pub even_positions: bool,
    /// Zoom frames per position, full frame → box (paper: 16).
    pub zoom_frames: usize,
    /// Zoom frames i ≥ this write the window's score into their box. Default: the paper, which
    /// averages "the overlapping windows" (the last frame's box is the window), i.e. 15. The
    /// reference writes i² > 150, i.e. 13 (boxes of frames 13, 14, 15).
    pub write_from_frame: usize,
    /// Added to the cover count when averaging: 0 = the paper's plain average; reference 0.1.
    pub fuse_guard: f64,
    /// Gaussian blur kernel = the smallest window's size rounded down to odd, times this (reference,
    /// one 15 % level: 37×23 on 256×160, i.e. 1.0; with the fine level 19×11); 0 = no blur.
    pub blur_scale: f64,
    /// Normalisation label = sigmoid(gain·(x − center)) (reference: 1.2, 21.8 on MineCLIP logits).
    pub sigmoid_gain: f64,
    pub sigmoid_center: f64,
    /// Semantic scorer: mean target fill over zoom frames i ≥ this ("the later frames"). 15 = the
    /// window's own frame: frames 12–14 reach past the window towards the frame's centre, which
    /// pulls the peak off targets near the border (measured in docs/annotator.md)...
    pub semantic_from_frame: usize,
    /// ...mapped to a MineCLIP-like logit base + scale·fill^power, so the reference's sigmoid applies
    /// (power < 1 keeps thin targets visible without saturating large ones).
    pub semantic_logit_base: f64,
    pub semantic_logit_scale: f64,
    pub semantic_fill_power: f64,
    /// Semantic scorer: a zoom frame's fill weights its pixels by a Gaussian of this σ (in units of
    /// the box's side) around the box's centre, as a video-text model reads the middle of the
    /// frames the clip zooms into. 0 = every pixel of the box counts the same (the uniform fill).
    /// Without it every window that holds a thin target scores the same wherever the target sits in
    /// it, and the averaged map's plateau (and so its peak) falls off the target.
    pub semantic_centre_sigma: f64,

    /// Side of the U-Net's square input (paper preset 224, cpu 64).
    pub unet_input: usize,
    /// Patch size of the patch embedding (paper: 4).
    pub unet_patch: usize,
    /// Channels C of the first stage (paper: 96); doubles at each patch merging.
    pub unet_embed: usize,
    /// Channels of a full-resolution path of two 3×3 convolutions on the input pixels, joined with
    /// the decoder's output before the head (not in the paper: its Swin-Unet sees pixels only in
    /// patches). With `unet_stem` it reads the stem's features instead of the pixels. 0 = none,
    /// the paper's network.
    pub unet_pixel: usize,
    /// Channels of a stride-2 3×3 convolution (and GELU) on the frame resized to twice
    /// `unet_input`, before the patch embedding; the map stays `unet_input` (not in the paper).
    /// 0 = none: the frame is resized to `unet_input`, as the reference does.
    pub unet_stem: usize,
    /// Stride-2 convolutions in that stem (not in the paper): the frame is resized to
    /// `unet_input`·2^layers, so 2 reads a 256×160 render at 256×256, every rendered pixel, where 1
    /// averages pairs of them (an ore block of one or two pixels into a faint tint). Left out of the
    /// config file while 1, so that it does not change the annotator's fingerprint.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub unet_stem_layers: usize,
    /// Channels of a learned map of the image's positions (one vector per map pixel) that the
    /// pixel path reads beside its input (not in the paper). The annotation's cells are fixed in
    /// the frame (the exploration windows' edges), so where a small target's peak falls depends on
    /// where it sits among them, which convolutions and windowed attention cannot see. Needs
    /// `unet_pixel`; `train_zoom` moves frames against those cells, so pair it with 0. 0 = none.
    pub unet_pos: usize,
    /// σ, in pixels of the map, of a fixed Gaussian blur of the U-Net's logits before the sigmoid
    /// (not in the paper): the annotations are smooth blobs, and a map expanded from 4×4-pixel
    /// tokens jitters from pixel to pixel, which moves its peak off the blob's top. 0 = none.
    pub unet_smooth: f64,
    /// The exploration head (not in the paper): the network's last layer is the annotation's own
    /// arithmetic. It predicts, per map pixel, the share the instruction's target fills; every
    /// exploration window scores that share as the `semantic` scorer does, and the scores are fused
    /// as `annotate` fuses them (average over the covering windows, blur, sigmoid), with this
    /// config's geometry at the world's render size. Where the windows put a small target's spot
    /// is then exact instead of learned. `train_zoom` moves frames against the windows, so it needs
    /// `train_zoom = 0`. Left out of the config file while false, so that it does not change the
    /// annotator's fingerprint.
    #[serde(default, skip_serializing_if = "is_false")]
    pub unet_explore: bool,
    /// Channels of the target detector (not in the paper; needs `unet_explore`): learned features
    /// of each pixel's quantised colour over the frame at the world's render size, scored by a last
    /// layer made from the instruction; their sigmoids, with the U-Net's logits added and averaged
    /// over each map cell, are the exploration head's target share. The U-Net alone sees the frame resized to its square input, where an
    /// ore block of two render pixels is a tint. 0 = none. Left out of the config file while 0, so
    /// that it does not change the annotator's fingerprint.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub unet_detector: usize,
    /// With the detector: the U-Net's logits gate each pixel's probability (a factor in (0, 1))
    /// instead of adding to its logit, so the surroundings can lower a pixel but not raise it.
    /// Left out of the config file while false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub unet_detector_gate: bool,
    /// With the detector: the side k (odd) of a window of frame pixels around each pixel whose
    /// colours add a second learned score, averaged, to its logit: an ore spot's stone around it
    /// against the dirt around a dirt pixel of the same tint. 0 = none. Left out of the config
    /// file while 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub unet_detector_context: usize,
    /// With the detector: each pixel's probability is raised to this power before the cell means,
    /// so that the faint probabilities spread over a cliff's stone add less to the windows (whose
    /// fill^0.5 lifts small fills) than the sure ones of an ore block. Left out of the config file
    /// while 1.
    #[serde(default = "one_f64", skip_serializing_if = "is_one_f64")]
    pub unet_detector_power: f64,
    /// With the detector: bits kept of each colour channel, 4 to 6 (a table of 2^(3·bits)
    /// colours). Left out of the config file while 5.
    #[serde(default = "five", skip_serializing_if = "is_five")]
    pub unet_detector_bits: usize,
    /// Swin blocks per encoder stage; the last stage is the bottleneck. Decoder mirrors them.
    pub unet_depths: Vec<usize>,
    /// Attention heads per stage.
    pub unet_heads: Vec<usize>,
    /// Attention window side in tokens (paper: 7).
    pub unet_window: usize,
    /// Width of the instruction's token features.
    pub text_dim: usize,
    /// Instruction tokens kept (words beyond are dropped).
    pub text_max_tokens: usize,
    /// Training: epochs over the annotated frames, Adam learning rate, batch, seed.
    pub epochs: usize,
    pub lr: f64,
    pub batch: usize,
    pub train_seed: u64,
    /// Balanced sampling: every training batch holds at least this share of frames whose
    /// annotation is not flat (the target in view), drawn round-robin from the shuffled positives,
    /// the rest from the shuffled others; an epoch keeps its number of batches. 0 = plain
    /// shuffling (the reference), and a task whose own share of positives is already higher is
    /// shuffled plainly too. With ~10 % positives (wool, iron) an MSE-trained U-Net learns a dark
    /// map everywhere (docs/annotator.md, Experiments).
    pub train_positive_share: f64,
    /// Weight of a scale-free peak loss added to the pixel MSE: the cross-entropy between the upper
    /// half of a non-flat annotation and the softmax of the U-Net's logits over the pixels
    /// (`train::peak_loss`). 0 = the reference's plain MSE.
    pub train_peak_loss: f64,
    /// Where the peak loss's target starts, as a share of the annotation's range above its
    /// minimum: 0.5 is the upper half; 0.8 is the top fifth, eval's top region.
    pub train_peak_from: f64,
    /// Training augmentation beside the flips: each frame is cropped to a random square of
    /// (1 − u · train_zoom) of its side (u uniform in [0, 1)) at a random place and resized back,
    /// its annotation alike: the zoom of walking toward a place, and shifts by parts of a patch.
    /// 0 = flips only.
    pub train_zoom: f64,
    /// Weight of a per-pixel loss on the exploration head's input (not in the paper; needs
    /// `unet_explore`): the binary cross-entropy between the network's target share q and the
    /// share of each map pixel that the instruction's target class fills in the frame's semantic
    /// map, the very input the `semantic` scorer made the annotation from. Like those labels it is
    /// privileged ground truth used only in training; the U-Net still sees only pixels. A target
    /// of one or two pixels is a speck in the annotation's blurred spot but a whole label here.
    /// 0 = the annotation's losses only. Left out of the config file while 0, so that it does not
    /// change the annotator's fingerprint.
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub train_share_loss: f64,
    /// libtorch intra-op threads for train/eval/serve. Above 1, run with OMP_WAIT_POLICY=PASSIVE on
    /// a shared machine: spinning OpenMP threads collapse throughput 5–10× (docs/annotator.md).
    pub torch_threads: usize,
    /// Held-out frames drawn in the (frame | annotation | U-Net map) PNG strip.
    pub strip_frames: usize,

    /// Requests answered in one forward pass at most, and how long the first waits for company.
    pub serve_max_batch: usize,
    pub serve_max_wait_us: u64,
    /// Forward passes at once, each on one libtorch thread, for batches of at least 8 frames a
    /// pass (U-Net replicas on threads of their own; smaller batches stay on one thread).
    pub serve_workers: usize,
    /// How often the service looks for a new U-Net checkpoint, in seconds.
    pub serve_reload_s: f64,
}

impl Default for AnnotatorConfig {
    fn default() -> Self {
        Self {
            scorer: "semantic".into(),
            torchscript_path: String::new(),
            frames_per_task: 2000,
            heldout_frames_per_task: 200,
            collect_episode_steps: 200,
            collect_every: 8,
            collect_face_target: 0.0,
            part_frames: 250,
            window_frac: 0.15,
            grid: 9,
            fine_window_frac: 0.075,
            fine_grid: 17,
            fine_top_k: 0,
            even_positions: true,
            zoom_frames: 16,
            write_from_frame: 15,
            fuse_guard: 0.0,
            blur_scale: 1.0,
            sigmoid_gain: 1.2,
            sigmoid_center: 21.8,
            semantic_from_frame: 15,
            semantic_logit_base: 18.0,
            semantic_logit_scale: 10.0,
            semantic_fill_power: 0.5,
            semantic_centre_sigma: 0.15,
            unet_input: 64,
            unet_patch: 4,
            unet_embed: 32,
            unet_pixel: 0,
            unet_smooth: 0.0,
            unet_explore: false,
            unet_detector: 0,
            unet_detector_gate: false,
            unet_detector_context: 0,
            unet_detector_power: 1.0,
            unet_detector_bits: 5,
            unet_stem: 0,
            unet_stem_layers: 1,
            unet_pos: 0,
            unet_depths: vec![2, 2, 2],
            unet_heads: vec![2, 4, 8],
            unet_window: 4,
            text_dim: 32,
            text_max_tokens: 8,
            epochs: 30,
            lr: 2e-3,
            batch: 32,
            train_seed: 1234,
            train_positive_share: 0.0,
            train_peak_loss: 0.0,
            train_peak_from: 0.5,
            train_zoom: 0.0,
            train_share_loss: 0.0,
            torch_threads: 1,
            strip_frames: 6,
            serve_max_batch: 32,
            serve_max_wait_us: 2000,
            serve_workers: 2,
            serve_reload_s: 5.0,
        }
    }
}

impl AnnotatorConfig {
    /// The same settings with the paper's and reference's exploration geometry: one level of
    /// `window_frac` boxes at the reference's integer stride (no fine level, no even spread).
    pub fn paper_geometry(&self) -> Self {
        Self { fine_window_frac: 0.0, even_positions: false, fine_top_k: 0, ..self.clone() }
    }

    /// The `semantic` scorer's MineCLIP-like logit of a target fill in [0, 1]: base + scale·fill^power.
    /// The annotator scores zoom clips with it; the actor's r_clip stand-in scores real clips.
    pub fn semantic_logit(&self, fill: f64) -> f64 {
        self.semantic_logit_base + self.semantic_logit_scale * fill.powf(self.semantic_fill_power)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |k: &str, v: String, allowed: &str| Err(ConfigError(format!("annotator.{k} = {v} is not allowed: {allowed}")));
        if !["semantic", "torchscript"].contains(&self.scorer.as_str()) {
            return bad("scorer", format!("{:?}", self.scorer), "one of semantic, torchscript");
        }
        if self.scorer == "torchscript" && self.torchscript_path.is_empty() {
            return Err(ConfigError("annotator.torchscript_path is empty but annotator.scorer = \"torchscript\" needs a model file".into()));
        }
        if !(self.window_frac > 0.0 && self.window_frac <= 1.0) {
            return bad("window_frac", self.window_frac.to_string(), "in (0, 1]");
        }
        if !(1..=64).contains(&self.grid) {
            return bad("grid", self.grid.to_string(), "between 1 and 64");
        }
        if !(self.fine_window_frac >= 0.0 && self.fine_window_frac < self.window_frac) {
            return bad("fine_window_frac", self.fine_window_frac.to_string(), "in [0, annotator.window_frac) (0 = one level, the paper's)");
        }
        if !(1..=64).contains(&self.fine_grid) {
            return bad("fine_grid", self.fine_grid.to_string(), "between 1 and 64");
        }
        if self.fine_top_k > 0 && self.fine_window_frac == 0.0 {
            return bad("fine_top_k", self.fine_top_k.to_string(), "0 unless annotator.fine_window_frac sets a fine level to refine");
        }
        if self.fine_top_k > self.grid * self.grid {
            return bad("fine_top_k", self.fine_top_k.to_string(), &format!("at most the first level's {} windows (annotator.grid²)", self.grid * self.grid));
        }
        if !(2..=64).contains(&self.zoom_frames) {
            return bad("zoom_frames", self.zoom_frames.to_string(), "between 2 and 64");
        }
        if self.write_from_frame >= self.zoom_frames {
            return bad("write_from_frame", self.write_from_frame.to_string(), "below annotator.zoom_frames");
        }
        if self.semantic_from_frame >= self.zoom_frames {
            return bad("semantic_from_frame", self.semantic_from_frame.to_string(), "below annotator.zoom_frames");
        }
        if !(self.fuse_guard >= 0.0 && self.fuse_guard.is_finite()) {
            return bad("fuse_guard", self.fuse_guard.to_string(), "finite and ≥ 0");
        }
        if !(self.semantic_fill_power > 0.0 && self.semantic_fill_power <= 4.0) {
            return bad("semantic_fill_power", self.semantic_fill_power.to_string(), "in (0, 4]");
        }
        if !(self.semantic_centre_sigma >= 0.0 && self.semantic_centre_sigma <= 10.0) {
            return bad("semantic_centre_sigma", self.semantic_centre_sigma.to_string(), "in [0, 10] (0 = uniform)");
        }
        if !(self.blur_scale >= 0.0 && self.blur_scale <= 10.0) {
            return bad("blur_scale", self.blur_scale.to_string(), "in [0, 10]");
        }
        if self.collect_every == 0 || self.collect_episode_steps == 0 || self.part_frames == 0 {
            return bad("collect_every/collect_episode_steps/part_frames", "0".into(), "at least 1");
        }
        if !(self.collect_face_target >= 0.0 && self.collect_face_target <= 1.0) {
            return bad("collect_face_target", self.collect_face_target.to_string(), "in [0, 1]");
        }
        if !(16..=1024).contains(&self.unet_input) || self.unet_input % 16 != 0 {
            return bad("unet_input", self.unet_input.to_string(), "a multiple of 16 between 16 and 1024");
        }
        if self.unet_depths.is_empty() || self.unet_depths.len() != self.unet_heads.len() {
            return bad("unet_depths", format!("{:?}", self.unet_depths), "non-empty, as long as annotator.unet_heads");
        }
        let tokens = self.unet_input / self.unet_patch.max(1);
        if self.unet_patch == 0 || self.unet_input % self.unet_patch != 0 || tokens % (1 << (self.unet_depths.len() - 1)) != 0 {
            return bad("unet_patch", self.unet_patch.to_string(), "divides unet_input, and the token grid halves cleanly at every stage");
        }
        for (s, &h) in self.unet_heads.iter().enumerate() {
            if h == 0 || (self.unet_embed << s) % h != 0 {
                return bad("unet_heads", format!("{:?}", self.unet_heads), "each divides its stage's channels unet_embed·2^stage");
            }
        }
        if !(self.unet_smooth >= 0.0 && self.unet_smooth <= 8.0) {
            return bad("unet_smooth", self.unet_smooth.to_string(), "in [0, 8] pixels (0 = none)");
        }
        if self.unet_stem > 256 {
            return bad("unet_stem", self.unet_stem.to_string(), "0 (none) to 256 channels");
        }
        if !(1..=3).contains(&self.unet_stem_layers) {
            return bad("unet_stem_layers", self.unet_stem_layers.to_string(), "1 to 3 stride-2 convolutions");
        }
        if self.unet_pixel > 256 {
            return bad("unet_pixel", self.unet_pixel.to_string(), "0 (none) to 256 channels");
        }
        if self.unet_pos > 64 {
            return bad("unet_pos", self.unet_pos.to_string(), "0 (none) to 64 channels");
        }
        if self.unet_pos > 0 && self.unet_pixel == 0 {
            return bad("unet_pos", self.unet_pos.to_string(), "0 unless unet_pixel is set (the pixel path reads it)");
        }
        if self.unet_explore && self.train_zoom > 0.0 {
            return bad("unet_explore", "true".into(), "false unless annotator.train_zoom = 0 (the zoom augmentation moves frames against the exploration windows the head is built on)");
        }
        if !(self.train_share_loss >= 0.0 && self.train_share_loss <= 100.0) {
            return bad("train_share_loss", self.train_share_loss.to_string(), "in [0, 100] (0 = none)");
        }
        if self.unet_detector > 256 {
            return bad("unet_detector", self.unet_detector.to_string(), "0 (none) to 256 channels");
        }
        if self.unet_detector > 0 && !self.unet_explore {
            return bad("unet_detector", self.unet_detector.to_string(), "0 unless annotator.unet_explore = true (it makes the exploration head's input)");
        }
        if self.unet_detector_gate && self.unet_detector == 0 {
            return bad("unet_detector_gate", "true".into(), "false unless annotator.unet_detector > 0 (it gates the detector's pixels)");
        }
        if self.unet_detector_context > 0 && (self.unet_detector == 0 || self.unet_detector_context % 2 == 0 || self.unet_detector_context > 31) {
            return bad("unet_detector_context", self.unet_detector_context.to_string(), "0 (none), or an odd window side from 1 to 31 with annotator.unet_detector > 0");
        }
        if !(1.0..=4.0).contains(&self.unet_detector_power) || (self.unet_detector_power != 1.0 && self.unet_detector == 0) {
            return bad("unet_detector_power", self.unet_detector_power.to_string(), "in [1, 4], and 1 unless annotator.unet_detector > 0");
        }
        if !(4..=6).contains(&self.unet_detector_bits) {
            return bad("unet_detector_bits", self.unet_detector_bits.to_string(), "4 to 6 bits a colour channel");
        }
        if self.train_share_loss > 0.0 && !self.unet_explore {
            return bad("train_share_loss", self.train_share_loss.to_string(), "0 unless annotator.unet_explore = true (it is a loss on the exploration head's input)");
        }
        if self.unet_window == 0 || self.text_dim == 0 || self.text_max_tokens == 0 || self.batch == 0 {
            return bad("unet_window/text_dim/text_max_tokens/batch", "0".into(), "at least 1");
        }
        if !(self.train_positive_share >= 0.0 && self.train_positive_share <= 1.0) {
            return bad("train_positive_share", self.train_positive_share.to_string(), "in [0, 1] (0 = plain shuffling)");
        }
        if !(self.train_peak_loss >= 0.0 && self.train_peak_loss <= 100.0) {
            return bad("train_peak_loss", self.train_peak_loss.to_string(), "in [0, 100] (0 = plain MSE)");
        }
        if !(self.train_peak_from >= 0.0 && self.train_peak_from <= 0.95) {
            return bad("train_peak_from", self.train_peak_from.to_string(), "in [0, 0.95]");
        }
        if !(self.train_zoom >= 0.0 && self.train_zoom <= 0.9) {
            return bad("train_zoom", self.train_zoom.to_string(), "in [0, 0.9] (0 = flips only)");
        }
        if !(self.lr > 0.0 && self.lr < 1.0) {
            return bad("lr", self.lr.to_string(), "in (0, 1)");
        }
        if !(1..=1024).contains(&self.serve_max_batch) {
            return bad("serve_max_batch", self.serve_max_batch.to_string(), "between 1 and 1024");
        }
        if !(1..=64).contains(&self.serve_workers) {
            return bad("serve_workers", self.serve_workers.to_string(), "between 1 and 64");
        }
        if !(1..=64).contains(&self.torch_threads) {
            return bad("torch_threads", self.torch_threads.to_string(), "between 1 and 64");
        }
        Ok(())
    }
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

fn five() -> usize {
    5
}

fn is_five(n: &usize) -> bool {
    *n == 5
}

fn one_f64() -> f64 {
    1.0
}

fn is_one_f64(x: &f64) -> bool {
    *x == 1.0
}

fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

fn is_false(b: &bool) -> bool {
    !*b
}
