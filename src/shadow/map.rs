//! One shadow map: the depth of the nearest shadow caster seen from a light, drawn by the
//! project's own rasterizer.
//!
//! Takes: the scene's meshes (those with `cast_shadows`) and a light-space view-projection
//! (orthographic for a directional light, reversed-infinite perspective for a spot light or
//! a cube face of a point light). Produces: a [`ShadowMap`] — a square depth image whose
//! texels hold the *linear* distance along the light's axis to the nearest caster
//! (`f32::MAX` where none), plus what a lookup needs to project a receiver into it.
//!
//! The depth-only pass is the colour pass's front end unchanged: [`transform::transform_mesh`]
//! (meshes outside the light frustum or not casting are skipped), [`bin::front_end`] (clip,
//! setup in 8-bit fixed point with the top-left rule, tile binning, in parallel) and
//! [`visibility::raster_tile_depth`] per 64×64 tile (the colour pass's visibility raster
//! without triangle ids: the same depth bit for bit; hierarchical depth on, the same
//! strict depth test), one row of tiles per parallel job. Faces are not culled: a floor
//! plane or an open mesh casts from both sides, and the normal-offset bias of the lookup
//! ([`super::filter`]) handles the acne a front face would otherwise give. Texels are
//! stored row-major: each job owns its 64 rows, and a lookup's tap address is one
//! multiply-add (the tile-major layout the raster works in cost ~10 operations per tap;
//! measured in docs/shadows.md, "Cost").
//!
//! Back faces *are* culled for the meshes the caller marks `front_only`: closed, outward
//! surfaces ([`closed_outward`]) with the light outside their box. There the map is the
//! same: a segment from a light outside a closed surface to a receiver outside it crosses
//! the surface an even number of times, entering through a face turned to the light first,
//! so the nearest light-facing face along every texel's ray is the nearest face of all
//! (the snapped triangles share their vertices, so the rasterized surface is closed too).
//! It halves the triangles set up and rasterized (`spheres` 1080p: shadow-pass
//! instructions in docs/performance.md, "Shadow cost").

use crate::raster::bin::{self, FrontOptions, Grid};
use crate::raster::tile::{RasterCounters, TILE, TILE_PIXELS};
use crate::raster::transform;
use crate::raster::visibility;
use crate::scene::Mesh;
use glam::{Mat4, Vec3};
use rayon::prelude::*;

/// Depth of an empty texel (no caster): farther than any receiver.
pub const EMPTY: f32 = f32::MAX;
/// Side of the blocks of [`ShadowMap::coarse`], texels (divides the 64-texel tile).
pub const COARSE: u32 = 32;
/// Side of the windows of [`ShadowMap::window`], texels: a hard light's kernel reaches
/// [`super::filter::HARD_REACH`] < 2 texels each way, so its taps lie in 5 columns and
/// 5 rows from `floor(u − HARD_REACH)`.
pub const WINDOW: usize = 5;
/// log2 of the side of the finest blocks of [`ShadowMap::mip`] (4 texels: divides the
/// 64-texel tile, so every level up to 64 tiles the map exactly).
pub const MIP_FIRST: u32 = 2;

/// One level of [`ShadowMap::mip`]: the (nearest, farthest) depth of every block of
/// `1 << shift` texels square, row-major, `side` blocks per row (the last ones clipped at
/// the map's edge).
pub struct MipLevel {
    pub shift: u32,
    pub side: u32,
    pub range: Vec<[f32; 2]>,
}

/// How a map's clip space maps depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// Orthographic: z/w = (far − d) / (far − near).
    Ortho { near: f32, far: f32 },
    /// Reversed infinite perspective: z/w = near / d.
    Perspective { near: f32 },
}

/// A square shadow map.
pub struct ShadowMap {
    /// World → the light's clip space.
    pub view_proj: Mat4,
    pub projection: Projection,
    /// Texels per side (a multiple of the raster tile, 64).
    pub size: u32,
    /// The light's position (perspective) or a point on its near plane (ortho), and its
    /// unit axis: a receiver's depth is `(p − origin)·axis`.
    pub origin: Vec3,
    pub axis: Vec3,
    /// World size of one texel: at unit depth (perspective) or everywhere (ortho).
    pub texel: f32,
    /// Row-major linear depths (see the module doc).
    pub depth: Vec<f32>,
    /// The nearest depth of each [`COARSE`]×[`COARSE`] block of texels, row-major: a
    /// receiver behind none of a kernel's blocks is lit without reading its taps.
    pub coarse: Vec<f32>,
    /// Per texel (x, y), row-major: the (nearest, farthest) depth over the
    /// [`WINDOW`]×[`WINDOW`] texels from (x, y), clipped at the map's edge — every texel a
    /// hard light's kernel can read when (x, y) is its corner. Empty unless the map was
    /// drawn with `windows` (hard lights): the lookup's exact all-lit / all-shadowed test
    /// ([`super::filter`]).
    pub window: Vec<[f32; 2]>,
    /// Min/max depth pyramid: blocks of 4, 8, 16, … texels, up to a level of at most 2×2
    /// blocks. Empty unless the map was drawn without `windows` (soft lights): the
    /// lookup's per-span all-lit / all-shadowed test ([`ShadowMap::depth_range`]).
    pub mip: Vec<MipLevel>,
    /// What the pass drew and skipped.
    pub counters: MapCounters,
}

/// Counters of one depth pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct MapCounters {
    pub triangles: u64,
    pub raster_tris: u64,
    pub meshes_skipped: u64,
    /// Back faces culled (meshes drawn front faces only).
    pub culled_backface: u64,
    pub tiles_empty: u64,
    pub raster: RasterCounters,
}

impl ShadowMap {
    /// Index of texel (x, y) in [`ShadowMap::depth`].
    #[inline(always)]
    pub fn offset(&self, x: u32, y: u32) -> u32 {
        y * self.size + x
    }
    /// Linear depth at texel (x, y).
    pub fn texel_depth(&self, x: u32, y: u32) -> f32 {
        self.depth[self.offset(x, y) as usize]
    }
    /// World size of a texel at linear depth `d`.
    #[inline(always)]
    pub fn texel_at(&self, d: f32) -> f32 {
        match self.projection {
            Projection::Ortho { .. } => self.texel,
            Projection::Perspective { .. } => self.texel * d,
        }
    }
    /// (nearest, farthest) depth over a set of texels holding every texel of the
    /// rectangle [x0, x1] × [y0, y1] (inclusive, x0 ≤ x1 < size, y0 ≤ y1 < size): the at
    /// most 2×2 blocks of the finest [`ShadowMap::mip`] level whose blocks hold it — four
    /// scalar reads. `None` without a pyramid.
    #[inline]
    pub fn depth_range(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> Option<[f32; 2]> {
        let e = (x1 - x0).max(y1 - y0);
        // 2^k ≤ e < 2^(k+1) (k at least MIP_FIRST): at shift k + 1 the rectangle spans at
        // most two blocks per axis; at shift k it may too, by alignment. The top level
        // (side ≤ 2) holds any rectangle.
        let k = (32 - e.leading_zeros()).max(MIP_FIRST + 1) - 1;
        let last = self.mip.len().checked_sub(1)?;
        let mut lv = &self.mip[((k - MIP_FIRST) as usize).min(last)];
        let spans = |s: u32| (x1 >> s) - (x0 >> s) > 1 || (y1 >> s) - (y0 >> s) > 1;
        if spans(lv.shift) {
            lv = &self.mip[((k + 1 - MIP_FIRST) as usize).min(last)];
        }
        let s = lv.shift;
        let (bx0, bx1, by0, by1) = (x0 >> s, x1 >> s, y0 >> s, y1 >> s);
        let w = lv.side;
        let r = &lv.range;
        let a = r[(by0 * w + bx0) as usize];
        let b = r[(by0 * w + bx1) as usize];
        let c = r[(by1 * w + bx0) as usize];
        let d = r[(by1 * w + bx1) as usize];
        Some(union4(a, b, c, d))
    }
}

/// 64-bit mix (splitmix64's finaliser).
#[inline(always)]
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// True when `m` is a closed surface facing outward: every edge, its vertices identified
/// by position (so a UV seam's copied vertices are one vertex), is used as often in one
/// direction as in the other (the oriented boundary is empty), and the enclosed volume,
/// in world space, is positive. Its back faces can then be culled in a shadow map (see
/// the module doc).
///
/// The boundary test is a sum over directed edges of f(a)·g(b) − f(b)·g(a) (wrapping
/// 64-bit, f and g hashes of the positions' bits): exactly 0 for an empty boundary, and
/// for any other boundary 0 only by a hash coincidence. Linear time, no table: `spheres`
/// (194k triangles) costs ~9 M instructions, where sorting its edges would cost several
/// times that.
pub fn closed_outward(m: &Mesh) -> bool {
    let n = m.positions.len();
    if m.indices.is_empty() || m.indices.iter().any(|t| t.iter().any(|&i| i as usize >= n)) {
        return false;
    }
    let keys: Vec<(u64, u64)> = m
        .positions
        .par_iter()
        .with_min_len(4096)
        .map(|p| {
            // + 0.0 folds −0 into 0 (the same point).
            let [x, y, z] = p.to_array().map(|c| (c + 0.0).to_bits() as u64);
            let f = mix(mix(x | (y << 32)) ^ z);
            (f, mix(f ^ 0x9e37_79b9_7f4a_7c15))
        })
        .collect();
    if m.positions.iter().any(|p| !p.is_finite()) {
        return false;
    }
    let (sum, vol) = m
        .indices
        .par_chunks(8192)
        .map(|ts| {
            let (mut sum, mut vol) = (0u64, 0.0f64);
            for t in ts {
                let [a, b, c] = t.map(|i| keys[i as usize]);
                let e = |(fa, ga): (u64, u64), (fb, gb): (u64, u64)| {
                    fa.wrapping_mul(gb).wrapping_sub(fb.wrapping_mul(ga))
                };
                sum = sum
                    .wrapping_add(e(a, b))
                    .wrapping_add(e(b, c))
                    .wrapping_add(e(c, a));
                let [p0, p1, p2] = t.map(|i| m.positions[i as usize].as_dvec3());
                vol += p0.dot(p1.cross(p2));
            }
            (sum, vol)
        })
        .reduce(|| (0, 0.0), |x, y| (x.0.wrapping_add(y.0), x.1 + y.1));
    let det = glam::Mat3::from_mat4(m.transform).determinant() as f64;
    sum == 0 && vol * det > 0.0
}

/// Draw the depth of every casting mesh under `view_proj` into a `size × size` map
/// (`size` is rounded up to a multiple of 64); the meshes with `front_only[i]` (closed,
/// outward, the light outside: see the module doc) have their back faces culled; with
/// `windows`, [`ShadowMap::window4`] is filled (the maps of hard lights).
#[allow(clippy::too_many_arguments)]
pub fn render(
    meshes: &[Mesh],
    front_only: &[bool],
    windows: bool,
    view_proj: Mat4,
    projection: Projection,
    size: u32,
    origin: Vec3,
    axis: Vec3,
    texel: f32,
) -> ShadowMap {
    let size = size.div_ceil(TILE).max(1) * TILE;
    let mut counters = MapCounters::default();
    let verts: Vec<Option<transform::Vertices>> = meshes
        .iter()
        .map(|m| {
            if !m.cast_shadows.0 || transform::frustum_culls(m, view_proj) {
                None
            } else {
                Some(transform::transform_clip(m, view_proj))
            }
        })
        .collect();
    counters.meshes_skipped = verts.iter().filter(|v| v.is_none()).count() as u64;
    let grid = Grid::new(size, size);
    let front = |i: usize| front_only.get(i).copied().unwrap_or(false);
    let drawn = |f: bool| (0..meshes.len()).any(|i| verts[i].is_some() && front(i) == f);
    let pass = |verts: &[Option<transform::Vertices>], cull_backfaces: bool| {
        bin::front_end(
            meshes,
            verts,
            grid,
            FrontOptions {
                cull_backfaces,
                depth_only: true,
                ..FrontOptions::default()
            },
        )
    };
    let binned = if drawn(true) && drawn(false) {
        // Both kinds: one front end each, their chunks in one list (the depth kept per
        // texel is the minimum, whatever the order).
        let (mut culled, mut open): (Vec<_>, Vec<_>) = (Vec::new(), Vec::new());
        for (i, v) in verts.into_iter().enumerate() {
            let (a, b) = if front(i) { (v, None) } else { (None, v) };
            culled.push(a);
            open.push(b);
        }
        // The first pass is dropped before the second runs, so the second reuses its
        // shade table (the front end's pool) instead of zeroing a new one.
        let (chunks, raster_tris, back) = {
            let mut a = pass(&culled, true);
            let chunks = std::mem::take(&mut a.chunks);
            (chunks, a.stats.raster_tris, a.stats.culled_backface)
        };
        let mut b = pass(&open, false);
        let mut all = chunks;
        all.append(&mut b.chunks);
        b.chunks = all;
        b.stats.raster_tris += raster_tris;
        b.stats.culled_backface += back;
        b
    } else {
        pass(&verts, drawn(true))
    };
    counters.triangles = binned.stats.triangles;
    counters.raster_tris = binned.stats.raster_tris;
    counters.culled_backface = binned.stats.culled_backface;
    // Row-major depth, drawn a band of 64 texel rows (one row of tiles) per parallel job:
    // each tile is rasterized depth-only into a local buffer, turned into linear depth and
    // copied into its rows, and the nearest depth of its 2×2 coarse blocks taken there (no
    // second pass over the map).
    let n = size as usize;
    let tiles_x = (size / TILE) as usize;
    let nc = (size / COARSE) as usize;
    let per_tile = (TILE / COARSE) as usize;
    let mut depth = vec![EMPTY; n * n];
    let mut coarse = vec![EMPTY; nc * nc];
    let per_band: Vec<(RasterCounters, u64)> = depth
        .par_chunks_mut(TILE as usize * n)
        .zip(coarse.par_chunks_mut(per_tile * nc))
        .enumerate()
        .map(|(ty, (rows, blocks))| {
            let mut rc = RasterCounters::default();
            let mut empty = 0u64;
            let mut z = [0.0f32; TILE_PIXELS];
            for tx in 0..tiles_x {
                z.fill(0.0);
                let ti = ty * tiles_x + tx;
                if !visibility::raster_tile_depth(ti, &binned, true, &mut z, &mut rc) {
                    // Nothing binned: the rows and blocks stay EMPTY.
                    empty += 1;
                    continue;
                }
                let t = TILE as usize;
                for (r, src) in z.chunks_exact(t).enumerate() {
                    let dst = &mut rows[r * n + tx * t..r * n + tx * t + t];
                    to_linear_row(src, dst, projection);
                }
                for by in 0..per_tile {
                    for bx in 0..per_tile {
                        let c = COARSE as usize;
                        let mut m = [EMPTY; 8];
                        for r in by * c..(by + 1) * c {
                            let o = r * n + tx * t + bx * c;
                            for lane in rows[o..o + c].chunks_exact(8) {
                                for (m, &d) in m.iter_mut().zip(lane) {
                                    *m = min(*m, d);
                                }
                            }
                        }
                        blocks[by * nc + tx * per_tile + bx] = m.into_iter().fold(EMPTY, min);
                    }
                }
            }
            (rc, empty)
        })
        .collect();
    for (rc, empty) in per_band {
        counters.raster.add(&rc);
        counters.tiles_empty += empty;
    }
    let window = if windows && counters.tiles_empty == (tiles_x * tiles_x) as u64 {
        // Nothing drawn (e.g. a cube face no receiver looks up): every window is empty.
        vec![[EMPTY; 2]; n * n]
    } else if windows {
        windows_of(&depth, size)
    } else {
        Vec::new()
    };
    let mip = if windows {
        Vec::new()
    } else {
        mip_of(&depth, size)
    };
    ShadowMap {
        view_proj,
        projection,
        size,
        origin,
        axis,
        texel,
        depth,
        coarse,
        window,
        mip,
        counters,
    }
}

/// The min/max pyramid of a row-major `size × size` depth map ([`ShadowMap::mip`]; `size`
/// a multiple of 64): 4×4 blocks from the texels (per block row: the four source rows'
/// element-wise extremes, then per 4 columns), then each level from the one below (2×2,
/// clipped at the edge), until a level has at most 2 blocks per side.
fn mip_of(depth: &[f32], size: u32) -> Vec<MipLevel> {
    let n = size as usize;
    let b = 1usize << MIP_FIRST;
    let side = n / b;
    let mut first = vec![[0.0f32; 2]; side * side];
    first.par_chunks_mut(side).enumerate().for_each_init(
        || (vec![0.0f32; n], vec![0.0f32; n]),
        |(lo, hi), (by, dst)| {
            let r0 = by * b * n;
            lo.copy_from_slice(&depth[r0..r0 + n]);
            hi.copy_from_slice(&depth[r0..r0 + n]);
            for k in 1..b {
                let row = &depth[r0 + k * n..r0 + k * n + n];
                for ((l, h), &d) in lo.iter_mut().zip(hi.iter_mut()).zip(row) {
                    *l = min(*l, d);
                    *h = max(*h, d);
                }
            }
            for ((d, l), h) in dst
                .iter_mut()
                .zip(lo.chunks_exact(b))
                .zip(hi.chunks_exact(b))
            {
                *d = [
                    min(min(l[0], l[1]), min(l[2], l[3])),
                    max(max(h[0], h[1]), max(h[2], h[3])),
                ];
            }
        },
    );
    let mut levels = vec![MipLevel {
        shift: MIP_FIRST,
        side: side as u32,
        range: first,
    }];
    while levels.last().is_some_and(|l| l.side > 2) {
        let prev = levels.last().expect("one level at least");
        let (p, q) = (prev.side as usize, prev.side.div_ceil(2) as usize);
        let mut range = vec![[0.0f32; 2]; q * q];
        for (y, row) in range.chunks_exact_mut(q).enumerate() {
            let (y0, y1) = (2 * y, (2 * y + 1).min(p - 1));
            for (x, d) in row.iter_mut().enumerate() {
                let (x0, x1) = (2 * x, (2 * x + 1).min(p - 1));
                let g = |yy: usize, xx: usize| prev.range[yy * p + xx];
                let (a, b, c, e) = (g(y0, x0), g(y0, x1), g(y1, x0), g(y1, x1));
                *d = union4(a, b, c, e);
            }
        }
        levels.push(MipLevel {
            shift: prev.shift + 1,
            side: q as u32,
            range,
        });
    }
    levels
}

/// The (min, max) of every [`WINDOW`]² window of a row-major `size × size` depth map
/// ([`ShadowMap::window`]): per output row, the minimum and maximum of its [`WINDOW`]
/// source rows (the last row repeated past the edge, which leaves a clipped window's
/// extremes unchanged), then the same along the row. Branch-free [`min`] / [`max`] (the
/// depths hold no NaN), which the compiler vectorises.
fn windows_of(depth: &[f32], size: u32) -> Vec<[f32; 2]> {
    const W: usize = WINDOW;
    let n = size as usize;
    let mut out = vec![[0.0f32; 2]; n * n];
    out.par_chunks_mut(n).enumerate().for_each_init(
        || (vec![0.0f32; n + W - 1], vec![0.0f32; n + W - 1]),
        |(lo, hi), (y, dst)| {
            lo[..n].copy_from_slice(&depth[y * n..y * n + n]);
            hi[..n].copy_from_slice(&depth[y * n..y * n + n]);
            for k in 1..W {
                let r = (y + k).min(n - 1) * n;
                let row = &depth[r..r + n];
                for ((l, h), &d) in lo.iter_mut().zip(hi.iter_mut()).zip(row) {
                    *l = min(*l, d);
                    *h = max(*h, d);
                }
            }
            for k in 0..W - 1 {
                lo[n + k] = lo[n - 1];
                hi[n + k] = hi[n - 1];
            }
            for (x, d) in dst.iter_mut().enumerate() {
                let (l, h) = (&lo[x..x + W], &hi[x..x + W]);
                let a = min(min(min(l[0], l[1]), min(l[2], l[3])), l[4]);
                let b = max(max(max(h[0], h[1]), max(h[2], h[3])), h[4]);
                *d = [a, b];
            }
        },
    );
    out
}

/// Linear depth of one row of reversed-Z values (0 = nothing drawn → [`EMPTY`]).
fn to_linear_row(z: &[f32], out: &mut [f32], projection: Projection) {
    match projection {
        Projection::Ortho { near, far } => {
            for (o, &z) in out.iter_mut().zip(z) {
                *o = if z <= 0.0 {
                    EMPTY
                } else {
                    far - z * (far - near)
                };
            }
        }
        Projection::Perspective { near } => {
            for (o, &z) in out.iter_mut().zip(z) {
                *o = if z <= 0.0 { EMPTY } else { near / z };
            }
        }
    }
}

/// The [min, max] range covering four [min, max] ranges.
#[inline(always)]
fn union4(a: [f32; 2], b: [f32; 2], c: [f32; 2], d: [f32; 2]) -> [f32; 2] {
    [
        min(min(a[0], b[0]), min(c[0], d[0])),
        max(max(a[1], b[1]), max(c[1], d[1])),
    ]
}

/// `a.min(b)` for values that are never NaN, as a plain compare (vectorises; `f32::min`'s
/// NaN handling does not). Equal on every non-NaN input, ±0 aside (depths are > 0).
#[inline(always)]
fn min(a: f32, b: f32) -> f32 {
    if b < a { b } else { a }
}

/// `a.max(b)` for values that are never NaN (see [`min`]).
#[inline(always)]
fn max(a: f32, b: f32) -> f32 {
    if b > a { b } else { a }
}
