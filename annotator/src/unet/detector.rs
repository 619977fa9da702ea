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
//! `eval::class_share`). Options: the U-Net's logits as a gate instead of a sum, a context window
//! of the neighbours' colours, a power of the probabilities before the cell means, the colours'
//! bits (docs/annotator.md, sessions 25–26).

use super::detector_cpu::{self, Layout, Pass};
use super::UNetConfig;
use crate::text::TextFeatures;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// The gate starts open: sigmoid(0 + 4) ≈ 0.98 for a fresh U-Net's logits near 0.
const GATE_OFFSET: f64 = 4.0;

#[derive(Debug)]
pub struct Detector {
    /// Learned features per quantised colour, [2^(3·bits), C]: the lookup table, learned.
    colours: Tensor,
    /// The pooled instruction → the last layer's weights and bias, [C + 1], and with a context
    /// window the context score's, [C + 1] more.
    text: nn::Linear,
    channels: i64,
    /// Bits kept of each colour channel.
    bits: i64,
    /// Side of the context window, 0 = none.
    context: i64,
    /// Power of the pixels' probabilities in the cell means.
    power: f64,
    /// The U-Net's logits gate the pixels' probabilities instead of adding to their logits.
    gate: bool,
    /// With a context window: 1 / the frame pixels inside it, per pixel [1, 1, H, W].
    inv_count: Option<Tensor>,
    /// Map cell of each frame row [H] and column [W].
    cell_y: Tensor,
    cell_x: Tensor,
    /// Means over each cell: [S, H] and [W, S].
    pool_y: Tensor,
    pool_x: Tensor,
    /// The same for the inference pass on the CPU: the cells of the rows and columns, the
    /// pixels of each cell [S, S], and `inv_count`'s values.
    cpu: CpuCells,
}

#[derive(Debug)]
struct CpuCells {
    cell_y: Vec<usize>,
    cell_x: Vec<usize>,
    pixels: Vec<f32>,
    inv_count: Vec<f32>,
}

/// One axis of the frame on `side` map cells: each of its `full` pixels' cell, each cell's pixels.
struct Axis {
    cells: Vec<usize>,
    counts: Vec<f32>,
}

fn axis(full: usize, side: usize) -> Axis {
    let cells: Vec<usize> = (0..full).map(|f| f * side / full).collect();
    let mut counts = vec![0f32; side];
    for &c in &cells {
        counts[c] += 1.0;
    }
    Axis { cells, counts }
}

impl Axis {
    /// The cells as a tensor [full], and the [side, full] mean over each cell.
    fn tensors(&self, device: Device) -> (Tensor, Tensor) {
        let (full, side) = (self.cells.len(), self.counts.len());
        let mut pool = vec![0f32; side * full];
        for (f, &c) in self.cells.iter().enumerate() {
            pool[c * full + f] = 1.0 / self.counts[c];
        }
        let cells: Vec<i64> = self.cells.iter().map(|&c| c as i64).collect();
        (Tensor::from_slice(&cells).to_device(device), Tensor::from_slice(&pool).view([side as i64, full as i64]).to_device(device))
    }
}

/// For each of `full` pixels, how many of the pixels within `r` of it lie inside the axis.
fn inside(full: usize, r: usize) -> Vec<f32> {
    (0..full).map(|i| ((i + r).min(full - 1) - i.saturating_sub(r) + 1) as f32).collect()
}

impl Detector {
    /// From `cfg`'s detector settings, for frames of `frame` = [width, height] and maps of `cfg.input`².
    pub fn new(p: nn::Path, cfg: &UNetConfig, frame: [usize; 2]) -> Self {
        let (channels, context, side) = (cfg.detector, cfg.detector_context, cfg.input);
        let device = p.device();
        let (xs, ys) = (axis(frame[0], side as usize), axis(frame[1], side as usize));
        let (cell_x, pool_x) = xs.tensors(device);
        let (cell_y, pool_y) = ys.tensors(device);
        let pixels = ys.counts.iter().flat_map(|&y| xs.counts.iter().map(move |&x| y * x)).collect();
        // 1 / the pixels of each pixel's window inside the frame, [H, W] row-major.
        let inv_count: Vec<f32> = if context > 0 {
            let r = context as usize / 2;
            let (along_x, along_y) = (inside(frame[0], r), inside(frame[1], r));
            along_y.iter().flat_map(|&y| along_x.iter().map(move |&x| 1.0 / (y * x))).collect()
        } else {
            Vec::new()
        };
        let inv_count_tensor = (context > 0).then(|| Tensor::from_slice(&inv_count).view([1, 1, frame[1] as i64, frame[0] as i64]).to_device(device));
        let cpu = CpuCells { cell_y: ys.cells, cell_x: xs.cells, pixels, inv_count };
        Self {
            colours: p.var("colours", &[1 << (3 * cfg.detector_bits), channels], nn::Init::Randn { mean: 0.0, stdev: 0.1 }),
            bits: cfg.detector_bits,
            text: nn::linear(&p / "text", cfg.text_dim, (channels + 1) * if context > 0 { 2 } else { 1 }, Default::default()),
            channels,
            context,
            power: cfg.detector_power,
            gate: cfg.detector_gate,
            inv_count: inv_count_tensor,
            cell_y,
            cell_x,
            pool_y,
            pool_x: pool_x.tr().contiguous(),
            cpu,
        }
    }

    /// `frames` [B, 3, H, W] in 0..=255, `prior` the U-Net's logits [B, S, S], `offset` added to
    /// every pixel's logit → (q [B, S, S] in (0, 1), with `pixels` every pixel's logit [B, H, W]
    /// for the training loss).
    pub fn forward(&self, frames: &Tensor, t: &TextFeatures, prior: &Tensor, offset: f64, pixels: bool) -> (Tensor, Option<Tensor>) {
        let (b, _, h, w) = frames.size4().expect("[B, 3, H, W]");
        let c = self.channels;
        // A pixel's score depends on its colour and the instruction only, so it is scored once
        // per colour and instruction ([U, 2^(3·bits)] for the batch's U distinct instructions)
        // and looked up per pixel: 1.5–1.7× the maps/s of scoring every pixel's features, the
        // same maps. A batch holds a few tasks, so one table per instruction, not per frame.
        let (distinct, which) = distinct_rows(&t.pooled);
        let wb = self.text.forward(&t.pooled.index_select(0, &distinct));
        if !pixels && frames.device() == Device::Cpu && frames.kind() == Kind::Uint8 {
            return (self.cpu_q(frames, &wb, &which, prior, offset), None);
        }
        let features = self.colours.gelu("none").tr();
        let colours = features.size()[1];
        let table = |at: i64| wb.narrow(1, at, c).matmul(&features) + wb.narrow(1, at + c, 1);
        // A colour index per pixel from the frame's own levels, in integers (no rounding); up to
        // 15 bits fit an i16, which is 6× faster here than computing in i64.
        let kind = if self.bits <= 5 { Kind::Int16 } else { Kind::Int };
        let levels = frames.to_kind(Kind::Uint8).bitwise_right_shift_tensor_scalar(8 - self.bits).to_kind(kind);
        let channel = |k: i64, shift: i64| levels.select(1, k) * (1 << shift);
        let index = (channel(0, 2 * self.bits) + channel(1, self.bits) + levels.select(1, 2)).to_kind(Kind::Int64).view([b, h * w]);
        let index = (index + which.to_device(frames.device()).view([b, 1]) * colours).view([-1]);
        let lookup = |at: i64| table(at).view([-1]).gather(0, &index, false).view([b, 1, h, w]);
        let mut score = lookup(0);
        if let Some(inv_count) = &self.inv_count {
            score += box_sum(&lookup(c + 1), self.context) * inv_count;
        }
        let own = score.view([b, h, w]) + offset;
        let power = |p: Tensor| if self.power == 1.0 { p } else { p.pow_tensor_scalar(self.power) };
        let pool = |p: &Tensor| self.pool_y.matmul(p).matmul(&self.pool_x);
        let cells = |m: &Tensor| m.index_select(1, &self.cell_y).index_select(2, &self.cell_x);
        if self.gate {
            // The surroundings may only lower a pixel's probability: a cell-wide raise lifts the
            // stone around an ore block, and the head's windows add that up like a small target.
            // The gate is one factor per cell, so it multiplies the cell's mean.
            let gate = (prior + GATE_OFFSET).sigmoid();
            let sure = own.sigmoid();
            let q = pool(&power(sure.shallow_clone())) * power(gate.shallow_clone());
            (q, pixels.then(|| (sure * cells(&gate)).clamp(1e-6, 1.0 - 1e-6).logit(None)))
        } else {
            let logits = own + cells(prior);
            (pool(&power(logits.sigmoid())), pixels.then_some(logits))
        }
    }
}

impl Detector {
    /// q without the pixel logits, for u8 frames on the CPU: [`detector_cpu::cell_means`] on
    /// the tables of the batch's colours made from the last layer's weights `wb` [U, ·].
    fn cpu_q(&self, frames: &Tensor, wb: &Tensor, which: &Tensor, prior: &Tensor, offset: f64) -> Tensor {
        let (b, _, h, w) = frames.size4().expect("[B, 3, H, W]");
        let c = self.channels;
        // The service's frames are in channels-last order ([`super::resize_frames`]).
        let hwc = frames.permute([0, 2, 3, 1]);
        let (frames, layout) = match (frames.is_contiguous(), hwc.is_contiguous()) {
            (false, true) => (hwc, Layout::Interleaved),
            _ => (frames.contiguous(), Layout::Planar),
        };
        let frames = Vec::<u8>::try_from(frames.view([-1])).expect("u8 frames");
        let (index, used) = detector_cpu::batch_colours(&frames, (h * w) as usize, self.bits as u32, layout);
        let features = self.colours.index_select(0, &Tensor::from_slice(&used)).gelu("none").tr();
        let table = |at: i64| wb.narrow(1, at, c).matmul(&features) + wb.narrow(1, at + c, 1);
        let values = |t: Tensor| Vec::<f32>::try_from(t.contiguous().view([-1])).expect("f32 tensor");
        let score = values(table(0) + offset);
        let context = self.inv_count.as_ref().map(|_| values(table(self.channels + 1)));
        let which = Vec::<i64>::try_from(which).expect("i64 rows");
        let prior_values = (!self.gate).then(|| values(prior.shallow_clone()));
        let side = prior.size()[1] as usize;
        let pass = Pass {
            index: &index,
            colours: used.len(),
            score: &score,
            context: context.as_deref().map(|c| (c, self.context as usize, &self.cpu.inv_count[..])),
            which: &which,
            prior: prior_values.as_deref(),
            power: self.power,
            cell_y: &self.cpu.cell_y,
            cell_x: &self.cpu.cell_x,
            cell_pixels: &self.cpu.pixels,
            side,
        };
        let q = Tensor::from_slice(&detector_cpu::cell_means((b as usize, h as usize, w as usize), &pass)).view([b, side as i64, side as i64]);
        if self.gate {
            let gate = (prior + GATE_OFFSET).sigmoid();
            q * if self.power == 1.0 { gate } else { gate.pow_tensor_scalar(self.power) }
        } else {
            q
        }
    }
}

/// The first row of each distinct row of `x` [B, D] ([U]), and the distinct row of each row ([B]).
fn distinct_rows(x: &Tensor) -> (Tensor, Tensor) {
    let (b, d) = x.size2().expect("[B, D]");
    let values = Vec::<f32>::try_from(x.detach().to_device(tch::Device::Cpu).contiguous().view([-1])).expect("f32 rows");
    let (mut distinct, mut which) = (Vec::<i64>::new(), Vec::with_capacity(b as usize));
    for r in 0..b as usize {
        let row = |k: usize| &values[k * d as usize..(k + 1) * d as usize];
        let u = distinct.iter().position(|&k| row(k as usize).iter().zip(row(r)).all(|(a, b)| a.to_bits() == b.to_bits()));
        which.push(u.unwrap_or_else(|| {
            distinct.push(r as i64);
            distinct.len() - 1
        }) as i64);
    }
    (Tensor::from_slice(&distinct).to_device(x.device()), Tensor::from_slice(&which))
}

/// The sum over the k×k window around each pixel of `x` [B, 1, H, W], zero outside the frame:
/// k shifted adds a pass, which is 4× faster here than libtorch's one-channel average pool.
fn box_sum(x: &Tensor, k: i64) -> Tensor {
    let (_, _, h, w) = x.size4().expect("[B, 1, H, W]");
    let r = k / 2;
    let padded = x.constant_pad_nd([r, r, r, r]);
    let rows = (1..k).fold(padded.narrow(2, 0, h), |s, i| s + padded.narrow(2, i, h));
    (1..k).fold(rows.narrow(3, 0, w), |s, j| s + rows.narrow(3, j, w))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `other` with `d`'s weights (one VarStore's draws are shared by the tests running beside it,
    /// so a seed cannot make two detectors the same).
    fn weights_of(d: &Detector, other: Detector) -> Detector {
        Detector { colours: d.colours.shallow_clone(), text: nn::Linear { ws: d.text.ws.shallow_clone(), bs: d.text.bs.as_ref().map(|b| b.shallow_clone()) }, ..other }
    }

    /// Instruction features with the pooled rows `pooled` [B, 16] (the detector reads only those).
    fn text(pooled: &Tensor) -> TextFeatures {
        let b = pooled.size()[0];
        TextFeatures { tokens: Tensor::zeros([b, 1, 16], (Kind::Float, Device::Cpu)), mask: Tensor::ones([b, 1], (Kind::Float, Device::Cpu)), pooled: pooled.shallow_clone() }
    }

    /// 8 channels, 16-wide text, 8×8 maps, the context window given.
    fn cfg(context: i64) -> UNetConfig {
        UNetConfig { input: 8, detector: 8, detector_context: context, ..UNetConfig::unit_test() }
    }

    #[test]
    fn the_gate_lowers_a_pixel_but_never_raises_it_above_its_colours_own_probability() {
        tch::manual_seed(5);
        let vs = nn::VarStore::new(Device::Cpu);
        let add = Detector::new(vs.root() / "d", &cfg(0), [40, 20]);
        // The same weights, gated.
        let gate = weights_of(&add, Detector { gate: true, ..Detector::new(vs.root() / "e", &cfg(0), [40, 20]) });
        let frames = Tensor::randint(256, [2, 3, 20, 40], (Kind::Uint8, Device::Cpu));
        let t = text(&Tensor::randn([2, 16], (Kind::Float, Device::Cpu)));
        let prior = |v: f64| Tensor::full([2, 8, 8], v, (Kind::Float, Device::Cpu));
        let p = |d: &Detector, v: f64| d.forward(&frames, &t, &prior(v), -2.0, true).1.unwrap().sigmoid();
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
    fn the_context_window_reads_the_neighbours_within_it_and_no_further() {
        tch::manual_seed(6);
        let vs = nn::VarStore::new(Device::Cpu);
        let d = Detector::new(vs.root() / "d", &cfg(5), [40, 20]);
        let t = text(&Tensor::randn([1, 16], (Kind::Float, Device::Cpu)));
        let prior = Tensor::zeros([1, 8, 8], (Kind::Float, Device::Cpu));
        let frames = Tensor::randint(256, [1, 3, 20, 40], (Kind::Uint8, Device::Cpu));
        let logit = |f: &Tensor| d.forward(f, &t, &prior, 0.0, true).1.unwrap().get(0).get(10).get(20).double_value(&[]);
        let base = logit(&frames);
        // Another colour two pixels away (inside the 5×5 window) moves the pixel's logit; three
        // pixels away it does not.
        let recolour = |y: i64, x: i64| {
            let f = frames.copy();
            let _ = f.get(0).narrow(1, y, 1).narrow(2, x, 1).fill_(0);
            logit(&f)
        };
        assert!((recolour(12, 22) - base).abs() > 1e-4, "a neighbour in the window counts");
        assert_eq!(recolour(13, 20), base, "a pixel outside the window does not");
        assert_eq!(recolour(10, 23), base, "a pixel outside the window does not");
    }

    #[test]
    fn the_context_mean_is_libtorchs_average_pool_over_the_pixels_inside_the_frame() {
        let vs = nn::VarStore::new(Device::Cpu);
        for k in [1, 3, 5] {
            let d = Detector::new(vs.root() / format!("d{k}"), &cfg(k), [40, 20]);
            let x = Tensor::randn([2, 1, 20, 40], (Kind::Float, Device::Cpu));
            let want = x.avg_pool2d([k, k], [1, 1], [k / 2, k / 2], false, false, None::<i64>);
            let got = box_sum(&x, k) * d.inv_count.as_ref().unwrap();
            assert!(got.allclose(&want, 1e-5, 1e-6, false), "k = {k}");
        }
    }

    #[test]
    fn a_pixels_score_reads_the_top_bits_of_each_channel() {
        let vs = nn::VarStore::new(Device::Cpu);
        let t = text(&Tensor::randn([1, 16], (Kind::Float, Device::Cpu)));
        let prior = Tensor::zeros([1, 8, 8], (Kind::Float, Device::Cpu));
        let frames = Tensor::randint(256, [1, 3, 20, 40], (Kind::Uint8, Device::Cpu));
        for bits in [4, 5, 6] {
            let d = Detector::new(vs.root() / format!("b{bits}"), &UNetConfig { detector_bits: bits, ..cfg(0) }, [40, 20]);
            let logits = |f: &Tensor| d.forward(f, &t, &prior, 0.0, true).1.unwrap();
            let dropped = 1i64 << (8 - bits);
            assert!(logits(&frames.bitwise_or(dropped - 1)).equal(&logits(&frames)), "{bits} bits: the low bits do not count");
            let moved = logits(&frames.bitwise_xor(dropped)).ne_tensor(&logits(&frames)).to_kind(Kind::Float).mean(Kind::Float).double_value(&[]);
            assert!(moved > 0.99, "{bits} bits: the lowest kept bit counts: {moved}");
        }
    }

    #[test]
    fn the_power_applies_to_each_pixels_probability_before_the_cell_means() {
        let vs = nn::VarStore::new(Device::Cpu);
        let frames = Tensor::randint(256, [2, 3, 20, 40], (Kind::Uint8, Device::Cpu));
        let t = text(&Tensor::randn([2, 16], (Kind::Float, Device::Cpu)));
        let prior = Tensor::randn([2, 8, 8], (Kind::Float, Device::Cpu));
        for gate in [false, true] {
            let one = Detector::new(vs.root() / format!("d{gate}"), &UNetConfig { detector_gate: gate, ..cfg(0) }, [40, 20]);
            let two = weights_of(&one, Detector { power: 2.0, ..Detector::new(vs.root() / format!("e{gate}"), &UNetConfig { detector_gate: gate, ..cfg(0) }, [40, 20]) });
            let logits = one.forward(&frames, &t, &prior, 2.0, true).1.unwrap();
            let (q, same) = two.forward(&frames, &t, &prior, 2.0, true);
            assert!(same.unwrap().allclose(&logits, 1e-6, 1e-6, false), "gate {gate}: the pixels' logits do not depend on the power");
            // The gated q takes the gate as one factor per cell: the same as gating each pixel.
            let want = one.pool_y.matmul(&logits.sigmoid().square()).matmul(&one.pool_x);
            assert!(q.allclose(&want, 1e-5, 1e-6, false), "gate {gate}");
        }
    }

    #[test]
    fn a_frames_pixels_do_not_depend_on_the_other_frames_and_instructions_of_its_batch() {
        let vs = nn::VarStore::new(Device::Cpu);
        let d = Detector::new(vs.root() / "d", &UNetConfig { detector_gate: true, detector_power: 2.0, ..cfg(3) }, [40, 20]);
        let (a, b) = (Tensor::randn([1, 16], (Kind::Float, Device::Cpu)), Tensor::randn([1, 16], (Kind::Float, Device::Cpu)));
        let pooled = Tensor::cat(&[&a, &b, &a, &a], 0);
        let (distinct, which) = distinct_rows(&pooled);
        assert_eq!((Vec::<i64>::try_from(&distinct).unwrap(), Vec::<i64>::try_from(&which).unwrap()), (vec![0, 1], vec![0, 1, 0, 0]));
        let frames = Tensor::randint(256, [4, 3, 20, 40], (Kind::Uint8, Device::Cpu));
        let prior = Tensor::randn([4, 8, 8], (Kind::Float, Device::Cpu));
        let (q, logits) = d.forward(&frames, &text(&pooled), &prior, -1.0, true);
        for k in 0..4 {
            let (qk, lk) = d.forward(&frames.narrow(0, k, 1), &text(&pooled.narrow(0, k, 1)), &prior.narrow(0, k, 1), -1.0, true);
            assert!(qk.allclose(&q.narrow(0, k, 1), 1e-5, 1e-6, false), "frame {k}: q");
            assert!(lk.unwrap().allclose(&logits.as_ref().unwrap().narrow(0, k, 1), 1e-5, 1e-6, false), "frame {k}: logits");
        }
    }

    #[test]
    fn the_cpu_inference_pass_gives_the_q_of_the_libtorch_ops() {
        let vs = nn::VarStore::new(Device::Cpu);
        let (a, b) = (Tensor::randn([1, 16], (Kind::Float, Device::Cpu)), Tensor::randn([1, 16], (Kind::Float, Device::Cpu)));
        let pooled = Tensor::cat(&[&a, &b, &a], 0);
        let t = text(&pooled);
        // 43 columns: the SIMD lanes' remainder is used too.
        let frames = Tensor::randint(256, [3, 3, 20, 43], (Kind::Uint8, Device::Cpu));
        let channels_last = frames.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2]);
        assert!(!channels_last.is_contiguous());
        let prior = Tensor::randn([3, 8, 8], (Kind::Float, Device::Cpu)) * 3.0;
        for (k, (gate, context, power, bits)) in [(false, 0, 1.0, 5), (true, 0, 1.0, 5), (true, 5, 3.0, 5), (false, 3, 2.5, 6), (true, 3, 4.0, 4)].into_iter().enumerate() {
            let cfg = UNetConfig { detector_gate: gate, detector_power: power, detector_bits: bits, ..cfg(context) };
            let d = Detector::new(vs.root() / format!("d{k}"), &cfg, [43, 20]);
            let (want, _) = d.forward(&frames, &t, &prior, -1.0, true);
            let (got, none) = tch::no_grad(|| d.forward(&frames, &t, &prior, -1.0, false));
            assert!(none.is_none());
            let diff = (&got - &want).abs().max().double_value(&[]);
            assert!(got.allclose(&want, 1e-5, 1e-6, false), "gate {gate}, context {context}, power {power}, {bits} bits: {diff}");
            // The same frames in the service's channels-last order.
            let (got, _) = tch::no_grad(|| d.forward(&channels_last, &t, &prior, -1.0, false));
            assert_eq!(got, tch::no_grad(|| d.forward(&frames, &t, &prior, -1.0, false)).0, "channels-last frames");
        }
    }

    #[test]
    fn the_cell_means_are_the_share_eval_counts() {
        // 10 rows onto 4 cells: 3, 2, 3, 2 rows (f·4/10), as `eval::class_share` assigns them.
        let (cells, pool) = axis(10, 4).tensors(Device::Cpu);
        assert_eq!(Vec::<i64>::try_from(&cells).unwrap(), vec![0, 0, 0, 1, 1, 2, 2, 2, 3, 3]);
        let mask: Vec<f32> = vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let means = Vec::<f32>::try_from(pool.matmul(&Tensor::from_slice(&mask))).unwrap();
        let want = [1.0 / 3.0, 1.0, 0.0, 0.5];
        assert!(means.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6), "{means:?}");
    }
}
