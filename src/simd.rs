//! The one thin layer over `wide`: 8-lane floats, masks, 3-vectors of lanes and gathers.
//!
//! Takes: nothing but `wide::f32x8` / `wide::i32x8`. Produces: the vocabulary the pixel
//! shader, the cubemap sampler and the rasterizer's block loop are written in.
//!
//! Why this way: `wide` picks AVX2 at compile time when `.cargo/config.toml` sets
//! `target-cpu=x86-64-v3`; without it each `f32x8` is two SSE halves, still correct. All
//! `unsafe` of the crate's hot code lives here, each with a `// SAFETY:` line. Gathers are
//! row loads transposed in registers (`gather_rgba8`, the pair gathers that fetch a bilinear
//! lookup's two horizontal taps with one load, `gather_rows8/4` for records) or, generically,
//! scalar loads into a lane array (`gather_with`): AVX2's `vgatherdps` measured no faster for
//! the 3–9 floats a lane fetches per triangle, and it would need `unsafe` intrinsics at every
//! call site. Every gather checks its indices once, in vector registers (`max_index`).
//! Measured: docs/performance.md, "Second pass" (663.6 M → 574.4 M instructions per 1080p
//! `spheres` frame, the same pixels).

use std::ops::{Add, AddAssign, Mul, Neg, Sub};

pub use wide::{f32x8 as F8, i32x8 as I8, i64x4 as I64x4};

/// Number of lanes in every 8-wide function (`*8` suffix).
pub const LANES: usize = 8;

/// Broadcast a scalar to all lanes.
#[inline(always)]
pub fn splat(v: f32) -> F8 {
    F8::splat(v)
}

/// Lane-wise `if mask { a } else { b }`, where `mask` is all-ones / all-zeros per lane
/// (the result of a comparison).
#[inline(always)]
pub fn select(mask: F8, a: F8, b: F8) -> F8 {
    mask.select(a, b)
}

/// A lane mask from 8 booleans.
#[inline(always)]
pub fn mask_from_bits(bits: u32) -> F8 {
    let lanes: [f32; 8] = std::array::from_fn(|i| {
        if bits >> i & 1 == 1 {
            f32::from_bits(u32::MAX)
        } else {
            0.0
        }
    });
    F8::from(lanes)
}

/// Bits of a lane mask (lane i -> bit i).
#[inline(always)]
pub fn mask_bits(mask: F8) -> u32 {
    mask.to_bitmask()
}

/// Lane array view.
#[inline(always)]
pub fn lanes(v: F8) -> [f32; 8] {
    v.to_array()
}

/// `(1 - x)^5` without `powf` (Schlick's Fresnel weight).
#[inline(always)]
pub fn pow5_8(x: F8) -> F8 {
    let x2 = x * x;
    x2 * x2 * x
}

/// The largest of 8 indices (unsigned), in vector registers: the one bounds check of every
/// gather below. (The scalar `iter().max()` was 8 loads, 7 compares and 7 conditional
/// moves per gather, 6 gathers per image-light lookup.)
#[inline(always)]
pub fn max_index(idx: [u32; 8]) -> usize {
    wide::u32x8::from(idx).reduce_max() as usize
}

/// True when all 8 indices are equal (one compare and a mask test).
#[inline(always)]
pub fn all_same(idx: [u32; 8]) -> bool {
    let v = wide::u32x8::from(idx);
    v.simd_eq(wide::u32x8::splat(idx[0])).all()
}

/// Gather `table[idx[i]]` for each lane. Indices out of range are a programming error and
/// panic (checked once for all lanes before the unchecked loads).
#[inline(always)]
pub fn gather8(table: &[f32], idx: [u32; 8]) -> F8 {
    let max = max_index(idx);
    assert!(
        max < table.len(),
        "gather8: index {max} out of {}",
        table.len()
    );
    // SAFETY: every index is <= max, and max < table.len() was asserted above.
    let lanes: [f32; 8] = std::array::from_fn(|i| unsafe { *table.get_unchecked(idx[i] as usize) });
    F8::from(lanes)
}

/// [`gather8`] for indices the caller keeps in range by construction (clamped texel
/// coordinates: the shadow filter's taps): each lane is clamped to the table's last index
/// with one vector `min` instead of the horizontal maximum and assert, so an index past
/// the end reads the last entry (never out of bounds). In-range lanes read exactly what
/// [`gather8`] reads. Panics on an empty table.
#[inline(always)]
pub fn gather8_clamped(table: &[f32], idx: [u32; 8]) -> F8 {
    assert!(!table.is_empty(), "gather8_clamped: empty table");
    let last = (table.len() - 1).min(u32::MAX as usize) as u32;
    let idx = wide::u32x8::from(idx).min(wide::u32x8::splat(last));
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    if last <= i32::MAX as u32 {
        use std::arch::x86_64::*;
        // SAFETY: AVX2 is enabled at compile time (this block exists only then). Every lane
        // is <= last = table.len() - 1 <= i32::MAX, so the signed 32-bit gather reads
        // inside `table`. One `vgatherdps` instead of 8 loads and inserts (the shadow taps).
        unsafe {
            let vi: __m256i = bytemuck::cast(idx);
            return bytemuck::cast(_mm256_i32gather_ps::<4>(table.as_ptr(), vi));
        }
    }
    let idx = idx.to_array();
    // SAFETY: every lane is <= last = table.len() - 1.
    let lanes: [f32; 8] = std::array::from_fn(|i| unsafe { *table.get_unchecked(idx[i] as usize) });
    F8::from(lanes)
}

/// Gather `table[idx[i]]` for each lane of a table of 32-bit words (packed RGBA8 texels),
/// as the bits of an `I8`. Indices out of range panic (checked once for all lanes).
#[inline(always)]
pub fn gather_u32_8(table: &[u32], idx: [u32; 8]) -> I8 {
    let max = idx.iter().copied().max().unwrap_or(0) as usize;
    assert!(
        max < table.len(),
        "gather_u32_8: index {max} out of {}",
        table.len()
    );
    // SAFETY: every index is <= max, and max < table.len() was asserted above.
    let lanes: [i32; 8] =
        std::array::from_fn(|i| unsafe { *table.get_unchecked(idx[i] as usize) } as i32);
    I8::from(lanes)
}

/// Gather 8 packed RGBA8 texels (`table[idx[i]]`, R in the low byte) and decode R, G, B
/// through `lut` (256 entries, e.g. the sRGB curve): three lane vectors. One load and three
/// table reads per lane, straight into lane arrays; the byte masks keep every table index
/// below 256, so only the texel indices need the (one) bounds check.
#[inline(always)]
pub fn gather_rgba8_lut(table: &[u32], idx: [u32; 8], lut: &[f32; 256]) -> [F8; 3] {
    let max = idx.iter().copied().max().unwrap_or(0) as usize;
    assert!(
        max < table.len(),
        "gather_rgba8_lut: index {max} out of {}",
        table.len()
    );
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        // SAFETY: AVX2 is enabled at compile time (this block exists only then). Every texel
        // index is <= max < table.len() (asserted above), so the word gather reads inside
        // `table`; the table indices are masked to 0..=255 and `lut` has 256 entries.
        unsafe {
            let vi: __m256i = bytemuck::cast(idx);
            let w = _mm256_i32gather_epi32::<4>(table.as_ptr() as *const i32, vi);
            let m = _mm256_set1_epi32(0xff);
            let p = lut.as_ptr();
            let r = _mm256_i32gather_ps::<4>(p, _mm256_and_si256(w, m));
            let g = _mm256_i32gather_ps::<4>(p, _mm256_and_si256(_mm256_srli_epi32::<8>(w), m));
            let b = _mm256_i32gather_ps::<4>(p, _mm256_and_si256(_mm256_srli_epi32::<16>(w), m));
            return [bytemuck::cast(r), bytemuck::cast(g), bytemuck::cast(b)];
        }
    }
    #[allow(unreachable_code)]
    let (mut r, mut g, mut b) = ([0.0f32; 8], [0.0f32; 8], [0.0f32; 8]);
    for i in 0..8 {
        // SAFETY: idx[i] <= max < table.len(), asserted above.
        let w = unsafe { *table.get_unchecked(idx[i] as usize) };
        r[i] = lut[(w & 0xff) as usize];
        g[i] = lut[((w >> 8) & 0xff) as usize];
        b[i] = lut[((w >> 16) & 0xff) as usize];
    }
    [F8::from(r), F8::from(g), F8::from(b)]
}

/// Look up 8 bytes `table[q[i] & 0xffff]` in a 16-bit-indexed byte table (the sRGB
/// quantiser of the resolve), packed little-endian into a `u64` (lane 0 in the low byte).
/// `table` holds 65 536 entries plus 3 bytes of padding (the AVX2 path gathers a 32-bit
/// word at each byte offset and keeps its low byte). Scalar twin: plain indexing.
#[inline(always)]
pub fn lut_bytes8(table: &[u8; 65539], q: I8) -> u64 {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        // SAFETY: AVX2 is enabled at compile time (this block exists only then). The
        // indices are masked to 0..=65535, so each 4-byte read at byte offset q covers
        // q..=q+3 <= 65538 < 65539 = table.len(), inside `table`.
        unsafe {
            let vi = _mm256_and_si256(bytemuck::cast(q), _mm256_set1_epi32(0xffff));
            let w = _mm256_i32gather_epi32::<1>(table.as_ptr() as *const i32, vi);
            let b = _mm256_and_si256(w, _mm256_set1_epi32(0xff));
            // 32 → 16 → 8 bits within each 128-bit half (values are 0..=255: no saturation),
            // then the low 4 bytes of each half are lanes 0..3 and 4..7.
            let p16 = _mm256_packus_epi32(b, b);
            let p8 = _mm256_packus_epi16(p16, p16);
            let lo = _mm256_extract_epi32::<0>(p8) as u32 as u64;
            let hi = _mm256_extract_epi32::<4>(p8) as u32 as u64;
            return lo | (hi << 32);
        }
    }
    #[allow(unreachable_code)]
    {
        let q = q.to_array();
        let mut out = 0u64;
        for (i, qi) in q.iter().enumerate() {
            out |= (table[(*qi & 0xffff) as usize] as u64) << (8 * i);
        }
        out
    }
}

/// Bit k set iff `data[i + k] == data[i + k - 1]`, for k in 0..32: where runs of a repeated
/// byte are (the PNG coder's run finder). Needs `1 <= i` and `i + 32 <= data.len()`. One
/// AVX2 compare and mask; scalar twin [`eq_prev_mask32_scalar`].
#[inline(always)]
pub fn eq_prev_mask32(data: &[u8], i: usize) -> u32 {
    assert!(
        i >= 1 && i + 32 <= data.len(),
        "eq_prev_mask32: window out of range"
    );
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        // SAFETY: AVX2 is enabled at compile time (this block exists only then); the two
        // unaligned 32-byte loads read data[i - 1..i + 31] and data[i..i + 32], inside
        // `data` by the assertion above.
        unsafe {
            let a = _mm256_loadu_si256(data.as_ptr().add(i) as *const __m256i);
            let b = _mm256_loadu_si256(data.as_ptr().add(i - 1) as *const __m256i);
            return _mm256_movemask_epi8(_mm256_cmpeq_epi8(a, b)) as u32;
        }
    }
    #[allow(unreachable_code)]
    eq_prev_mask32_scalar(data, i)
}

/// Scalar twin of [`eq_prev_mask32`].
pub fn eq_prev_mask32_scalar(data: &[u8], i: usize) -> u32 {
    (0..32).fold(0, |m, k| m | ((data[i + k] == data[i + k - 1]) as u32) << k)
}

/// The PNG Paeth predictor of one byte (scalar twin of [`paeth_filter_row16`]): of the
/// left `a`, upper `b` and upper-left `c` neighbours, the one closest to `a + b - c`, ties
/// in the order a, b, c (PNG specification, 9.4).
#[inline(always)]
pub fn paeth_predict(a: u8, b: u8, c: u8) -> u8 {
    let (ia, ib, ic) = (a as i16, b as i16, c as i16);
    let pa = (ib - ic).abs();
    let pb = (ia - ic).abs();
    let pc = (ia + ib - 2 * ic).abs();
    if pa <= pb && pa <= pc {
        a
    } else if pb <= pc {
        b
    } else {
        c
    }
}

/// Paeth-filter one image row: `out[x] = raw[x] - paeth(raw[x-bpp], prior[x],
/// prior[x-bpp])` (wrapping; neighbours left of the row are 0), 16 bytes at a time in
/// 16-bit lanes with AVX2, the row's first `bpp` bytes and its tail one by one through
/// [`paeth_predict`]. Every neighbour is an input byte, not a filtered one, so the lanes are
/// independent. `raw`, `prior` and `out` have the same length.
pub fn paeth_filter_row16(raw: &[u8], prior: &[u8], bpp: usize, out: &mut [u8]) {
    let n = raw.len();
    assert!(
        prior.len() == n && out.len() == n,
        "paeth_filter_row16: row lengths"
    );
    let scalar = |x: usize| {
        let (a, c) = if x >= bpp {
            (raw[x - bpp], prior[x - bpp])
        } else {
            (0, 0)
        };
        raw[x].wrapping_sub(paeth_predict(a, prior[x], c))
    };
    let head = bpp.min(n);
    for (x, o) in out[..head].iter_mut().enumerate() {
        *o = scalar(x);
    }
    #[allow(unused_mut)]
    let mut x = head;
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        use std::arch::x86_64::*;
        while x + 16 <= n {
            // SAFETY: AVX2 is enabled at compile time (this block exists only then). The
            // loads read 16 bytes at x and at x - bpp (x >= bpp), both ending at or before
            // x + 16 <= n = raw.len() = prior.len(); the store writes out[x..x + 16],
            // inside `out` (same length). Unaligned loads/stores are used throughout.
            unsafe {
                let ld = |p: *const u8| _mm256_cvtepu8_epi16(_mm_loadu_si128(p as *const __m128i));
                let r = ld(raw.as_ptr().add(x));
                let a = ld(raw.as_ptr().add(x - bpp));
                let b = ld(prior.as_ptr().add(x));
                let c = ld(prior.as_ptr().add(x - bpp));
                let pa = _mm256_abs_epi16(_mm256_sub_epi16(b, c));
                let pb = _mm256_abs_epi16(_mm256_sub_epi16(a, c));
                let pc = _mm256_abs_epi16(_mm256_sub_epi16(
                    _mm256_add_epi16(a, b),
                    _mm256_add_epi16(c, c),
                ));
                // not_a: pa > pb or pa > pc; take_c: pb > pc.
                let not_a = _mm256_or_si256(_mm256_cmpgt_epi16(pa, pb), _mm256_cmpgt_epi16(pa, pc));
                let take_c = _mm256_cmpgt_epi16(pb, pc);
                let bc = _mm256_blendv_epi8(b, c, take_c);
                let pred = _mm256_blendv_epi8(a, bc, not_a);
                let f = _mm256_and_si256(_mm256_sub_epi16(r, pred), _mm256_set1_epi16(0xff));
                // 16 × u16 (each < 256) → 16 bytes: pack within each 128-bit half, then
                // gather the two low quadwords together.
                let p = _mm256_packus_epi16(f, f);
                let q = _mm256_permute4x64_epi64::<0b1000>(p);
                _mm_storeu_si128(
                    out.as_mut_ptr().add(x) as *mut __m128i,
                    _mm256_castsi256_si128(q),
                );
            }
            x += 16;
        }
    }
    for (k, o) in out[x..].iter_mut().enumerate() {
        *o = scalar(x + k);
    }
}

/// Gather one field of a struct per lane: `f(&items[idx[i]])`. Used to transpose
/// per-triangle records (array of structs) into lanes (structure of arrays).
#[inline(always)]
pub fn gather_with<T, const N: usize>(
    items: &[T],
    idx: [u32; 8],
    f: impl Fn(&T) -> [f32; N],
) -> [F8; N] {
    let max = max_index(idx);
    assert!(
        max < items.len(),
        "gather_with: index {max} out of {}",
        items.len()
    );
    if all_same(idx) {
        // One record for all lanes (a span inside one triangle, a magnified texel): one
        // load and broadcasts instead of eight loads and a transpose.
        return f(&items[idx[0] as usize]).map(F8::splat);
    }
    let mut out = [[0.0f32; 8]; N];
    for lane in 0..8 {
        // SAFETY: idx[lane] <= max < items.len(), asserted above.
        let rec = f(unsafe { items.get_unchecked(idx[lane] as usize) });
        for k in 0..N {
            out[k][lane] = rec[k];
        }
    }
    out.map(F8::from)
}

/// [`gather_with`] for records of 8 fields: `f(&items[idx[i]])` transposed into 8 lane
/// vectors. With AVX each lane's 8 fields become one register and the 8×8 transpose is done
/// in registers (8 unpacks, 8 shuffles, 8 lane permutes) instead of 64 scalar stores and
/// reloads through a stack array. Same values, same bits.
#[inline(always)]
pub fn gather_rows8<T>(items: &[T], idx: [u32; 8], f: impl Fn(&T) -> [f32; 8]) -> [F8; 8] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use safe_arch::*;
        let max = max_index(idx);
        assert!(
            max < items.len(),
            "gather_rows8: index {max} out of {}",
            items.len()
        );
        if all_same(idx) {
            return f(&items[idx[0] as usize]).map(F8::splat);
        }
        // SAFETY: idx[k] <= max < items.len(), asserted above.
        let r = |k: usize| -> m256 {
            bytemuck::cast(f(unsafe { items.get_unchecked(idx[k] as usize) }))
        };
        let (r0, r1, r2, r3, r4, r5, r6, r7) = (r(0), r(1), r(2), r(3), r(4), r(5), r(6), r(7));
        let (t0, t1) = (unpack_lo_m256(r0, r1), unpack_hi_m256(r0, r1));
        let (t2, t3) = (unpack_lo_m256(r2, r3), unpack_hi_m256(r2, r3));
        let (t4, t5) = (unpack_lo_m256(r4, r5), unpack_hi_m256(r4, r5));
        let (t6, t7) = (unpack_lo_m256(r6, r7), unpack_hi_m256(r6, r7));
        // Field c of lanes 0..3 | field c + 4 of lanes 0..3 (and likewise for lanes 4..7).
        let q = [
            shuffle_m256::<0x44>(t0, t2),
            shuffle_m256::<0xEE>(t0, t2),
            shuffle_m256::<0x44>(t1, t3),
            shuffle_m256::<0xEE>(t1, t3),
        ];
        let p = [
            shuffle_m256::<0x44>(t4, t6),
            shuffle_m256::<0xEE>(t4, t6),
            shuffle_m256::<0x44>(t5, t7),
            shuffle_m256::<0xEE>(t5, t7),
        ];
        let lo = |c: usize| -> F8 { bytemuck::cast(permute2z_m256::<0x20>(q[c], p[c])) };
        let hi = |c: usize| -> F8 { bytemuck::cast(permute2z_m256::<0x31>(q[c], p[c])) };
        [lo(0), lo(1), lo(2), lo(3), hi(0), hi(1), hi(2), hi(3)]
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    {
        gather_with(items, idx, f)
    }
}

/// [`gather_rows8`] for records of 4 fields (a 4×4 transpose per 128-bit half).
#[inline(always)]
pub fn gather_rows4<T>(items: &[T], idx: [u32; 8], f: impl Fn(&T) -> [f32; 4]) -> [F8; 4] {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use safe_arch::*;
        let max = max_index(idx);
        assert!(
            max < items.len(),
            "gather_rows4: index {max} out of {}",
            items.len()
        );
        if all_same(idx) {
            return f(&items[idx[0] as usize]).map(F8::splat);
        }
        // SAFETY: idx[k] <= max < items.len(), asserted above.
        let r = |k: usize| -> m128 {
            bytemuck::cast(f(unsafe { items.get_unchecked(idx[k] as usize) }))
        };
        let row = |k: usize| set_m128_m256(r(k + 4), r(k));
        let (t0, t1, t2, t3) = (row(0), row(1), row(2), row(3));
        let (u0, u1) = (unpack_lo_m256(t0, t1), unpack_hi_m256(t0, t1));
        let (u2, u3) = (unpack_lo_m256(t2, t3), unpack_hi_m256(t2, t3));
        [
            bytemuck::cast(shuffle_m256::<0x44>(u0, u2)),
            bytemuck::cast(shuffle_m256::<0xEE>(u0, u2)),
            bytemuck::cast(shuffle_m256::<0x44>(u1, u3)),
            bytemuck::cast(shuffle_m256::<0xEE>(u1, u3)),
        ]
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    {
        gather_with(items, idx, f)
    }
}

/// Gather 8 RGBA texels (`table[idx[i]]`, 16 bytes each) as three lane vectors R, G, B.
///
/// With AVX the 8 texels are loaded as 128-bit rows (texel i and i + 4 share one 256-bit
/// register) and transposed 4×4 inside each half with unpack/shuffle — 8 loads and 8
/// shuffles, where the generic [`gather_with`] does 24 scalar loads and stores through a
/// stack array. Measured on the background pass of `spheres` at 1080p (callgrind,
/// 1 thread): 114 M → see DESIGN.md for the after figure.
#[inline(always)]
pub fn gather_rgba8(table: &[[f32; 4]], idx: [u32; 8]) -> [F8; 3] {
    let max = max_index(idx);
    assert!(
        max < table.len(),
        "gather_rgba8: index {max} out of {}",
        table.len()
    );
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use safe_arch::*;
        let row = |k: usize| {
            // SAFETY: idx[k], idx[k + 4] <= max < table.len(), asserted above. (The checked
            // `&table[i]` repeated the test per load: 16 compares and branches per gather.)
            let (lo, hi) = unsafe {
                (
                    table.get_unchecked(idx[k] as usize),
                    table.get_unchecked(idx[k + 4] as usize),
                )
            };
            set_m128_m256(load_unaligned_m128(hi), load_unaligned_m128(lo))
        };
        transpose_rgb(row(0), row(1), row(2), row(3))
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    {
        gather_with(table, idx, |t| [t[0], t[1], t[2]])
    }
}

/// Gather 8 pairs of neighbouring RGBA texels, `table[idx[i]]` and `table[idx[i] + 1]`, as
/// two sets of R, G, B lanes (the two horizontal taps of a bilinear lookup; alpha ignored).
/// Same values as two [`gather_rgba8`] calls. Indices with `idx[i] + 1` out of range are a
/// programming error and panic.
///
/// With AVX each pair is one 32-byte load (the two texels are adjacent), transposed as in
/// [`gather_rgba8`] and regrouped by 128-bit halves: 8 loads, 14 shuffles and 6 lane
/// permutes with one bounds check, where two `gather_rgba8` calls take 16 loads, 8 inserts,
/// 14 shuffles and two checks.
#[inline(always)]
pub fn gather_rgba_pair8(table: &[[f32; 4]], idx: [u32; 8]) -> ([F8; 3], [F8; 3]) {
    let max = max_index(idx);
    assert!(
        max + 1 < table.len(),
        "gather_rgba_pair8: index {max} + 1 out of {}",
        table.len()
    );
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use safe_arch::*;
        let pair = |k: usize| -> m256 {
            // SAFETY: idx[k] + 1 <= max + 1 < table.len() (asserted above): the 8 floats
            // from texel idx[k] are texels idx[k] and idx[k] + 1; [f32; 8] needs only the
            // alignment of f32.
            load_unaligned_m256(unsafe {
                &*(table.as_ptr().add(idx[k] as usize) as *const [f32; 8])
            })
        };
        let lo = transpose_rgb(pair(0), pair(1), pair(2), pair(3)); // left 0..3 | right 0..3
        let hi = transpose_rgb(pair(4), pair(5), pair(6), pair(7)); // left 4..7 | right 4..7
        let half = |a: F8, b: F8| -> (F8, F8) {
            let (a, b): (m256, m256) = (bytemuck::cast(a), bytemuck::cast(b));
            (
                bytemuck::cast(permute2z_m256::<0x20>(a, b)),
                bytemuck::cast(permute2z_m256::<0x31>(a, b)),
            )
        };
        let (lr, rr) = half(lo[0], hi[0]);
        let (lg, rg) = half(lo[1], hi[1]);
        let (lb, rb) = half(lo[2], hi[2]);
        ([lr, lg, lb], [rr, rg, rb])
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    {
        (
            gather_rgba8(table, idx),
            gather_rgba8(table, idx.map(|i| i + 1)),
        )
    }
}

/// Gather 8 pairs of neighbouring two-float records (`table[idx[i]]`, `table[idx[i] + 1]`,
/// e.g. a 2-channel lookup table's two horizontal taps) as four lane vectors: first record's
/// x and y, second record's x and y. Same values as two [`gather_with`] calls; indices with
/// `idx[i] + 1` out of range panic. With AVX: one 16-byte load per lane and a 4×4 transpose
/// per 128-bit half.
#[inline(always)]
pub fn gather_pair2x8(table: &[[f32; 2]], idx: [u32; 8]) -> [F8; 4] {
    let max = max_index(idx);
    assert!(
        max + 1 < table.len(),
        "gather_pair2x8: index {max} + 1 out of {}",
        table.len()
    );
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    {
        use safe_arch::*;
        let load = |i: u32| -> m128 {
            // SAFETY: i + 1 <= max + 1 < table.len() (asserted above): the 4 floats from
            // record i are records i and i + 1; [f32; 4] needs only the alignment of f32.
            load_unaligned_m128(unsafe { &*(table.as_ptr().add(i as usize) as *const [f32; 4]) })
        };
        let row = |k: usize| set_m128_m256(load(idx[k + 4]), load(idx[k]));
        let (t0, t1, t2, t3) = (row(0), row(1), row(2), row(3));
        let u0 = unpack_lo_m256(t0, t1);
        let u1 = unpack_hi_m256(t0, t1);
        let u2 = unpack_lo_m256(t2, t3);
        let u3 = unpack_hi_m256(t2, t3);
        [
            bytemuck::cast(shuffle_m256::<0x44>(u0, u2)),
            bytemuck::cast(shuffle_m256::<0xEE>(u0, u2)),
            bytemuck::cast(shuffle_m256::<0x44>(u1, u3)),
            bytemuck::cast(shuffle_m256::<0xEE>(u1, u3)),
        ]
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    {
        let [a, b] = gather_with(table, idx, |t| *t);
        let [c, d] = gather_with(table, idx.map(|i| i + 1), |t| *t);
        [a, b, c, d]
    }
}

/// Gather 8 pairs of neighbouring RGB texels (12 bytes each, e.g. `glam::Vec3`):
/// `table[idx[i]]` and `table[idx[i] + 1]` as two sets of R, G, B lanes — the two
/// horizontal taps of a bilinear lookup in a row-major image. Same values as two
/// [`gather_with`] calls. Indices with `idx[i] + 1` out of range are a programming error and
/// panic.
///
/// With AVX each texel is one unaligned 16-byte load (its fourth float, the next texel's
/// red, is ignored) and the 8 rows are transposed as in [`gather_rgba8`]; a load that would
/// end past the table (the last texel's) falls back to the generic gather. Measured on the
/// background of `spheres` at 1080p (callgrind, 1 thread, with the other pair gathers):
/// 85.6 M → 68.6 M (docs/performance.md, "Second pass").
#[inline(always)]
pub fn gather_rgb_pair8(table: &[[f32; 3]], idx: [u32; 8]) -> ([F8; 3], [F8; 3]) {
    let max = max_index(idx);
    assert!(
        max + 1 < table.len(),
        "gather_rgb_pair8: index {max} + 1 out of {}",
        table.len()
    );
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    if max + 3 <= table.len() {
        use safe_arch::*;
        let flat: &[f32] = bytemuck::cast_slice(table);
        let load = |i: u32, off: usize| -> m128 {
            let at = 3 * i as usize + off;
            // SAFETY: i <= max and off <= 3, so at + 4 <= 3·max + 7 <= 3·table.len() =
            // flat.len() (max + 3 <= table.len() checked above); [f32; 4] needs only the
            // alignment of f32.
            load_unaligned_m128(unsafe { &*(flat.as_ptr().add(at) as *const [f32; 4]) })
        };
        let row = |k: usize, off: usize| set_m128_m256(load(idx[k + 4], off), load(idx[k], off));
        let left = transpose_rgb(row(0, 0), row(1, 0), row(2, 0), row(3, 0));
        let right = transpose_rgb(row(0, 3), row(1, 3), row(2, 3), row(3, 3));
        return (left, right);
    }
    let next = idx.map(|i| i + 1);
    (
        gather_with(table, idx, |t| *t),
        gather_with(table, next, |t| *t),
    )
}

/// Rows (texel i | texel i + 4, four floats each, the fourth ignored) to R, G, B lanes:
/// a 4×4 transpose inside each 128-bit half (4 unpacks, 3 shuffles).
#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
#[inline(always)]
fn transpose_rgb(
    t0: safe_arch::m256,
    t1: safe_arch::m256,
    t2: safe_arch::m256,
    t3: safe_arch::m256,
) -> [F8; 3] {
    use safe_arch::*;
    let u0 = unpack_lo_m256(t0, t1); // r0 r1 g0 g1 | r4 r5 g4 g5
    let u1 = unpack_hi_m256(t0, t1); // b0 b1 a0 a1 | b4 b5 a4 a5
    let u2 = unpack_lo_m256(t2, t3); // r2 r3 g2 g3 | r6 r7 g6 g7
    let u3 = unpack_hi_m256(t2, t3); // b2 b3 a2 a3 | b6 b7 a6 a7
    let r = shuffle_m256::<0x44>(u0, u2);
    let g = shuffle_m256::<0xEE>(u0, u2);
    let b = shuffle_m256::<0x44>(u1, u3);
    [bytemuck::cast(r), bytemuck::cast(g), bytemuck::cast(b)]
}

/// Store 8 lanes of R, G, B as 8 consecutive `[f32; 3]` (e.g. `glam::Vec3`) — the inverse
/// of [`gather_rgba8`]'s transpose, so a shaded span goes to the tile in 8 vector stores
/// instead of 3 lane arrays and 24 scalar moves. `out` may be shorter than 8 (a span at the
/// image edge): only its pixels are written. Same bits as storing each lane.
#[inline(always)]
pub fn store_rgb8(c: V3x8, out: &mut [[f32; 3]]) {
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    if out.len() >= 8 {
        use safe_arch::*;
        let (r, g, b): (m256, m256, m256) = (
            bytemuck::cast(c.x),
            bytemuck::cast(c.y),
            bytemuck::cast(c.z),
        );
        let z = zeroed_m256();
        let u0 = unpack_lo_m256(r, g); // r0 g0 r1 g1 | r4 g4 r5 g5
        let u1 = unpack_hi_m256(r, g); // r2 g2 r3 g3 | r6 g6 r7 g7
        let u2 = unpack_lo_m256(b, z); // b0 0 b1 0 | b4 0 b5 0
        let u3 = unpack_hi_m256(b, z); // b2 0 b3 0 | b6 0 b7 0
        let t = [
            shuffle_m256::<0x44>(u0, u2), // pixel 0 | pixel 4
            shuffle_m256::<0xEE>(u0, u2), // pixel 1 | pixel 5
            shuffle_m256::<0x44>(u1, u3), // pixel 2 | pixel 6
            shuffle_m256::<0xEE>(u1, u3), // pixel 3 | pixel 7
        ];
        let px = |k: usize| -> [f32; 4] {
            let v = if k < 4 {
                cast_to_m128_from_m256(t[k])
            } else {
                extract_m128_from_m256::<1>(t[k - 4])
            };
            v.to_array()
        };
        // Pixels 0..7 as 16-byte stores, each one's fourth float overwritten by the next
        // pixel; pixel 7 as its three floats (a 16-byte store would leave the span).
        let p = out.as_mut_ptr() as *mut f32;
        for k in 0..7 {
            // SAFETY: out.len() >= 8, so the 16 bytes at pixel k < 7 end inside pixel k + 1.
            unsafe { std::ptr::write_unaligned(p.add(3 * k) as *mut [f32; 4], px(k)) };
        }
        let last = px(7);
        out[7] = [last[0], last[1], last[2]];
        return;
    }
    let (r, g, b) = (c.x.to_array(), c.y.to_array(), c.z.to_array());
    for (lane, px) in out.iter_mut().take(8).enumerate() {
        *px = [r[lane], g[lane], b[lane]];
    }
}

/// Per-lane offsets of the three edge functions of a triangle along a row of 8 pixels:
/// lane i gets `i·step[k]`, split in two halves of 4 × i64 (AVX2 has 64-bit compares).
#[derive(Clone, Copy, Debug)]
pub struct EdgeSteps8 {
    lo: [I64x4; 3],
    hi: [I64x4; 3],
}

impl EdgeSteps8 {
    #[inline(always)]
    pub fn new(step: [i64; 3]) -> Self {
        let lane = |k: usize, base: i64| {
            I64x4::from([
                base * step[k],
                (base + 1) * step[k],
                (base + 2) * step[k],
                (base + 3) * step[k],
            ])
        };
        Self {
            lo: [lane(0, 0), lane(1, 0), lane(2, 0)],
            hi: [lane(0, 4), lane(1, 4), lane(2, 4)],
        }
    }
}

/// Bit i set when all three edge values `e[k] + i·step[k]` are > 0 (the pixel i of the
/// row is inside the triangle). Exact: edge values are 64-bit integers.
#[inline(always)]
pub fn edge_mask8(e: [i64; 3], steps: &EdgeSteps8) -> u32 {
    let z = I64x4::ZERO;
    let mut lo = I64x4::splat(-1);
    let mut hi = I64x4::splat(-1);
    for ((&ek, &sl), &sh) in e.iter().zip(&steps.lo).zip(&steps.hi) {
        let ek = I64x4::splat(ek);
        lo &= (ek + sl).simd_gt(z);
        hi &= (ek + sh).simd_gt(z);
    }
    lo.to_bitmask() | hi.to_bitmask() << 4
}

/// Scalar twin of [`edge_mask8`].
pub fn edge_mask(e: [i64; 3], step: [i64; 3]) -> u32 {
    (0..8)
        .filter(|&i| (0..3).all(|k| e[k] + i as i64 * step[k] > 0))
        .fold(0, |m, i| m | 1 << i)
}

/// Lane index 0..7 as floats.
#[inline(always)]
pub fn iota8() -> F8 {
    F8::from([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
}

/// Reinterpret integer lanes as float bits.
#[inline(always)]
pub fn i8_bits_to_f8(v: I8) -> F8 {
    wide::bytemuck::cast(v)
}

/// Reinterpret float lanes as integer bits.
#[inline(always)]
pub fn f8_bits_to_i8(v: F8) -> I8 {
    wide::bytemuck::cast(v)
}

/// Lanes of a non-negative float, truncated, as `u32` indices (negative and NaN lanes give 0).
#[inline(always)]
pub fn to_u32_lanes(v: F8) -> [u32; 8] {
    let v = select(v.simd_ge(F8::ZERO), v, F8::ZERO);
    // The max in vector registers (a lane past i32::MAX truncates to i32::MIN → 0).
    v.trunc_int().max(I8::ZERO).to_array().map(|i| i as u32)
}

/// Lane-wise minimum with `f32::min`'s NaN rule: a NaN operand is ignored (the other one
/// is returned; NaN only when both are).
#[inline(always)]
pub fn min_num8(a: F8, b: F8) -> F8 {
    select(a.simd_ne(a), b, select(b.simd_ne(b), a, a.min(b)))
}

/// Lane-wise maximum with `f32::max`'s NaN rule (see [`min_num8`]).
#[inline(always)]
pub fn max_num8(a: F8, b: F8) -> F8 {
    select(a.simd_ne(a), b, select(b.simd_ne(b), a, a.max(b)))
}

/// Replace NaN lanes by `fallback`.
#[inline(always)]
pub fn nan_to8(v: F8, fallback: F8) -> F8 {
    select(v.simd_eq(v), v, fallback)
}

/// Three lanes-of-floats: 8 vectors at once (structure of arrays).
#[derive(Clone, Copy, Debug)]
pub struct V3x8 {
    pub x: F8,
    pub y: F8,
    pub z: F8,
}

impl V3x8 {
    #[inline(always)]
    pub fn new(x: F8, y: F8, z: F8) -> Self {
        Self { x, y, z }
    }
    #[inline(always)]
    pub fn splat(v: glam::Vec3) -> Self {
        Self::new(splat(v.x), splat(v.y), splat(v.z))
    }
    #[inline(always)]
    pub fn zero() -> Self {
        Self::new(F8::ZERO, F8::ZERO, F8::ZERO)
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> F8 {
        self.x.mul_add(o.x, self.y.mul_add(o.y, self.z * o.z))
    }
    #[inline(always)]
    pub fn length_squared(self) -> F8 {
        self.dot(self)
    }
    /// Normalise; a zero vector stays zero (no NaN from 0/0).
    #[inline(always)]
    pub fn normalize_or_zero(self) -> Self {
        let len2 = self.length_squared();
        // A true division: `F8::recip` is the 12-bit hardware approximation.
        let inv = select(len2.simd_gt(splat(1e-30)), F8::ONE / len2.sqrt(), F8::ZERO);
        self * inv
    }
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        Self::new(
            self.y.mul_sub(o.z, self.z * o.y),
            self.z.mul_sub(o.x, self.x * o.z),
            self.x.mul_sub(o.y, self.y * o.x),
        )
    }
    #[inline(always)]
    pub fn mul_add(self, s: F8, acc: Self) -> Self {
        Self::new(
            self.x.mul_add(s, acc.x),
            self.y.mul_add(s, acc.y),
            self.z.mul_add(s, acc.z),
        )
    }
    #[inline(always)]
    pub fn hadamard(self, o: Self) -> Self {
        Self::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }
    #[inline(always)]
    pub fn select(mask: F8, a: Self, b: Self) -> Self {
        Self::new(
            select(mask, a.x, b.x),
            select(mask, a.y, b.y),
            select(mask, a.z, b.z),
        )
    }
    /// Lane `i` as a scalar vector.
    #[inline(always)]
    pub fn lane(self, i: usize) -> glam::Vec3 {
        glam::Vec3::new(
            self.x.to_array()[i],
            self.y.to_array()[i],
            self.z.to_array()[i],
        )
    }
    /// Build from 8 scalar vectors.
    pub fn from_lanes(v: [glam::Vec3; 8]) -> Self {
        Self::new(
            F8::from(v.map(|p| p.x)),
            F8::from(v.map(|p| p.y)),
            F8::from(v.map(|p| p.z)),
        )
    }
}

impl Add for V3x8 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}
impl AddAssign for V3x8 {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}
impl Sub for V3x8 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Self::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}
impl Neg for V3x8 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self::new(-self.x, -self.y, -self.z)
    }
}
impl Mul<F8> for V3x8 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, s: F8) -> Self {
        Self::new(self.x * s, self.y * s, self.z * s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_max_num_lanes_match_f32_min_max() {
        let vals = [
            0.0,
            -0.0,
            1.5,
            -2.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            3.0,
        ];
        for &a in &vals {
            let a8 = splat(a);
            let b8 = F8::from(vals);
            let (mn, mx) = (lanes(min_num8(a8, b8)), lanes(max_num8(a8, b8)));
            for (i, &b) in vals.iter().enumerate() {
                for (got, want) in [(mn[i], a.min(b)), (mx[i], a.max(b))] {
                    assert!(
                        got == want || (got.is_nan() && want.is_nan()),
                        "{a} {b}: {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn masks_round_trip() {
        for bits in [0u32, 1, 0x80, 0xA5, 0xFF] {
            assert_eq!(mask_bits(mask_from_bits(bits)), bits);
        }
    }

    #[test]
    fn gather_reads_each_lane() {
        let t: Vec<f32> = (0..20).map(|i| i as f32 * 1.5).collect();
        let g = gather8(&t, [0, 19, 3, 3, 7, 1, 2, 10]);
        assert_eq!(g.to_array(), [0.0, 28.5, 4.5, 4.5, 10.5, 1.5, 3.0, 15.0]);
    }

    #[test]
    fn clamped_gather_reads_in_range_lanes_and_clamps_the_rest() {
        let t: Vec<f32> = (0..20).map(|i| i as f32 * 1.5).collect();
        let idx = [0, 19, 3, 3, 7, 1, 2, 10];
        assert_eq!(
            gather8_clamped(&t, idx).to_array(),
            gather8(&t, idx).to_array()
        );
        let g = gather8_clamped(&t, [20, u32::MAX, 5, 19, 0, 100, 18, 7]);
        assert_eq!(g.to_array(), [28.5, 28.5, 7.5, 28.5, 0.0, 28.5, 27.0, 10.5]);
    }

    #[test]
    fn edge_mask_lanes_match_scalar() {
        let mut seed = 12345u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 2_000_001) as i64 - 1_000_000
        };
        for _ in 0..10_000 {
            let e = [next() << 20, next(), next() * 3];
            let s = [next() << 10, next(), -next()];
            assert_eq!(
                edge_mask8(e, &EdgeSteps8::new(s)),
                edge_mask(e, s),
                "e={e:?} s={s:?}"
            );
        }
    }

    #[test]
    fn gather_rgba8_transposes_every_lane() {
        let table: Vec<[f32; 4]> = (0..50)
            .map(|i| [i as f32, 100.0 + i as f32, 200.0 + i as f32, -1.0])
            .collect();
        let idx = [3, 49, 0, 7, 7, 21, 13, 2];
        let [r, g, b] = gather_rgba8(&table, idx);
        for (lane, &i) in idx.iter().enumerate() {
            assert_eq!(r.to_array()[lane], i as f32);
            assert_eq!(g.to_array()[lane], 100.0 + i as f32);
            assert_eq!(b.to_array()[lane], 200.0 + i as f32);
        }
    }

    #[test]
    fn normalize_zero_is_zero() {
        let v = V3x8::zero().normalize_or_zero();
        assert!(v.x.to_array().iter().all(|x| *x == 0.0));
    }
}
