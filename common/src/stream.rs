//! Copies into memory that is out of every cache: a replay slot last written a replay ago. A plain
//! copy first reads each destination line from memory (read-for-ownership) only to overwrite it,
//! so it moves twice the bytes; [`stream_copy`] writes around the cache instead, which made the
//! copy of a short tuple 2–2.4× faster on the development machine (docs/transport.md).

/// A cache line.
pub const LINE: usize = 64;

/// `dst.copy_from_slice(src)` with non-temporal stores where the target has them: whole 64-byte
/// lines with AVX-512 (measured the fastest, ~1.4–2× a 16-byte SSE2 streaming loop), else SSE2,
/// which every x86-64 has. The fence at the end orders the stores before whatever follows, e.g.
/// the release of the replay lock that lets the trainer read the slot.
pub fn stream_copy(dst: &mut [u8], src: &[u8]) {
    assert_eq!(dst.len(), src.len(), "stream_copy of unequal lengths");
    #[cfg(target_arch = "x86_64")]
    {
        let head = dst.as_ptr().align_offset(LINE).min(dst.len());
        let (d_head, d_rest) = dst.split_at_mut(head);
        let (s_head, s_rest) = src.split_at(head);
        d_head.copy_from_slice(s_head);
        let body = d_rest.len() / LINE * LINE;
        let (d_body, d_tail) = d_rest.split_at_mut(body);
        let (s_body, s_tail) = s_rest.split_at(body);
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: AVX-512F is present (checked above).
            unsafe { x86::stream_lines_avx512(d_body, s_body) };
        } else {
            x86::stream_lines_sse2(d_body, s_body);
        }
        d_tail.copy_from_slice(s_tail);
        // SAFETY: a plain store fence (SSE, part of x86-64).
        unsafe { std::arch::x86_64::_mm_sfence() };
    }
    #[cfg(not(target_arch = "x86_64"))]
    dst.copy_from_slice(src);
}

/// The streaming loops of [`stream_copy`]: `d` starts on a 64-byte line and both slices are a
/// whole number of lines long (the caller splits off the rest).
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::LINE;
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU must support AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub unsafe fn stream_lines_avx512(d: &mut [u8], s: &[u8]) {
        for (d, s) in d.chunks_exact_mut(LINE).zip(s.chunks_exact(LINE)) {
            // SAFETY: `d` is one 64-aligned line, `s` 64 readable bytes, loaded unaligned.
            unsafe { _mm512_stream_si512(d.as_mut_ptr() as *mut __m512i, _mm512_loadu_si512(s.as_ptr() as *const __m512i)) };
        }
    }

    pub fn stream_lines_sse2(d: &mut [u8], s: &[u8]) {
        for (d, s) in d.chunks_exact_mut(16).zip(s.chunks_exact(16)) {
            // SAFETY: SSE2 is part of x86-64; `d` is 16 bytes at a 16-aligned address (lines are
            // 64-aligned), `s` 16 readable bytes, loaded unaligned.
            unsafe { _mm_stream_si128(d.as_mut_ptr() as *mut __m128i, _mm_loadu_si128(s.as_ptr() as *const __m128i)) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{stream_copy, LINE};

    #[test]
    fn stream_copy_equals_a_plain_copy_at_any_alignment() {
        let src: Vec<u8> = (0..300u32).map(|i| (i * 7 + 3) as u8).collect();
        for len in [0, 1, 15, 16, 17, 63, 64, 65, 200, 2 * LINE + 5] {
            for s_off in 0..17 {
                for d_off in 0..17 {
                    let mut dst = vec![0xAAu8; 300];
                    stream_copy(&mut dst[d_off..d_off + len], &src[s_off..s_off + len]);
                    assert_eq!(&dst[d_off..d_off + len], &src[s_off..s_off + len], "len {len} src+{s_off} dst+{d_off}");
                    assert!(dst[..d_off].iter().chain(&dst[d_off + len..]).all(|&b| b == 0xAA), "wrote outside the slot");
                }
            }
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod x86_tests {
    use super::{x86, LINE};

    /// The SSE2 loop is the fallback on CPUs without AVX-512, so test it wherever it runs.
    #[test]
    fn sse2_loop_copies_whole_lines() {
        #[repr(align(64))]
        struct Lines([u8; 3 * LINE]);
        let src: Vec<u8> = (0..3 * LINE + 1).map(|i| (i * 13 + 1) as u8).collect();
        let mut dst = Lines([0; 3 * LINE]);
        x86::stream_lines_sse2(&mut dst.0, &src[1..]);
        assert_eq!(&dst.0[..], &src[1..]);
    }
}
