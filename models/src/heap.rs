//! Keeps large tensors in the process's heap between uses (the runtime's generation and
//! `conductor-train`'s steps).
//!
//! glibc hands every allocation above its mmap threshold (32 MB at most, by default) straight
//! back to the kernel when it is freed, so each of the music encoder's 22–44 MB tensors of a
//! minute of music is fresh memory on every run, faulted in 4 kB at a time: a fifth of the
//! generation's time. A training step allocates and frees such tensors too, every step.
//! Raising the threshold (and the heap's trim threshold with it) lets freed tensors be reused,
//! as onnxruntime's arena and PyTorch's CPU allocator cache do.

/// The largest allocation kept in the heap, and the free memory its top may hold, in bytes.
const KEEP_BYTES: i32 = 1 << 30;

/// Raises glibc's mmap and trim thresholds to [`KEEP_BYTES`] for this process; returns whether
/// the allocator took them (always false off glibc, where nothing changes).
pub fn keep_large_allocations() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    #[allow(unsafe_code)]
    {
        // SAFETY: mallopt only sets allocator parameters; any value is valid to pass and an
        // unsupported one is refused with 0.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, KEEP_BYTES) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, KEEP_BYTES) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}
