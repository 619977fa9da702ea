//! The CNN decoder of frame + affordance map (reference §2.2): Linear → 4×4×8d → 4 transposed
//! convolutions → 64×64×4, plus 0.5 (no sigmoid, so the MSE is on raw intensities).

use crate::encoder::{IN_CH, MINRES, STAGES};
use crate::layers::{channel_norm, trunc_normal, uniform_scaled, Linear};
use common::config::ModelConfig;
use tch::{nn::Path, Tensor};

#[derive(Debug)]
struct Stage {
    w: Tensor,
    norm: Option<(Tensor, Tensor)>,
    bias: Option<Tensor>,
}

#[derive(Debug)]
pub struct Decoder {
    linear: Linear,
    stages: Vec<Stage>,
    top: i64,
}

impl Decoder {
    pub fn new(p: &Path, m: &ModelConfig, feat: i64) -> Self {
        let depth = m.cnn_depth as i64;
        let top = depth << (STAGES - 1);
        let linear = Linear::new_trunc(&(p / "linear"), feat, top * MINRES * MINRES);
        let mut stages = Vec::with_capacity(STAGES);
        let mut cin = top;
        for i in 0..STAGES {
            let last = i == STAGES - 1;
            let cout = if last { IN_CH } else { cin / 2 };
            let q = p / format!("deconv{i}");
            let dims = [cin, cout, 4, 4];
            stages.push(if last {
                Stage {
                    w: uniform_scaled(&q, "w", &dims, cin * 16, cout * 16, 1.0),
                    norm: None,
                    bias: Some(q.zeros("b", &[cout])),
                }
            } else {
                Stage {
                    w: trunc_normal(&q, "w", &dims, cin * 16, cout * 16),
                    norm: Some((q.ones("ln_w", &[cout]), q.zeros("ln_b", &[cout]))),
                    bias: None,
                }
            });
            cin = cout;
        }
        Self { linear, stages, top }
    }

    /// feat [N, F] → float [N, 4, 64, 64] (channels [r, g, b, map]), ~[0, 1].
    pub fn forward(&self, feat: &Tensor) -> Tensor {
        self.forward_shifted(feat, 0.5)
    }

    /// The reconstruction − 0.5, i.e. on the scale of the encoder's centred input (the loss
    /// compares the two without shifting either).
    pub fn forward_centered(&self, feat: &Tensor) -> Tensor {
        self.forward_shifted(feat, 0.0)
    }

    /// The last layer's bias and the output shift are one broadcast add: oneDNN's bias gradient
    /// for a 4-channel transposed convolution is a slow reference kernel, autograd's sum is not.
    fn forward_shifted(&self, feat: &Tensor, shift: f64) -> Tensor {
        let n = feat.size()[0];
        let mut x = self.linear.forward(feat).reshape([n, MINRES, MINRES, self.top]).permute([0, 3, 1, 2]);
        for s in &self.stages {
            x = x.conv_transpose2d::<Tensor>(&s.w, None, [2, 2], [1, 1], [0, 0], 1, [1, 1]);
            if let Some((w, b)) = &s.norm {
                x = channel_norm(&x, w, b).silu();
            }
            if let Some(b) = &s.bias {
                x = x + (b + shift).reshape([1, -1, 1, 1]);
            }
        }
        x
    }
}
