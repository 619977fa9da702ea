//! The observation encoder: a 4-stage CNN over RGB plus the affordance map as a 4th channel
//! (reference §2.1–2.2), concatenated with a symlog MLP of `obs_reward`.

use crate::dist::symlog;
use crate::layers::{channel_norm, trunc_normal, Mlp};
use common::config::ModelConfig;
use tch::{nn::Path, Kind, Tensor};

pub const IMG: i64 = 64;
/// Spatial size after the last stage (DreamerV3 `minres`).
pub const MINRES: i64 = 4;
pub const STAGES: usize = 4;
/// RGB + affordance map. Our order is [r, g, b, map]; the reference's is [map, r, g, b] (it
/// follows a sorted dict), which only permutes the first layer's weights.
pub const IN_CH: i64 = 4;

#[derive(Debug)]
struct Stage {
    w: Tensor,
    ln_w: Tensor,
    ln_b: Tensor,
}

#[derive(Debug)]
pub struct Encoder {
    stages: Vec<Stage>,
    mlp: Option<Mlp>,
    pub cnn_dim: i64,
    pub embed_dim: i64,
}

/// Observation (u8 [N,64,64,3]) and map (u8 [N,64,64]) as one float NCHW tensor in [0, 1].
pub fn image_channels(obs: &Tensor, map: &Tensor) -> Tensor {
    Tensor::cat(&[obs, &map.unsqueeze(-1)], -1).permute([0, 3, 1, 2]).to_kind(Kind::Float) / 255.0
}

impl Encoder {
    pub fn new(p: &Path, m: &ModelConfig) -> Self {
        let depth = m.cnn_depth as i64;
        let mut stages = Vec::with_capacity(STAGES);
        let mut cin = IN_CH;
        for i in 0..STAGES {
            let cout = depth << i;
            let q = p / format!("conv{i}");
            stages.push(Stage {
                w: trunc_normal(&q, "w", &[cout, cin, 4, 4], cin * 16, cout * 16),
                ln_w: q.ones("ln_w", &[cout]),
                ln_b: q.zeros("ln_b", &[cout]),
            });
            cin = cout;
        }
        let cnn_dim = cin * MINRES * MINRES;
        let mlp = (m.mlp_enc_layers > 0).then(|| Mlp::new(&(p / "mlp"), 1, m.mlp_enc_units as i64, m.mlp_enc_layers));
        let embed_dim = cnn_dim + mlp.as_ref().map_or(0, |m| m.out_dim);
        Self { stages, mlp, cnn_dim, embed_dim }
    }

    /// `img` float [N,4,64,64] in [0,1] (see [`image_channels`]), `obs_reward` [N] → [N, embed_dim].
    pub fn forward(&self, img: &Tensor, obs_reward: &Tensor) -> Tensor {
        self.forward_centered(&(img - 0.5), obs_reward)
    }

    /// [`Encoder::forward`] of img − 0.5 already computed (the world-model loss reuses it as the
    /// decoder's target, so the frames are shifted once).
    pub fn forward_centered(&self, centered: &Tensor, obs_reward: &Tensor) -> Tensor {
        let mut x = centered.shallow_clone();
        for s in &self.stages {
            // k4 s2 with TF "same" padding on an even input is a symmetric pad of 1.
            x = channel_norm(&x.conv2d::<Tensor>(&s.w, None, [2, 2], [1, 1], [1, 1], 1), &s.ln_w, &s.ln_b).silu();
        }
        let n = x.size()[0];
        // Flatten channels-last like the reference (only matters when porting weights).
        let flat = x.permute([0, 2, 3, 1]).reshape([n, self.cnn_dim]);
        match &self.mlp {
            Some(mlp) => Tensor::cat(&[flat, mlp.forward(&symlog(&obs_reward.reshape([n, 1])))], -1),
            None => flat,
        }
    }
}
