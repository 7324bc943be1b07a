//! Memory a long-running process freed after a burst (the planner's search of a large scene,
//! motion's planning of a long build) is handed back to the operating system, so that the
//! cell's resident memory follows what it holds, not the largest scene it ever met. glibc keeps
//! freed memory in its arenas (one per thread that allocated) until asked to trim them.

/// Returns the free memory of every allocator arena to the operating system, where the C
/// library can (glibc); elsewhere it does nothing.
pub fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks glibc's own arenas; it takes no pointer of ours.
    unsafe {
        libc::malloc_trim(0);
    }
}
