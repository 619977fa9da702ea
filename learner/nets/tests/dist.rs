mod common_setup;
use common_setup::{init, scalar};
use nets::dist::{onehot_sample_st, symexp, symlog, unimix_logits, TwoHot, BINS};
use nets::world_model::kl_loss;
use tch::{Device, Kind, Tensor};

#[test]
fn symlog_symexp_are_inverse() {
    init();
    let x = Tensor::from_slice(&[-1e4f32, -12.5, -1.0, -1e-3, 0.0, 1e-3, 0.7, 3.0, 250.0, 1e5]);
    let back = symexp(&symlog(&x));
    let rel = ((&back - &x).abs() / (x.abs() + 1e-6)).max();
    assert!(scalar(&rel) < 1e-5, "relative error {}", scalar(&rel));
    // symlog(e−1) = 1 and symlog is odd.
    let e1 = Tensor::from_slice(&[std::f32::consts::E - 1.0, 1.0 - std::f32::consts::E]);
    let s: Vec<f32> = Vec::try_from(symlog(&e1)).unwrap();
    assert!((s[0] - 1.0).abs() < 1e-6 && (s[1] + 1.0).abs() < 1e-6);
}

#[test]
fn two_hot_round_trip_and_loss() {
    init();
    let th = TwoHot::new(Device::Cpu);
    let y = Tensor::from_slice(&[-3000.0f32, -7.3, -1.0, 0.0, 0.25, 1.0, 13.0, 999.0]);
    let enc = th.encode(&y);
    assert_eq!(enc.size(), vec![8, BINS]);
    // Weights are a distribution on at most two adjacent bins.
    let sums: Vec<f32> = Vec::try_from(enc.sum_dim_intlist(-1, false, Kind::Float)).unwrap();
    assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5));
    let nonzero: Vec<i64> = Vec::try_from(enc.gt(0.0).sum_dim_intlist(-1, false, Kind::Int64)).unwrap();
    assert!(nonzero.iter().all(|&n| n == 1 || n == 2), "{nonzero:?}");
    let back = th.decode_probs(&enc);
    let rel = scalar(&((&back - &y).abs() / (y.abs() + 1e-3)).max());
    assert!(rel < 1e-4, "round trip relative error {rel}");
    // The closed-form loss equals cross-entropy against the explicit two-hot target.
    let logits = Tensor::randn([8, BINS], (Kind::Float, Device::Cpu));
    let ce = (enc * logits.log_softmax(-1, Kind::Float)).sum_dim_intlist(-1, false, Kind::Float);
    let diff = scalar(&(th.log_prob(&logits, &y) - ce).abs().max());
    assert!(diff < 1e-5, "log_prob differs from CE by {diff}");
    // Zero logits (zero-init heads) predict exactly 0.
    assert!(scalar(&th.mean(&Tensor::zeros([3, BINS], (Kind::Float, Device::Cpu))).abs().max()) < 1e-5);
}

#[test]
fn unimix_floor_holds() {
    init();
    let classes = 32;
    let logits = Tensor::randn([64, 8, classes], (Kind::Float, Device::Cpu)) * 50.0;
    let probs = unimix_logits(&logits, 0.01).exp();
    let floor = 0.01 / classes as f64;
    let min = scalar(&probs.min());
    assert!(min >= floor * (1.0 - 1e-4), "min prob {min} below floor {floor}");
    let sums = probs.sum_dim_intlist(-1, false, Kind::Float);
    assert!(scalar(&(sums - 1.0).abs().max()) < 1e-5);
    // Straight-through samples are one-hot in value and carry the probabilities' gradient.
    let l = Tensor::randn([16, 4, 8], (Kind::Float, Device::Cpu)).set_requires_grad(true);
    let s = onehot_sample_st(&unimix_logits(&l, 0.01));
    let rowsum = s.sum_dim_intlist(-1, false, Kind::Float);
    assert!(scalar(&(rowsum - 1.0).abs().max()) < 1e-5);
    let ones = (s.detach() - 1.0).abs().lt(1e-5).sum(Kind::Int64).int64_value(&[]);
    assert_eq!(ones, 16 * 4);
    (s * Tensor::randn([16, 4, 8], (Kind::Float, Device::Cpu))).sum(Kind::Float).backward();
    assert!(scalar(&l.grad().abs().sum(Kind::Float)) > 0.0);
}

#[test]
fn kl_free_nats_clip_is_flat_below_threshold() {
    init();
    let (free, dyn_s, rep_s) = (1.0, 0.5, 0.1);
    // Nearly equal distributions: KL well below 1 nat.
    let base = Tensor::randn([4, 8, 8], (Kind::Float, Device::Cpu));
    let post = unimix_logits(&base, 0.01).detach().set_requires_grad(true);
    let prior_raw = (&base + Tensor::randn([4, 8, 8], (Kind::Float, Device::Cpu)) * 0.01).detach().set_requires_grad(true);
    let prior = unimix_logits(&prior_raw, 0.01);
    let (loss, dkl, rkl) = kl_loss(&post, &prior, free, dyn_s, rep_s);
    assert!(scalar(&dkl.max()) < free && scalar(&rkl.max()) < free);
    let expected = free * (dyn_s + rep_s);
    assert!(scalar(&(&loss - expected).abs().max()) < 1e-6, "loss is not the constant");
    loss.sum(Kind::Float).backward();
    assert_eq!(scalar(&post.grad().abs().sum(Kind::Float)), 0.0);
    assert_eq!(scalar(&prior_raw.grad().abs().sum(Kind::Float)), 0.0);
    // Far apart: KL above the threshold and the gradient flows.
    let post2 = unimix_logits(&(Tensor::randn([4, 8, 8], (Kind::Float, Device::Cpu)) * 5.0), 0.01).set_requires_grad(true);
    let prior2 = unimix_logits(&(Tensor::randn([4, 8, 8], (Kind::Float, Device::Cpu)) * 5.0), 0.01).set_requires_grad(true);
    let (loss2, dkl2, _) = kl_loss(&post2, &prior2, free, dyn_s, rep_s);
    assert!(scalar(&dkl2.min()) > free);
    assert!(scalar(&loss2.min()) > expected);
    loss2.sum(Kind::Float).backward();
    assert!(scalar(&post2.grad().abs().sum(Kind::Float)) > 0.0);
    assert!(scalar(&prior2.grad().abs().sum(Kind::Float)) > 0.0);
}

#[test]
fn sample_index_draws_each_class_at_its_probability() {
    init();
    // 200,000 draws from one row each of two distributions; the counts must match p within a
    // few standard deviations (a sampler that favoured small or large p would be far off).
    let rows: i64 = 100_000;
    let p = Tensor::from_slice(&[0.5f32, 0.3, 0.15, 0.05, 0.0]);
    let q = Tensor::from_slice(&[0.0f32, 0.0, 0.0, 0.0, 1.0]);
    let probs = Tensor::cat(&[p.unsqueeze(0).expand([rows, 5], false), q.unsqueeze(0).expand([rows, 5], false)], 0).contiguous();
    let idx = nets::dist::sample_index(&probs);
    assert_eq!(idx.size(), vec![2 * rows, 1]);
    let first = idx.narrow(0, 0, rows).view([-1]);
    let counts: Vec<i64> = Vec::try_from(first.bincount::<Tensor>(None, 5)).unwrap();
    for (c, pc) in counts.iter().zip([0.5f64, 0.3, 0.15, 0.05, 0.0]) {
        let expected = pc * rows as f64;
        let sd = (rows as f64 * pc * (1.0 - pc)).sqrt().max(1.0);
        assert!((*c as f64 - expected).abs() < 5.0 * sd, "class with p = {pc}: {c} draws, expected {expected:.0} ± {sd:.0}");
    }
    let second: Vec<i64> = Vec::try_from(idx.narrow(0, rows, rows).view([-1])).unwrap();
    assert!(second.iter().all(|&i| i == 4), "a one-point distribution must always give its class");
}
