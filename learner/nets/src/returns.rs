//! Returns over mixed long/short imagination (paper Eq. 8) and the DreamerV3 return normaliser.
//!
//! Form implemented (index t = position in the imagined sequence, H = L − 1 transitions):
//!   R_t = Ĝ_{t+1} + γ^{Δ̂_{t+1}} · ĉ_{t+1} · [(1−λ)·v(ŝ_{t+1}) + λ·R_{t+1}],   R_{L−1} = v(ŝ_{L−1})
//! with ĉ_{t+1} = 1 − e(ŝ_{t+1}) the predicted continuation of the reached state. For short steps
//! (Δ̂ = 1, Ĝ = r̂) this is exactly DreamerV3's λ-return. The paper typesets the continuation as
//! ĉ_t in front of the whole bracket; the reference code uses (1 − e(s_t)) in front of the whole
//! bracket and adds the post-jump reward as γ^{Δ−1}·r (digest §6). Both only differ from this
//! form where a death is predicted; see docs/world-model.md.

use tch::{Kind, Tensor};

/// Eq. 8: g, delta, cont [H, M] per transition t→t+1; value [H+1, M] = v(ŝ_0..ŝ_H). → R [H, M].
pub fn lambda_return(g: &Tensor, delta: &Tensor, cont: &Tensor, value: &Tensor, gamma: f64, lambda: f64) -> Tensor {
    let h = g.size()[0];
    // γ^Δ for every transition in one op.
    let disc = (delta * gamma.ln()).exp() * cont;
    let mut next = value.get(h);
    let mut out = Vec::with_capacity(h as usize);
    for k in (0..h).rev() {
        let v1 = value.get(k + 1);
        next = g.get(k) + disc.get(k) * (v1 * (1.0 - lambda) + &next * lambda);
        out.push(next.shallow_clone());
    }
    out.reverse();
    Tensor::stack(&out, 0)
}

/// [`lambda_return`] whose λ-trace ends where `cut` [H, M] is 1: there R_t bootstraps from
/// v(ŝ_{t+1}) alone, so no value after ŝ_{t+1} reaches R_t or any earlier return (the parallel
/// pathway's main sequences end their credit at the jump state).
pub fn lambda_return_cut(g: &Tensor, delta: &Tensor, cont: &Tensor, value: &Tensor, gamma: f64, lambda: f64, cut: &Tensor) -> Tensor {
    let h = g.size()[0];
    let disc = (delta * gamma.ln()).exp() * cont;
    let lam: Tensor = (1.0 - cut) * lambda;
    let mut next = value.get(h);
    let mut out = Vec::with_capacity(h as usize);
    for k in (0..h).rev() {
        let (v1, l) = (value.get(k + 1), lam.get(k));
        next = g.get(k) + disc.get(k) * (&v1 * (1.0 - &l) + &next * &l);
        out.push(next.shallow_clone());
    }
    out.reverse();
    Tensor::stack(&out, 0)
}

/// [`trajectory_weights`] for rows whose sequence starts later: `live` [L, M] is 1 from a row's
/// first state on. w_t = 0 before it, 1 at it, then Π γ(1 − e_k) over the live states only.
pub fn sequence_weights(end: &Tensor, live: &Tensor, gamma: f64) -> Tensor {
    let l = end.size()[0];
    let before = live.narrow(0, 0, l - 1);
    let step = (1.0 - end.narrow(0, 0, l - 1)) * gamma * &before + (1.0 - &before);
    Tensor::cat(&[Tensor::ones_like(&end.narrow(0, 0, 1)), step], 0).cumprod(0, Kind::Float) * live
}

/// w_t = Π_{k<t} γ(1 − e_k), w_0 = 1: the probability-weighted discount of reaching ŝ_t
/// (reference §6; it deliberately does not include γ^Δ). end [L, M] → [L, M].
pub fn trajectory_weights(end: &Tensor, gamma: f64) -> Tensor {
    let l = end.size()[0];
    let step = (1.0 - end.narrow(0, 0, l - 1)) * gamma;
    Tensor::cat(&[Tensor::ones_like(&end.narrow(0, 0, 1)), step], 0).cumprod(0, Kind::Float)
}

/// EMA (decay 0.99) of the 5th and 95th return percentiles; the advantage scale is
/// max(1, P95 − P5). Kept on the device so an update needs no host round trip.
#[derive(Debug)]
pub struct PercentileEma {
    /// [2]: low, high.
    pub state: Tensor,
    quantiles: Tensor,
    decay: f64,
}

impl PercentileEma {
    pub fn new(device: tch::Device) -> Self {
        Self {
            state: Tensor::zeros([2], (Kind::Float, device)),
            quantiles: Tensor::from_slice(&[0.05f32, 0.95]).to_device(device),
            decay: 0.99,
        }
    }

    /// Fold in a batch of returns; returns the new scale max(1, high − low) (0-d).
    pub fn update(&mut self, returns: &Tensor) -> Tensor {
        let q = returns.detach().flatten(0, -1).quantile(&self.quantiles, 0, false, "linear");
        self.state = &self.state * self.decay + q * (1.0 - self.decay);
        self.scale()
    }

    pub fn scale(&self) -> Tensor {
        (self.state.get(1) - self.state.get(0)).clamp_min(1.0)
    }
}
