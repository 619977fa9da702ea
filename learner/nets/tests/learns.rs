//! The world model learns the toy world of `Synthetic` (a moving square, reward when centred):
//! reconstruction and reward losses fall, and the interval predictor's Δ′ beats the mean-Δ′
//! baseline on held-out pairs. Set NETS_CURVE_PNG=path to draw the learning curve.
//! The tiny preset by default; NETS_LEARNS_PRESET=cpu checks the cpu preset's model.
mod common_setup;
use common_setup::{config, init};
use nets::agent::{Agent, Metrics};
use nets::{Synthetic, TrainBatch};
use tch::{Device, Kind};

const UPDATES: usize = 300;
/// Distinct training batches and long-term pairs per batch (enough pairs for Δ′ to generalise).
const SEEDS: u64 = 12;
const LONG: usize = 64;

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn world_model_learns_structured_data() {
    init();
    // NETS_LEARNS_PRESET=cpu runs the same check on the cpu preset's model sizes.
    let preset = std::env::var("NETS_LEARNS_PRESET").unwrap_or_else(|_| "tiny".into());
    let cfg = config(&preset, &["model.lr=1e-3"]);
    let mut agent = Agent::new(&cfg, Device::Cpu).unwrap();
    let train: Vec<TrainBatch> = (0..SEEDS).map(|s| TrainBatch::synthetic(8, 16, LONG, s)).collect();
    let mut hist: Vec<Metrics> = Vec::with_capacity(UPDATES);
    let start = std::time::Instant::now();
    for k in 0..UPDATES {
        let m = agent.update(&train[k % train.len()]);
        assert!(m.model_loss.is_finite() && m.actor_loss.is_finite() && m.critic_loss.is_finite(), "update {k}: {m:?}");
        hist.push(m);
    }
    eprintln!("{UPDATES} updates in {:.1}s", start.elapsed().as_secs_f64());
    let series = |f: fn(&Metrics) -> f64| hist.iter().map(f).collect::<Vec<f64>>();
    let (img, rew, map, delta) = (series(|m| m.image_loss), series(|m| m.reward_loss), series(|m| m.map_loss), series(|m| m.delta_loss));
    let first = |v: &[f64]| mean(&v[..20]);
    let last = |v: &[f64]| mean(&v[v.len() - 20..]);
    eprintln!("image {:.1}→{:.1}  map {:.1}→{:.1}  reward {:.3}→{:.3}  delta {:.3}→{:.3}", first(&img), last(&img), first(&map), last(&map), first(&rew), last(&rew), first(&delta), last(&delta));
    // Steady: each third of the run is better than the one before.
    let thirds = |v: &[f64]| [mean(&v[..100]), mean(&v[100..200]), mean(&v[200..])];
    for (name, v) in [("image", &img), ("reward", &rew)] {
        let t = thirds(v);
        assert!(t[1] < t[0] && t[2] < t[1], "{name} loss does not fall steadily: {t:?}");
    }
    assert!(last(&img) < 0.5 * first(&img), "image loss {} → {}", first(&img), last(&img));
    assert!(last(&map) < 0.5 * first(&map), "map loss {} → {}", first(&map), last(&map));
    assert!(last(&rew) < 0.5 * first(&rew), "reward loss {} → {}", first(&rew), last(&rew));

    // Held-out pairs: Δ′ is the number of moves from the pre-jump frame's square to the centre.
    let held = Synthetic::generate(8, 16, 64, 1000);
    let hb = held.to_batch(Device::Cpu);
    let pred: Vec<f64> = tch::no_grad(|| Vec::try_from(agent.wm.loss(&hb).delta_pred.unwrap().to_kind(Kind::Double)).unwrap());
    let train_deltas: Vec<f64> = (0..SEEDS)
        .flat_map(|s| {
            let g = Synthetic::generate(8, 16, LONG, s);
            g.long_delta.iter().zip(&g.long_calculated).filter(|(_, &c)| c > 0.0).map(|(&d, _)| d as f64).collect::<Vec<_>>()
        })
        .collect();
    let baseline = mean(&train_deltas);
    let (mut err_model, mut err_base) = (0.0, 0.0);
    for (p, &d) in pred.iter().zip(&held.long_delta) {
        err_model += (p - d as f64).abs();
        err_base += (baseline - d as f64).abs();
    }
    let n = pred.len() as f64;
    eprintln!("train Δ′ MAE (last 20 updates) {:.2}", last(&series(|m| m.delta_abs_err)));
    eprintln!("held-out Δ′ MAE: model {:.2}, mean-Δ′ baseline {:.2}", err_model / n, err_base / n);
    assert!(err_model < 0.8 * err_base, "Δ′ MAE {} vs baseline {}", err_model / n, err_base / n);

    if let Ok(path) = std::env::var("NETS_CURVE_PNG") {
        let curves = [(img.clone(), [200u8, 40, 40]), (map.clone(), [40, 140, 40]), (rew.iter().map(|r| r * 100.0).collect(), [40, 60, 200])];
        draw_curves(&path, &curves);
        let csv: String = hist.iter().enumerate().map(|(k, m)| format!("{k},{},{},{},{},{}\n", m.image_loss, m.map_loss, m.reward_loss, m.delta_loss, m.kl_dyn)).collect();
        std::fs::write(format!("{path}.csv"), format!("update,image,map,reward,delta,kl_dyn\n{csv}")).unwrap();
    }
}

/// A bare line plot (log y axis, one curve per colour) with the image crate.
fn draw_curves(path: &str, curves: &[(Vec<f64>, [u8; 3])]) {
    let (w, h, pad) = (640u32, 400u32, 30u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let all: Vec<f64> = curves.iter().flat_map(|(c, _)| c.iter().copied()).filter(|v| *v > 0.0).collect();
    let (lo, hi) = (all.iter().cloned().fold(f64::MAX, f64::min).ln(), all.iter().cloned().fold(f64::MIN, f64::max).ln());
    for x in pad..w - pad {
        img.put_pixel(x, h - pad, image::Rgb([0, 0, 0]));
    }
    for y in pad..h - pad {
        img.put_pixel(pad, y, image::Rgb([0, 0, 0]));
    }
    // Grid lines at each decade.
    let ymap = |v: f64| (h - pad) as f64 - (v.max(1e-9).ln() - lo) / (hi - lo) * (h - 2 * pad) as f64;
    let mut dec = 10f64.powf((lo / std::f64::consts::LN_10).floor());
    while dec.ln() <= hi {
        let y = ymap(dec);
        if y >= pad as f64 && y < (h - pad) as f64 {
            for x in (pad..w - pad).step_by(4) {
                img.put_pixel(x, y as u32, image::Rgb([190, 190, 190]));
            }
        }
        dec *= 10.0;
    }
    for (c, col) in curves {
        let n = c.len();
        for (k, v) in c.iter().enumerate() {
            let x = pad as f64 + k as f64 / (n - 1) as f64 * (w - 2 * pad) as f64;
            let y = ymap(*v);
            for dy in 0..2 {
                let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as u32;
                img.put_pixel((x as u32).min(w - 1), yy, image::Rgb(*col));
            }
        }
    }
    img.save(path).unwrap();
}
