use super::*;
use crate::shutdown::Shutdown;
use crate::tuple::{flags, LabelPatch, Received, ShortTuple, StepKey};
use slots::ArenaInfo;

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
            Received::ShortInSlot(_) | Received::LongInSlot(_) => panic!("no learner announced slots"),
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

#[test]
fn tuples_go_into_announced_slots_with_only_notes_on_the_service() {
    let p = prefix("slots");
    let learner = Services::new("u-learner", &p, 1, &cfg()).unwrap();
    let (short, long) = (SlotPool::create("u-short", 64, 1, 42).unwrap(), SlotPool::create("u-long", 64, 1, 42).unwrap());
    (10..14).for_each(|s| short.give(0, s));
    long.give(0, 5);
    let info = ArenaInfo { pid: std::process::id(), actors: 1, generation: 42, short_fd: short.fd(), long_fd: long.fd(), short_slots: 64, long_slots: 64 };
    let publisher = learner.arena_publisher().unwrap();
    publisher.publish(info).unwrap();
    let mut rx = learner.tuple_receiver().unwrap();
    let actor = Services::new("u-actor", &p, 1, &cfg()).unwrap();
    let mut tx = actor.tuple_sender(0, 7, Shutdown::manual()).unwrap();
    publisher.update_connections();
    for step in 0..3u32 {
        tx.send_with(|t: &mut ShortTuple| {
            t.key = StepKey { episode: 9, actor: 0, step };
            t.obs.fill(step as u8 + 1);
            t.affordance[0] = 77;
            t.reward = step as f32;
        })
        .unwrap();
    }
    let mut l: crate::tuple::LongTuple = bytemuck::Zeroable::zeroed();
    l.obs.fill(200);
    tx.send(&l).unwrap();
    assert_eq!(tx.stats.in_slots, 4);
    let mut notes = Vec::new();
    while notes.len() < 4 {
        rx.drain(10, |h, m| match m.unwrap() {
            Received::ShortInSlot(n) => notes.push((h.kind, *n)),
            Received::LongInSlot(n) => notes.push((h.kind, *n)),
            _ => panic!("a whole tuple, though slots were announced"),
        })
        .unwrap();
    }
    for (i, (kind, n)) in notes.iter().enumerate() {
        let (pool, slot, fill) = if i < 3 { (&short, 10 + i as u32, i as u8 + 1) } else { (&long, 5, 200) };
        assert_eq!((n.generation, n.slot, n.key.step as usize % 3, *kind), (42, slot, i % 3, if i < 3 { 4 } else { 5 }));
        // SAFETY: the test reads slots its own sender wrote before their notes.
        let bytes = unsafe { std::slice::from_raw_parts(pool.slot_ptr(slot), SLOT_BYTES) };
        assert_eq!(crate::tuple::checksum(bytes), n.pixels_crc);
        assert!(bytes[..crate::tuple::OBS_BYTES].iter().all(|&b| b == fill));
    }
    assert_eq!(notes[2].1.scalars.reward, 2.0);
}
