//! The `[annotator]` section: virtual exploration, the relevance scorer, the U-Net, the service.

use super::ConfigError;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AnnotatorConfig {
    /// "semantic" (default, privileged ground truth for labels) or "torchscript".
    pub scorer: String,
    /// TorchScript video-text model for the "torchscript" scorer.
    pub torchscript_path: String,
    /// Random-agent frames collected per task for annotation (paper: 2,000).
    pub frames_per_task: usize,
    /// Side of the U-Net's square input (paper preset 224, cpu 64).
    pub unet_input: usize,
    /// Requests answered in one forward pass at most, and how long the first waits for company.
    pub serve_max_batch: usize,
    pub serve_max_wait_us: u64,
}

impl Default for AnnotatorConfig {
    fn default() -> Self {
        Self {
            scorer: "semantic".into(),
            torchscript_path: String::new(),
            frames_per_task: 2000,
            unet_input: 64,
            serve_max_batch: 32,
            serve_max_wait_us: 2000,
        }
    }
}

impl AnnotatorConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !["semantic", "torchscript"].contains(&self.scorer.as_str()) {
            return Err(ConfigError(format!("annotator.scorer = {:?} is not allowed: one of semantic, torchscript", self.scorer)));
        }
        if self.scorer == "torchscript" && self.torchscript_path.is_empty() {
            return Err(ConfigError("annotator.torchscript_path is empty but annotator.scorer = \"torchscript\" needs a model file".into()));
        }
        if !(16..=1024).contains(&self.unet_input) || self.unet_input % 16 != 0 {
            return Err(ConfigError(format!("annotator.unet_input = {} is not allowed: a multiple of 16 between 16 and 1024", self.unet_input)));
        }
        if !(1..=1024).contains(&self.serve_max_batch) {
            return Err(ConfigError(format!("annotator.serve_max_batch = {} is not allowed: between 1 and 1024", self.serve_max_batch)));
        }
        Ok(())
    }
}
