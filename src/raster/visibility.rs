//! The visibility buffer of one tile: for every pixel, the nearest triangle that covers it.
//!
//! Takes: the tile's triangles from the bins ([`Binned`]), in bin order (= triangle-id
//! order within each chunk, chunks in order), and an alpha test for masked triangles.
//! Produces: per pixel the triangle id (`scene::NO_TRIANGLE` where none) and the reversed-Z
//! depth z/w, optionally the number of fragments (the overdraw debug view), and whether any
//! triangle touched the tile at all.
//!
//! The depth test is strict (`z > stored`): of two fragments at the same depth the earlier
//! triangle stays, the same tie rule as the GPU's `Greater` with draw order = id order.
//! Alpha-masked triangles cover only where their alpha passes; the alpha is fetched only
//! when some lane of the span is nearer than what is stored (or overdraw is being counted),
//! and a masked triangle never lowers the hierarchical depth ([`HiZ`] tracks only what
//! [`tile::raster_tri`] is told is opaque). Shading reads this buffer afterwards, so every
//! pixel is shaded exactly once whatever the overdraw.

use super::bin::Binned;
use super::tile::{self, HiZ, RasterCounters, TILE, TILE_PIXELS};
use crate::simd::{F8, mask_from_bits, select};

/// Switches of the visibility pass.
#[derive(Clone, Copy, Debug)]
pub struct VisibilityOptions {
    /// Hierarchical depth: reject 8×8 blocks behind everything already drawn there.
    pub hiz: bool,
    /// Count fragments per pixel before the depth test (the overdraw view).
    pub count_overdraw: bool,
}

/// One tile's buffers, row stride [`TILE`]. `ids` and `depth` must be cleared
/// (`NO_TRIANGLE`, 0.0) before [`raster_tile`]; `overdraw` is empty unless counting.
pub struct TileBuffers<'a> {
    pub ids: &'a mut [u32],
    pub depth: &'a mut [f32; TILE_PIXELS],
    pub overdraw: &'a mut [u32],
}

/// Rasterize every triangle binned to tile `ti` into `buf`; `alpha_pass8(id, x, y)` gives
/// the lanes of the span at (x, y) where masked triangle `id` is opaque. Returns whether
/// any triangle was binned to the tile.
pub fn raster_tile(
    ti: usize,
    binned: &Binned,
    opts: VisibilityOptions,
    alpha_pass8: impl Fn(usize, u32, u32) -> u32,
    buf: &mut TileBuffers,
    counters: &mut RasterCounters,
) -> bool {
    raster_tile_except(ti, binned, opts, alpha_pass8, |_| false, buf, counters)
}

/// [`raster_tile`] leaving out the triangles `skip` names (the alpha-blended ones, which
/// `raster::blend` draws after the opaque pass): they neither cover pixels nor lower the
/// hierarchical depth. They still count in the return value (the tile is not empty).
pub fn raster_tile_except(
    ti: usize,
    binned: &Binned,
    opts: VisibilityOptions,
    alpha_pass8: impl Fn(usize, u32, u32) -> u32,
    skip: impl Fn(&super::setup::RasterTri) -> bool,
    buf: &mut TileBuffers,
    counters: &mut RasterCounters,
) -> bool {
    let rect = binned.grid.rect(ti);
    let mut any = false;
    let mut hiz = HiZ::default();
    for chunk in &binned.chunks {
        for &i in chunk.tile_items(ti) {
            any = true;
            let tri = &chunk.tris[i as usize];
            if skip(tri) {
                continue;
            }
            let h = opts.hiz.then_some(&mut hiz);
            tile::raster_tri(tri, rect, counters, h, |y, x, mask, z| {
                let off = ((y - rect.y0) * TILE + (x - rect.x0)) as usize;
                let d: &mut [f32; 8] = (&mut buf.depth[off..off + 8])
                    .try_into()
                    .expect("span of 8");
                let old = F8::from(*d);
                let nearer = z.simd_gt(old);
                let mask = if tri.masked && (opts.count_overdraw || mask & nearer.to_bitmask() != 0)
                {
                    mask & alpha_pass8(tri.id as usize, x, y)
                } else {
                    mask
                };
                if opts.count_overdraw {
                    for lane in 0..8 {
                        buf.overdraw[off + lane] += mask >> lane & 1;
                    }
                }
                let pass = mask_from_bits(mask) & nearer;
                *d = select(pass, z, old).to_array();
                let mut bits = pass.to_bitmask();
                while bits != 0 {
                    let lane = bits.trailing_zeros() as usize;
                    buf.ids[off + lane] = tri.id;
                    bits &= bits - 1;
                }
            });
        }
    }
    any
}

/// [`raster_tile`] for a depth-only pass (the shadow maps): the same triangles, order,
/// strict depth test and hierarchical depth, so `depth` ends bit-identical to
/// [`raster_tile`]'s, but no triangle ids, alpha tests or overdraw counts (the caller's
/// triangles are opaque). `depth` must be cleared (0.0). Returns whether any triangle was
/// binned to the tile. Measured on `spheres` 1080p (8 maps): see docs/shadows.md, "Cost".
pub fn raster_tile_depth(
    ti: usize,
    binned: &Binned,
    hiz: bool,
    depth: &mut [f32; TILE_PIXELS],
    counters: &mut RasterCounters,
) -> bool {
    let rect = binned.grid.rect(ti);
    let mut any = false;
    let mut h = HiZ::default();
    for chunk in &binned.chunks {
        for &i in chunk.tile_items(ti) {
            any = true;
            let tri = &chunk.tris[i as usize];
            tile::raster_tri(
                tri,
                rect,
                counters,
                hiz.then_some(&mut h),
                |y, x, mask, z| {
                    let off = ((y - rect.y0) * TILE + (x - rect.x0)) as usize;
                    let d: &mut [f32; 8] =
                        (&mut depth[off..off + 8]).try_into().expect("span of 8");
                    let old = F8::from(*d);
                    let pass = mask_from_bits(mask) & z.simd_gt(old);
                    *d = select(pass, z, old).to_array();
                },
            );
        }
    }
    any
}

/// One tile's multisampled buffers: `samples` planes of [`TILE_PIXELS`] each (plane s holds
/// sample s of every pixel, row stride [`TILE`]). Per sample: the nearest triangle's id, its
/// depth at the sample (the depth test) and its depth at the pixel centre (where the pair is
/// shaded). `ids` and `depth` must be cleared (`NO_TRIANGLE`, 0.0); `zc` needs no clearing
/// (read only where an id was written); `overdraw` counts, per pixel, the triangles that
/// covered some sample (empty unless counting).
pub struct MsBuffers<'a> {
    pub ids: &'a mut [u32],
    pub depth: &'a mut [f32],
    pub zc: &'a mut [f32],
    pub overdraw: &'a mut [u32],
}

/// [`raster_tile`] with `samples` per pixel ([`super::msaa::positions`]): the depth test
/// and the hierarchical depth run per sample; an alpha-masked triangle's alpha is evaluated
/// once per pixel (at its centre, the pair's shading point) and applied to all the pixel's
/// samples it covers.
pub fn raster_tile_ms(
    ti: usize,
    binned: &Binned,
    opts: VisibilityOptions,
    samples: &[(i32, i32)],
    alpha_pass8: impl Fn(usize, u32, u32) -> u32,
    buf: &mut MsBuffers,
    counters: &mut RasterCounters,
) -> bool {
    let rect = binned.grid.rect(ti);
    let mut any = false;
    let mut hiz = HiZ::default();
    let ns = samples.len();
    for chunk in &binned.chunks {
        for &i in chunk.tile_items(ti) {
            any = true;
            let tri = &chunk.tris[i as usize];
            let mut dz = [0.0f32; super::msaa::MAX_SAMPLES];
            for (d, &o) in dz.iter_mut().zip(samples) {
                *d = tile::sample_dz(tri, o);
            }
            let h = opts.hiz.then_some(&mut hiz);
            tile::raster_tri_ms(tri, rect, samples, counters, h, |y, x, masks, zc| {
                let off = ((y - rect.y0) * TILE + (x - rect.x0)) as usize;
                let mut alpha: Option<u32> = None;
                let mut touched = 0u32;
                for s in 0..ns {
                    let mut mask = masks[s];
                    if mask == 0 {
                        continue;
                    }
                    let o = s * TILE_PIXELS + off;
                    let d: &mut [f32; 8] =
                        (&mut buf.depth[o..o + 8]).try_into().expect("span of 8");
                    let old = F8::from(*d);
                    let z = zc + crate::simd::splat(dz[s]);
                    let nearer = z.simd_gt(old);
                    if tri.masked && (opts.count_overdraw || mask & nearer.to_bitmask() != 0) {
                        let a = *alpha.get_or_insert_with(|| alpha_pass8(tri.id as usize, x, y));
                        mask &= a;
                    }
                    touched |= mask;
                    let pass = mask_from_bits(mask) & nearer;
                    if pass.to_bitmask() == 0 {
                        continue;
                    }
                    *d = select(pass, z, old).to_array();
                    // Ids and centre depths of the passing lanes, as 8-lane selects (the
                    // ids' bit patterns ride in float lanes; a select moves bits only).
                    let ids: &mut [u32; 8] =
                        (&mut buf.ids[o..o + 8]).try_into().expect("span of 8");
                    let old_ids = F8::from(ids.map(f32::from_bits));
                    let id = crate::simd::splat(f32::from_bits(tri.id));
                    *ids = select(pass, id, old_ids).to_array().map(f32::to_bits);
                    let zcs: &mut [f32; 8] = (&mut buf.zc[o..o + 8]).try_into().expect("span of 8");
                    *zcs = select(pass, zc, F8::from(*zcs)).to_array();
                }
                if opts.count_overdraw {
                    for lane in 0..8 {
                        buf.overdraw[off + lane] += touched >> lane & 1;
                    }
                }
            });
        }
    }
    any
}
