//! The stand-in for MineCLIP on the built-in world: a clip is relevant when the instruction's target
//! class fills its later frames. This reads the world's semantic map, which is privileged ground
//! truth (as MineCLIP's pretraining on human videos is privileged knowledge in the paper); it is used
//! only to make the U-Net's training labels. The agent sees pixels and the U-Net's maps, never this.
//!
//! No zoom frame is rendered: zoom frame i is its box resized to the frame, so its target fill is
//! the box's (up to resampling), read in O(1) from an integral image of the target mask.

use super::{RelevanceScorer, ScoreInput};
use crate::explore::Geometry;
use anyhow::Result;
use common::config::AnnotatorConfig;

pub struct SemanticScorer {
    from_frame: usize,
    base: f64,
    scale: f64,
    power: f64,
    integral: Vec<u32>,
}

impl SemanticScorer {
    pub fn new(cfg: &AnnotatorConfig) -> Self {
        Self { from_frame: cfg.semantic_from_frame, base: cfg.semantic_logit_base, scale: cfg.semantic_logit_scale, power: cfg.semantic_fill_power, integral: Vec::new() }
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
        let ii = &self.integral;
        g.zooms
            .iter()
            .map(|zooms| {
                let later = &zooms[self.from_frame..];
                let total: f64 = later
                    .iter()
                    .map(|b| {
                        let n = ii[b.y1 * stride + b.x1] + ii[b.y0 * stride + b.x0] - ii[b.y0 * stride + b.x1] - ii[b.y1 * stride + b.x0];
                        n as f64 / b.area() as f64
                    })
                    .sum();
                (total / later.len() as f64) as f32
            })
            .collect()
    }
}

impl RelevanceScorer for SemanticScorer {
    fn name(&self) -> &'static str {
        "semantic"
    }
    fn score(&mut self, input: &ScoreInput, g: &Geometry) -> Result<Vec<f32>> {
        let (base, scale, power) = (self.base, self.scale, self.power);
        Ok(self.fills(input, g).into_iter().map(|f| (base + scale * (f as f64).powf(power)) as f32).collect())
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
        let cfg = AnnotatorConfig::default();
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
