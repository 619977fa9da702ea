//! Adam with global-norm clipping whose norm stays a tensor (no host round trip per update).

use tch::nn::{self, OptimizerConfig, VarStore};
use tch::Tensor;

pub struct Adam {
    opt: nn::Optimizer,
    vars: Vec<Tensor>,
    clip: f64,
}

impl std::fmt::Debug for Adam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adam").field("vars", &self.vars.len()).field("clip", &self.clip).finish()
    }
}

impl Adam {
    pub fn new(vs: &VarStore, lr: f64, eps: f64, clip: f64) -> anyhow::Result<Self> {
        let opt = nn::Adam::default().beta1(0.9).beta2(0.999).eps(eps).build(vs, lr)?;
        Ok(Self { opt, vars: vs.trainable_variables(), clip })
    }

    /// zero_grad, backward, clip to the global norm, step. Returns the pre-clip norm (0-d).
    pub fn step(&mut self, loss: &Tensor) -> Tensor {
        self.opt.zero_grad();
        loss.backward();
        tch::no_grad(|| {
            let grads: Vec<Tensor> = self.vars.iter().map(|v| v.grad()).filter(|g| g.defined()).collect();
            let norm = Tensor::stack(&grads.iter().map(|g| g.norm()).collect::<Vec<_>>(), 0).norm();
            let coef = (self.clip / (&norm + 1e-6)).clamp_max(1.0);
            for mut g in grads {
                let _ = g.g_mul_(&coef);
            }
            self.opt.step();
            norm
        })
    }
}
