mod common_setup;
use common_setup::init;
use nets::behaviour::actor_loss;
use nets::dist::{categorical_entropy, unimix_logits};
use nets::returns::{lambda_return, trajectory_weights};
use tch::{Device, Kind, Tensor};

fn t(v: &[f32], shape: &[i64]) -> Tensor {
    Tensor::from_slice(v).reshape(shape)
}
fn host(x: &Tensor) -> Vec<f32> {
    Vec::try_from(x.flatten(0, -1)).unwrap()
}

#[test]
fn lambda_return_with_jumps_matches_hand_worked_values() {
    init();
    // H = 3 transitions; the middle one is a jump of Δ̂ = 3.
    let g = t(&[1.0, 2.0, 0.5], &[3, 1]);
    let delta = t(&[1.0, 3.0, 1.0], &[3, 1]);
    let cont = t(&[1.0, 1.0, 0.5], &[3, 1]);
    let value = t(&[0.0, 1.0, 2.0, 3.0], &[4, 1]);
    let r = host(&lambda_return(&g, &delta, &cont, &value, 0.9, 0.5));
    // R3 = 3
    // R2 = 0.5 + 0.9·0.5·(0.5·3 + 0.5·3)            = 1.85
    // R1 = 2 + 0.9³·1·(0.5·2 + 0.5·1.85)             = 3.403325
    // R0 = 1 + 0.9·1·(0.5·1 + 0.5·3.403325)          = 2.98149625
    let want = [2.981_496_25f32, 3.403_325, 1.85];
    for (a, b) in r.iter().zip(want) {
        assert!((a - b).abs() < 1e-5, "{r:?} vs {want:?}");
    }
    // The same sequence with Δ = 1 everywhere gives a different (larger-discount) value.
    let r1 = host(&lambda_return(&g, &Tensor::ones([3, 1], (Kind::Float, Device::Cpu)), &cont, &value, 0.9, 0.5));
    assert!((r1[1] - r[1]).abs() > 0.1);
}

/// DreamerV3's λ-return written independently (dreamerv3-torch `lambda_return`): inputs =
/// r + pcont·v_next·(1−λ); last = bootstrap; last = inputs_t + pcont_t·λ·last, with pcont = γ·c.
fn dreamer_return(r: &[f64], v_next: &[f64], pcont: &[f64], bootstrap: f64, lambda: f64) -> Vec<f64> {
    let h = r.len();
    let mut out = vec![0.0; h];
    let mut last = bootstrap;
    for k in (0..h).rev() {
        let inputs = r[k] + pcont[k] * v_next[k] * (1.0 - lambda);
        last = inputs + pcont[k] * lambda * last;
        out[k] = last;
    }
    out
}

#[test]
fn short_only_return_equals_dreamerv3() {
    init();
    let (h, m, gamma, lambda) = (14i64, 5i64, 0.997, 0.95);
    let r = Tensor::randn([h, m], (Kind::Float, Device::Cpu));
    let v = Tensor::randn([h + 1, m], (Kind::Float, Device::Cpu)) * 3.0;
    let c = Tensor::rand([h, m], (Kind::Float, Device::Cpu));
    let ours = lambda_return(&r, &Tensor::ones([h, m], (Kind::Float, Device::Cpu)), &c, &v, gamma, lambda);
    for j in 0..m {
        let col = |x: &Tensor| -> Vec<f64> { host(&x.select(1, j)).into_iter().map(f64::from).collect() };
        let (rr, vv, cc) = (col(&r), col(&v), col(&c));
        let pcont: Vec<f64> = cc.iter().map(|c| gamma * c).collect();
        let want = dreamer_return(&rr, &vv[1..], &pcont, vv[h as usize], lambda);
        let got = col(&ours);
        for (a, b) in got.iter().zip(&want) {
            assert!((a - b).abs() < 1e-4 * (1.0 + b.abs()), "{got:?} vs {want:?}");
        }
    }
}

#[test]
fn weights_are_cumulative_discounted_continuation() {
    init();
    let end = t(&[0.0, 0.5, 0.0, 1.0], &[4, 1]);
    let w = host(&trajectory_weights(&end, 0.9));
    let want = [1.0, 0.9, 0.9 * 0.9 * 0.5, 0.9 * 0.9 * 0.5 * 0.9];
    for (a, b) in w.iter().zip(want) {
        assert!((a - b).abs() < 1e-6, "{w:?}");
    }
}

#[test]
fn actor_loss_ignores_jump_steps_except_entropy() {
    init();
    let (h, m, a) = (4i64, 3i64, 12i64);
    let raw = Tensor::randn([h, m, a], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    let action = Tensor::randint(a, [h, m], (Kind::Int64, Device::Cpu));
    let adv = Tensor::randn([h, m], (Kind::Float, Device::Cpu)) * 5.0;
    let weight = Tensor::rand([h, m], (Kind::Float, Device::Cpu)) + 0.5;
    // Jumps at (1, 0), (2, 2) and all of t = 3.
    let jump = Tensor::zeros([h, m], (Kind::Float, Device::Cpu));
    let _ = jump.get(1).get(0).fill_(1.0);
    let _ = jump.get(2).get(2).fill_(1.0);
    let _ = jump.get(3).fill_(1.0);
    let eta = 3e-4;
    let lp = unimix_logits(&raw, 0.01);
    let (loss, _) = actor_loss(&lp, &action, &adv, &jump, &weight, eta);
    let g_full = Tensor::run_backward(&[&loss], &[&raw], false, false).remove(0);
    // The entropy-only gradient, written out directly.
    let ent_loss = -(categorical_entropy(&unimix_logits(&raw, 0.01)) * eta).mean(Kind::Float);
    let g_ent = Tensor::run_backward(&[&ent_loss], &[&raw], false, false).remove(0);
    let is_jump = jump.to_kind(Kind::Bool).unsqueeze(-1).expand([h, m, a], false);
    let diff_jump = (&g_full - &g_ent).abs().masked_select(&is_jump).max().double_value(&[]);
    let diff_short = (&g_full - &g_ent).abs().masked_select(&is_jump.logical_not()).max().double_value(&[]);
    assert!(diff_jump < 1e-9, "jump steps got policy-gradient {diff_jump}");
    assert!(diff_short > 1e-4, "short steps got no policy gradient ({diff_short})");
    // And the advantage of jump steps does not change the loss at all.
    let adv2 = &adv + &jump * 1000.0;
    let lp = unimix_logits(&raw, 0.01);
    let l1 = actor_loss(&lp, &action, &adv, &jump, &weight, eta).0.double_value(&[]);
    let l2 = actor_loss(&lp, &action, &adv2, &jump, &weight, eta).0.double_value(&[]);
    assert!((l1 - l2).abs() < 1e-9);
}
