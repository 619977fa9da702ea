//! The parallel imagination pathway (`behaviour.pathway = "parallel"`, docs/world-model.md).
mod common_setup;
use common_setup::{config, init};
use nets::agent::Agent;
use nets::batch::TrainBatch;
use nets::behaviour::actor_loss_live;
use nets::imagination::Imagined;
use nets::rssm::{action_vector, jump_token, LatentState};
use tch::{Device, Kind, Tensor};

/// libtorch's generator is global and this binary's tests run in parallel threads: the test that
/// compares two seeded runs must see no other draws, so every test holds this lock.
static RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn init_locked() -> std::sync::MutexGuard<'static, ()> {
    let guard = RNG.lock().unwrap_or_else(|e| e.into_inner());
    init();
    guard
}

fn host(x: &Tensor) -> Vec<f64> {
    Vec::try_from(x.to_kind(Kind::Double).flatten(0, -1)).unwrap()
}

fn set_bias(b: &Tensor, f: impl Fn(&mut Tensor)) {
    tch::no_grad(|| f(&mut b.shallow_clone()));
}

/// A parallel agent whose jump rule fires at every state (then U < 0.5 decides), so the rows
/// jump first at different steps and some never do within the horizon.
fn forced_agent() -> (common::config::Config, Agent) {
    let cfg = config("tiny", &["behaviour.pathway=\"parallel\"", "behaviour.jump_prob=0.5"]);
    let agent = Agent::new(&cfg, Device::Cpu).unwrap();
    set_bias(agent.wm.jump.as_ref().unwrap().out_bias(), |b| { let _ = b.fill_(30.0); });
    set_bias(agent.wm.end.out_bias(), |b| { let _ = b.fill_(-30.0); });
    (cfg, agent)
}

fn imagine_forced(agent: &Agent) -> Imagined {
    let batch = TrainBatch::synthetic(4, 8, 0, 7);
    let post = tch::no_grad(|| agent.wm.loss(&batch)).post.detach();
    agent.beh.imagine(&agent.wm, &post)
}

/// The latent state a feature row [z, h] came from (logits are not read by `img_step`).
fn state_of(feat: &Tensor, s: i64, c: i64) -> LatentState {
    let n = feat.size()[0];
    let stoch = feat.narrow(1, 0, s * c).reshape([n, s, c]);
    LatentState { deter: feat.narrow(1, s * c, feat.size()[1] - s * c), logits: stoch.zeros_like(), stoch }
}

/// Per main row, the step of its first jump (None when it never jumped).
fn spawn_steps(spawn: &[f64], h: i64, m: i64) -> Vec<Option<i64>> {
    (0..m).map(|j| (0..h).find(|&t| spawn[(t * m + j) as usize] == 1.0)).collect()
}

#[test]
fn branches_start_at_post_jump_states_and_every_step_inside_is_short() {
    let _rng = init_locked();
    let (cfg, agent) = forced_agent();
    let (s, c) = (cfg.model.stoch as i64, cfg.model.classes as i64);
    let im = tch::no_grad(|| imagine_forced(&agent));
    let sq = im.sequences.as_ref().expect("parallel imagination has a sequence layout");
    let (l, m) = (im.feat.size()[0], sq.main);
    let h = l - 1;
    assert_eq!(l as usize, cfg.behaviour.horizon);
    assert_eq!(im.feat.size()[1], 2 * m, "M main rows plus M branch rows");
    assert!(host(&im.jump).iter().all(|&j| j == 0.0) && host(&im.delta).iter().all(|&d| d == 1.0), "no long transition inside a sequence");
    assert!(im.g.equal(&im.reward), "short steps: Ĝ = r̂");

    let spawn = host(&sq.spawn);
    let first = spawn_steps(&spawn, h, m);
    let n_spawn = first.iter().filter(|f| f.is_some()).count();
    assert_eq!(spawn.iter().sum::<f64>() as usize, n_spawn, "at most one branch per main row");
    assert!(n_spawn > m as usize / 2, "{n_spawn} of {m} rows spawned");
    assert!(first.iter().flatten().collect::<std::collections::HashSet<_>>().len() > 1, "first jumps at different steps");
    let live = host(&sq.live);
    for (j, f) in first.iter().enumerate() {
        for t in 0..l {
            let want = matches!(f, Some(t0) if t > *t0);
            assert_eq!(live[(t * 2 * m + m + j as i64) as usize] == 1.0, want, "branch {j} live at {t}");
            assert_eq!(live[(t * 2 * m + j as i64) as usize], 1.0, "main rows are live throughout");
        }
    }

    let deter = |f: &Tensor| f.narrow(1, s * c, f.size()[1] - s * c);
    tch::no_grad(|| {
        for t in 0..h {
            let here = im.feat.get(t);
            let there = deter(&im.feat.get(t + 1));
            // The deterministic part of a short step: GRU(h, z, a_t) of the action sampled at t.
            let short = agent.wm.rssm.img_step(&state_of(&here, s, c), &action_vector(&im.action.get(t))).deter;
            let jumped = agent.wm.rssm.img_step(&state_of(&here.narrow(0, 0, m), s, c), &jump_token(m, Device::Cpu)).deter;
            for j in 0..2 * m {
                let (row, k) = (j % m, j >= m);
                let spawned_here = first[row as usize] == Some(t);
                let inside = !k || live[(t * 2 * m + j) as usize] == 1.0;
                let d_short = (there.get(j) - short.get(if spawned_here && k { row } else { j })).abs().max().double_value(&[]);
                if inside {
                    assert!(d_short < 1e-4, "row {j}, step {t}: a transition inside a sequence is a short step ({d_short})");
                } else if spawned_here {
                    let d_jump = (there.get(j) - jumped.get(row)).abs().max().double_value(&[]);
                    assert!(d_jump < 1e-4, "branch {row} starts at the post-jump state of main row {row} at step {t} ({d_jump})");
                    assert!(d_short > 1e-3, "the branch start is the long-term transition, not main row {row}'s short step");
                }
            }
        }
    });
}

#[test]
fn main_return_ends_at_the_jump_and_no_value_crosses_sequences() {
    let _rng = init_locked();
    let (cfg, agent) = forced_agent();
    let im = tch::no_grad(|| imagine_forced(&agent));
    let sq = im.sequences.as_ref().unwrap();
    let (l, m) = (im.feat.size()[0], sq.main);
    let h = l - 1;
    let first = spawn_steps(&host(&sq.spawn), h, m);
    let value = Tensor::randn([l, 2 * m], (Kind::Float, Device::Cpu)) * 3.0;
    let (ret, _, w) = agent.beh.targets_from(value.shallow_clone(), &im);
    // Values after each main row's jump state, and every branch value.
    let mut after = vec![0f32; (l * 2 * m) as usize];
    for t in 0..l {
        for j in 0..m {
            if matches!(first[j as usize], Some(t0) if t > t0) {
                after[(t * 2 * m + j) as usize] = 1.0;
            }
            after[(t * 2 * m + m + j) as usize] = 1.0;
        }
    }
    let after = Tensor::from_slice(&after).reshape([l, 2 * m]);
    let (ret_after, _, _) = agent.beh.targets_from(&value + &after * 100.0, &im);
    let main_cols = Tensor::cat(&[Tensor::ones([l, m], (Kind::Float, Device::Cpu)), Tensor::zeros([l, m], (Kind::Float, Device::Cpu))], 1);
    let (ret_main, _, _) = agent.beh.targets_from(&value + &main_cols * 100.0, &im);
    let (r, ra, rm, v, e, g, live, wv) = (host(&ret), host(&ret_after), host(&ret_main), host(&value), host(&im.end), host(&im.g), host(&sq.live), host(&w));
    let at = |x: &[f64], t: i64, j: i64| x[(t * 2 * m + j) as usize];
    let (gamma, lambda) = (cfg.behaviour.gamma, cfg.behaviour.lambda);
    let mut changed_at_jump = 0;
    for j in 0..m {
        // Main row: Eq. 8 with short steps whose λ-trace stops at the jump state t0.
        let stop = first[j as usize].filter(|&t0| t0 > 0);
        let mut next = at(&v, h, j);
        for t in (0..h).rev() {
            let lam = if stop == Some(t + 1) { 0.0 } else { lambda };
            next = at(&g, t, j) + gamma * (1.0 - at(&e, t + 1, j)) * ((1.0 - lam) * at(&v, t + 1, j) + lam * next);
            assert!((next - at(&r, t, j)).abs() < 1e-4 * (1.0 + next.abs()), "main {j} t={t}: {next} vs {}", at(&r, t, j));
            let before_jump = first[j as usize].is_none_or(|t0| t < t0);
            if before_jump {
                assert_eq!(at(&r, t, j), at(&ra, t, j), "main {j} t={t}: a value after the jump reached the return");
            } else if stop.is_some() && at(&r, t, j) != at(&ra, t, j) {
                changed_at_jump += 1;
            }
            assert!(at(&wv, t, j) > 0.0, "main rows weigh every step");
        }
        // Branch row: a plain short-step return over its live positions, blind to main values.
        let b = m + j;
        let mut next = at(&v, h, b);
        for t in (0..h).rev() {
            next = at(&g, t, b) + gamma * (1.0 - at(&e, t + 1, b)) * ((1.0 - lambda) * at(&v, t + 1, b) + lambda * next);
            if at(&live, t, b) == 1.0 {
                assert!((next - at(&r, t, b)).abs() < 1e-4 * (1.0 + next.abs()), "branch {j} t={t}");
                assert_eq!(at(&r, t, b), at(&rm, t, b), "branch {j} t={t}: a main value reached the branch return");
                let start = first[j as usize].unwrap() + 1;
                assert!((at(&wv, t, b) - gamma.powi((t - start) as i32)).abs() < 1e-4, "branch weights restart at 1");
            } else {
                assert_eq!(at(&wv, t, b), 0.0, "dead positions weigh nothing");
            }
        }
    }
    assert!(changed_at_jump > 0, "the perturbation reaches the returns from the jump state on");
}

#[test]
fn actor_loss_has_no_gradient_path_across_sequences() {
    let _rng = init_locked();
    let (cfg, agent) = forced_agent();
    let im = imagine_forced(&agent); // with gradients, as in an update
    assert!(im.log_probs.requires_grad() && !im.feat.requires_grad(), "only the actor's log-probs carry a graph");
    let sq = im.sequences.as_ref().unwrap();
    let (h, m) = (im.jump.size()[0], sq.main);
    let live = sq.live.narrow(0, 0, h);
    let (_, _, w) = tch::no_grad(|| agent.beh.targets(&agent.wm.twohot, &im));
    let w = w.narrow(0, 0, h);
    let adv = Tensor::randn([h, 2 * m], (Kind::Float, Device::Cpu));
    let ones = Tensor::ones([h, m], (Kind::Float, Device::Cpu));
    for (name, rows) in [("main", Tensor::cat(&[&ones, &ones.zeros_like()], 1)), ("branch", Tensor::cat(&[&ones.zeros_like(), &ones], 1))] {
        let keep = &live * &rows;
        let (loss, _) = actor_loss_live(&im.log_probs, &im.action, &(&adv * &keep), &im.jump, &(&w * &keep), cfg.behaviour.entropy, Some(&keep));
        let grad = Tensor::run_backward(&[&loss], &[&im.log_probs], true, false).pop().unwrap();
        let per_pos = grad.abs().sum_dim_intlist(-1, false, Kind::Float);
        let outside = (&per_pos * (-&keep + 1.0)).max().double_value(&[]);
        let inside = (&per_pos * &keep).max().double_value(&[]);
        assert_eq!(outside, 0.0, "the {name} sequences' loss has a gradient outside them");
        assert!(inside > 0.0, "the {name} sequences' loss trains their own steps");
    }
}

#[test]
fn without_long_term_parallel_is_plain_short_imagination() {
    let _rng = init_locked();
    let run = |pathway: &str| {
        let cfg = config("tiny", &["model.no_long_term=true", &format!("behaviour.pathway=\"{pathway}\"")]);
        tch::manual_seed(3);
        let mut agent = Agent::new(&cfg, Device::Cpu).unwrap();
        let batch = TrainBatch::synthetic(2, 4, 2, 5);
        tch::manual_seed(4);
        let post = tch::no_grad(|| agent.wm.loss(&batch)).post.detach();
        let im = tch::no_grad(|| agent.beh.imagine(&agent.wm, &post));
        tch::manual_seed(5);
        let metrics = (0..2).map(|_| agent.update(&batch)).collect::<Vec<_>>();
        (im, metrics)
    };
    let (series, m_series) = run("series");
    let (parallel, m_parallel) = run("parallel");
    assert!(parallel.sequences.is_none(), "no jumps, no branch rows");
    assert!(parallel.feat.equal(&series.feat) && parallel.action.equal(&series.action) && parallel.g.equal(&series.g));
    assert_eq!(m_parallel, m_series, "the whole update is the series' plain short one");
}

#[test]
fn parallel_agent_updates() {
    let _rng = init_locked();
    let (_, mut agent) = forced_agent();
    let batch = TrainBatch::synthetic(2, 4, 2, 3);
    let m = agent.update(&batch);
    let vals: Vec<f64> = m.named().into_iter().map(|(_, v)| v).collect();
    assert!(vals.iter().all(|v| v.is_finite()), "{m:?}");
    assert!(m.jump_rate > 0.0 && m.jump_rate <= 1.0, "spawn rate {}", m.jump_rate);
    assert_eq!(m.imag_delta_mean, 1.0);
}
