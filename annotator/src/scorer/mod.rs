//! Relevance of a window's 16-frame zoom clip to the instruction: MineCLIP's role in the paper.
//! One trait, chosen by `annotator.scorer`.

pub(crate) mod semantic;
mod torchscript;

pub use semantic::SemanticScorer;
pub use torchscript::{TorchScriptScorer, TORCHSCRIPT_SIGNATURE};

use crate::explore::Geometry;
use anyhow::Result;
use common::config::AnnotatorConfig;
use world::TaskKind;

/// One collected frame as a scorer sees it. `semantic` is the world's class map: only the
/// `semantic` scorer reads it, and only to make training labels.
pub struct ScoreInput<'a> {
    pub width: usize,
    pub height: usize,
    pub rgb: &'a [u8],
    pub semantic: &'a [u8],
    pub task: TaskKind,
}

pub trait RelevanceScorer {
    fn name(&self) -> &'static str;
    /// One score per window of `g`, in window order, on a MineCLIP-logit-like scale (the fusion's
    /// sigmoid centre and gain are set for it).
    fn score(&mut self, input: &ScoreInput, g: &Geometry) -> Result<Vec<f32>>;
}

pub fn build(cfg: &AnnotatorConfig) -> Result<Box<dyn RelevanceScorer>> {
    Ok(match cfg.scorer.as_str() {
        "semantic" => Box::new(SemanticScorer::new(cfg)),
        "torchscript" => Box::new(TorchScriptScorer::load(&cfg.torchscript_path, cfg.text_max_tokens)?),
        other => anyhow::bail!("unknown annotator.scorer {other:?}"),
    })
}
