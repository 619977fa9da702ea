//! The `annotate` command: every collected frame → its affordance map by virtual exploration.

use crate::dataset::{self, Label, Layout, Sample, Split};
use crate::explore::Geometry;
use crate::fuse::{self, FuseParams};
use crate::progress;
use crate::scorer::{self, RelevanceScorer, ScoreInput};
use anyhow::Result;
use common::config::{AnnotatorConfig, Config};
use world::TaskKind;

/// Virtual exploration with one scorer; geometry is cached per frame size.
pub struct Annotator {
    scorer: Box<dyn RelevanceScorer>,
    params: FuseParams,
    cfg: AnnotatorConfig,
    geometry: Option<Geometry>,
    /// Zoom clips scored so far (what a video-text scorer's cost goes by).
    clips: usize,
}

impl Annotator {
    pub fn new(cfg: &AnnotatorConfig) -> Result<Self> {
        Ok(Self::with_scorer(cfg, scorer::build(cfg)?))
    }

    pub fn with_scorer(cfg: &AnnotatorConfig, scorer: Box<dyn RelevanceScorer>) -> Self {
        Self { scorer, params: FuseParams::new(cfg), cfg: cfg.clone(), geometry: None, clips: 0 }
    }

    pub fn clips_scored(&self) -> usize {
        self.clips
    }

    /// The map in [0, 1], H×W.
    pub fn annotate(&mut self, input: &ScoreInput) -> Result<Vec<f32>> {
        if self.geometry.as_ref().is_none_or(|g| (g.width, g.height) != (input.width, input.height)) {
            self.geometry = Some(Geometry::new(input.width, input.height, &self.cfg));
        }
        let g = self.geometry.as_ref().expect("just set");
        let scores = match self.cfg.fine_top_k {
            k if k > 0 => coarse_to_fine(self.scorer.as_mut(), input, g, k, &mut self.clips)?,
            _ => {
                self.clips += g.windows.len();
                self.scorer.score(input, g)?
            }
        };
        Ok(fuse::fuse(&scores, g, &self.params))
    }

    pub fn annotate_sample(&mut self, task: TaskKind, s: &Sample) -> Result<Vec<f32>> {
        let input = ScoreInput { width: s.meta.width as usize, height: s.meta.height as usize, rgb: &s.rgb, semantic: &s.semantic, task };
        self.annotate(&input)
    }
}

/// Scores of every window of `g`: the first level's all scored, the fine level's scored where
/// they overlap one of the `k` best first-level windows and elsewhere taken from the first-level
/// window nearest them (annotator.fine_top_k).
fn coarse_to_fine(scorer: &mut dyn RelevanceScorer, input: &ScoreInput, g: &Geometry, k: usize, clips: &mut usize) -> Result<Vec<f32>> {
    let first: Vec<usize> = (0..g.first_level).collect();
    let coarse = scorer.score(input, &g.subset(&first))?;
    anyhow::ensure!(coarse.len() == first.len(), "the {} scorer returned {} scores for {} windows", scorer.name(), coarse.len(), first.len());
    let mut best = first;
    // Ties (a frame without a target scores every window the same) keep the grid's order.
    best.sort_by(|&a, &b| coarse[b].total_cmp(&coarse[a]));
    let best = &best[..k.min(best.len())];
    let (refine, rest): (Vec<usize>, Vec<usize>) = (g.first_level..g.windows.len()).partition(|&f| best.iter().any(|&c| g.windows[c].overlaps(&g.windows[f])));
    let fine = scorer.score(input, &g.subset(&refine))?;
    anyhow::ensure!(fine.len() == refine.len(), "the {} scorer returned {} scores for {} windows", scorer.name(), fine.len(), refine.len());
    *clips += g.first_level + fine.len();
    let mut scores = coarse;
    scores.resize(g.windows.len(), 0.0);
    for (&f, &s) in refine.iter().zip(&fine) {
        scores[f] = s;
    }
    for f in rest {
        let near = (0..g.first_level).min_by_key(|&c| g.windows[c].centre_dist2(&g.windows[f])).expect("a first level");
        scores[f] = scores[near];
    }
    Ok(scores)
}

/// Labels every collected part that has none yet.
pub fn annotate(cfg: &Config, tasks: &[TaskKind]) -> Result<()> {
    let layout = Layout::new(&cfg.run.dir);
    let mut ann = Annotator::new(&cfg.annotator)?;
    for &task in tasks {
        for split in [Split::Train, Split::Heldout] {
            let parts: Vec<usize> = (0..).take_while(|&p| layout.frames(task, split, p).is_file()).collect();
            if parts.is_empty() {
                tracing::warn!(%task, split = split.name(), "no collected frames: run `annotator collect` first");
                continue;
            }
            let todo: Vec<usize> = parts.iter().copied().filter(|&p| !layout.labels(task, split, p).is_file()).collect();
            let bar = progress::bar((todo.len() * cfg.annotator.part_frames) as u64, &format!("annotate {task}/{}", split.name()));
            let t0 = std::time::Instant::now();
            let mut n = 0usize;
            for p in todo {
                let samples = dataset::read_frames(&layout.frames(task, split, p))?;
                let mut labels = Vec::with_capacity(samples.len());
                for s in &samples {
                    let map = ann.annotate_sample(task, s)?;
                    labels.push(Label { meta: s.meta.clone(), map: dataset::to_u8(&map) });
                    bar.inc(1);
                    n += 1;
                }
                dataset::write_labels(&layout.labels(task, split, p), &labels)?;
            }
            bar.finish();
            let ms = if n > 0 { t0.elapsed().as_secs_f64() * 1e3 / n as f64 } else { 0.0 };
            tracing::info!(%task, split = split.name(), frames = n, ms_per_frame = format!("{ms:.2}"), scorer = ann.scorer.name(), "annotated");
        }
    }
    Ok(())
}
