//! Fusion of the windows' scores into a smooth map (paper §3.2.1, reference §4.1): each window
//! writes its score into the boxes of its zoom frames i ≥ `write_from_frame`, every pixel takes the
//! average of the values written over it, then a Gaussian blur and a sigmoid normalisation.

use crate::explore::Geometry;
use common::config::AnnotatorConfig;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FuseParams {
    pub write_from_frame: usize,
    pub guard: f64,
    pub blur_scale: f64,
    pub gain: f64,
    pub center: f64,
    /// The smallest window's share of the frame: the blur kernel's size.
    pub blur_frac: f64,
}

impl FuseParams {
    pub fn new(cfg: &AnnotatorConfig) -> Self {
        Self {
            write_from_frame: cfg.write_from_frame,
            guard: cfg.fuse_guard,
            blur_scale: cfg.blur_scale,
            gain: cfg.sigmoid_gain,
            center: cfg.sigmoid_center,
            blur_frac: if cfg.fine_window_frac > 0.0 { cfg.fine_window_frac } else { cfg.window_frac },
        }
    }
}

/// The affordance map in [0, 1], H×W row-major, from one score per window.
pub fn fuse(scores: &[f32], g: &Geometry, p: &FuseParams) -> Vec<f32> {
    blurred_average(scores, g, p).into_iter().map(|x| sigmoid(p.gain * (x as f64 - p.center)) as f32).collect()
}

/// The map before its sigmoid: every pixel's average of the scores written over it, blurred. It
/// is linear in the scores (the U-Net's exploration head is built from it).
pub fn blurred_average(scores: &[f32], g: &Geometry, p: &FuseParams) -> Vec<f32> {
    assert_eq!(scores.len(), g.windows.len(), "one score per window");
    let (w, h) = (g.width, g.height);
    let sum = box_sums(g, p, |i| scores[i] as f64);
    let map: Vec<f32> = sum.iter().zip(cover_denominators(g, p)).map(|(&a, d)| if d > 0.0 { (a / d) as f32 } else { 0.0 }).collect();
    let (kw, kh) = blur_kernel(w, h, p);
    gaussian_blur(&map, w, h, kw, kh)
}

/// Per pixel (H×W), what its average divides by: the boxes written over it plus the guard.
/// Every pixel is covered (the last frame's box is the window and the windows tile the frame);
/// the guard only matters as the reference's bias, see `fuse_guard`.
pub fn cover_denominators(g: &Geometry, p: &FuseParams) -> Vec<f64> {
    box_sums(g, p, |_| 1.0).into_iter().map(|c| c.round() + p.guard).collect()
}

/// Per pixel (H×W), the sum of `value(window)` over the boxes written over it: 2-D difference
/// arrays, each box four updates, then one prefix-sum pass.
fn box_sums(g: &Geometry, p: &FuseParams, value: impl Fn(usize) -> f64) -> Vec<f64> {
    let (w, h) = (g.width, g.height);
    let stride = w + 1;
    let mut sum = vec![0f64; stride * (h + 1)];
    for (wi, zooms) in g.zooms.iter().enumerate() {
        let v = value(wi);
        for b in &zooms[p.write_from_frame..] {
            for (idx, sign) in [(b.y0 * stride + b.x0, 1.0), (b.y0 * stride + b.x1, -1.0), (b.y1 * stride + b.x0, -1.0), (b.y1 * stride + b.x1, 1.0)] {
                sum[idx] += sign * v;
            }
        }
    }
    for y in 0..=h {
        for x in 0..=w {
            let i = y * stride + x;
            let mut a = sum[i];
            if x > 0 {
                a += sum[i - 1];
            }
            if y > 0 {
                a += sum[i - stride];
            }
            if x > 0 && y > 0 {
                a -= sum[i - stride - 1];
            }
            sum[i] = a;
        }
    }
    sum.chunks(stride).take(h).flat_map(|row| row[..w].iter().copied()).collect()
}

/// Kernel sides: the smallest window's size rounded down to odd (reference, one level: 37×23 for
/// 38×24), scaled. A kernel the size of the 15 % window would blur the fine level's detail away.
pub fn blur_kernel(w: usize, h: usize, p: &FuseParams) -> (usize, usize) {
    let odd = |full: usize| {
        let k = ((full as f64 * p.blur_frac) as usize) as f64 * p.blur_scale;
        let k = k as usize;
        if k <= 1 {
            1
        } else if k % 2 == 0 {
            k - 1
        } else {
            k
        }
    };
    (odd(w), odd(h))
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// OpenCV's `GaussianBlur(src, (kw, kh), 0)`: σ from the kernel size, BORDER_REFLECT_101.
pub fn gaussian_blur(src: &[f32], w: usize, h: usize, kw: usize, kh: usize) -> Vec<f32> {
    let tmp = blur_axis(src, w, h, &kernel(kw), true);
    blur_axis(&tmp, w, h, &kernel(kh), false)
}

pub(crate) fn kernel(k: usize) -> Vec<f32> {
    if k <= 1 {
        return vec![1.0];
    }
    let sigma = 0.3 * ((k as f64 - 1.0) * 0.5 - 1.0) + 0.8;
    let c = (k / 2) as f64;
    let v: Vec<f64> = (0..k).map(|i| (-((i as f64 - c).powi(2)) / (2.0 * sigma * sigma)).exp()).collect();
    let s: f64 = v.iter().sum();
    v.into_iter().map(|x| (x / s) as f32).collect()
}

fn reflect101(i: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let n = n as isize;
    let period = 2 * (n - 1);
    let mut i = i.rem_euclid(period);
    if i >= n {
        i = period - i;
    }
    i as usize
}

fn blur_axis(src: &[f32], w: usize, h: usize, k: &[f32], horizontal: bool) -> Vec<f32> {
    if k.len() == 1 {
        return src.to_vec();
    }
    let r = (k.len() / 2) as isize;
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0f32;
            for (j, &kv) in k.iter().enumerate() {
                let o = j as isize - r;
                let v = if horizontal {
                    src[y * w + reflect101(x as isize + o, w)]
                } else {
                    src[reflect101(y as isize + o, h) * w + x]
                };
                acc += kv * v;
            }
            out[y * w + x] = acc;
        }
    }
    out
}

/// Index (x, y) of the largest value; the first one on ties.
pub fn peak(map: &[f32], width: usize) -> (usize, usize) {
    let mut best = 0;
    for (i, &v) in map.iter().enumerate() {
        if v > map[best] {
            best = i;
        }
    }
    (best % width, best / width)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> FuseParams {
        FuseParams::new(&AnnotatorConfig::default())
    }

    #[test]
    fn equal_scores_give_a_flat_map() {
        let g = Geometry::with(64, 40, 0.15, 9, 16);
        let m = fuse(&[20.0; 81], &g, &params());
        let (lo, hi) = m.iter().fold((f32::MAX, f32::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(hi - lo < 1e-5, "{lo}..{hi}");
        assert!((hi - (1.0 / (1.0 + (1.2f32 * 1.8).exp()))).abs() < 1e-5);
    }

    #[test]
    fn the_reference_guard_biases_low() {
        let g = Geometry::with(64, 40, 0.15, 9, 16);
        let mut p = params();
        p.guard = 0.1;
        p.blur_scale = 0.0;
        let m = fuse(&[22.0; 81], &g, &p);
        assert!(m.iter().all(|&v| v < 1.0 / (1.0 + (-1.2f32 * 0.2).exp())));
    }

    #[test]
    fn one_high_window_peaks_inside_it() {
        let g = Geometry::with(256, 160, 0.15, 9, 16);
        let mut s = vec![18.0; 81];
        s[3 * 9 + 6] = 30.0;
        let m = fuse(&s, &g, &params());
        let (x, y) = peak(&m, 256);
        assert!(g.windows[33].contains(x, y), "peak {x},{y} outside {:?}", g.windows[33]);
    }

    #[test]
    fn blur_matches_opencv_sigma_and_keeps_mass() {
        let k = kernel(37);
        assert_eq!(k.len(), 37);
        assert!((k.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        assert_eq!(blur_kernel(256, 160, &params()), (19, 11));
        let one_level = FuseParams::new(&AnnotatorConfig::default().paper_geometry());
        assert_eq!(blur_kernel(256, 160, &one_level), (37, 23));
        let src: Vec<f32> = (0..100).map(|i| (i % 7) as f32).collect();
        let out = gaussian_blur(&src, 10, 10, 5, 3);
        assert!(out.iter().all(|v| (0.0..=6.0).contains(v)));
    }
}
