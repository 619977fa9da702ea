//! The TensorBoard event-file format, written by hand: the two crates that write it
//! (`tensorboard-rs`, `tboard`) pin old `image`/`protobuf`/`prost` versions or need `protoc`
//! at build time, and scalars need only five protobuf fields.
//!
//! A file is a sequence of TFRecords, each framing one serialised `tensorflow.Event`:
//! `u64 len (LE) | u32 masked_crc32c(len bytes) | data | u32 masked_crc32c(data)`.
//!
//! The fields used, from tensorflow/core/util/event.proto and framework/summary.proto:
//! `Event { double wall_time = 1; int64 step = 2; string file_version = 3; Summary summary = 5; }`,
//! `Summary { repeated Value value = 1; }`, `Summary.Value { string tag = 1; float simple_value = 2; }`.

use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// TensorBoard refuses records whose CRC is unmasked; the mask keeps a CRC of data that itself
/// contains CRCs from looking valid.
pub(crate) fn masked_crc32c(data: &[u8]) -> u32 {
    crc32c::crc32c(data)
        .rotate_right(15)
        .wrapping_add(0xa282_ead8)
}

pub(crate) struct EventWriter {
    out: BufWriter<File>,
    path: PathBuf,
}

impl EventWriter {
    /// Creates `<dir>/events.out.tfevents.<unix secs>.<hostname>`. TensorBoard reads each event
    /// file once from start to end, so a restarted process gets a new file rather than appending.
    pub(crate) fn create(dir: &Path, wall_time: f64) -> io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        let base = format!("events.out.tfevents.{}.{}", wall_time as u64, hostname());
        let open = |name: &str| {
            OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(dir.join(name))
        };
        // Two starts in the same second (a crash loop) must not share a file.
        let (file, name) = match open(&base) {
            Ok(f) => (f, base),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                let name = format!("{base}.{}", std::process::id());
                (open(&name)?, name)
            }
            Err(e) => return Err(e),
        };
        let mut w = Self {
            out: BufWriter::new(file),
            path: dir.join(name),
        };
        let mut ev = Vec::new();
        put_f64(&mut ev, 1, wall_time);
        put_bytes(&mut ev, 3, b"brain.Event:2");
        w.write_record(&ev)?;
        Ok(w)
    }

    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// One `Event` carrying every scalar of one `log` call; non-finite values are the caller's
    /// business (they are dropped before this).
    pub(crate) fn write_scalars(
        &mut self,
        wall_time: f64,
        step: u64,
        scalars: &[(String, f32)],
    ) -> io::Result<()> {
        let mut summary = Vec::new();
        for (tag, value) in scalars {
            let mut v = Vec::new();
            put_bytes(&mut v, 1, tag.as_bytes());
            put_f32(&mut v, 2, *value);
            put_bytes(&mut summary, 1, &v);
        }
        let mut ev = Vec::new();
        put_f64(&mut ev, 1, wall_time);
        put_varint_field(&mut ev, 2, step);
        put_bytes(&mut ev, 5, &summary);
        self.write_record(&ev)
    }

    pub(crate) fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }

    fn write_record(&mut self, data: &[u8]) -> io::Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        self.out.write_all(&len)?;
        self.out.write_all(&masked_crc32c(&len).to_le_bytes())?;
        self.out.write_all(data)?;
        self.out.write_all(&masked_crc32c(data).to_le_bytes())
    }
}

fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: the buffer is valid for its length; gethostname NUL-terminates within it on success.
    let rc = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    let name = if rc == 0 {
        let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        String::from_utf8_lossy(&buf[..end]).into_owned()
    } else {
        String::new()
    };
    // The name becomes part of a file name: keep it to characters that are safe there.
    let name: String = name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || "-_.".contains(*c))
        .collect();
    if name.is_empty() {
        "localhost".into()
    } else {
        name
    }
}

const WIRE_VARINT: u64 = 0;
const WIRE_FIXED64: u64 = 1;
const WIRE_LEN: u64 = 2;
const WIRE_FIXED32: u64 = 5;

fn put_varint(buf: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        buf.push((v as u8) | 0x80);
        v >>= 7;
    }
    buf.push(v as u8);
}

fn put_key(buf: &mut Vec<u8>, field: u64, wire: u64) {
    put_varint(buf, (field << 3) | wire);
}

fn put_varint_field(buf: &mut Vec<u8>, field: u64, v: u64) {
    put_key(buf, field, WIRE_VARINT);
    put_varint(buf, v);
}

fn put_f64(buf: &mut Vec<u8>, field: u64, v: f64) {
    put_key(buf, field, WIRE_FIXED64);
    buf.extend_from_slice(&v.to_le_bytes());
}

fn put_f32(buf: &mut Vec<u8>, field: u64, v: f32) {
    put_key(buf, field, WIRE_FIXED32);
    buf.extend_from_slice(&v.to_le_bytes());
}

fn put_bytes(buf: &mut Vec<u8>, field: u64, v: &[u8]) {
    put_key(buf, field, WIRE_LEN);
    put_varint(buf, v.len() as u64);
    buf.extend_from_slice(v);
}

/// An independent reader for the tests: it checks every CRC and decodes only the fields above,
/// rejecting any other wire data so that a stray field in the writer is caught.
#[cfg(test)]
pub(crate) mod read {
    use super::*;

    #[derive(Debug, Default, PartialEq)]
    pub(crate) struct Event {
        pub wall_time: f64,
        pub step: u64,
        pub file_version: Option<String>,
        pub values: Vec<(String, f32)>,
    }

    pub(crate) fn read_events(bytes: &[u8]) -> Result<Vec<Event>, String> {
        let mut events = Vec::new();
        let mut rest = bytes;
        while !rest.is_empty() {
            let take = |rest: &mut &[u8], n: usize| -> Result<Vec<u8>, String> {
                if rest.len() < n {
                    return Err(format!(
                        "truncated record: need {n} bytes, have {}",
                        rest.len()
                    ));
                }
                let (a, b) = rest.split_at(n);
                *rest = b;
                Ok(a.to_vec())
            };
            let len_bytes = take(&mut rest, 8)?;
            let len_crc = u32::from_le_bytes(take(&mut rest, 4)?.try_into().unwrap());
            if len_crc != masked_crc32c(&len_bytes) {
                return Err("bad length CRC".into());
            }
            let len = u64::from_le_bytes(len_bytes.try_into().unwrap()) as usize;
            let data = take(&mut rest, len)?;
            let data_crc = u32::from_le_bytes(take(&mut rest, 4)?.try_into().unwrap());
            if data_crc != masked_crc32c(&data) {
                return Err("bad data CRC".into());
            }
            events.push(decode_event(&data)?);
        }
        Ok(events)
    }

    enum Field<'a> {
        Varint(u64),
        Fixed64([u8; 8]),
        Fixed32([u8; 4]),
        Len(&'a [u8]),
    }

    fn fields(mut buf: &[u8]) -> Result<Vec<(u64, Field<'_>)>, String> {
        fn varint(buf: &mut &[u8]) -> Result<u64, String> {
            let mut v = 0u64;
            for shift in (0..64).step_by(7) {
                let (&b, rest) = buf.split_first().ok_or("truncated varint")?;
                *buf = rest;
                v |= u64::from(b & 0x7f) << shift;
                if b & 0x80 == 0 {
                    return Ok(v);
                }
            }
            Err("varint too long".into())
        }
        fn take<'a>(buf: &mut &'a [u8], n: usize) -> Result<&'a [u8], String> {
            if buf.len() < n {
                return Err("truncated field".into());
            }
            let (a, b) = buf.split_at(n);
            *buf = b;
            Ok(a)
        }
        let mut out = Vec::new();
        while !buf.is_empty() {
            let key = varint(&mut buf)?;
            let f = match key & 7 {
                WIRE_VARINT => Field::Varint(varint(&mut buf)?),
                WIRE_FIXED64 => Field::Fixed64(take(&mut buf, 8)?.try_into().unwrap()),
                WIRE_FIXED32 => Field::Fixed32(take(&mut buf, 4)?.try_into().unwrap()),
                WIRE_LEN => {
                    let n = varint(&mut buf)? as usize;
                    Field::Len(take(&mut buf, n)?)
                }
                w => return Err(format!("unexpected wire type {w}")),
            };
            out.push((key >> 3, f));
        }
        Ok(out)
    }

    fn decode_event(data: &[u8]) -> Result<Event, String> {
        let mut ev = Event::default();
        for (field, f) in fields(data)? {
            match (field, f) {
                (1, Field::Fixed64(b)) => ev.wall_time = f64::from_le_bytes(b),
                (2, Field::Varint(v)) => ev.step = v,
                (3, Field::Len(s)) => {
                    ev.file_version =
                        Some(String::from_utf8(s.to_vec()).map_err(|e| e.to_string())?)
                }
                (5, Field::Len(summary)) => {
                    for (sf, value) in fields(summary)? {
                        let (1, Field::Len(value)) = (sf, value) else {
                            return Err("bad Summary field".into());
                        };
                        let (mut tag, mut simple) = (None, None);
                        for (vf, x) in fields(value)? {
                            match (vf, x) {
                                (1, Field::Len(s)) => {
                                    tag = Some(
                                        String::from_utf8(s.to_vec()).map_err(|e| e.to_string())?,
                                    )
                                }
                                (2, Field::Fixed32(b)) => simple = Some(f32::from_le_bytes(b)),
                                _ => return Err("bad Summary.Value field".into()),
                            }
                        }
                        ev.values.push((
                            tag.ok_or("value without tag")?,
                            simple.ok_or("value without simple_value")?,
                        ));
                    }
                }
                (n, _) => return Err(format!("unexpected Event field {n}")),
            }
        }
        Ok(ev)
    }
}
