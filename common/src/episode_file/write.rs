use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Metadata};

use super::json::{self, ImageOut, StepOut};
use super::layout::long_as_short;
use super::{log_time, topic, EpisodeData, EpisodeFileError};
use crate::tuple::ShortTuple;

pub(super) fn validate(ep: &EpisodeData) -> Result<(), String> {
    let first = ep.steps.first().ok_or("no steps")?.key;
    for (i, t) in ep.steps.iter().enumerate() {
        let want = first.step as u64 + i as u64;
        if (t.key.actor, t.key.episode, t.key.step as u64) != (first.actor, first.episode, want) {
            return Err(format!("step {i} has key {:?}, expected step {want} of the first step's episode", t.key));
        }
    }
    let last = first.step as u64 + ep.steps.len() as u64 - 1;
    let mut prev = None;
    for l in &ep.long {
        let k = l.key;
        if (k.actor, k.episode) != (first.actor, first.episode) || (k.step as u64) < first.step as u64 || k.step as u64 > last {
            return Err(format!("long tuple {k:?} is not attached to a step of the episode"));
        }
        if prev.is_some_and(|p| p >= k.step) {
            return Err(format!("long tuples not sorted by step, or two on step {}", k.step));
        }
        prev = Some(k.step);
    }
    Ok(())
}

/// Writes `ep` to `path` atomically: readers see either no file or the whole one.
pub fn write_episode(path: &Path, ep: &EpisodeData) -> Result<(), EpisodeFileError> {
    validate(ep).map_err(|what| EpisodeFileError::Invalid { path: path.to_path_buf(), what })?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    // Not ending in .mcap, so list_episodes never picks up a half-written file.
    let tmp = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let result = write_to(&tmp, ep).and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|source| EpisodeFileError::Io { path: path.to_path_buf(), source })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn write_to(tmp: &Path, ep: &EpisodeData) -> Result<(), EpisodeFileError> {
    let io = |source| EpisodeFileError::Io { path: tmp.to_path_buf(), source };
    let file = File::create(tmp).map_err(io)?;
    let mut w = BufWriter::new(file);
    write_mcap(&mut w, ep).map_err(|source| match source {
        mcap::McapError::Io(e) => io(e),
        source => EpisodeFileError::Mcap { path: tmp.to_path_buf(), source },
    })?;
    let file = w.into_inner().map_err(|e| io(e.into_error()))?;
    file.sync_all().map_err(io)
}

struct Channels {
    obs: u16,
    affordance: u16,
    step: u16,
}

fn write_mcap<W: Write + Seek>(w: W, ep: &EpisodeData) -> mcap::McapResult<()> {
    let opts = mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).library("ls-imagine");
    let mut m = mcap::Writer::with_options(w, opts)?;
    let image = m.add_schema(json::IMAGE_SCHEMA_NAME, "jsonschema", json::IMAGE_SCHEMA.as_bytes())?;
    let step = m.add_schema(json::STEP_SCHEMA_NAME, "jsonschema", json::STEP_SCHEMA.as_bytes())?;
    let none = BTreeMap::new();
    let short = Channels {
        obs: m.add_channel(image, topic::OBS, "json", &none)?,
        affordance: m.add_channel(image, topic::AFFORDANCE, "json", &none)?,
        step: m.add_channel(step, topic::STEP, "json", &none)?,
    };
    let long = Channels {
        obs: m.add_channel(image, topic::LONG_OBS, "json", &none)?,
        affordance: m.add_channel(image, topic::LONG_AFFORDANCE, "json", &none)?,
        step: m.add_channel(step, topic::LONG_STEP, "json", &none)?,
    };
    let key = ep.steps[0].key;
    let info = [
        ("actor", key.actor.to_string()),
        ("episode", key.episode.to_string()),
        ("first_step", key.step.to_string()),
        ("steps", ep.steps.len().to_string()),
        ("long", ep.long.len().to_string()),
        ("format_version", "1".to_string()),
    ];
    let metadata = info.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
    m.write_metadata(&Metadata { name: "lsi.episode".into(), metadata })?;

    let mut pending = ep.long.iter().peekable();
    for t in &ep.steps {
        write_tuple(&mut m, &short, t)?;
        if let Some(l) = pending.next_if(|l| l.key.step == t.key.step) {
            write_tuple(&mut m, &long, long_as_short(l))?;
        }
    }
    m.finish()?;
    Ok(())
}

/// The step message first, so a linear reader meets a step's scalars before its images.
fn write_tuple<W: Write + Seek>(m: &mut mcap::Writer<W>, ch: &Channels, t: &ShortTuple) -> mcap::McapResult<()> {
    let time = log_time(t.key.step);
    let header = |channel_id| MessageHeader { channel_id, sequence: t.key.step, log_time: time, publish_time: time };
    let step = serde_json::to_vec(&StepOut::new(t)).expect("plain struct serialises");
    m.write_to_known_channel(&header(ch.step), &step)?;
    for (channel, pixels, frame_id) in [(ch.obs, &t.obs[..], "camera"), (ch.affordance, &t.affordance[..], "affordance")] {
        let data = json::encode_png(pixels).map_err(|e| mcap::McapError::Io(std::io::Error::other(e)))?;
        let msg = ImageOut { timestamp: json::Time::from_ns(time), frame_id, data, format: "png" };
        m.write_to_known_channel(&header(channel), &serde_json::to_vec(&msg).expect("plain struct serialises"))?;
    }
    Ok(())
}
