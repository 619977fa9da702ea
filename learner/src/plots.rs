//! The learner's curves as PNG files under <run dir>/plots, redrawn at every checkpoint.

use common::metrics::{plot, Figure};
use std::path::Path;

fn figure(title: &str, file: &str, names: &[&str]) -> Figure {
    Figure {
        title: title.into(),
        file: file.into(),
        series: names.iter().map(|n| ("train".to_string(), n.to_string())).collect(),
        ema: Some(0.9),
    }
}

/// Draw the main training curves; a failure is logged, never fatal (plots are for people).
pub fn draw(run_dir: &Path) {
    let figures = [
        figure("World-model losses", "world_model.png", &["image_loss", "map_loss", "reward_loss", "end_loss", "jump_loss"]),
        figure("KL", "kl.png", &["kl_dyn", "kl_rep"]),
        figure("Long-term branch", "long_term.png", &["long_loss", "delta_loss", "g_loss", "delta_abs_err"]),
        figure("Behaviour", "behaviour.png", &["return_mean", "value_mean", "actor_entropy"]),
        figure("Imagination: jumps and Δ̂", "jumps.png", &["jump_rate", "imag_delta_mean"]),
    ];
    if let Err(e) = plot(&run_dir.join("metrics"), &run_dir.join("plots"), &figures) {
        tracing::warn!("could not draw the plots: {e:#}");
    }
}
