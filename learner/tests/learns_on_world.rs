//! The world model learns the built-in world: episodes are recorded in-process with
//! the actor's own shaping (maps from the annotator's virtual exploration, long-term tuples from
//! its zoom rule, Δ′/G′ from its look-ahead), loaded into the learner's replay, and the `cpu`
//! preset's model trains on batches sampled as the learner samples them. Reconstruction and reward
//! losses fall steadily, and on held-out episodes the interval predictor's Δ′ beats the mean-Δ′
//! baseline. Half the episodes are the uniform random policy's; the other half the world's
//! scripted approach with 20 % random actions, because a random walk rarely closes in on what it
//! zoomed into, so it leaves too few resolved pairs for Δ′ to mean anything.

use actor::affordance::Map;
use actor::shaping::{Frame, MapSource, Shaping};
use annotator::annotate::Annotator;
use annotator::scorer::ScoreInput;
use common::config::Config;
use common::episode_file::EpisodeData;
use common::shutdown::Shutdown;
use common::tuple::{flags, LongTuple, ShortTuple, StepKey, JUMP_ACTION, NO_ACTION};
use learner::replay::{Batch, Replay};
use nets::{Agent, Metrics, TrainBatch};
use rand::SeedableRng;
use tch::{Device, Kind};
use rand::Rng;
use world::scripted::{RandomPolicy, ScriptedPolicy};
use world::{Env, TaskKind, WorldConfig};

const TASK: TaskKind = TaskKind::Water;
const EPISODE_STEPS: u32 = 150;
const UPDATES: usize = 300;

struct Exploration(Annotator);

impl MapSource for Exploration {
    fn map(&mut self, f: &Frame, _stop: &Shutdown) -> anyhow::Result<Option<Map>> {
        let input = ScoreInput { width: f.width, height: f.height, rgb: f.rgb, semantic: f.semantic, task: TASK };
        Ok(Some(Map::new(f.width, f.height, self.0.annotate(&input)?)))
    }
}

/// One episode as the actor would send it, with its labels already patched in: the random policy,
/// or with `approach` the scripted approach with 20 % random actions.
fn record(cfg: &Config, seed: u64, approach: bool) -> (EpisodeData, Vec<f64>) {
    let stop = Shutdown::manual();
    let state = std::env::temp_dir().join(format!("lsi-learns-{}-{seed}.json", std::process::id()));
    let source = Exploration(Annotator::new(&cfg.annotator).unwrap());
    let mut shaping = Shaping::new(Some(Box::new(source)), state, cfg, TASK.target_class());
    let mut env = Env::new(TASK, WorldConfig { max_steps: Some(EPISODE_STEPS), ..WorldConfig::default() }).unwrap();
    let mut policy = RandomPolicy::new(seed);
    let mut scripted = ScriptedPolicy::new();
    let mut coin = rand::rngs::StdRng::seed_from_u64(seed);
    let mut deltas = Vec::new();
    env.reset(seed);
    let mut ep = EpisodeData { steps: Vec::new(), long: Vec::new() };
    let (mut reward, mut action, mut step) = (0.0f32, NO_ACTION, 0u32);
    loop {
        let f = &env.obs().frame;
        let m = shaping.step(&Frame { rgb: &f.rgb, semantic: &f.semantic, width: f.width, height: f.height }, &stop).unwrap();
        let done = env.is_done();
        let mut patches = shaping.resolve(step, m.score, reward + m.shaping);
        if done {
            patches.extend(shaping.give_up(EPISODE_STEPS));
        }
        for r in patches {
            if r.resolved {
                deltas.push(r.delta);
            }
            let l = ep.long.iter_mut().find(|l| l.key.step == r.step).expect("pair of a sent tuple");
            l.delta = r.delta as f32;
            l.g = r.g as f32;
            l.flags |= if r.resolved { flags::IS_CALCULATED } else { flags::UNRESOLVED };
        }
        let key = StepKey { episode: seed, actor: 0, step };
        let mut t: ShortTuple = bytemuck::Zeroable::zeroed();
        t.key = key;
        t.obs.copy_from_slice(&env.obs().obs);
        t.affordance.copy_from_slice(&m.map);
        t.action = action;
        t.reward = reward;
        t.intrinsic = m.shaping;
        t.score = m.score;
        t.delta = 1.0;
        t.g = reward;
        t.flags = if step == 0 { flags::IS_FIRST } else { 0 } | if done { flags::IS_LAST } else { 0 };
        if let (Some(z), false) = (&m.zoomed, done) {
            t.flags |= flags::IS_ZOOMED | if z.jump { flags::JUMP } else { 0 };
            let mut l: LongTuple = bytemuck::Zeroable::zeroed();
            l.key = key;
            l.obs.copy_from_slice(&z.obs);
            l.affordance.copy_from_slice(&z.map);
            l.action = JUMP_ACTION;
            l.reward = reward;
            l.intrinsic = z.shaping;
            l.score = z.score;
            l.delta = EPISODE_STEPS as f32;
            ep.long.push(l);
            shaping.add_pair(step, z.score);
        }
        ep.steps.push(t);
        if done {
            return (ep, deltas);
        }
        action = if approach && coin.random::<f64>() > 0.2 { scripted.act(&env) } else { policy.act(&env) } as u32;
        reward = env.step(action as usize).unwrap().reward;
        step += 1;
    }
}

/// Episodes of `seeds`, every other one a scripted approach; the replay and the resolved Δ′ labels.
fn replay_of(cfg: &Config, seeds: std::ops::Range<u64>) -> (Replay, Vec<f64>) {
    let mut replay = Replay::new(1 << 20);
    let mut deltas = Vec::new();
    for s in seeds {
        let (ep, d) = record(cfg, s, s % 2 == 1);
        replay.import_episode(&ep).unwrap();
        deltas.extend(d);
    }
    (replay, deltas)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

#[test]
fn cpu_world_model_learns_recorded_episodes_of_the_built_in_world() {
    tch::set_num_threads(1);
    tch::manual_seed(0);
    // The cpu preset's model at a smaller batch (the suite's time), learning rate as the nets test.
    // Maps from the paper's one level of 15 % windows. With the default's second, finer level the
    // maps are sharper, the zoomed crops deeper, and these 22 short episodes resolve fewer and
    // longer pairs (33 train pairs of mean Δ′ 76.5, where the predictor's held-out MAE, 45.1, loses
    // to the mean baseline's 31.9): too few to train Δ′ on (docs/world-model.md, Tests).
    let mut cfg = Config::load(Some("cpu"), None, &["replay.batch=4".into(), "replay.seq_len=16".into(), "model.lr=3e-4".into()]).unwrap();
    cfg.annotator = cfg.annotator.paper_geometry();
    let started = std::time::Instant::now();
    let (train, train_deltas) = replay_of(&cfg, 0..16);
    let (held, _) = replay_of(&cfg, 100..106);
    eprintln!("recorded 22 episodes in {:.1} s", started.elapsed().as_secs_f64());
    let mut agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let mut batch = Batch::default();
    let mut hist: Vec<Metrics> = Vec::new();
    for _ in 0..UPDATES {
        assert!(train.sample_into(&mut rng, cfg.replay.batch, cfg.replay.seq_len, &mut batch));
        let m = agent.update(&TrainBatch::from_slices(&batch.slices(), Device::Cpu).unwrap());
        assert!(m.model_loss.is_finite(), "{m:?}");
        hist.push(m);
    }
    eprintln!("{UPDATES} updates at {:.1} s", started.elapsed().as_secs_f64());
    if let Ok(png) = std::env::var("LSI_CURVE_PNG") {
        draw(&hist, std::path::Path::new(&png));
    }
    let series = |f: fn(&Metrics) -> f64| hist.iter().map(f).collect::<Vec<f64>>();
    let (img, rew, map) = (series(|m| m.image_loss), series(|m| m.reward_loss), series(|m| m.map_loss));
    let k = UPDATES / 3;
    let thirds = |v: &[f64]| [mean(&v[..k]), mean(&v[k..2 * k]), mean(&v[2 * k..])];
    eprintln!("image {:?} map {:?} reward {:?}", thirds(&img), thirds(&map), thirds(&rew));
    for (name, v) in [("image", &img), ("map", &map), ("reward", &rew)] {
        let t = thirds(v);
        assert!(t[1] < t[0] && t[2] < t[1], "{name} loss does not fall steadily: {t:?}");
    }
    assert!(thirds(&img)[2] < 0.6 * mean(&img[..10]), "image loss {} → {}", mean(&img[..10]), thirds(&img)[2]);

    // Held-out pairs: the interval predictor against the training pairs' mean Δ′.
    let baseline = mean(&train_deltas);
    let (mut err_model, mut err_base, mut n) = (0.0, 0.0, 0usize);
    for _ in 0..20 {
        if !held.sample_into(&mut rng, cfg.replay.batch, cfg.replay.seq_len, &mut batch) {
            break;
        }
        let tb = TrainBatch::from_slices(&batch.slices(), Device::Cpu).unwrap();
        let Some(pred) = tch::no_grad(|| agent.wm.loss(&tb).delta_pred) else { continue };
        let pred: Vec<f64> = Vec::try_from(pred.to_kind(Kind::Double)).unwrap();
        let s = batch.slices();
        for ((p, &d), &c) in pred.iter().zip(s.long_delta).zip(s.long_calculated) {
            if c > 0.0 {
                err_model += (p - f64::from(d)).abs();
                err_base += (baseline - f64::from(d)).abs();
                n += 1;
            }
        }
    }
    eprintln!("{} train pairs (mean Δ′ {baseline:.1}); held-out Δ′ MAE over {n} pairs: model {:.2}, baseline {:.2}", train_deltas.len(), err_model / n as f64, err_base / n as f64);
    assert!(n >= 10, "only {n} resolved held-out pairs");
    assert!(err_model < 0.95 * err_base, "Δ′ MAE {} vs mean-Δ′ baseline {}", err_model / n as f64, err_base / n as f64);
}

/// The losses per update as a PNG (through the learner's own metrics log and plotter).
fn draw(hist: &[Metrics], png: &std::path::Path) {
    let dir = tempfile::tempdir().unwrap();
    let mut log = common::metrics::MetricsLog::open(dir.path()).unwrap();
    for (k, m) in hist.iter().enumerate() {
        log.log("train", k as u64, &[("image_loss", m.image_loss), ("map_loss", m.map_loss), ("reward_loss_x100", 100.0 * m.reward_loss)]).unwrap();
    }
    log.flush().unwrap();
    let fig = common::metrics::Figure {
        title: "cpu world model on recorded built-in-world episodes (x = update)".into(),
        file: png.file_name().unwrap().to_string_lossy().into_owned(),
        series: ["image_loss", "map_loss", "reward_loss_x100"].iter().map(|n| ("train".to_string(), n.to_string())).collect(),
        ema: Some(0.8),
    };
    common::metrics::plot(dir.path(), png.parent().unwrap(), &[fig]).unwrap();
}
