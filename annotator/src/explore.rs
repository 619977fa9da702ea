//! Virtual exploration geometry (paper §3.2.1, reference §4.1): a sliding box of `window_frac` of
//! the frame's width and height at grid×grid positions, optionally a second, finer level of smaller
//! boxes (`fine_window_frac`, `fine_grid`), and for each position `zoom_frames` crop boxes
//! interpolated linearly from the whole frame (frame 0) down to the box (last frame).

use common::config::AnnotatorConfig;
use image::imageops::{self, FilterType};
use image::{ImageBuffer, Rgb};

/// Pixel box [x0, x1) × [y0, y1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PxBox {
    pub x0: usize,
    pub y0: usize,
    pub x1: usize,
    pub y1: usize,
}

impl PxBox {
    pub fn area(&self) -> usize {
        (self.x1 - self.x0) * (self.y1 - self.y0)
    }
    pub fn overlaps(&self, o: &PxBox) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }
    /// Twice the centre, in whole pixels.
    fn centre2(&self) -> (i64, i64) {
        ((self.x0 + self.x1) as i64, (self.y0 + self.y1) as i64)
    }
    /// Squared distance between two boxes' centres, ×4.
    pub fn centre_dist2(&self, o: &PxBox) -> i64 {
        let ((ax, ay), (bx, by)) = (self.centre2(), o.centre2());
        (ax - bx).pow(2) + (ay - by).pow(2)
    }
    pub fn contains(&self, x: usize, y: usize) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }
}

/// Every window and its zoom boxes for one frame size.
#[derive(Clone, Debug)]
pub struct Geometry {
    pub width: usize,
    pub height: usize,
    pub zoom_frames: usize,
    /// Level by level (the 15 % grid first, then the fine one), each row-major (top row first,
    /// left to right): window `r * grid + c` of the first level.
    pub windows: Vec<PxBox>,
    /// `zooms[w][i]`: crop box of zoom frame i of window w.
    pub zooms: Vec<Vec<PxBox>>,
    /// Windows of the first level (the rest, if any, are the fine level's).
    pub first_level: usize,
}

impl Geometry {
    /// The configured levels: `window_frac` at `grid`² positions, plus `fine_window_frac` at
    /// `fine_grid`² positions when it is above 0.
    pub fn new(width: usize, height: usize, cfg: &AnnotatorConfig) -> Geometry {
        let mut g = Geometry::empty(width, height, cfg.zoom_frames);
        g.add_level(cfg.window_frac, cfg.grid, cfg.even_positions);
        g.first_level = g.windows.len();
        if cfg.fine_window_frac > 0.0 {
            g.add_level(cfg.fine_window_frac, cfg.fine_grid, cfg.even_positions);
        }
        g
    }

    /// One level with the reference's placement (the paper's 9×9 of 15 % windows).
    pub fn with(width: usize, height: usize, window_frac: f64, grid: usize, zoom_frames: usize) -> Geometry {
        let mut g = Geometry::empty(width, height, zoom_frames);
        g.add_level(window_frac, grid, false);
        g.first_level = g.windows.len();
        g
    }

    fn empty(width: usize, height: usize, zoom_frames: usize) -> Geometry {
        assert!(width > 0 && height > 0 && zoom_frames > 1);
        Geometry { width, height, zoom_frames, windows: Vec::new(), zooms: Vec::new(), first_level: 0 }
    }

    /// The windows `idx` (and their zoom boxes) alone, in that order, for scoring a subset.
    pub fn subset(&self, idx: &[usize]) -> Geometry {
        Geometry {
            windows: idx.iter().map(|&i| self.windows[i]).collect(),
            zooms: idx.iter().map(|&i| self.zooms[i].clone()).collect(),
            first_level: idx.iter().filter(|&&i| i < self.first_level).count(),
            ..*self
        }
    }

    /// grid×grid windows of `window_frac` of the frame, covering it. `even`: the positions spread
    /// evenly, every window the same size; else the reference's integer stride `(W−w)//(grid−1)`
    /// with the last row and column stretched to the border (25 positions of 12 px boxes on 80 px
    /// rows: a stride of 2 and a last row 32 px tall).
    fn add_level(&mut self, window_frac: f64, grid: usize, even: bool) {
        assert!(grid > 0);
        let (width, height) = (self.width, self.height);
        // The reference truncates (int(256·0.15) = 38); at least one pixel so tiny frames work.
        let ww = ((width as f64 * window_frac) as usize).clamp(1, width);
        let wh = ((height as f64 * window_frac) as usize).clamp(1, height);
        let start = |i: usize, full: usize, win: usize| match grid {
            1 => 0,
            _ if even => ((i * (full - win)) as f64 / (grid - 1) as f64).round() as usize,
            _ => i * ((full - win) / (grid - 1)),
        };
        for r in 0..grid {
            for c in 0..grid {
                let (x0, y0) = (start(c, width, ww), start(r, height, wh));
                // The last row and column reach the border, so the grid covers every pixel.
                let x1 = if c + 1 == grid { width } else { x0 + ww };
                let y1 = if r + 1 == grid { height } else { y0 + wh };
                self.windows.push(PxBox { x0, y0, x1, y1 });
                self.zooms.push(zoom_boxes(width, height, self.zoom_frames, &PxBox { x0, y0, x1, y1 }));
            }
        }
    }
}

/// The crop boxes of a window's zoom clip: linear from the whole frame (0) to the window (last).
fn zoom_boxes(width: usize, height: usize, zoom_frames: usize, w: &PxBox) -> Vec<PxBox> {
    let last = (zoom_frames - 1) as f64;
    (0..zoom_frames)
        .map(|i| {
            let t = i as f64 / last;
            let x0 = (w.x0 as f64 * t) as usize;
            let y0 = (w.y0 as f64 * t) as usize;
            let x1 = ((width as f64 - (width - w.x1) as f64 * t) as usize).max(x0 + 1);
            let y1 = ((height as f64 - (height - w.y1) as f64 * t) as usize).max(y0 + 1);
            PxBox { x0, y0, x1, y1 }
        })
        .collect()
}

/// The zoom clip of one window: each box cropped from `rgb` (H×W×3) and resized back to the frame's
/// size (bilinear, `image`'s Triangle filter), as the video a video-text model scores.
pub fn zoom_clip(rgb: &[u8], width: usize, height: usize, boxes: &[PxBox]) -> Vec<Vec<u8>> {
    let img = ImageBuffer::<Rgb<u8>, Vec<u8>>::from_raw(width as u32, height as u32, rgb.to_vec()).expect("rgb is H×W×3");
    boxes
        .iter()
        .map(|b| {
            let crop = imageops::crop_imm(&img, b.x0 as u32, b.y0 as u32, (b.x1 - b.x0) as u32, (b.y1 - b.y0) as u32).to_image();
            imageops::resize(&crop, width as u32, height as u32, FilterType::Triangle).into_raw()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_geometry_at_256x160() {
        let g = Geometry::with(256, 160, 0.15, 9, 16);
        assert_eq!(g.windows.len(), 81);
        assert_eq!(g.windows[0], PxBox { x0: 0, y0: 0, x1: 38, y1: 24 });
        // Strides 27 and 17; the last column is stretched to the border (40 px wide).
        assert_eq!(g.windows[8], PxBox { x0: 216, y0: 0, x1: 256, y1: 24 });
        assert_eq!(g.windows[80], PxBox { x0: 216, y0: 136, x1: 256, y1: 160 });
        for (w, z) in g.windows.iter().zip(&g.zooms) {
            assert_eq!(z[0], PxBox { x0: 0, y0: 0, x1: 256, y1: 160 });
            assert_eq!(z[15], *w);
        }
        for y in 0..160 {
            for x in 0..256 {
                assert!(g.windows.iter().any(|w| w.contains(x, y)));
            }
        }
    }

    #[test]
    fn default_levels_are_even_and_cover_the_frame() {
        let cfg = AnnotatorConfig::default();
        let g = Geometry::new(128, 80, &cfg);
        assert_eq!(g.windows.len(), 9 * 9 + 17 * 17);
        // Every window of a level has the same size (no stretched last column), corners included.
        for (level, (ww, wh), idx) in [(0, (19, 12), 0..81), (1, (9, 6), 81..370)] {
            for w in &g.windows[idx] {
                assert_eq!((w.x1 - w.x0, w.y1 - w.y0), (ww, wh), "level {level}: {w:?}");
            }
        }
        assert_eq!(g.windows[81 + 16], PxBox { x0: 119, y0: 0, x1: 128, y1: 6 });
        for y in 0..80 {
            for x in 0..128 {
                assert!(g.windows[81..].iter().any(|w| w.contains(x, y)), "fine level misses {x},{y}");
            }
        }
        for (w, z) in g.windows.iter().zip(&g.zooms) {
            assert_eq!((z[0], z[15]), (PxBox { x0: 0, y0: 0, x1: 128, y1: 80 }, *w));
        }
    }

    #[test]
    fn zoom_clip_ends_on_the_box() {
        let (w, h) = (20, 10);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
        let g = Geometry::with(w, h, 0.5, 2, 4);
        let clip = zoom_clip(&rgb, w, h, &g.zooms[0]);
        assert_eq!(clip.len(), 4);
        assert_eq!(clip[0], rgb, "frame 0 is the whole frame");
        assert!(clip.iter().all(|f| f.len() == rgb.len()));
    }
}
