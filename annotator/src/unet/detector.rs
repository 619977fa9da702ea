//! The target detector (`annotator.unet_detector`, not in the paper): the exploration head's input
//! q made from every pixel of the frame at its render size, not from the U-Net's 64×64 map.
//!
//! Why: an ore block or a distant sheep is one or two pixels of the 256×160 render, and resizing
//! to the U-Net's square input averages those pixels into a tint of their neighbours. A lookup
//! table of pixel colour → P(target), counted on a task's 2,000 training frames, puts its most
//! likely pixel on the target in 87 % of iron's and 93 % of wool's held-out frames with a target
//! in view at the render size, 58 % and 78 % at 128×128, 43 % and 61 % at 64×64
//! (docs/annotator.md, session 25). So each frame pixel gets learned features of its quantised
//! colour (that table, learned), and a last layer made from the instruction scores them; the
//! U-Net's logits, broadcast from its map cell to the cell's pixels, add what the surroundings
//! say; and q is the mean of the pixels' sigmoids over each map cell: the expected share of the
//! cell the target fills, which is what the exploration head reads (the same cells as
//! `eval::class_share`).

use crate::text::TextFeatures;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// The gate starts open: sigmoid(0 + 4) ≈ 0.98 for a fresh U-Net's logits near 0.
const GATE_OFFSET: f64 = 4.0;

/// Bits kept of each colour channel: 32,768 colours, the lookup table's resolution above.
const BITS: i64 = 5;

#[derive(Debug)]
pub struct Detector {
    /// Learned features per quantised colour, [2^(3·BITS), C]: the lookup table, learned.
    colours: Tensor,
    /// The pooled instruction → the last layer's weights and bias, [C + 1].
    text: nn::Linear,
    channels: i64,
    /// The U-Net's logits gate the pixels' probabilities instead of adding to their logits.
    gate: bool,
    /// Undoes [`super::normalize`]: frame = x·scale + shift, in 0..=255.
    scale: Tensor,
    shift: Tensor,
    /// Map cell of each frame row [H] and column [W].
    cell_y: Tensor,
    cell_x: Tensor,
    /// Means over each cell: [S, H] and [W, S].
    pool_y: Tensor,
    pool_x: Tensor,
}

/// Cell of each of `full` frame pixels on an axis of `side` cells, and the [side, full] mean over them.
fn axis(full: i64, side: i64, device: Device) -> (Tensor, Tensor) {
    let cells: Vec<i64> = (0..full).map(|f| f * side / full).collect();
    let mut counts = vec![0f32; side as usize];
    for &c in &cells {
        counts[c as usize] += 1.0;
    }
    let mut pool = vec![0f32; (side * full) as usize];
    for (f, &c) in cells.iter().enumerate() {
        pool[c as usize * full as usize + f] = 1.0 / counts[c as usize];
    }
    (Tensor::from_slice(&cells).to_device(device), Tensor::from_slice(&pool).view([side, full]).to_device(device))
}

impl Detector {
    /// For frames of `frame` = [width, height] and maps of `side`².
    pub fn new(p: nn::Path, channels: i64, gate: bool, text_dim: i64, frame: [usize; 2], side: i64) -> Self {
        let device = p.device();
        let (cell_x, pool_x) = axis(frame[0] as i64, side, device);
        let (cell_y, pool_y) = axis(frame[1] as i64, side, device);
        let stat = |v: [f64; 3]| Tensor::from_slice(&v).to_kind(Kind::Float).view([1, 3, 1, 1]).to_device(device) * 255.0;
        Self {
            colours: p.var("colours", &[1 << (3 * BITS), channels], nn::Init::Randn { mean: 0.0, stdev: 0.1 }),
            text: nn::linear(&p / "text", text_dim, channels + 1, Default::default()),
            channels,
            gate,
            scale: stat(super::STD),
            shift: stat(super::MEAN),
            cell_y,
            cell_x,
            pool_y,
            pool_x: pool_x.tr().contiguous(),
        }
    }

    /// `frames` [B, 3, H, W] normalised, `prior` the U-Net's logits [B, S, S], `offset` added to
    /// every pixel's logit → (q [B, S, S] in (0, 1), every pixel's logit [B, H, W]).
    pub fn forward(&self, frames: &Tensor, t: &TextFeatures, prior: &Tensor, offset: f64) -> (Tensor, Tensor) {
        let (b, _, h, w) = frames.size4().expect("[B, 3, H, W]");
        let c = self.channels;
        // The frame's own 0..=255 levels, quantised: a colour index per pixel.
        let levels = (frames * &self.scale + &self.shift).round().clamp(0.0, 255.0).to_kind(Kind::Int64).bitwise_right_shift_tensor_scalar(8 - BITS);
        let (r, g, bl) = (levels.select(1, 0), levels.select(1, 1), levels.select(1, 2));
        let index = (r.bitwise_left_shift_tensor_scalar(2 * BITS) + g.bitwise_left_shift_tensor_scalar(BITS) + bl).view([b, h * w]);
        // A pixel's score depends on its colour and the instruction only, so it is scored once
        // per colour and frame ([B, 32,768]) and looked up per pixel: 1.5–1.7× the maps/s of
        // scoring every pixel's features, the same maps.
        let wb = self.text.forward(&t.pooled);
        let table = wb.narrow(1, 0, c).matmul(&self.colours.gelu("none").tr()) + wb.narrow(1, c, 1);
        let score = table.gather(1, &index, false).view([b, h, w]);
        let prior = prior.index_select(1, &self.cell_y).index_select(2, &self.cell_x);
        let logits = if self.gate {
            // The surroundings may only lower a pixel's probability: a cell-wide raise lifts the
            // stone around an ore block, and the head's windows add that up like a small target.
            let p = (score + offset).sigmoid() * (prior + GATE_OFFSET).sigmoid();
            p.clamp(1e-6, 1.0 - 1e-6).logit(None)
        } else {
            score + prior + offset
        };
        let q = self.pool_y.matmul(&logits.sigmoid()).matmul(&self.pool_x);
        (q, logits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gate_lowers_a_pixel_but_never_raises_it_above_its_colours_own_probability() {
        tch::manual_seed(5);
        let vs = nn::VarStore::new(Device::Cpu);
        let add = Detector::new(vs.root() / "d", 8, false, 16, [40, 20], 8);
        // The same weights, gated.
        let gate = Detector { gate: true, ..Detector::new(vs.root() / "d", 8, false, 16, [40, 20], 8) };
        let gate = Detector { colours: add.colours.shallow_clone(), text: nn::Linear { ws: add.text.ws.shallow_clone(), bs: add.text.bs.as_ref().map(|b| b.shallow_clone()) }, ..gate };
        let frames = Tensor::randn([2, 3, 20, 40], (Kind::Float, Device::Cpu));
        let t = TextFeatures { tokens: Tensor::zeros([2, 1, 16], (Kind::Float, Device::Cpu)), mask: Tensor::ones([2, 1], (Kind::Float, Device::Cpu)), pooled: Tensor::randn([2, 16], (Kind::Float, Device::Cpu)) };
        let prior = |v: f64| Tensor::full([2, 8, 8], v, (Kind::Float, Device::Cpu));
        let p = |d: &Detector, v: f64| d.forward(&frames, &t, &prior(v), -2.0).1.sigmoid();
        // The colour's own probability: the additive detector with a neutral prior.
        let own = p(&add, 0.0);
        assert!(p(&gate, 30.0).allclose(&own, 1e-5, 1e-5, false), "an open gate leaves the colour's probability");
        for v in [-10.0, 0.0, 10.0] {
            let excess = (p(&gate, v) - &own).max().double_value(&[]);
            assert!(excess < 1e-5, "prior {v}: raised by {excess}");
        }
        assert!((p(&add, 10.0) - &own).max().double_value(&[]) > 0.1, "the additive prior does raise pixels");
    }

    #[test]
    fn the_cell_means_are_the_share_eval_counts() {
        // 10 rows onto 4 cells: 3, 2, 3, 2 rows (f·4/10), as `eval::class_share` assigns them.
        let (cells, pool) = axis(10, 4, Device::Cpu);
        assert_eq!(Vec::<i64>::try_from(&cells).unwrap(), vec![0, 0, 0, 1, 1, 2, 2, 2, 3, 3]);
        let mask: Vec<f32> = vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let means = Vec::<f32>::try_from(pool.matmul(&Tensor::from_slice(&mask))).unwrap();
        let want = [1.0 / 3.0, 1.0, 0.0, 0.5];
        assert!(means.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{means:?}");
    }
}
