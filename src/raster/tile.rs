//! Tile rasterizer: coverage and depth for one triangle inside one 64×64 tile.
//!
//! Takes: a [`RasterTri`] and a tile rectangle. Produces: calls to a span sink with
//! (row, column of an 8-pixel span, lane mask, 8 depths) — the visibility pass uses it to
//! depth-test and record triangle ids, the tests use it to count coverage.
//!
//! Hierarchical coverage: the tile is walked in 8×8 blocks; a block whose corners put it
//! outside one edge is skipped, a block inside all three edges is emitted row by row with
//! no edge tests at all (only the bounding-box mask), and only blocks an edge crosses run
//! the exact 64-bit edge test, 8 lanes at a time ([`crate::simd::edge_mask8`]).

use super::setup::RasterTri;
use crate::simd::{EdgeSteps8, F8, edge_mask8, iota8, splat};

/// Tile side in pixels. 64: 16 KiB of depth + 16 KiB of ids + 48 KiB of colour per tile
/// stay in L2 while the tile is rasterized and shaded.
pub const TILE: u32 = 64;
/// Pixels of a tile (its buffers hold this many, row stride [`TILE`]).
pub const TILE_PIXELS: usize = (TILE * TILE) as usize;
/// Largest number of samples per pixel (multisampling, [`super::msaa`]).
pub const MAX_SAMPLES: usize = 8;
/// Block side in pixels (hierarchical coverage level; a block row is one 8-lane span).
pub const BLOCK: u32 = 8;

/// A tile's pixel rectangle (exclusive ends), clipped to the viewport.
#[derive(Clone, Copy, Debug)]
pub struct TileRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// Counters of what the hierarchy did (for the skip report and tests).
#[derive(Clone, Copy, Debug, Default)]
pub struct RasterCounters {
    pub blocks_rejected: u64,
    pub blocks_full: u64,
    pub blocks_partial: u64,
    /// Blocks skipped because the triangle lies behind everything already drawn there.
    pub blocks_hiz_rejected: u64,
}

impl RasterCounters {
    pub fn add(&mut self, o: &RasterCounters) {
        self.blocks_rejected += o.blocks_rejected;
        self.blocks_full += o.blocks_full;
        self.blocks_partial += o.blocks_partial;
        self.blocks_hiz_rejected += o.blocks_hiz_rejected;
    }
}

/// Blocks per tile (8×8 blocks of 8×8 pixels).
pub const TILE_BLOCKS: usize = ((TILE / BLOCK) * (TILE / BLOCK)) as usize;

/// Hierarchical depth of a tile: per 8×8 block, a lower bound of the depths stored there
/// (reversed Z: the farthest point). A triangle whose nearest point over a block is not in
/// front of that bound cannot pass the depth test anywhere in the block.
pub struct HiZ {
    pub zfar: [f32; TILE_BLOCKS],
}

impl Default for HiZ {
    fn default() -> Self {
        Self {
            zfar: [0.0; TILE_BLOCKS],
        }
    }
}

/// Relative margin on HiZ decisions: plane values at block corners and the rasterizer's
/// per-lane values are computed in different orders and may differ by a few ulps, so HiZ
/// only rejects when the triangle is behind by more than that — it never changes a pixel.
const HIZ_MARGIN: f32 = 1e-5;

/// Mask of lanes (pixels x..x+8) inside [lo, hi).
#[inline(always)]
fn range_mask(x: u32, lo: u32, hi: u32) -> u32 {
    let a = lo.saturating_sub(x).min(8);
    let b = hi.saturating_sub(x).min(8);
    if b <= a {
        0
    } else {
        ((1u32 << b) - 1) & !((1u32 << a) - 1)
    }
}

/// Rasterize `t` within `tile`. `span(y, x, mask, z)` receives absolute pixel row `y`, the
/// first pixel `x` of an 8-aligned span, the covered lanes and the depth of each lane.
#[inline]
pub fn raster_tri(
    t: &RasterTri,
    tile: TileRect,
    counters: &mut RasterCounters,
    mut hiz: Option<&mut HiZ>,
    mut span: impl FnMut(u32, u32, u32, F8),
) {
    let x_lo = t.bbox[0].max(tile.x0);
    let x_hi = t.bbox[1].min(tile.x1);
    let y_lo = t.bbox[2].max(tile.y0);
    let y_hi = t.bbox[3].min(tile.y1);
    if x_lo >= x_hi || y_lo >= y_hi {
        return;
    }
    let steps = EdgeSteps8::new(t.dx);
    let zlane = splat(t.zx) * iota8();
    let edge_at = |k: usize, x: u32, y: u32| t.e0[k] + t.dx[k] * x as i64 + t.dy[k] * y as i64;
    let bx0 = x_lo & !(BLOCK - 1);
    let by0 = y_lo & !(BLOCK - 1);
    let last = (BLOCK - 1) as i64;
    let mut by = by0;
    while by < y_hi {
        let mut bx = bx0;
        while bx < x_hi {
            let mut reject = false;
            let mut full = true;
            for k in 0..3 {
                let e = edge_at(k, bx, by);
                let (sx, sy) = (t.dx[k] * last, t.dy[k] * last);
                let emax = e + sx.max(0) + sy.max(0);
                let emin = e + sx.min(0) + sy.min(0);
                reject |= emax <= 0;
                full &= emin > 0;
            }
            if reject {
                counters.blocks_rejected += 1;
                bx += BLOCK;
                continue;
            }
            let xmask = range_mask(bx, x_lo, x_hi);
            let ys = by.max(y_lo);
            let ye = (by + BLOCK).min(y_hi);
            if let Some(h) = hiz.as_deref_mut() {
                // The plane's extremes over the block's pixel centres are at its corners.
                let zc = t.z0
                    + t.zx * (bx as f32 - t.bbox[0] as f32)
                    + t.zy * (by as f32 - t.bbox[2] as f32);
                let (ex, ey) = (t.zx * last as f32, t.zy * last as f32);
                let znear = zc + ex.max(0.0) + ey.max(0.0);
                let zfar = zc + ex.min(0.0) + ey.min(0.0);
                let b =
                    (((by - tile.y0) / BLOCK) * (TILE / BLOCK) + (bx - tile.x0) / BLOCK) as usize;
                if znear + znear.abs() * HIZ_MARGIN < h.zfar[b] {
                    counters.blocks_hiz_rejected += 1;
                    bx += BLOCK;
                    continue;
                }
                // A block this triangle covers completely now holds depths ≥ its farthest.
                if full && !t.masked && xmask == 0xFF && ys == by && ye == by + BLOCK {
                    h.zfar[b] = h.zfar[b].max(zfar - zfar.abs() * HIZ_MARGIN);
                }
            }
            if full {
                counters.blocks_full += 1;
            } else {
                counters.blocks_partial += 1;
            }
            for y in ys..ye {
                let mask = if full {
                    xmask
                } else {
                    xmask
                        & edge_mask8(
                            [edge_at(0, bx, y), edge_at(1, bx, y), edge_at(2, bx, y)],
                            &steps,
                        )
                };
                if mask != 0 {
                    let zrow = t.z0
                        + t.zx * (bx as f32 - t.bbox[0] as f32)
                        + t.zy * (y as f32 - t.bbox[2] as f32);
                    span(y, bx, mask, splat(zrow) + zlane);
                }
            }
            bx += BLOCK;
        }
        by += BLOCK;
    }
}

/// Multisampled [`raster_tri`]: coverage and depth at the sample positions `samples` (1/16
/// px from the pixel centre, from [`super::msaa::positions`]). `span(y, x, masks, zc)`
/// receives, per 8-pixel span the triangle touches, the covered lanes of each sample
/// (`masks[s]`, 0 where none) and the triangle's depth at the 8 pixel *centres* (the depth
/// at sample s is `zc + zx·ox_s + zy·oy_s`, see [`sample_dz`]).
///
/// The block tests of [`raster_tri`] run over the box of the block's sample positions (its
/// pixel centres widened by the pattern's extent), so reject and full stay conservative for
/// every sample; the hierarchical depth bounds the plane over that box too. Rows of a
/// partial block get the same test over the row's 8 pixels × the pattern: a row inside all
/// three edges has every sample covered, one outside an edge none, and only the rows in
/// between run the per-sample edge test (`simd::edge_mask8` per sample). Edge values at
/// the samples are exact integers (sample offsets are multiples of 1/16 px, vertices of
/// 1/256), and the top-left bias folded into `e0` applies to a sample on an edge as to a
/// pixel centre, so a shared edge gives each sample to exactly one of its triangles.
#[inline]
pub fn raster_tri_ms(
    t: &RasterTri,
    tile: TileRect,
    samples: &[(i32, i32)],
    counters: &mut RasterCounters,
    mut hiz: Option<&mut HiZ>,
    mut span: impl FnMut(u32, u32, &[u32; MAX_SAMPLES], F8),
) {
    let x_lo = t.bbox[0].max(tile.x0);
    let x_hi = t.bbox[1].min(tile.x1);
    let y_lo = t.bbox[2].max(tile.y0);
    let y_hi = t.bbox[3].min(tile.y1);
    if x_lo >= x_hi || y_lo >= y_hi {
        return;
    }
    let ns = samples.len().min(MAX_SAMPLES);
    let steps = EdgeSteps8::new(t.dx);
    let zlane = splat(t.zx) * iota8();
    let edge_at = |k: usize, x: u32, y: u32| t.e0[k] + t.dx[k] * x as i64 + t.dy[k] * y as i64;
    // Edge steps per 1/16 px: dx, dy are multiples of ONE = 256, so the shift is exact
    // (an arithmetic shift of a multiple of 16 is its exact quotient, negative or not).
    let (dx16, dy16): ([i64; 3], [i64; 3]) = (t.dx.map(|d| d >> 4), t.dy.map(|d| d >> 4));
    // Edge offset of each sample.
    let mut eoff = [[0i64; 3]; MAX_SAMPLES];
    for (e, &(ox, oy)) in eoff.iter_mut().zip(samples.iter().take(ns)) {
        *e = std::array::from_fn(|k| dx16[k] * ox as i64 + dy16[k] * oy as i64);
    }
    // Per edge, the range of a row's edge values over its 8 pixels and every sample: a
    // row outside one edge over that range has no covered sample, one inside all three
    // has every sample covered (exact: the same integers the per-sample test compares).
    let row_lo: [i64; 3] = std::array::from_fn(|k| {
        (t.dx[k] * last_px()).min(0) + eoff[..ns].iter().map(|o| o[k]).min().unwrap_or(0)
    });
    let row_hi: [i64; 3] = std::array::from_fn(|k| {
        (t.dx[k] * last_px()).max(0) + eoff[..ns].iter().map(|o| o[k]).max().unwrap_or(0)
    });
    let (oxmin, oxmax) = samples
        .iter()
        .fold((0, 0), |(a, b), p| (p.0.min(a), p.0.max(b)));
    let (oymin, oymax) = samples
        .iter()
        .fold((0, 0), |(a, b), p| (p.1.min(a), p.1.max(b)));
    let bx0 = x_lo & !(BLOCK - 1);
    let by0 = y_lo & !(BLOCK - 1);
    let last = (BLOCK - 1) as i64;
    // Per edge, the box of a block's sample positions: the offset of its corner (the
    // pattern's min offset) and its extent (7 pixel steps plus the pattern's extent).
    let box_off: [i64; 3] =
        std::array::from_fn(|k| dx16[k] * oxmin as i64 + dy16[k] * oymin as i64);
    let box_sx: [i64; 3] =
        std::array::from_fn(|k| t.dx[k] * last + dx16[k] * (oxmax - oxmin) as i64);
    let box_sy: [i64; 3] =
        std::array::from_fn(|k| t.dy[k] * last + dy16[k] * (oymax - oymin) as i64);
    let mut masks = [0u32; MAX_SAMPLES];
    let mut by = by0;
    while by < y_hi {
        let mut bx = bx0;
        while bx < x_hi {
            let mut reject = false;
            let mut full = true;
            for k in 0..3 {
                // The box of sample positions: from (bx, by) + min offset, spanning the
                // block's 7 pixel steps plus the pattern's extent.
                let e = edge_at(k, bx, by) + box_off[k];
                let (sx, sy) = (box_sx[k], box_sy[k]);
                let emax = e + sx.max(0) + sy.max(0);
                let emin = e + sx.min(0) + sy.min(0);
                reject |= emax <= 0;
                full &= emin > 0;
            }
            if reject {
                counters.blocks_rejected += 1;
                bx += BLOCK;
                continue;
            }
            let xmask = range_mask(bx, x_lo, x_hi);
            let ys = by.max(y_lo);
            let ye = (by + BLOCK).min(y_hi);
            if let Some(h) = hiz.as_deref_mut() {
                let zc = t.z0
                    + t.zx * (bx as f32 - t.bbox[0] as f32 + oxmin as f32 / 16.0)
                    + t.zy * (by as f32 - t.bbox[2] as f32 + oymin as f32 / 16.0);
                let ex = t.zx * (last as f32 + (oxmax - oxmin) as f32 / 16.0);
                let ey = t.zy * (last as f32 + (oymax - oymin) as f32 / 16.0);
                let znear = zc + ex.max(0.0) + ey.max(0.0);
                let zfar = zc + ex.min(0.0) + ey.min(0.0);
                let b =
                    (((by - tile.y0) / BLOCK) * (TILE / BLOCK) + (bx - tile.x0) / BLOCK) as usize;
                if znear + znear.abs() * HIZ_MARGIN < h.zfar[b] {
                    counters.blocks_hiz_rejected += 1;
                    bx += BLOCK;
                    continue;
                }
                if full && !t.masked && xmask == 0xFF && ys == by && ye == by + BLOCK {
                    h.zfar[b] = h.zfar[b].max(zfar - zfar.abs() * HIZ_MARGIN);
                }
            }
            if full {
                counters.blocks_full += 1;
            } else {
                counters.blocks_partial += 1;
            }
            for y in ys..ye {
                let mut any = 0;
                let e = [edge_at(0, bx, y), edge_at(1, bx, y), edge_at(2, bx, y)];
                let row_full = full || (0..3).all(|k| e[k] + row_lo[k] > 0);
                if row_full {
                    masks[..ns].fill(xmask);
                    any = xmask;
                } else if (0..3).any(|k| e[k] + row_hi[k] <= 0) {
                    // No sample of this row is inside.
                } else {
                    for s in 0..ns {
                        let o = eoff[s];
                        let m = xmask & edge_mask8([e[0] + o[0], e[1] + o[1], e[2] + o[2]], &steps);
                        masks[s] = m;
                        any |= m;
                    }
                }
                if any != 0 {
                    let zrow = t.z0
                        + t.zx * (bx as f32 - t.bbox[0] as f32)
                        + t.zy * (y as f32 - t.bbox[2] as f32);
                    span(y, bx, &masks, splat(zrow) + zlane);
                }
            }
            bx += BLOCK;
        }
        by += BLOCK;
    }
}

/// The last lane's pixel step along a span (lanes 0..=7).
#[inline(always)]
fn last_px() -> i64 {
    (BLOCK - 1) as i64
}

/// Depth step from a pixel centre to sample offset (ox, oy) (1/16 px) on `t`'s plane.
#[inline(always)]
pub fn sample_dz(t: &RasterTri, (ox, oy): (i32, i32)) -> f32 {
    t.zx * (ox as f32 / 16.0) + t.zy * (oy as f32 / 16.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_mask_bits() {
        assert_eq!(range_mask(0, 0, 8), 0xFF);
        assert_eq!(range_mask(8, 10, 12), 0b1100);
        assert_eq!(range_mask(8, 0, 9), 0b1);
        assert_eq!(range_mask(8, 20, 30), 0);
    }
}
