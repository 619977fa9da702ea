//! Held-out evaluation of the U-Net against the annotations: MSE, and the share of frames whose
//! U-Net peak lies in the annotation's top region; plus a (frame | annotation | U-Net map) strip.

use crate::conditioning::Views;
use crate::dataset::{Layout, Sample, Split};
use crate::fuse::peak;
use crate::train::{self, LabelledSet};
use crate::unet::smooth::Smooth;
use crate::unet::explore::{ExploreHead, ExploreHeadConfig};
use crate::unet::{self, Model};
use anyhow::{Context, Result};
use common::config::Config;
use serde::{Deserialize, Serialize};
use std::path::Path;
use tch::{Kind, Tensor};
use world::TaskKind;

/// The top region of an annotation: values within the top 20 % of its range. A flat map (range
/// below 0.05) prefers nothing, so all of it is "top".
pub const TOP_SHARE: f32 = 0.2;
pub const FLAT_RANGE: f32 = 0.05;
/// A target "in plain view" fills at least this share of the frame's pixels (the threshold of the
/// annotation-quality test): a distant sheep of a few pixels is not.
pub const IN_PLAIN_VIEW: f64 = 0.01;
/// Upper edges of the target-size bins of [`Metrics::by_size`], as shares of the frame's pixels:
/// at the cpu preset's 64×64 that is 2, 8 and 41 pixels, then the rest.
pub const SIZE_EDGES: [f64; 3] = [0.0005, 0.002, IN_PLAIN_VIEW];

/// Peak agreement over the non-flat frames whose target fills less than `below` of the frame
/// (and at least the bin before).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct SizeBin {
    pub below: f64,
    pub frames: usize,
    pub agreement: f64,
    /// The same for the semantic map's own peak ([`Metrics::oracle_agreement`]).
    #[serde(default)]
    pub oracle: f64,
    /// The same for the exploration head fed the true target ([`Metrics::explore_oracle_agreement`]).
    #[serde(default)]
    pub explore_oracle: f64,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Metrics {
    pub task: String,
    pub frames: usize,
    pub mse: f64,
    /// Share of all frames whose U-Net peak is inside the annotation's top region.
    pub peak_agreement: f64,
    /// The same over frames whose annotation is not flat (the target is in view).
    pub peaked_frames: usize,
    pub peak_agreement_peaked: f64,
    /// Share of frames with the target in view whose U-Net peak is on a target pixel.
    pub unet_peak_on_target: f64,
    /// Peak agreement over the non-flat frames whose target fills ≥ [`IN_PLAIN_VIEW`] of the frame.
    #[serde(default)]
    pub plain_view_frames: usize,
    #[serde(default)]
    pub peak_agreement_plain_view: f64,
    /// Of the non-flat frames whose U-Net peak misses the top region: the share whose peak is
    /// still on a target pixel, and the share within one patch (4 px at 64×64) of the region.
    #[serde(default)]
    pub misses_on_target: f64,
    #[serde(default)]
    pub misses_near: f64,
    /// Share of the non-flat frames whose top region holds a target pixel at all (at the map's
    /// resolution): the most a map that peaks on the target can agree with. A distant target's
    /// spot is where the windows around it scored, which may lie beside it.
    #[serde(default)]
    pub top_holds_target: f64,
    /// The non-flat frames' agreement by the target's size ([`SIZE_EDGES`], the last bin without
    /// an upper edge has `below` = 1): where the misses are.
    #[serde(default)]
    pub by_size: Vec<SizeBin>,
    /// The agreement over the non-flat frames of a map made from the semantic map alone (the
    /// target's share of each map cell, blurred by [`ORACLE_SIGMA`]): a U-Net that found every
    /// target and peaked on its middle, without the annotation's window grid, would score this.
    #[serde(default)]
    pub oracle_agreement: f64,
    /// The same for the map the exploration head (`annotator.unet_explore`) makes from the
    /// target's true share of each map cell: what a U-Net with that head that found every target
    /// pixel would score (0 when eval was not given the head).
    #[serde(default)]
    pub explore_oracle_agreement: f64,
}

/// σ, in map pixels, of the blur of [`Metrics::oracle_agreement`]'s target mask.
pub const ORACLE_SIGMA: f64 = 1.0;

/// The share of the frame pixels (W×H) under each cell of an S×S map that are of `class`.
pub(crate) fn class_share(semantic: &[u8], w: usize, h: usize, s: usize, class: u8) -> Vec<f32> {
    let (mut hits, mut all) = (vec![0u32; s * s], vec![0u32; s * s]);
    for fy in 0..h {
        for fx in 0..w {
            let k = (fy * s / h) * s + fx * s / w;
            all[k] += 1;
            hits[k] += (semantic[fy * w + fx] == class) as u32;
        }
    }
    hits.iter().zip(&all).map(|(&a, &n)| a as f32 / n.max(1) as f32).collect()
}

/// Whether the peak of the target mask, blurred by `blur`, lies in `top`.
fn oracle_hit(blur: &Smooth, share: Vec<f32>, s: usize, top: &[bool]) -> bool {
    let m = blur.forward(&Tensor::from_slice(&share).view([1, s as i64, s as i64]));
    let (x, y) = peak(&Vec::<f32>::try_from(m.flatten(0, -1)).expect("f32 map"), s);
    top[y * s + x]
}

/// Whether the peak of the exploration head's map from the target's true share lies in `top`.
fn explore_oracle_hit(head: &ExploreHead, share: &[f32], s: usize, top: &[bool]) -> bool {
    let m = head.from_share(&Tensor::from_slice(share).view([1, -1]));
    let (x, y) = peak(&Vec::<f32>::try_from(m.flatten(0, -1)).expect("f32 map"), s);
    top[y * s + x]
}

/// Predicted maps [N, S, S] in batches.
pub fn predict_all(model: &Model, set: &LabelledSet, batch: i64) -> Tensor {
    let n = set.len() as i64;
    let parts: Vec<Tensor> = (0..n).step_by(batch as usize).map(|i| model.predict(&set.images.narrow(0, i, batch.min(n - i)), &set.ids.narrow(0, i, batch.min(n - i)))).collect();
    Tensor::cat(&parts, 0)
}

pub fn top_region(a: &[f32]) -> Vec<bool> {
    let (lo, hi) = a.iter().fold((f32::MAX, f32::MIN), |(l, h), &v| (l.min(v), h.max(v)));
    if hi - lo < FLAT_RANGE {
        return vec![true; a.len()];
    }
    let cut = hi - TOP_SHARE * (hi - lo);
    a.iter().map(|&v| v >= cut).collect()
}

/// How the U-Net's peak on one frame relates to its annotation and the frame's target pixels.
pub struct Judged {
    /// The peak is inside the annotation's top region.
    hit: bool,
    flat: bool,
    /// The peak is within one patch (a sixteenth of the side) of the top region.
    near: bool,
    /// Share of the frame's pixels of the target class (None without the semantic map).
    fill: Option<f64>,
    /// The peak is on a target pixel (None without the semantic map).
    on_target: Option<bool>,
    /// Some cell of the top region is on a target pixel (None without the semantic map).
    top_on_target: Option<bool>,
    /// The semantic map's own peak ([`oracle_hit`]) is in the top region (None without it).
    oracle: Option<bool>,
    /// [`explore_oracle_hit`] (None without the semantic map or the head).
    explore_oracle: Option<bool>,
}

/// Share of a semantic map's pixels of one class.
pub(crate) fn fill(semantic: &[u8], class: u8) -> f64 {
    semantic.iter().filter(|&&c| c == class).count() as f64 / semantic.len().max(1) as f64
}

/// The class of the frame pixel (W×H) under cell (x, y) of an S×S map.
pub(crate) fn class_under(semantic: &[u8], w: usize, h: usize, s: usize, (x, y): (usize, usize)) -> u8 {
    let (fx, fy) = ((x * w + w / 2) / s, (y * h + h / 2) / s);
    semantic[fy.min(h - 1) * w + fx.min(w - 1)]
}

/// Every frame of the set against its predicted map.
pub fn judge(set: &LabelledSet, pred: &Tensor, head: Option<&ExploreHead>) -> Vec<Judged> {
    let s = pred.size()[1] as usize;
    let blur = Smooth::new(ORACLE_SIGMA, tch::Device::Cpu).expect("σ > 0");
    (0..set.len())
        .map(|i| {
            let p = Vec::<f32>::try_from(pred.get(i as i64).flatten(0, -1)).expect("f32 map");
            let a = Vec::<f32>::try_from(set.targets.get(i as i64).flatten(0, -1)).expect("f32 map");
            let (x, y) = peak(&p, s);
            let top = top_region(&a);
            let target = set.tasks[i].target_class();
            let (fill, on_target, top_on_target, oracle, explore_oracle) = match set.samples.get(i) {
                Some(sm) => {
                    let (w, h) = (sm.meta.width as usize, sm.meta.height as usize);
                    let under = |cell| class_under(&sm.semantic, w, h, s, cell) == target;
                    let share = class_share(&sm.semantic, w, h, s, target);
                    let explore = head.map(|e| explore_oracle_hit(e, &share, s, &top));
                    let oracle = oracle_hit(&blur, share, s, &top);
                    (Some(fill(&sm.semantic, target)), Some(under((x, y))), Some((0..s * s).any(|k| top[k] && under((k % s, k / s)))), Some(oracle), explore)
                }
                None => (None, None, None, None, None),
            };
            Judged { hit: top[y * s + x], flat: top.iter().all(|&t| t), near: near(&top, s, x, y, s / 16), fill, on_target, top_on_target, oracle, explore_oracle }
        })
        .collect()
}

pub fn metrics(task: &str, mse: f64, judged: &[Judged]) -> Metrics {
    let (mut agree, mut peaked, mut agree_peaked, mut with_target, mut on_target) = (0, 0, 0, 0, 0);
    let (mut plain, mut agree_plain) = (0, 0);
    let (mut misses, mut miss_on, mut miss_near, mut top_target, mut oracle, mut explore_oracle) = (0, 0, 0, 0, 0, 0);
    for j in judged {
        agree += j.hit as usize;
        if !j.flat {
            peaked += 1;
            agree_peaked += j.hit as usize;
            top_target += j.top_on_target.unwrap_or(false) as usize;
            oracle += j.oracle.unwrap_or(false) as usize;
            explore_oracle += j.explore_oracle.unwrap_or(false) as usize;
            if !j.hit {
                misses += 1;
                miss_near += j.near as usize;
                miss_on += j.on_target.unwrap_or(false) as usize;
            }
            if j.fill.is_some_and(|f| f >= IN_PLAIN_VIEW) {
                plain += 1;
                agree_plain += j.hit as usize;
            }
        }
        if let (Some(f), Some(on)) = (j.fill, j.on_target) {
            if f > 0.0 {
                with_target += 1;
                on_target += on as usize;
            }
        }
    }
    let share = |a: usize, b: usize| if b > 0 { a as f64 / b as f64 } else { 0.0 };
    let by_size = SIZE_EDGES
        .iter()
        .chain(&[1.0])
        .enumerate()
        .map(|(k, &below)| {
            let above = if k == 0 { 0.0 } else { SIZE_EDGES[k - 1] };
            let bin: Vec<&Judged> = judged.iter().filter(|j| !j.flat && j.fill.is_some_and(|f| f >= above && (f < below || below >= 1.0))).collect();
            let count = |f: fn(&Judged) -> bool| share(bin.iter().filter(|j| f(j)).count(), bin.len());
            SizeBin { below, frames: bin.len(), agreement: count(|j| j.hit), oracle: count(|j| j.oracle.unwrap_or(false)), explore_oracle: count(|j| j.explore_oracle.unwrap_or(false)) }
        })
        .collect();
    Metrics {
        task: task.into(),
        frames: judged.len(),
        mse,
        peak_agreement: share(agree, judged.len()),
        peaked_frames: peaked,
        peak_agreement_peaked: share(agree_peaked, peaked),
        unet_peak_on_target: share(on_target, with_target),
        plain_view_frames: plain,
        peak_agreement_plain_view: share(agree_plain, plain),
        misses_on_target: share(miss_on, misses),
        misses_near: share(miss_near, misses),
        top_holds_target: share(top_target, peaked),
        by_size,
        oracle_agreement: share(oracle, peaked),
        explore_oracle_agreement: share(explore_oracle, peaked),
    }
}

/// The non-flat frames (with their samples) whose U-Net peak misses the annotation's top
/// region, at most `n`.
pub fn missed_rows(judged: &[Judged], n: usize) -> Vec<usize> {
    (0..judged.len()).filter(|&i| judged[i].fill.is_some() && !judged[i].flat && !judged[i].hit).take(n).collect()
}

/// Whether a cell of `top` lies within Chebyshev distance `r` of (x, y).
fn near(top: &[bool], s: usize, x: usize, y: usize, r: usize) -> bool {
    let (x0, x1, y0, y1) = (x.saturating_sub(r), (x + r).min(s - 1), y.saturating_sub(r), (y + r).min(s - 1));
    (y0..=y1).any(|yy| (x0..=x1).any(|xx| top[yy * s + xx]))
}

fn gray(v: f32) -> [u8; 3] {
    let g = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    [g, g, g]
}

/// One row of a strip: a frame, its annotation at frame resolution and the U-Net's map [S, S].
pub struct StripRow {
    pub sample: Sample,
    pub label: Vec<f32>,
    pub map: Tensor,
}

impl StripRow {
    fn of(set: &LabelledSet, pred: &Tensor, i: usize) -> Self {
        Self { sample: set.samples[i].clone(), label: set.labels[i].clone(), map: pred.get(i as i64).copy() }
    }
}

/// Rows of (frame | annotation | U-Net map) at frame resolution.
pub fn write_strip(path: &Path, rows: &[StripRow]) -> Result<()> {
    let Some(first) = rows.first().map(|r| &r.sample) else { return Ok(()) };
    let (w, h) = (first.meta.width as usize, first.meta.height as usize);
    let gap = 4;
    let (iw, ih) = (3 * w + 2 * gap, rows.len() * h + (rows.len() - 1) * gap);
    let mut img = image::RgbImage::from_pixel(iw as u32, ih as u32, image::Rgb([255, 255, 255]));
    for (r, row) in rows.iter().enumerate() {
        let sm = &row.sample;
        if (sm.meta.width as usize, sm.meta.height as usize) != (w, h) {
            continue;
        }
        let (ms, mt) = (row.map.size()[0], row.map.size()[1]);
        let map = unet::resize(&row.map.view([1, 1, ms, mt]), h as i64, w as i64);
        let map = Vec::<f32>::try_from(map.flatten(0, -1).to_kind(Kind::Float))?;
        let y0 = r * (h + gap);
        for y in 0..h {
            for x in 0..w {
                let k = y * w + x;
                let px = [sm.rgb[3 * k], sm.rgb[3 * k + 1], sm.rgb[3 * k + 2]];
                img.put_pixel(x as u32, (y0 + y) as u32, image::Rgb(px));
                img.put_pixel((w + gap + x) as u32, (y0 + y) as u32, image::Rgb(gray(row.label[k])));
                img.put_pixel((2 * (w + gap) + x) as u32, (y0 + y) as u32, image::Rgb(gray(map[k])));
            }
        }
    }
    std::fs::create_dir_all(path.parent().expect("strip has a directory"))?;
    img.save(path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// What eval keeps of one task's frames as it reads them a part at a time: the judgements, the
/// MSE's sum, and the candidate strip rows. Holding every frame at render resolution for the
/// strips took ≈ 0.33 MB a frame (7–10 GB for 20,000 training frames).
pub struct Tally<'h> {
    n: usize,
    judged: Vec<Judged>,
    squared_error: f64,
    cells: usize,
    /// The first `n` frames with a peaked annotation and the first `n` with a flat one.
    peaked: Vec<StripRow>,
    flat: Vec<StripRow>,
    /// The first `n` non-flat frames whose U-Net peak misses.
    missed: Vec<StripRow>,
    /// For [`Metrics::explore_oracle_agreement`].
    head: Option<&'h ExploreHead>,
}

impl<'h> Tally<'h> {
    /// `n`: rows per strip.
    pub fn new(n: usize) -> Self {
        Self { n, judged: Vec::new(), squared_error: 0.0, cells: 0, peaked: Vec::new(), flat: Vec::new(), missed: Vec::new(), head: None }
    }

    /// Also judges the exploration head fed each frame's true target share.
    pub fn with_explore_oracle(self, head: &'h ExploreHead) -> Self {
        Self { head: Some(head), ..self }
    }

    /// One part (loaded with its samples) and its predicted maps [N, S, S].
    pub fn add(&mut self, set: &LabelledSet, pred: &Tensor) {
        self.squared_error += pred.mse_loss(&set.targets, tch::Reduction::Sum).double_value(&[]);
        self.cells += pred.numel();
        let judged = judge(set, pred, self.head);
        for i in missed_rows(&judged, self.n - self.missed.len()) {
            self.missed.push(StripRow::of(set, pred, i));
        }
        for i in 0..set.len() {
            let rows = if top_region(&set.labels[i]).iter().all(|&t| t) { &mut self.flat } else { &mut self.peaked };
            if rows.len() < self.n {
                rows.push(StripRow::of(set, pred, i));
            }
        }
        self.judged.extend(judged);
    }

    pub fn metrics(&self, task: &str) -> Metrics {
        metrics(task, self.squared_error / self.cells.max(1) as f64, &self.judged)
    }

    pub fn frames(&self) -> usize {
        self.judged.len()
    }

    /// The strip's rows: peaked annotations first (they show the most), up to ⌈n/2⌉ + ⌊n/3⌋,
    /// then flat ones, then more peaked ones if the flat run out; the misses' rows.
    pub fn into_rows(self) -> (Vec<StripRow>, Vec<StripRow>) {
        let first = self.n.div_ceil(2) + self.n / 3;
        let mut peaked = self.peaked.into_iter();
        let mut rows: Vec<StripRow> = peaked.by_ref().take(first).collect();
        let room = self.n.saturating_sub(rows.len());
        rows.extend(self.flat.into_iter().take(room));
        let room = self.n.saturating_sub(rows.len());
        rows.extend(peaked.take(room));
        (rows, self.missed)
    }
}

/// The `eval` command: metrics.json, strip-<task>.png and misses-<task>.png (the non-flat frames
/// whose U-Net peak misses) under <run>/annotator/eval (for the training frames:
/// metrics-train.json, strip-train-<task>.png and misses-train-<task>.png); with several tasks
/// also conditioning.json (conditioning-train.json), [`crate::conditioning::measure`].
pub fn eval(cfg: &Config, tasks: &[TaskKind], split: Split) -> Result<Vec<Metrics>> {
    tch::set_num_threads(cfg.annotator.torch_threads as i32);
    let layout = Layout::new(&cfg.run.dir);
    let (model, ck) = train::load_model(&layout.unet_dir(), train::device(cfg))?
        .with_context(|| format!("no U-Net checkpoint under {}: run `annotator train` first", layout.unet_dir().display()))?;
    let tasks: Vec<TaskKind> = if tasks.is_empty() { ck.task_kinds() } else { tasks.to_vec() };
    let (prefix, metrics_file, conditioning_file) = match split {
        Split::Train => ("train-", "metrics-train.json", "conditioning-train.json"),
        Split::Heldout => ("", "metrics.json", "conditioning.json"),
    };
    let mut all = Vec::new();
    let mut views = Vec::new();
    let parts: Vec<Vec<usize>> = tasks.iter().map(|&t| layout.labelled_parts(t, split)).collect();
    let bar = crate::progress::bar(parts.iter().map(Vec::len).sum::<usize>() as u64, "eval");
    let head = ExploreHead::new(&ExploreHeadConfig::new(&cfg.annotator, cfg.world.render_width, cfg.world.render_height), model.net.cfg.input, tch::Device::Cpu);
    for (&task, parts) in tasks.iter().zip(&parts) {
        let mut tally = Tally::new(cfg.annotator.strip_frames).with_explore_oracle(&head);
        let mut view = Views::default();
        for &p in parts {
            let set = LabelledSet::load_part(&layout, task, split, p, &model.net.cfg, true)?;
            tally.add(&set, &predict_all(&model, &set, 64));
            if tasks.len() > 1 {
                view.push(set);
            }
            bar.inc(1);
        }
        if tally.frames() == 0 {
            return Err(train::no_frames(&layout, task, split));
        }
        let m = tally.metrics(task.name());
        let (rows, missed) = tally.into_rows();
        write_strip(&layout.eval_dir().join(format!("strip-{prefix}{task}.png")), &rows)?;
        write_strip(&layout.eval_dir().join(format!("misses-{prefix}{task}.png")), &missed)?;
        tracing::info!(%task, split = split.name(), frames = m.frames, mse = m.mse, peak_agreement = m.peak_agreement, peak_agreement_peaked = m.peak_agreement_peaked, on_target = m.unet_peak_on_target, plain_view = m.peak_agreement_plain_view, plain_view_frames = m.plain_view_frames, misses_on_target = m.misses_on_target, misses_near = m.misses_near, top_holds_target = m.top_holds_target, oracle = m.oracle_agreement, explore_oracle = m.explore_oracle_agreement, "evaluated");
        for b in &m.by_size {
            tracing::info!(%task, split = split.name(), fill_below = b.below, frames = b.frames, agreement = b.agreement, oracle = b.oracle, explore_oracle = b.explore_oracle, "non-flat agreement by target size");
        }
        all.push(m);
        if tasks.len() > 1 {
            views.push(view);
        }
    }
    bar.finish();
    std::fs::create_dir_all(layout.eval_dir())?;
    std::fs::write(layout.eval_dir().join(metrics_file), serde_json::to_vec_pretty(&all)?)?;
    if tasks.len() > 1 {
        let pairs = crate::conditioning::measure(&model, &views, &tasks);
        for c in &pairs {
            tracing::info!(a = %c.a, b = %c.b, frames = c.frames, a_on_a = c.a_on_a, b_on_b = c.b_on_b, both = c.both, "conditioning: each instruction's peak on its own target");
        }
        std::fs::write(layout.eval_dir().join(conditioning_file), serde_json::to_vec_pretty(&pairs)?)?;
    }
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{FrameMeta, Sample};
    use crate::unet::UNetConfig;

    /// A 32×32 frame whose target (a log) fills the square at (x0, y0) of side `side`, with an
    /// annotation spot on it.
    fn frame(i: u32, x0: usize, y0: usize, side: usize) -> (Sample, TaskKind, Vec<f32>) {
        let n = 32;
        let meta = FrameMeta { task: "log".into(), split: Split::Heldout, part: 0, index: i, seed: 1, step: i, width: n as u32, height: n as u32 };
        let (mut semantic, mut map) = (vec![0u8; n * n], vec![0.02f32; n * n]);
        for y in y0..y0 + side {
            for x in x0..x0 + side {
                semantic[y * n + x] = TaskKind::Log.target_class();
                map[y * n + x] = 0.8;
            }
        }
        (Sample { meta, rgb: vec![90; n * n * 3], semantic }, TaskKind::Log, map)
    }

    #[test]
    fn agreement_is_split_by_how_much_of_the_frame_the_target_fills() {
        let cfg = UNetConfig::unit_test();
        // A: a trunk of 10×10 px (10 % of the frame); B: a distant one of 2×2 (0.4 %); C: none;
        // D: a distant one at (10, 10) whose annotation spot is there, and another trunk pixel
        // at (8, 8) the annotation leaves dark; E: a distant one at (26, 4) whose annotation spot
        // lies six pixels beside it, at (20, 4), on no target pixel.
        let mut none = frame(2, 0, 0, 0);
        none.2 = vec![0.02; 32 * 32];
        let mut d = frame(3, 10, 10, 2);
        d.0.semantic[8 * 32 + 8] = TaskKind::Log.target_class();
        let mut e = frame(4, 26, 4, 2);
        e.2 = vec![0.02; 32 * 32];
        for (x, y) in [(20, 4), (21, 4), (20, 5), (21, 5)] {
            e.2[y * 32 + x] = 0.8;
        }
        let set = LabelledSet::from_parts(vec![frame(0, 4, 4, 10), frame(1, 24, 24, 2), none, d, e], &cfg, true);
        // The U-Net peaks at (8, 8) everywhere: on A's trunk, far from B's, anywhere on C, on
        // D's other trunk two pixels from its spot, far from E's spot and trunk.
        let pred = Tensor::full([5, 32, 32], 0.1, (Kind::Float, tch::Device::Cpu));
        for i in 0..5 {
            let _ = pred.get(i).narrow(0, 8, 1).narrow(1, 8, 1).fill_(0.9);
        }
        let judged = judge(&set, &pred, None);
        let m = metrics("log", 0.0, &judged);
        assert_eq!((m.frames, m.peaked_frames, m.plain_view_frames), (5, 4, 1));
        assert!((m.peak_agreement - 0.4).abs() < 1e-9, "A and the flat C agree: {}", m.peak_agreement);
        assert!((m.peak_agreement_peaked - 0.25).abs() < 1e-9);
        assert!((m.peak_agreement_plain_view - 1.0).abs() < 1e-9);
        assert!((m.unet_peak_on_target - 0.5).abs() < 1e-9, "A and D: {}", m.unet_peak_on_target);
        // Of the misses B, D and E, D's peak is on a target pixel and within a patch of its spot.
        assert!((m.misses_on_target - 1.0 / 3.0).abs() < 1e-9 && (m.misses_near - 1.0 / 3.0).abs() < 1e-9, "{m:?}");
        // A's, B's and D's spots are on their trunks, E's is not.
        assert!((m.top_holds_target - 0.75).abs() < 1e-9, "{m:?}");
        // B, D and E (0.4–0.5 % of the frame) are in the third size bin, A (10 %) in the last.
        let bins: Vec<(usize, f64, f64)> = m.by_size.iter().map(|b| (b.frames, b.agreement, b.oracle)).collect();
        assert_eq!(bins, vec![(0, 0.0, 0.0), (0, 0.0, 0.0), (3, 0.0, 2.0 / 3.0), (1, 1.0, 1.0)]);
        // The semantic map's own peak is on A's, B's and D's spots (D's lone pixel blurs below
        // its 2×2 trunk), and on E's trunk, six pixels from its spot.
        assert!((m.oracle_agreement - 0.75).abs() < 1e-9, "{m:?}");
        assert_eq!(missed_rows(&judged, 8), vec![1, 3, 4]);
        assert_eq!(missed_rows(&judged, 1), vec![1]);
    }

    fn row_indices(rows: &[StripRow]) -> Vec<u32> {
        rows.iter().map(|r| r.sample.meta.index).collect()
    }

    #[test]
    fn a_tally_over_parts_equals_one_over_the_whole_set_and_picks_peaked_rows_first() {
        let cfg = UNetConfig::unit_test();
        // Frames 1 and 4 have a flat annotation (no target); the others a target square.
        let items = || -> Vec<(Sample, TaskKind, Vec<f32>)> { (0..7).map(|i| if i == 1 || i == 4 { let mut f = frame(i, 0, 0, 0); f.2 = vec![0.02; 32 * 32]; f } else { frame(i, 3 * i as usize, 5, 4) }).collect() };
        tch::manual_seed(5);
        let pred = Tensor::rand([7, 32, 32], (Kind::Float, tch::Device::Cpu));
        let mut whole = Tally::new(4);
        whole.add(&LabelledSet::from_parts(items(), &cfg, true), &pred);
        let mut parts = Tally::new(4);
        let (a, b): (Vec<_>, Vec<_>) = items().into_iter().partition(|(s, _, _)| s.meta.index < 3);
        parts.add(&LabelledSet::from_parts(a, &cfg, true), &pred.narrow(0, 0, 3));
        parts.add(&LabelledSet::from_parts(b, &cfg, true), &pred.narrow(0, 3, 4));
        let (mw, mp) = (whole.metrics("log"), parts.metrics("log"));
        assert_eq!((mw.frames, mw.peaked_frames), (7, 5));
        assert!((mw.mse - mp.mse).abs() < 1e-6 * mw.mse && mw.mse > 0.0, "{} {}", mw.mse, mp.mse);
        assert_eq!(serde_json::to_string(&Metrics { mse: 0.0, ..mw }).unwrap(), serde_json::to_string(&Metrics { mse: 0.0, ..mp }).unwrap());
        let ((rw, xw), (rp, xp)) = (whole.into_rows(), parts.into_rows());
        // ⌈4/2⌉ + ⌊4/3⌋ = 3 peaked rows, then a flat one.
        assert_eq!(row_indices(&rw), vec![0, 2, 3, 1]);
        assert_eq!(row_indices(&rp), row_indices(&rw));
        assert_eq!(row_indices(&xp), row_indices(&xw));
        assert!(!xw.is_empty() && xw.len() <= 4);
        assert!(rw.iter().zip(&rp).all(|(x, y)| x.map.equal(&y.map) && x.label == y.label));
        // With no flat frames, the rest of the rows are peaked ones.
        let mut peaked = Tally::new(4);
        let set = LabelledSet::from_parts((0..5).map(|i| frame(i, 3 * i as usize, 5, 4)).collect(), &cfg, true);
        peaked.add(&set, &pred.narrow(0, 0, 5));
        assert_eq!(row_indices(&peaked.into_rows().0), vec![0, 1, 2, 3]);
    }

    #[test]
    fn the_explore_oracle_agrees_where_the_labels_are_the_annotators_own() {
        use crate::annotate::Annotator;
        use crate::unet::explore::{ExploreHead, ExploreHeadConfig};
        let cfg = UNetConfig::unit_test();
        let a = common::config::AnnotatorConfig::default();
        let mut ann = Annotator::new(&a).unwrap();
        // Logs of 2–6 px a side on 32×32 frames, annotated by virtual exploration.
        let items: Vec<_> = (0..6u32)
            .map(|i| {
                let (mut s, task, _) = frame(i, 4 * i as usize + 2, 20 - 2 * i as usize, 2 + i as usize % 5);
                s.rgb = vec![90; 32 * 32 * 3];
                let map = ann.annotate_sample(task, &s).unwrap();
                (s, task, map)
            })
            .collect();
        let set = LabelledSet::from_parts(items, &cfg, true);
        let pred = Tensor::full([6, 32, 32], 0.1, (Kind::Float, tch::Device::Cpu));
        let head = ExploreHead::new(&ExploreHeadConfig::new(&a, 32, 32), 32, tch::Device::Cpu);
        let with = metrics("log", 0.0, &judge(&set, &pred, Some(&head)));
        assert_eq!(with.peaked_frames, 6);
        assert!((with.explore_oracle_agreement - 1.0).abs() < 1e-9, "{with:?}");
        assert_eq!(metrics("log", 0.0, &judge(&set, &pred, None)).explore_oracle_agreement, 0.0);
    }
}
