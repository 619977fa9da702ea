//! The distributions of DreamerV3 that LS-Imagine inherits (reference §9): symlog two-hot
//! regression, categoricals with a uniform mix, Bernoulli flags and the summed-MSE image "density".

use tch::{Device, Kind, Tensor};

/// Number of two-hot bins (reference §9).
pub const BINS: i64 = 255;
/// The bins span [−BIN_RANGE, BIN_RANGE] in symlog space.
pub const BIN_RANGE: f64 = 20.0;

/// sign(x)·ln(1+|x|): compresses large magnitudes so one head fits rewards of any scale.
pub fn symlog(x: &Tensor) -> Tensor {
    x.sign() * x.abs().log1p()
}

/// The inverse of [`symlog`].
pub fn symexp(x: &Tensor) -> Tensor {
    x.sign() * x.abs().expm1()
}

/// Discrete regression over fixed symlog-spaced bins. The bins are made once per device so no
/// head re-creates them per call.
#[derive(Debug)]
pub struct TwoHot {
    bins: Tensor,
}

impl TwoHot {
    pub fn new(device: Device) -> Self {
        Self { bins: Tensor::linspace(-BIN_RANGE, BIN_RANGE, BINS, (Kind::Float, device)) }
    }

    pub fn bins(&self) -> &Tensor {
        &self.bins
    }

    /// Weights of the two bins around symlog(target): returns (lower index, weight of the upper).
    /// Uniform bins make this closed-form, so no [.., 255] one-hot target is ever materialised.
    fn neighbours(&self, target: &Tensor) -> (Tensor, Tensor) {
        let step = 2.0 * BIN_RANGE / (BINS - 1) as f64;
        let pos = (symlog(target).clamp(-BIN_RANGE, BIN_RANGE) + BIN_RANGE) / step;
        let below = pos.floor().clamp(0.0, (BINS - 2) as f64);
        let frac = &pos - &below;
        (below.to_kind(Kind::Int64), frac)
    }

    /// The two-hot target distribution (only for tests and inspection; the loss avoids it).
    pub fn encode(&self, target: &Tensor) -> Tensor {
        let (below, frac) = self.neighbours(target);
        let lo = below.one_hot(BINS).to_kind(Kind::Float) * (-&frac + 1.0).unsqueeze(-1);
        let hi = (&below + 1).one_hot(BINS).to_kind(Kind::Float) * frac.unsqueeze(-1);
        lo + hi
    }

    /// log p(target) = Σ two-hot(symlog target)·log softmax(logits); logits [.., 255], target [..].
    pub fn log_prob(&self, logits: &Tensor, target: &Tensor) -> Tensor {
        let (below, frac) = self.neighbours(target);
        let logp = logits.log_softmax(-1, Kind::Float);
        let lo = logp.gather(-1, &below.unsqueeze(-1), false).squeeze_dim(-1);
        let hi = logp.gather(-1, &(&below + 1).unsqueeze(-1), false).squeeze_dim(-1);
        lo * (1.0 - &frac) + hi * frac
    }

    /// symexp(Σ p·b): the head's point prediction (its "mean", which the reference also uses as mode).
    pub fn mean(&self, logits: &Tensor) -> Tensor {
        symexp(&(logits.softmax(-1, Kind::Float) * &self.bins).sum_dim_intlist(-1, false, Kind::Float))
    }

    /// Decode a distribution over the bins (e.g. from [`TwoHot::encode`]).
    pub fn decode_probs(&self, probs: &Tensor) -> Tensor {
        symexp(&(probs * &self.bins).sum_dim_intlist(-1, false, Kind::Float))
    }
}

/// Mix 1−u of softmax(logits) with u of uniform: the floor keeps every class reachable and every
/// KL finite. Returns the mixed log-probabilities (which then act as the logits).
pub fn unimix_logits(logits: &Tensor, unimix: f64) -> Tensor {
    if unimix <= 0.0 {
        return logits.log_softmax(-1, Kind::Float);
    }
    let classes = *logits.size().last().expect("logits have a class dim") as f64;
    let probs = logits.softmax(-1, Kind::Float) * (1.0 - unimix) + unimix / classes;
    probs.log()
}

/// One-hot sample with straight-through gradients (Bengio et al.): the forward value is the
/// sample, the backward pass sees the probabilities. `log_probs` [.., C].
pub fn onehot_sample_st(log_probs: &Tensor) -> Tensor {
    let probs = log_probs.exp();
    let shape = probs.size();
    let classes = *shape.last().unwrap();
    let idx = sample_index(&probs.detach().reshape([-1, classes]));
    let sample = idx.one_hot(classes).to_kind(Kind::Float).reshape(&shape);
    &sample + &probs - probs.detach()
}

/// One index per row of `probs` [N, C] drawn from it: i64 [N, 1]. libtorch's own one-sample
/// `multinomial` path, argmax(p / q) with q ~ Exp(1), without its validity checks, which cost
/// three reductions and three host reads per call (device syncs on CUDA), several per imagined
/// step. q is −log u, u ~ U[0, 1) (the same law as `exponential_`): on the CPU `exponential_`
/// calls a scalar `log1p` per element, 6–7× slower than a uniform draw and the vectorised `log`
/// over the ≈ 1 M latent and action entries an update samples (≈ 2.5 % of the update). u = 0
/// gives q = ∞, a class that cannot win.
pub fn sample_index(probs: &Tensor) -> Tensor {
    let q = probs.rand_like().log_().neg_();
    (probs / q).argmax(-1, true)
}

/// Straight-through mode (argmax as one-hot).
pub fn onehot_mode_st(log_probs: &Tensor) -> Tensor {
    let probs = log_probs.exp();
    let classes = *probs.size().last().unwrap();
    let mode = log_probs.argmax(-1, false).one_hot(classes).to_kind(Kind::Float);
    &mode + &probs - probs.detach()
}

/// KL[p‖q] of independent categoricals, summed over the latent dim: log-probs [.., S, C] → [..].
pub fn categorical_kl(logp: &Tensor, logq: &Tensor) -> Tensor {
    (logp.exp() * (logp - logq)).sum_dim_intlist(&[-1i64, -2][..], false, Kind::Float)
}

/// Entropy of a categorical from its log-probs [.., C] → [..].
pub fn categorical_entropy(logp: &Tensor) -> Tensor {
    -(logp.exp() * logp).sum_dim_intlist(-1, false, Kind::Float)
}

/// log p(target) of a Bernoulli with logits.
pub fn bernoulli_log_prob(logits: &Tensor, target: &Tensor) -> Tensor {
    target * logits.log_sigmoid() + (1.0 - target) * (-logits).log_sigmoid()
}

/// The reference's `MSEDist` "log-prob": minus the squared error summed over the trailing `dims`
/// dimensions (a unit-variance Gaussian up to a constant).
pub fn mse_log_prob(pred: &Tensor, target: &Tensor, dims: usize) -> Tensor {
    let d: Vec<i64> = (1..=dims as i64).map(|k| -k).collect();
    -(pred - target).square().sum_dim_intlist(&d[..], false, Kind::Float)
}
