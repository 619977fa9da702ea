//! The exploration head (`annotator.unet_explore`, not in the paper): the U-Net's last layer is the
//! annotation's own arithmetic, so the network only has to find the instruction's target.
//!
//! The network's output q is, per map pixel, the share of it the target fills. Each exploration
//! window's score is the `semantic` scorer's formula over q (its centre-weighted fill of the window's
//! later zoom boxes, base + scale·fill^power), and the scores are fused as `annotate` fuses them:
//! every pixel's average over the windows written over it, blurred, resized to the map, then the
//! sigmoid. All of it but the power and the sigmoid is linear, so it is two fixed matrices.
//!
//! Why: the annotation's cells are fixed in the frame (the windows' edges), so where a distant
//! target's spot falls depends on where it sits among them. Without this head the U-Net must learn
//! that from the data, which needed ten times the paper's 2,000 frames a task (docs/annotator.md,
//! sessions 18–20); here it is exact, and what is left to learn is local: which pixels are the
//! target. With a MineCLIP-like `torchscript` scorer the same head is a prior, not the labels'
//! exact form.

use crate::explore::{Geometry, PxBox};
use crate::fuse::{self, FuseParams};
use crate::scorer::semantic::weights;
use common::config::AnnotatorConfig;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

/// q = sigmoid(logit + this): a fresh network starts from a dark map (q ≈ 0.02), as most frames'
/// annotations are, instead of every window half full.
pub(crate) const Q_OFFSET: f64 = -6.0;
/// Keeps the fill's power differentiable where a window holds nothing.
const FILL_EPS: f64 = 1e-4;

/// What the head is built from, stored in `unet.json` so that a checkpoint rebuilds it alone. Its
/// own copy of those settings, not an `AnnotatorConfig`: a checkpoint keeps its meaning and still
/// loads when the annotator's other settings change.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ExploreHeadConfig {
    /// The frame the windows are laid out on, width and height (the world's render size).
    pub frame: [usize; 2],
    pub window_frac: f64,
    pub grid: usize,
    pub fine_window_frac: f64,
    pub fine_grid: usize,
    pub even_positions: bool,
    pub zoom_frames: usize,
    pub write_from_frame: usize,
    pub fuse_guard: f64,
    pub blur_scale: f64,
    pub sigmoid_gain: f64,
    pub sigmoid_center: f64,
    pub semantic_from_frame: usize,
    pub semantic_logit_base: f64,
    pub semantic_logit_scale: f64,
    pub semantic_fill_power: f64,
    pub semantic_centre_sigma: f64,
}

impl ExploreHeadConfig {
    pub fn new(a: &AnnotatorConfig, width: usize, height: usize) -> Self {
        Self {
            frame: [width, height],
            window_frac: a.window_frac,
            grid: a.grid,
            fine_window_frac: a.fine_window_frac,
            fine_grid: a.fine_grid,
            even_positions: a.even_positions,
            zoom_frames: a.zoom_frames,
            write_from_frame: a.write_from_frame,
            fuse_guard: a.fuse_guard,
            blur_scale: a.blur_scale,
            sigmoid_gain: a.sigmoid_gain,
            sigmoid_center: a.sigmoid_center,
            semantic_from_frame: a.semantic_from_frame,
            semantic_logit_base: a.semantic_logit_base,
            semantic_logit_scale: a.semantic_logit_scale,
            semantic_fill_power: a.semantic_fill_power,
            semantic_centre_sigma: a.semantic_centre_sigma,
        }
    }

    /// The annotator settings these stand for (the rest default), for [`Geometry`] and [`FuseParams`].
    pub fn annotator(&self) -> AnnotatorConfig {
        AnnotatorConfig {
            window_frac: self.window_frac,
            grid: self.grid,
            fine_window_frac: self.fine_window_frac,
            fine_grid: self.fine_grid,
            even_positions: self.even_positions,
            zoom_frames: self.zoom_frames,
            write_from_frame: self.write_from_frame,
            fuse_guard: self.fuse_guard,
            blur_scale: self.blur_scale,
            sigmoid_gain: self.sigmoid_gain,
            sigmoid_center: self.sigmoid_center,
            semantic_from_frame: self.semantic_from_frame,
            semantic_logit_base: self.semantic_logit_base,
            semantic_logit_scale: self.semantic_logit_scale,
            semantic_fill_power: self.semantic_fill_power,
            semantic_centre_sigma: self.semantic_centre_sigma,
            ..AnnotatorConfig::default()
        }
    }
}

#[derive(Debug)]
pub struct ExploreHead {
    side: i64,
    /// [S², N]: q (a row of map pixels) → each window's fill.
    fill: Tensor,
    /// [N, S²]: the windows' scores → the blurred average at the map's size.
    fuse: Tensor,
    base: f64,
    scale: f64,
    power: f64,
    gain: f64,
    center: f64,
}

impl ExploreHead {
    /// The head for maps of `side`², on `device`.
    pub fn new(cfg: &ExploreHeadConfig, side: i64, device: Device) -> Self {
        let a = cfg.annotator();
        let [w, h] = cfg.frame;
        let g = Geometry::new(w, h, &a);
        Self {
            side,
            fill: fill_matrix(&g, &a, side as usize).to_device(device),
            fuse: fuse_matrix(&g, &FuseParams::new(&a), side).to_device(device),
            base: a.semantic_logit_base,
            scale: a.semantic_logit_scale,
            power: a.semantic_fill_power,
            gain: a.sigmoid_gain,
            center: a.sigmoid_center,
        }
    }

    /// The network's logits [B, S, S] → the map's logits [B, S, S] (its sigmoid is the map).
    pub fn forward(&self, logits: &Tensor) -> Tensor {
        self.map_logits(&self.share(logits))
    }

    /// The network's logits [B, S, S] → the target share q they stand for.
    pub fn share(&self, logits: &Tensor) -> Tensor {
        (logits + Q_OFFSET).sigmoid()
    }

    /// Target shares [B, S, S] → the map's logits [B, S, S].
    pub fn map_logits(&self, q: &Tensor) -> Tensor {
        let b = q.size()[0];
        self.from_share(&q.view([b, -1])).view([b, self.side, self.side])
    }

    /// Target shares [B, S²] in [0, 1] → the map's logits [B, S²].
    pub fn from_share(&self, q: &Tensor) -> Tensor {
        let fills = q.matmul(&self.fill).clamp_min(0.0);
        let scores = (fills + FILL_EPS).pow_tensor_scalar(self.power) * self.scale + self.base;
        (scores.matmul(&self.fuse) - self.center) * self.gain
    }
}

/// Map pixel of a frame pixel along one axis: the one its centre lies in.
fn cell(x: usize, full: usize, side: usize) -> usize {
    (((x as f64 + 0.5) * side as f64 / full as f64) as usize).min(side - 1)
}

/// A box's centre weights along one axis, gathered onto the map's pixels along it.
fn axis(lo: usize, hi: usize, full: usize, side: usize, sigma: f64) -> Vec<f64> {
    let wts = if sigma > 0.0 { weights(lo, hi, sigma) } else { vec![1.0 / (hi - lo) as f64; hi - lo] };
    let mut out = vec![0f64; side];
    for (x, v) in (lo..hi).zip(wts) {
        out[cell(x, full, side)] += v;
    }
    out
}

/// [S², N]: window n's fill = Σ q·weight over its zoom boxes from `semantic_from_frame` on,
/// averaged over those boxes, each frame pixel reading the map pixel it lies in.
fn fill_matrix(g: &Geometry, a: &AnnotatorConfig, side: usize) -> Tensor {
    let n = g.windows.len();
    let mut m = vec![0f32; side * side * n];
    for (wi, zooms) in g.zooms.iter().enumerate() {
        let later: &[PxBox] = &zooms[a.semantic_from_frame..];
        for b in later {
            let fx = axis(b.x0, b.x1, g.width, side, a.semantic_centre_sigma);
            let fy = axis(b.y0, b.y1, g.height, side, a.semantic_centre_sigma);
            for (j, &vy) in fy.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                for (i, &vx) in fx.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                    m[(j * side + i) * n + wi] += (vy * vx / later.len() as f64) as f32;
                }
            }
        }
    }
    Tensor::from_slice(&m).view([(side * side) as i64, n as i64])
}

/// [N, S²]: row n is the blurred average that a score of 1 for window n alone and 0 elsewhere
/// gives (`fuse::blurred_average`), resized to the map as the labels are. The blur runs in
/// libtorch over all windows at once (the Rust blur would take ≈ 1 s a head).
fn fuse_matrix(g: &Geometry, p: &FuseParams, side: i64) -> Tensor {
    let (w, h, n) = (g.width, g.height, g.windows.len());
    let denom = fuse::cover_denominators(g, p);
    let mut avg = vec![0f32; n * w * h];
    for (wi, zooms) in g.zooms.iter().enumerate() {
        let img = &mut avg[wi * w * h..(wi + 1) * w * h];
        for b in &zooms[p.write_from_frame..] {
            for y in b.y0..b.y1 {
                for x in b.x0..b.x1 {
                    let d = denom[y * w + x];
                    if d > 0.0 {
                        img[y * w + x] += (1.0 / d) as f32;
                    }
                }
            }
        }
    }
    let (kw, kh) = fuse::blur_kernel(w, h, p);
    let mut x = Tensor::from_slice(&avg).view([n as i64, 1, h as i64, w as i64]);
    if kw > 1 {
        let k = Tensor::from_slice(&fuse::kernel(kw)).view([1, 1, 1, kw as i64]);
        let r = (kw / 2) as i64;
        x = x.reflection_pad2d([r, r, 0, 0]).conv2d(&k, None::<Tensor>, [1, 1], [0, 0], [1, 1], 1);
    }
    if kh > 1 {
        let k = Tensor::from_slice(&fuse::kernel(kh)).view([1, 1, kh as i64, 1]);
        let r = (kh / 2) as i64;
        x = x.reflection_pad2d([0, 0, r, r]).conv2d(&k, None::<Tensor>, [1, 1], [0, 0], [1, 1], 1);
    }
    super::resize(&x, side, side).to_kind(Kind::Float).view([n as i64, side * side])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn cfg(w: usize, h: usize) -> ExploreHeadConfig {
        ExploreHeadConfig::new(&AnnotatorConfig::default(), w, h)
    }

    #[test]
    fn fused_scores_equal_the_annotators_blurred_average_resized() {
        let c = cfg(128, 80);
        let a = c.annotator();
        let g = Geometry::new(128, 80, &a);
        let head = ExploreHead::new(&c, 32, Device::Cpu);
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let scores: Vec<f32> = (0..g.windows.len()).map(|_| rng.random_range(18.0..28.0)).collect();
        let want = fuse::blurred_average(&scores, &g, &FuseParams::new(&a));
        let want = super::super::resize(&Tensor::from_slice(&want).view([1, 1, 80, 128]), 32, 32).view([-1]);
        let got = Tensor::from_slice(&scores).view([1, -1]).matmul(&head.fuse).view([-1]);
        let diff = (got - want).abs().max().double_value(&[]);
        assert!(diff < 1e-4, "max difference {diff}");
    }

    #[test]
    fn a_map_from_the_target_mask_reproduces_the_annotation() {
        use crate::scorer::{semantic::SemanticScorer, RelevanceScorer, ScoreInput};
        let (w, h, side) = (128usize, 80usize, 32i64);
        let c = cfg(w, h);
        let a = c.annotator();
        let g = Geometry::new(w, h, &a);
        let head = ExploreHead::new(&c, side, Device::Cpu);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let (mut hits, mut worst, mut mean) = (0, 0f64, 0f64);
        for _ in 0..40 {
            // A target blob of 2–20 px a side anywhere in the frame.
            let (bw, bh) = (rng.random_range(2..20), rng.random_range(2..20));
            let (x0, y0) = (rng.random_range(0..w - bw), rng.random_range(0..h - bh));
            let mut sem = vec![0u8; w * h];
            for y in y0..y0 + bh {
                sem[y * w + x0..y * w + x0 + bw].fill(world::semantic::LOG);
            }
            let input = ScoreInput { width: w, height: h, rgb: &[], semantic: &sem, task: world::TaskKind::Log };
            let scores = SemanticScorer::new(&a).score(&input, &g).unwrap();
            let label = Tensor::from_slice(&fuse::fuse(&scores, &g, &FuseParams::new(&a))).view([1, 1, h as i64, w as i64]);
            let label = super::super::resize(&label, side, side).view([-1]);
            let mask = Tensor::from_slice(&sem.iter().map(|&s| f32::from(s == world::semantic::LOG)).collect::<Vec<_>>()).view([1, 1, h as i64, w as i64]);
            let q = super::super::resize(&mask, side, side).view([1, -1]);
            let map = head.from_share(&q).sigmoid().view([-1]);
            worst = worst.max((&map - &label).abs().max().double_value(&[]));
            mean += (&map - &label).abs().mean(Kind::Float).double_value(&[]) / 40.0;
            let peak = map.argmax(0, false).int64_value(&[]);
            let (lo, hi) = (label.min().double_value(&[]), label.max().double_value(&[]));
            hits += (label.double_value(&[peak]) >= lo + 0.8 * (hi - lo)) as usize;
        }
        assert!(hits >= 38, "the head's peak in the annotation's top fifth for {hits} of 40 blobs");
        // Measured: 40 of 40, a mean difference of 0.0033; single pixels on a spot's steep edge
        // differ by up to 0.34, where the head resizes before the sigmoid and the labels after it.
        assert!(mean < 0.01, "mean pixel difference {mean} (largest {worst})");
    }

    #[test]
    fn no_target_gives_the_flat_low_map_of_a_frame_without_one() {
        let head = ExploreHead::new(&cfg(128, 80), 32, Device::Cpu);
        let map = head.forward(&Tensor::full([2, 32, 32], -30.0, (Kind::Float, Device::Cpu))).sigmoid();
        let (lo, hi) = (map.min().double_value(&[]), map.max().double_value(&[]));
        assert!(hi - lo < 1e-4 && hi < 0.05, "range {lo}..{hi}");
    }
}
