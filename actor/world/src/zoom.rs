//! Crop-and-resize of frames (the "zoom" of LS-Imagine) and the measures the zoom-premise test
//! compares with. RGB is resized with the `image` crate's bilinear (Triangle) filter, semantic
//! maps with nearest neighbour so classes stay classes.

use image::imageops::{self, FilterType};
use image::{ImageBuffer, Rgb};

use crate::render::Frame;

/// Pixel rectangle: left, top, width, height.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x: usize,
    pub y: usize,
    pub w: usize,
    pub h: usize,
}

impl Rect {
    /// The centred box covering `share` of the width and height.
    pub fn centred(width: usize, height: usize, share: f32) -> Rect {
        let w = ((width as f32 * share).round() as usize).clamp(1, width);
        let h = ((height as f32 * share).round() as usize).clamp(1, height);
        Rect { x: (width - w) / 2, y: (height - h) / 2, w, h }
    }
}

/// RGB of `r` resized back to the frame's size.
pub fn crop_resize_rgb(f: &Frame, r: Rect) -> Vec<u8> {
    let mut crop = ImageBuffer::<Rgb<u8>, Vec<u8>>::new(r.w as u32, r.h as u32);
    for (i, j, px) in crop.enumerate_pixels_mut() {
        let k = ((r.y + j as usize) * f.width + r.x + i as usize) * 3;
        *px = Rgb([f.rgb[k], f.rgb[k + 1], f.rgb[k + 2]]);
    }
    imageops::resize(&crop, f.width as u32, f.height as u32, FilterType::Triangle).into_raw()
}

/// Semantic map of `r` resized back to the frame's size (nearest neighbour).
pub fn crop_resize_semantic(f: &Frame, r: Rect) -> Vec<u8> {
    crop_resize_labels(&f.semantic, f.width, f.height, r)
}

/// Any per-pixel label map (width × height) cropped to `r` and resized back, nearest neighbour.
pub fn crop_resize_labels(labels: &[u8], width: usize, height: usize, r: Rect) -> Vec<u8> {
    let mut out = Vec::with_capacity(width * height);
    for j in 0..height {
        let sy = r.y + ((j as f32 + 0.5) * r.h as f32 / height as f32) as usize;
        for i in 0..width {
            let sx = r.x + ((i as f32 + 0.5) * r.w as f32 / width as f32) as usize;
            out.push(labels.get(sy.min(height - 1) * width + sx.min(width - 1)).copied().unwrap_or(0));
        }
    }
    out
}

/// 1 where a pixel shows `class` at a depth within ±`band` (relative) of `depth`, else 0: the
/// target object itself rather than every object of its class.
pub fn instance_mask(f: &Frame, class: u8, depth: f32, band: f32) -> Vec<u8> {
    f.semantic.iter().zip(&f.depth).map(|(&c, &d)| (c == class && (d - depth).abs() <= band * depth) as u8).collect()
}

/// Intersection over union of one class in two label maps; 0 when neither has it.
pub fn class_iou(a: &[u8], b: &[u8], class: u8) -> f32 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (&x, &y) in a.iter().zip(b) {
        let (p, q) = (x == class, y == class);
        inter += (p && q) as usize;
        union += (p || q) as usize;
    }
    if union == 0 { 0.0 } else { inter as f32 / union as f32 }
}

/// Mean squared error per channel value (0..255 scale).
pub fn mse(a: &[u8], b: &[u8]) -> f32 {
    let n = a.len().min(b.len()).max(1);
    a.iter().zip(b).map(|(&x, &y)| (x as f32 - y as f32).powi(2)).sum::<f32>() / n as f32
}
