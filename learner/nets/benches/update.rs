//! Updates per second of the full learner step (world model + actor-critic) on one thread.
//!
//! cargo bench -p nets --bench update [CASE[,CASE..]]   (cases: tiny cpu dreamer batch/2 batch*2 deter/2 deter*2)
//! NETS_BENCH_ITERS=n (timed updates, default 3), NETS_BENCH_THREADS=n (default 1),
//! NETS_BENCH_DEVICE=cuda, NETS_BENCH_SET="model.units=256,replay.seq_len=16" (overrides, all rows).
//! Prints a markdown table: preset, batch, deter, median wall and mean CPU seconds per update,
//! updates per second, peak RSS (the process high-water mark, so cumulative down the table).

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

/// User + system CPU seconds of this process so far (from /proc, in clock ticks of 10 ms): on a
/// shared machine the CPU time of a one-thread run is far steadier than its wall time.
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // The fields after the ")" that closes the command name; utime and stime are the 12th and 13th.
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest.split_whitespace().skip(11).take(2).filter_map(|v| v.parse().ok()).collect();
    if f.len() == 2 { (f[0] + f[1]) / 100.0 } else { f64::NAN }
}

/// Median wall seconds and mean CPU seconds per update.
fn run(preset: &str, b: usize, t: usize, overrides: &[String], iters: usize, device: Device) -> (f64, f64) {
    let cfg = common::config::Config::load(Some(preset), None, overrides).unwrap();
    let mut agent = Agent::new(&cfg, device).unwrap();
    // About one long-term pair per 32 steps, as in the reference's zoom rate order of magnitude.
    let batch = TrainBatch::synthetic(b, t, (b * t / 32).max(1), 1).to_device(device);
    agent.update(&batch); // warm-up (allocations, Adam state)
    let cpu0 = cpu_seconds();
    let mut wall: Vec<f64> = (0..iters)
        .map(|_| {
            let start = Instant::now();
            agent.update(&batch);
            start.elapsed().as_secs_f64()
        })
        .collect();
    let cpu = (cpu_seconds() - cpu0) / iters as f64;
    wall.sort_by(f64::total_cmp);
    (wall[wall.len() / 2], cpu)
}

fn main() {
    if std::env::var_os("NETS_BENCH_PLAIN_MALLOC").is_none() {
        nets::alloc::tune_for_training();
    }
    tch::set_num_threads(std::env::var("NETS_BENCH_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(1));
    tch::manual_seed(0);
    let iters: usize = std::env::var("NETS_BENCH_ITERS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let device = if std::env::var("NETS_BENCH_DEVICE").as_deref() == Ok("cuda") { Device::Cuda(0) } else { Device::Cpu };
    let only: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let want = |name: &str| only.as_deref().is_none_or(|o| o.split(',').any(|n| n == name));
    // NETS_BENCH_SET="model.cnn_depth=16,replay.batch=8": extra config overrides for every row.
    let extra: Vec<String> = std::env::var("NETS_BENCH_SET").unwrap_or_default().split(',').filter(|s| !s.is_empty()).map(str::to_owned).collect();
    println!("| case | preset | batch | deter | s/update | updates/s | CPU s/update | peak RSS MiB |");
    println!("|---|---|---|---|---|---|---|---|");
    // Each row: the preset's own batch × seq_len and sizes (after NETS_BENCH_SET), then the row's
    // own overrides: batch and deter at half and twice the preset's, and the pure-DreamerV3
    // ablation (no long-term branch, no intrinsic reward) that the PyTorch reference computes.
    let row = |case: &str, preset: &str, batch_mul: f64, deter_mul: f64, own: &[&str]| {
        if !want(case) {
            return;
        }
        let mut o = extra.clone();
        o.extend(own.iter().map(|s| s.to_string()));
        let base = common::config::Config::load(Some(preset), None, &o).unwrap();
        let b = ((base.replay.batch as f64 * batch_mul).round() as usize).max(1);
        let deter = ((base.model.deter as f64 * deter_mul).round() as usize).max(1);
        o.push(format!("model.deter={deter}"));
        let t = base.replay.seq_len;
        let (s, cpu) = run(preset, b, t, &o, iters, device);
        println!("| {case} | {preset} | {b}×{t} | {deter} | {s:.3} | {:.2} | {cpu:.2} | {:.0} |", 1.0 / s, peak_rss_mib());
    };
    row("tiny", "tiny", 1.0, 1.0, &[]);
    row("cpu", "cpu", 1.0, 1.0, &[]);
    row("dreamer", "cpu", 1.0, 1.0, &["model.no_long_term=true", "behaviour.no_intrinsic=true"]);
    row("batch/2", "cpu", 0.5, 1.0, &[]);
    row("batch*2", "cpu", 2.0, 1.0, &[]);
    row("deter/2", "cpu", 1.0, 0.5, &[]);
    row("deter*2", "cpu", 1.0, 2.0, &[]);
}
