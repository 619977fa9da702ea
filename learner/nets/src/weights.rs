//! Named-tensor blobs (libtorch's own stream format) for checkpoints and the policy broadcast.

use anyhow::{bail, Context, Result};
use std::collections::HashMap;
use std::io::Cursor;
use tch::{Device, Tensor};

/// Serialise `(name, tensor)` pairs to bytes (sorted by name, so equal weights give equal bytes).
pub fn to_bytes(mut named: Vec<(String, Tensor)>) -> Result<Vec<u8>> {
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let mut buf = Vec::new();
    Tensor::save_multi_to_stream(&named, &mut buf).context("serialising tensors")?;
    Ok(buf)
}

pub fn from_bytes(bytes: &[u8], device: Device) -> Result<HashMap<String, Tensor>> {
    let v = Tensor::load_multi_from_stream_with_device(Cursor::new(bytes), device).context("reading tensor blob")?;
    Ok(v.into_iter().collect())
}

/// Copy `src[prefix + name]` into each destination variable; every destination must be present
/// with the same shape, so a blob of another model size is refused instead of half-loaded.
pub fn copy_into(dst: &HashMap<String, Tensor>, prefix: &str, src: &HashMap<String, Tensor>) -> Result<()> {
    tch::no_grad(|| {
        for (name, var) in dst {
            let key = format!("{prefix}{name}");
            let Some(t) = src.get(&key) else { bail!("weights lack {key}") };
            if t.size() != var.size() {
                bail!("{key}: shape {:?} in the blob, {:?} in the model", t.size(), var.size());
            }
            var.shallow_clone().copy_(t);
        }
        Ok(())
    })
}

/// The variables of `vars` whose names start with one of `prefixes`, renamed to `tag + name`.
pub fn select(vars: &HashMap<String, Tensor>, prefixes: &[&str], tag: &str) -> Vec<(String, Tensor)> {
    vars.iter()
        .filter(|(n, _)| prefixes.iter().any(|p| n.starts_with(p)))
        .map(|(n, t)| (format!("{tag}{n}"), t.shallow_clone()))
        .collect()
}
