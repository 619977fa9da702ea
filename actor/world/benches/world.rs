//! Steps per second (render + step) at 64×64 and 160×256, and world generation time.
//! Run: cargo bench -p world

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use world::scripted::RandomPolicy;
use world::{Env, TaskKind, WorldConfig};

fn bench_steps(c: &mut Criterion, name: &str, cfg: WorldConfig) {
    let mut env = Env::new(TaskKind::Log, cfg).expect("valid config");
    let mut policy = RandomPolicy::new(1);
    env.reset(1);
    let mut g = c.benchmark_group("step");
    g.throughput(Throughput::Elements(1));
    g.bench_function(name, |b| {
        b.iter(|| {
            let a = policy.act(&env);
            match env.step(a) {
                Ok(out) if out.done => {
                    env.reset(1);
                }
                Ok(_) => {}
                Err(_) => {
                    env.reset(1);
                }
            }
        })
    });
    g.finish();
}

fn steps(c: &mut Criterion) {
    bench_steps(c, "render_64x64", WorldConfig::fast(64));
    bench_steps(c, "render_160x256_obs_64x64", WorldConfig::default());
    bench_steps(c, "physics_only", WorldConfig { render: false, ..Default::default() });
}

fn generation(c: &mut Criterion) {
    let mut seed = 0u64;
    c.bench_function("generate_192x192x48", |b| {
        b.iter(|| {
            seed += 1;
            world::gen::generate(seed, 192, 192, 48)
        })
    });
    let mut env = Env::new(TaskKind::Log, WorldConfig { render: false, ..Default::default() }).expect("valid config");
    c.bench_function("reset_new_seed", |b| {
        b.iter(|| {
            seed += 1;
            env.reset(seed);
        })
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(4));
    targets = steps, generation
}
criterion_main!(benches);
