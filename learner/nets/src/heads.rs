//! Prediction heads: an MLP trunk and one output layer, read as a two-hot or Bernoulli
//! distribution (reference §2.4).

use crate::layers::{Linear, Mlp, OutInit};
use tch::{nn::Path, Tensor};

#[derive(Debug)]
pub struct Head {
    mlp: Mlp,
    out: Linear,
}

impl Head {
    pub fn new(p: &Path, inp: i64, units: i64, layers: usize, out: i64, init: OutInit) -> Self {
        let mlp = Mlp::new(&(p / "mlp"), inp, units, layers);
        let out = Linear::new(&(p / "out"), mlp.out_dim, out, init);
        Self { mlp, out }
    }

    /// Logits [.., out].
    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.out.forward(&self.mlp.forward(x))
    }

    /// Logits of a one-output (Bernoulli) head, squeezed to [..].
    pub fn forward_flag(&self, x: &Tensor) -> Tensor {
        self.forward(x).squeeze_dim(-1)
    }

    /// Mutable access to the output bias, e.g. to force a head's prediction in tests.
    pub fn out_bias(&self) -> &Tensor {
        &self.out.b
    }
}
