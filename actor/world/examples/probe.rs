//! Temporary probe: frame hashes (bit-identity check) and CPU time of the bench loop.
use world::scripted::RandomPolicy;
use world::{Env, TaskKind, WorldConfig, TASKS};

fn cpu_ns() -> u64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").unwrap();
    s.split_whitespace().next().unwrap().parse().unwrap()
}

fn fnv_raw(h: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x100000001b3);
    }
}

thread_local!(static DUMP: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) });

fn fnv(h: &mut u64, bytes: &[u8]) {
    if std::env::var_os("DUMP").is_some() {
        DUMP.with(|d| d.borrow_mut().extend_from_slice(bytes));
    }
    for &b in bytes {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x100000001b3);
    }
}

fn hash_frame(h: &mut u64, env: &Env) {
    let f = &env.obs().frame;
    fnv(h, &f.rgb);
    fnv(h, &f.semantic);
    for d in &f.depth {
        fnv(h, &d.to_bits().to_le_bytes());
    }
    fnv(h, &env.obs().obs);
}

fn configs() -> Vec<(&'static str, WorldConfig)> {
    vec![
        ("64", WorldConfig::fast(64)),
        ("160x256", WorldConfig::default()),
        ("96x60", WorldConfig { render_width: 96, render_height: 60, obs_width: 96, obs_height: 60, ..Default::default() }),
    ]
}

fn main() {
    let mode = std::env::args().nth(1).unwrap_or_default();
    if mode == "hash" {
        for (name, cfg) in configs() {
            let mut total = 0xcbf29ce484222325u64;
            for t in TASKS.iter() {
                let mut h = 0xcbf29ce484222325u64;
                let mut dh = 0xcbf29ce484222325u64;
                let mut env = Env::new(t.kind, cfg.clone()).unwrap();
                for seed in 0..3u64 {
                    env.reset(seed);
                    let mut p = RandomPolicy::new(seed);
                    for _ in 0..150 {
                        hash_frame(&mut h, &env);
                        fnv_raw(&mut dh, format!("{:?}{:?}{:?}", env.agent(), env.inventory(), env.sheep()).as_bytes());
                        match env.step(p.act(&env)) {
                            Ok(o) if !o.done => {}
                            _ => {
                                env.reset(seed);
                            }
                        }
                    }
                    // Free cameras over the world, all directions.
                    for k in 0..40 {
                        let x = 20.0 + (k * 37 % 150) as f32 + 0.3;
                        let z = 20.0 + (k * 53 % 150) as f32 + 0.7;
                        let y = [18.5f32, 25.0, 33.3, 10.2][k % 4];
                        let fr = env.render_at([x, y, z], (k * 47) as f32 % 360.0, [-60.0f32, -20.0, 0.0, 15.0, 45.0, 89.0][k % 6]);
                        fnv(&mut h, &fr.rgb);
                        fnv(&mut h, &fr.semantic);
                        for d in &fr.depth {
                            fnv(&mut h, &d.to_bits().to_le_bytes());
                        }
                    }
                }
                println!("{name} {:?} {h:016x} dyn {dh:016x}", t.kind);
                fnv_raw(&mut total, &h.to_le_bytes());
            }
            println!("{name} total {total:016x}");
            if let Some(dir) = std::env::var_os("DUMP") {
                DUMP.with(|d| std::fs::write(std::path::Path::new(&dir).join(format!("{name}.bin")), &*d.borrow()).unwrap());
                DUMP.with(|d| d.borrow_mut().clear());
            }
        }
        return;
    }
    if mode == "cmp" {
        let a: Vec<String> = std::env::args().collect();
        let fa = std::fs::read(&a[2]).unwrap();
        let fb = std::fs::read(&a[3]).unwrap();
        let (w, h, ow, oh): (usize, usize, usize, usize) = (a[4].parse().unwrap(), a[5].parse().unwrap(), a[6].parse().unwrap(), a[7].parse().unwrap());
        assert_eq!(fa.len(), fb.len());
        let n = w * h;
        let step_rec = n * 8 + ow * oh * 3;
        let free_rec = n * 8;
        let (mut off, mut frames) = (0usize, 0usize);
        let (mut rgb_px, mut rgb_max, mut sem_px, mut depth_px, mut depth_rel, mut obs_b, mut pixels) = (0usize, 0i32, 0usize, 0usize, 0f32, 0usize, 0usize);
        for _task in 0..5 {
            for _seed in 0..3 {
                for k in 0..190 {
                    let rec = if k < 150 { step_rec } else { free_rec };
                    let (ra, rb) = (&fa[off..off + rec], &fb[off..off + rec]);
                    for p in 0..n {
                        let d: i32 = (0..3).map(|c| (ra[p * 3 + c] as i32 - rb[p * 3 + c] as i32).abs()).max().unwrap();
                        if d > 0 { rgb_px += 1; rgb_max = rgb_max.max(d); }
                        if ra[n * 3 + p] != rb[n * 3 + p] { sem_px += 1; }
                        let da = f32::from_le_bytes(ra[n * 4 + p * 4..n * 4 + p * 4 + 4].try_into().unwrap());
                        let db = f32::from_le_bytes(rb[n * 4 + p * 4..n * 4 + p * 4 + 4].try_into().unwrap());
                        if (da - db).abs() / da.abs().max(1e-6) > 1e-3 && std::env::var_os("SHOW").is_some() { println!("frame {frames} k {k} px ({}, {}) depth {da} vs {db} sem {}", p % w, p / w, ra[n * 3 + p]); }
                        if da != db { depth_px += 1; depth_rel = depth_rel.max((da - db).abs() / da.abs().max(1e-6)); }
                    }
                    if k < 150 { obs_b += ra[n * 8..].iter().zip(&rb[n * 8..]).filter(|(x, y)| x != y).count(); }
                    pixels += n;
                    frames += 1;
                    off += rec;
                }
            }
        }
        assert_eq!(off, fa.len());
        println!("{frames} frames, {pixels} px: rgb differs {rgb_px} px (max channel diff {rgb_max}), semantic {sem_px} px, depth {depth_px} px (max rel {depth_rel:.2e}), obs bytes {obs_b}");
        return;
    }
    if mode == "ray" {
        let a: Vec<String> = std::env::args().collect();
        let (task_i, seed, k, px, py): (usize, u64, usize, usize, usize) = (a[2].parse().unwrap(), a[3].parse().unwrap(), a[4].parse().unwrap(), a[5].parse().unwrap(), a[6].parse().unwrap());
        let cfg = WorldConfig::fast(64);
        let mut env = Env::new(TASKS[task_i].kind, cfg.clone()).unwrap();
        for sd in 0..=seed {
            env.reset(sd);
            let mut p = RandomPolicy::new(sd);
            let steps = if sd == seed { k } else { 150 };
            for _ in 0..steps {
                match env.step(p.act(&env)) { Ok(o) if !o.done => {} _ => { env.reset(sd); } }
            }
        }
        let cam = env.agent().camera();
        let (w, h) = (cfg.render_width, cfg.render_height);
        let tan_y = (cfg.fov_deg.to_radians() * 0.5).tan();
        let tan_x = tan_y * cfg.frustum_aspect();
        let v = (1.0 - (py as f32 + 0.5) / h as f32 * 2.0) * tan_y;
        let u = ((px as f32 + 0.5) / w as f32 * 2.0 - 1.0) * tan_x;
        let il = 1.0 / (1.0 + u * u + v * v).sqrt();
        let ray = [u * il, v * il, il];
        let (f, r, up) = world::render::basis(cam.yaw, cam.pitch);
        let d = [r[0] * ray[0] + up[0] * ray[1] + f[0] * ray[2], r[1] * ray[0] + up[1] * ray[1] + f[1] * ray[2], r[2] * ray[0] + up[2] * ray[1] + f[2] * ray[2]];
        println!("eye {:?} d {:?} depth in frame {}", cam.eye, d, env.obs().frame.depth[py * w + px]);
        {
            let fb = std::fs::read("/tmp/dump_new/64.bin").unwrap();
            let n = w * h;
            let (step_rec, free_rec) = (n * 8 + n * 3, n * 8);
            let off = task_i * 3 * (150 * step_rec + 40 * free_rec) + seed as usize * (150 * step_rec + 40 * free_rec) + k * step_rec;
            let rec = &fb[off..off + step_rec];
            let same = rec[..n * 3] == env.obs().frame.rgb[..];
            let dd = f32::from_le_bytes(rec[n * 4 + (py * w + px) * 4..][..4].try_into().unwrap());
            println!("dump record rgb same as env frame: {same}; dump depth {dd} sem {}", rec[n * 3 + py * w + px]);
        }
        println!("trace: {:?}", world::render::trace(env.world(), cam.eye, d, 48.0, false));
        let mut last = [i32::MIN; 3];
        let mut tt = 0.0f32;
        while tt < 10.0 {
            let q = [cam.eye[0] + d[0] * tt, cam.eye[1] + d[1] * tt, cam.eye[2] + d[2] * tt];
            let c = [q[0].floor() as i32, q[1].floor() as i32, q[2].floor() as i32];
            if c != last { println!("t {tt:.4} cell {c:?} block {} top {}", env.world().get(c[0], c[1], c[2]), env.world().top(c[0], c[2])); last = c; }
            tt += 0.0005;
        }
        return;
    }
    if mode == "stats" {
        let mut env = Env::new(TaskKind::Log, WorldConfig::fast(64)).unwrap();
        let mut p = RandomPolicy::new(1);
        env.reset(1);
        for s in world::raycast::ST.iter() { s.store(0, std::sync::atomic::Ordering::Relaxed); }
        for _ in 0..1000 { if env.step(p.act(&env)).map(|o| o.done).unwrap_or(true) { env.reset(1); } }
        let v: Vec<u64> = world::raycast::ST.iter().map(|s| s.load(std::sync::atomic::Ordering::Relaxed)).collect();
        let r = v[0] as f64;
        println!("rays {} | per ray: checks l0 {:.3} l1 {:.3} l2 {:.3} scans {:.3} cells {:.3} hits {:.3}", v[0], v[1] as f64/r, v[2] as f64/r, v[3] as f64/r, v[4] as f64/r, v[5] as f64/r, v[6] as f64/r);
        return;
    }
    let n: usize = std::env::args().nth(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    for (name, cfg) in configs().into_iter().take(2) {
        let mut best = f64::MAX;
        for _rep in 0..3 {
            let mut env = Env::new(TaskKind::Log, cfg.clone()).unwrap();
            let mut p = RandomPolicy::new(1);
            env.reset(1);
            let c0 = cpu_ns();
            for _ in 0..n {
                let a = p.act(&env);
                match env.step(a) {
                    Ok(o) if o.done => {
                        env.reset(1);
                    }
                    Ok(_) => {}
                    Err(_) => {
                        env.reset(1);
                    }
                }
            }
            let us = (cpu_ns() - c0) as f64 / 1e3 / n as f64;
            best = best.min(us);
        }
        println!("{name}: {best:.1} us/step cpu (min of 3), {:.0} steps/s", 1e6 / best);
    }
}
#[allow(dead_code)]
fn _stats() {}
