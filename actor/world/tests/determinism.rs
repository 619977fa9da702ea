mod common;

use world::scripted::RandomPolicy;
use world::{gen, Env, TaskKind};

/// Same seed, same 200 actions → identical frames (RGB, semantic, depth) at every step.
#[test]
fn same_seed_same_frames_after_200_actions() {
    for task in [TaskKind::Wool, TaskKind::Log] {
        let mut a = common::env(task, common::small_render());
        let mut b = common::env(task, common::small_render());
        a.reset(42);
        b.reset(42);
        let mut pa = RandomPolicy::new(7);
        let mut pb = RandomPolicy::new(7);
        for step in 0..200 {
            assert_eq!(a.obs().frame, b.obs().frame, "{task:?}: frames differ at step {step}");
            assert_eq!(a.obs().obs, b.obs().obs);
            let (x, y) = (pa.act(&a), pb.act(&b));
            assert_eq!(x, y);
            let (ra, rb) = (a.step(x), b.step(y));
            assert_eq!(ra, rb);
            if ra.map(|r| r.done).unwrap_or(true) {
                a.reset(42);
                b.reset(42);
            }
        }
        assert_eq!(a.obs().frame, b.obs().frame);
        assert_eq!(a.agent(), b.agent());
        assert_eq!(a.sheep(), b.sheep());
    }
}

#[test]
fn generation_is_bit_exact_and_seed_dependent() {
    let w1 = gen::generate(5, 192, 192, 48);
    let w2 = gen::generate(5, 192, 192, 48);
    let w3 = gen::generate(6, 192, 192, 48);
    assert_eq!(w1.world.raw(), w2.world.raw());
    assert_eq!(w1.sheep, w2.sheep);
    assert_ne!(w1.world.raw(), w3.world.raw());
}

/// Resetting to a cached seed gives the same start as a fresh env.
#[test]
fn reset_reuses_cached_world_identically() {
    let mut a: Env = common::env(TaskKind::Sand, common::small_render());
    a.reset(9);
    let first = a.obs().frame.clone();
    for _ in 0..30 {
        let _ = a.step(1);
    }
    a.reset(9);
    assert_eq!(a.obs().frame, first);
    let mut b = common::env(TaskKind::Sand, common::small_render());
    b.reset(9);
    assert_eq!(b.obs().frame, first);
}
