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
//! layer of (pixel, triangle) pairs, resolved by coverage in linear radiance; pairs of one
//! surface in a pixel ([`same_surface`]) are shaded once unless the exact mode is asked for.

use super::{DebugView, ShadeCtx, tile_lights};
use crate::raster::bin::Binned;
use crate::raster::msaa;
use crate::raster::tile::{TILE, TILE_PIXELS, TileRect};
use crate::scene::NO_TRIANGLE;
use crate::simd::{F8, I8, i8_bits_to_f8, select, splat};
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
    /// Multisampled: (pixel, triangle) pairs folded into another pair of the same surface
    /// in their pixel, i.e. shades saved against the exact per-triangle mode.
    pub merged: u64,
}

impl ShadeCounters {
    pub fn add(&mut self, o: &ShadeCounters) {
        self.visible += o.visible;
        self.lanes += o.lanes;
        self.light_evals += o.light_evals;
        self.bg_skipped += o.bg_skipped;
        self.merged += o.merged;
    }
}

/// Switches of the shade half.
#[derive(Clone, Copy, Debug)]
pub struct TileShadeOptions {
    /// Per-tile light lists (off: every light everywhere).
    pub light_culling: bool,
    /// Leave black background spans unwritten (the frame was cleared to black).
    pub skip_black_background: bool,
    /// Multisampled: shade a pixel once where its samples' triangles are one surface
    /// ([`same_surface`]); off: one shade per (pixel, triangle) pair, exactly.
    pub msaa_merge: bool,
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
    // Bands only where one of the tile's lights can be found shadow-free there (a soft
    // light's map); otherwise every row uses the tile's list as it is.
    let banded = ctx.shadows.is_some_and(|s| {
        lights
            .iter()
            .any(|&li| li < super::SHADOW_FREE && s.may_box_lit(li as usize))
    });
    let mut band = Vec::with_capacity(if banded { lights.len() } else { 0 });
    for y in rect.y0..rect.y1 {
        if banded && (y - rect.y0) % SHADOW_BAND == 0 {
            band_lights(ctx, vis, &lights, y, &mut band);
        }
        let lights: &[u16] = if banded { &band } else { &lights };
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
                ctx.shade8(&binned.shade, &binned.tex, lane_ids, d, x, y, lights)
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
/// pairs ([`msaa::group_span`]). Layer 0 (each pixel's first sample's triangle) is shaded
/// as a span with the span shader at the pixel centres (depth: the triangle's centre
/// depth), exactly the single-sample path when the span has one layer. The pairs of the
/// other layers are queued across spans and shaded 8 at a time with per-lane pixel
/// positions ([`ShadeCtx::shade8_at`]), so their cost follows the number of pairs, not
/// spans × layers; each is added to its pixel by coverage ([`msaa::resolve8`]'s arithmetic,
/// in layer order), so the bits equal shading the layers as spans (docs/msaa.md). With
/// shadow maps, whose PCF kernel rotation repeats over 4×4 pixels
/// (`shadow::filter::ROTATIONS`), pairs are queued per row class y mod 4 and placed in a
/// lane i with x ≡ i (mod 4), so each keeps its pixel's rotation. Every pixel of the
/// rectangle is written.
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
    let rotated = ctx.shadows.is_some();
    let mut queues: [PairQueue; 4] = Default::default();
    let mut same = SurfaceCache::new(binned);
    let mut same = |a, b, za, zb| same.same(a, b, za, zb);
    for y in rect.y0..rect.y1 {
        let row = ((y - rect.y0) * TILE) as usize;
        let mut x = rect.x0;
        while x < rect.x1 {
            let off = row + (x - rect.x0) as usize;
            let n = ((rect.x1 - x) as usize).min(8);
            let pairs = if opts.msaa_merge {
                msaa::group_span_merged(vis.ids, vis.zc, ns, off, &mut same)
            } else {
                msaa::group_span(vis.ids, ns, off)
            };
            sc.merged += pairs.merged as u64;
            // Layer 0: the span shader (every pixel has an entry; some may be background).
            let lane_ids = pairs.ids[0];
            let tri_lanes = lane_ids.iter().filter(|&&i| i != NO_TRIANGLE).count() as u64;
            let c = if tri_lanes == 0 {
                if skip_bg {
                    // Black background: this layer adds exactly zero.
                    if pairs.layers == 1 {
                        sc.bg_skipped += 1;
                    }
                    None
                } else {
                    Some(ctx.background8(ctx.ray8(x, y)))
                }
            } else {
                sc.visible += tri_lanes;
                sc.lanes += 8;
                sc.light_evals += lights.len() as u64;
                let d = F8::from(std::array::from_fn(|l| {
                    if lane_ids[l] == NO_TRIANGLE {
                        0.0
                    } else {
                        vis.zc[off + l]
                    }
                }));
                Some(ctx.shade8(&binned.shade, &binned.tex, lane_ids, d, x, y, &lights))
            };
            match c {
                Some(c) => {
                    let c = msaa::resolve8(None, c, pairs.count[0], ns);
                    crate::simd::store_rgb8(c, bytemuck::cast_slice_mut(&mut color[off..off + n]))
                }
                None => color[off..off + n].fill(Vec3::ZERO),
            }
            // The other layers' pairs, in layer order per pixel (the resolve's order).
            for k in 1..pairs.layers {
                for l in 0..n {
                    let (id, count) = (pairs.ids[k][l], pairs.count[k][l]);
                    if count == 0 || (id == NO_TRIANGLE && skip_bg) {
                        // No entry, or black background: adds exactly zero.
                        continue;
                    }
                    let z = if id == NO_TRIANGLE {
                        0.0
                    } else {
                        vis.zc[pairs.first[k][l] as usize * TILE_PIXELS + off + l]
                    };
                    let pair = Pair {
                        id,
                        z,
                        x: x + l as u32,
                        y,
                        off: off + l,
                        w: count as f32 / ns as f32,
                    };
                    let q = &mut queues[if rotated { (y & 3) as usize } else { 0 }];
                    let lane = match q.lane_for(pair.x, rotated) {
                        Some(lane) => lane,
                        None => {
                            q.flush(ctx, binned, &lights, color, &mut sc);
                            q.lane_for(pair.x, rotated)
                                .expect("an empty queue has room")
                        }
                    };
                    q.put(lane, pair);
                    if q.used == 0xFF {
                        q.flush(ctx, binned, &lights, color, &mut sc);
                    }
                }
            }
            x += 8;
        }
    }
    for q in &mut queues {
        q.flush(ctx, binned, &lights, color, &mut sc);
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

/// Largest relative gap between two triangles' depths at a pixel centre for them to count
/// as one surface there. Adjacent triangles of a mesh meet at their shared edge, so their
/// planes differ at the centre (< 0.71 px from the edge) by their slope difference × that
/// distance: far below 1% of the depth except at grazing silhouettes, where keeping both
/// pairs is right anyway. It guards against instances of one mesh, whose world normals are
/// bit-identical, lining up along a view ray (≥ the object's size apart).
pub const MERGE_DEPTH_TOL: f32 = 0.01;

/// Whether triangles `a` and `b`, at centre depths `za`, `zb` (reversed z/w), are one
/// smooth surface at a pixel: the same material, depths within [`MERGE_DEPTH_TOL`], and a
/// common vertex — a vertex of each with bit-identical world normal (and, for textured
/// frames, texture coordinates of both sets, tangent and colour), which adjacent triangles
/// of a smooth mesh or coplanar ones of a flat mesh have, and which a crease (distinct
/// normals), a UV seam (distinct coordinates) or a double-sided back face (negated normal)
/// has not. Shading such a pixel once with one triangle, its attributes extrapolated at most
/// ~0.7 px past its edge, changes the pixel by the attributes' curvature over that distance.
pub fn same_surface(binned: &Binned, a: u32, b: u32, za: f32, zb: f32) -> bool {
    depth_continuous(za, zb) && shares_vertex(binned, a, b)
}

/// The depth half of [`same_surface`].
#[inline(always)]
fn depth_continuous(za: f32, zb: f32) -> bool {
    (za - zb).abs() <= MERGE_DEPTH_TOL * za.max(zb)
}

/// The depth-independent half of [`same_surface`].
fn shares_vertex(binned: &Binned, a: u32, b: u32) -> bool {
    let (ta, tb) = (&binned.shade[a as usize], &binned.shade[b as usize]);
    if ta.material != tb.material {
        return false;
    }
    let tex = binned.tex.get(a as usize).zip(binned.tex.get(b as usize));
    (0..3).any(|i| {
        (0..3).any(|j| {
            ta.n[i] == tb.n[j]
                && tex.is_none_or(|(xa, xb)| {
                    xa.uv[i] == xb.uv[j]
                        && xa.uv1[i] == xb.uv1[j]
                        && xa.t[i] == xb.t[j]
                        && xa.color[i] == xb.color[j]
                })
        })
    })
}

/// Slots of [`SurfaceCache`] (direct mapped).
const SURFACE_CACHE: usize = 64;

/// [`same_surface`] with the vertex test of recent triangle pairs remembered: along an edge
/// the same two triangles meet in pixel after pixel, row after row.
struct SurfaceCache<'a> {
    binned: &'a Binned,
    slots: [(u32, u32, bool); SURFACE_CACHE],
}

impl<'a> SurfaceCache<'a> {
    fn new(binned: &'a Binned) -> Self {
        Self {
            binned,
            slots: [(NO_TRIANGLE, NO_TRIANGLE, false); SURFACE_CACHE],
        }
    }

    #[inline]
    fn same(&mut self, a: u32, b: u32, za: f32, zb: f32) -> bool {
        if !depth_continuous(za, zb) {
            return false;
        }
        // The test is symmetric: one slot per unordered pair.
        let (a, b) = (a.min(b), a.max(b));
        let h = (a.wrapping_mul(0x9E37_79B1) ^ b.wrapping_mul(0x85EB_CA77)) >> 26;
        let slot = &mut self.slots[h as usize % SURFACE_CACHE];
        if (slot.0, slot.1) != (a, b) {
            *slot = (a, b, shares_vertex(self.binned, a, b));
        }
        slot.2
    }
}

/// One queued (pixel, triangle) pair of a multisampled tile: triangle (or [`NO_TRIANGLE`]:
/// background), its centre depth, the pixel, its offset in the tile's colour and its
/// coverage weight (count / samples).
#[derive(Clone, Copy, Default)]
struct Pair {
    id: u32,
    z: f32,
    x: u32,
    y: u32,
    off: usize,
    w: f32,
}

/// Up to 8 pairs waiting for one shader call (`used`: the lanes that hold one).
#[derive(Default)]
struct PairQueue {
    used: u32,
    lanes: [Pair; 8],
}

impl PairQueue {
    /// A free lane for a pair at column `x`: the next one, or with `rotated` one with
    /// lane ≡ x (mod 4), the shadow kernel's period.
    #[inline(always)]
    fn lane_for(&self, x: u32, rotated: bool) -> Option<usize> {
        let free = |i: u32| self.used >> i & 1 == 0;
        if rotated {
            let r = x & 3;
            [r, r + 4]
                .into_iter()
                .find(|&i| free(i))
                .map(|i| i as usize)
        } else {
            let i = self.used.trailing_ones();
            (i < 8).then_some(i as usize)
        }
    }

    #[inline(always)]
    fn put(&mut self, lane: usize, p: Pair) {
        self.lanes[lane] = p;
        self.used |= 1 << lane;
    }

    /// Shade the queued pairs in one 8-lane call and add each, × its weight, to its pixel
    /// (lanes in order: a pixel's later layer never sits in a lower lane of the same call).
    /// Free lanes repeat a used one and are dropped.
    fn flush(
        &mut self,
        ctx: &ShadeCtx,
        binned: &Binned,
        lights: &[u16],
        color: &mut [Vec3],
        sc: &mut ShadeCounters,
    ) {
        let used = std::mem::take(&mut self.used);
        if used == 0 {
            return;
        }
        let any = self.lanes[used.trailing_zeros() as usize];
        let p: [Pair; 8] = std::array::from_fn(|i| {
            if used >> i & 1 != 0 {
                self.lanes[i]
            } else {
                any
            }
        });
        let ids = p.map(|p| p.id);
        let tri = (0..8)
            .filter(|&i| used >> i & 1 != 0 && ids[i] != NO_TRIANGLE)
            .count() as u64;
        // The rotation class: lane i holds x ≡ i (mod 4) and y ≡ any.y (mod 4) when the
        // queue is per row class (shadows); otherwise no rotation is read.
        let pos = super::Pos8::Lanes {
            x: p.map(|p| p.x),
            y: p.map(|p| p.y),
            span: (0, any.y & 3),
        };
        let c = if tri == 0 {
            ctx.background8(ctx.ray8_at(pos))
        } else {
            sc.visible += tri;
            sc.lanes += 8;
            sc.light_evals += lights.len() as u64;
            let z = F8::from(p.map(|p| p.z));
            ctx.shade8_at(&binned.shade, &binned.tex, ids, z, pos, lights)
        };
        for (i, p) in p.iter().enumerate() {
            if used >> i & 1 != 0 {
                let c = c.lane(i);
                color[p.off] += Vec3::new(c.x * p.w, c.y * p.w, c.z * p.w);
            }
        }
    }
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
pub(super) fn tile_light_list(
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
            (true, Some((lo, hi))) => {
                tile_lights::cull(ctx.lights, lo, hi, &mut lights);
                flag_shadow_free(ctx, lo, hi, &mut lights);
            }
            (true, None) => {}
            (false, _) => tile_lights::all(ctx.lights, &mut lights),
        }
    }
    lights
}

/// Flags ([`super::SHADOW_FREE`]) the lights of `lights` whose shadow map has no blocker
/// before any point of the box `lo..hi` (`shadow::Shadows::box_lit`): their lookups
/// there would all return 1, so the spans inside skip them (the same bits).
fn flag_shadow_free(ctx: &ShadeCtx, lo: Vec3, hi: Vec3, lights: &mut [u16]) {
    if let Some(s) = ctx.shadows {
        for li in lights.iter_mut() {
            if *li < super::SHADOW_FREE && s.box_lit(*li as usize, lo, hi) {
                *li |= super::SHADOW_FREE;
            }
        }
    }
}

/// Rows per band of [`band_lights`]: a band's box is an eighth of the tile's, so more of
/// a tile near a shadow is found free of it (`shadows` 1080p, docs/shadows.md).
const SHADOW_BAND: u32 = 8;

/// The light list of the band of rows from `y` (at most [`SHADOW_BAND`]): the tile's
/// `lights`, with the lights not already shadow-free flagged by the band's own box. Called
/// only for tiles with shadows and a light that can be found shadow-free.
fn band_lights(ctx: &ShadeCtx, vis: &TileVisible, lights: &[u16], y: u32, band: &mut Vec<u16>) {
    band.clear();
    band.extend_from_slice(lights);
    let rows = y..(y + SHADOW_BAND).min(vis.rect.y1);
    if let Some((lo, hi)) = visible_bounds_rows(ctx, vis.rect, vis.ids, &vis.depth[..], rows) {
        flag_shadow_free(ctx, lo, hi, band);
    }
}

fn visible_bounds(
    ctx: &ShadeCtx,
    rect: TileRect,
    ids: &[u32],
    depth: &[f32],
) -> Option<(Vec3, Vec3)> {
    visible_bounds_rows(ctx, rect, ids, depth, rect.y0..rect.y1)
}

/// [`visible_bounds`] of the tile's rows `rows` (absolute pixel rows inside `rect`).
fn visible_bounds_rows(
    ctx: &ShadeCtx,
    rect: TileRect,
    ids: &[u32],
    depth: &[f32],
    rows: std::ops::Range<u32>,
) -> Option<(Vec3, Vec3)> {
    // 8 lanes at a time (min and max are exact: the same bounds as a scalar loop; the
    // multisampled tile has 4-8 planes, where the scalar loop cost ~1% of the frame).
    let none = I8::splat(NO_TRIANGLE as i32);
    let (mut lo8, mut hi8) = (splat(f32::INFINITY), F8::ZERO);
    let w = rect.x1 - rect.x0;
    // The lanes inside the rectangle, per span of a row (all but the last span: all 8).
    let inside: Vec<F8> = (0..w)
        .step_by(8)
        .map(|x| {
            F8::from(std::array::from_fn(|i| (x + (i as u32)) as f32)).simd_lt(splat(w as f32))
        })
        .collect();
    for plane in 0..(ids.len() / TILE_PIXELS).max(1) {
        let base = plane * TILE_PIXELS;
        for y in (rows.start - rect.y0)..(rows.end - rect.y0) {
            for (xi, x) in (0..w).step_by(8).enumerate() {
                let o = base + (y * TILE + x) as usize;
                let id8: [u32; 8] = ids[o..o + 8].try_into().expect("span of 8");
                let id8 = I8::from(bytemuck::cast::<[u32; 8], [i32; 8]>(id8));
                let seen = !i8_bits_to_f8(id8.simd_eq(none)) & inside[xi];
                let d = F8::from(<[f32; 8]>::try_from(&depth[o..o + 8]).expect("span of 8"));
                lo8 = lo8.min(select(seen, d, splat(f32::INFINITY)));
                hi8 = hi8.max(select(seen, d, F8::ZERO));
            }
        }
    }
    let zmin = lo8.to_array().into_iter().fold(f32::INFINITY, f32::min);
    let zmax = hi8.to_array().into_iter().fold(0.0f32, f32::max);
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
        (rect.x0, rows.start),
        (rect.x1, rows.start),
        (rect.x0, rows.end),
        (rect.x1, rows.end),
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
