//! Training the multimodal U-Net on (frame, instruction, annotation) tuples (paper §3.2.2): pixel
//! MSE on the sigmoid map, as the reference; Adam with cosine decay instead of the reference's SGD
//! (docs/annotator.md), horizontal flips. One checkpoint per epoch, so `train` resumes.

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

    /// From in-memory tuples (tests, synthetic data): frame, its task, its map in [0, 1].
    pub fn from_parts(items: Vec<(Sample, TaskKind, Vec<f32>)>, cfg: &UNetConfig, keep_samples: bool) -> Self {
        let s = cfg.input;
        let mut images = Vec::new();
        let mut targets = Vec::new();
        let mut ids = Vec::new();
        let mut tasks = Vec::new();
        let (mut samples, mut labels) = (Vec::new(), Vec::new());
        for chunk in items.chunks(64) {
            let frames: Vec<(&[u8], usize, usize)> = chunk.iter().map(|(x, _, _)| (&x.rgb[..], x.meta.width as usize, x.meta.height as usize)).collect();
            images.push(unet::resize_frames(&frames, s));
            for (x, task, map) in chunk {
                let (w, h) = (x.meta.width as i64, x.meta.height as i64);
                let m = Tensor::from_slice(map).view([1, 1, h, w]);
                targets.push(unet::resize(&m, s, s).view([1, s, s]).clamp(0.0, 1.0));
                ids.push(Tensor::from_slice(&tokenize(task.instruction(), cfg.max_tokens as usize)).view([1, -1]));
                tasks.push(*task);
            }
        }
        for (x, _, map) in items {
            if keep_samples {
                samples.push(x);
                labels.push(map);
            }
        }
        Self { images: Tensor::cat(&images, 0), targets: Tensor::cat(&targets, 0), ids: Tensor::cat(&ids, 0), tasks, samples, labels }
    }

    pub fn load(layout: &Layout, tasks: &[TaskKind], split: Split, cfg: &UNetConfig, keep_samples: bool) -> Result<Self> {
        let mut items = Vec::new();
        for &task in tasks {
            let pairs = dataset::read_labelled(layout, task, split)?;
            if pairs.is_empty() {
                bail!("no annotated {} frames for task {task} under {}: run `annotator collect` and `annotator annotate`", split.name(), layout.root.display());
            }
            items.extend(pairs.into_iter().map(|(s, l)| (s, task, l.map.iter().map(|&v| v as f32 / 255.0).collect())));
        }
        Ok(Self::from_parts(items, cfg, keep_samples))
    }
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

/// One epoch of minibatch Adam; returns the mean loss. `step0` and `total_steps` drive the decay.
#[allow(clippy::too_many_arguments)]
pub fn train_epoch(model: &Model, opt: &mut tch::nn::Optimizer, set: &LabelledSet, a: &AnnotatorConfig, rng: &mut rand::rngs::StdRng, step0: usize, total_steps: usize, mut tick: impl FnMut(usize)) -> f64 {
    let mut order: Vec<i64> = (0..set.len() as i64).collect();
    order.shuffle(rng);
    let dev = model.vs.device();
    let (mut sum, mut n) = (0.0, 0usize);
    for (k, idx) in order.chunks(a.batch).enumerate() {
        let t = (step0 + k) as f64 / total_steps.max(1) as f64;
        opt.set_lr(a.lr * 0.5 * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos()));
        let i = Tensor::from_slice(idx);
        let mut x = set.images.index_select(0, &i);
        let mut y = set.targets.index_select(0, &i);
        if rand::Rng::random_bool(rng, 0.5) {
            x = x.flip([3]);
            y = y.flip([2]);
        }
        let ids = set.ids.index_select(0, &i).to_device(dev);
        let pred = model.net.forward(&unet::normalize(&x, dev), &ids);
        let loss = pred.mse_loss(&y.to_device(dev), tch::Reduction::Mean);
        opt.backward_step(&loss);
        sum += loss.double_value(&[]) * idx.len() as f64;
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
    let ucfg = UNetConfig::new(a);
    let set = LabelledSet::load(&layout, tasks, Split::Train, &ucfg, false)?;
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
        let loss = train_epoch(&model, &mut opt, &set, a, &mut rng, ck.epoch * steps_per_epoch, a.epochs * steps_per_epoch, |n| bar.inc(n as u64));
        ck.epoch += 1;
        ck.losses.push(loss);
        save(&dir, &model, &ck)?;
        bar.set_message(format!("train mse {loss:.5}"));
        tracing::info!(epoch = ck.epoch, loss, secs = t0.elapsed().as_secs_f64() as u64, "epoch");
    }
    bar.finish();
    Ok(ck)
}
