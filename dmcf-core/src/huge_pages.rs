//! Transparent huge pages for the large, short-lived buffers of a big scene.
//!
//! A 100k-particle step fills neighbour lists of ~100 M edges per level (about 2 GB each) and
//! transposed-kernel products of up to 1 GB. These are fresh allocations, so every 4 KiB page
//! is faulted in by the kernel on first touch (their share of a step: docs/performance.md,
//! *Why the code is shaped so*). Marking such a buffer `MADV_HUGEPAGE` before it is first touched lets the kernel
//! back it with 2 MiB pages, one fault per 512 small ones (the machines here run THP in
//! `madvise` mode, so nothing gets huge pages unless asked). The advice changes no contents and
//! is only a hint; elsewhere than Linux it does nothing.

/// Buffers below this many bytes are left alone: the allocator reuses them, and a huge page
/// would mostly be zeroing.
const MIN_BYTES: usize = 16 << 20;

/// Size of a transparent huge page on x86-64 and most aarch64 kernels, bytes.
const HUGE_PAGE: usize = 2 << 20;

/// The whole huge pages inside `[addr, addr + bytes)`, as `(start, end)` addresses, when the
/// range is large enough to advise.
fn huge_range(addr: usize, bytes: usize) -> Option<(usize, usize)> {
    if bytes < MIN_BYTES {
        return None;
    }
    let start = addr.div_ceil(HUGE_PAGE).checked_mul(HUGE_PAGE)?;
    let end = addr.checked_add(bytes)? / HUGE_PAGE * HUGE_PAGE;
    (end > start).then_some((start, end))
}

/// Advises the kernel to back the whole 2 MiB pages inside `[ptr, ptr + bytes)` with huge pages.
fn advise(ptr: *const u8, bytes: usize) {
    let Some((start, end)) = huge_range(ptr as usize, bytes) else {
        return;
    };
    #[cfg(target_os = "linux")]
    // SAFETY: `[start, end)` lies inside one live allocation of ours (it is `[ptr, ptr + bytes)`
    // shrunk to page boundaries), and MADV_HUGEPAGE only sets how the kernel backs those pages:
    // it neither reads nor changes their contents, and a refusal (EINVAL without THP) is
    // harmless, so the result is ignored.
    unsafe {
        libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = (start, end);
}

/// Advises huge pages for the memory of `v` (call it before `v` is first written, e.g. right
/// after `vec![0; n]`, whose large allocations are fresh zero pages not yet touched).
pub(crate) fn advise_slice<T>(v: &[T]) {
    advise(v.as_ptr().cast(), std::mem::size_of_val(v));
}

/// Grows `v` (empty) to hold `len` values, advising huge pages for a fresh large allocation
/// before it is touched, and fills it with `value`.
pub(crate) fn fill_fresh<T: Clone>(v: &mut Vec<T>, len: usize, value: T) {
    debug_assert!(v.is_empty());
    if v.capacity() < len {
        v.reserve_exact(len);
        let spare = v.spare_capacity_mut();
        advise(spare.as_ptr().cast(), std::mem::size_of_val(spare));
    }
    v.resize(len, value);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_advised_range_is_whole_huge_pages_inside_the_buffer() {
        for (addr, bytes) in
            [(0x1000, MIN_BYTES), (HUGE_PAGE * 7, MIN_BYTES + 3), (HUGE_PAGE * 3 + 8, 5 * HUGE_PAGE + 1)]
        {
            let bytes = bytes.max(MIN_BYTES);
            let (start, end) = huge_range(addr, bytes).unwrap();
            assert!(start >= addr && end <= addr + bytes, "{start:#x}..{end:#x} outside {addr:#x}+{bytes}");
            assert!(start % HUGE_PAGE == 0 && end % HUGE_PAGE == 0 && end > start);
            // Nothing whole is left out: less than a huge page at either end.
            assert!(start - addr < HUGE_PAGE && addr + bytes - end < HUGE_PAGE);
        }
        assert_eq!(huge_range(0x1000, MIN_BYTES - 1), None, "small buffers are left alone");
        assert_eq!(huge_range(usize::MAX - 10, MIN_BYTES), None, "no overflow at the top of memory");
    }

    #[test]
    fn advised_buffers_keep_their_contents() {
        // The advice is a hint: a large buffer filled after it reads back exactly.
        let mut v: Vec<u32> = Vec::new();
        fill_fresh(&mut v, (MIN_BYTES / 4) * 3 + 17, 7);
        assert!(v.iter().all(|&x| x == 7));
        let n = v.len();
        for (i, x) in v.iter_mut().enumerate() {
            *x = i as u32;
        }
        advise_slice(&v);
        assert!(v.iter().enumerate().all(|(i, &x)| x == i as u32) && v.len() == n);
        let z = vec![[0.0f32; 3]; MIN_BYTES / 6];
        advise_slice(&z);
        assert!(z.iter().all(|p| *p == [0.0; 3]));
    }
}
