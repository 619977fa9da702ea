//! Closed loop: the agent acts in the toy world of `SquareWorld`, learns from what it collected,
//! and its policy then does clearly better than the uniform random policy on the same held-out
//! starts. This is the check that the whole update — world model, imagination, returns, actor and
//! critic — turns reward into behaviour; the world-model losses alone (learns.rs) cannot show that.
//! Two tasks: `Stay` (reward 1 on every step the square is near the centre; the test) and `Reach`
//! (reward 1 once, on arriving there, and the episode ends: the shape of the built-in world's
//! tasks; an experiment, run with `--ignored`). CONTROL_UPDATES, CONTROL_SEED, CONTROL_SET
//! ("key=value,...") and CONTROL_VERBOSE=1 change and trace the run.
mod common_setup;
use common::tuple::{MAP_BYTES, OBS_BYTES};
use common_setup::{config, init};
use nets::toy::Rng;
use nets::{Agent, LatentState, PolicyInput, SquareWorld, Synthetic, TrainBatch};
use tch::{Device, Kind};

const EP_LEN: usize = 32;
const ENVS: usize = 8;

#[derive(Clone, Copy, PartialEq, Debug)]
enum Task {
    Stay,
    Reach,
}

/// One episode as the learner's replay holds it: step i has o_i, a_{i−1}, r_i and c_i.
#[derive(Default)]
struct Episode {
    obs: Vec<u8>,
    map: Vec<u8>,
    action: Vec<i64>,
    reward: Vec<f32>,
    intrinsic: Vec<f32>,
    terminal: Vec<f32>,
}

impl Episode {
    fn len(&self) -> usize {
        self.action.len()
    }
    fn success(&self) -> bool {
        self.terminal.last() == Some(&1.0)
    }
}

/// A start: anywhere for `Stay`; for `Reach` at least 4 moves from the goal, so a reward must be
/// walked to.
fn start(task: Task, rng: &mut Rng) -> SquareWorld {
    loop {
        let w = SquareWorld::reset(rng);
        if task == Task::Stay || w.distance() > 16 {
            return w;
        }
    }
}

/// Runs ENVS episodes side by side, at most EP_LEN steps each. `agent = None` acts uniformly at random.
fn collect(task: Task, agent: Option<&Agent>, greedy: bool, rng: &mut Rng) -> Vec<Episode> {
    let mut worlds: Vec<SquareWorld> = (0..ENVS).map(|_| start(task, rng)).collect();
    let mut eps: Vec<Episode> = (0..ENVS).map(|_| Episode::default()).collect();
    let mut prev = vec![-1i64; ENVS];
    let mut state: Option<LatentState> = None;
    let (mut obs, mut map) = (vec![0u8; OBS_BYTES], vec![0u8; MAP_BYTES]);
    for t in 0..EP_LEN {
        for ((w, e), &p) in worlds.iter().zip(eps.iter_mut()).zip(&prev) {
            if e.success() {
                continue;
            }
            w.render(&mut obs, &mut map);
            e.obs.extend_from_slice(&obs);
            e.map.extend_from_slice(&map);
            let (r, end) = match task {
                Task::Stay => (w.reward(), 0.0),
                Task::Reach if t > 0 && w.reward() > 0.0 => (1.0, 1.0),
                Task::Reach => (0.0, 0.0),
            };
            e.reward.push(r);
            e.terminal.push(end);
            e.intrinsic.push(w.intrinsic());
            e.action.push(p);
        }
        let actions: Vec<i64> = match agent {
            None => (0..ENVS).map(|_| rng.below(12) as i64).collect(),
            Some(agent) => {
                // A finished episode's slot repeats its last step; its action is not used.
                let last = |e: &Episode, v: &[u8], n: usize| v[(e.len() - 1) * n..e.len() * n].to_vec();
                let o: Vec<u8> = eps.iter().flat_map(|e| last(e, &e.obs, OBS_BYTES)).collect();
                let m: Vec<u8> = eps.iter().flat_map(|e| last(e, &e.map, MAP_BYTES)).collect();
                let r: Vec<f32> = eps.iter().map(|e| *e.reward.last().unwrap()).collect();
                let first = vec![t == 0; ENVS];
                let input = PolicyInput::from_slices(&o, &m, &r, &first, &prev, Device::Cpu).unwrap();
                let (a, s) = agent.policy_step(&input, state.as_ref(), greedy);
                state = Some(s);
                Vec::try_from(a.to_kind(Kind::Int64)).unwrap()
            }
        };
        for ((w, e), &a) in worlds.iter_mut().zip(&eps).zip(&actions) {
            if !e.success() {
                w.step(a);
            }
        }
        prev = actions;
    }
    eps
}

fn mean_reward(eps: &[Episode]) -> f64 {
    let n: usize = eps.iter().map(Episode::len).sum();
    eps.iter().flat_map(|e| &e.reward).map(|&r| r as f64).sum::<f64>() / n as f64
}

/// Success share and mean steps (a failure counting EP_LEN).
fn success(eps: &[Episode]) -> (f64, f64) {
    let n = eps.len() as f64;
    let wins = eps.iter().filter(|e| e.success()).count() as f64;
    let steps: usize = eps.iter().map(|e| if e.success() { e.len() } else { EP_LEN }).sum();
    (wins / n, steps as f64 / n)
}

/// B chunks of T steps from the episodes laid end to end (starts uniform over all steps, as
/// the learner's length-weighted draw), `is_first` at each episode's first step.
fn sample(replay: &[Episode], b: usize, t: usize, rng: &mut Rng) -> TrainBatch {
    let total: usize = replay.iter().map(Episode::len).sum();
    let mut s = Episode::default();
    let mut is_first = Vec::with_capacity(b * t);
    for _ in 0..b {
        let mut pos = rng.below(total as u64) as usize;
        let mut e = 0;
        while pos >= replay[e].len() {
            pos -= replay[e].len();
            e += 1;
        }
        for _ in 0..t {
            let ep = &replay[e];
            s.obs.extend_from_slice(&ep.obs[pos * OBS_BYTES..(pos + 1) * OBS_BYTES]);
            s.map.extend_from_slice(&ep.map[pos * MAP_BYTES..(pos + 1) * MAP_BYTES]);
            s.action.push(ep.action[pos]);
            s.reward.push(ep.reward[pos]);
            s.intrinsic.push(ep.intrinsic[pos]);
            s.terminal.push(ep.terminal[pos]);
            is_first.push((pos == 0) as u8 as f32);
            pos += 1;
            if pos == ep.len() {
                (pos, e) = (0, (e + 1) % replay.len());
            }
        }
    }
    // No long-term pairs: the toy has no zoomed views.
    let zeros = vec![0.0f32; b * t];
    Synthetic {
        b,
        t,
        obs: s.obs,
        map: s.map,
        action: s.action,
        reward: s.reward,
        intrinsic: s.intrinsic,
        is_first,
        is_terminal: s.terminal,
        jump: zeros,
        long_idx: vec![],
        long_obs: vec![],
        long_map: vec![],
        long_reward: vec![],
        long_intrinsic: vec![],
        long_delta: vec![],
        long_g: vec![],
        long_calculated: vec![],
    }
    .to_batch(Device::Cpu)
}

/// Trains an agent on `task` in the closed loop; returns it with its training curve.
fn train(task: Task, updates: usize) -> Agent {
    let updates = std::env::var("CONTROL_UPDATES").ok().and_then(|v| v.parse().ok()).unwrap_or(updates);
    let extra = std::env::var("CONTROL_SET").unwrap_or_default();
    // The tiny model with rates 10× the cpu preset's (at 3e-5 it learns ≈ 3× more slowly), the
    // cpu preset's horizon (at tiny's 6 imagined steps a square far from the centre never meets
    // the reward in imagination, and the policy did not beat the random one in 1,200 updates),
    // and 8 × 16 chunks: at tiny's 4 × 8 one seed of three learned in 1,000 updates
    // (docs/world-model.md). The toy has no zoomed views, so the long-term branch is off; its
    // shaping signal is off too, so that only the task reward can teach the policy.
    let mut overrides = vec![
        "model.lr=1e-3",
        "behaviour.actor_lr=3e-4",
        "behaviour.critic_lr=3e-4",
        "behaviour.horizon=15",
        "replay.batch=8",
        "replay.seq_len=16",
        "model.no_long_term=true",
        "behaviour.no_intrinsic=true",
    ];
    overrides.extend(extra.split(',').filter(|s| !s.is_empty()));
    let cfg = config("tiny", &overrides);
    let (b, t) = (cfg.replay.batch, cfg.replay.seq_len);
    let mut agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let seed = std::env::var("CONTROL_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(11);
    let mut rng = Rng(seed);
    tch::manual_seed(seed as i64);
    let mut replay: Vec<Episode> = (0..2).flat_map(|_| collect(task, None, false, &mut rng)).collect();
    // An update replays b·t steps; collecting ENVS episodes every `per_round` updates keeps the
    // train ratio near 4 replayed steps per env step (of full-length episodes).
    let per_round = (4 * ENVS * EP_LEN / (b * t)).max(1);
    let started = std::time::Instant::now();
    let mut curve = Vec::new();
    for k in 0..updates {
        if k > 0 && k % per_round == 0 {
            let eps = collect(task, Some(&agent), false, &mut rng);
            curve.push(match task {
                Task::Stay => format!("{:.2}", mean_reward(&eps)),
                Task::Reach => format!("{:.0}%", 100.0 * success(&eps).0),
            });
            replay.extend(eps);
        }
        let m = agent.update(&sample(&replay, b, t, &mut rng));
        assert!(m.model_loss.is_finite() && m.actor_loss.is_finite(), "update {k}: {m:?}");
        if std::env::var("CONTROL_VERBOSE").is_ok() && k % 50 == 0 {
            eprintln!(
                "{k}: img {:.1} rew {:.3} end {:.3} ent {:.2} ret {:.3} val {:.3} scale {:.2} imag_r {:.3}",
                m.image_loss, m.reward_loss, m.end_loss, m.actor_entropy, m.return_mean, m.value_mean, m.return_scale, m.imag_reward_mean
            );
        }
    }
    let steps: usize = replay.iter().map(Episode::len).sum();
    eprintln!("{task:?}: {updates} updates, {steps} env steps in {:.1}s; training episodes: {}", started.elapsed().as_secs_f64(), curve.join(" "));
    agent
}

/// Held-out starts, the same for every policy.
fn held_out(task: Task, agent: Option<&Agent>, greedy: bool) -> Vec<Episode> {
    (0..4).flat_map(|i| collect(task, agent, greedy, &mut Rng(1000 + i))).collect()
}

#[test]
fn agent_learns_to_act_in_a_toy_world() {
    init();
    let agent = train(Task::Stay, 600);
    let random = mean_reward(&held_out(Task::Stay, None, false));
    let sampled = mean_reward(&held_out(Task::Stay, Some(&agent), false));
    let greedy = mean_reward(&held_out(Task::Stay, Some(&agent), true));
    eprintln!("held-out reward per step: random {random:.3}, sampled {sampled:.3}, greedy {greedy:.3}");
    // Measured (seeds 1, 2, 3, 11): random 0.085, sampled 0.27–0.80 after 600 updates.
    assert!(sampled > random + 0.1 && sampled > 2.0 * random, "the trained policy ({sampled:.3}) does not beat the random one ({random:.3})");
}

/// The experiment of a one-off, terminal reward; it only reports (docs/world-model.md).
#[test]
#[ignore = "an experiment, 2-4 min: cargo test --release -p nets --test control -- --ignored --nocapture reach"]
fn reach_experiment() {
    init();
    let agent = train(Task::Reach, 600);
    let show = |name: &str, eps: &[Episode]| {
        let (s, n) = success(eps);
        eprintln!("held-out {name}: success {:.0} %, mean steps {n:.1}", 100.0 * s);
    };
    show("random", &held_out(Task::Reach, None, false));
    show("sampled", &held_out(Task::Reach, Some(&agent), false));
    show("greedy", &held_out(Task::Reach, Some(&agent), true));
}
