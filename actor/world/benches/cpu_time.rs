//! Steps per second on one core from the thread's own CPU time, for a loaded machine where
//! criterion's wall-clock figures swing: the `step/*` loop of `world.rs` (Log task, seed 1,
//! `RandomPolicy::new(1)`, 1,000 steps from reset), best of 3.
//! Run: cargo bench -p world --bench cpu_time

use std::time::{Duration, Instant};
use world::scripted::RandomPolicy;
use world::{Env, TaskKind, WorldConfig};

/// CPU time of this thread (ns resolution: the scheduler's statistics in
/// `/proc/thread-self/schedstat` advance only at ticks, 4 ms here, 2 % of a run); None where the
/// clock is missing.
fn thread_cpu() -> Option<Duration> {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec for the call.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32))
}

/// Seconds per step of one run, and whether it is CPU time (else wall clock).
fn run(cfg: &WorldConfig, steps: u32) -> (f64, bool) {
    let mut env = Env::new(TaskKind::Log, cfg.clone()).expect("valid config");
    let mut policy = RandomPolicy::new(1);
    env.reset(1);
    let (cpu0, wall0) = (thread_cpu(), Instant::now());
    for _ in 0..steps {
        let a = policy.act(&env);
        match env.step(a) {
            Ok(out) if !out.done => {}
            _ => {
                env.reset(1);
            }
        }
    }
    let spent = match (cpu0, thread_cpu()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    (spent.unwrap_or_else(|| wall0.elapsed()).as_secs_f64() / steps as f64, spent.is_some())
}

fn main() {
    // `cargo bench` passes harness flags; `--bench` alone means run everything.
    let filter = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let cases = [("render_64x64", WorldConfig::fast(64), 1000), ("render_160x256_obs_64x64", WorldConfig::default(), 300)];
    for (name, cfg, steps) in cases {
        if filter.as_deref().is_some_and(|f| !name.contains(f)) {
            continue;
        }
        let mut best = f64::INFINITY;
        let mut cpu = true;
        for _ in 0..3 {
            let (s, c) = run(&cfg, steps);
            best = best.min(s);
            cpu &= c;
        }
        let clock = if cpu { "thread CPU time" } else { "wall clock" };
        println!("cpu_time/{name}: {:.1} µs/step, {:.0} steps/s ({clock}, best of 3 × {steps} steps)", best * 1e6, 1.0 / best);
    }
}
