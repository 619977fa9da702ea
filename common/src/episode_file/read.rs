use std::collections::BTreeMap;
use std::path::Path;

use super::json::{self, ImageIn, StepIn};
use super::{topic, write::validate, EpisodeData, EpisodeFileError};
use crate::tuple::ShortTuple;

const STEP: u8 = 1;
const OBS: u8 = 2;
const AFFORDANCE: u8 = 4;

/// Every topic a reader needs: whether it belongs to the long-term tuples, and which part of the
/// tuple it carries.
const TOPICS: [(&str, bool, u8); 6] = [
    (topic::STEP, false, STEP),
    (topic::OBS, false, OBS),
    (topic::AFFORDANCE, false, AFFORDANCE),
    (topic::LONG_STEP, true, STEP),
    (topic::LONG_OBS, true, OBS),
    (topic::LONG_AFFORDANCE, true, AFFORDANCE),
];

/// Tuples being assembled from their three messages, by step, with a mask of the parts seen.
/// Long-term tuples are assembled as short ones: the two share their layout.
#[derive(Default)]
struct Parts {
    tuples: BTreeMap<u32, (Box<ShortTuple>, u8)>,
}

impl Parts {
    fn part(&mut self, path: &Path, topic: &str, step: u32, part: u8) -> Result<&mut ShortTuple, EpisodeFileError> {
        let (t, seen) = self.tuples.entry(step).or_insert_with(|| (Box::new(bytemuck::Zeroable::zeroed()), 0));
        if *seen & part != 0 {
            return Err(bad(path, topic, step, "a second message for this step".into()));
        }
        *seen |= part;
        Ok(t)
    }

    /// The tuples in step order, once every one has its three parts; `consecutive` also requires
    /// the steps to follow each other.
    fn finish(self, path: &Path, long: bool, consecutive: bool) -> Result<Vec<ShortTuple>, EpisodeFileError> {
        let mut out = Vec::with_capacity(self.tuples.len());
        let mut expected: Option<u32> = None;
        for (step, (t, seen)) in self.tuples {
            if let Some(&(topic, ..)) = TOPICS.iter().find(|&&(_, l, part)| l == long && seen & part == 0) {
                return Err(EpisodeFileError::MissingPart { path: path.into(), topic, step });
            }
            if let Some(e) = expected.filter(|&e| consecutive && e != step) {
                return Err(EpisodeFileError::StepOutOfOrder { path: path.into(), topic: topic::STEP, expected: e, got: step });
            }
            expected = step.checked_add(1);
            out.push(*t);
        }
        Ok(out)
    }
}

fn bad(path: &Path, topic: &str, step: u32, what: String) -> EpisodeFileError {
    EpisodeFileError::BadMessage { path: path.into(), topic: topic.into(), step, what }
}

/// Reads an episode written by [`super::write_episode`], every field as it was written. Topics
/// it does not know are skipped, so a file that other tools annotated still loads.
pub fn read_episode(path: &Path) -> Result<EpisodeData, EpisodeFileError> {
    let buf = std::fs::read(path).map_err(|source| EpisodeFileError::Io { path: path.into(), source })?;
    if !buf.starts_with(mcap::MAGIC) {
        return Err(EpisodeFileError::NotMcap { path: path.into() });
    }
    let mcap_err = |source| EpisodeFileError::Mcap { path: path.into(), source };
    let mut parts = [Parts::default(), Parts::default()];
    let mut counts = [0usize; TOPICS.len()];
    let stream = mcap::MessageStream::new_with_options(&buf, mcap::read::Options::ValidateChunkCrcs.into());
    for msg in stream.map_err(mcap_err)? {
        let msg = msg.map_err(mcap_err)?;
        let Some(i) = TOPICS.iter().position(|&(t, ..)| t == msg.channel.topic) else { continue };
        let (topic, long, part) = TOPICS[i];
        counts[i] += 1;
        let step = msg.sequence;
        let t = parts[long as usize].part(path, topic, step, part)?;
        match part {
            STEP => {
                let m: StepIn = serde_json::from_slice(&msg.data).map_err(|e| bad(path, topic, step, e.to_string()))?;
                if m.step != step {
                    return Err(bad(path, topic, step, format!("carries step {} but its sequence is {step}", m.step)));
                }
                m.apply(t);
            }
            _ => {
                let out = if part == OBS { &mut t.obs[..] } else { &mut t.affordance[..] };
                let m: ImageIn = serde_json::from_slice(&msg.data).map_err(|e| bad(path, topic, step, e.to_string()))?;
                json::decode_png(&m, out).map_err(|what| EpisodeFileError::BadPng { path: path.into(), topic, step, what })?;
            }
        }
    }
    // A short-term channel without any message means the file is not an episode at all.
    if let Some(i) = (0..3).find(|&i| counts[i] == 0) {
        return Err(EpisodeFileError::MissingChannel { path: path.into(), topic: TOPICS[i].0 });
    }
    let [short, long] = parts;
    let steps = short.finish(path, false, true)?;
    let long = long.finish(path, true, false)?.into_iter().map(bytemuck::cast).collect();
    let ep = EpisodeData { steps, long };
    validate(&ep).map_err(|what| EpisodeFileError::Invalid { path: path.into(), what })?;
    Ok(ep)
}
