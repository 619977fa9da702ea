//! Instruction conditioning on rendered frames: for a model of several tasks, the frames that
//! show two tasks' targets in plain view are mapped under each of the two instructions, and each
//! map's peak should lie on its own instruction's target (the tree-and-water check, on
//! every pair of tasks that share frames).

use crate::eval::{class_under, fill, IN_PLAIN_VIEW};
use crate::fuse::peak;
use crate::text::tokenize;
use crate::train::LabelledSet;
use crate::unet::Model;
use serde::{Deserialize, Serialize};
use tch::Tensor;
use world::TaskKind;

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct PairConditioning {
    pub a: String,
    pub b: String,
    /// Frames (of any task's set) where both targets fill ≥ [`IN_PLAIN_VIEW`] of the frame.
    pub frames: usize,
    /// Share whose map under a's instruction peaks on a's target; likewise for b.
    pub a_on_a: f64,
    pub b_on_b: f64,
    /// Share where both maps peak on their own targets.
    pub both: f64,
}

/// Whether the map's peak falls on a pixel of `class` in the frame's semantic map.
fn peak_on(map: &Tensor, semantic: &[u8], w: usize, h: usize, class: u8) -> bool {
    let s = map.size()[0] as usize;
    let v = Vec::<f32>::try_from(map.flatten(0, -1)).expect("f32 map");
    class_under(semantic, w, h, s, peak(&v, s)) == class
}

/// What the measurement reads of a labelled set: the U-Net's input images and each frame's
/// semantic map with its size (a set's frames and annotations at render size are not kept).
#[derive(Default)]
pub struct Views {
    images: Vec<Tensor>,
    semantic: Vec<(Vec<u8>, usize, usize)>,
}

impl Views {
    /// Adds a set's frames (one part of a task's, as eval reads them).
    pub fn push(&mut self, set: LabelledSet) {
        self.semantic.extend(set.samples.into_iter().map(|s| (s.semantic, s.meta.width as usize, s.meta.height as usize)));
        self.images.push(set.images);
    }
}

impl From<LabelledSet> for Views {
    fn from(set: LabelledSet) -> Self {
        let mut v = Self::default();
        v.push(set);
        v
    }
}

/// Every unordered pair of `tasks` with at least one shared frame in `views`.
pub fn measure(model: &Model, views: &[Views], tasks: &[TaskKind]) -> Vec<PairConditioning> {
    let max_tokens = model.net.cfg.max_tokens as usize;
    let ids = |t: TaskKind, n: usize| Tensor::from_slice(&tokenize(t.instruction(), max_tokens)).view([1, -1]).repeat([n as i64, 1]);
    // Each view's parts joined once, not once per pair.
    let images: Vec<Tensor> = views.iter().map(|v| Tensor::cat(&v.images, 0)).collect();
    let mut out = Vec::new();
    for (i, &a) in tasks.iter().enumerate() {
        for &b in &tasks[i + 1..] {
            let (ca, cb) = (a.target_class(), b.target_class());
            let (mut frames, mut on_a, mut on_b, mut both) = (0, 0, 0, 0);
            for (v, all) in views.iter().zip(&images) {
                let rows: Vec<i64> = (0..v.semantic.len()).filter(|&k| fill(&v.semantic[k].0, ca) >= IN_PLAIN_VIEW && fill(&v.semantic[k].0, cb) >= IN_PLAIN_VIEW).map(|k| k as i64).collect();
                if rows.is_empty() {
                    continue;
                }
                let images = all.index_select(0, &Tensor::from_slice(&rows));
                let (ma, mb) = (model.predict(&images, &ids(a, rows.len())), model.predict(&images, &ids(b, rows.len())));
                for (r, &k) in rows.iter().enumerate() {
                    let (semantic, w, h) = &v.semantic[k as usize];
                    let ya = peak_on(&ma.get(r as i64), semantic, *w, *h, ca);
                    let yb = peak_on(&mb.get(r as i64), semantic, *w, *h, cb);
                    frames += 1;
                    on_a += ya as usize;
                    on_b += yb as usize;
                    both += (ya && yb) as usize;
                }
            }
            if frames > 0 {
                let share = |n: usize| n as f64 / frames as f64;
                out.push(PairConditioning { a: a.name().into(), b: b.name().into(), frames, a_on_a: share(on_a), b_on_b: share(on_b), both: share(both) });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::{FrameMeta, Sample, Split};
    use crate::unet::UNetConfig;

    /// A 32×32 frame with `n_log` pixels of trunk and `n_water` of water.
    fn frame(i: u32, n_log: usize, n_water: usize) -> (Sample, TaskKind, Vec<f32>) {
        let n = 32 * 32;
        let meta = FrameMeta { task: "log".into(), split: Split::Heldout, part: 0, index: i, seed: 1, step: i, width: 32, height: 32 };
        let mut semantic = vec![0u8; n];
        semantic[..n_log].fill(TaskKind::Log.target_class());
        semantic[n - n_water..].fill(TaskKind::Water.target_class());
        (Sample { meta, rgb: vec![90; n * 3], semantic }, TaskKind::Log, vec![0.0; n])
    }

    #[test]
    fn pairs_count_the_frames_that_show_both_targets_in_plain_view() {
        let cfg = UNetConfig::unit_test();
        let model = Model::new(&cfg, tch::Device::Cpu);
        // 1 % of 1,024 pixels is 10.24: 11 pixels are in plain view, 10 are not.
        let set = LabelledSet::from_parts(vec![frame(0, 100, 100), frame(1, 100, 10), frame(2, 11, 11), frame(3, 0, 0)], &cfg, true);
        let pairs = measure(&model, &[Views::from(set)], &[TaskKind::Log, TaskKind::Water, TaskKind::Wool]);
        // Wool's sheep are in no frame, so only (log, water) is reported, over frames 0 and 2.
        assert_eq!(pairs.len(), 1, "{pairs:?}");
        let p = &pairs[0];
        assert_eq!((p.a.as_str(), p.b.as_str(), p.frames), ("log", "water", 2));
        for v in [p.a_on_a, p.b_on_b, p.both] {
            assert!((0.0..=1.0).contains(&v) && (v * 2.0).fract() == 0.0, "a share of 2 frames: {v}");
        }
        assert!(p.both <= p.a_on_a.min(p.b_on_b));
    }

    #[test]
    fn a_peak_is_on_the_class_under_it_at_frame_resolution() {
        // A 4×4 map over a 8×8 frame: map cell (3, 1) covers frame pixels 6..8 × 2..4.
        let mut semantic = vec![0u8; 64];
        semantic[3 * 8 + 7] = 5;
        let mut m = vec![0.0f32; 16];
        m[4 + 3] = 1.0;
        let map = Tensor::from_slice(&m).view([4, 4]);
        assert!(peak_on(&map, &semantic, 8, 8, 5));
        assert!(!peak_on(&map, &semantic, 8, 8, 6));
    }
}
