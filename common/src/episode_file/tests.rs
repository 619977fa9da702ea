use std::path::Path;

use super::*;
use crate::tuple::{flags, StepKey, JUMP_ACTION, NO_ACTION};

/// xorshift64*: the tests need arbitrary bytes, not a good generator.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn fill(&mut self, out: &mut [u8]) {
        out.iter_mut().for_each(|b| *b = self.next() as u8);
    }
    /// Any bit pattern, NaNs and infinities included: the file must keep them all.
    fn f32(&mut self) -> f32 {
        f32::from_bits(self.next() as u32)
    }
}

/// An episode of `len` steps with random content and a long tuple on every `every`-th step.
pub(crate) fn synthetic_episode(seed: u64, actor: u32, episode: u64, len: u32, every: u32) -> EpisodeData {
    let mut rng = Rng(seed | 1);
    let mut ep = EpisodeData::default();
    for step in 0..len {
        let mut t: ShortTuple = bytemuck::Zeroable::zeroed();
        t.key = StepKey { actor, episode, step };
        rng.fill(&mut t.obs);
        rng.fill(&mut t.affordance);
        t.action = if step == 0 { NO_ACTION } else { (rng.next() % 12) as u32 };
        t.flags = (rng.next() as u32) & !(flags::IS_FIRST | flags::IS_LAST | flags::IS_ZOOMED);
        t.flags |= if step == 0 { flags::IS_FIRST } else { 0 } | if step + 1 == len { flags::IS_LAST } else { 0 };
        (t.reward, t.intrinsic, t.score, t.delta, t.g) = (rng.f32(), rng.f32(), rng.f32(), 1.0, rng.f32());
        if step % every == 1 {
            t.flags |= flags::IS_ZOOMED;
            let mut l: LongTuple = bytemuck::Zeroable::zeroed();
            l.key = t.key;
            rng.fill(&mut l.obs);
            rng.fill(&mut l.affordance);
            l.action = JUMP_ACTION;
            l.flags = rng.next() as u32;
            (l.reward, l.intrinsic, l.score, l.delta, l.g) = (rng.f32(), rng.f32(), rng.f32(), rng.f32(), rng.f32());
            ep.long.push(l);
        }
        ep.steps.push(t);
    }
    ep
}

fn written(dir: &Path, ep: &EpisodeData) -> PathBuf {
    let k = ep.steps[0].key;
    let path = dir.join(episode_file_name(k.actor, k.episode, ep.steps.len()));
    write_episode(&path, ep).unwrap();
    path
}

#[test]
fn round_trip_keeps_every_byte() {
    let dir = tempfile::tempdir().unwrap();
    let ep = synthetic_episode(7, 3, 0xdead_beef_0123_4567, 37, 5);
    assert_eq!(ep.long.len(), 8);
    let path = written(dir.path(), &ep);
    assert_eq!(path.file_name().unwrap(), "a003-edeadbeef01234567-00037.mcap");
    let back = read_episode(&path).unwrap();
    assert_eq!((back.steps.len(), back.long.len()), (37, 8));
    assert!(back.bytes_eq(&ep));
}

#[test]
fn channels_and_schemas_are_declared_for_foxglove() {
    let dir = tempfile::tempdir().unwrap();
    let path = written(dir.path(), &synthetic_episode(1, 0, 5, 4, 2));
    let buf = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().expect("a summary section");
    let mut seen: Vec<_> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("every channel has a schema");
            (c.topic.clone(), c.message_encoding.clone(), s.name.clone(), s.encoding.clone())
        })
        .collect();
    seen.sort();
    let img = |t: &str| (t.to_string(), "json".to_string(), "foxglove.CompressedImage".to_string(), "jsonschema".to_string());
    let step = |t: &str| (t.to_string(), "json".to_string(), "lsi.Step".to_string(), "jsonschema".to_string());
    let mut want = vec![img("/obs"), img("/affordance"), step("/step"), img("/long/obs"), img("/long/affordance"), step("/long/step")];
    want.sort();
    assert_eq!(seen, want);
    for s in summary.schemas.values() {
        serde_json::from_slice::<serde_json::Value>(&s.data).expect("schemas are valid JSON");
    }
    let stats = summary.stats.unwrap();
    assert_eq!(stats.message_count, 4 * 3 + 2 * 3);
    assert_eq!((stats.message_start_time, stats.message_end_time), (log_time(0), log_time(3)));
    // Foxglove's image panel needs the PNG as base64 and a timestamp next to the log time.
    let msg = mcap::MessageStream::new(&buf).unwrap().map(Result::unwrap).find(|m| m.channel.topic == "/obs").unwrap();
    let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
    assert_eq!(v["format"], "png");
    assert_eq!(v["timestamp"]["sec"], EPOCH_NS / 1_000_000_000);
    assert!(v["data"].as_str().unwrap().starts_with("iVBORw0KGgo"), "base64 of the PNG magic");
}

#[test]
fn truncated_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = written(dir.path(), &synthetic_episode(2, 1, 9, 12, 3));
    let full = std::fs::read(&path).unwrap();
    for cut in [full.len() - 1, full.len() / 2, 40, 9] {
        std::fs::write(&path, &full[..cut]).unwrap();
        let err = read_episode(&path).err().expect("a truncated file must not load");
        let text = err.to_string();
        assert!(text.contains(path.to_str().unwrap()), "{text}");
        assert!(matches!(err, EpisodeFileError::Mcap { .. }), "cut at {cut}: {text}");
    }
}

#[test]
fn corrupt_bytes_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = written(dir.path(), &synthetic_episode(3, 1, 10, 6, 2));
    let full = std::fs::read(&path).unwrap();
    let mut rng = Rng(99);
    for _ in 0..64 {
        let mut bad = full.clone();
        let at = 8 + (rng.next() as usize) % (bad.len() - 8);
        bad[at] ^= 1 << (rng.next() % 8);
        std::fs::write(&path, &bad).unwrap();
        // Either an error or, where the flip hit bytes nobody checks, a well-formed episode.
        if let Ok(ep) = read_episode(&path) {
            assert_eq!(ep.steps.len(), 6);
        }
    }
}

#[test]
fn non_mcap_file_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notes.mcap");
    std::fs::write(&path, b"just some text, not an episode").unwrap();
    let err = read_episode(&path).err().unwrap();
    assert!(matches!(err, EpisodeFileError::NotMcap { .. }), "{err}");
    assert!(err.to_string().contains("notes.mcap"));
    let missing = read_episode(&dir.path().join("absent.mcap")).err().unwrap();
    assert!(matches!(missing, EpisodeFileError::Io { .. }), "{missing}");
}

#[test]
fn an_mcap_without_episode_channels_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.mcap");
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
    w.finish().unwrap();
    drop(w);
    let err = read_episode(&path).err().unwrap();
    assert!(matches!(err, EpisodeFileError::MissingChannel { topic: "/step", .. }), "{err}");
}

#[test]
fn invalid_episodes_are_not_written() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    let mut ep = synthetic_episode(4, 0, 1, 5, 2);
    ep.steps[3].key.step = 9;
    assert!(matches!(write_episode(&path, &ep), Err(EpisodeFileError::Invalid { .. })));
    let mut ep = synthetic_episode(4, 0, 1, 5, 2);
    ep.long.swap(0, 1);
    assert!(matches!(write_episode(&path, &ep), Err(EpisodeFileError::Invalid { .. })));
    assert!(matches!(write_episode(&path, &EpisodeData::default()), Err(EpisodeFileError::Invalid { .. })));
    assert!(list_episodes(dir.path()).unwrap().is_empty(), "nothing, not even a temporary file, is left");
}

#[test]
fn list_episodes_is_sorted_and_only_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let b = written(dir.path(), &synthetic_episode(5, 2, 1, 3, 9));
    let a = written(dir.path(), &synthetic_episode(6, 1, 7, 3, 9));
    std::fs::write(dir.path().join("readme.txt"), "x").unwrap();
    std::fs::write(dir.path().join(".a.mcap.12.tmp"), "x").unwrap();
    assert_eq!(list_episodes(dir.path()).unwrap(), vec![a, b]);
}
