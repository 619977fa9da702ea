use super::*;
use crate::shutdown::Shutdown;
use crate::tuple::{flags, LabelPatch, Received, ShortTuple, StepKey};

fn cfg() -> TransportConfig {
    crate::config::Config::default().transport
}

fn prefix(test: &str) -> String {
    format!("unit-{test}-{}-{:x}", std::process::id(), std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u32)
}

#[test]
fn tuples_arrive_in_order_and_intact() {
    let p = prefix("tuples");
    let learner = Services::new("u-learner", &p, 1, &cfg()).unwrap();
    let mut rx = learner.tuple_receiver().unwrap();
    let actor = Services::new("u-actor", &p, 1, &cfg()).unwrap();
    let mut tx = actor.tuple_sender(0, 7, Shutdown::manual()).unwrap();
    for step in 0..50u32 {
        tx.send_with(|t: &mut ShortTuple| {
            t.key = StepKey { episode: 9, actor: 0, step };
            t.obs[step as usize] = 1;
            t.flags = if step == 0 { flags::IS_FIRST } else { 0 };
        })
        .unwrap();
    }
    tx.send(&LabelPatch { key: StepKey { episode: 9, actor: 0, step: 3 }, delta: 4.0, ..Default::default() }).unwrap();
    let mut seen = Vec::new();
    while seen.len() < 51 {
        rx.drain(100, |h, m| match m.unwrap() {
            Received::Short(t) => {
                assert_eq!(t.obs[t.key.step as usize], 1);
                seen.push((h.seq, t.key.step as i64));
            }
            Received::Patch(p) => seen.push((h.seq, -(p.delta as i64))),
            Received::Long(_) => panic!("no long tuple was sent"),
        })
        .unwrap();
    }
    let want: Vec<(u64, i64)> = (0..50).map(|s| (s as u64, s as i64)).chain([(50, -4)]).collect();
    assert_eq!(seen, want);
}

#[test]
fn weights_reach_a_late_subscriber_and_only_the_newest() {
    let p = prefix("weights");
    let learner = Services::new("u-learner", &p, 2, &cfg()).unwrap();
    let mut publisher = learner.weights_publisher().unwrap();
    assert_eq!(publisher.publish(&[1u8; 1000]).unwrap(), 1);
    assert_eq!(publisher.publish(&[2u8; 3000]).unwrap(), 2);
    let actor = Services::new("u-actor", &p, 2, &cfg()).unwrap();
    let mut sub = actor.weights_subscriber().unwrap();
    publisher.update_connections();
    let (v, blob) = sub.poll().unwrap().expect("history delivered");
    assert_eq!((v, blob.len(), blob[0]), (2, 3000, 2));
    assert!(sub.poll().unwrap().is_none(), "nothing newer");
    publisher.publish(&[3u8; 10]).unwrap();
    assert_eq!(sub.poll().unwrap().map(|(v, b)| (v, b)), Some((3, vec![3u8; 10])));
}

#[test]
fn affordance_request_response_round_trip() {
    let p = prefix("afford");
    let ann = Services::new("u-annotator", &p, 1, &cfg()).unwrap();
    let port = ann.affordance_service().unwrap();
    let server = port.server_builder().create().unwrap();
    let actor = Services::new("u-actor", &p, 1, &cfg()).unwrap();
    let aport = actor.affordance_service().unwrap();
    let client = aport.client_builder().create().unwrap();
    let req = client.loan_uninit().unwrap();
    let mut req = unsafe { req.assume_init() };
    req.payload_mut().seq = 42;
    req.payload_mut().width = 4;
    let pending = req.send().unwrap();
    let active = loop {
        if let Some(r) = server.receive().unwrap() {
            break r;
        }
    };
    assert_eq!(active.payload().seq, 42);
    let resp = active.loan_uninit().unwrap();
    let mut resp = unsafe { resp.assume_init() };
    resp.payload_mut().seq = 42;
    resp.payload_mut().map[5] = 200;
    resp.send().unwrap();
    let got = loop {
        if let Some(r) = pending.receive().unwrap() {
            break r;
        }
    };
    assert_eq!((got.payload().seq, got.payload().map[5]), (42, 200));
}

#[test]
fn too_little_shared_memory_is_a_clear_error() {
    let mut c = cfg();
    c.subscriber_buffer = 10_000_000;
    let err = Services::new("u-shm", &prefix("shm"), 4, &c).err().expect("refused").to_string();
    assert!(err.contains("too little shared memory in /dev/shm"), "{err}");
}
