mod common_setup;
use common_setup::{config, init};
use nets::agent::Agent;
use nets::batch::TrainBatch;
use nets::imagination::imagine;
use nets::returns::lambda_return;
use tch::{Device, Kind, Tensor};

fn host(x: &Tensor) -> Vec<f64> {
    Vec::try_from(x.to_kind(Kind::Double).flatten(0, -1)).unwrap()
}

/// Force a head's output bias in place.
fn set_bias(b: &Tensor, f: impl Fn(&mut Tensor)) {
    tch::no_grad(|| f(&mut b.shallow_clone()));
}

#[test]
fn forced_jumps_take_long_steps_and_discount_by_gamma_delta() {
    init();
    let cfg = config("tiny", &["behaviour.jump_prob=1.0"]);
    let agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let wm = &agent.wm;
    set_bias(wm.jump.as_ref().unwrap().out_bias(), |b| { let _ = b.fill_(30.0); });
    set_bias(wm.end.out_bias(), |b| { let _ = b.fill_(-30.0); });
    // Δ head: all mass on the bin of symlog(10) → Δ̂ = ⌊9.6⌋ = 9.
    set_bias(wm.delta.as_ref().unwrap().out_bias(), |b| { let _ = b.get(142).fill_(60.0); });
    let batch = TrainBatch::synthetic(2, 4, 0, 7);
    let out = tch::no_grad(|| wm.loss(&batch));
    let im = tch::no_grad(|| imagine(wm, &agent.beh.actor, &out.post.detach(), agent.beh.settings()));
    let h = (cfg.behaviour.horizon - 1) as i64;
    assert_eq!(im.feat.size()[0], h + 1);
    assert!(host(&im.jump).iter().all(|&j| j == 1.0), "every step jumps when p·(1−e) ≈ 1");
    let deltas = host(&im.delta);
    assert!(deltas.iter().all(|&d| d == 9.0), "Δ̂ = 9 everywhere: {deltas:?}");

    // The returns use γ^Δ: recompute Eq. 8 on the host from the imagined quantities.
    let (ret, value, _) = tch::no_grad(|| agent.beh.targets(&wm.twohot, &im));
    let (gamma, lambda) = (cfg.behaviour.gamma, cfg.behaviour.lambda);
    let m = im.g.size()[1];
    let (g, d, v, e, r) = (host(&im.g), host(&im.delta), host(&value), host(&im.end), host(&ret));
    let at = |x: &[f64], t: i64, j: i64| x[(t * m + j) as usize];
    for j in 0..m {
        let mut next = at(&v, h, j);
        for t in (0..h).rev() {
            let c = 1.0 - at(&e, t + 1, j);
            next = at(&g, t, j) + gamma.powf(at(&d, t, j)) * c * ((1.0 - lambda) * at(&v, t + 1, j) + lambda * next);
            assert!((next - at(&r, t, j)).abs() < 1e-4 * (1.0 + next.abs()), "t={t} j={j}: {next} vs {}", at(&r, t, j));
        }
    }
    // With a nonzero value the jump discount shows: compare against Δ = 1.
    let vals = value.ones_like();
    let short = lambda_return(&im.g, &im.delta.ones_like(), &(1.0 - im.end.narrow(0, 1, h)), &vals, gamma, lambda);
    let long = lambda_return(&im.g, &im.delta, &(1.0 - im.end.narrow(0, 1, h)), &vals, gamma, lambda);
    assert!(host(&(short - long).min())[0] > 0.0, "γ^9 < γ discounts the bootstrap more");
}

#[test]
fn no_long_term_never_jumps() {
    init();
    let cfg = config("tiny", &["model.no_long_term=true", "behaviour.jump_prob=1.0"]);
    let agent = Agent::new(&cfg, Device::Cpu).unwrap();
    assert!(agent.wm.jump.is_none() && agent.wm.delta.is_none() && agent.wm.g.is_none());
    let batch = TrainBatch::synthetic(2, 4, 3, 7);
    let out = tch::no_grad(|| agent.wm.loss(&batch));
    assert!(out.long_post.is_none(), "the long-term branch is dropped");
    let im = tch::no_grad(|| imagine(&agent.wm, &agent.beh.actor, &out.post.detach(), agent.beh.settings()));
    assert!(host(&im.jump).iter().all(|&j| j == 0.0));
    assert!(host(&im.delta).iter().all(|&d| d == 1.0));
    // Short steps: Ĝ is the predicted reward.
    assert!(im.g.allclose(&im.reward, 1e-6, 1e-6, false));
}

#[test]
fn mixed_imagination_jumps_only_where_predicted() {
    init();
    let cfg = config("tiny", &["behaviour.jump_prob=0.7"]);
    let agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let wm = &agent.wm;
    // A jump predictor that fires on roughly half the states: p = σ(x·w) with a random linear read-out.
    set_bias(wm.jump.as_ref().unwrap().out_bias(), |b| { let _ = b.fill_(0.0); });
    set_bias(wm.end.out_bias(), |b| { let _ = b.fill_(-30.0); });
    let batch = TrainBatch::synthetic(4, 8, 0, 3);
    let out = tch::no_grad(|| wm.loss(&batch));
    let im = tch::no_grad(|| imagine(wm, &agent.beh.actor, &out.post.detach(), agent.beh.settings()));
    let feats = im.feat.narrow(0, 0, im.jump.size()[0]);
    let p = tch::no_grad(|| wm.jump.as_ref().unwrap().forward_flag(&feats).sigmoid());
    let (p, j) = (host(&p), host(&im.jump));
    let rate = j.iter().sum::<f64>() / j.len() as f64;
    assert!(j.iter().zip(&p).all(|(j, p)| *j == 0.0 || *p > 0.5), "a jump needs p·(1−e) > 0.5");
    let eligible = p.iter().filter(|&&p| p > 0.5).count() as f64 / p.len() as f64;
    assert!(rate > 0.0 && rate < eligible + 1e-9, "jump rate {rate}, eligible {eligible}");
}
