//! The stand-in for MineCLIP on the built-in world: a clip is relevant when the instruction's target
//! class fills its later frames. This reads the world's semantic map, which is privileged ground
//! truth (as MineCLIP's pretraining on human videos is privileged knowledge in the paper); it is used
//! only to make the U-Net's training labels. The agent sees pixels and the U-Net's maps, never this.
//!
//! No zoom frame is rendered: zoom frame i is its box resized to the frame, so its target fill is
//! the box's (up to resampling): with `semantic_centre_sigma` = 0 read in O(1) from an integral
//! image of the target mask, else a Gaussian-weighted mean around the box's centre (separable
//! weights, O(box area)).

use super::{RelevanceScorer, ScoreInput};
use crate::explore::{Geometry, PxBox};
use anyhow::Result;
use common::config::AnnotatorConfig;

pub struct SemanticScorer {
    from_frame: usize,
    cfg: AnnotatorConfig,
    sigma: f64,
    integral: Vec<u32>,
    mask: Vec<f32>,
}

impl SemanticScorer {
    pub fn new(cfg: &AnnotatorConfig) -> Self {
        Self {
            from_frame: cfg.semantic_from_frame,
            cfg: cfg.clone(),
            sigma: cfg.semantic_centre_sigma,
            integral: Vec::new(),
            mask: Vec::new(),
        }
    }

    /// Mean target fill of zoom frames i ≥ `from_frame`, per window.
    pub fn fills(&mut self, input: &ScoreInput, g: &Geometry) -> Vec<f32> {
        let (w, h) = (input.width, input.height);
        assert_eq!(input.semantic.len(), w * h, "semantic map is H×W");
        let target = input.task.target_class();
        let stride = w + 1;
        self.integral.clear();
        self.integral.resize(stride * (h + 1), 0);
        for y in 0..h {
            let mut row = 0u32;
            for x in 0..w {
                row += (input.semantic[y * w + x] == target) as u32;
                self.integral[(y + 1) * stride + x + 1] = self.integral[y * stride + x + 1] + row;
            }
        }
        if self.sigma > 0.0 {
            self.mask.clear();
            self.mask.extend(input.semantic.iter().map(|&c| (c == target) as u8 as f32));
        }
        let (ii, mask, sigma) = (&self.integral, &self.mask, self.sigma);
        g.zooms
            .iter()
            .map(|zooms| {
                let later = &zooms[self.from_frame..];
                let total: f64 = later
                    .iter()
                    .map(|b| {
                        let n = ii[b.y1 * stride + b.x1] + ii[b.y0 * stride + b.x0] - ii[b.y0 * stride + b.x1] - ii[b.y1 * stride + b.x0];
                        if n == 0 || sigma == 0.0 {
                            n as f64 / b.area() as f64
                        } else {
                            centre_weighted_fill(mask, w, b, sigma)
                        }
                    })
                    .sum();
                (total / later.len() as f64) as f32
            })
            .collect()
    }
}

/// Gaussian weights over [lo, hi) centred on the middle, σ = `sigma`·(hi − lo), summing to 1.
pub(crate) fn weights(lo: usize, hi: usize, sigma: f64) -> Vec<f64> {
    let (c, s) = ((lo + hi) as f64 / 2.0, sigma * (hi - lo) as f64);
    let v: Vec<f64> = (lo..hi).map(|i| (-(i as f64 + 0.5 - c).powi(2) / (2.0 * s * s)).exp()).collect();
    let t: f64 = v.iter().sum();
    v.into_iter().map(|x| x / t).collect()
}

/// Σ mask·wx·wy over the box: the target's share of the zoom frame, read with centre weights.
fn centre_weighted_fill(mask: &[f32], width: usize, b: &PxBox, sigma: f64) -> f64 {
    let (wx, wy) = (weights(b.x0, b.x1, sigma), weights(b.y0, b.y1, sigma));
    wy.iter()
        .enumerate()
        .map(|(j, &vy)| {
            let row = &mask[(b.y0 + j) * width + b.x0..(b.y0 + j) * width + b.x1];
            vy * row.iter().zip(&wx).map(|(&m, &vx)| m as f64 * vx).sum::<f64>()
        })
        .sum()
}

impl RelevanceScorer for SemanticScorer {
    fn name(&self) -> &'static str {
        "semantic"
    }
    fn score(&mut self, input: &ScoreInput, g: &Geometry) -> Result<Vec<f32>> {
        let fills = self.fills(input, g);
        Ok(fills.into_iter().map(|f| self.cfg.semantic_logit(f64::from(f)) as f32).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::TaskKind;

    #[test]
    fn fill_of_a_box_matches_a_count_over_the_zoomed_mask() {
        let (w, h) = (64, 40);
        let mut sem = vec![0u8; w * h];
        for y in 10..30 {
            for x in 40..50 {
                sem[y * w + x] = world::semantic::LOG;
            }
        }
        let cfg = AnnotatorConfig { semantic_centre_sigma: 0.0, semantic_from_frame: 12, ..AnnotatorConfig::default() };
        let g = Geometry::new(w, h, &cfg);
        let input = ScoreInput { width: w, height: h, rgb: &[], semantic: &sem, task: TaskKind::Log };
        let fills = SemanticScorer::new(&cfg).fills(&input, &g);
        for (wi, zooms) in g.zooms.iter().enumerate() {
            let want: f64 = zooms[12..]
                .iter()
                .map(|b| {
                    let n = (b.y0..b.y1).flat_map(|y| (b.x0..b.x1).map(move |x| (x, y))).filter(|&(x, y)| sem[y * w + x] == 4).count();
                    n as f64 / b.area() as f64
                })
                .sum::<f64>()
                / 4.0;
            assert!((fills[wi] as f64 - want).abs() < 1e-6, "window {wi}");
        }
        let best = fills.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap().0;
        assert!(g.windows[best].x0 >= 35 && g.windows[best].x1 <= 56, "{:?}", g.windows[best]);
    }
}
