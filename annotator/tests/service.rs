//! The map service under load: several client threads with requests in flight get exactly one
//! answer per request, equal to one-at-a-time inference; malformed requests get error answers.

use annotator::serve::{serve, MapEngine, MapRequest, BAD_SIZE, BAD_TASK, NOT_READY, OK};
use annotator::train::{self, Checkpoint};
use annotator::unet::{Model, UNetConfig};
use common::config::Config;
use common::service::{AffordanceRequest, Services, MAX_FRAME_BYTES};
use common::shutdown::Shutdown;
use rand::{Rng, SeedableRng};
use std::collections::HashMap;
use std::time::{Duration, Instant};
use world::TaskKind;

const CLIENTS: usize = 4;
const PER_CLIENT: u64 = 12;
const IN_FLIGHT: usize = 3;
const FW: usize = 96;
const FH: usize = 60;

fn frame(seq: u64) -> Vec<u8> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seq);
    (0..FW * FH * 3).map(|_| rng.random()).collect()
}

fn request(actor: u32, task: u32, w: u32, h: u32, seq: u64) -> AffordanceRequest {
    let mut r = AffordanceRequest { actor, task, width: w, height: h, seq, frame: [0; MAX_FRAME_BYTES] };
    if (w as usize, h as usize) == (FW, FH) {
        r.frame[..FW * FH * 3].copy_from_slice(&frame(seq));
    }
    r
}

/// Sends `reqs` with at most IN_FLIGHT outstanding; returns (seq, error, width, height, map).
fn client(cfg: &Config, name: &str, reqs: Vec<AffordanceRequest>) -> Vec<(u64, u32, u32, u32, Vec<u8>)> {
    let services = Services::new(name, &cfg.service_prefix(), cfg.actor.count, &cfg.transport).unwrap();
    let port = services.affordance_service().unwrap();
    let client = port.client_builder().create().unwrap();
    let mut queue = reqs.into_iter();
    let mut pending = Vec::new();
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(40);
    loop {
        while pending.len() < IN_FLIGHT {
            let Some(r) = queue.next() else { break };
            let seq = r.seq;
            let req = client.loan_uninit().unwrap().write_payload(r);
            pending.push((seq, req.send().unwrap()));
        }
        if pending.is_empty() {
            break;
        }
        pending.retain(|(seq, p)| {
            let mut keep = true;
            while let Some(resp) = p.receive().unwrap() {
                let r = resp.payload();
                assert_eq!(r.seq, *seq, "answer to another request");
                got.push((r.seq, r.error, r.width, r.height, r.map[..(r.width * r.height) as usize].to_vec()));
                keep = false;
            }
            keep
        });
        assert!(Instant::now() < deadline, "requests unanswered: {:?}", pending.iter().map(|p| p.0).collect::<Vec<_>>());
        std::thread::sleep(Duration::from_micros(100));
    }
    got
}

fn big_stack<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> std::thread::JoinHandle<T> {
    std::thread::Builder::new().stack_size(16 << 20).spawn(f).unwrap()
}

#[test]
fn concurrent_clients_get_one_at_a_time_maps_and_errors_for_bad_requests() {
    check_service("plain", &[]);
}

/// The cpu preset's kind of U-Net: the frames reach the detector at the world's render size, in
/// the channels-last order the service keeps them in.
#[test]
fn the_same_holds_with_the_target_detector() {
    let detector = [
        "annotator.unet_explore=true",
        "annotator.train_zoom=0",
        "annotator.unet_detector=4",
        "annotator.unet_detector_gate=true",
        "annotator.unet_detector_context=3",
        "annotator.unet_detector_power=3",
        "annotator.unet_detector_bits=6",
        "world.render_width=96",
        "world.render_height=60",
    ];
    check_service("det", &detector);
}

fn check_service(name: &str, extra: &[&str]) {
    tch::set_num_threads(1);
    let dir = tempfile::tempdir().unwrap();
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u32;
    let prefix = format!("t-ann-{name}-{}-{nanos:x}", std::process::id());
    let mut sets = vec![format!("run.dir={:?}", dir.path().display().to_string()), format!("transport.prefix={prefix:?}"), "actor.count=4".into(), "annotator.serve_max_batch=8".into()];
    sets.extend(extra.iter().map(|s| s.to_string()));
    let cfg = Config::load(Some("tiny"), None, &sets).unwrap();
    // A random-initialised U-Net that knows "log" only: "water" must be NOT_READY.
    tch::manual_seed(5);
    let ucfg = UNetConfig::new(&cfg);
    let model = Model::new(&ucfg, tch::Device::Cpu);
    let ck = Checkpoint { unet: ucfg, tasks: vec!["log".into()], epoch: 1, epochs: 1, losses: vec![0.0] };
    let unet_dir = annotator::dataset::Layout::new(dir.path()).unet_dir();
    train::save(&unet_dir, &model, &ck).unwrap();

    let stop = Shutdown::manual();
    let (tx, rx) = std::sync::mpsc::channel();
    let server = {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        big_stack(move || serve(&cfg, &stop, move || tx.send(()).unwrap()))
    };
    rx.recv_timeout(Duration::from_secs(30)).expect("server up");

    let clients: Vec<_> = (0..CLIENTS)
        .map(|k| {
            let cfg = cfg.clone();
            big_stack(move || {
                let reqs = (0..PER_CLIENT).map(|i| request(k as u32, TaskKind::Log as u32, FW as u32, FH as u32, k as u64 * 1000 + i)).collect();
                client(&cfg, &format!("t-client-{k}"), reqs)
            })
        })
        .collect();
    let bad = {
        let cfg = cfg.clone();
        big_stack(move || {
            let reqs = vec![
                request(9, 99, FW as u32, FH as u32, 1),
                request(9, 0, 0, FH as u32, 2),
                request(9, 0, 300, 200, 3),
                request(9, TaskKind::Water as u32, FW as u32, FH as u32, 4),
            ];
            client(&cfg, "t-client-bad", reqs)
        })
    };
    let answers: Vec<_> = clients.into_iter().flat_map(|c| c.join().unwrap()).collect();
    let bad = bad.join().unwrap();
    stop.request();
    server.join().unwrap().unwrap();

    let errors: HashMap<u64, u32> = bad.iter().map(|a| (a.0, a.1)).collect();
    assert_eq!(errors, HashMap::from([(1, BAD_TASK), (2, BAD_SIZE), (3, BAD_SIZE), (4, NOT_READY)]));

    let mut seen: HashMap<u64, usize> = HashMap::new();
    for a in &answers {
        *seen.entry(a.0).or_default() += 1;
    }
    assert_eq!(seen.len(), CLIENTS * PER_CLIENT as usize);
    assert!(seen.values().all(|&n| n == 1), "a request was answered twice");

    // One-at-a-time inference with the same checkpoint; the batch split over 3 replicas.
    let (model, ck) = train::load_model(&unet_dir, tch::Device::Cpu).unwrap().unwrap();
    let engine = MapEngine::new(model, ck, 1);
    let (model, ck) = train::load_model(&unet_dir, tch::Device::Cpu).unwrap().unwrap();
    let split = MapEngine::new(model, ck, 3);
    let frames: Vec<(u64, Vec<u8>)> = answers.iter().map(|a| (a.0, frame(a.0))).collect();
    fn req(f: &[u8]) -> MapRequest<'_> {
        MapRequest { task: TaskKind::Log, width: FW, height: FH, rgb: f }
    }
    assert!(frames.len() >= 3 * annotator::replicas::MIN_PART, "too few frames to use every replica");
    let batched = split.maps(&frames.iter().map(|(_, f)| req(f)).collect::<Vec<_>>());
    let (mut max_float, mut max_wire, mut differ) = (0f32, 0i32, 0usize);
    for (((seq, f), b), a) in frames.iter().zip(&batched).zip(&answers) {
        let single = &engine.maps(&[req(f)])[0];
        max_float = b.iter().zip(single).map(|(x, y)| (x - y).abs()).fold(max_float, f32::max);
        assert_eq!((a.1, a.2 as usize, a.3 as usize), (OK, FW, FH), "request {seq}");
        for (&wire, &v) in a.4.iter().zip(single) {
            let d = (wire as i32 - (v * 255.0).round() as i32).abs();
            max_wire = max_wire.max(d);
            differ += (d > 0) as usize;
        }
    }
    eprintln!("batched vs single: max |Δ| {max_float:e}; wire vs single: max {max_wire} level(s), {differ} of {} pixels differ", answers.len() * FW * FH);
    assert!(max_float <= 1e-5, "batched inference differs from one-at-a-time by {max_float}");
    // The wire carries u8: a value within 1e-5 of a rounding boundary may round the other way.
    assert!(max_wire <= 1 && differ * 10_000 <= answers.len() * FW * FH, "{differ} pixels differ, by up to {max_wire}");
}
