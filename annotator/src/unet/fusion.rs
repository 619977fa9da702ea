//! Text–image fusion at one scale. The reference's TIA (reference §4.2) broadcasts a single text
//! query over the image tokens, so its output is one vector for the whole image: the map cannot
//! learn from it *where* the target is. Here every image token is a query over the instruction's
//! word tokens (its own mix of the words, different per position), added back residually, and then
//! FiLM (a per-channel scale and shift from the pooled instruction) re-weights the image features
//! per token, so "which features matter" follows the instruction while "where" stays in the tokens.

use crate::text::TextFeatures;
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

#[derive(Debug)]
pub struct TextFusion {
    norm: nn::LayerNorm,
    q: nn::Linear,
    k: nn::Linear,
    v: nn::Linear,
    out: nn::Linear,
    film: nn::Linear,
    heads: i64,
}

impl TextFusion {
    pub fn new(p: nn::Path, dim: i64, text_dim: i64, heads: i64) -> Self {
        let lin = |name: &str, i, o| nn::linear(&p / name, i, o, Default::default());
        // FiLM starts as the identity (γ = β = 0), so an untrained fusion does not scramble features.
        let film = nn::linear(&p / "film", text_dim, 2 * dim, nn::LinearConfig { ws_init: nn::Init::Const(0.0), ..Default::default() });
        Self {
            norm: nn::layer_norm(&p / "norm", vec![dim], Default::default()),
            q: lin("q", dim, dim),
            k: lin("k", text_dim, dim),
            v: lin("v", text_dim, dim),
            out: lin("out", dim, dim),
            film,
            heads,
        }
    }

    /// `x`: [B, H, W, C] image tokens; returns the same shape.
    pub fn forward(&self, x: &Tensor, t: &TextFeatures) -> Tensor {
        let (b, h, w, c) = x.size4().expect("[B, H, W, C]");
        let (n, tk, hd) = (h * w, t.tokens.size()[1], c / self.heads);
        let q = self.q.forward(&self.norm.forward(x).view([b, n, c])).view([b, n, self.heads, hd]).transpose(1, 2);
        let k = self.k.forward(&t.tokens).view([b, tk, self.heads, hd]).transpose(1, 2);
        let v = self.v.forward(&t.tokens).view([b, tk, self.heads, hd]).transpose(1, 2);
        // Padding tokens get no weight.
        let pad = ((&t.mask - 1.0) * 1e4).view([b, 1, 1, tk]);
        let attn = (q.matmul(&k.transpose(-2, -1)) / (hd as f64).sqrt() + pad).softmax(-1, Kind::Float);
        let o = self.out.forward(&attn.matmul(&v).transpose(1, 2).reshape([b, n, c])).view([b, h, w, c]);
        let gb = self.film.forward(&t.pooled).view([b, 1, 1, 2 * c]);
        let (gamma, beta) = (gb.narrow(3, 0, c), gb.narrow(3, c, c));
        (x + o) * (gamma + 1.0) + beta
    }
}
