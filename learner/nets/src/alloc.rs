//! glibc malloc settings for a training process.
//!
//! libtorch's CPU allocator has no cache of its own: every activation of an update is a fresh
//! `malloc`. glibc serves blocks above its mmap threshold (dynamic, 128 KiB at first) with a new
//! `mmap`, so the 4–17 MB activations of the cpu preset came back as fresh pages each update and
//! were faulted in again (≈ 4 % of an update's samples in `perf`). Keeping them in the heap,
//! and not trimming the heap after each update, lets the next update reuse the same pages.

/// Largest threshold glibc accepts on 64-bit (`DEFAULT_MMAP_THRESHOLD_MAX`, 32 MiB).
const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free memory at the top of the heap that is kept instead of returned to the system.
const TRIM_THRESHOLD: i32 = 1 << 30;

/// Applies the settings above to this process. Call once at start-up, before the first tensor.
/// A no-op where the C library is not glibc.
pub fn tune_for_training() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator parameters; it is called before other threads exist
    // that allocate concurrently with it (and glibc locks the arena for it anyway).
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
    }
}
