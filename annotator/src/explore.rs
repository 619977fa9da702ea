//! Virtual exploration geometry (paper §3.2.1, reference §4.1): a sliding box of `window_frac` of
//! the frame's width and height at grid×grid positions, and for each position `zoom_frames` crop
//! boxes interpolated linearly from the whole frame (frame 0) down to the box (last frame).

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
    pub fn contains(&self, x: usize, y: usize) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }
}

/// Every window and its zoom boxes for one frame size.
#[derive(Clone, Debug)]
pub struct Geometry {
    pub width: usize,
    pub height: usize,
    pub grid: usize,
    pub zoom_frames: usize,
    /// Row-major (top row first, left to right): window `r * grid + c`.
    pub windows: Vec<PxBox>,
    /// `zooms[w][i]`: crop box of zoom frame i of window w.
    pub zooms: Vec<Vec<PxBox>>,
}

impl Geometry {
    pub fn new(width: usize, height: usize, cfg: &AnnotatorConfig) -> Geometry {
        Self::with(width, height, cfg.window_frac, cfg.grid, cfg.zoom_frames)
    }

    pub fn with(width: usize, height: usize, window_frac: f64, grid: usize, zoom_frames: usize) -> Geometry {
        assert!(width > 0 && height > 0 && grid > 0 && zoom_frames > 1);
        // The reference truncates (int(256·0.15) = 38); at least one pixel so tiny frames work.
        let ww = ((width as f64 * window_frac) as usize).clamp(1, width);
        let wh = ((height as f64 * window_frac) as usize).clamp(1, height);
        let stride = |full: usize, win: usize| if grid > 1 { (full - win) / (grid - 1) } else { 0 };
        let (sx, sy) = (stride(width, ww), stride(height, wh));
        let mut windows = Vec::with_capacity(grid * grid);
        for r in 0..grid {
            for c in 0..grid {
                let (x0, y0) = (c * sx, r * sy);
                // The last row and column reach the border, so the grid covers every pixel.
                let x1 = if c + 1 == grid { width } else { x0 + ww };
                let y1 = if r + 1 == grid { height } else { y0 + wh };
                windows.push(PxBox { x0, y0, x1, y1 });
            }
        }
        let last = (zoom_frames - 1) as f64;
        let zooms = windows
            .iter()
            .map(|w| {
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
            })
            .collect();
        Geometry { width, height, grid, zoom_frames, windows, zooms }
    }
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
