//! A fixed Gaussian blur of the U-Net's logits (`annotator.unet_smooth`). The annotations are
//! blobs blurred over a window; the final patch expansion turns each token into a p×p block of
//! independent pixels, and its pixel-to-pixel jitter puts the map's peak on a block's edge
//! rather than at the blob's top. Inside the network, training sees the blur too; its effect
//! on the agreement is measured in docs/annotator.md, "Session 16".

use tch::{Device, Kind, Tensor};

/// A separable Gaussian of standard deviation `sigma` pixels, cut at 3σ, summing to 1.
#[derive(Debug)]
pub struct Smooth {
    kernel: Tensor,
    radius: i64,
}

impl Smooth {
    pub fn new(sigma: f64, device: Device) -> Option<Self> {
        if sigma <= 0.0 {
            return None;
        }
        let radius = (3.0 * sigma).ceil() as i64;
        let w: Vec<f32> = (-radius..=radius).map(|i| (-((i * i) as f64) / (2.0 * sigma * sigma)).exp() as f32).collect();
        let sum: f32 = w.iter().sum();
        let kernel = (Tensor::from_slice(&w) / sum as f64).to_kind(Kind::Float).to_device(device);
        Some(Self { kernel, radius })
    }

    /// [B, H, W] → [B, H, W]; the border is extended (replicated) so a blob at the edge keeps its top.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let (r, k) = (self.radius, 2 * self.radius + 1);
        let x = x.unsqueeze(1).pad([r, r, 0, 0], "replicate", None);
        let x = x.conv2d(&self.kernel.view([1, 1, 1, k]), None::<Tensor>, [1, 1], [0, 0], [1, 1], 1);
        let x = x.pad([0, 0, r, r], "replicate", None);
        x.conv2d(&self.kernel.view([1, 1, k, 1]), None::<Tensor>, [1, 1], [0, 0], [1, 1], 1).squeeze_dim(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_keeps_mass_and_shape_and_moves_a_jittered_peak_to_the_blob() {
        assert!(Smooth::new(0.0, Device::Cpu).is_none());
        let s = Smooth::new(1.5, Device::Cpu).unwrap();
        // A constant map stays constant (the kernel sums to 1, the border is replicated).
        let c = Tensor::full([2, 16, 16], 0.3, (Kind::Float, Device::Cpu));
        let out = s.forward(&c);
        assert_eq!(out.size(), [2, 16, 16]);
        assert!((out - 0.3).abs().max().double_value(&[]) < 1e-6);
        // A broad blob centred at (8, 8) with one sharper spike at its edge, (11, 8): the raw
        // peak is the spike, the blurred peak is the blob's centre.
        let mut v = vec![0f32; 256];
        for y in 0..16i32 {
            for x in 0..16i32 {
                v[(y * 16 + x) as usize] = (-(((x - 8).pow(2) + (y - 8).pow(2)) as f32) / 8.0).exp();
            }
        }
        v[8 * 16 + 11] = 1.2;
        let m = Tensor::from_slice(&v).view([1, 16, 16]);
        let argmax = |t: &Tensor| t.flatten(0, -1).argmax(0, false).int64_value(&[]);
        assert_eq!(argmax(&m), 8 * 16 + 11);
        assert_eq!(argmax(&s.forward(&m)), 8 * 16 + 8);
    }
}
