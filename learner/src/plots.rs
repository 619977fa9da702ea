//! The learner's curves as PNG files under <run dir>/plots, redrawn at every checkpoint.

use anyhow::{bail, Context};
use common::metrics::{plot, plot_runs, Figure};
use std::path::{Path, PathBuf};

fn figure(title: &str, file: &str, names: &[&str]) -> Figure {
    kind_figure("train", title, file, names)
}

fn kind_figure(kind: &str, title: &str, file: &str, names: &[&str]) -> Figure {
    Figure {
        title: title.into(),
        file: file.into(),
        series: names.iter().map(|n| (kind.to_string(), n.to_string())).collect(),
        ema: Some(0.9),
    }
}

/// `learner plots`: the curves of a run that may have stopped; a run dir without metrics is an error.
pub fn redraw(run_dir: &Path) -> anyhow::Result<()> {
    if !run_dir.join("metrics").join(common::metrics::JSONL_NAME).is_file() {
        anyhow::bail!("{} has no metrics/{}: not a run dir, or no update was made yet", run_dir.display(), common::metrics::JSONL_NAME);
    }
    draw(run_dir);
    tracing::info!(dir = %run_dir.join("plots").display(), "curves drawn");
    Ok(())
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
    // Episode outcomes against env steps (written by the episode writer).
    let episodes = [
        kind_figure("episode", "Success rate (EMA over episodes)", "success.png", &["success"]),
        kind_figure("episode", "Episode returns", "returns.png", &["return", "shaping_return"]),
        kind_figure("episode", "Jump frequency (share of steps with a jump flag)", "jump_frequency.png", &["jump_frequency"]),
        kind_figure("episode", "Δ′ labels of resolved pairs (mean per episode)", "delta_labels.png", &["delta_label_mean"]),
    ];
    let dir = crate::writer::episode_metrics_dir(run_dir);
    if dir.join(common::metrics::JSONL_NAME).exists() {
        if let Err(e) = plot(&dir, &run_dir.join("plots"), &episodes) {
            tracing::warn!("could not draw the episode plots: {e:#}");
        }
    }
    // Each actor's P_thresh against its own env steps (the actors write these, one dir each).
    let actors = actor_dirs(run_dir);
    if !actors.is_empty() {
        let fig = kind_figure("actor", "Jump threshold P_thresh per actor (x: the actor's env steps)", "jump_threshold.png", &["jump_threshold"]);
        if let Err(e) = plot_runs(&actors, &Figure { ema: None, ..fig }, &run_dir.join("plots")) {
            tracing::warn!("could not draw the jump thresholds: {e:#}");
        }
    }
}

/// `(actor-K, its metrics dir)` for every actor that has logged an episode, in id order.
fn actor_dirs(run_dir: &Path) -> Vec<(String, PathBuf)> {
    let Ok(entries) = std::fs::read_dir(common::metrics::actors_metrics_dir(run_dir)) else {
        return Vec::new();
    };
    let mut dirs: Vec<(u32, PathBuf)> = entries
        .filter_map(|e| {
            let e = e.ok()?;
            let id = e.file_name().to_str()?.strip_prefix("actor-")?.parse().ok()?;
            e.path().join(common::metrics::JSONL_NAME).is_file().then(|| (id, e.path()))
        })
        .collect();
    dirs.sort();
    dirs.into_iter().map(|(id, p)| (format!("actor-{id}"), p)).collect()
}

/// `learner compare`: one series of several runs in one PNG.
pub fn compare(runs: &[(String, PathBuf)], metric: &str, title: &str, out: &Path) -> anyhow::Result<()> {
    let Some((kind, name)) = metric.split_once('/') else {
        bail!("--metric {metric:?}: expected KIND/NAME, e.g. episode/success");
    };
    let dirs: Vec<(String, PathBuf)> = runs
        .iter()
        .map(|(label, run)| {
            let dir = if kind == "episode" { crate::writer::episode_metrics_dir(run) } else { run.join("metrics") };
            (label.clone(), dir)
        })
        .collect();
    let file = out.file_name().and_then(|f| f.to_str()).with_context(|| format!("--out {}: not a file name", out.display()))?;
    let fig = kind_figure(kind, title, file, &[name]);
    let dir = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let written = plot_runs(&dirs, &fig, dir)?;
    tracing::info!(file = %written.display(), runs = runs.len(), "comparison drawn");
    Ok(())
}
