//! How often the jump flag fires under a random policy, per task (the paper's figure on jumping
//! frequency is the reference). Runs the actor's own shaping code; M_t comes from the annotator's
//! virtual exploration (the U-Net's training labels), so no trained network is needed.
//!
//! `LSI_JUMP_STEPS` (default 150) sets the steps per task; `LSI_JUMP_REFERENCE=1` adds the
//! reference rule's columns (twice the time). The docs' table is this test's output with
//! `LSI_JUMP_STEPS=1000 LSI_JUMP_REFERENCE=1 cargo test --release -p actor --test jump_frequency -- --nocapture`.

use actor::affordance::Map;
use actor::shaping::{Frame, MapSource, Shaping};
use annotator::annotate::Annotator;
use annotator::scorer::ScoreInput;
use common::config::{Config, ZoomRule};
use common::shutdown::Shutdown;
use world::scripted::RandomPolicy;
use world::{Env, TaskKind, WorldConfig};

struct Exploration {
    annotator: Annotator,
    task: TaskKind,
}

impl MapSource for Exploration {
    fn map(&mut self, f: &Frame, _stop: &Shutdown) -> anyhow::Result<Option<Map>> {
        let input = ScoreInput { width: f.width, height: f.height, rgb: f.rgb, semantic: f.semantic, task: self.task };
        Ok(Some(Map::new(f.width, f.height, self.annotator.annotate(&input)?)))
    }
}

fn shaping(task: TaskKind, rule: ZoomRule) -> Shaping {
    let mut cfg = Config::default();
    cfg.actor.zoom_rule = rule;
    let source = Exploration { annotator: Annotator::new(&cfg.annotator).expect("annotator"), task };
    let state = std::env::temp_dir().join(format!("lsi-jump-frequency-{}-{task:?}.json", std::process::id()));
    Shaping::new(Some(Box::new(source)), state, &cfg, task.target_class())
}

/// (steps with a long-term tuple under the paper's rule, under the reference's rule, with its j = 1)
fn frequency(task: TaskKind, steps: usize, with_reference: bool) -> (f64, f64, f64) {
    let stop = Shutdown::manual();
    let mut paper = shaping(task, ZoomRule::Paper);
    let mut reference = with_reference.then(|| shaping(task, ZoomRule::Reference));
    let mut env = Env::new(task, WorldConfig::default()).expect("world");
    let mut policy = RandomPolicy::new(7);
    let (mut seed, mut n) = (100u64, [0usize; 3]);
    env.reset(seed);
    for _ in 0..steps {
        let f = &env.obs().frame;
        let frame = Frame { rgb: &f.rgb, semantic: &f.semantic, width: f.width, height: f.height };
        n[0] += paper.step(&frame, &stop).expect("paper").zoomed.is_some() as usize;
        if let Some(reference) = reference.as_mut() {
            let r = reference.step(&frame, &stop).expect("reference");
            n[1] += r.zoomed.is_some() as usize;
            n[2] += r.zoomed.is_some_and(|z| z.jump) as usize;
        }
        if env.step(policy.act(&env)).expect("step").done {
            seed += 1;
            env.reset(seed);
        }
    }
    let frac = |k: usize| k as f64 / steps as f64;
    (frac(n[0]), frac(n[1]), frac(n[2]))
}

#[test]
fn jump_flags_are_neither_never_nor_most_steps() {
    let steps: usize = std::env::var("LSI_JUMP_STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(150);
    let with_reference = std::env::var("LSI_JUMP_REFERENCE").is_ok_and(|v| v == "1");
    println!("| task | steps | long-term tuples (paper rule) | long-term tuples (reference 2σ rule) | jump label j = 1 (reference) |");
    println!("|---|---|---|---|---|");
    for task in TaskKind::ALL {
        let (p, r, j) = frequency(task, steps, with_reference);
        println!("| {task:?} | {steps} | {:.1} % | {:.1} % | {:.1} % |", 100.0 * p, 100.0 * r, 100.0 * j);
        assert!(p > 0.0 && p < 0.5, "{task:?}: the jump flag fires on {:.1} % of random-policy steps", 100.0 * p);
    }
}
