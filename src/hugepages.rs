//! The process's allocator: the system allocator, with transparent huge pages asked for on
//! large blocks.
//!
//! Takes: every allocation of the `specula` binary (it is the `#[global_allocator]` of
//! `main.rs` and of the test binary; the library does not impose it on embedders).
//! Produces: the system allocator's blocks, unchanged; a block of at least [`THRESHOLD`]
//! bytes is marked `madvise(MADV_HUGEPAGE)` over its whole pages right after it is made or
//! grown.
//!
//! Why: a 1080p frame's buffers (radiance, depth, triangle ids, the encoded tiles), the
//! shadow maps and the image-light cache are tens of MB of fresh anonymous memory in every
//! CLI run. In 4 KiB pages that is ~37 000 page faults per `specula render spheres`, and
//! the kernel's fault path was ~30% of the command's CPU time (`perf stat`: 84–121 ms
//! system time of 266–302 ms task-clock, 2026-12-25). Linux's default THP mode is
//! `madvise` (this machine's too), so without the advice those buffers never get 2 MiB
//! pages. The advice changes only how the kernel backs the pages (the bytes, the
//! addresses and glibc's bookkeeping stay the same), so it cannot change a result; where
//! THP is off (`never`) or the call fails, nothing happens. Measured gains:
//! docs/performance.md, "Huge pages".

use std::alloc::{GlobalAlloc, Layout, System};

/// Blocks of at least this many bytes are advised. Below 2 MiB a block holds no whole
/// aligned huge page, so the advice could not take effect.
pub const THRESHOLD: usize = 2 << 20;

/// The global allocator: [`System`] plus the huge-page advice on large blocks.
pub struct HugePages;

/// Ask for huge pages on the whole pages inside `[ptr, ptr + size)`.
#[cfg(target_os = "linux")]
fn advise(ptr: *mut u8, size: usize) {
    const PAGE: usize = 4096;
    let start = (ptr as usize).next_multiple_of(PAGE);
    let end = (ptr as usize + size) & !(PAGE - 1);
    if end > start {
        // SAFETY: `[start, end)` lies inside a live block the caller just received from
        // the system allocator, on page boundaries; MADV_HUGEPAGE only sets how the kernel
        // backs those pages (no data, mapping or protection changes), and its failure
        // (THP compiled out, EINVAL) is harmless, so the result is ignored.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_ptr: *mut u8, _size: usize) {}

// SAFETY: every method forwards to `System` with the caller's own arguments, so the
// `GlobalAlloc` contract (layouts, ownership, alignment) is `System`'s; the only addition
// is `advise` on a block just returned non-null, within that block's bytes.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded under the caller's guarantees (non-zero size).
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() && layout.size() >= THRESHOLD {
            advise(p, layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: as `alloc`. (glibc's calloc of an mmap'd block does not write it: the
        // zero pages come from the kernel at first touch, now as huge pages.)
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() && layout.size() >= THRESHOLD {
            advise(p, layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc`/`alloc_zeroed`/`realloc` above, i.e. from
        // `System`, with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: `ptr` came from `System` with `layout`; the caller guarantees
        // `new_size` is valid for it.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() && new_size >= THRESHOLD {
            advise(p, new_size);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Large blocks behave as the system allocator's: zeroed when asked, written and read
    /// back, grown and shrunk with their contents kept, freed.
    #[test]
    fn large_blocks_keep_the_system_allocators_behaviour() {
        let a = HugePages;
        let n = 9 << 20;
        let layout = Layout::from_size_align(n, 64).unwrap();
        // SAFETY: non-zero layout; every pointer is used within its block and freed once
        // with the layout (and size) it has.
        unsafe {
            let p = a.alloc_zeroed(layout);
            assert!(!p.is_null());
            assert_eq!(p as usize % 64, 0);
            let s = std::slice::from_raw_parts_mut(p, n);
            assert!(s.iter().all(|&b| b == 0));
            for (i, b) in s.iter_mut().enumerate() {
                *b = (i * 31 % 251) as u8;
            }
            let q = a.realloc(p, layout, 2 * n);
            assert!(!q.is_null());
            let s = std::slice::from_raw_parts(q, n);
            assert!(
                s.iter()
                    .enumerate()
                    .all(|(i, &b)| b == (i * 31 % 251) as u8)
            );
            let big = Layout::from_size_align(2 * n, 64).unwrap();
            let r = a.realloc(q, big, 1000);
            let s = std::slice::from_raw_parts(r, 1000);
            assert!(
                s.iter()
                    .enumerate()
                    .all(|(i, &b)| b == (i * 31 % 251) as u8)
            );
            a.dealloc(r, Layout::from_size_align(1000, 64).unwrap());
        }
    }

    /// Where the kernel offers THP on advice, a touched large block is backed by huge
    /// pages (read from /proc/self/smaps): the advice reaches the kernel.
    #[cfg(target_os = "linux")]
    #[test]
    fn touched_large_blocks_get_huge_pages_where_the_kernel_offers_them() {
        let mode = std::fs::read_to_string("/sys/kernel/mm/transparent_hugepage/enabled")
            .unwrap_or_default();
        let offered = mode.contains("[madvise]") || mode.contains("[always]");
        let a = HugePages;
        // 64 MiB: above glibc's largest dynamic mmap threshold (32 MiB), so the block is a
        // fresh mapping even while other tests free and reuse heap memory (reused pages,
        // already backed by 4 KiB pages, would stay so).
        let n = 64 << 20;
        let layout = Layout::from_size_align(n, 8).unwrap();
        // SAFETY: non-zero layout; the block is written within its bytes and freed once.
        unsafe {
            let p = a.alloc_zeroed(layout);
            assert!(!p.is_null());
            std::slice::from_raw_parts_mut(p, n).fill(1);
            let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap();
            let (lo, hi) = (p as usize, p as usize + n);
            let huge_kb: usize = vma_huge_kb(&smaps, lo, hi);
            a.dealloc(p, layout);
            if offered {
                // 64 MiB at any offset holds at least 31 whole aligned 2 MiB pages.
                assert!(
                    huge_kb >= 31 * 2048,
                    "THP mode {mode:?}: only {huge_kb} kB of the block in huge pages"
                );
            } else {
                eprintln!("THP not offered by this kernel ({mode:?}): nothing to check");
            }
        }
    }

    /// Sum of `AnonHugePages` over the smaps entries overlapping `[lo, hi)`.
    fn vma_huge_kb(smaps: &str, lo: usize, hi: usize) -> usize {
        let mut total = 0;
        let mut inside = false;
        for line in smaps.lines() {
            let first = line.split_whitespace().next().unwrap_or("");
            let range = first
                .split_once('-')
                .map(|(s, e)| (usize::from_str_radix(s, 16), usize::from_str_radix(e, 16)));
            if let Some((Ok(s), Ok(e))) = range {
                inside = s < hi && e > lo;
                continue;
            }
            if inside && let Some(v) = line.strip_prefix("AnonHugePages:") {
                total += v
                    .trim()
                    .trim_end_matches("kB")
                    .trim()
                    .parse::<usize>()
                    .unwrap_or(0);
            }
        }
        total
    }
}
