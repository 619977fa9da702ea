//! Running out of shared memory is a SIGBUS inside iceoryx2, not an error; check first.

use super::super::config::TransportConfig;
use crate::tuple::MAX_BODY_WORDS;
use anyhow::{bail, Result};
use std::path::Path;

/// Worst-case shared memory of a run with `actors` actors: every tuple publisher reserves
/// (subscribers × queue + spares) chunks, the weights publisher history + a loan, the affordance
/// service a few request/response slots per actor.
pub fn shm_required_bytes(actors: usize, cfg: &TransportConfig) -> u64 {
    let chunk = (MAX_BODY_WORDS * 8 + 256) as u64;
    let per_actor = chunk * (2 * (cfg.subscriber_buffer as u64 + 2) + 4);
    let weights = 3 * ((cfg.max_weights_mib as u64) << 20);
    let affordance = actors as u64 * 8 * (super::MAX_FRAME_BYTES + super::MAX_MAP_BYTES) as u64;
    actors as u64 * per_actor + weights + affordance
}

/// Fail with one clear line if `dir` cannot hold `needed` bytes.
pub fn check_shm(dir: &Path, needed: u64) -> Result<()> {
    let c = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes())?;
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: a valid C string and an out-struct of the right type.
    if unsafe { libc::statvfs(c.as_ptr(), &mut st) } != 0 {
        bail!("cannot stat the shared-memory directory {}: {}", dir.display(), std::io::Error::last_os_error());
    }
    let free = st.f_bavail as u64 * st.f_frsize as u64;
    if free < needed {
        bail!(
            "too little shared memory in {}: {} MiB free, this run needs about {} MiB \
             (lower transport.subscriber_buffer or the actor count, or enlarge /dev/shm, e.g. docker --shm-size)",
            dir.display(),
            free >> 20,
            needed.div_ceil(1 << 20)
        );
    }
    Ok(())
}

