//! Resolve: linear radiance → display pixels.
//!
//! Takes: the frame's linear HDR radiance (tile-major, as the tiles wrote it). Produces:
//! row-major 8-bit sRGB RGB: exposure (× 2^EV), tone map, sRGB transfer, quantise.
//!
//! The sRGB transfer function goes through a 64 Ki-entry table indexed by the tone-mapped
//! value (in [0, 1]) quantised to 16 bits: the table's worst error is 0.05 of an 8-bit
//! level (at the steepest, darkest end), and it replaces 3 `powf` per pixel. The table is
//! built by bisection at the 255 steps of its (monotone) value instead of 65 536 `powf`
//! (~1.3 ms of a cold process's resolve); a test checks it equals the direct table entry
//! for entry.
//!
//! Rows are resolved in bands of 16 on the rayon pool, each 64-pixel tile row straight from
//! the tile-major frame into the output, with no allocation per pixel or row. The
//! `--background` modes other than `env` ([`Background`]) are applied here, after the tone
//! map, from the frame's triangle ids: a plain colour is written as the exact bytes asked
//! for, and `transparent` gives RGBA with alpha = coverage.
//!
//! When the tile pass already encoded the frame ([`encode_tile`], run by
//! `render::render_encoded` on each tile right after it is shaded, while its 48 KiB of
//! radiance is in the core's cache; the CLI asks for it when writing a PNG), the resolve
//! copies those bytes instead (192 bytes per tile row) and only applies the background
//! mode: the encode's work is the same, but done on data in cache instead of reading the
//! 25 MB tile-major radiance back from memory after the frame. Measured on the 1080p
//! `spheres` frame (callgrind, one thread; docs/performance.md, "Resolve and PNG,
//! 2026-12-25"): the resolve 45.9 M → 8.4 M instructions, the tile pass +44.5 M.

use crate::frame::Frame;
use crate::output::Background;
use crate::raster::tile::{TILE, TILE_PIXELS, TileRect};
use crate::scene::NO_TRIANGLE;
use crate::scene::Tonemap;
use crate::simd::{self, F8, select, splat};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::OnceLock;

/// Linear → sRGB (the IEC 61966-2-1 curve), for values in [0, 1].
#[inline]
pub fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB → linear.
#[inline]
pub fn srgb_decode(x: f32) -> f32 {
    if x <= 0.040_45 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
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

/// Encode one finished tile (`color`: its `TILE_PIXELS` radiance values, row stride
/// `TILE`; `rect`: the part inside the image) into `rgb8` (`TILE_PIXELS * 3` bytes, the same
/// layout): each row of the rect through [`encode_values`], cut exactly as
/// [`resolve_background`] cuts the tile rows it encodes, so that the two give the same
/// bytes (the 8-lane groups start at the same values, the scalar tail is the same values).
/// What the tile pass runs with [`crate::render::render_encoded`].
pub fn encode_tile(color: &[Vec3], rect: TileRect, exposure: f32, op: Tonemap, rgb8: &mut [u8]) {
    let scale = exposure.exp2();
    let n = (rect.x1 - rect.x0) as usize;
    for r in 0..(rect.y1 - rect.y0) as usize {
        let o = r * TILE as usize;
        let vals: &[f32] = bytemuck::cast_slice(&color[o..o + n]);
        encode_values(vals, &mut rgb8[o * 3..(o + n) * 3], scale, op);
    }
}

/// Image rows per rayon task of [`resolve`].
const BAND: usize = 16;

/// Resolve a frame to row-major RGB8. Each image row is assembled from the 64-pixel tile
/// rows it crosses (contiguous in the tile-major frame), so the layout change costs nothing
/// beyond the one pass that tone maps.
pub fn resolve(frame: &Frame, exposure: f32, op: Tonemap) -> Vec<u8> {
    resolve_background(frame, exposure, op, Background::Env).0
}

/// [`resolve`] with a `--background` mode: (pixels, channels per pixel). `Env`: RGB8, the
/// frame as shaded. `Colour(c)`: RGB8 with `c` exactly where no triangle covers the pixel.
/// `Transparent`: RGBA8, alpha 255 where a triangle covers the pixel and 0 elsewhere (RGB
/// as shaded: black there, since the shader drew no background).
pub fn resolve_background(
    frame: &Frame,
    exposure: f32,
    op: Tonemap,
    bg: Background,
) -> (Vec<u8>, usize) {
    let w = frame.width as usize;
    let scale = exposure.exp2();
    let ch = if bg == Background::Transparent { 4 } else { 3 };
    // The tile pass's bytes, when it encoded this frame with these settings.
    let enc = frame
        .encoded
        .as_ref()
        .filter(|e| {
            e.exposure.to_bits() == exposure.to_bits()
                && e.tonemap == op
                && e.rgb.len() == frame.color.len() * 3
        })
        .map(|e| &e.rgb[..]);
    let mut out = vec![0u8; w * frame.height as usize * ch];
    out.par_chunks_mut(w * ch * BAND)
        .enumerate()
        .for_each(|(b, band)| {
            for (r, row) in band.chunks_mut(w * ch).enumerate() {
                resolve_row(frame, enc, (b * BAND + r) as u32, scale, op, bg, row);
            }
        });
    (out, ch)
}

/// One image row of [`resolve_background`]; `enc`: the frame's tile-major 8-bit pixels
/// from the tile pass (copied), or None (encoded here).
fn resolve_row(
    frame: &Frame,
    enc: Option<&[u8]>,
    y: u32,
    scale: f32,
    op: Tonemap,
    bg: Background,
    row: &mut [u8],
) {
    let w = frame.width as usize;
    for tx in 0..frame.grid.tiles_x {
        let x0 = (tx * TILE) as usize;
        let n = (w - x0).min(TILE as usize);
        // The tile row's triangle ids (same tile-major offset as its colours); a frame
        // without ids (built from pixels alone, e.g. by the library's `Image`) counts as
        // covered everywhere.
        let t = ((y / TILE) * frame.grid.tiles_x + tx) as usize;
        let start = t * TILE_PIXELS + ((y % TILE) * TILE) as usize;
        const COVERED: [u32; TILE as usize] = [0; TILE as usize];
        let ids = frame.ids.get(start..start + n).unwrap_or(&COVERED[..n]);
        let encode = |dst: &mut [u8]| match enc {
            Some(e) => dst.copy_from_slice(&e[start * 3..(start + n) * 3]),
            None => {
                let vals: &[f32] = bytemuck::cast_slice(&frame.tile_row(tx, y)[..n]);
                encode_values(vals, dst, scale, op)
            }
        };
        match bg {
            Background::Env => encode(&mut row[x0 * 3..(x0 + n) * 3]),
            Background::Colour(c) => {
                let dst = &mut row[x0 * 3..(x0 + n) * 3];
                encode(dst);
                for (px, id) in dst.chunks_exact_mut(3).zip(ids) {
                    if *id == NO_TRIANGLE {
                        px.copy_from_slice(&c);
                    }
                }
            }
            Background::Transparent => {
                let mut rgb = [0u8; TILE as usize * 3];
                encode(&mut rgb[..n * 3]);
                let dst = &mut row[x0 * 4..(x0 + n) * 4];
                for ((px, c), id) in dst.chunks_exact_mut(4).zip(rgb.chunks_exact(3)).zip(ids) {
                    px[..3].copy_from_slice(c);
                    px[3] = coverage8(*id);
                }
            }
        }
    }
}

/// The 8-bit alpha of a pixel from its triangle id: its coverage, 255 when a triangle
/// covers it, 0 when only background (one sample per pixel; a multisampled frame would
/// give the covered fraction).
#[inline]
pub fn coverage8(id: u32) -> u8 {
    if id == NO_TRIANGLE { 0 } else { 255 }
}

/// Row-major coverage in [0, 1] of a frame (the `A` channel of a transparent EXR).
pub fn coverage(frame: &Frame) -> Vec<f32> {
    frame
        .id_rows()
        .into_iter()
        .map(|id| coverage8(id) as f32 / 255.0)
        .collect()
}

/// Row-major linear radiance for a linear output with background `bg`: `Colour` pixels
/// without a triangle get the colour decoded to linear (no exposure, no tone curve).
pub fn linear_background(frame: &Frame, bg: Background) -> Vec<Vec3> {
    let mut lin = frame.linear();
    if let Some(c) = bg.linear() {
        for (px, id) in lin.iter_mut().zip(frame.id_rows()) {
            if id == NO_TRIANGLE {
                *px = c;
            }
        }
    }
    lin
}

/// Resolve row-major linear radiance to RGB8 (for images that are not frames: references).
pub fn resolve_linear(rgb: &[Vec3], exposure: f32, op: Tonemap) -> Vec<u8> {
    let scale = exposure.exp2();
    rgb.par_iter()
        .flat_map_iter(|c| encode_pixel(*c, scale, op))
        .collect()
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

    /// The tile pass's encode (`render_encoded`) gives the resolve the same bytes as the
    /// resolve's own encode, in every background mode, for a size with partial border
    /// tiles (and tile rows whose 3·n values leave a scalar tail: 101 − 64 = 37 pixels),
    /// and a frame encoded for other settings is encoded again, not copied.
    #[test]
    fn tile_pass_encode_equals_resolve_encode() {
        use crate::render::{Encode, RenderOptions, render, render_encoded};
        let mut s = crate::scene::load("spheres").expect("built-in scene");
        let (w, h) = (101, 70);
        let opts = RenderOptions::ALL_SKIPS;
        for bg in [
            Background::Env,
            Background::Colour([0x80, 0x12, 0xfe]),
            Background::Transparent,
        ] {
            s.background = bg;
            let plain = render(&s, w, h, None, opts).0;
            assert!(plain.encoded.is_none());
            for op in [Tonemap::Aces, Tonemap::None, Tonemap::Reinhard] {
                let e = Encode {
                    exposure: 0.7,
                    tonemap: op,
                };
                let fused = render_encoded(&s, w, h, None, opts, Some(e)).0;
                assert!(fused.encoded.is_some());
                assert!(fused.color == plain.color, "{bg} {op:?}: radiance changed");
                let want = resolve_background(&plain, 0.7, op, bg);
                let got = resolve_background(&fused, 0.7, op, bg);
                assert_eq!(got.1, want.1);
                let diff = got.0.iter().zip(&want.0).filter(|(a, b)| a != b).count();
                assert_eq!(diff, 0, "{bg} {op:?}: {diff} bytes differ");
                // Other settings than the tile pass's: encoded here, same as the plain frame.
                let other = resolve_background(&fused, 1.5, op, bg);
                assert!(
                    other == resolve_background(&plain, 1.5, op, bg),
                    "{bg} {op:?}"
                );
            }
        }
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
