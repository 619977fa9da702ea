//! Training the multimodal U-Net on (frame, instruction, annotation) tuples (paper §3.2.2): pixel
//! MSE on the sigmoid map, as the reference; Adam with cosine decay instead of the reference's SGD
//! (docs/annotator.md), horizontal flips and (`train_zoom`) random crops. One checkpoint per epoch, so
//! `train` resumes.

use crate::dataset::{self, Layout, Sample, Split};
use crate::progress;
use crate::text::tokenize;
use crate::unet::{self, Model, UNetConfig};
use anyhow::{bail, Context, Result};
use common::config::{AnnotatorConfig, Config};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::nn::OptimizerConfig;
use tch::{Device, Tensor};
use world::TaskKind;

/// Tensors of a labelled set at the U-Net's input size.
pub struct LabelledSet {
    /// [N, 3, S, S] u8.
    pub images: Tensor,
    /// [N, S, S] in [0, 1].
    pub targets: Tensor,
    /// With the exploration head and no detector, [N, S, S]: the share of each map pixel the
    /// task's target fills in the semantic map (`train_share_loss`'s label); else empty.
    pub shares: Tensor,
    /// With the detector, [N, H, W] u8 at its frame size: 1 where the semantic map shows the
    /// task's target (its per-pixel label); else empty.
    pub masks: Tensor,
    /// [N, T] int64.
    pub ids: Tensor,
    pub tasks: Vec<TaskKind>,
    pub samples: Vec<Sample>,
    /// The annotation at frame resolution, [0, 1].
    pub labels: Vec<Vec<f32>>,
}

impl LabelledSet {
    pub fn len(&self) -> usize {
        self.tasks.len()
    }
    pub fn is_empty(&self) -> bool {
        self.tasks.is_empty()
    }

    /// Per frame: its annotation (at the U-Net's size) is not flat, i.e. the target is in view
    /// (range ≥ [`crate::eval::FLAT_RANGE`], the definition the held-out metrics use).
    pub fn non_flat(&self) -> Vec<bool> {
        if self.is_empty() {
            return Vec::new();
        }
        let t = self.targets.flatten(1, -1);
        let range = t.amax([1i64].as_slice(), false) - t.amin([1i64].as_slice(), false);
        Vec::<f32>::try_from(range.to_kind(tch::Kind::Float)).expect("f32 ranges").into_iter().map(|r| r >= crate::eval::FLAT_RANGE).collect()
    }

    /// From in-memory tuples (tests, synthetic data): frame, its task, its map in [0, 1].
    pub fn from_parts(items: Vec<(Sample, TaskKind, Vec<f32>)>, cfg: &UNetConfig, keep_samples: bool) -> Self {
        let mut b = SetBuilder::new(cfg, keep_samples);
        b.push(items);
        b.finish()
    }

    /// Part by part, so that only one part's frames at render resolution are in memory at a time
    /// (20,000 of them whole are ≈ 6.5 GB; the set's own tensors a fifth of that).
    pub fn load(layout: &Layout, tasks: &[TaskKind], split: Split, cfg: &UNetConfig, keep_samples: bool) -> Result<Self> {
        let mut b = SetBuilder::new(cfg, keep_samples);
        for &task in tasks {
            let before = b.tasks.len();
            for p in layout.labelled_parts(task, split) {
                b.push(read_part(layout, task, split, p)?);
            }
            if b.tasks.len() == before {
                return Err(no_frames(layout, task, split));
            }
        }
        Ok(b.finish())
    }

    /// One part of a task's annotated frames, for readers that go through a set a part at a time.
    pub fn load_part(layout: &Layout, task: TaskKind, split: Split, part: usize, cfg: &UNetConfig, keep_samples: bool) -> Result<Self> {
        Ok(Self::from_parts(read_part(layout, task, split, part)?, cfg, keep_samples))
    }
}

fn read_part(layout: &Layout, task: TaskKind, split: Split, part: usize) -> Result<Vec<(Sample, TaskKind, Vec<f32>)>> {
    let pairs = dataset::read_labelled_part(layout, task, split, part)?;
    Ok(pairs.into_iter().map(|(s, l)| (s, task, l.map.iter().map(|&v| v as f32 / 255.0).collect())).collect())
}

/// The error for a task with no annotated frames in a split.
pub fn no_frames(layout: &Layout, task: TaskKind, split: Split) -> anyhow::Error {
    anyhow::anyhow!("no annotated {} frames for task {task} under {}: run `annotator collect` and `annotator annotate`", split.name(), layout.root.display())
}

/// Accumulates a [`LabelledSet`]: each pushed batch of frames is resized into tensors at once
/// and, unless `keep_samples`, dropped.
struct SetBuilder<'a> {
    cfg: &'a UNetConfig,
    keep_samples: bool,
    images: Vec<Tensor>,
    targets: Vec<Tensor>,
    shares: Vec<Tensor>,
    masks: Vec<Tensor>,
    ids: Vec<Tensor>,
    tasks: Vec<TaskKind>,
    samples: Vec<Sample>,
    labels: Vec<Vec<f32>>,
}

impl<'a> SetBuilder<'a> {
    fn new(cfg: &'a UNetConfig, keep_samples: bool) -> Self {
        Self { cfg, keep_samples, images: Vec::new(), targets: Vec::new(), shares: Vec::new(), masks: Vec::new(), ids: Vec::new(), tasks: Vec::new(), samples: Vec::new(), labels: Vec::new() }
    }

    fn push(&mut self, items: Vec<(Sample, TaskKind, Vec<f32>)>) {
        let (s, size) = (self.cfg.input, self.cfg.image_size());
        for chunk in items.chunks(64) {
            let frames: Vec<(&[u8], usize, usize)> = chunk.iter().map(|(x, _, _)| (&x.rgb[..], x.meta.width as usize, x.meta.height as usize)).collect();
            self.images.push(unet::resize_frames(&frames, size));
            for (x, task, map) in chunk {
                let (w, h) = (x.meta.width as i64, x.meta.height as i64);
                let m = Tensor::from_slice(map).view([1, 1, h, w]);
                self.targets.push(unet::resize(&m, s, s).view([1, s, s]).clamp(0.0, 1.0));
                // Only what the share loss can read: a set for eval or the preset holds neither.
                if self.cfg.detector > 0 {
                    self.masks.push(target_mask(x, task.target_class(), size));
                } else if self.cfg.explore.is_some() {
                    // Synthetic frames may come without a semantic map: no target anywhere then.
                    let share = if x.semantic.len() == (w * h) as usize {
                        crate::eval::class_share(&x.semantic, w as usize, h as usize, s as usize, task.target_class())
                    } else {
                        vec![0.0; (s * s) as usize]
                    };
                    self.shares.push(Tensor::from_slice(&share).view([1, s, s]));
                }
                self.ids.push(Tensor::from_slice(&tokenize(task.instruction(), self.cfg.max_tokens as usize)).view([1, -1]));
                self.tasks.push(*task);
            }
        }
        if self.keep_samples {
            for (x, _, map) in items {
                self.samples.push(x);
                self.labels.push(map);
            }
        }
    }

    fn finish(self) -> LabelledSet {
        let cat = |v: Vec<Tensor>| if v.is_empty() { Tensor::zeros([0], (tch::Kind::Float, Device::Cpu)) } else { Tensor::cat(&v, 0) };
        LabelledSet { images: cat(self.images), targets: cat(self.targets), shares: cat(self.shares), masks: cat(self.masks), ids: cat(self.ids), tasks: self.tasks, samples: self.samples, labels: self.labels }
    }
}

/// [1, H, W] u8: 1 where the frame pixel nearest each of H×W shows `class` (0 without a semantic map).
fn target_mask(x: &Sample, class: u8, (h, w): (i64, i64)) -> Tensor {
    let (fw, fh) = (x.meta.width as usize, x.meta.height as usize);
    let (h, w) = (h as usize, w as usize);
    let mut m = vec![0u8; h * w];
    if x.semantic.len() == fw * fh {
        for y in 0..h {
            let row = ((y * fh + fh / 2) / h).min(fh - 1) * fw;
            for (i, v) in m[y * w..(y + 1) * w].iter_mut().enumerate() {
                *v = (x.semantic[row + ((i * fw + fw / 2) / w).min(fw - 1)] == class) as u8;
            }
        }
    }
    Tensor::from_slice(&m).view([1, h as i64, w as i64])
}

/// `unet.json` beside `unet.safetensors`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Checkpoint {
    pub unet: UNetConfig,
    /// Tasks the model was trained on; the service answers NOT_READY for the others.
    pub tasks: Vec<String>,
    /// Epochs completed, of `epochs`.
    pub epoch: usize,
    pub epochs: usize,
    pub losses: Vec<f64>,
}

impl Checkpoint {
    pub fn load(dir: &Path) -> Result<Option<Self>> {
        let p = dir.join("unet.json");
        if !p.is_file() || !dir.join("unet.safetensors").is_file() {
            return Ok(None);
        }
        Ok(Some(serde_json::from_slice(&std::fs::read(&p)?).with_context(|| format!("{} is not a checkpoint description", p.display()))?))
    }

    pub fn task_kinds(&self) -> Vec<TaskKind> {
        self.tasks.iter().filter_map(|t| t.parse().ok()).collect()
    }
}

/// Weights first, then the description, each by rename: a reader sees a complete pair.
pub fn save(dir: &Path, model: &Model, ck: &Checkpoint) -> Result<()> {
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join(format!(".unet.{}.safetensors", std::process::id()));
    model.vs.save(&tmp)?;
    std::fs::rename(&tmp, dir.join("unet.safetensors"))?;
    let tj = dir.join(format!(".unet.{}.json", std::process::id()));
    std::fs::write(&tj, serde_json::to_vec_pretty(ck)?)?;
    std::fs::rename(&tj, dir.join("unet.json"))?;
    Ok(())
}

pub fn load_model(dir: &Path, device: Device) -> Result<Option<(Model, Checkpoint)>> {
    let Some(ck) = Checkpoint::load(dir)? else { return Ok(None) };
    let mut model = Model::new(&ck.unet, device);
    model.vs.load(dir.join("unet.safetensors")).with_context(|| format!("cannot load {}", dir.join("unet.safetensors").display()))?;
    Ok(Some((model, ck)))
}

/// The batches of one epoch over frames whose annotation is (`positive[i]`) or is not flat:
/// `ceil(n / batch)` batches of `batch` frames (the last one shorter), as plain shuffling gives.
/// With `share` above the frames' own share of positives, each batch holds `round(share · its
/// size)` positives, drawn in turn from the shuffled positives (reshuffled once all are used, so
/// each is drawn about as often as the others), and the rest from the others likewise. Otherwise
/// (and when either kind is missing) it is one shuffled permutation of all frames.
pub fn epoch_batches(positive: &[bool], batch: usize, share: f64, rng: &mut rand::rngs::StdRng) -> Vec<Vec<i64>> {
    let n = positive.len();
    let pos: Vec<i64> = (0..n as i64).filter(|&i| positive[i as usize]).collect();
    let neg: Vec<i64> = (0..n as i64).filter(|&i| !positive[i as usize]).collect();
    if share <= 0.0 || pos.is_empty() || neg.is_empty() || pos.len() as f64 >= share * n as f64 {
        let mut order: Vec<i64> = (0..n as i64).collect();
        order.shuffle(rng);
        return order.chunks(batch.max(1)).map(<[i64]>::to_vec).collect();
    }
    /// An endless round-robin over a pool, reshuffled at each pass.
    struct Cycle {
        pool: Vec<i64>,
        at: usize,
    }
    impl Cycle {
        fn take(&mut self, k: usize, rng: &mut rand::rngs::StdRng, out: &mut Vec<i64>) {
            for _ in 0..k {
                if self.at == 0 {
                    self.pool.shuffle(rng);
                }
                out.push(self.pool[self.at]);
                self.at = (self.at + 1) % self.pool.len();
            }
        }
    }
    let (mut p, mut q) = (Cycle { pool: pos, at: 0 }, Cycle { pool: neg, at: 0 });
    let mut out = Vec::with_capacity(n.div_ceil(batch.max(1)));
    let mut left = n;
    while left > 0 {
        let size = batch.max(1).min(left);
        let k = ((share * size as f64).round() as usize).min(size);
        let mut b = Vec::with_capacity(size);
        p.take(k, rng, &mut b);
        q.take(size - k, rng, &mut b);
        b.shuffle(rng);
        out.push(b);
        left -= size;
    }
    out
}

/// Where the map peaks, scale-free: over the frames of the batch whose annotation is not flat,
/// the cross-entropy between the annotation's upper half (values above the middle of its range,
/// less that middle, normalised to sum 1) and the softmax of the U-Net's logits over the pixels;
/// 0 when no frame is. Pixel MSE alone is ruled by the dark background once a target is a few
/// pixels of a faint spot (wool, iron at 64×64): predicting dark everywhere costs it almost nothing.
/// `from`: the share of the range above the minimum where the target starts (0.5 above).
pub fn peak_loss(logits: &Tensor, targets: &Tensor, from: f64) -> Tensor {
    let y = targets.flatten(1, -1);
    let lo = y.amin([1i64].as_slice(), true);
    let range = y.amax([1i64].as_slice(), true) - &lo;
    let q = (&y - &lo - &range * from).relu();
    let q = &q / q.sum_dim_intlist([1i64].as_slice(), true, tch::Kind::Float).clamp_min(1e-12);
    let keep = range.ge(crate::eval::FLAT_RANGE as f64).to_kind(tch::Kind::Float).view([-1]);
    let ce = -(q * logits.flatten(1, -1).log_softmax(1, tch::Kind::Float)).sum_dim_intlist([1i64].as_slice(), false, tch::Kind::Float);
    (ce * &keep).sum(tch::Kind::Float) / keep.sum(tch::Kind::Float).clamp_min(1.0)
}

/// Frames [B, 3, S, S] (u8) and annotations [B, S, S], each pair cropped to its own random square
/// of (1 − u · `zoom`) of the side at a random place, mirrored with probability ½, and resized
/// back (bilinear) by one sampling grid, so the annotation stays on what it marks. Frames come
/// back as floats in [0, 255], which the U-Net takes as it takes u8.
pub fn augment(x: &Tensor, y: &Tensor, zoom: f64, rng: &mut rand::rngs::StdRng) -> (Tensor, Tensor) {
    use rand::Rng;
    let (b, _, h, w) = x.size4().expect("[B, 3, S, S]");
    let mut theta = Vec::with_capacity(6 * b as usize);
    for _ in 0..b {
        let s = 1.0 - zoom * rng.random::<f64>();
        let flip = if rng.random_bool(0.5) { -1.0 } else { 1.0 };
        let (tx, ty) = ((1.0 - s) * rng.random_range(-1.0..=1.0), (1.0 - s) * rng.random_range(-1.0..=1.0));
        theta.extend_from_slice(&[(flip * s) as f32, 0.0, tx as f32, 0.0, s as f32, ty as f32]);
    }
    let theta = Tensor::from_slice(&theta).view([b, 2, 3]);
    // One transform, a grid at each tensor's own size (the frames are twice the map with a stem).
    let grid = |h, w| Tensor::affine_grid_generator(&theta, [b, 1, h, w], false);
    let (_, hy, wy) = y.size3().expect("[B, S, S]");
    // Bilinear (mode 0), border padding (1): a crop inside the frame never reads outside it.
    let x = x.to_kind(tch::Kind::Float).grid_sampler(&grid(h, w), 0, 1, false);
    let y = y.unsqueeze(1).grid_sampler(&grid(hy, wy), 0, 1, false).squeeze_dim(1);
    (x, y)
}

/// One epoch of minibatch Adam; returns the mean pixel MSE (without the peak loss). `step0` and `total_steps` drive the decay.
/// Batches follow [`epoch_batches`] with `a.train_positive_share` over `positive`
/// ([`LabelledSet::non_flat`] of `set`, computed once for all epochs).
#[allow(clippy::too_many_arguments)]
pub fn train_epoch(model: &Model, opt: &mut tch::nn::Optimizer, set: &LabelledSet, positive: &[bool], a: &AnnotatorConfig, rng: &mut rand::rngs::StdRng, step0: usize, total_steps: usize, mut tick: impl FnMut(usize)) -> f64 {
    let batches = epoch_batches(positive, a.batch, a.train_positive_share, rng);
    let dev = model.vs.device();
    let (mut sum, mut n) = (0.0, 0usize);
    for (k, idx) in batches.iter().enumerate() {
        let idx = &idx[..];
        let t = (step0 + k) as f64 / total_steps.max(1) as f64;
        opt.set_lr(a.lr * 0.5 * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos()));
        let i = Tensor::from_slice(idx);
        let mut x = set.images.index_select(0, &i);
        let mut y = set.targets.index_select(0, &i);
        let mut q = (set.shares.numel() > 0).then(|| set.shares.index_select(0, &i));
        let mut masks = (set.masks.numel() > 0).then(|| set.masks.index_select(0, &i));
        if a.train_zoom > 0.0 {
            (x, y) = augment(&x, &y, a.train_zoom, rng);
        } else if rand::Rng::random_bool(rng, 0.5) {
            x = x.flip([3]);
            y = y.flip([2]);
            q = q.map(|q| q.flip([2]));
            masks = masks.map(|m| m.flip([2]));
        }
        let ids = set.ids.index_select(0, &i).to_device(dev);
        let y = y.to_device(dev);
        let out = model.net.forward_all(&x, &ids);
        let logits = out.map;
        let mse = logits.sigmoid().mse_loss(&y, tch::Reduction::Mean);
        let mut loss = if a.train_peak_loss > 0.0 { &mse + peak_loss(&logits, &y, a.train_peak_from) * a.train_peak_loss } else { mse.shallow_clone() };
        if a.train_share_loss > 0.0 {
            // With the detector each frame pixel has its label; else each map cell its share.
            let bce = match (out.pixels, masks, out.share, q) {
                (Some(p), Some(m), _, _) => Some(p.binary_cross_entropy_with_logits::<Tensor>(&m.to_device(dev).to_kind(tch::Kind::Float), None, None, tch::Reduction::Mean)),
                (_, _, Some(share), Some(q)) => Some(share.clamp(1e-6, 1.0 - 1e-6).binary_cross_entropy::<Tensor>(&q.to_device(dev), None, tch::Reduction::Mean)),
                _ => None,
            };
            if let Some(bce) = bce {
                loss = loss + bce * a.train_share_loss;
            }
        }
        opt.backward_step(&loss);
        sum += mse.double_value(&[]) * idx.len() as f64;
        n += idx.len();
        tick(idx.len());
    }
    sum / n.max(1) as f64
}

pub fn device(_cfg: &Config) -> Device {
    // The U-Net is small; the learner owns the GPU when there is one.
    Device::Cpu
}

/// The `train` command: resumes from the last completed epoch when the model and tasks match.
pub fn train(cfg: &Config, tasks: &[TaskKind]) -> Result<Checkpoint> {
    let a = &cfg.annotator;
    tch::set_num_threads(a.torch_threads as i32);
    tch::manual_seed(a.train_seed as i64);
    let layout = Layout::new(&cfg.run.dir);
    let ucfg = UNetConfig::new(cfg);
    let set = LabelledSet::load(&layout, tasks, Split::Train, &ucfg, false)?;
    let positive = set.non_flat();
    let positives = positive.iter().filter(|&&p| p).count();
    tracing::info!(frames = set.len(), positives, positive_share = a.train_positive_share, "training set (positives: annotation not flat)");
    let dir = layout.unet_dir();
    let names: Vec<String> = tasks.iter().map(|t| t.name().to_string()).collect();
    let (model, mut ck) = match load_model(&dir, device(cfg))? {
        Some((m, ck)) if ck.unet == ucfg && ck.tasks == names && ck.epochs == a.epochs => {
            tracing::info!(epoch = ck.epoch, epochs = ck.epochs, "resuming U-Net training (fresh optimiser state)");
            (m, ck)
        }
        Some((_, ck)) => bail!(
            "{} holds a U-Net for tasks {:?} / {} epochs / another size; move it away to train {:?} for {} epochs",
            dir.display(),
            ck.tasks,
            ck.epochs,
            names,
            a.epochs
        ),
        None => (Model::new(&ucfg, device(cfg)), Checkpoint { unet: ucfg.clone(), tasks: names, epoch: 0, epochs: a.epochs, losses: vec![] }),
    };
    let mut opt = tch::nn::Adam::default().build(&model.vs, a.lr)?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(a.train_seed ^ ck.epoch as u64);
    let steps_per_epoch = set.len().div_ceil(a.batch);
    let bar = progress::bar((a.epochs * set.len()) as u64, "train");
    bar.set_position((ck.epoch * set.len()) as u64);
    let t0 = std::time::Instant::now();
    while ck.epoch < a.epochs {
        let loss = train_epoch(&model, &mut opt, &set, &positive, a, &mut rng, ck.epoch * steps_per_epoch, a.epochs * steps_per_epoch, |n| bar.inc(n as u64));
        ck.epoch += 1;
        ck.losses.push(loss);
        save(&dir, &model, &ck)?;
        bar.set_message(format!("train mse {loss:.5}"));
        tracing::info!(epoch = ck.epoch, loss, secs = t0.elapsed().as_secs_f64() as u64, "epoch");
    }
    bar.finish();
    Ok(ck)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng() -> rand::rngs::StdRng {
        rand::rngs::StdRng::seed_from_u64(7)
    }

    #[test]
    fn balanced_batches_hold_the_set_share_of_positives() {
        // 2,000 frames, 10 % positives (about wool's and iron's share), batch 32.
        let positive: Vec<bool> = (0..2000).map(|i| i % 10 == 3).collect();
        for share in [0.25, 0.5, 0.75] {
            let batches = epoch_batches(&positive, 32, share, &mut rng());
            assert_eq!(batches.len(), 2000usize.div_ceil(32), "an epoch keeps its number of batches");
            assert_eq!(batches.iter().map(Vec::len).sum::<usize>(), 2000);
            assert!(batches[..batches.len() - 1].iter().all(|b| b.len() == 32));
            for b in &batches {
                let k = b.iter().filter(|&&i| positive[i as usize]).count();
                assert_eq!(k, (share * b.len() as f64).round() as usize, "share {share}: batch of {} holds {k} positives", b.len());
            }
            // Round-robin: every positive is drawn, none more than once beyond the others.
            let mut counts = vec![0usize; 2000];
            for &i in batches.iter().flatten() {
                counts[i as usize] += 1;
            }
            let pc: Vec<usize> = (0..2000).filter(|&i| positive[i]).map(|i| counts[i]).collect();
            let (lo, hi) = (pc.iter().min().unwrap(), pc.iter().max().unwrap());
            assert!(*lo >= 1 && hi - lo <= 1, "share {share}: positives drawn {lo}..{hi} times");
            let total: usize = batches.iter().flatten().filter(|&&i| positive[i as usize]).count();
            assert!((total as f64 / 2000.0 - share).abs() < 0.01, "share {share}: {total} of 2000 drawn are positives");
        }
    }

    #[test]
    fn peak_loss_is_lower_when_the_map_peaks_on_the_spot_and_ignores_flat_frames() {
        let s = 16i64;
        // A faint spot (0.12 over 0.01) at (3, 4); a flat frame.
        let spot = Tensor::full([s, s], 0.01, (tch::Kind::Float, Device::Cpu));
        let _ = spot.narrow(0, 3, 2).narrow(1, 4, 2).fill_(0.12);
        let flat = Tensor::full([1, s, s], 0.01, (tch::Kind::Float, Device::Cpu));
        let y = spot.unsqueeze(0);
        let dark = Tensor::full([1, s, s], -4.6, (tch::Kind::Float, Device::Cpu));
        let on = dark.copy();
        let _ = on.narrow(1, 3, 2).narrow(2, 4, 2).fill_(-2.0);
        let off = dark.copy();
        let _ = off.narrow(1, 10, 2).narrow(2, 10, 2).fill_(-2.0);
        let l = |logits: &Tensor, y: &Tensor| peak_loss(logits, y, 0.5).double_value(&[]);
        assert!(l(&on, &y) < l(&dark, &y) && l(&dark, &y) < l(&off, &y), "{} {} {}", l(&on, &y), l(&dark, &y), l(&off, &y));
        assert_eq!(l(&off, &flat), 0.0, "a flat annotation has no peak to learn");
        // In a batch, the flat frame adds nothing.
        let both = (Tensor::cat(&[&on, &off], 0), Tensor::cat(&[&y, &flat], 0));
        assert!((l(&both.0, &both.1) - l(&on, &y)).abs() < 1e-6);
        // A spot with a shoulder (0.07 beside its 0.12 top: 55 % of the range): the upper half
        // holds the shoulder, the top fifth does not, so only there a map on the shoulder costs
        // as much as one on nothing.
        let _ = y.narrow(1, 5, 1).narrow(2, 4, 2).fill_(0.07);
        let shoulder = dark.copy();
        let _ = shoulder.narrow(1, 5, 1).narrow(2, 4, 2).fill_(-2.0);
        let at = |logits: &Tensor, from| peak_loss(logits, &y, from).double_value(&[]);
        assert!(at(&shoulder, 0.5) < at(&dark, 0.5), "{} {}", at(&shoulder, 0.5), at(&dark, 0.5));
        assert!(at(&shoulder, 0.8) >= at(&dark, 0.8) - 1e-6 && at(&on, 0.8) < at(&dark, 0.8), "{} {}", at(&shoulder, 0.8), at(&dark, 0.8));
    }

    #[test]
    fn augmentation_moves_the_annotation_with_the_frame() {
        tch::manual_seed(3);
        let x = Tensor::randint(256, [6, 3, 16, 16], (tch::Kind::Uint8, Device::Cpu));
        // An annotation that is the frame's red channel: after the same crop it must still be.
        let y = x.select(1, 0).to_kind(tch::Kind::Float) / 255.0;
        let (xa, ya) = augment(&x, &y, 0.5, &mut rng());
        assert_eq!(xa.size(), [6, 3, 16, 16]);
        assert_eq!(ya.size(), [6, 16, 16]);
        let diff = (xa.select(1, 0) / 255.0 - &ya).abs().max().double_value(&[]);
        assert!(diff < 1e-5, "annotation and frame sampled alike: {diff}");
        assert!((xa.select(1, 0) - x.select(1, 0).to_kind(tch::Kind::Float)).abs().mean(tch::Kind::Float).double_value(&[]) > 1.0, "the frames were really moved");
        // Zoom 0 would be the identity or a mirror; small crops stay inside the frame's values.
        assert!(xa.min().double_value(&[]) >= 0.0 && xa.max().double_value(&[]) <= 255.0);

        // With a stem the frames are twice the annotation's side. A ramp in the frame's
        // coordinates (bilinear sampling keeps it exact) and the same ramp as the annotation:
        // after one crop, the frame's 2×2 means are the annotation, away from the clamped border.
        let ramp = |n: i64| {
            let u = (Tensor::arange(n, (tch::Kind::Float, Device::Cpu)) * 2.0 + 1.0) / n as f64 - 1.0;
            (u.view([1, n]) * 0.3 + u.view([n, 1]) * 0.2 + 0.5).view([1, n, n]).repeat([6, 1, 1])
        };
        let x2 = ramp(32).unsqueeze(1).repeat([1, 3, 1, 1]);
        let (xa, ya) = augment(&x2, &ramp(16), 0.5, &mut rng());
        assert_eq!((xa.size(), ya.size()), (vec![6, 3, 32, 32], vec![6, 16, 16]));
        let pooled = xa.select(1, 0).unsqueeze(1).avg_pool2d([2, 2], [2, 2], [0, 0], false, true, None::<i64>).squeeze_dim(1);
        let inner = |t: &Tensor| t.narrow(1, 2, 12).narrow(2, 2, 12);
        let diff = (inner(&pooled) - inner(&ya)).abs().max().double_value(&[]);
        assert!(diff < 1e-4, "frames at twice the side sampled like their annotation: {diff}");
    }

    #[test]
    fn zero_share_or_enough_positives_is_plain_shuffling() {
        let sparse: Vec<bool> = (0..100).map(|i| i % 10 == 0).collect();
        let dense: Vec<bool> = (0..100).map(|i| i % 10 < 6).collect();
        for (positive, share) in [(&sparse, 0.0), (&dense, 0.5), (&vec![false; 100], 0.5), (&vec![true; 100], 0.5)] {
            let batches = epoch_batches(positive, 32, share, &mut rng());
            assert_eq!(batches.iter().map(Vec::len).collect::<Vec<_>>(), vec![32, 32, 32, 4]);
            let mut all: Vec<i64> = batches.concat();
            let mut reference: Vec<i64> = (0..100).collect();
            reference.shuffle(&mut rng());
            assert_eq!(all, reference, "the same permutation as plain shuffling with the same seed");
            all.sort();
            assert_eq!(all, (0..100).collect::<Vec<i64>>());
        }
    }

    #[test]
    fn the_share_label_is_the_targets_share_of_each_map_pixel() {
        use crate::dataset::FrameMeta;
        // 64×32 frames on the unit test's 32×32 map: each map pixel covers 2×1 frame pixels.
        let (w, h) = (64usize, 32usize);
        let meta = FrameMeta { task: "iron".into(), split: Split::Train, part: 0, index: 0, seed: 1, step: 0, width: w as u32, height: h as u32 };
        let mut semantic = vec![world::semantic::STONE; w * h];
        // One ore pixel at (10, 5), and a 4×2 patch at (40..44, 20..22).
        semantic[5 * w + 10] = world::semantic::IRON_ORE;
        for y in 20..22 {
            semantic[y * w + 40..y * w + 44].fill(world::semantic::IRON_ORE);
        }
        let frame = |semantic: Vec<u8>| (Sample { meta: meta.clone(), rgb: vec![0; w * h * 3], semantic }, TaskKind::Iron, vec![0.0; w * h]);
        let explore = Some(crate::unet::explore::ExploreHeadConfig::new(&AnnotatorConfig::default(), w, h));
        let head_only = UNetConfig { explore: explore.clone(), ..UNetConfig::unit_test() };
        assert_eq!(LabelledSet::from_parts(vec![frame(semantic.clone())], &UNetConfig::unit_test(), false).shares.numel(), 0, "no head, no share labels");
        let set = LabelledSet::from_parts(vec![frame(semantic.clone()), frame(Vec::new())], &head_only, false);
        assert_eq!(set.shares.size(), [2, 32, 32]);
        let at = |i: i64, x: i64, y: i64| set.shares.double_value(&[i, y, x]);
        assert_eq!(at(0, 5, 5), 0.5, "one of the cell's two pixels is ore");
        assert_eq!((at(0, 20, 20), at(0, 21, 21), at(0, 22, 20)), (1.0, 1.0, 0.0));
        assert_eq!(set.shares.get(0).sum(tch::Kind::Float).double_value(&[]), 4.5);
        // A frame without a semantic map has no target anywhere.
        assert_eq!(set.shares.get(1).abs().sum(tch::Kind::Float).double_value(&[]), 0.0);
        assert_eq!(set.masks.numel(), 0, "no detector, no per-pixel labels");
        // With the detector, every pixel of the frame (the head's frame size) has its label.
        let cfg = UNetConfig { explore, detector: 4, ..UNetConfig::unit_test() };
        let set = LabelledSet::from_parts(vec![frame(semantic.clone()), frame(Vec::new())], &cfg, false);
        assert_eq!(set.masks.size(), [2, h as i64, w as i64]);
        let want: Vec<u8> = semantic.iter().map(|&c| (c == world::semantic::IRON_ORE) as u8).collect();
        assert_eq!(Vec::<u8>::try_from(set.masks.get(0).flatten(0, -1)).unwrap(), want);
        assert_eq!(set.masks.get(1).sum(tch::Kind::Int64).int64_value(&[]), 0);
    }

    #[test]
    fn loading_part_by_part_gives_the_set_of_all_frames_at_once() {
        use crate::dataset::{FrameMeta, Label};
        let dir = tempfile::tempdir().unwrap();
        let layout = Layout::new(dir.path());
        let (w, h) = (20usize, 12usize);
        let task = TaskKind::Iron;
        let mut all = Vec::new();
        // Parts of 70 frames, so that they cross the 64-frame resize chunks.
        for part in 0..3u32 {
            let mut samples = Vec::new();
            let mut labels = Vec::new();
            for k in 0..70u32 {
                let i = part * 70 + k;
                let meta = FrameMeta { task: "iron".into(), split: Split::Train, part, index: i, seed: 1, step: i, width: w as u32, height: h as u32 };
                let rgb: Vec<u8> = (0..w * h * 3).map(|j| ((j as u32 * 7 + i * 13) % 251) as u8).collect();
                let map: Vec<u8> = (0..w * h).map(|j| ((j as u32 + i) % 256) as u8).collect();
                samples.push(Sample { meta: meta.clone(), rgb, semantic: vec![(i % 5) as u8; w * h] });
                labels.push(Label { meta, map });
            }
            dataset::write_frames(&layout.frames(task, Split::Train, part as usize), &samples).unwrap();
            dataset::write_labels(&layout.labels(task, Split::Train, part as usize), &labels).unwrap();
            all.extend(samples.into_iter().zip(labels).map(|(s, l)| (s, task, l.map.iter().map(|&v| v as f32 / 255.0).collect::<Vec<f32>>())));
        }
        let cfg = UNetConfig::unit_test();
        let whole = LabelledSet::from_parts(all, &cfg, true);
        for keep in [true, false] {
            let parts = LabelledSet::load(&layout, &[task], Split::Train, &cfg, keep).unwrap();
            assert_eq!(parts.len(), 210);
            assert!(parts.images.equal(&whole.images) && parts.targets.equal(&whole.targets) && parts.shares.equal(&whole.shares) && parts.ids.equal(&whole.ids));
            assert_eq!(parts.tasks, whole.tasks);
            if keep {
                assert_eq!(parts.labels, whole.labels);
                assert!(parts.samples.iter().zip(&whole.samples).all(|(a, b)| a.meta == b.meta && a.rgb == b.rgb && a.semantic == b.semantic));
            } else {
                assert!(parts.samples.is_empty() && parts.labels.is_empty());
            }
        }
        let err = LabelledSet::load(&layout, &[task, TaskKind::Wool], Split::Train, &cfg, false).err().expect("wool has no frames");
        assert!(err.to_string().contains("no annotated train frames for task wool"), "{err}");
    }
}
