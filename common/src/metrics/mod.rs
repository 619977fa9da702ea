//! Training metrics: one JSON line per record in `<dir>/metrics.jsonl` (the source of truth, read
//! back by [`plot`]) and the same scalars in a TensorBoard event file under `<dir>/tb/`.
//! See docs/metrics.md.

mod plot;
mod tfevents;

pub use plot::{plot, plot_runs, Figure, FIGURE_SIZE};

use anyhow::{bail, Context, Result};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};
use tfevents::EventWriter;

pub const JSONL_NAME: &str = "metrics.jsonl";

/// Where actor K logs its per-episode values (its jump threshold P_thresh, ...): one directory per
/// actor, which every incarnation of the actor appends to.
pub fn actor_metrics_dir(run_dir: &Path, actor: u32) -> PathBuf {
    actors_metrics_dir(run_dir).join(format!("actor-{actor}"))
}

/// The parent of every actor's metrics directory.
pub fn actors_metrics_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("metrics").join("actors")
}

/// Keys every record has; a value with one of these names would make a duplicate JSON key.
const RESERVED: [&str; 3] = ["step", "time", "kind"];

/// Writes are buffered: call [`MetricsLog::flush`] at the points where losing the tail would
/// hurt (checkpoints, shutdown). Dropping the log flushes too, ignoring errors.
pub struct MetricsLog {
    jsonl: BufWriter<File>,
    jsonl_path: PathBuf,
    tb: EventWriter,
}

impl MetricsLog {
    /// Opens (appending, so a resumed run continues its files) `<dir>/metrics.jsonl` and a fresh
    /// TensorBoard event file `<dir>/tb/events.out.tfevents.<unix secs>.<hostname>`.
    pub fn open(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let jsonl_path = dir.join(JSONL_NAME);
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&jsonl_path)
            .with_context(|| format!("opening {}", jsonl_path.display()))?;
        // A process killed mid-write leaves a torn last line; start on a fresh line so only that
        // one record is lost (the reader skips lines that do not parse).
        if file.metadata()?.len() > 0 {
            let mut last = [0u8; 1];
            file.seek(SeekFrom::End(-1))?;
            file.read_exact(&mut last)?;
            if last[0] != b'\n' {
                file.write_all(b"\n")?;
            }
        }
        let tb_dir = dir.join("tb");
        let tb = EventWriter::create(&tb_dir, now())
            .with_context(|| format!("creating an event file in {}", tb_dir.display()))?;
        Ok(Self {
            jsonl: BufWriter::new(file),
            jsonl_path,
            tb,
        })
    }

    /// One record: `{"step":…,"time":…,"kind":…,"<name>":value,…}` as one JSON line, and a
    /// scalar tagged `<kind>/<name>` per value in the event file. Non-finite values are `null`
    /// in JSON (so the record still says the value was due) and left out of TensorBoard,
    /// which has no way to show them.
    pub fn log(&mut self, kind: &str, step: u64, values: &[(&str, f64)]) -> Result<()> {
        for (i, (name, _)) in values.iter().enumerate() {
            if RESERVED.contains(name) {
                bail!("metric name {name:?} in {kind:?} collides with a record key");
            }
            if values[..i].iter().any(|(n, _)| n == name) {
                bail!("metric {name:?} given twice in one {kind:?} record");
            }
        }
        let time = now();
        // Built by hand so the keys keep this order (serde_json's map sorts them).
        let mut line = format!(
            "{{\"step\":{step},\"time\":{},\"kind\":{}",
            json_number(time),
            serde_json::to_string(kind)?
        );
        for (name, v) in values {
            line.push(',');
            line.push_str(&serde_json::to_string(name)?);
            line.push(':');
            line.push_str(&json_number(*v));
        }
        line.push_str("}\n");
        self.jsonl
            .write_all(line.as_bytes())
            .with_context(|| format!("writing {}", self.jsonl_path.display()))?;

        let scalars: Vec<(String, f32)> = values
            .iter()
            .filter(|(_, v)| v.is_finite())
            .map(|(name, v)| (format!("{kind}/{name}"), *v as f32))
            .collect();
        if !scalars.is_empty() {
            self.tb
                .write_scalars(time, step, &scalars)
                .with_context(|| format!("writing {}", self.tb.path().display()))?;
        }
        Ok(())
    }

    pub fn flush(&mut self) -> Result<()> {
        self.jsonl
            .flush()
            .with_context(|| format!("flushing {}", self.jsonl_path.display()))?;
        self.tb
            .flush()
            .with_context(|| format!("flushing {}", self.tb.path().display()))
    }

    /// The event file this process writes, for messages that tell the user where to point
    /// TensorBoard.
    pub fn event_file(&self) -> &Path {
        self.tb.path()
    }
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn json_number(v: f64) -> String {
    if v.is_finite() {
        // serde_json writes the shortest text that parses back to the same f64.
        serde_json::Number::from_f64(v)
            .map(|n| n.to_string())
            .unwrap_or_else(|| "null".into())
    } else {
        "null".into()
    }
}

#[cfg(test)]
mod tests {
    use super::tfevents::read::read_events;
    use super::*;
    use serde_json::Value;

    fn lines(dir: &Path) -> Vec<Value> {
        std::fs::read_to_string(dir.join(JSONL_NAME))
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    fn event_files(dir: &Path) -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("tb"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn metrics_jsonl_round_trip_appends_across_opens() {
        let dir = tempfile::tempdir().unwrap();
        {
            let mut log = MetricsLog::open(dir.path()).unwrap();
            log.log("train", 1, &[("loss", 0.5), ("lr", 3e-4)]).unwrap();
            log.log("eval", 1, &[("return", -12.25)]).unwrap();
            log.flush().unwrap();
        }
        {
            let mut log = MetricsLog::open(dir.path()).unwrap();
            log.log("train", 2, &[("loss", 0.1 + 0.2)]).unwrap();
            // No explicit flush: drop must not lose it.
        }
        let recs = lines(dir.path());
        assert_eq!(recs.len(), 3);
        assert_eq!(recs[0]["step"], 1);
        assert_eq!(recs[0]["kind"], "train");
        assert_eq!(recs[0]["loss"].as_f64(), Some(0.5));
        assert_eq!(recs[0]["lr"].as_f64(), Some(3e-4));
        assert_eq!(recs[1]["kind"], "eval");
        assert_eq!(recs[1]["return"].as_f64(), Some(-12.25));
        assert_eq!(recs[2]["step"], 2);
        // Exact round trip, not just close.
        assert_eq!(recs[2]["loss"].as_f64(), Some(0.1 + 0.2));
        let t = recs[0]["time"].as_f64().unwrap();
        assert!(t > 1.6e9 && t <= now(), "time {t} is not unix seconds");
        // Key order on the line is step, time, kind, then the values as given.
        let raw = std::fs::read_to_string(dir.path().join(JSONL_NAME)).unwrap();
        let first = raw.lines().next().unwrap();
        let pos = |k: &str| first.find(&format!("\"{k}\"")).unwrap();
        assert!(
            pos("step") < pos("time")
                && pos("time") < pos("kind")
                && pos("kind") < pos("loss")
                && pos("loss") < pos("lr")
        );
    }

    #[test]
    fn metrics_torn_last_line_costs_only_that_record() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(JSONL_NAME),
            "{\"step\":1,\"time\":1.0,\"kind\":\"train\",\"loss\":0.5}\n{\"step\":2,\"ti",
        )
        .unwrap();
        let mut log = MetricsLog::open(dir.path()).unwrap();
        log.log("train", 3, &[("loss", 0.25)]).unwrap();
        log.flush().unwrap();
        let raw = std::fs::read_to_string(dir.path().join(JSONL_NAME)).unwrap();
        let parsed: Vec<Value> = raw
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect();
        assert_eq!(parsed.len(), 2);
        assert_eq!(parsed[1]["step"], 3);
        assert_eq!(parsed[1]["loss"].as_f64(), Some(0.25));
    }

    #[test]
    fn metrics_non_finite_is_null_in_json_and_absent_in_tb() {
        let dir = tempfile::tempdir().unwrap();
        let mut log = MetricsLog::open(dir.path()).unwrap();
        log.log(
            "train",
            7,
            &[
                ("a", f64::NAN),
                ("b", 2.0),
                ("c", f64::INFINITY),
                ("d", f64::NEG_INFINITY),
            ],
        )
        .unwrap();
        // All values non-finite: the JSON record is still written, TB gets no empty event.
        log.log("train", 8, &[("a", f64::NAN)]).unwrap();
        log.flush().unwrap();
        let recs = lines(dir.path());
        assert_eq!(recs.len(), 2);
        for k in ["a", "c", "d"] {
            assert!(recs[0][k].is_null(), "{k} should be null: {}", recs[0]);
            assert!(recs[0].as_object().unwrap().contains_key(k));
        }
        assert_eq!(recs[0]["b"].as_f64(), Some(2.0));
        assert!(recs[1]["a"].is_null());

        let events = read_events(&std::fs::read(log.event_file()).unwrap()).unwrap();
        assert_eq!(
            events.len(),
            2,
            "file_version event plus one scalar event: {events:?}"
        );
        assert_eq!(events[1].step, 7);
        assert_eq!(events[1].values, vec![("train/b".to_string(), 2.0f32)]);
    }

    #[test]
    fn metrics_rejects_reserved_and_duplicate_names() {
        let dir = tempfile::tempdir().unwrap();
        let mut log = MetricsLog::open(dir.path()).unwrap();
        assert!(log.log("train", 1, &[("step", 1.0)]).is_err());
        assert!(log.log("train", 1, &[("x", 1.0), ("x", 2.0)]).is_err());
        log.flush().unwrap();
        assert!(std::fs::read_to_string(dir.path().join(JSONL_NAME))
            .unwrap()
            .is_empty());
    }

    #[test]
    fn metrics_event_file_framing_tags_steps_values() {
        let dir = tempfile::tempdir().unwrap();
        let before = now();
        let mut log = MetricsLog::open(dir.path()).unwrap();
        log.log("train", 0, &[("loss", 1.5), ("entropy", -0.125)])
            .unwrap();
        log.log("train", 100, &[("loss", 0.75)]).unwrap();
        log.log("eval", 12_345_678_901, &[("success_rate", 0.3)])
            .unwrap();
        log.flush().unwrap();
        let after = now();

        let files = event_files(dir.path());
        assert_eq!(files.len(), 1);
        let name = files[0].file_name().unwrap().to_str().unwrap().to_string();
        assert!(name.starts_with("events.out.tfevents."), "{name}");
        let secs: u64 = name.split('.').nth(3).unwrap().parse().unwrap();
        assert!(secs as f64 >= before.floor() && secs as f64 <= after);

        let bytes = std::fs::read(&files[0]).unwrap();
        let events = read_events(&bytes).unwrap();
        assert_eq!(events.len(), 4);
        assert_eq!(events[0].file_version.as_deref(), Some("brain.Event:2"));
        assert!(events[0].values.is_empty());
        assert!(events[0].wall_time >= before && events[0].wall_time <= after);
        let got: Vec<(u64, Vec<(String, f32)>)> = events[1..]
            .iter()
            .map(|e| (e.step, e.values.clone()))
            .collect();
        assert_eq!(
            got,
            vec![
                (
                    0,
                    vec![("train/loss".into(), 1.5), ("train/entropy".into(), -0.125)]
                ),
                (100, vec![("train/loss".into(), 0.75)]),
                (12_345_678_901, vec![("eval/success_rate".into(), 0.3f32)]),
            ]
        );
        for e in &events[1..] {
            assert!(e.wall_time >= events[0].wall_time && e.wall_time <= after);
            assert!(e.file_version.is_none());
        }

        // A flipped bit anywhere must be caught by the framing CRCs.
        for i in [3, 9, 20, bytes.len() - 1] {
            let mut bad = bytes.clone();
            bad[i] ^= 0x10;
            assert!(
                read_events(&bad).is_err(),
                "corruption at byte {i} went unnoticed"
            );
        }

        // A second open (a resumed run) gets its own event file and keeps the old one intact.
        drop(log);
        std::thread::sleep(std::time::Duration::from_millis(10));
        let mut log2 = MetricsLog::open(dir.path()).unwrap();
        log2.log("train", 101, &[("loss", 0.5)]).unwrap();
        log2.flush().unwrap();
        let files2 = event_files(dir.path());
        assert_eq!(files2.len(), 2);
        assert_eq!(std::fs::read(&files[0]).unwrap(), bytes);
        let ev2 = read_events(&std::fs::read(log2.event_file()).unwrap()).unwrap();
        assert_eq!(ev2.len(), 2);
        assert_eq!(ev2[1].step, 101);
    }

    #[test]
    fn metrics_masked_crc_matches_tensorflow() {
        // Reference values: 0xe3069283 is CRC-32C's standard check value, 0xc78ab0e5 what
        // tensorboard's own masked_crc32c (tensorflow_stub) gives for the same input.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        assert_eq!(tfevents::masked_crc32c(b"123456789"), 0xc78a_b0e5);
    }
}
