//! A user's video-text model (e.g. MineCLIP exported with `torch.jit.trace`) loaded with
//! `tch::CModule`. Its `forward` must have this signature:

/// The contract, also printed in errors and docs/annotator.md.
pub const TORCHSCRIPT_SIGNATURE: &str = "forward(frames: float32[N, F, 3, H, W] in [0, 1], tokens: int64[N, T]) -> float32[N] \
(or [N, 1]): one relevance score per clip, on a MineCLIP-logit scale (raise annotator.sigmoid_center/gain otherwise). \
F = annotator.zoom_frames, H×W = the frame size, tokens from the annotator's word hashing (text.rs, 0 = padding).";

use super::{RelevanceScorer, ScoreInput};
use crate::explore::{zoom_clip, Geometry};
use crate::text::tokenize;
use anyhow::{bail, Context, Result};
use tch::{CModule, Kind, Tensor};

pub struct TorchScriptScorer {
    module: CModule,
    max_tokens: usize,
    /// Clips per forward call: one grid row bounds memory (a 256×160 clip of 16 frames is 7.9 MB).
    chunk: usize,
}

impl TorchScriptScorer {
    pub fn load(path: &str, max_tokens: usize) -> Result<Self> {
        let module = CModule::load(path).with_context(|| format!("cannot load the TorchScript scorer {path:?}"))?;
        Ok(Self { module, max_tokens, chunk: 9 })
    }
}

impl RelevanceScorer for TorchScriptScorer {
    fn name(&self) -> &'static str {
        "torchscript"
    }

    fn score(&mut self, input: &ScoreInput, g: &Geometry) -> Result<Vec<f32>> {
        let (w, h) = (input.width as i64, input.height as i64);
        let ids = tokenize(input.task.instruction(), self.max_tokens);
        let mut out = Vec::with_capacity(g.windows.len());
        for zooms in g.zooms.chunks(self.chunk) {
            let clips: Vec<Tensor> = zooms
                .iter()
                .map(|boxes| {
                    let frames: Vec<u8> = zoom_clip(input.rgb, input.width, input.height, boxes).concat();
                    Tensor::from_slice(&frames).view([boxes.len() as i64, h, w, 3]).permute([0, 3, 1, 2])
                })
                .collect();
            let n = clips.len() as i64;
            let frames = Tensor::stack(&clips, 0).to_kind(Kind::Float) / 255.0;
            let tokens = Tensor::from_slice(&ids).view([1, -1]).repeat([n, 1]);
            let s = tch::no_grad(|| self.module.forward_ts(&[frames, tokens]))
                .with_context(|| format!("the TorchScript scorer failed; expected {TORCHSCRIPT_SIGNATURE}"))?;
            if s.numel() != n as usize {
                bail!("the TorchScript scorer returned shape {:?} for {n} clips; expected {TORCHSCRIPT_SIGNATURE}", s.size());
            }
            out.extend(Vec::<f32>::try_from(s.to_kind(Kind::Float).flatten(0, -1))?);
        }
        Ok(out)
    }
}
