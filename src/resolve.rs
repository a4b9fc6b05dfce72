//! Resolve: linear radiance → display pixels.
//!
//! Takes: the frame's linear HDR radiance (tile-major, as the tiles wrote it). Produces:
//! row-major 8-bit sRGB RGB: exposure (× 2^EV), tone map, sRGB transfer, quantise.
//!
//! The encode itself (tone curves, the sRGB table, the 8-lane path) is [`crate::tonemap`]'s.
//!
//! Rows are resolved in bands of 16 on the rayon pool, each 64-pixel tile row straight from
//! the tile-major frame into the output, with no allocation per pixel or row. The
//! `--background` modes other than `env` ([`Background`]) are applied here, after the tone
//! map, from the frame's triangle ids: a plain colour is written as the exact bytes asked
//! for, and `transparent` gives RGBA with alpha = coverage.
//!
//! When the tile pass already encoded the frame ([`crate::tonemap::encode_tile`], run by
//! `render::render_encoded` on each tile right after it is shaded, while its 48 KiB of
//! radiance is in the core's cache; the CLI asks for it when writing a PNG), the resolve
//! copies those bytes instead (192 bytes per tile row) and only applies the background
//! mode: the encode's work is the same, but done on data in cache instead of reading the
//! 25 MB tile-major radiance back from memory after the frame. Measured on the 1080p
//! `spheres` frame (callgrind, one thread; docs/performance.md, "Resolve and PNG,
//! 2026-12-25"): the resolve 45.9 M → 8.4 M instructions, the tile pass +44.5 M.

use crate::frame::Frame;
use crate::output::Background;
use crate::raster::tile::{TILE, TILE_PIXELS};
use crate::scene::NO_TRIANGLE;
use crate::scene::Tonemap;
use crate::tonemap::{encode_pixel, encode_values};
use glam::Vec3;
use rayon::prelude::*;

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
}
