//! The affordance-driven intrinsic reward (paper §3.2.3, reference §5.1).

use super::map::Map;

/// The Gaussian weighting G centred on the frame with σ = half the frame's width and height,
/// peak 1 (paper §3.2.3; reference `gaussian_sigma_weight` 0.5).
#[derive(Clone, Debug)]
pub struct Gaussian {
    pub width: usize,
    pub height: usize,
    pub weights: Vec<f32>,
    pub mean: f64,
}

impl Gaussian {
    pub fn new(width: usize, height: usize) -> Self {
        let (sx, sy) = (0.5 * width as f64, 0.5 * height as f64);
        // linspace(−W/2, W/2, W) as the reference's grid, so the corners are ±W/2, ±H/2.
        let coord = |i: usize, n: usize| if n > 1 { -(n as f64) / 2.0 + i as f64 * n as f64 / (n - 1) as f64 } else { 0.0 };
        let mut weights = Vec::with_capacity(width * height);
        for y in 0..height {
            let dy = coord(y, height);
            for x in 0..width {
                let dx = coord(x, width);
                weights.push((-(dx * dx / (2.0 * sx * sx) + dy * dy / (2.0 * sy * sy))).exp() as f32);
            }
        }
        let mean = weights.iter().map(|&w| f64::from(w)).sum::<f64>() / weights.len() as f64;
        Self { width, height, weights, mean }
    }

    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.weights[y * self.width + x]
    }
}

/// r_intr = (1/WH) Σ M ⊙ G (paper §3.2.3). With `normalise`, divided by mean(G) as the reference
/// code does (≈ ×1.37), so a map of ones scores 1.
pub fn intrinsic_reward(map: &Map, g: &Gaussian, normalise: bool) -> f64 {
    assert_eq!((map.width, map.height), (g.width, g.height), "map and Gaussian sizes differ");
    let s: f64 = map.data.iter().zip(&g.weights).map(|(&m, &w)| f64::from(m) * f64::from(w)).sum();
    let r = s / map.data.len() as f64;
    if normalise {
        r / g.mean
    } else {
        r
    }
}

/// How the shaping terms are paid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RewardForm {
    /// r = r_env + r_clip + α·r_intr, every step (paper).
    Paper { alpha: f64 },
    /// 0.01·r_clip + 0.01·r_intr, each term only when it sets a new episode maximum (reference).
    Reference,
}

/// The composite reward's shaping part, with the episode maxima the reference's gating needs.
#[derive(Clone, Debug)]
pub struct RewardGate {
    pub form: RewardForm,
    max_clip: f64,
    max_intr: f64,
    last_zoomed: f64,
}

impl RewardGate {
    pub fn new(form: RewardForm) -> Self {
        Self { form, max_clip: f64::NEG_INFINITY, max_intr: f64::NEG_INFINITY, last_zoomed: f64::NEG_INFINITY }
    }
    /// Start of an episode: the gates' maxima reset (reference §5.1–5.2).
    pub fn reset(&mut self) {
        self.max_clip = f64::NEG_INFINITY;
        self.max_intr = f64::NEG_INFINITY;
        self.last_zoomed = f64::NEG_INFINITY;
    }
    /// The shaping reward r′ of a zoomed observation: `clip` is its window mean (the reference's
    /// stand-in, as o′ has no 16-frame clip). Gated against the real steps' maxima, and the
    /// affordance term also against the last zoomed score (reference §5.3); the maxima of the
    /// real steps are left as they are.
    pub fn zoomed_reward(&mut self, clip: f64, intr: f64) -> f64 {
        match self.form {
            RewardForm::Paper { alpha } => clip + alpha * intr,
            RewardForm::Reference => {
                let mut r = 0.0;
                if clip > self.max_clip {
                    r += 0.01 * clip;
                }
                if intr > self.max_intr && intr > self.last_zoomed {
                    r += 0.01 * intr;
                }
                self.last_zoomed = intr;
                r
            }
        }
    }
    /// The shaping reward of one step (everything but r_env).
    pub fn reward(&mut self, clip: f64, intr: f64) -> f64 {
        match self.form {
            RewardForm::Paper { alpha } => clip + alpha * intr,
            RewardForm::Reference => {
                let mut r = 0.0;
                if clip > self.max_clip {
                    self.max_clip = clip;
                    r += 0.01 * clip;
                }
                if intr > self.max_intr {
                    self.max_intr = intr;
                    r += 0.01 * intr;
                }
                r
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_is_one_at_the_centre_and_known_at_the_corners() {
        let g = Gaussian::new(257, 161); // odd sizes have a pixel exactly at the centre
        assert!((g.at(128, 80) - 1.0).abs() < 1e-6);
        // At a corner dx = W/2 = σx and dy = H/2 = σy: exp(−1/2 − 1/2) = e^−1.
        for (x, y) in [(0, 0), (256, 0), (0, 160), (256, 160)] {
            assert!((f64::from(g.at(x, y)) - (-1.0f64).exp()).abs() < 1e-6, "corner {x},{y}");
        }
        // Mid-edge: only one of the two terms, e^−1/2.
        assert!((f64::from(g.at(0, 80)) - (-0.5f64).exp()).abs() < 1e-6);
        // The reference's normaliser: mean(G) ≈ 0.730 at 160×256.
        assert!((Gaussian::new(256, 160).mean - 0.730).abs() < 0.005);
    }

    #[test]
    fn intrinsic_reward_prefers_centred_targets() {
        let g = Gaussian::new(64, 40);
        let blob = |cx: usize, cy: usize| {
            let mut d = vec![0.0; 64 * 40];
            for y in cy - 4..cy + 4 {
                for x in cx - 4..cx + 4 {
                    d[y * 64 + x] = 1.0;
                }
            }
            Map::new(64, 40, d)
        };
        let centre = intrinsic_reward(&blob(32, 20), &g, false);
        let corner = intrinsic_reward(&blob(5, 5), &g, false);
        assert!(centre > 1.5 * corner, "{centre} vs {corner}");
        let ones = Map::new(64, 40, vec![1.0; 64 * 40]);
        assert!((intrinsic_reward(&ones, &g, true) - 1.0).abs() < 1e-9);
        assert!((intrinsic_reward(&ones, &g, false) - g.mean).abs() < 1e-9);
    }

    #[test]
    fn reference_gating_pays_only_new_maxima() {
        let mut s = RewardGate::new(RewardForm::Reference);
        assert!((s.reward(0.5, 0.2) - 0.007).abs() < 1e-12);
        assert_eq!(s.reward(0.4, 0.1), 0.0);
        assert!((s.reward(0.4, 0.3) - 0.003).abs() < 1e-12);
        s.reset();
        assert!(s.reward(0.1, 0.1) > 0.0);
        let mut p = RewardGate::new(RewardForm::Paper { alpha: 1.0 });
        assert_eq!(p.reward(0.5, 0.25), 0.75);
        assert_eq!(p.reward(0.5, 0.25), 0.75, "paid every step");
    }

    #[test]
    fn zoomed_reward_is_gated_by_the_real_maxima_and_the_last_zoom() {
        let mut s = RewardGate::new(RewardForm::Reference);
        s.reward(0.5, 0.2);
        // Both above the real maxima and no zoom yet: both paid, the real maxima stay.
        assert!((s.zoomed_reward(0.6, 0.3) - 0.009).abs() < 1e-12);
        // The affordance term must also beat the last zoomed score (0.3).
        assert!((s.zoomed_reward(0.6, 0.25) - 0.006).abs() < 1e-12);
        assert!((s.reward(0.55, 0.21) - 0.0076).abs() < 1e-12, "real maxima were not raised by zooms");
    }
}
