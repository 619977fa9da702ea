//! `cargo bench -p annotator` (harness = false): annotation time per frame with the semantic
//! scorer (and with the torchscript one on the tests' fixture), U-Net maps/s batched vs batch 1
//! (cpu preset), service round-trip latency p50/p99.
//! U-Net figures for each libtorch thread count in ANN_THREADS (default "1,2"), then with one
//! thread × ANN_WORKERS replicas (default 2). The service runs with the config's threads and
//! workers. Round trips with 1 and 4 client threads (each an actor: one request in flight).
//! ANN_SET holds extra config settings, whitespace-separated, to compare U-Net variants:
//! `ANN_SET="annotator.unet_patch=2 annotator.unet_depths=[2,2,2,2]" cargo bench -p annotator`.
//! ANN_PARTS picks the parts to run, comma-separated (default all): annotate, unet, service.

use annotator::annotate::Annotator;
use annotator::collect::collect_part;
use annotator::dataset::{Layout, Split};
use annotator::explore::Geometry;
use annotator::serve::{serve, MapEngine, MapRequest};
use annotator::train::{self, Checkpoint};
use annotator::unet::{Model, UNetConfig};
use common::config::{AnnotatorConfig, Config};
use common::service::{AffordanceRequest, Services, MAX_FRAME_BYTES};
use common::shutdown::Shutdown;
use std::time::{Duration, Instant};
use world::TaskKind;

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p) as usize]
}

fn main() {
    let threads: Vec<i32> = std::env::var("ANN_THREADS").unwrap_or_else(|_| "1,2".into()).split(',').filter_map(|s| s.trim().parse().ok()).collect();
    tch::set_num_threads(threads[0]);
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("bench-ann-{}", std::process::id());
    let mut sets = vec![format!("run.dir={:?}", dir.path().display().to_string()), format!("transport.prefix={prefix:?}")];
    let extra = std::env::var("ANN_SET").unwrap_or_default();
    sets.extend(extra.split_whitespace().map(String::from));
    let cfg = match Config::load(Some("cpu"), None, &sets) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("bad ANN_SET {extra:?}: {e}");
            std::process::exit(2);
        }
    };
    println!("libtorch threads: {threads:?}; frames {}×{}; settings {extra:?}", cfg.world.render_width, cfg.world.render_height);
    let parts = std::env::var("ANN_PARTS").unwrap_or_else(|_| "annotate,unet,service".into());
    let part = |name: &str| parts.split(',').any(|p| p.trim() == name);

    // 1. Annotation, semantic scorer, at render resolution.
    let samples = collect_part(&cfg, TaskKind::Log, Split::Train, 0, 40, || {}).unwrap();
    // The defaults (15 % and 7.5 % levels), the paper's single 9×9 level, and the two levels
    // coarse to fine, in one run; with the semantic scorer, then with the torchscript one on the
    // tests' fixture (a model of a few KB: what is timed is cropping and resizing the clips,
    // which a real video-text model adds its forward passes to).
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/green_scorer.pt");
    let torchscript = AnnotatorConfig { scorer: "torchscript".into(), torchscript_path: fixture.into(), ..cfg.annotator.clone() };
    let scorers = if part("annotate") { vec![("semantic", &cfg.annotator, 200), ("torchscript fixture", &torchscript, 3)] } else { vec![] };
    for (scorer, base, frames) in scorers {
        let paper = base.paper_geometry();
        let refined = AnnotatorConfig { fine_top_k: 4, ..base.clone() };
        for (name, acfg) in [("default levels", base), ("paper 9×9", &paper), ("default levels, fine_top_k 4", &refined)] {
            let windows = Geometry::new(cfg.world.render_width, cfg.world.render_height, acfg).windows.len();
            let mut ann = Annotator::new(acfg).unwrap();
            let t = Instant::now();
            for s in samples.iter().cycle().take(frames) {
                std::hint::black_box(ann.annotate_sample(TaskKind::Log, s).unwrap());
            }
            let ms = t.elapsed().as_secs_f64() * 1e3 / frames as f64;
            let clips = ann.clips_scored() as f64 / frames as f64;
            println!("annotate ({scorer} scorer, {name}: {windows} windows × {} zoom frames, {clips:.1} clips scored a frame): {ms:.2} ms/frame", acfg.zoom_frames);
        }
    }

    // 2. U-Net maps/s from 256×160 frames (resize in, forward, resize out).
    tch::manual_seed(0);
    let ucfg = UNetConfig::new(&cfg);
    let model = Model::new(&ucfg, tch::Device::Cpu);
    let ck = Checkpoint { unet: ucfg, tasks: vec!["log".into()], epoch: 1, epochs: 1, losses: vec![] };
    let unet_dir = Layout::new(dir.path()).unet_dir();
    train::save(&unet_dir, &model, &ck).unwrap();
    let (w, h) = (cfg.world.render_width, cfg.world.render_height);
    // (libtorch threads, replicas): libtorch's own threads, then whole passes on threads of their own.
    let workers: usize = std::env::var("ANN_WORKERS").ok().and_then(|s| s.parse().ok()).unwrap_or(2);
    let mut cases: Vec<(i32, usize)> = threads.iter().map(|&t| (t, 1)).collect();
    if workers > 1 {
        cases.push((1, workers));
    }
    if !part("unet") {
        cases.clear();
    }
    let mut model = Some(model);
    for (t, k) in cases {
        tch::set_num_threads(t);
        let (m, ck) = match model.take() {
            Some(m) => (m, ck.clone()),
            None => train::load_model(&unet_dir, tch::Device::Cpu).unwrap().unwrap(),
        };
        let engine = MapEngine::new(m, ck, k);
        for batch in [1usize, 8, 32, 64] {
            let reqs: Vec<MapRequest> =
                samples.iter().cycle().take(batch).map(|s| MapRequest { task: TaskKind::Log, width: w, height: h, rgb: &s.rgb }).collect();
            engine.maps(&reqs);
            let t0 = Instant::now();
            let mut n = 0;
            while t0.elapsed() < Duration::from_secs(3) {
                std::hint::black_box(engine.maps(&reqs));
                n += batch;
            }
            println!("U-Net cpu preset, {t} thread(s) × {k} worker(s), batch {batch:>2}: {:.0} maps/s", n as f64 / t0.elapsed().as_secs_f64());
        }
    }

    // 3. Service round trip, 1 and 4 clients, one request in flight each.
    // The service as users get it: the config's threads (1) and workers.
    if !part("service") {
        return;
    }
    tch::set_num_threads(cfg.annotator.torch_threads as i32);
    let stop = Shutdown::manual();
    let (tx, rx) = std::sync::mpsc::channel();
    let server = {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        std::thread::Builder::new().stack_size(16 << 20).spawn(move || serve(&cfg, &stop, move || tx.send(()).unwrap())).unwrap()
    };
    rx.recv().unwrap();
    for clients in [1usize, 4] {
        let handles: Vec<_> = (0..clients)
            .map(|c| {
                let (cfg, rgb) = (cfg.clone(), samples[c].rgb.clone());
                std::thread::Builder::new().stack_size(16 << 20).spawn(move || round_trips(&cfg, c, &rgb, w, h)).unwrap()
            })
            .collect();
        let t0 = Instant::now();
        let mut rtt: Vec<f64> = handles.into_iter().flat_map(|h| h.join().unwrap()).collect();
        let secs = t0.elapsed().as_secs_f64();
        println!(
            "service round trip, {clients} client(s) (256×160 frame in, map out, batch wait {} µs, {} thread(s) × {} worker(s)): p50 {:.2} ms, p99 {:.2} ms, {:.0} maps/s",
            cfg.annotator.serve_max_wait_us,
            cfg.annotator.torch_threads,
            cfg.annotator.serve_workers,
            pct(&mut rtt, 0.5),
            pct(&mut rtt, 0.99),
            (rtt.len() + 20 * clients) as f64 / secs
        );
    }
    stop.request();
    server.join().unwrap().unwrap();
}

/// 300 requests one after the other from one client; the round trips after the first 20, in ms.
fn round_trips(cfg: &Config, c: usize, rgb: &[u8], w: usize, h: usize) -> Vec<f64> {
    let services = Services::new(&format!("bench-client-{c}"), &cfg.service_prefix(), cfg.actor.count, &cfg.transport).unwrap();
    let port = services.affordance_service().unwrap();
    let client = port.client_builder().create().unwrap();
    let mut req = AffordanceRequest { actor: c as u32, task: 0, width: w as u32, height: h as u32, seq: 0, frame: [0; MAX_FRAME_BYTES] };
    req.frame[..rgb.len()].copy_from_slice(rgb);
    let mut rtt = Vec::new();
    for seq in 0..300u64 {
        req.seq = seq;
        let t = Instant::now();
        let r = client.loan_uninit().unwrap().write_payload(AffordanceRequest { ..req });
        let pending = r.send().unwrap();
        loop {
            if let Some(resp) = pending.receive().unwrap() {
                assert_eq!(resp.payload().seq, seq);
                break;
            }
            // Yield, not spin: four clients and the server share two cores.
            std::thread::sleep(Duration::from_micros(20));
        }
        if seq >= 20 {
            rtt.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    rtt
}
