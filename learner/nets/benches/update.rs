//! Updates per second of the full learner step (world model + actor-critic) on one thread.
//!
//! cargo bench -p nets --bench update            (NETS_BENCH_ITERS=n, NETS_BENCH_DEVICE=cuda)
//! Prints a markdown table: preset, batch, deter, seconds per update, updates per second.

use nets::agent::Agent;
use nets::batch::TrainBatch;
use std::time::Instant;
use tch::Device;

fn peak_rss_mib() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn run(preset: &str, b: usize, t: usize, overrides: &[String], iters: usize, device: Device) -> f64 {
    let cfg = common::config::Config::load(Some(preset), None, overrides).unwrap();
    let mut agent = Agent::new(&cfg, device).unwrap();
    // About one long-term pair per 32 steps, as in the reference's zoom rate order of magnitude.
    let batch = TrainBatch::synthetic(b, t, (b * t / 32).max(1), 1).to_device(device);
    agent.update(&batch); // warm-up (allocations, Adam state)
    let start = Instant::now();
    for _ in 0..iters {
        agent.update(&batch);
    }
    start.elapsed().as_secs_f64() / iters as f64
}

fn main() {
    tch::set_num_threads(std::env::var("NETS_BENCH_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(1));
    tch::manual_seed(0);
    let iters: usize = std::env::var("NETS_BENCH_ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let device = if std::env::var("NETS_BENCH_DEVICE").as_deref() == Ok("cuda") { Device::Cuda(0) } else { Device::Cpu };
    let only: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let want = |name: &str| only.as_deref().is_none_or(|o| name.contains(o));
    println!("| case | preset | batch | deter | s/update | updates/s | peak RSS MiB |");
    println!("|---|---|---|---|---|---|---|");
    let row = |case: &str, preset: &str, b: usize, deter: Option<usize>| {
        if !want(case) {
            return;
        }
        let mut o: Vec<String> = deter.map(|d| vec![format!("model.deter={d}")]).unwrap_or_default();
        // NETS_BENCH_SET="model.cnn_depth=16,replay.batch=8": extra config overrides for every row.
        o.extend(std::env::var("NETS_BENCH_SET").unwrap_or_default().split(',').filter(|s| !s.is_empty()).map(str::to_owned));
        let s = run(preset, b, 32, &o, iters, device);
        let d = deter.map_or("preset".to_string(), |d| d.to_string());
        println!("| {case} | {preset} | {b}×32 | {d} | {s:.3} | {:.2} | {:.0} |", 1.0 / s, peak_rss_mib());
    };
    row("tiny", "tiny", 16, None);
    // cpu preset: batch 16 with deter 512 is the preset itself, shared by both sweeps.
    for b in [8, 16, 32] {
        row(&format!("batch{b}"), "cpu", b, None);
    }
    for d in [256, 1024] {
        row(&format!("deter{d}"), "cpu", 16, Some(d));
    }
}
