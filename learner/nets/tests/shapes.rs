mod common_setup;
use common_setup::{config, init};
use nets::agent::{Agent, Policy, PolicyInput};
use nets::batch::TrainBatch;
use nets::dist::BINS;
use nets::rssm::{action_vector, ACTION_DIM};
use tch::{Device, Kind, Tensor};

/// libtorch's generator is global and the tests of one binary run in parallel threads: every test
/// here holds this lock, so the one that reseeds and compares two sampled steps sees no other draws.
static RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn init_locked() -> std::sync::MutexGuard<'static, ()> {
    let guard = RNG.lock().unwrap_or_else(|e| e.into_inner());
    init();
    guard
}

fn check_preset(preset: &str) {
    let cfg = config(preset, &[]);
    let m = &cfg.model;
    let agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let wm = &agent.wm;
    let (b, t, n) = (2i64, 3i64, 2i64);
    let batch = TrainBatch::synthetic(b as usize, t as usize, n as usize, 1);
    let feat_dim = (m.stoch * m.classes + m.deter) as i64;
    assert_eq!(wm.rssm.feat_dim(), feat_dim);
    tch::no_grad(|| {
        let out = wm.loss(&batch);
        assert_eq!(out.loss.size(), Vec::<i64>::new());
        assert_eq!(out.post.deter.size(), vec![b * t, m.deter as i64]);
        assert_eq!(out.post.stoch.size(), vec![b * t, m.stoch as i64, m.classes as i64]);
        let lp = out.long_post.as_ref().unwrap();
        assert_eq!(lp.deter.size(), vec![n, m.deter as i64]);
        assert_eq!(out.delta_pred.as_ref().unwrap().size(), vec![n]);
        let feat = out.post.feat();
        assert_eq!(feat.size(), vec![b * t, feat_dim]);
        let embed = wm.embed(&batch.obs.flatten(0, 1), &batch.map.flatten(0, 1), &batch.reward.flatten(0, 1));
        let cnn = (m.cnn_depth as i64) * 8 * 16;
        let mlp = if m.mlp_enc_layers > 0 { m.mlp_enc_units as i64 } else { 0 };
        assert_eq!(embed.size(), vec![b * t, cnn + mlp]);
        assert_eq!(wm.decoder.forward(&feat).size(), vec![b * t, 4, 64, 64]);
        for h in [&wm.reward, &wm.intrinsic] {
            assert_eq!(h.forward(&feat).size(), vec![b * t, BINS]);
        }
        for h in [&wm.end, wm.jump.as_ref().unwrap()] {
            assert_eq!(h.forward_flag(&feat).size(), vec![b * t]);
        }
        let (d, g) = wm.interval(&feat, &feat).unwrap();
        assert_eq!((d.size(), g.size()), (vec![b * t], vec![b * t]));
        assert_eq!(agent.beh.actor.log_probs(&feat).size(), vec![b * t, 12]);
        assert_eq!(agent.beh.critic.head.forward(&feat).size(), vec![b * t, BINS]);
        // Zero-init heads predict exactly zero before training.
        assert!(wm.twohot.mean(&wm.reward.forward(&feat)).abs().max().double_value(&[]) < 1e-5, "zero-init head");
        assert!(wm.twohot.mean(&agent.beh.critic.head.forward(&feat)).abs().max().double_value(&[]) < 1e-5, "zero-init head");
    });
}

#[test]
fn head_shapes_tiny() {
    let _rng = init_locked();
    check_preset("tiny");
}

#[test]
fn head_shapes_cpu() {
    let _rng = init_locked();
    check_preset("cpu");
}

/// The paper preset (~236M world-model parameters, ~1 GB fp32) is built and run on a 2×3 batch
/// only when NETS_PAPER_SHAPES=1: on the shared 2-core machine its init alone takes tens of
/// seconds. Without it, the parameter count is checked against the digest's figure by arithmetic.
#[test]
fn paper_preset_parameter_count() {
    let _rng = init_locked();
    let cfg = config("paper", &[]);
    let m = &cfg.model;
    let (d, h, sc, u) = (m.deter as i64, m.hidden as i64, (m.stoch * m.classes) as i64, m.units as i64);
    let feat = sc + d;
    let embed = m.cnn_depth as i64 * 8 * 16 + m.mlp_enc_units as i64;
    let gru = (h + d) * 3 * d;
    assert_eq!(gru, 62_914_560, "the digest's GRU size (62.9M)");
    let prior = (sc + ACTION_DIM) * h + d * h + h * sc;
    let post = (d + embed) * h + h * sc;
    let rssm = gru + prior + post;
    assert!((rssm as f64 / 88.1e6 - 1.0).abs() < 0.02, "RSSM {rssm}");
    let head = |inp: i64, out: i64| inp * u + (m.layers as i64 - 1) * u * u + u * out;
    assert!((head(feat, BINS) as f64 / 9.7e6 - 1.0).abs() < 0.02);
    assert!((head(2 * feat, BINS) as f64 / 15.0e6 - 1.0).abs() < 0.02);
    if std::env::var("NETS_PAPER_SHAPES").as_deref() == Ok("1") {
        check_preset("paper");
    }
}

#[test]
fn action_vector_and_policy_weights_round_trip() {
    let _rng = init_locked();
    let a = action_vector(&Tensor::from_slice(&[-1i64, 0, 11, 12]));
    assert_eq!(a.size(), vec![4, ACTION_DIM]);
    let v: Vec<f32> = Vec::try_from(a.flatten(0, -1)).unwrap();
    assert!(v[..13].iter().all(|&x| x == 0.0), "NO_ACTION is the zero vector");
    assert_eq!(v[13], 1.0);
    assert_eq!(v[2 * 13 + 11], 1.0);
    assert_eq!(v[3 * 13 + 12], 1.0, "the jump token");

    let cfg = config("tiny", &[]);
    let mut agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let batch = TrainBatch::synthetic(2, 4, 2, 3);
    agent.update(&batch);
    let blob = agent.policy_weights().unwrap();
    let mut policy = Policy::new(&cfg.model, Device::Cpu);
    policy.load_weights(&blob).unwrap();
    let e = 3usize;
    let obs = vec![100u8; e * 64 * 64 * 3];
    let map = vec![7u8; e * 64 * 64];
    let input = PolicyInput::from_slices(&obs, &map, &[0.0; 3], &[true; 3], &[-1; 3], Device::Cpu).unwrap();
    // Identical weights and seeds give identical greedy actions and latents.
    tch::manual_seed(5);
    let (a1, s1) = agent.policy_step(&input, None, true);
    tch::manual_seed(5);
    let (a2, s2) = policy.step(&input, None, true);
    assert_eq!(a1.size(), vec![e as i64]);
    assert_eq!(a1.kind(), Kind::Int64);
    assert!(a1.equal(&a2));
    assert!(s1.deter.allclose(&s2.deter, 1e-6, 1e-6, false));
    let (a3, _) = policy.step(&input, Some(&s2), false);
    let a3: Vec<i64> = Vec::try_from(a3).unwrap();
    assert!(a3.iter().all(|&x| (0..12).contains(&x)));

    // A checkpoint restores every weight.
    let dir = std::env::temp_dir().join(format!("nets-ckpt-{}", std::process::id()));
    agent.save(&dir).unwrap();
    let mut other = Agent::new(&cfg, Device::Cpu).unwrap();
    other.load(&dir).unwrap();
    std::fs::remove_file(&dir).ok();
    assert_eq!(other.updates, 1);
    for (name, v) in agent.wm_vs.variables() {
        assert!(v.equal(&other.wm_vs.variables()[&name]), "{name} differs after load");
    }
    assert_eq!(blob, other.policy_weights().unwrap());
    // A blob of another size is refused.
    let big = Policy::new(&config("cpu", &[]).model, Device::Cpu);
    assert!(Agent::new(&cfg, Device::Cpu).unwrap().load_policy_weights(&{
        let named: Vec<(String, Tensor)> = big.vs.variables().into_iter().collect();
        nets::weights::to_bytes(named).unwrap()
    }).is_err());
}

#[test]
fn parallel_pathway_builds_and_unknown_pathways_are_refused() {
    let _rng = init_locked();
    let cfg = config("tiny", &["behaviour.pathway=\"parallel\""]);
    let agent = Agent::new(&cfg, Device::Cpu).expect("parallel is a pathway");
    assert!(agent.beh.parallel);
    assert!(!Agent::new(&config("tiny", &[]), Device::Cpu).unwrap().beh.parallel, "series is the default");
    // A config that bypassed validation is still refused with the allowed names.
    let mut bad = config("tiny", &[]);
    bad.behaviour.pathway = "zigzag".into();
    let err = Agent::new(&bad, Device::Cpu).err().expect("unknown pathway is refused");
    assert!(err.to_string().contains("zigzag") && err.to_string().contains("parallel"), "{err}");
}
