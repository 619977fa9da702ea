//! Instruction conditioning is real: one tiny U-Net trained on both tasks' annotations of synthetic
//! frames that hold a tree trunk and a pond at random places; asked "Cut a tree." it peaks on the
//! trunk, asked "Obtain water." on the water, in the same frames.

use annotator::annotate::Annotator;
use annotator::dataset::{FrameMeta, Sample, Split};
use annotator::fuse::peak;
use annotator::train::{train_epoch, LabelledSet};
use annotator::unet::{Model, UNetConfig};
use common::config::Config;
use rand::{Rng, SeedableRng};
use tch::nn::OptimizerConfig;
use world::semantic::{GRASS, LOG, SKY, WATER};
use world::TaskKind;

const W: usize = 64;
const H: usize = 64;

fn colour(c: u8, rng: &mut impl Rng) -> [u8; 3] {
    let base = match c {
        SKY => [135, 190, 235],
        GRASS => [70, 150, 60],
        LOG => [110, 80, 40],
        _ => [40, 70, 200],
    };
    let n: i16 = rng.random_range(-12..=12);
    base.map(|v| (v as i16 + n).clamp(0, 255) as u8)
}

/// Sky over grass, a trunk and a pond that never overlap.
fn frame(rng: &mut impl Rng, index: u32) -> Sample {
    let mut sem = vec![GRASS; W * H];
    let horizon = rng.random_range(12..24);
    sem[..horizon * W].fill(SKY);
    let left_tree = rng.random_bool(0.5);
    let (tx0, px0) = if left_tree { (rng.random_range(2..22), rng.random_range(34..44)) } else { (rng.random_range(42..56), rng.random_range(2..18)) };
    let (tw, ty0, th) = (rng.random_range(5..8), rng.random_range(horizon - 8..horizon), rng.random_range(22..32));
    let (pw, ph, py0) = (rng.random_range(16..20), rng.random_range(8..12), rng.random_range(horizon + 8..H - 12));
    for y in ty0..(ty0 + th).min(H) {
        sem[y * W + tx0..y * W + tx0 + tw].fill(LOG);
    }
    for y in py0..py0 + ph {
        sem[y * W + px0..y * W + px0 + pw].fill(WATER);
    }
    let rgb = sem.iter().flat_map(|&c| colour(c, rng)).collect();
    let meta = FrameMeta { task: "synthetic".into(), split: Split::Train, part: 0, index, seed: 0, step: 0, width: W as u32, height: H as u32 };
    Sample { meta, rgb, semantic: sem }
}

#[test]
fn tree_and_water_instructions_peak_on_their_targets() {
    tch::set_num_threads(1);
    tch::manual_seed(3);
    let cfg = Config::load(Some("tiny"), None, &[]).unwrap();
    let mut ann = Annotator::new(&cfg.annotator).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut items = Vec::new();
    for i in 0..160 {
        let s = frame(&mut rng, i);
        for task in [TaskKind::Log, TaskKind::Water] {
            let map = ann.annotate_sample(task, &s).unwrap();
            items.push((s.clone(), task, map));
        }
    }
    let ucfg = UNetConfig::new(&cfg);
    let set = LabelledSet::from_parts(items, &ucfg, false);
    let positive = set.non_flat();
    let model = Model::new(&ucfg, tch::Device::Cpu);
    let mut a = cfg.annotator.clone();
    a.batch = 16;
    a.lr = 3e-3;
    let epochs = 40;
    let steps = set.len().div_ceil(a.batch);
    let mut opt = tch::nn::Adam::default().build(&model.vs, a.lr).unwrap();
    let mut loss = 0.0;
    for e in 0..epochs {
        loss = train_epoch(&model, &mut opt, &set, &positive, &a, &mut rng, e * steps, epochs * steps, |_| {});
    }
    let test: Vec<Sample> = (0..30).map(|i| frame(&mut rng, 1000 + i)).collect();
    let (mut tree_ok, mut water_ok, mut labels_ok) = (0, 0, 0);
    for s in &test {
        for (task, hit) in [(TaskKind::Log, &mut tree_ok), (TaskKind::Water, &mut water_ok)] {
            let probe = LabelledSet::from_parts(vec![(s.clone(), task, vec![0.0; W * H])], &ucfg, false);
            let m = model.predict(&probe.images, &probe.ids);
            let m = annotator::unet::resize(&m.unsqueeze(1), H as i64, W as i64);
            let m = Vec::<f32>::try_from(m.flatten(0, -1)).unwrap();
            let (x, y) = peak(&m, W);
            let label = ann.annotate_sample(task, s).unwrap();
            let (lx, ly) = peak(&label, W);
            labels_ok += (s.semantic[ly * W + lx] == task.target_class()) as usize;
            *hit += (s.semantic[y * W + x] == task.target_class()) as usize;
        }
    }
    eprintln!("final train mse {loss:.4}; tree peaks on trunk {tree_ok}/30, water peaks on water {water_ok}/30; annotation peaks on target {labels_ok}/60");
    assert!(tree_ok >= 24 && water_ok >= 24, "tree {tree_ok}/30, water {water_ok}/30");
}
