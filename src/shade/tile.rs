//! The shade half of a tile: every pixel of the visibility buffer, 8 at a time.
//!
//! Takes: one tile's visibility buffer (triangle ids and depths from
//! `raster::visibility`), the frame's [`ShadeCtx`] and the triangles' shading data from the
//! bins. Produces: the tile's linear radiance (row stride 64) and counters of the work done
//! and skipped.
//!
//! Before shading, the tile's light list is built: the world-space box around every point
//! the tile sees (`visible_bounds`) against each light's range ([`tile_lights`]), so a
//! light that cannot reach the tile costs nothing here. Spans of 8 background pixels either
//! run the background shader or, when the background is black and the frame starts black,
//! are skipped. The debug views that need the whole tile (overdraw counts, the tile grid)
//! are drawn last.
//!
//! Multisampled frames go through [`shade_tile_ms`]: the same span shader, run once per
//! layer of (pixel, triangle) pairs, resolved by coverage in linear radiance.

use super::{DebugView, ShadeCtx, tile_lights};
use crate::raster::bin::Binned;
use crate::raster::msaa;
use crate::raster::tile::{TILE, TILE_PIXELS, TileRect};
use crate::scene::NO_TRIANGLE;
use crate::simd::{F8, V3x8};
use glam::Vec3;

/// What the shade half of a tile did.
#[derive(Clone, Copy, Debug, Default)]
pub struct ShadeCounters {
    /// Pixels covered by a triangle.
    pub visible: u64,
    /// 8-lane shader calls with at least one covered pixel, × 8.
    pub lanes: u64,
    /// Punctual-light evaluations (8 lanes each).
    pub light_evals: u64,
    /// Spans of black background not written.
    pub bg_skipped: u64,
}

impl ShadeCounters {
    pub fn add(&mut self, o: &ShadeCounters) {
        self.visible += o.visible;
        self.lanes += o.lanes;
        self.light_evals += o.light_evals;
        self.bg_skipped += o.bg_skipped;
    }
}

/// Switches of the shade half.
#[derive(Clone, Copy, Debug)]
pub struct TileShadeOptions {
    /// Per-tile light lists (off: every light everywhere).
    pub light_culling: bool,
    /// Leave black background spans unwritten (the frame was cleared to black).
    pub skip_black_background: bool,
}

/// The visibility buffer of one tile, as the shade half reads it.
pub struct TileVisible<'a> {
    pub rect: TileRect,
    pub ids: &'a [u32],
    pub depth: &'a [f32; TILE_PIXELS],
    /// Fragments per pixel (empty unless the overdraw view is on).
    pub overdraw: &'a [u32],
    /// Some triangle was binned to the tile.
    pub any: bool,
}

/// Shade every pixel of tile `vis` into `color`: every pixel of the tile's rectangle is
/// written (black background spans as zeros), so the caller need not clear it.
pub fn shade_tile(
    ctx: &ShadeCtx,
    binned: &Binned,
    vis: &TileVisible,
    opts: TileShadeOptions,
    color: &mut [Vec3],
) -> ShadeCounters {
    let mut sc = ShadeCounters::default();
    let (rect, ids, depth) = (vis.rect, vis.ids, vis.depth);
    let lights = tile_light_list(ctx, opts, vis.any, rect, ids, &depth[..]);
    let skip_bg = opts.skip_black_background && ctx.background_is_black();
    for y in rect.y0..rect.y1 {
        let row = ((y - rect.y0) * TILE) as usize;
        let mut x = rect.x0;
        while x < rect.x1 {
            let off = row + (x - rect.x0) as usize;
            let lane_ids: [u32; 8] = ids[off..off + 8].try_into().expect("span of 8");
            let covered = lane_ids.iter().filter(|&&i| i != NO_TRIANGLE).count() as u64;
            let c = if covered == 0 {
                if skip_bg {
                    // Black background: zeros, no shader call (the tile's colour buffer is
                    // not cleared beforehand; see `render::render_tile`).
                    sc.bg_skipped += 1;
                    let n = ((rect.x1 - x) as usize).min(8);
                    color[off..off + n].fill(Vec3::ZERO);
                    x += 8;
                    continue;
                }
                ctx.background8(ctx.ray8(x, y))
            } else {
                sc.visible += covered;
                sc.lanes += 8;
                sc.light_evals += lights.len() as u64;
                let d = F8::from(<[f32; 8]>::try_from(&depth[off..off + 8]).expect("span of 8"));
                ctx.shade8(&binned.shade, &binned.tex, lane_ids, d, x, y, &lights)
            };
            let n = ((rect.x1 - x) as usize).min(8);
            crate::simd::store_rgb8(c, bytemuck::cast_slice_mut(&mut color[off..off + n]));
            x += 8;
        }
    }
    draw_debug_overlay(ctx.debug, vis, color);
    sc
}

/// The multisampled visibility buffer of one tile (see `raster::visibility::MsBuffers`).
pub struct TileVisibleMs<'a> {
    pub rect: TileRect,
    /// Samples per pixel (the number of planes).
    pub samples: usize,
    /// Per sample plane: the triangle id, and that triangle's depth at the pixel centre.
    pub ids: &'a [u32],
    pub zc: &'a [f32],
    /// Triangles that covered some sample of the pixel (empty unless the overdraw view is on).
    pub overdraw: &'a [u32],
    pub any: bool,
}

/// Multisampled [`shade_tile`]: each span's samples are grouped into (pixel, triangle)
/// pairs ([`msaa::group_span`]); each layer of pairs is shaded once with the span shader at
/// the pixel centres (depth: the triangle's centre depth), and the layers are resolved by
/// coverage ([`msaa::resolve8`]). A span whose pixels each hold one triangle is one layer:
/// the single-sample path. Every pixel of the rectangle is written.
pub fn shade_tile_ms(
    ctx: &ShadeCtx,
    binned: &Binned,
    vis: &TileVisibleMs,
    opts: TileShadeOptions,
    color: &mut [Vec3],
) -> ShadeCounters {
    let mut sc = ShadeCounters::default();
    let (rect, ns) = (vis.rect, vis.samples);
    let lights = tile_light_list(ctx, opts, vis.any, rect, vis.ids, vis.zc);
    let skip_bg = opts.skip_black_background && ctx.background_is_black();
    for y in rect.y0..rect.y1 {
        let row = ((y - rect.y0) * TILE) as usize;
        let mut x = rect.x0;
        while x < rect.x1 {
            let off = row + (x - rect.x0) as usize;
            let n = ((rect.x1 - x) as usize).min(8);
            let pairs = msaa::group_span(vis.ids, ns, off);
            let mut acc: Option<V3x8> = None;
            for k in 0..pairs.layers {
                let lane_ids = pairs.ids[k];
                let counts = pairs.count[k];
                let tri_lanes = (0..8)
                    .filter(|&l| counts[l] > 0 && lane_ids[l] != NO_TRIANGLE)
                    .count() as u64;
                let c = if tri_lanes == 0 {
                    if skip_bg {
                        // Black background: this layer adds exactly zero.
                        if k == 0 && pairs.layers == 1 {
                            sc.bg_skipped += 1;
                        }
                        continue;
                    }
                    ctx.background8(ctx.ray8(x, y))
                } else {
                    sc.visible += tri_lanes;
                    sc.lanes += 8;
                    sc.light_evals += lights.len() as u64;
                    // Lanes without an entry in this layer borrow one that has a triangle
                    // (its id and centre depth), so they run the surface shader with the
                    // others instead of adding a background call; weight 0 drops them.
                    let fill = (0..8)
                        .find(|&l| counts[l] > 0 && lane_ids[l] != NO_TRIANGLE)
                        .unwrap_or(0);
                    let first = pairs.first[k];
                    let zc = |l: usize| vis.zc[first[l] as usize * TILE_PIXELS + off + l];
                    let mut ids8 = lane_ids;
                    let d = F8::from(std::array::from_fn(|l| {
                        if counts[l] == 0 {
                            ids8[l] = lane_ids[fill];
                            zc(fill)
                        } else if lane_ids[l] == NO_TRIANGLE {
                            0.0
                        } else {
                            zc(l)
                        }
                    }));
                    ctx.shade8(&binned.shade, &binned.tex, ids8, d, x, y, &lights)
                };
                acc = Some(msaa::resolve8(acc, c, counts, ns));
            }
            match acc {
                Some(c) => {
                    crate::simd::store_rgb8(c, bytemuck::cast_slice_mut(&mut color[off..off + n]))
                }
                None => color[off..off + n].fill(Vec3::ZERO),
            }
            x += 8;
        }
    }
    let v = TileVisible {
        rect,
        ids: &vis.ids[..TILE_PIXELS],
        depth: &[0.0; TILE_PIXELS],
        overdraw: vis.overdraw,
        any: vis.any,
    };
    draw_debug_overlay(ctx.debug, &v, color);
    sc
}

/// The debug views drawn over the whole tile: overdraw counts and the tile grid.
fn draw_debug_overlay(debug: DebugView, vis: &TileVisible, color: &mut [Vec3]) {
    let rect = vis.rect;
    match debug {
        DebugView::Overdraw => {
            for (px, n) in color.iter_mut().zip(vis.overdraw) {
                *px = DebugView::overdraw_colour(*n);
            }
        }
        DebugView::Tiles => {
            let tint = if vis.any {
                Vec3::ONE
            } else {
                Vec3::new(0.6, 0.6, 1.0)
            };
            for y in 0..(rect.y1 - rect.y0) {
                for x in 0..(rect.x1 - rect.x0) {
                    let px = &mut color[(y * TILE + x) as usize];
                    *px = if x == 0 || y == 0 {
                        Vec3::new(1.0, 0.0, 1.0)
                    } else {
                        *px * tint
                    };
                }
            }
        }
        _ => {}
    }
}

/// World-space box around every visible point of a tile: the tile's pixel rectangle
/// swept over the depth range its visibility buffer holds (`None`: nothing visible).
/// `ids` and `depth` hold one or more planes of [`TILE_PIXELS`] (multisampled: one per
/// sample, depth at the pixel centre, the shading point).
/// The lights a tile's shading evaluates (none when the variant has no lights or nothing
/// was binned): culled against the tile's visible bounds, or all of them with culling off.
/// `ids` and `depth` are one plane per sample (one plane without MSAA).
fn tile_light_list(
    ctx: &ShadeCtx,
    opts: TileShadeOptions,
    any: bool,
    rect: TileRect,
    ids: &[u32],
    depth: &[f32],
) -> Vec<u16> {
    let mut lights: Vec<u16> = Vec::new();
    if ctx.variant.lights && any {
        match (opts.light_culling, visible_bounds(ctx, rect, ids, depth)) {
            (true, Some((lo, hi))) => tile_lights::cull(ctx.lights, lo, hi, &mut lights),
            (true, None) => {}
            (false, _) => tile_lights::all(ctx.lights, &mut lights),
        }
    }
    lights
}

fn visible_bounds(
    ctx: &ShadeCtx,
    rect: TileRect,
    ids: &[u32],
    depth: &[f32],
) -> Option<(Vec3, Vec3)> {
    let (mut zmin, mut zmax) = (f32::INFINITY, 0.0f32);
    for plane in 0..(ids.len() / TILE_PIXELS).max(1) {
        let base = plane * TILE_PIXELS;
        for y in 0..(rect.y1 - rect.y0) {
            for x in 0..(rect.x1 - rect.x0) {
                let o = base + (y * TILE + x) as usize;
                if ids[o] != NO_TRIANGLE {
                    zmin = zmin.min(depth[o]);
                    zmax = zmax.max(depth[o]);
                }
            }
        }
    }
    if zmax <= 0.0 {
        return None;
    }
    // Reversed depth: distance = near / z.
    let (d_near, d_far) = (ctx.near / zmax, ctx.near / zmin.max(1e-30));
    let ndc = |px: u32, py: u32| {
        (
            2.0 * px as f32 / ctx.width as f32 - 1.0,
            1.0 - 2.0 * py as f32 / ctx.height as f32,
        )
    };
    let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
    for (px, py) in [
        (rect.x0, rect.y0),
        (rect.x1, rect.y0),
        (rect.x0, rect.y1),
        (rect.x1, rect.y1),
    ] {
        let (nx, ny) = ndc(px, py);
        let dir = ctx.forward + ctx.right * nx + ctx.up * ny;
        for d in [d_near, d_far] {
            let p = ctx.eye + dir * d;
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    // Pad by more than the rounding of positions rebuilt from depth.
    let pad = (hi - lo).max_element() * 1e-4 + (lo.abs().max(hi.abs())).max_element() * 1e-5;
    Some((lo - Vec3::splat(pad), hi + Vec3::splat(pad)))
}
