//! Jump flags: the jump probability from the map's kurtosis and the dynamic threshold
//! (paper §3.2.3 / Appendix C.1, reference §5.4).

use super::map::Map;
use serde::{Deserialize, Serialize};

/// Which kurtosis K_r enters the sigmoid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kurtosis {
    /// The plain fourth standardised moment (paper).
    Raw,
    /// Fisher's excess kurtosis, raw − 3 (scipy's default, the reference code).
    Excess,
}

/// K_r over all pixels (biased moments, like scipy.stats.kurtosis with bias=True).
pub fn kurtosis(map: &Map, kind: Kurtosis) -> f64 {
    let n = map.data.len() as f64;
    let m = map.mean();
    let (mut m2, mut m4) = (0.0, 0.0);
    for &v in &map.data {
        let d = f64::from(v) - m;
        let d2 = d * d;
        m2 += d2;
        m4 += d2 * d2;
    }
    let (m2, m4) = (m2 / n, m4 / n);
    // A flat map has no peak to jump to; scipy returns −3 (excess) here too.
    let raw = if m2 > 0.0 { m4 / (m2 * m2) } else { 0.0 };
    match kind {
        Kurtosis::Raw => raw,
        Kurtosis::Excess => raw - 3.0,
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// P_jump = sigmoid(K_r) · K_a with K_a = max(M) − mean(M) (paper Eq. of Appendix C.1).
pub fn jump_probability(map: &Map, kind: Kurtosis) -> f64 {
    sigmoid(kurtosis(map, kind)) * (f64::from(map.max()) - map.mean())
}

/// A running mean and population variance (Welford), over all history: it never resets, spans
/// episodes, and is saved with the actor's state so a restarted actor keeps its threshold.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Welford {
    pub count: u64,
    pub mean: f64,
    pub m2: f64,
}

impl Welford {
    pub fn push(&mut self, x: f64) {
        self.count += 1;
        let d = x - self.mean;
        self.mean += d / self.count as f64;
        self.m2 += d * (x - self.mean);
    }
    pub fn std(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            (self.m2 / self.count as f64).sqrt()
        }
    }
}

/// The dynamic threshold P_thresh = mean + 1·std of every P_jump seen, 1.0 before any data
/// (reference §5.4). The current frame counts before the comparison, as in the reference.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JumpThreshold {
    pub stats: Welford,
}

impl JumpThreshold {
    pub fn threshold(&self) -> f64 {
        if self.stats.count == 0 {
            1.0
        } else {
            self.stats.mean + self.stats.std()
        }
    }
    /// Record P_jump of this frame and say whether it calls for a jump (strictly above).
    pub fn observe(&mut self, p_jump: f64) -> bool {
        self.stats.push(p_jump);
        p_jump > self.threshold()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kurtosis_of_a_hand_made_map() {
        // Values {0,0,0,1}: mean 1/4, m2 = 3/16, m4 = (3·(1/4)^4 + (3/4)^4)/4 = 21/256·… worked out:
        // deviations −1/4 ×3 and 3/4: m2 = (3/16 + 9/16)/4 = 3/16; m4 = (3/256 + 81/256)/4 = 21/256.
        // raw = (21/256)/(9/256) = 7/3.
        let m = Map::new(2, 2, vec![0.0, 0.0, 0.0, 1.0]);
        assert!((kurtosis(&m, Kurtosis::Raw) - 7.0 / 3.0).abs() < 1e-12);
        assert!((kurtosis(&m, Kurtosis::Excess) - (7.0 / 3.0 - 3.0)).abs() < 1e-12);
        // A two-valued symmetric map {0,1,0,1}: raw kurtosis exactly 1.
        let m = Map::new(2, 2, vec![0.0, 1.0, 0.0, 1.0]);
        assert!((kurtosis(&m, Kurtosis::Raw) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn jump_probability_is_high_for_a_peak_and_low_for_a_flat_map() {
        let mut d = vec![0.05; 40 * 64];
        d[20 * 64 + 32] = 1.0;
        let peak = Map::new(64, 40, d);
        let p = jump_probability(&peak, Kurtosis::Raw);
        // sigmoid(huge kurtosis) ≈ 1, K_a = 1 − mean.
        assert!((p - (1.0 - peak.mean())).abs() < 1e-6, "{p}");
        let flat = Map::new(64, 40, vec![0.3; 40 * 64]);
        assert!(jump_probability(&flat, Kurtosis::Raw) < 1e-6);
    }

    #[test]
    fn welford_matches_two_pass_mean_and_std() {
        let xs: Vec<f64> = (0..1000).map(|i| ((i * 7919) % 1000) as f64 / 997.0 + (i as f64).sin()).collect();
        let mut w = Welford::default();
        xs.iter().for_each(|&x| w.push(x));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((w.mean - mean).abs() < 1e-12 && (w.std() - std).abs() < 1e-12);
    }

    #[test]
    fn threshold_starts_at_one_and_persists() {
        let mut t = JumpThreshold::default();
        assert_eq!(t.threshold(), 1.0);
        for _ in 0..100 {
            assert!(!t.observe(0.1), "a constant P_jump never exceeds mean + std");
        }
        assert!(t.observe(0.9));
        let saved = serde_json::to_string(&t).unwrap();
        let back: JumpThreshold = serde_json::from_str(&saved).unwrap();
        assert_eq!(back, t);
    }
}
