//! Figures from `metrics.jsonl`, drawn with plotters into an RGB buffer and written as PNG.

use super::JSONL_NAME;
use anyhow::{bail, Context, Result};
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Width and height in pixels of every figure.
pub const FIGURE_SIZE: (u32, u32) = (1024, 640);

/// One PNG: `series` are `(kind, name)` pairs, plotted against step. `ema` is TensorBoard's
/// smoothing weight in `[0, 1)` (0.9 = heavy); when set, the raw curve is drawn faint behind the
/// smoothed one so outliers stay visible.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    /// File name inside `out_dir`, e.g. "loss.png".
    pub file: String,
    pub series: Vec<(String, String)>,
    pub ema: Option<f64>,
}

/// plotters' ab_glyph backend only knows the fonts registered with it; embedding one keeps the
/// figures independent of what a machine has installed.
static FONT: &[u8] = include_bytes!("DejaVuSans.ttf");

fn register_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if !ok {
        bail!("the embedded font could not be parsed");
    }
    Ok(())
}

/// Reads `<metrics_dir>/metrics.jsonl` and writes one PNG per figure into `out_dir`, returning
/// their paths in the order of `figures`. When a resumed run logged a step again, the later
/// value wins, so a run restarted from an older checkpoint plots as one curve.
pub fn plot(metrics_dir: &Path, out_dir: &Path, figures: &[Figure]) -> Result<Vec<PathBuf>> {
    register_font()?;
    for f in figures {
        check(f)?;
    }
    let (path, text) = read_jsonl(metrics_dir)?;
    let wanted: Vec<&(String, String)> = figures.iter().flat_map(|f| &f.series).collect();
    let data = collect(&text, &wanted);
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let mut written = Vec::with_capacity(figures.len());
    for f in figures {
        let series: Vec<(String, Vec<(f64, f64)>)> = f
            .series
            .iter()
            .map(|key| {
                (
                    format!("{}/{}", key.0, key.1),
                    data.get(key).map(to_points).unwrap_or_default(),
                )
            })
            .collect();
        if series.iter().all(|(_, p)| p.is_empty()) {
            tracing::debug!(figure = %f.title, file = %path.display(), "no data for any series of this figure");
        }
        let out = out_dir.join(&f.file);
        draw(f, &series, &out).with_context(|| format!("drawing {}", out.display()))?;
        written.push(out);
    }
    Ok(written)
}

/// The same series from several runs in one figure, one colour per run, for an experiment's
/// runs side by side: `runs` are `(label, metrics_dir)`, `fig.series` holds the one series drawn.
/// A run that lacks the series is an error naming it: a comparison silently missing a run would
/// mislead.
pub fn plot_runs(runs: &[(String, PathBuf)], fig: &Figure, out_dir: &Path) -> Result<PathBuf> {
    register_font()?;
    check(fig)?;
    let [key] = fig.series.as_slice() else {
        bail!("figure {:?}: a comparison of runs draws one series, not {}", fig.title, fig.series.len());
    };
    if runs.is_empty() {
        bail!("figure {:?}: no runs to compare", fig.title);
    }
    let mut series = Vec::with_capacity(runs.len());
    for (label, dir) in runs {
        let (path, text) = read_jsonl(dir)?;
        let points = collect(&text, &[key]).get(key).map(to_points).unwrap_or_default();
        if points.is_empty() {
            bail!("run {label:?}: {} holds no {}/{} values", path.display(), key.0, key.1);
        }
        series.push((label.clone(), points));
    }
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let out = out_dir.join(&fig.file);
    draw(fig, &series, &out).with_context(|| format!("drawing {}", out.display()))?;
    Ok(out)
}

fn check(f: &Figure) -> Result<()> {
    if let Some(a) = f.ema {
        if !(0.0..1.0).contains(&a) {
            bail!("figure {:?}: ema weight {a} is outside [0, 1)", f.title);
        }
    }
    if f.file.is_empty() || f.file.contains(['/', '\\']) {
        bail!("figure {:?}: file {:?} must be a plain file name", f.title, f.file);
    }
    Ok(())
}

fn read_jsonl(metrics_dir: &Path) -> Result<(PathBuf, String)> {
    let path = metrics_dir.join(JSONL_NAME);
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok((path, text))
}

type Series = BTreeMap<u64, f64>;

/// Lines that do not parse (a torn tail) and `null` values (non-finite when logged) are skipped.
fn collect(text: &str, wanted: &[&(String, String)]) -> BTreeMap<(String, String), Series> {
    let mut data: BTreeMap<(String, String), Series> = BTreeMap::new();
    for line in text.lines() {
        let Ok(serde_json::Value::Object(rec)) = serde_json::from_str::<serde_json::Value>(line)
        else {
            continue;
        };
        let (Some(kind), Some(step)) = (
            rec.get("kind").and_then(|k| k.as_str()),
            rec.get("step").and_then(|s| s.as_u64()),
        ) else {
            continue;
        };
        for key in wanted.iter().filter(|k| k.0 == kind) {
            if let Some(v) = rec.get(&key.1).and_then(|v| v.as_f64()) {
                data.entry((*key).clone()).or_default().insert(step, v);
            }
        }
    }
    data
}

fn to_points(s: &Series) -> Vec<(f64, f64)> {
    s.iter().map(|(&step, &v)| (step as f64, v)).collect()
}

/// Debiased, as TensorBoard's: started from zero and divided by 1 − weightⁿ, so the first points
/// weigh as much as later ones (started from the first value, a curve stays near it for ~10
/// points: a run's first random episodes would look like its policy's).
fn ema(points: &[(f64, f64)], weight: f64) -> Vec<(f64, f64)> {
    let (mut acc, mut debias) = (0.0, 1.0);
    points
        .iter()
        .map(|&(x, y)| {
            acc = weight * acc + (1.0 - weight) * y;
            debias *= weight;
            (x, acc / (1.0 - debias))
        })
        .collect()
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn draw(fig: &Figure, series: &[(String, Vec<(f64, f64)>)], out: &Path) -> Result<()> {
    let (w, h) = FIGURE_SIZE;
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let (x_range, y_range) = ranges(series);
        // Enough decimals to tell ticks apart whether the values are losses or learning rates.
        let span = y_range.end - y_range.start;
        let decimals = (2.0 - span.log10().floor()).clamp(0.0, 8.0) as usize;
        let mut chart = ChartBuilder::on(&root)
            .caption(&fig.title, ("sans-serif", 28))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(80)
            .build_cartesian_2d(x_range, y_range)?;
        chart
            .configure_mesh()
            .x_desc("step")
            .x_label_formatter(&|x| compact(*x))
            .y_label_formatter(&|y| format!("{y:.decimals$}"))
            .label_style(("sans-serif", 15))
            .axis_desc_style(("sans-serif", 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()?;
        for (i, (label, points)) in series.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            let smoothed = match fig.ema {
                Some(a) if a > 0.0 => {
                    chart.draw_series(LineSeries::new(points.iter().copied(), color.mix(0.25)))?;
                    ema(points, a)
                }
                _ => points.clone(),
            };
            chart
                .draw_series(LineSeries::new(smoothed, color.stroke_width(2)))?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        root.present()?;
    }
    let img = image::RgbImage::from_raw(w, h, buf).expect("buffer sized for the figure");
    img.save_with_format(out, image::ImageFormat::Png)?;
    Ok(())
}

fn ranges(series: &[(String, Vec<(f64, f64)>)]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let pts = || series.iter().flat_map(|(_, p)| p.iter());
    let bounds = |vals: Vec<f64>| -> std::ops::Range<f64> {
        let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() {
            return 0.0..1.0;
        }
        // A flat series (or a single point) still needs an axis with some extent.
        let pad = if hi > lo {
            (hi - lo) * 0.05
        } else {
            lo.abs().max(1.0) * 0.05
        };
        (lo - pad)..(hi + pad)
    };
    let x = bounds(pts().map(|p| p.0).collect());
    let x = x.start.max(0.0)..x.end;
    (x, bounds(pts().map(|p| p.1).collect()))
}

/// Step counts reach millions; "1.5M" fits under a tick where "1500000" collides with its neighbours.
fn compact(x: f64) -> String {
    let a = x.abs();
    let (v, unit, digits) = if a >= 1e9 {
        (x / 1e9, "G", 3)
    } else if a >= 1e6 {
        (x / 1e6, "M", 2)
    } else if a >= 1e4 {
        (x / 1e3, "k", 1)
    } else {
        (x, "", 0)
    };
    let s = format!("{v:.digits$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.')
    } else {
        &s
    };
    format!("{s}{unit}")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::MetricsLog;

    #[test]
    fn metrics_plot_two_series_png_is_right_size_and_not_blank() {
        let dir = tempfile::tempdir().unwrap();
        let mut log = MetricsLog::open(dir.path()).unwrap();
        for step in 0..200u64 {
            let t = step as f64;
            let noise = ((t * 12.9898).sin() * 43758.5453).fract() * 0.2;
            log.log(
                "train",
                step * 1000,
                &[
                    ("loss", 2.0 * (-t / 60.0).exp() + noise),
                    ("entropy", 1.0 - t / 400.0),
                ],
            )
            .unwrap();
            if step % 20 == 0 {
                log.log("eval", step * 1000, &[("return", t / 100.0)])
                    .unwrap();
            }
        }
        log.flush().unwrap();
        let out = dir.path().join("figs");
        let figs = [
            Figure {
                title: "Training loss and entropy".into(),
                file: "train.png".into(),
                series: vec![
                    ("train".into(), "loss".into()),
                    ("train".into(), "entropy".into()),
                ],
                ema: Some(0.9),
            },
            Figure {
                title: "Eval".into(),
                file: "eval.png".into(),
                series: vec![("eval".into(), "return".into())],
                ema: None,
            },
        ];
        let written = plot(dir.path(), &out, &figs).unwrap();
        assert_eq!(written, vec![out.join("train.png"), out.join("eval.png")]);
        for p in &written {
            let img = image::open(p).unwrap().to_rgb8();
            assert_eq!(img.dimensions(), FIGURE_SIZE);
            let bg = *img.get_pixel(0, 0);
            assert_eq!(bg, image::Rgb([255, 255, 255]));
            let differing = img.pixels().filter(|&&px| px != bg).count();
            assert!(
                differing > 2000,
                "{}: only {differing} non-background pixels",
                p.display()
            );
        }
        // Both series of the first figure are drawn, in their own colours.
        let img = image::open(&written[0]).unwrap().to_rgb8();
        for c in &COLORS[..2] {
            let n = img.pixels().filter(|px| px.0 == [c.0, c.1, c.2]).count();
            assert!(n > 100, "colour {c:?} has only {n} pixels");
        }
        // For looking at the figure and feeding the event file to TensorBoard's reader by hand.
        if let Ok(keep) = std::env::var("METRICS_KEEP_DIR") {
            let keep = Path::new(&keep);
            std::fs::create_dir_all(keep).unwrap();
            std::fs::copy(&written[0], keep.join("train.png")).unwrap();
            std::fs::copy(
                log.event_file(),
                keep.join(log.event_file().file_name().unwrap()),
            )
            .unwrap();
        }
    }

    #[test]
    fn metrics_plot_later_step_wins_and_nulls_skip() {
        let text = [
            r#"{"step":1,"time":1.0,"kind":"train","loss":1.0}"#,
            r#"{"step":2,"time":2.0,"kind":"train","loss":null}"#,
            r#"{"step":3,"time":3.0,"kind":"train","loss":3.0}"#,
            r#"{"step":2,"time":4.0,"kind":"train","loss":2.5}"#,
            r#"{"step":2,"time":4.0,"kind":"eval","loss":9.0}"#,
            r#"{"step":4,"ti"#,
        ]
        .join("\n");
        let key = ("train".to_string(), "loss".to_string());
        let data = collect(&text, &[&key]);
        assert_eq!(
            to_points(&data[&key]),
            vec![(1.0, 1.0), (2.0, 2.5), (3.0, 3.0)]
        );
    }

    #[test]
    fn metrics_ema_and_bad_figures() {
        assert_eq!(
            ema(&[(0.0, 1.0), (1.0, 3.0), (2.0, 3.0)], 0.5),
            // (0.5·1)/0.5, (0.25·1 + 0.5·3)/0.75, (0.125·1 + 0.25·3 + 0.5·3)/0.875
            vec![(0.0, 1.0), (1.0, 1.75 / 0.75), (2.0, 2.375 / 0.875)]
        );
        let dir = tempfile::tempdir().unwrap();
        MetricsLog::open(dir.path()).unwrap().flush().unwrap();
        let fig = |file: &str, ema| Figure {
            title: "t".into(),
            file: file.into(),
            series: vec![],
            ema,
        };
        assert!(plot(dir.path(), dir.path(), &[fig("a.png", Some(1.0))]).is_err());
        assert!(plot(dir.path(), dir.path(), &[fig("../a.png", None)]).is_err());
        // An empty figure still renders, so a dashboard never points at a missing file.
        let p = plot(dir.path(), dir.path(), &[fig("empty.png", None)]).unwrap();
        assert_eq!(image::open(&p[0]).unwrap().width(), FIGURE_SIZE.0);
        assert_eq!(compact(1_500_000.0), "1.5M");
        assert_eq!(compact(20_000.0), "20k");
        assert_eq!(compact(999.0), "999");
    }

    #[test]
    fn metrics_plot_runs_one_colour_per_run_and_a_missing_series_names_the_run() {
        let dir = tempfile::tempdir().unwrap();
        let mut runs = Vec::new();
        for (i, rate) in [0.2, 0.8].into_iter().enumerate() {
            let d = dir.path().join(format!("run{i}"));
            let mut log = MetricsLog::open(&d).unwrap();
            for step in 0..60u64 {
                log.log("episode", step * 500, &[("success", f64::from(u8::from((step as f64 * rate).fract() < rate)))]).unwrap();
            }
            log.flush().unwrap();
            runs.push((format!("run {i}"), d));
        }
        let fig = Figure { title: "Success".into(), file: "success.png".into(), series: vec![("episode".into(), "success".into())], ema: Some(0.8) };
        let out = plot_runs(&runs, &fig, &dir.path().join("cmp")).unwrap();
        let img = image::open(&out).unwrap().to_rgb8();
        for c in &COLORS[..2] {
            let n = img.pixels().filter(|px| px.0 == [c.0, c.1, c.2]).count();
            assert!(n > 100, "colour {c:?} (one run) has only {n} pixels");
        }
        let other = Figure { series: vec![("episode".into(), "return".into())], ..fig.clone() };
        let e = plot_runs(&runs, &other, dir.path()).unwrap_err().to_string();
        assert!(e.contains("run 0") && e.contains("episode/return"), "{e}");
        let two = Figure { series: vec![("episode".into(), "success".into()); 2], ..fig };
        assert!(plot_runs(&runs, &two, dir.path()).is_err());
        assert!(plot_runs(&[], &other, dir.path()).is_err());
    }
}
