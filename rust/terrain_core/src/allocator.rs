//! How the process's allocator keeps freed memory. A frame's working buffers are several
//! megabytes each (a 640×480 feature grid is 12 MB, a cloud 5 MB). glibc hands every block over
//! its mmap threshold (128 KiB at start, adapting only up to the size last freed) straight back
//! to the kernel when freed, so the next frame's buffer of that size comes back as fresh pages:
//! a page fault and the kernel zeroing 4 KiB for each. Measured on the offline run of the
//! sample bag (`terrain_nav run`, 201 frames), that was ~7,000 faults and ~16 ms of kernel time
//! a frame; with the thresholds below, ~4 ms.

/// Keeps freed blocks up to 32 MiB in the heap for the next frame to reuse, and returns a
/// heap's free top to the kernel only past 256 MiB: resident memory stays at the process's
/// working peak instead of rising and falling each frame. Call it first thing in `main`, before
/// the threads that allocate frames start. Elsewhere than glibc, it does nothing.
pub fn keep_freed_buffers() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // glibc refuses an mmap threshold above half its per-thread heap (32 MiB on 64-bit).
        const MMAP_THRESHOLD_BYTES: i32 = 32 << 20;
        const TRIM_THRESHOLD_BYTES: i32 = 256 << 20;
        // SAFETY: mallopt only sets allocator tunables; it is called before other threads
        // allocate, and a value it refuses leaves the default in place.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES);
            libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES);
        }
    }
}
