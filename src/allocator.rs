//! glibc malloc settings for the solver's large, short-lived buffers.
//!
//! The planner allocates and frees matrices of about 1.4 MB each iteration (n × r and m_E × r
//! for P1). glibc serves blocks that large with mmap and returns them with munmap, and it trims
//! the heap's free top; each return costs page faults when the memory is touched again, and, with
//! a second thread running, a TLB shoot-down interrupt to the other core. Measured with `perf` on
//! the 0.25 m/s warm start: 9 % of the samples in page faults and 3.7 % in TLB flushes, against
//! 5 % and 0.9 % with the thresholds below (set through `GLIBC_TUNABLES` for that measurement).
//! The memory is kept for reuse instead. Still needed: `cargo bench --bench plan` without it
//! takes 808 / 702 / 350 ms for its three cases against 732 / 438 / 201 ms with it.

/// Blocks below this size come from the heap, whose free memory is kept.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: libc::c_int = 256 << 20;
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: libc::c_int = 1 << 30;

/// Keeps freed memory for reuse (glibc on Linux; elsewhere the allocator's defaults stay).
/// Call it first thing in `main`, before any thread exists.
pub fn retain_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; called before any other thread runs.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
    }
}
