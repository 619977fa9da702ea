//! Long-term tuples: the zoomed observation o′ made by cropping o_t around its high-affordance
//! region (reference §3.4) and the look-ahead that labels Δ′ and G′ (paper §3.3.1, reference §3.5).

use super::map::Map;
use super::rewards::Gaussian;
use image::{imageops, RgbImage};
use imageproc::morphology::{grayscale_open, Mask};
use imageproc::region_labelling::{connected_components, Connectivity};

/// Where and how much to zoom, at the map's resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct ZoomCrop {
    pub x: usize,
    pub y: usize,
    pub w: usize,
    pub h: usize,
    /// Some blob's centroid lies in the central region where G ≥ mean(G) (the reference's
    /// `have_center`, part of its jump label).
    pub have_center: bool,
    /// Mean affordance inside the window (reference `best_value_on_mask`).
    pub window_mean: f64,
    /// Pixel fraction of the best blob.
    pub area_ratio: f64,
}

/// The reference's opening rectangle is 16×10 at 256×160; it scales with the map.
fn open_mask(width: usize, height: usize) -> Mask {
    let w = ((16 * width) / 256).max(1) as u32;
    let h = ((10 * height) / 160).max(1) as u32;
    let rect = image::GrayImage::from_pixel(w, h, image::Luma([255]));
    Mask::from_image(&rect, (w / 2) as u8, (h / 2) as u8)
}

/// Choose the crop of o_t that o′ is made from; None when no high-affordance blob survives.
pub fn zoom_crop(map: &Map, g: &Gaussian) -> Option<ZoomCrop> {
    let (w, h) = (map.width, map.height);
    let (lo, hi) = (map.min(), map.max());
    if hi - lo <= f32::EPSILON {
        return None;
    }
    let norm: Vec<f32> = map.data.iter().map(|&v| (v - lo) / (hi - lo)).collect();
    let nmap = Map::new(w, h, norm);
    // Binarise at (max + min)/2 + std of the normalised map (max 1, min 0).
    let cut = 0.5 + nmap.std() as f32;
    let bin = image::GrayImage::from_fn(w as u32, h as u32, |x, y| {
        image::Luma([if nmap.at(x as usize, y as usize) > cut { 255 } else { 0 }])
    });
    let opened = grayscale_open(&bin, &open_mask(w, h));
    let labels = connected_components(&opened, Connectivity::Eight, image::Luma([0u8]));
    // Per blob: pixel count, sum of M, centroid sums.
    let mut blobs: std::collections::BTreeMap<u32, (usize, f64, f64, f64)> = Default::default();
    for (x, y, l) in labels.enumerate_pixels() {
        if l[0] == 0 {
            continue;
        }
        let e = blobs.entry(l[0]).or_default();
        e.0 += 1;
        e.1 += f64::from(nmap.at(x as usize, y as usize));
        e.2 += f64::from(x);
        e.3 += f64::from(y);
    }
    if blobs.is_empty() {
        return None;
    }
    let centroid = |b: &(usize, f64, f64, f64)| ((b.2 / b.0 as f64).round() as usize, (b.3 / b.0 as f64).round() as usize);
    let have_center = blobs.values().any(|b| {
        let (cx, cy) = centroid(b);
        f64::from(g.at(cx.min(w - 1), cy.min(h - 1))) >= g.mean
    });
    let best = blobs.values().max_by(|a, b| (a.1 / a.0 as f64).total_cmp(&(b.1 / b.0 as f64)))?;
    let area_ratio = best.0 as f64 / (w * h) as f64;
    let (cx, cy) = centroid(best);
    // The crop keeps the frame's aspect; its size grows with the blob and with distance from the
    // centre (a blob far off-centre is zoomed less, so it stays in view).
    let p = (area_ratio / f64::from(g.at(cx.min(w - 1), cy.min(h - 1)))).clamp(0.01, 1.0);
    let (cw, ch) = (((p.sqrt() * w as f64) as usize).max(1), ((p.sqrt() * h as f64) as usize).max(1));
    let (x, y, sum) = max_sum_window(&nmap, cw, ch);
    Some(ZoomCrop { x, y, w: cw, h: ch, have_center, window_mean: sum / (cw * ch) as f64, area_ratio })
}

/// The cw×ch window with the largest summed affordance (a stride-1 box filter, via an integral image).
fn max_sum_window(map: &Map, cw: usize, ch: usize) -> (usize, usize, f64) {
    let (w, h) = (map.width, map.height);
    let mut ii = vec![0.0f64; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0;
        for x in 0..w {
            row += f64::from(map.at(x, y));
            ii[(y + 1) * (w + 1) + x + 1] = ii[y * (w + 1) + x + 1] + row;
        }
    }
    let sum = |x: usize, y: usize| {
        ii[(y + ch) * (w + 1) + x + cw] - ii[y * (w + 1) + x + cw] - ii[(y + ch) * (w + 1) + x] + ii[y * (w + 1) + x]
    };
    let mut best = (0, 0, f64::MIN);
    for y in 0..=h - ch {
        for x in 0..=w - cw {
            let s = sum(x, y);
            if s > best.2 {
                best = (x, y, s);
            }
        }
    }
    best
}

/// Crop an RGB image (of any size) by a crop chosen on a map of `map_w`×`map_h`, and resize it
/// back to `out_w`×`out_h` bilinearly: o′ "looks like having walked toward" the region.
pub fn zoom_image(rgb: &RgbImage, crop: &ZoomCrop, map_w: usize, map_h: usize, out_w: u32, out_h: u32) -> RgbImage {
    let sx = rgb.width() as f64 / map_w as f64;
    let sy = rgb.height() as f64 / map_h as f64;
    let x = (crop.x as f64 * sx) as u32;
    let y = (crop.y as f64 * sy) as u32;
    let w = ((crop.w as f64 * sx) as u32).clamp(1, rgb.width() - x);
    let h = ((crop.h as f64 * sy) as u32).clamp(1, rgb.height() - y);
    let view = imageops::crop_imm(rgb, x, y, w, h).to_image();
    imageops::resize(&view, out_w, out_h, imageops::FilterType::Triangle)
}

/// How G′ sums the rewards of the interval.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GForm {
    /// G′ = Σ_{k<Δ′} γ^k r_{t+1+k}, the arrival step included (paper).
    DiscountedSum,
    /// The reference's discounted *average* over the Δ′−1 steps before arrival.
    ReferenceAverage,
}

/// A resolved (or given-up) long-term pair.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resolution {
    /// The step t the long-term tuple is attached to.
    pub step: u32,
    pub delta: f64,
    pub g: f64,
    /// False when the episode ended before a real step reached the zoomed score.
    pub resolved: bool,
}

#[derive(Clone, Debug)]
struct Pending {
    step: u32,
    score: f64,
    rewards: Vec<f64>,
}

/// The pairs of one episode still waiting for a real step whose score reaches their zoomed score.
#[derive(Clone, Debug)]
pub struct PendingPairs {
    pending: Vec<Pending>,
    gamma: f64,
    form: GForm,
}

impl PendingPairs {
    pub fn new(gamma: f64, form: GForm) -> Self {
        Self { pending: Vec::new(), gamma, form }
    }
    pub fn add(&mut self, step: u32, score_on_zoomed: f64) {
        self.pending.push(Pending { step, score: score_on_zoomed, rewards: Vec::new() });
    }
    pub fn len(&self) -> usize {
        self.pending.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    fn g(&self, rewards: &[f64]) -> f64 {
        let disc = |rs: &[f64]| rs.iter().enumerate().map(|(k, r)| self.gamma.powi(k as i32) * r).sum::<f64>();
        match self.form {
            GForm::DiscountedSum => disc(rewards),
            GForm::ReferenceAverage => {
                let before = &rewards[..rewards.len().saturating_sub(1)];
                let norm: f64 = (0..before.len()).map(|k| self.gamma.powi(k as i32)).sum();
                if norm > 0.0 {
                    disc(before) / norm
                } else {
                    0.0
                }
            }
        }
    }

    /// A real step `step` with its score and reward: every pair whose zoomed score it reaches is
    /// resolved with Δ′ = steps taken since the pair's step.
    pub fn on_step(&mut self, step: u32, score: f64, reward: f64) -> Vec<Resolution> {
        let mut out = Vec::new();
        let mut keep = Vec::with_capacity(self.pending.len());
        for mut p in std::mem::take(&mut self.pending) {
            if step <= p.step {
                keep.push(p);
                continue;
            }
            p.rewards.push(reward);
            if score >= p.score {
                out.push(Resolution { step: p.step, delta: f64::from(step - p.step), g: self.g(&p.rewards), resolved: true });
            } else {
                keep.push(p);
            }
        }
        self.pending = keep;
        out
    }

    /// The episode ended: every pair still pending is given up (the learner masks its Δ′/G′).
    pub fn give_up(&mut self, max_steps: u32) -> Vec<Resolution> {
        std::mem::take(&mut self.pending)
            .into_iter()
            .map(|p| Resolution { step: p.step, delta: f64::from(max_steps), g: 0.0, resolved: false })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob_map(w: usize, h: usize, x0: usize, y0: usize, bw: usize, bh: usize) -> Map {
        let mut d = vec![0.02; w * h];
        for y in y0..y0 + bh {
            for x in x0..x0 + bw {
                d[y * w + x] = 1.0;
            }
        }
        Map::new(w, h, d)
    }

    #[test]
    fn crop_geometry_on_a_synthetic_blob() {
        let (w, h) = (256, 160);
        let g = Gaussian::new(w, h);
        // A 32×20 blob centred at (128, 80): area 640/40960 = 1/64, G ≈ 1 → p = 1/64, √p = 1/8.
        let m = blob_map(w, h, 112, 70, 32, 20);
        let c = zoom_crop(&m, &g).expect("a blob");
        assert!((c.area_ratio - 1.0 / 64.0).abs() < 1e-3, "{c:?}");
        assert_eq!((c.w, c.h), (32, 20), "√p·(W,H) with p = area/G(centroid)");
        assert_eq!((c.x, c.y), (112, 70), "max-sum window sits on the blob");
        assert!(c.have_center && (c.window_mean - 1.0).abs() < 1e-6);
        // The same blob in a corner: G(centroid) is small, so the crop is larger and has no centre.
        let m = blob_map(w, h, 8, 8, 32, 20);
        let c = zoom_crop(&m, &g).unwrap();
        assert!(c.w > 32 && !c.have_center, "{c:?}");
        assert!(c.x <= 8 && c.y <= 8 && c.x + c.w >= 40 && c.y + c.h >= 28, "window covers the blob: {c:?}");
        // Nothing but noise smaller than the opening: no zoom.
        let mut d = vec![0.0; w * h];
        d[1000] = 1.0;
        assert!(zoom_crop(&Map::new(w, h, d), &g).is_none());
    }

    #[test]
    fn zoom_image_magnifies_the_crop() {
        let mut img = RgbImage::new(64, 40);
        for y in 15..25 {
            for x in 27..37 {
                img.put_pixel(x, y, image::Rgb([255, 0, 0]));
            }
        }
        let crop = ZoomCrop { x: 22, y: 12, w: 20, h: 16, have_center: true, window_mean: 1.0, area_ratio: 0.04 };
        let z = zoom_image(&img, &crop, 64, 40, 64, 40);
        let red = z.pixels().filter(|p| p[0] > 128).count();
        assert!(red > 10 * 10 * 5, "the red square now fills much more of the frame: {red}");
    }

    #[test]
    fn delta_and_g_on_a_scripted_reward_sequence() {
        let mut p = PendingPairs::new(0.5, GForm::DiscountedSum);
        p.add(3, 0.8);
        p.add(5, 0.3);
        // Scores of steps 4..: 0.1 0.2 (step 5's own score does not resolve its own pair) 0.35 0.9
        assert!(p.on_step(4, 0.1, 1.0).is_empty());
        assert!(p.on_step(5, 0.2, 2.0).is_empty());
        let r = p.on_step(6, 0.35, 4.0);
        assert_eq!(r, vec![Resolution { step: 5, delta: 1.0, g: 4.0, resolved: true }]);
        let r = p.on_step(7, 0.9, 8.0);
        // Δ′ = 4 steps (4,5,6,7); G′ = 1 + 0.5·2 + 0.25·4 + 0.125·8 = 4.
        assert_eq!(r, vec![Resolution { step: 3, delta: 4.0, g: 4.0, resolved: true }]);
        assert!(p.is_empty());
        p.add(8, 5.0);
        p.on_step(9, 0.0, 0.0);
        assert_eq!(p.give_up(1000), vec![Resolution { step: 8, delta: 1000.0, g: 0.0, resolved: false }]);
    }

    #[test]
    fn reference_average_form() {
        let mut p = PendingPairs::new(0.5, GForm::ReferenceAverage);
        p.add(0, 1.0);
        p.on_step(1, 0.0, 2.0);
        p.on_step(2, 0.0, 4.0);
        let r = p.on_step(3, 1.0, 100.0);
        // Average over the Δ′−1 = 2 steps before arrival: (2 + 0.5·4)/(1 + 0.5) = 8/3.
        assert!((r[0].g - 8.0 / 3.0).abs() < 1e-12 && r[0].delta == 3.0);
    }
}
