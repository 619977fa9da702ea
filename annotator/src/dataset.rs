//! The annotator's files: collected frames and their annotations as MCAP, in the project's style
//! (foxglove.CompressedImage JSON messages with PNG data, readable in Foxglove), one file per part
//! of `annotator.part_frames` frames so collect and annotate resume part by part.
//!
//! `<run>/annotator/<task>/<split>/frames-PPPP.mcap`: `/frame` (RGB PNG at render resolution),
//! `/semantic` (8-bit PNG of world class ids, labels only), `/meta` (JSON [`FrameMeta`]).
//! `<run>/annotator/<task>/<split>/labels-PPPP.mcap`: `/affordance` (8-bit PNG, map × 255), `/meta`.

use anyhow::{bail, Context, Result};
use base64::Engine;
use image::{ExtendedColorType, ImageEncoder};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use world::TaskKind;

pub const IMAGE_SCHEMA_NAME: &str = "foxglove.CompressedImage";
const IMAGE_SCHEMA: &str = r#"{"title":"foxglove.CompressedImage","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},"frame_id":{"type":"string"},"data":{"type":"string","contentEncoding":"base64"},"format":{"type":"string"}}}"#;
const META_SCHEMA: &str = r#"{"title":"lsi.AnnotatorFrame","type":"object","properties":{"task":{"type":"string"},"split":{"type":"string"},"part":{"type":"integer"},"index":{"type":"integer"},"seed":{"type":"integer"},"step":{"type":"integer"},"width":{"type":"integer"},"height":{"type":"integer"}}}"#;
/// Log time of frame 0 of every file (2025-01-01), one frame per 50 ms.
const EPOCH_NS: u64 = 1_735_689_600 * 1_000_000_000;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Heldout,
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Heldout => "heldout",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameMeta {
    pub task: String,
    pub split: Split,
    pub part: u32,
    pub index: u32,
    /// World seed of the episode and the random agent's step in it.
    pub seed: u64,
    pub step: u32,
    pub width: u32,
    pub height: u32,
}

#[derive(Clone, Debug)]
pub struct Sample {
    pub meta: FrameMeta,
    pub rgb: Vec<u8>,
    pub semantic: Vec<u8>,
}

#[derive(Clone, Debug)]
pub struct Label {
    pub meta: FrameMeta,
    /// H×W, map × 255 rounded.
    pub map: Vec<u8>,
}

/// Where everything of the annotator lives under the run dir.
#[derive(Clone, Debug)]
pub struct Layout {
    pub root: PathBuf,
}

impl Layout {
    pub fn new(run_dir: &Path) -> Self {
        Self { root: run_dir.join("annotator") }
    }
    pub fn split_dir(&self, task: TaskKind, split: Split) -> PathBuf {
        self.root.join(task.name()).join(split.name())
    }
    pub fn frames(&self, task: TaskKind, split: Split, part: usize) -> PathBuf {
        self.split_dir(task, split).join(format!("frames-{part:04}.mcap"))
    }
    pub fn labels(&self, task: TaskKind, split: Split, part: usize) -> PathBuf {
        self.split_dir(task, split).join(format!("labels-{part:04}.mcap"))
    }
    pub fn unet_dir(&self) -> PathBuf {
        self.root.join("unet")
    }
    pub fn eval_dir(&self) -> PathBuf {
        self.root.join("eval")
    }
    /// Parts of `split` that have both frames and labels, in order.
    pub fn labelled_parts(&self, task: TaskKind, split: Split) -> Vec<usize> {
        (0..).take_while(|&p| self.frames(task, split, p).is_file()).filter(|&p| self.labels(task, split, p).is_file()).collect()
    }
}

#[derive(Serialize, Deserialize)]
struct Time {
    sec: u64,
    nsec: u32,
}

#[derive(Serialize, Deserialize)]
struct ImageMsg {
    timestamp: Time,
    frame_id: String,
    data: String,
    format: String,
}

fn png(data: &[u8], w: u32, h: u32, colour: ExtendedColorType) -> Result<String> {
    let mut buf = Vec::new();
    image::codecs::png::PngEncoder::new(&mut buf).write_image(data, w, h, colour)?;
    Ok(base64::engine::general_purpose::STANDARD.encode(buf))
}

fn unpng(msg: &[u8]) -> Result<(Vec<u8>, u32, u32)> {
    let m: ImageMsg = serde_json::from_slice(msg)?;
    let bytes = base64::engine::general_purpose::STANDARD.decode(m.data)?;
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)?;
    let (w, h) = (img.width(), img.height());
    let raw = match img {
        image::DynamicImage::ImageLuma8(i) => i.into_raw(),
        image::DynamicImage::ImageRgb8(i) => i.into_raw(),
        other => bail!("unexpected PNG colour type {:?}", other.color()),
    };
    Ok((raw, w, h))
}

/// Writes atomically (a temporary name, then rename), so a part either exists whole or not at all.
fn write_mcap(path: &Path, items: &[(&FrameMeta, Vec<(&str, &[u8], ExtendedColorType)>)]) -> Result<()> {
    std::fs::create_dir_all(path.parent().expect("a part has a directory"))?;
    let tmp = path.with_extension(format!("mcap.{}.tmp", std::process::id()));
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?);
        let opts = mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).library("ls-imagine-annotator");
        let mut m = mcap::Writer::with_options(file, opts)?;
        let image = m.add_schema(IMAGE_SCHEMA_NAME, "jsonschema", IMAGE_SCHEMA.as_bytes())?;
        let meta_schema = m.add_schema("lsi.AnnotatorFrame", "jsonschema", META_SCHEMA.as_bytes())?;
        let none = BTreeMap::new();
        let meta_ch = m.add_channel(meta_schema, "/meta", "json", &none)?;
        let mut channels: BTreeMap<String, u16> = BTreeMap::new();
        for (meta, images) in items {
            let time = EPOCH_NS + meta.index as u64 * 50_000_000;
            let header = |channel_id| mcap::records::MessageHeader { channel_id, sequence: meta.index, log_time: time, publish_time: time };
            m.write_to_known_channel(&header(meta_ch), &serde_json::to_vec(meta)?)?;
            for (topic, data, colour) in images {
                let ch = match channels.get(*topic) {
                    Some(&c) => c,
                    None => {
                        let c = m.add_channel(image, topic, "json", &none)?;
                        channels.insert(topic.to_string(), c);
                        c
                    }
                };
                let msg = ImageMsg {
                    timestamp: Time { sec: time / 1_000_000_000, nsec: (time % 1_000_000_000) as u32 },
                    frame_id: topic.trim_start_matches('/').to_string(),
                    data: png(data, meta.width, meta.height, *colour)?,
                    format: "png".into(),
                };
                m.write_to_known_channel(&header(ch), &serde_json::to_vec(&msg)?)?;
            }
        }
        m.finish()?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

/// Messages of a file grouped per frame: its meta, then its images by topic.
fn read_mcap(path: &Path) -> Result<Vec<(FrameMeta, BTreeMap<String, Vec<u8>>)>> {
    let buf = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut out: Vec<(FrameMeta, BTreeMap<String, Vec<u8>>)> = Vec::new();
    for msg in mcap::MessageStream::new(&buf)? {
        let msg = msg.with_context(|| format!("{} is not a readable MCAP file", path.display()))?;
        if msg.channel.topic == "/meta" {
            out.push((serde_json::from_slice(&msg.data)?, BTreeMap::new()));
        } else {
            let (raw, w, h) = unpng(&msg.data)?;
            let (meta, images) = out.last_mut().with_context(|| format!("{}: an image before any /meta", path.display()))?;
            if (w, h) != (meta.width, meta.height) {
                bail!("{}: {} of frame {} is {w}×{h}, its meta says {}×{}", path.display(), msg.channel.topic, meta.index, meta.width, meta.height);
            }
            images.insert(msg.channel.topic.clone(), raw);
        }
    }
    Ok(out)
}

pub fn write_frames(path: &Path, samples: &[Sample]) -> Result<()> {
    let items: Vec<_> = samples
        .iter()
        .map(|s| (&s.meta, vec![("/frame", &s.rgb[..], ExtendedColorType::Rgb8), ("/semantic", &s.semantic[..], ExtendedColorType::L8)]))
        .collect();
    write_mcap(path, &items)
}

pub fn read_frames(path: &Path) -> Result<Vec<Sample>> {
    read_mcap(path)?
        .into_iter()
        .map(|(meta, mut images)| {
            let rgb = images.remove("/frame").with_context(|| format!("{}: frame {} has no /frame", path.display(), meta.index))?;
            let semantic = images.remove("/semantic").with_context(|| format!("{}: frame {} has no /semantic", path.display(), meta.index))?;
            Ok(Sample { meta, rgb, semantic })
        })
        .collect()
}

pub fn write_labels(path: &Path, labels: &[Label]) -> Result<()> {
    let items: Vec<_> = labels.iter().map(|l| (&l.meta, vec![("/affordance", &l.map[..], ExtendedColorType::L8)])).collect();
    write_mcap(path, &items)
}

pub fn read_labels(path: &Path) -> Result<Vec<Label>> {
    read_mcap(path)?
        .into_iter()
        .map(|(meta, mut images)| {
            let map = images.remove("/affordance").with_context(|| format!("{}: frame {} has no /affordance", path.display(), meta.index))?;
            Ok(Label { meta, map })
        })
        .collect()
}

/// The frames of one labelled part with their labels, paired (checked by index).
pub fn read_labelled_part(layout: &Layout, task: TaskKind, split: Split, part: usize) -> Result<Vec<(Sample, Label)>> {
    let frames = read_frames(&layout.frames(task, split, part))?;
    let labels = read_labels(&layout.labels(task, split, part))?;
    if frames.len() != labels.len() || frames.iter().zip(&labels).any(|(f, l)| f.meta.index != l.meta.index) {
        bail!("{}: labels do not match the frames (re-run annotate)", layout.labels(task, split, part).display());
    }
    Ok(frames.into_iter().zip(labels).collect())
}

pub fn to_u8(map: &[f32]) -> Vec<u8> {
    map.iter().map(|&v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_and_labels_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let meta = |i| FrameMeta { task: "log".into(), split: Split::Train, part: 0, index: i, seed: 7, step: i * 3, width: 5, height: 3 };
        let samples: Vec<Sample> = (0..3).map(|i| Sample { meta: meta(i), rgb: vec![i as u8 * 9; 45], semantic: vec![4; 15] }).collect();
        let p = dir.path().join("frames-0000.mcap");
        write_frames(&p, &samples).unwrap();
        let back = read_frames(&p).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!((back[2].meta.clone(), back[2].rgb.clone(), back[2].semantic.clone()), (meta(2), vec![18; 45], vec![4; 15]));
        let l = dir.path().join("labels-0000.mcap");
        write_labels(&l, &[Label { meta: meta(0), map: (0..15).collect() }]).unwrap();
        assert_eq!(read_labels(&l).unwrap()[0].map, (0..15).collect::<Vec<u8>>());
    }
}
