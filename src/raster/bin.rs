//! The front end: clip, cull and set up every triangle, then bin the results into tiles.
//!
//! Takes: the scene's meshes and their transformed vertices. Produces: a [`Binned`] frame —
//! chunks of [`RasterTri`]s, each with its own per-tile lists (a counting sort by tile, so
//! a list is one contiguous range), plus the [`ShadeTri`] table indexed by the global
//! triangle id (mesh-major order).
//!
//! Parallel and deterministic: triangles are cut into fixed-size chunks processed in
//! parallel; a tile later walks the chunks in order, so it sees its triangles in submission
//! order whatever the thread count, and the image is bit-identical with 1 or N threads.
//! Large triangles are only binned into tiles their edges do not exclude (a corner test per
//! tile), so a screen-filling triangle does not visit empty tiles.

use super::clip::{self, MAX_POLY};
use super::setup::{self, RasterTri, Setup, ShadeTri};
use super::tile::TILE;
use super::transform::Vertices;
use crate::scene::Mesh;
use crate::texture::TexTri;
use glam::Vec4;
use rayon::prelude::*;

/// Vertices per job of the per-vertex pass.
const PRE_CHUNK: usize = 8192;

/// Triangles per front-end chunk (a unit of parallel work). 4096: ~100 µs of work, small
/// enough to balance 2 threads on 14k-triangle meshes.
pub const CHUNK: usize = 4096;

/// One chunk's set-up triangles and their tile lists.
#[derive(Default)]
pub struct Chunk {
    pub tris: Vec<RasterTri>,
    /// Items of tile t are `items[tile_start[t]..tile_start[t + 1]]` (indices into `tris`).
    pub tile_start: Vec<u32>,
    pub items: Vec<u32>,
}

impl Chunk {
    #[inline]
    pub fn tile_items(&self, tile: usize) -> &[u32] {
        &self.items[self.tile_start[tile] as usize..self.tile_start[tile + 1] as usize]
    }
}

/// Front-end counters.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrontStats {
    pub triangles: u64,
    pub meshes_culled: u64,
    pub culled_frustum: u64,
    pub culled_backface: u64,
    pub culled_zero_area: u64,
    /// Set up but covering no pixel centre (or sample): nothing binned.
    pub culled_no_sample: u64,
    pub clipped: u64,
    pub raster_tris: u64,
    pub bin_entries: u64,
}

impl FrontStats {
    fn add(&mut self, o: &FrontStats) {
        self.triangles += o.triangles;
        self.meshes_culled += o.meshes_culled;
        self.culled_frustum += o.culled_frustum;
        self.culled_backface += o.culled_backface;
        self.culled_zero_area += o.culled_zero_area;
        self.culled_no_sample += o.culled_no_sample;
        self.clipped += o.clipped;
        self.raster_tris += o.raster_tris;
        self.bin_entries += o.bin_entries;
    }
}

/// Tile grid of a viewport.
#[derive(Clone, Copy, Debug)]
pub struct Grid {
    pub width: u32,
    pub height: u32,
    pub tiles_x: u32,
    pub tiles_y: u32,
}

impl Grid {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            tiles_x: width.div_ceil(TILE),
            tiles_y: height.div_ceil(TILE),
        }
    }
    pub fn tiles(&self) -> usize {
        (self.tiles_x * self.tiles_y) as usize
    }
    pub fn rect(&self, t: usize) -> super::tile::TileRect {
        let (tx, ty) = (t as u32 % self.tiles_x, t as u32 / self.tiles_x);
        super::tile::TileRect {
            x0: tx * TILE,
            y0: ty * TILE,
            x1: ((tx + 1) * TILE).min(self.width),
            y1: ((ty + 1) * TILE).min(self.height),
        }
    }
}

pub struct Binned {
    pub grid: Grid,
    pub chunks: Vec<Chunk>,
    pub shade: Vec<ShadeTri>,
    /// Texture inputs per triangle id (empty unless [`FrontOptions::textured`]).
    pub tex: Vec<TexTri>,
    pub stats: FrontStats,
}

/// The last frame's shade and texture tables, handed back by [`Binned`]'s drop.
static SHADE_POOL: std::sync::Mutex<Vec<ShadeTri>> = std::sync::Mutex::new(Vec::new());
static TEX_POOL: std::sync::Mutex<Vec<TexTri>> = std::sync::Mutex::new(Vec::new());
/// The last frame's chunks (their triangle and tile-list buffers), reused by the next
/// frame's chunks in order: a fresh 458 KB triangle buffer per 4096-triangle chunk was the
/// front end's largest source of page faults (and of transparent-huge-page clears) at 10⁶
/// triangles (see docs/performance.md, "Front end").
static CHUNK_POOL: std::sync::Mutex<Vec<Chunk>> = std::sync::Mutex::new(Vec::new());

/// Keep the larger of `table` and what `pool` holds, for the next frame.
fn give_back<T>(pool: &std::sync::Mutex<Vec<T>>, table: &mut Vec<T>) {
    if let Ok(mut p) = pool.lock()
        && p.capacity() < table.capacity()
    {
        *p = std::mem::take(table);
    }
}

/// A table of `len` entries from `pool` (last frame's, not cleared: every slot is written
/// before it is read, since only triangles set up this frame appear in the visibility
/// buffer), or a fresh one.
fn take_from<T: Clone + Default>(pool: &std::sync::Mutex<Vec<T>>, len: usize) -> Vec<T> {
    let mut v = pool
        .lock()
        .map(|mut p| std::mem::take(&mut *p))
        .unwrap_or_default();
    v.resize(len, T::default());
    v
}

impl Drop for Binned {
    fn drop(&mut self) {
        give_back(&SHADE_POOL, &mut self.shade);
        give_back(&TEX_POOL, &mut self.tex);
        if let Ok(mut p) = CHUNK_POOL.lock()
            && p.len() < self.chunks.len()
        {
            *p = std::mem::take(&mut self.chunks);
        }
    }
}

/// Options of the front end (each skip can be switched off for tests and benchmarks).
#[derive(Clone, Copy, Debug)]
pub struct FrontOptions<'a> {
    pub cull_backfaces: bool,
    /// Fill the [`TexTri`] table (the scene reads textures).
    pub textured: bool,
    /// Per material: drawn from both sides (never culled; back faces get reversed normals
    /// and tangents). Materials past the end are single-sided.
    pub double_sided: &'a [bool],
    /// Per material: alpha-masked ([`RasterTri::masked`]). Past the end: opaque.
    pub masked: &'a [bool],
    /// The frame is multisampled: bounding boxes and tile lists cover every pixel with a
    /// sample in the triangle ([`setup::setup_ms`]), not only pixel centres.
    pub msaa: bool,
    /// A depth-only pass (the shadow maps): the [`ShadeTri`] table is not filled (the
    /// vertices may have no normals, [`super::transform::transform_clip`]); which
    /// triangles are set up and binned is unchanged.
    pub depth_only: bool,
}

impl Default for FrontOptions<'_> {
    fn default() -> Self {
        Self {
            cull_backfaces: true,
            textured: false,
            double_sided: &[],
            masked: &[],
            msaa: false,
            depth_only: false,
        }
    }
}

/// What the front end needs of a vertex, computed once per vertex: 16 bytes, so a
/// triangle's three corners are three 16-byte loads (was 32 bytes with i64 coordinates and
/// a separate finiteness flag).
#[derive(Clone, Copy, Default)]
struct Pre {
    /// Fixed-point screen position (valid when `gcode` is 0; |x|, |y| ≤ 2^24 fit in i32).
    x: i32,
    y: i32,
    /// Depth z/w (valid when `gcode` is 0).
    z: f32,
    /// Outside the view frustum's planes (bit per plane).
    fcode: u8,
    /// Outside the near plane or the guard band (bit per plane), plus [`NONFINITE`].
    gcode: u8,
}

/// `gcode` bit of a vertex with a NaN or infinite clip coordinate: its triangles are
/// dropped (counted as frustum-culled).
const NONFINITE: u8 = 0x80;

impl Pre {
    /// `gx`, `gy`: the guard planes' w factors ([`clip::planes`]). The guard and near tests
    /// are the planes' dot products written out: the zero terms of `planes` add exact zeros,
    /// so `gx·w − x ≥ 0` here is bit for bit `dot(plane, v) ≥ 0` there (for finite v).
    #[inline]
    fn new(c: Vec4, gx: f32, gy: f32, grid: Grid) -> Self {
        if !c.is_finite() {
            return Pre {
                gcode: NONFINITE,
                ..Pre::default()
            };
        }
        let (x, y, z, w) = (c.x, c.y, c.z, c.w);
        let (ax, ay) = (gx * w, gy * w);
        // Finite inputs: the differences are finite or ±inf, never NaN, so `< 0` is
        // exactly `!(≥ 0)`.
        let gcode = ((w - z < 0.0) as u8)
            | ((ax - x < 0.0) as u8) << 1
            | ((ax + x < 0.0) as u8) << 2
            | ((ay - y < 0.0) as u8) << 3
            | ((ay + y < 0.0) as u8) << 4;
        let (sx, sy, sz) = if gcode == 0 {
            setup::snap(c, grid.width, grid.height)
        } else {
            (0, 0, 0.0)
        };
        Pre {
            x: sx as i32,
            y: sy as i32,
            z: sz,
            fcode: clip::frustum_outcode(c) as u8,
            gcode,
        }
    }

    #[inline]
    fn snapped(&self) -> (i64, i64, f32) {
        (self.x as i64, self.y as i64, self.z)
    }
}

/// The per-vertex table of the last frame, reused (its pages stay mapped).
static PRE_POOL: std::sync::Mutex<Vec<Pre>> = std::sync::Mutex::new(Vec::new());

/// A contiguous range of one mesh's triangles.
struct Work {
    mesh: usize,
    start: usize,
    end: usize,
}

/// Run the front end over all meshes. `verts[m]` is `None` for a mesh culled as a whole.
pub fn front_end(
    meshes: &[Mesh],
    verts: &[Option<Vertices>],
    grid: Grid,
    opts: FrontOptions,
) -> Binned {
    let total: usize = meshes.iter().map(|m| m.indices.len()).sum();
    // The shade (and texture) tables are reused from the previous frame: no zeroing, no
    // fresh pages.
    let mut shade = take_from(&SHADE_POOL, total);
    let mut work = Vec::new();
    let mut stats = FrontStats::default();
    for (mi, m) in meshes.iter().enumerate() {
        stats.triangles += m.indices.len() as u64;
        if verts[mi].is_none() {
            stats.meshes_culled += 1;
            stats.culled_frustum += m.indices.len() as u64;
        }
        let mut s = 0;
        while s < m.indices.len() {
            let e = (s + CHUNK).min(m.indices.len());
            work.push(Work {
                mesh: mi,
                start: s,
                end: e,
            });
            s = e;
        }
    }
    let mut tex = if opts.textured {
        take_from(&TEX_POOL, total)
    } else {
        Vec::new()
    };
    // Disjoint slices of the shade (and texture) tables, one per work item, in global order.
    let mut slices = Vec::with_capacity(work.len());
    let mut rest: &mut [ShadeTri] = &mut shade;
    let mut rest_tex: &mut [TexTri] = &mut tex;
    for w in &work {
        let (a, b) = rest.split_at_mut(w.end - w.start);
        let (ta, tb) = if opts.textured {
            rest_tex.split_at_mut(w.end - w.start)
        } else {
            (&mut [][..], rest_tex)
        };
        slices.push((a, ta));
        rest = b;
        rest_tex = tb;
    }
    let mut bases = vec![0usize; meshes.len()];
    for i in 1..meshes.len() {
        bases[i] = bases[i - 1] + meshes[i - 1].indices.len();
    }
    let planes = clip::planes(grid.width, grid.height);
    // Per vertex, once: outcodes and (when inside the guard band) the snapped screen
    // position. A vertex is shared by ~6 triangles; doing this per triangle corner cost
    // 3× the divisions and plane tests (measured: front end 153 M → see DESIGN.md). One
    // flat table for all meshes, from the pool.
    let (gx, gy) = (planes[2].w, planes[4].w);
    let mut vbase = vec![0usize; meshes.len() + 1];
    for (i, v) in verts.iter().enumerate() {
        vbase[i + 1] = vbase[i] + v.as_ref().map_or(0, |v| v.clip.len());
    }
    let mut pre_all = take_from(&PRE_POOL, vbase[meshes.len()]);
    {
        let mut rest: &mut [Pre] = &mut pre_all;
        let mut jobs = Vec::new();
        for v in verts.iter().flatten() {
            let (a, b) = rest.split_at_mut(v.clip.len());
            rest = b;
            for (o, c) in a.chunks_mut(PRE_CHUNK).zip(v.clip.chunks(PRE_CHUNK)) {
                jobs.push((o, c));
            }
        }
        jobs.into_par_iter().for_each(|(o, c)| {
            for (o, c) in o.iter_mut().zip(c) {
                *o = Pre::new(*c, gx, gy, grid);
            }
        });
    }
    let pre_ref = &pre_all;
    // Last frame's chunk buffers, one per work item (fresh ones past the pool's end).
    let mut reuse = CHUNK_POOL
        .lock()
        .map(|mut p| std::mem::take(&mut *p))
        .unwrap_or_default();
    reuse.resize_with(work.len(), Chunk::default);
    let results: Vec<(Chunk, FrontStats)> = work
        .par_iter()
        .zip(slices.into_par_iter())
        .zip(reuse.into_par_iter())
        .map(|((w, out), mut chunk)| {
            let mesh = &meshes[w.mesh];
            match &verts[w.mesh] {
                None => {
                    chunk.tris.clear();
                    chunk.items.clear();
                    chunk.tile_start.clear();
                    chunk.tile_start.resize(grid.tiles() + 1, 0);
                    (chunk, FrontStats::default())
                }
                Some(v) => {
                    let p = &pre_ref[vbase[w.mesh]..vbase[w.mesh + 1]];
                    let args = (w, bases[w.mesh], grid, &planes, opts);
                    process_chunk(mesh, v, p, args, out, chunk)
                }
            }
        })
        .collect();
    give_back(&PRE_POOL, &mut pre_all);
    let mut chunks = Vec::with_capacity(results.len());
    for (c, s) in results {
        stats.add(&s);
        chunks.push(c);
    }
    Binned {
        grid,
        chunks,
        shade,
        tex,
        stats,
    }
}

/// Clip, cull and set up the triangles of work item `w` (its first global id is `base`),
/// then bin them; `chunk` is a buffer to reuse (last frame's, or empty).
fn process_chunk(
    mesh: &Mesh,
    v: &Vertices,
    pre: &[Pre],
    (w, base, grid, planes, opts): (&Work, usize, Grid, &[Vec4; 5], FrontOptions),
    (out, out_tex): (&mut [ShadeTri], &mut [TexTri]),
    mut chunk: Chunk,
) -> (Chunk, FrontStats) {
    let mut st = FrontStats::default();
    let double_sided = opts
        .double_sided
        .get(mesh.material as usize)
        .copied()
        .unwrap_or(false);
    let cull_back = opts.cull_backfaces && !double_sided;
    let masked = opts
        .masked
        .get(mesh.material as usize)
        .copied()
        .unwrap_or(false);
    let mut tris = std::mem::take(&mut chunk.tris);
    tris.clear();
    tris.reserve(w.end - w.start);
    let mut poly = [Vec4::ZERO; MAX_POLY + 1];
    for (slot, t) in (w.start..w.end).enumerate() {
        let idx = mesh.indices[t];
        let p = idx.map(|i| &pre[i as usize]);
        let fcode = p[0].fcode & p[1].fcode & p[2].fcode;
        let gcode = p[0].gcode | p[1].gcode | p[2].gcode;
        if fcode != 0 || gcode & NONFINITE != 0 {
            st.culled_frustum += 1;
            continue;
        }
        let id = (base + t) as u32;
        let before = tris.len();
        let mut zero = false;
        let mut back = false;
        let mut push = |s: Setup, tris: &mut Vec<RasterTri>| match s {
            Setup::Tri(r) => tris.push(RasterTri { masked, ..r }),
            Setup::BackFace => back = true,
            Setup::ZeroArea => zero = true,
            Setup::Empty => {}
        };
        if gcode == 0 {
            let s = p.map(|p| p.snapped());
            // Back faces and zero-area triangles (the larger half of a closed mesh) are
            // decided on the snapped corners alone, before setup or any clip-space load.
            let area = setup::signed_area(&s);
            if area == 0 {
                st.culled_zero_area += 1;
                continue;
            }
            if area > 0 && cull_back {
                st.culled_backface += 1;
                continue;
            }
            push(
                setup::setup_ms(s, grid.width, grid.height, id, cull_back, opts.msaa),
                &mut tris,
            );
        } else {
            st.clipped += 1;
            let c = idx.map(|i| v.clip[i as usize]);
            // Clip against every plane, not only those the input vertices violate: cutting
            // by the near plane can create vertices outside the guard band.
            let n = clip::clip_triangle(c, clip::ALL_PLANES, planes, &mut poly);
            if n >= 3 {
                let s0 = setup::snap(poly[0], grid.width, grid.height);
                for k in 1..n - 1 {
                    let s1 = setup::snap(poly[k], grid.width, grid.height);
                    let s2 = setup::snap(poly[k + 1], grid.width, grid.height);
                    push(
                        setup::setup_ms(
                            [s0, s1, s2],
                            grid.width,
                            grid.height,
                            id,
                            cull_back,
                            opts.msaa,
                        ),
                        &mut tris,
                    );
                }
            }
        }
        if tris.len() > before {
            let c = idx.map(|i| v.clip[i as usize]);
            if opts.depth_only {
                // The same verdict as the matrix's (the vertices are finite: NONFINITE
                // culled them above), without computing it.
                if setup::plane_through_eye(c) {
                    tris.truncate(before);
                    st.culled_zero_area += 1;
                }
                continue;
            }
            let Some(m) = setup::barycentric_matrix(c, grid.width, grid.height) else {
                tris.truncate(before);
                st.culled_zero_area += 1;
                continue;
            };
            // A double-sided material's back face is shaded as the front of a reversed
            // surface: normal and tangent frame negated (glTF's rule).
            let flip = double_sided && !setup::is_front_facing(c);
            let sign = if flip { -1.0 } else { 1.0 };
            out[slot] = ShadeTri {
                m,
                n: idx.map(|i| v.normal[i as usize] * sign),
                material: mesh.material,
            };
            if opts.textured {
                let uv = |i: u32| mesh.uvs.get(i as usize).copied().unwrap_or_default();
                let uv1 = |i: u32| mesh.uvs1.get(i as usize).copied().unwrap_or_default();
                let t = |i: u32| v.tangent.get(i as usize).copied().unwrap_or_default() * sign;
                let col = |i: u32| {
                    mesh.colors
                        .get(i as usize)
                        .copied()
                        .unwrap_or(glam::Vec3::ONE)
                };
                out_tex[slot] = TexTri {
                    uv: idx.map(uv),
                    uv1: idx.map(uv1),
                    t: idx.map(t),
                    color: idx.map(col),
                };
            }
        } else if back {
            st.culled_backface += 1;
        } else if zero {
            st.culled_zero_area += 1;
        } else {
            st.culled_no_sample += 1;
        }
    }
    st.raster_tris = tris.len() as u64;
    chunk.tris = tris;
    bin(&mut chunk, grid, opts.msaa, &mut st);
    (chunk, st)
}

/// Counting sort of a chunk's triangles into tiles (its `tile_start` and `items`
/// rewritten in place).
fn bin(chunk: &mut Chunk, grid: Grid, ms: bool, st: &mut FrontStats) {
    let nt = grid.tiles();
    let tris = &chunk.tris;
    let count = &mut chunk.tile_start;
    count.clear();
    count.resize(nt + 1, 0);
    let for_tiles = |t: &RasterTri, f: &mut dyn FnMut(usize)| {
        let (tx0, tx1) = (t.bbox[0] / TILE, (t.bbox[1] - 1) / TILE);
        let (ty0, ty1) = (t.bbox[2] / TILE, (t.bbox[3] - 1) / TILE);
        let single = tx0 == tx1 && ty0 == ty1;
        for ty in ty0..=ty1 {
            for tx in tx0..=tx1 {
                if single || touches_tile(t, tx * TILE, ty * TILE, ms) {
                    f((ty * grid.tiles_x + tx) as usize);
                }
            }
        }
    };
    for t in tris {
        for_tiles(t, &mut |tile| count[tile + 1] += 1);
    }
    for i in 0..nt {
        count[i + 1] += count[i];
    }
    let items = &mut chunk.items;
    items.clear();
    items.resize(count[nt] as usize, 0);
    let mut fill = count.clone();
    for (i, t) in tris.iter().enumerate() {
        for_tiles(t, &mut |tile| {
            items[fill[tile] as usize] = i as u32;
            fill[tile] += 1;
        });
    }
    st.bin_entries += items.len() as u64;
}

/// False when one edge excludes the whole tile at (x, y) (its maximum over the tile's
/// pixel centres is ≤ 0; multisampled (`ms`), over every point within ½ px of them).
fn touches_tile(t: &RasterTri, x: u32, y: u32, ms: bool) -> bool {
    let last = (TILE - 1) as i64;
    (0..3).all(|k| {
        let e = t.e0[k] + t.dx[k] * x as i64 + t.dy[k] * y as i64;
        let widen = if ms {
            (t.dx[k].abs() + t.dy[k].abs()) / 2
        } else {
            0
        };
        e + (t.dx[k] * last).max(0) + (t.dy[k] * last).max(0) + widen > 0
    })
}
