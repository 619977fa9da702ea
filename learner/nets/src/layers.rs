//! The building blocks every network shares: DreamerV3's bias-free Linear + LayerNorm(1e-3) + SiLU
//! stacks with variance-scaling (fan_avg) init (reference §2.2, §9).

use tch::{nn::Path, Kind, Tensor};

pub const LN_EPS: f64 = 1e-3;
/// Φ(−2): truncating a standard normal at ±2σ leaves the mass between Φ(−2) and Φ(2).
const PHI_MINUS_2: f64 = 0.022_750_131_948_179;
/// The std of a standard normal truncated to ±2 (the reference divides by it to restore unit variance).
const TRUNC_STD: f64 = 0.879_625_66;

/// How an output layer starts (reference `outscale`): 0 gives zero predictions at first, which
/// keeps untrained reward and value heads from injecting noise into the returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OutInit {
    Zero,
    Uniform(f64),
}

/// Trunc-normal fan_avg weights [out, in(, k, k)].
pub fn trunc_normal(p: &Path, name: &str, dims: &[i64], fan_in: i64, fan_out: i64) -> Tensor {
    let std = (2.0 / (fan_in + fan_out) as f64).sqrt() / TRUNC_STD;
    let init = tch::no_grad(|| {
        let u = Tensor::empty(dims, (Kind::Float, p.device())).uniform_(PHI_MINUS_2, 1.0 - PHI_MINUS_2);
        (u * 2.0 - 1.0).erfinv() * (std::f64::consts::SQRT_2 * std)
    });
    p.var_copy(name, &init)
}

/// Uniform fan_avg weights scaled by `scale` (zero when scale is 0).
pub fn uniform_scaled(p: &Path, name: &str, dims: &[i64], fan_in: i64, fan_out: i64, scale: f64) -> Tensor {
    if scale == 0.0 {
        return p.zeros(name, dims);
    }
    let limit = (3.0 * scale / ((fan_in + fan_out) as f64 / 2.0)).sqrt();
    p.uniform(name, dims, -limit, limit)
}

/// A plain linear layer with bias (output layers).
#[derive(Debug)]
pub struct Linear {
    pub w: Tensor,
    pub b: Tensor,
}

impl Linear {
    pub fn new(p: &Path, inp: i64, out: i64, init: OutInit) -> Self {
        let w = match init {
            OutInit::Zero => p.zeros("w", &[out, inp]),
            OutInit::Uniform(s) => uniform_scaled(p, "w", &[out, inp], inp, out, s),
        };
        Self { w, b: p.zeros("b", &[out]) }
    }

    /// A hidden-style (trunc-normal) linear with bias.
    pub fn new_trunc(p: &Path, inp: i64, out: i64) -> Self {
        Self { w: trunc_normal(p, "w", &[out, inp], inp, out), b: p.zeros("b", &[out]) }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.linear(&self.w, Some(&self.b))
    }
}

/// Linear (no bias) → LayerNorm → SiLU.
#[derive(Debug)]
pub struct NormLinear {
    pub w: Tensor,
    ln_w: Tensor,
    ln_b: Tensor,
    out: i64,
}

impl NormLinear {
    pub fn new(p: &Path, inp: i64, out: i64) -> Self {
        Self {
            w: trunc_normal(p, "w", &[out, inp], inp, out),
            ln_w: p.ones("ln_w", &[out]),
            ln_b: p.zeros("ln_b", &[out]),
            out,
        }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.norm_act(&x.linear::<Tensor>(&self.w, None))
    }

    /// LayerNorm + SiLU of an already projected input: lets callers sum projections of separate
    /// inputs (precomputed once per sequence) instead of concatenating them every step.
    pub fn norm_act(&self, projected: &Tensor) -> Tensor {
        projected.layer_norm([self.out], Some(&self.ln_w), Some(&self.ln_b), LN_EPS, true).silu()
    }
}

/// A stack of [`NormLinear`] layers.
#[derive(Debug)]
pub struct Mlp {
    pub layers: Vec<NormLinear>,
    pub out_dim: i64,
}

impl Mlp {
    pub fn new(p: &Path, inp: i64, units: i64, layers: usize) -> Self {
        let mut v = Vec::with_capacity(layers);
        let mut d = inp;
        for i in 0..layers {
            v.push(NormLinear::new(&(p / i), d, units));
            d = units;
        }
        Self { layers: v, out_dim: d }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let mut h = x.shallow_clone();
        for l in &self.layers {
            h = l.forward(&h);
        }
        h
    }
}

/// LayerNorm over the channel dim of an NCHW tensor (DreamerV3's `ImgChLayerNorm`).
pub fn channel_norm(x: &Tensor, w: &Tensor, b: &Tensor) -> Tensor {
    let c = x.size()[1];
    x.permute([0, 2, 3, 1]).layer_norm([c], Some(w), Some(b), LN_EPS, true).permute([0, 3, 1, 2])
}
