//! Transport benchmark: short tuples from 1, 2 and 4 sender processes into the learner's replay,
//! iceoryx2 (this project's transport) against a Unix-domain-socket transport of the same bytes, in
//! one run, with the receiving (learner) process's CPU time for each.
//!
//!   cargo bench -p learner --bench transport [-- --tuples 100000]
//!
//! The bench re-executes itself as the sender processes (LSI_BENCH_ROLE=sender), so every figure
//! crosses a real process boundary. `iceoryx2` is the system's path: the senders write pixels into
//! the replay's shared slots and send notes (service::slots); `LSI_BENCH_TRANSPORTS=iceoryx2,
//! iceoryx2-whole,uds` adds whole tuples over iceoryx2, copied into the replay on arrival.

use common::config::TransportConfig;
use common::service::Services;
use common::shutdown::Shutdown;
use common::tuple::{checksum, decode, flags, Received, ShortTuple, StepKey, TupleHeader, TupleKind};
use learner::replay::{Incoming, Replay};
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const EPISODE_LEN: u32 = 500;
const REPLAY_CAPACITY: usize = 20_000;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if std::env::var("LSI_BENCH_ROLE").as_deref() == Ok("sender") {
        return sender(&args);
    }
    let tuples: usize = arg(&args, "--tuples").unwrap_or(100_000);
    println!("| transport | senders | tuples/s | MB/s | learner CPU (% of one core) | learner CPU µs/tuple |");
    println!("|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    let senders: Vec<usize> = std::env::var("LSI_BENCH_SENDERS").ok().map(|v| v.split(',').filter_map(|x| x.parse().ok()).collect()).unwrap_or(vec![1, 2, 4]);
    // LSI_BENCH_TRANSPORTS=iceoryx2 runs one side only, e.g. to profile it.
    let transports: Vec<String> = std::env::var("LSI_BENCH_TRANSPORTS").map(|v| v.split(',').map(str::to_owned).collect()).unwrap_or(vec!["iceoryx2".into(), "uds".into()]);
    for &n in &senders {
        for t in transports.iter().map(String::as_str) {
            let r = run(t, n, tuples);
            println!(
                "| {t} | {n} | {:.0} | {:.0} | {:.0} % | {:.1} |",
                r.rate,
                r.rate * std::mem::size_of::<ShortTuple>() as f64 / 1e6,
                100.0 * r.cpu / r.wall,
                1e6 * r.cpu / r.count as f64
            );
            rows.push((t, n, r));
        }
    }
    for &n in &senders {
        let row = |name: &str| rows.iter().find(|(t, m, _)| *t == name && *m == n).map(|r| &r.2);
        let Some(uds) = row("uds") else { continue };
        for name in ["iceoryx2", "iceoryx2-whole"] {
            let Some(r) = row(name) else { continue };
            println!(
                "{n} sender(s): {name}/uds rate {:.2}×, learner CPU per tuple {:.2}×",
                r.rate / uds.rate,
                (r.cpu / r.count as f64) / (uds.cpu / uds.count as f64)
            );
        }
    }
}

fn arg(args: &[String], name: &str) -> Option<usize> {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok())
}

struct Result {
    count: usize,
    wall: f64,
    cpu: f64,
    rate: f64,
}

fn rusage() -> libc::rusage {
    // SAFETY: getrusage fills a plain struct.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    ru
}

/// Minor page faults of this process so far (first touches of a page in its own page tables).
fn minor_faults() -> i64 {
    rusage().ru_minflt
}

fn cpu_seconds() -> f64 {
    let ru = rusage();
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

fn transport_cfg() -> TransportConfig {
    let env = |k: &str, d: usize| std::env::var(k).ok().and_then(|v| v.parse().ok()).unwrap_or(d);
    TransportConfig {
        prefix: String::new(),
        subscriber_buffer: env("LSI_BENCH_BUFFER", 256),
        verify_checksums: env("LSI_BENCH_VERIFY", 1) == 1,
        shm_dir: "/dev/shm".into(),
        max_weights_mib: 1,
        shared_slots: true,
    }
}

/// A file beside the bench's others, named after the run (`stem`) and `what`.
fn sync_file(stem: &str, what: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("{stem}.{what}"))
}

/// Senders start together, once all of them are set up: a process's start (the binary links
/// libtorch, whose static initialisation takes a few hundred ms of CPU) would otherwise overlap
/// the others' timed sends on 2 cores. Returns when every sender is ready, having said "go".
fn start_together(stem: &str, n: usize) {
    let t0 = Instant::now();
    while (0..n).any(|id| !sync_file(stem, &format!("ready.{id}")).exists()) {
        assert!(t0.elapsed() < Duration::from_secs(60), "senders not ready after 60 s");
        std::thread::sleep(Duration::from_millis(1));
    }
    (0..n).for_each(|id| std::fs::remove_file(sync_file(stem, &format!("ready.{id}"))).unwrap());
    std::fs::write(sync_file(stem, "go"), b"").unwrap();
}

/// The sender's side of [`start_together`].
fn ready_and_wait(stem: &str, id: u32) {
    std::fs::write(sync_file(stem, &format!("ready.{id}")), b"").unwrap();
    while !sync_file(stem, "go").exists() {
        std::thread::sleep(Duration::from_micros(200));
    }
}

fn spawn_senders(transport: &str, n: usize, per: usize, prefix: &str, stem: &str) -> Vec<Child> {
    (0..n)
        .map(|id| {
            // LSI_BENCH_PERF=1 profiles each sender with `perf record` (for finding where it spends).
            let exe = std::env::current_exe().unwrap();
            let mut c = if std::env::var("LSI_BENCH_PERF").is_ok() {
                let mut c = Command::new("perf");
                c.args(["record", "-q", "-F", "5000", "-o", &format!("/tmp/perf.sender.{transport}.{id}")]).arg(&exe);
                c
            } else {
                Command::new(&exe)
            };
            c.env("LSI_BENCH_ROLE", "sender")
                .args(["--transport", transport, "--id", &id.to_string(), "--count", &per.to_string(), "--prefix", prefix, "--n", &n.to_string(), "--sync", stem])
                .spawn()
                .expect("spawn sender")
        })
        .collect()
}

/// Slots of the shared pool with `n` senders: the replay, every ring's grants and some room.
fn pool_slots(n: usize) -> usize {
    REPLAY_CAPACITY + n * common::service::RING + 4096
}

/// Untimed tuples before the timed part: every slot of the pool written once and then the replay
/// filled again, so the timed part is a long-running learner's steady state rather than first
/// touches of pages (a page fault each in the writer's page tables: the senders' 4 per slot).
fn warmup(n: usize) -> usize {
    pool_slots(n) + REPLAY_CAPACITY
}

fn run(transport: &str, n: usize, total: usize) -> Result {
    let warmup = warmup(n);
    let per = (total + warmup) / n;
    let prefix = format!("bench-{}-{transport}-{n}", std::process::id());
    let mut replay = Replay::new(REPLAY_CAPACITY);
    let expected = per * n;
    let mut got = 0usize;
    let mut first: Option<(Instant, f64)> = None;
    let mut timed_from = 0;
    let (mut in_slots, mut in_slots_before) = (0usize, 0usize);
    let mut children;
    match transport {
        "iceoryx2" | "iceoryx2-whole" => {
            let services = Services::new("bench-learner", &prefix, n, &transport_cfg()).unwrap();
            // As the learner does (run.rs): slots granted and announced before the subscriber.
            let arena = (transport == "iceoryx2").then(|| {
                let slots = pool_slots(n);
                replay = Replay::with_shared_slots(REPLAY_CAPACITY, slots, n, 0x5107).unwrap();
                replay.grant();
                let p = services.arena_publisher().unwrap();
                p.publish(replay.arena_info().unwrap()).unwrap();
                p
            });
            let mut rx = services.tuple_receiver().unwrap();
            let mut spins = 0;
            children = spawn_senders(transport, n, per, &prefix, &prefix);
            start_together(&prefix, n);
            let mut last_update = Instant::now();
            while got < expected {
                let k = rx
                    .drain(1024, |h, m| match m {
                        Ok(Received::Short(t)) => replay.insert_short(t).unwrap(),
                        Ok(Received::ShortInSlot(note)) => {
                            replay.insert(Incoming::InSlot { actor: h.actor, note }).unwrap();
                            in_slots += 1;
                        }
                        _ => panic!("bad message from {}", h.actor),
                    })
                    .unwrap();
                replay.grant();
                if let Some(a) = arena.as_ref().filter(|_| last_update.elapsed() > Duration::from_millis(10)) {
                    a.update_connections();
                    last_update = Instant::now();
                }
                got += k;
                if got >= warmup && first.is_none() {
                    first = Some((Instant::now(), cpu_seconds()));
                    timed_from = got;
                    in_slots_before = in_slots;
                }
                // The learner's own idle strategy, so CPU time is what the learner really spends.
                common::service::idle(&mut spins, k);
            }
        }
        _ => {
            let path = std::env::temp_dir().join(format!("{prefix}.sock"));
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path).unwrap();
            children = spawn_senders(transport, n, per, &path.display().to_string(), &prefix);
            let mut conns: Vec<Conn> = (0..n).map(|_| Conn::new(listener.accept().unwrap().0)).collect();
            start_together(&prefix, n);
            let mut fds: Vec<libc::pollfd> = conns.iter().map(|c| libc::pollfd { fd: c.fd(), events: libc::POLLIN, revents: 0 }).collect();
            while got < expected {
                // SAFETY: fds is a valid array of pollfd.
                unsafe { libc::poll(fds.as_mut_ptr(), fds.len() as _, 100) };
                for (i, c) in conns.iter_mut().enumerate() {
                    if fds[i].revents & (libc::POLLIN | libc::POLLHUP) == 0 {
                        continue;
                    }
                    got += c.read_ready(&mut replay);
                    if first.is_none() && got >= warmup {
                        first = Some((Instant::now(), cpu_seconds()));
                        timed_from = got;
                    }
                }
            }
            let _ = std::fs::remove_file(&path);
        }
    }
    let (t0, c0) = first.unwrap();
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - c0;
    for c in &mut children {
        c.wait().unwrap();
    }
    let _ = std::fs::remove_file(sync_file(&prefix, "go"));
    assert_eq!(got, expected);
    let count = got - timed_from;
    // A sender that starts late sends whole tuples until the announcement reaches it.
    let slotted = in_slots - in_slots_before;
    if transport == "iceoryx2" && slotted < count {
        println!("({transport}, {n} senders: {slotted} of {count} timed tuples came in slots)");
    }
    Result { count, wall, cpu, rate: count as f64 / wall }
}

/// One socket connection. Messages are read one at a time into an 8-aligned buffer, decoded in
/// place and copied once into the replay: the same single copy the iceoryx2 path makes, plus the
/// kernel's copy through the socket.
struct Conn {
    s: UnixStream,
    buf: Vec<u64>,
    filled: usize,
}

const HDR: usize = std::mem::size_of::<TupleHeader>();
const BODY: usize = std::mem::size_of::<ShortTuple>();

impl Conn {
    fn new(s: UnixStream) -> Self {
        s.set_nonblocking(true).unwrap();
        Self { s, buf: vec![0; (HDR + BODY) / 8], filled: 0 }
    }
    fn fd(&self) -> i32 {
        use std::os::fd::AsRawFd;
        self.s.as_raw_fd()
    }
    fn read_ready(&mut self, replay: &mut Replay) -> usize {
        let mut done = 0;
        loop {
            let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut self.buf);
            match self.s.read(&mut bytes[self.filled..]) {
                Ok(0) => return done,
                Ok(k) => self.filled += k,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return done,
                Err(e) => panic!("{e}"),
            }
            if self.filled == HDR + BODY {
                let bytes: &[u8] = bytemuck::cast_slice(&self.buf);
                let mut h = TupleHeader::default();
                // SAFETY: TupleHeader is repr(C) plain data; these bytes came from one.
                unsafe { std::ptr::copy_nonoverlapping(bytes.as_ptr(), &mut h as *mut _ as *mut u8, HDR) };
                match decode(&h, &bytes[HDR..], true) {
                    Ok(Received::Short(t)) => replay.insert_short(t).unwrap(),
                    _ => panic!("bad message"),
                }
                self.filled = 0;
                done += 1;
            }
        }
    }
}

fn sender(args: &[String]) {
    let s = |name: &str| args.iter().position(|a| a == name).map(|i| args[i + 1].clone()).unwrap();
    let id: u32 = s("--id").parse().unwrap();
    let count: usize = s("--count").parse().unwrap();
    let n: usize = s("--n").parse().unwrap();
    let mut t: ShortTuple = bytemuck::Zeroable::zeroed();
    for (i, b) in t.obs.iter_mut().enumerate() {
        *b = (i as u32).wrapping_mul(2654435761).wrapping_add(id) as u8;
    }
    let episode = 0xbe7c_0000_0000 | u64::from(id);
    let next = |t: &mut ShortTuple, i: usize| {
        let step = (i as u32) % EPISODE_LEN;
        t.key = StepKey { episode: episode + (i as u64 / EPISODE_LEN as u64) * 16, actor: id, step };
        t.flags = if step == 0 { flags::IS_FIRST } else { 0 } | if step == EPISODE_LEN - 1 { flags::IS_LAST } else { 0 };
        t.obs[0] = i as u8;
    };
    if s("--transport").starts_with("iceoryx2") {
        let services = Services::new(&format!("bench-actor-{id}"), &s("--prefix"), n, &transport_cfg()).unwrap();
        let mut tx = services.tuple_sender(id, 1, Shutdown::manual()).unwrap();
        ready_and_wait(&s("--sync"), id);
        let t0 = Instant::now();
        // About where the learner's timed part begins: its warm-up shared by the senders.
        let timed_from = warmup(n) / n;
        let mut before = 0;
        for i in 0..count {
            if i == timed_from {
                before = minor_faults();
            }
            next(&mut t, i);
            tx.send(&t).unwrap();
        }
        if std::env::var("LSI_BENCH_DEBUG").is_ok() {
            let timed = minor_faults() - before;
            eprintln!("sender {id}: {:.1} µs/tuple, {} retries, {before} minor page faults before the timed part, {timed} in it", t0.elapsed().as_secs_f64() * 1e6 / count as f64, tx.stats.retries);
        }
    } else {
        let mut sock = UnixStream::connect(s("--prefix")).unwrap();
        ready_and_wait(&s("--sync"), id);
        let mut msg = vec![0u8; HDR + BODY];
        for i in 0..count {
            next(&mut t, i);
            let body = bytemuck::bytes_of(&t);
            let h = TupleHeader { kind: TupleKind::Short as u32, actor: id, seq: i as u64, incarnation: 1, checksum: checksum(body), body_len: BODY as u32 };
            // SAFETY: TupleHeader is repr(C) plain data.
            let hb = unsafe { std::slice::from_raw_parts(&h as *const _ as *const u8, HDR) };
            msg[..HDR].copy_from_slice(hb);
            msg[HDR..].copy_from_slice(body);
            sock.write_all(&msg).unwrap();
        }
    }
    std::thread::sleep(Duration::from_millis(50));
}
