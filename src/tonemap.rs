//! Tone: exposure, tone curve and the sRGB transfer, scalar and 8 lanes at a time.
//!
//! Takes: linear HDR radiance values. Produces: 8-bit sRGB levels (or the tone-mapped
//! values). Shared by the tile pass, which encodes each tile while it is in cache
//! (`render::render_encoded`, asked for by the CLI when it writes a PNG), and the resolve,
//! which encodes what the tile pass did not; both call the same [`encode_values`] on the
//! same cuts of the same values, so they give the same bytes (tested in `resolve`). It
//! sits below the rasterizer's layers so the tile pass can use it without importing the
//! resolve, which comes after it in the data flow.
//!
//! The sRGB transfer function goes through a 64 Ki-entry table indexed by the tone-mapped
//! value (in [0, 1]) quantised to 16 bits: the table's worst error is 0.05 of an 8-bit
//! level (at the steepest, darkest end), and it replaces 3 `powf` per pixel. The table is
//! built by bisection at the 255 steps of its (monotone) value instead of 65 536 `powf`
//! (~1.3 ms of a cold process's resolve); a test checks it equals the direct table entry
//! for entry.

use crate::scene::Tonemap;
use crate::simd::{self, F8, select, splat};
use glam::Vec3;
use std::sync::OnceLock;

/// Linear → sRGB (the IEC 61966-2-1 curve), for values in [0, 1]: the output module's
/// [`crate::output::linear_to_srgb`], the one definition.
#[inline]
pub fn srgb_encode(x: f32) -> f32 {
    crate::output::linear_to_srgb(x)
}

/// sRGB → linear ([`crate::output::srgb_to_linear`]).
#[inline]
pub fn srgb_decode(x: f32) -> f32 {
    crate::output::srgb_to_linear(x)
}

/// Entry `i` of the sRGB table: the 8-bit level of `i / 65535`.
#[inline]
pub fn lut_entry(i: u32) -> u8 {
    (srgb_encode(i as f32 / 65535.0) * 255.0).round() as u8
}

/// The sRGB table built entry by entry ([`lut_entry`] 65 536 times): the oracle of
/// [`lut`]'s bisection.
pub fn lut_direct() -> Vec<u8> {
    (0..=65535u32).map(lut_entry).collect()
}

/// The sRGB table: for each level k, the first entry with value ≥ k by bisection
/// (the curve is monotone), then runs filled — equal to [`lut_direct`] (tested). Three
/// bytes of padding (255) follow the 65 536 entries, for [`simd::lut_bytes8`]'s word
/// gathers.
pub fn lut() -> &'static [u8; 65539] {
    static LUT: OnceLock<Box<[u8; 65539]>> = OnceLock::new();
    LUT.get_or_init(|| {
        let mut t = Box::new([0u8; 65539]);
        let mut start = 0usize;
        for k in 1..=255u32 {
            // First i in [start, 65536) with lut_entry(i) >= k (65536: none).
            let (mut lo, mut hi) = (start, 65536usize);
            while lo < hi {
                let mid = (lo + hi) / 2;
                if (lut_entry(mid as u32) as u32) >= k {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            t[start..lo].fill((k - 1) as u8);
            start = lo;
        }
        t[start..].fill(255);
        t
    })
}

/// The tone curve, per channel, for exposed linear radiance `x` ≥ 0. Output in [0, 1].
#[inline]
pub fn tonemap(x: f32, op: Tonemap) -> f32 {
    // Clamped above as well: the ACES rational overflows to Inf/Inf = NaN near f32::MAX
    // (a 1e30 light made pure-white pixels black); every curve is 1 long before 1e6.
    let x = if x.is_finite() {
        x.clamp(0.0, 1e6)
    } else {
        0.0
    };
    let y = match op {
        Tonemap::None => x,
        // Narkowicz 2015, the ACES filmic curve fitted for sRGB displays.
        Tonemap::Aces => (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14),
        Tonemap::Reinhard => x / (1.0 + x),
    };
    y.clamp(0.0, 1.0)
}

/// One pixel to 8-bit sRGB.
#[inline]
pub fn encode_pixel(c: Vec3, scale: f32, op: Tonemap) -> [u8; 3] {
    let t = lut();
    let q = |x: f32| t[(tonemap(x * scale, op) * 65535.0 + 0.5) as usize];
    [q(c.x), q(c.y), q(c.z)]
}

/// [`tonemap`], 8 values at a time.
#[inline(always)]
pub fn tonemap8(x: F8, op: Tonemap) -> F8 {
    let x = select(x.is_finite(), x.max(F8::ZERO).min(splat(1e6)), F8::ZERO);
    let y = match op {
        Tonemap::None => x,
        Tonemap::Aces => {
            let num = x * x.mul_add(splat(2.51), splat(0.03));
            let den = x.mul_add(x.mul_add(splat(2.43), splat(0.59)), splat(0.14));
            num / den
        }
        Tonemap::Reinhard => x / (F8::ONE + x),
    };
    y.max(F8::ZERO).min(F8::ONE)
}

/// Encode linear channel values (any channel order) to 8-bit sRGB: 8 at a time through
/// [`tonemap8`] and the table lookup [`simd::lut_bytes8`], the rest one by one. Equal to
/// [`encode_pixel`] value for value (tested). Measured (callgrind, 1080p, one thread):
/// 86 M instructions per resolve with the table read lane by lane, see docs/performance.md.
pub fn encode_values(src: &[f32], dst: &mut [u8], scale: f32, op: Tonemap) {
    let t = lut();
    let n8 = src.len() / 8 * 8;
    for (s8, d8) in src[..n8].chunks_exact(8).zip(dst[..n8].chunks_exact_mut(8)) {
        let v = F8::from(<[f32; 8]>::try_from(s8).expect("8 values"));
        let q = (tonemap8(v * splat(scale), op) * splat(65535.0)).round_int();
        d8.copy_from_slice(&simd::lut_bytes8(t, q).to_le_bytes());
    }
    for k in n8..src.len() {
        dst[k] = t[(tonemap(src[k] * scale, op) * 65535.0 + 0.5) as usize];
    }
}

/// Encode one finished tile (`color`: its radiance values, `stride` per row; `n` × `rows`:
/// the part inside the image) into `rgb8` (`TILE_PIXELS * 3` bytes, the same
/// layout): each row of the rect through [`encode_values`], cut exactly as
/// [`crate::resolve::resolve_background`] cuts the tile rows it encodes, so that the two give the same
/// bytes (the 8-lane groups start at the same values, the scalar tail is the same values).
/// What the tile pass runs with [`crate::render::render_encoded`].
pub fn encode_tile(
    color: &[Vec3],
    stride: usize,
    (n, rows): (usize, usize),
    exposure: f32,
    op: Tonemap,
    rgb8: &mut [u8],
) {
    let scale = exposure.exp2();
    for r in 0..rows {
        let o = r * stride;
        let vals: &[f32] = bytemuck::cast_slice(&color[o..o + n]);
        encode_values(vals, &mut rgb8[o * 3..(o + n) * 3], scale, op);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lut_matches_exact_encode_within_half_a_level() {
        for i in 0..=1000 {
            let x = i as f32 / 1000.0;
            let exact = srgb_encode(x) * 255.0;
            let got = encode_pixel(Vec3::splat(x), 1.0, Tonemap::None)[0] as f32;
            assert!((exact - got).abs() <= 0.55, "x={x}: {exact} vs {got}");
        }
    }

    #[test]
    fn bisected_lut_equals_direct_table() {
        assert_eq!(&lut()[..65536], &lut_direct()[..]);
        assert_eq!(lut()[65536..], [255; 3]);
    }

    /// The 8-lane encode (tone map in lanes + gathered table bytes) equals the scalar
    /// encode value for value, including lengths that leave a scalar tail, NaN, Inf,
    /// negatives and values past the curve's end.
    #[test]
    fn encode_values_lanes_match_scalar() {
        let mut xs: Vec<f32> = (0..4099)
            .map(|i| (i as f32 * 0.618).fract().powi(3) * 4.0)
            .collect();
        xs.extend([
            f32::NAN,
            f32::INFINITY,
            -1.0,
            0.0,
            1e-9,
            3e38,
            1.0,
            0.5,
            255.0,
        ]);
        for op in [Tonemap::None, Tonemap::Aces, Tonemap::Reinhard] {
            for len in [xs.len(), xs.len() - 3, 7, 0] {
                let mut got = vec![0u8; len];
                encode_values(&xs[..len], &mut got, 1.7, op);
                for (k, x) in xs[..len].iter().enumerate() {
                    let want = encode_pixel(Vec3::splat(*x), 1.7, op)[0];
                    assert_eq!(got[k], want, "{op:?} value {x} at {k}");
                }
            }
        }
    }

    /// Every index of the table, through the lanes, equals plain indexing (and the index
    /// mask keeps out-of-range lane values inside the table).
    #[test]
    fn lut_bytes8_matches_indexing() {
        let t = lut();
        for base in (0..65536u32).step_by(8) {
            let q: [i32; 8] = std::array::from_fn(|i| (base + i as u32) as i32);
            let got = simd::lut_bytes8(t, crate::simd::I8::from(q)).to_le_bytes();
            for i in 0..8 {
                assert_eq!(got[i], t[base as usize + i], "index {}", base as usize + i);
            }
        }
        let wild = crate::simd::I8::from([-1, 65536, 70000, i32::MAX, i32::MIN, 3, 65535, 0]);
        let got = simd::lut_bytes8(t, wild).to_le_bytes();
        let want = [-1i32, 65536, 70000, i32::MAX, i32::MIN, 3, 65535, 0]
            .map(|q| t[(q & 0xffff) as usize]);
        assert_eq!(got, want);
    }

    #[test]
    fn tonemap_lanes_match_scalar() {
        let xs = [0.0, 1e-6, 0.01, 0.18, 1.0, 4.0, 100.0, 3e38];
        for op in [Tonemap::None, Tonemap::Aces, Tonemap::Reinhard] {
            let y8 = tonemap8(F8::from(xs), op).to_array();
            for (i, x) in xs.iter().enumerate() {
                assert!((y8[i] - tonemap(*x, op)).abs() < 1e-6, "{op:?} {x}");
            }
            assert_eq!(tonemap8(F8::splat(f32::NAN), op).to_array(), [0.0; 8]);
        }
    }

    #[test]
    fn tonemaps_are_monotone_and_bounded() {
        for op in [Tonemap::None, Tonemap::Aces, Tonemap::Reinhard] {
            let mut prev = -1.0;
            for i in 0..2000 {
                let y = tonemap(i as f32 * 0.01, op);
                assert!((0.0..=1.0).contains(&y) && y >= prev, "{op:?} at {i}");
                prev = y;
            }
            assert_eq!(tonemap(f32::NAN, op), 0.0);
            assert_eq!(tonemap(f32::INFINITY, op), 0.0);
            // The brightest finite radiance is white, not black.
            assert!(tonemap(f32::MAX, op) > 0.999);
            assert!(
                tonemap8(F8::splat(f32::MAX), op)
                    .to_array()
                    .iter()
                    .all(|y| *y > 0.999)
            );
        }
    }
}
