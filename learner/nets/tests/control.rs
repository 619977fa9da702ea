//! Closed loop: the agent acts in the toy world of `SquareWorld` (move a square to the centre and
//! keep it there), learns from what it collected, and its policy then earns clearly more reward
//! than the uniform random policy on the same held-out starts. This is the check that the whole
//! update — world model, imagination, returns, actor and critic — turns reward into behaviour;
//! the world-model losses alone (learns.rs) cannot show that.
//! CONTROL_UPDATES and CONTROL_SET ("key=value,...") change the run for experiments.
mod common_setup;
use common::tuple::{MAP_BYTES, OBS_BYTES};
use common_setup::{config, init};
use nets::toy::Rng;
use nets::{Agent, BatchSlices, LatentState, PolicyInput, SquareWorld, TrainBatch};
use tch::{Device, Kind};

const EP_LEN: usize = 32;
const ENVS: usize = 8;

/// One episode as the learner's replay holds it: step i has o_i, a_{i−1}, r_i.
#[derive(Default)]
struct Episode {
    obs: Vec<u8>,
    map: Vec<u8>,
    action: Vec<i64>,
    reward: Vec<f32>,
    intrinsic: Vec<f32>,
}

/// Runs ENVS episodes side by side. `agent = None` acts uniformly at random.
fn collect(agent: Option<&Agent>, greedy: bool, rng: &mut Rng) -> Vec<Episode> {
    let mut worlds: Vec<SquareWorld> = (0..ENVS).map(|_| SquareWorld::reset(rng)).collect();
    let mut eps: Vec<Episode> = (0..ENVS).map(|_| Episode::default()).collect();
    let mut prev = vec![-1i64; ENVS];
    let mut state: Option<LatentState> = None;
    let (mut obs, mut map) = (vec![0u8; OBS_BYTES], vec![0u8; MAP_BYTES]);
    for t in 0..EP_LEN {
        for (w, e) in worlds.iter().zip(eps.iter_mut()) {
            w.render(&mut obs, &mut map);
            e.obs.extend_from_slice(&obs);
            e.map.extend_from_slice(&map);
            e.reward.push(w.reward());
            e.intrinsic.push(w.intrinsic());
        }
        for (e, &p) in eps.iter_mut().zip(&prev) {
            e.action.push(p);
        }
        let actions: Vec<i64> = match agent {
            None => (0..ENVS).map(|_| rng.below(12) as i64).collect(),
            Some(agent) => {
                let cat = |f: fn(&Episode) -> &[u8], n: usize| {
                    eps.iter()
                        .flat_map(|e| f(e)[t * n..(t + 1) * n].to_vec())
                        .collect::<Vec<u8>>()
                };
                let o = cat(|e| &e.obs, OBS_BYTES);
                let m = cat(|e| &e.map, MAP_BYTES);
                let r: Vec<f32> = eps.iter().map(|e| e.reward[t]).collect();
                let first = vec![t == 0; ENVS];
                let input =
                    PolicyInput::from_slices(&o, &m, &r, &first, &prev, Device::Cpu).unwrap();
                let (a, s) = agent.policy_step(&input, state.as_ref(), greedy);
                state = Some(s);
                Vec::try_from(a.to_kind(Kind::Int64)).unwrap()
            }
        };
        for (w, &a) in worlds.iter_mut().zip(&actions) {
            w.step(a);
        }
        prev = actions;
    }
    eps
}

fn mean_reward(eps: &[Episode]) -> f64 {
    let n: usize = eps.iter().map(|e| e.reward.len()).sum();
    eps.iter()
        .flat_map(|e| &e.reward)
        .map(|&r| r as f64)
        .sum::<f64>()
        / n as f64
}

/// B chunks of T steps from uniformly drawn episodes and starts, `is_first` at episode starts.
fn sample(replay: &[Episode], b: usize, t: usize, rng: &mut Rng) -> TrainBatch {
    let mut s = Episode::default();
    let mut is_first = Vec::with_capacity(b * t);
    for _ in 0..b {
        let e = &replay[rng.below(replay.len() as u64) as usize];
        let start = rng.below((EP_LEN - t + 1) as u64) as usize;
        s.obs
            .extend_from_slice(&e.obs[start * OBS_BYTES..(start + t) * OBS_BYTES]);
        s.map
            .extend_from_slice(&e.map[start * MAP_BYTES..(start + t) * MAP_BYTES]);
        s.action.extend_from_slice(&e.action[start..start + t]);
        s.reward.extend_from_slice(&e.reward[start..start + t]);
        s.intrinsic
            .extend_from_slice(&e.intrinsic[start..start + t]);
        is_first.extend((start..start + t).map(|i| (i == 0) as u8 as f32));
    }
    let zeros = vec![0.0f32; b * t];
    let slices = BatchSlices {
        b,
        t,
        obs: &s.obs,
        map: &s.map,
        action: &s.action,
        reward: &s.reward,
        intrinsic: &s.intrinsic,
        is_first: &is_first,
        is_terminal: &zeros,
        jump: &zeros,
        long_idx: &[],
        long_obs: &[],
        long_map: &[],
        long_reward: &[],
        long_intrinsic: &[],
        long_delta: &[],
        long_g: &[],
        long_calculated: &[],
    };
    TrainBatch::from_slices(&slices, Device::Cpu).unwrap()
}

#[test]
fn agent_learns_to_act_in_a_toy_world() {
    init();
    let updates: usize = std::env::var("CONTROL_UPDATES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let extra = std::env::var("CONTROL_SET").unwrap_or_default();
    // The tiny model with rates 10× the cpu preset's (3e-5 there needs ≈ 10× the updates) and the
    // cpu preset's horizon: at tiny's 6 imagined steps a square far from the centre never reaches
    // a reward in imagination, and the policy did not beat the random one in 1,200 updates.
    // The toy has no zoomed views, so the long-term branch is off; its shaping signal is off too,
    // so that only the task reward can teach the policy.
    let mut overrides = vec![
        "model.lr=1e-3",
        "behaviour.actor_lr=3e-4",
        "behaviour.critic_lr=3e-4",
        "behaviour.horizon=15",
        "model.no_long_term=true",
        "behaviour.no_intrinsic=true",
    ];
    overrides.extend(extra.split(',').filter(|s| !s.is_empty()));
    let cfg = config("tiny", &overrides);
    let (b, t) = (cfg.replay.batch, cfg.replay.seq_len);
    let mut agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let mut rng = Rng(11);
    let mut replay: Vec<Episode> = (0..2)
        .flat_map(|_| collect(None, false, &mut rng))
        .collect();
    // An update replays b·t steps; collecting ENVS episodes every `per_round` updates keeps the
    // train ratio near 4 replayed steps per env step.
    let per_round = (4 * ENVS * EP_LEN / (b * t)).max(1);
    let start = std::time::Instant::now();
    let mut curve = Vec::new();
    for k in 0..updates {
        if k > 0 && k % per_round == 0 {
            let eps = collect(Some(&agent), false, &mut rng);
            curve.push(mean_reward(&eps));
            replay.extend(eps);
        }
        let m = agent.update(&sample(&replay, b, t, &mut rng));
        assert!(
            m.model_loss.is_finite() && m.actor_loss.is_finite(),
            "update {k}: {m:?}"
        );
        if std::env::var("CONTROL_VERBOSE").is_ok() && k % 50 == 0 {
            eprintln!("{k}: img {:.1} rew {:.3} ent {:.2} ret {:.3} val {:.3} scale {:.2} imag_r {:.3} aloss {:.4}", m.image_loss, m.reward_loss, m.actor_entropy, m.return_mean, m.value_mean, m.return_scale, m.imag_reward_mean, m.actor_loss);
        }
    }
    let curve_s: Vec<String> = curve.iter().map(|r| format!("{r:.2}")).collect();
    eprintln!(
        "{updates} updates, {} env steps in {:.1}s; training reward per step: {}",
        replay.len() * EP_LEN,
        start.elapsed().as_secs_f64(),
        curve_s.join(" ")
    );

    // Held-out starts, the same for every policy.
    let eval = |agent: Option<&Agent>, greedy: bool| {
        mean_reward(
            &(0..4)
                .flat_map(|i| collect(agent, greedy, &mut Rng(1000 + i)))
                .collect::<Vec<_>>(),
        )
    };
    let random = eval(None, false);
    let sampled = eval(Some(&agent), false);
    let greedy = eval(Some(&agent), true);
    eprintln!(
        "held-out reward per step: random {random:.3}, sampled {sampled:.3}, greedy {greedy:.3}"
    );
    // Measured: random 0.085, sampled 0.59 after 1,200 updates, 0.32 after 900 (docs/world-model.md).
    assert!(
        sampled > random + 0.1 && sampled > 2.0 * random,
        "the trained policy ({sampled:.3}) does not beat the random one ({random:.3})"
    );
}
