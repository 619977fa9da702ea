//! Swin Transformer pieces (Liu et al. 2021, as in Swin-Unet): windowed self-attention with a
//! relative position bias, shifted windows, patch merging and expanding. Tensors are [B, H, W, C].

use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

fn linear(p: nn::Path, i: i64, o: i64, bias: bool) -> nn::Linear {
    nn::linear(p, i, o, nn::LinearConfig { bias, ..Default::default() })
}

fn layer_norm(p: nn::Path, d: i64) -> nn::LayerNorm {
    nn::layer_norm(p, vec![d], Default::default())
}

#[derive(Debug)]
struct WindowAttention {
    qkv: nn::Linear,
    proj: nn::Linear,
    bias_table: Tensor,
    /// [N·N] index into `bias_table` for every pair of positions of a window.
    rel_index: Tensor,
    heads: i64,
}

impl WindowAttention {
    fn new(p: nn::Path, dim: i64, heads: i64, window: i64) -> Self {
        let side = 2 * window - 1;
        let bias_table = p.var("rel_bias", &[side * side, heads], nn::Init::Randn { mean: 0.0, stdev: 0.02 });
        let n = window * window;
        let mut idx = Vec::with_capacity((n * n) as usize);
        for a in 0..n {
            for b in 0..n {
                let (dy, dx) = (a / window - b / window + window - 1, a % window - b % window + window - 1);
                idx.push(dy * side + dx);
            }
        }
        let rel_index = Tensor::from_slice(&idx).to_device(p.device());
        Self { qkv: linear(&p / "qkv", dim, 3 * dim, true), proj: linear(&p / "proj", dim, dim, true), bias_table, rel_index, heads }
    }

    /// `x`: [B·nW, N, C]; `mask`: [nW, N, N] of 0 / −100 for shifted windows.
    fn forward(&self, x: &Tensor, mask: Option<&Tensor>) -> Tensor {
        let (bw, n, c) = x.size3().expect("[B·nW, N, C]");
        let hd = c / self.heads;
        let qkv = self.qkv.forward(x).reshape([bw, n, 3, self.heads, hd]).permute([2, 0, 3, 1, 4]);
        let (q, k, v) = (qkv.get(0) * (hd as f64).powf(-0.5), qkv.get(1), qkv.get(2));
        let bias = self.bias_table.index_select(0, &self.rel_index).reshape([n, n, self.heads]).permute([2, 0, 1]);
        let mut attn = q.matmul(&k.transpose(-2, -1)) + bias.unsqueeze(0);
        if let Some(m) = mask {
            let nw = m.size()[0];
            attn = (attn.view([bw / nw, nw, self.heads, n, n]) + m.unsqueeze(1).unsqueeze(0)).view([bw, self.heads, n, n]);
        }
        let out = attn.softmax(-1, Kind::Float).matmul(&v).transpose(1, 2).reshape([bw, n, c]);
        self.proj.forward(&out)
    }
}

fn partition(x: &Tensor, w: i64) -> Tensor {
    let (b, h, wd, c) = x.size4().expect("[B, H, W, C]");
    x.view([b, h / w, w, wd / w, w, c]).permute([0, 1, 3, 2, 4, 5]).reshape([-1, w * w, c])
}

fn unpartition(x: &Tensor, w: i64, b: i64, h: i64, wd: i64) -> Tensor {
    let c = x.size()[2];
    x.view([b, h / w, wd / w, w, w, c]).permute([0, 1, 3, 2, 4, 5]).reshape([b, h, wd, c])
}

/// The attention mask of shifted windows: tokens that the roll brought together from different
/// regions of the image must not attend to each other.
fn shift_mask(h: i64, w: i64, window: i64, shift: i64, device: Device) -> Tensor {
    let region = |i: i64, n: i64| if i < n - window { 0 } else if i < n - shift { 1 } else { 2 };
    let mut ids = vec![0i64; (h * w) as usize];
    for y in 0..h {
        for x in 0..w {
            ids[(y * w + x) as usize] = region(y, h) * 3 + region(x, w);
        }
    }
    let (nwy, nwx, n) = (h / window, w / window, window * window);
    let mut mask = Vec::with_capacity((nwy * nwx * n * n) as usize);
    for wy in 0..nwy {
        for wx in 0..nwx {
            let at = |k: i64| ids[((wy * window + k / window) * w + wx * window + k % window) as usize];
            for a in 0..n {
                for b in 0..n {
                    mask.push(if at(a) == at(b) { 0f32 } else { -100.0 });
                }
            }
        }
    }
    Tensor::from_slice(&mask).view([nwy * nwx, n, n]).to_device(device)
}

#[derive(Debug)]
pub struct SwinBlock {
    norm1: nn::LayerNorm,
    attn: WindowAttention,
    norm2: nn::LayerNorm,
    fc1: nn::Linear,
    fc2: nn::Linear,
    window: i64,
    shift: i64,
    mask: Option<Tensor>,
}

impl SwinBlock {
    /// `shifted`: the odd blocks of a stage shift their windows by half a window. As in Swin, a
    /// window at least as large as the grid becomes the whole grid and never shifts.
    pub fn new(p: nn::Path, dim: i64, heads: i64, res: i64, window: i64, shifted: bool) -> Self {
        let window = window.min(res);
        assert!(res % window == 0, "a {res}×{res} token grid does not split into {window}×{window} windows");
        let shift = if shifted && res > window { window / 2 } else { 0 };
        let mask = (shift > 0).then(|| shift_mask(res, res, window, shift, p.device()));
        Self {
            norm1: layer_norm(&p / "norm1", dim),
            attn: WindowAttention::new(&p / "attn", dim, heads, window),
            norm2: layer_norm(&p / "norm2", dim),
            fc1: linear(&p / "fc1", dim, 4 * dim, true),
            fc2: linear(&p / "fc2", 4 * dim, dim, true),
            window,
            shift,
            mask,
        }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let (b, h, w, _) = x.size4().expect("[B, H, W, C]");
        let mut y = self.norm1.forward(x);
        if self.shift > 0 {
            y = y.roll([-self.shift, -self.shift], [1, 2]);
        }
        let y = self.attn.forward(&partition(&y, self.window), self.mask.as_ref());
        let mut y = unpartition(&y, self.window, b, h, w);
        if self.shift > 0 {
            y = y.roll([self.shift, self.shift], [1, 2]);
        }
        let x = x + y;
        let m = self.fc2.forward(&self.fc1.forward(&self.norm2.forward(&x)).gelu("none"));
        x + m
    }
}

/// 2×2 neighbourhoods → one token of twice the channels (resolution halves).
#[derive(Debug)]
pub struct PatchMerging {
    norm: nn::LayerNorm,
    reduction: nn::Linear,
}

impl PatchMerging {
    pub fn new(p: nn::Path, dim: i64) -> Self {
        Self { norm: layer_norm(&p / "norm", 4 * dim), reduction: linear(&p / "reduction", 4 * dim, 2 * dim, false) }
    }
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let (b, h, w, c) = x.size4().expect("[B, H, W, C]");
        let x = x.view([b, h / 2, 2, w / 2, 2, c]).permute([0, 1, 3, 2, 4, 5]).reshape([b, h / 2, w / 2, 4 * c]);
        self.reduction.forward(&self.norm.forward(&x))
    }
}

/// One token → f×f tokens of `out_dim` channels (Swin-Unet's patch expanding; f = 2 halves the
/// channels, the final ×4 keeps them).
#[derive(Debug)]
pub struct PatchExpand {
    expand: nn::Linear,
    norm: nn::LayerNorm,
    factor: i64,
    out_dim: i64,
}

impl PatchExpand {
    pub fn new(p: nn::Path, dim: i64, factor: i64, out_dim: i64) -> Self {
        Self {
            expand: linear(&p / "expand", dim, factor * factor * out_dim, false),
            norm: layer_norm(&p / "norm", out_dim),
            factor,
            out_dim,
        }
    }
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let (b, h, w, _) = x.size4().expect("[B, H, W, C]");
        let f = self.factor;
        let x = self.expand.forward(x).view([b, h, w, f, f, self.out_dim]).permute([0, 1, 3, 2, 4, 5]).reshape([b, h * f, w * f, self.out_dim]);
        self.norm.forward(&x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_round_trips_and_mask_separates_regions() {
        let x = Tensor::arange(2 * 8 * 8 * 3, (Kind::Float, Device::Cpu)).view([2, 8, 8, 3]);
        let back = unpartition(&partition(&x, 4), 4, 2, 8, 8);
        assert!(back.equal(&x));
        let m = shift_mask(8, 8, 4, 2, Device::Cpu);
        assert_eq!(m.size(), [4, 16, 16]);
        // The top-left window holds one region only; the bottom-right one holds four.
        assert_eq!(m.get(0).abs().sum(Kind::Float).double_value(&[]), 0.0);
        assert!(m.get(3).lt(-1.0).sum(Kind::Float).double_value(&[]) > 0.0);
    }
}
