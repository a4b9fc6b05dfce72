//! One frame, stage by stage: transform → clip/cull/setup/bin → per tile (in parallel)
//! raster into a visibility buffer, then shade each visible pixel once → resolve.
//!
//! Takes: a [`Scene`] and, when the scene has one, its prepared image light. Produces: a
//! [`Frame`] (linear radiance and the triangle id of every pixel) and [`Stats`] with the
//! time of each stage and the counters of what was skipped.
//!
//! Why a visibility buffer: the tile first resolves, for each pixel, the nearest triangle
//! (id + depth), and only then shades — so overdraw costs raster work only and every pixel
//! is shaded exactly once. Tiles are 64×64 and independent, written tile-major so that
//! rayon workers write disjoint memory with no locks.

use crate::raster::bin::{self, Binned, FrontOptions, FrontStats, Grid};
use crate::raster::tile::{self, RasterCounters, TILE};
use crate::raster::tile::{HiZ, TileRect};
use crate::raster::transform;
use crate::scene::Scene;
use crate::shade::{
    DebugView, ImageLight, MaterialTable, NO_TRIANGLE, ShadeCtx, Variant, tile_lights,
};
use crate::simd::{F8, mask_from_bits, select};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::Mutex;
use std::time::{Duration, Instant};

const TILE_PIXELS: usize = (TILE * TILE) as usize;

/// A rendered frame: linear radiance and triangle ids, stored tile by tile (64×64 each,
/// row stride 64; pixels past the image edge in border tiles are unused).
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub grid: Grid,
    pub color: Vec<Vec3>,
    pub ids: Vec<u32>,
}

/// Buffers of dropped frames, reused by the next frame of the same or smaller size: a
/// 1080p frame is 33 MB, and fresh pages cost more than the rendering's own first touch.
/// Contents are stale; `render_tile` clears its part before use.
static FRAME_POOL: Mutex<Vec<(Vec<Vec3>, Vec<u32>)>> = Mutex::new(Vec::new());

impl Drop for Frame {
    fn drop(&mut self) {
        if let Ok(mut pool) = FRAME_POOL.lock()
            && pool.len() < 2
        {
            pool.push((
                std::mem::take(&mut self.color),
                std::mem::take(&mut self.ids),
            ));
        }
    }
}

impl Frame {
    /// A frame whose buffers (not cleared) come from the pool when one is large enough.
    fn with_buffers(width: u32, height: u32, grid: Grid) -> Frame {
        let n = grid.tiles() * TILE_PIXELS;
        let reused = FRAME_POOL.lock().ok().and_then(|mut pool| {
            let i = pool.iter().position(|(c, _)| c.capacity() >= n)?;
            Some(pool.swap_remove(i))
        });
        let (mut color, mut ids) = reused.unwrap_or_default();
        color.resize(n, Vec3::ZERO);
        ids.resize(n, NO_TRIANGLE);
        color.truncate(n);
        ids.truncate(n);
        Frame {
            width,
            height,
            grid,
            color,
            ids,
        }
    }

    #[inline]
    fn offset(&self, x: u32, y: u32) -> usize {
        let t = (y / TILE * self.grid.tiles_x + x / TILE) as usize;
        t * TILE_PIXELS + ((y % TILE) * TILE + x % TILE) as usize
    }
    /// Linear radiance of pixel (x, y), y = 0 at the top.
    #[inline]
    pub fn pixel(&self, x: u32, y: u32) -> Vec3 {
        self.color[self.offset(x, y)]
    }
    /// Source triangle of pixel (x, y) (global, mesh-major index) or [`NO_TRIANGLE`].
    #[inline]
    pub fn id(&self, x: u32, y: u32) -> u32 {
        self.ids[self.offset(x, y)]
    }
    /// The (up to) 64 pixels of row `y` inside tile column `tx`, contiguous.
    #[inline]
    pub fn tile_row(&self, tx: u32, y: u32) -> &[Vec3] {
        let start = self.offset(tx * TILE, y);
        &self.color[start..start + TILE as usize]
    }
    /// Box-filter an `s`× supersampled frame down to `width × height`; each pixel's id is
    /// its first (top-left) sample's.
    pub fn downsample(&self, s: u32, width: u32, height: u32) -> Frame {
        let grid = Grid::new(width, height);
        let mut out = Frame {
            width,
            height,
            grid,
            color: vec![Vec3::ZERO; grid.tiles() * TILE_PIXELS],
            ids: vec![NO_TRIANGLE; grid.tiles() * TILE_PIXELS],
        };
        let inv = 1.0 / (s * s) as f32;
        out.color
            .par_chunks_mut(TILE_PIXELS)
            .zip(out.ids.par_chunks_mut(TILE_PIXELS))
            .enumerate()
            .for_each(|(t, (color, ids))| {
                let r = grid.rect(t);
                for y in r.y0..r.y1 {
                    for x in r.x0..r.x1 {
                        let mut sum = Vec3::ZERO;
                        for j in 0..s {
                            for i in 0..s {
                                sum += self.pixel(x * s + i, y * s + j);
                            }
                        }
                        let o = ((y - r.y0) * TILE + (x - r.x0)) as usize;
                        color[o] = sum * inv;
                        ids[o] = self.id(x * s, y * s);
                    }
                }
            });
        out
    }

    /// Row-major linear radiance.
    pub fn linear(&self) -> Vec<Vec3> {
        (0..self.height)
            .flat_map(|y| (0..self.width).map(move |x| (x, y)))
            .map(|(x, y)| self.pixel(x, y))
            .collect()
    }
    /// Row-major triangle ids.
    pub fn id_rows(&self) -> Vec<u32> {
        (0..self.height)
            .flat_map(|y| (0..self.width).map(move |x| (x, y)))
            .map(|(x, y)| self.id(x, y))
            .collect()
    }
}

/// Time and counters of one frame.
#[derive(Clone, Debug, Default)]
pub struct Stats {
    pub transform: Duration,
    pub front_end: Duration,
    /// Wall time of the tile stage (raster + shade, in parallel).
    pub tiles: Duration,
    /// CPU time summed over threads, split between raster and shade.
    pub raster_cpu: Duration,
    pub shade_cpu: Duration,
    pub front: FrontStats,
    pub raster: RasterCounters,
    /// Pixels covered by a triangle.
    pub visible_pixels: u64,
    /// 8-lane shader calls that had at least one covered pixel, × 8.
    pub shaded_lanes: u64,
    pub tiles_empty: u64,
    /// Punctual-light evaluations (8 lanes each).
    pub light_evals: u64,
    /// Spans of black background not written.
    pub background_spans_skipped: u64,
    /// The shader variant the frame ran.
    pub variant: Option<Variant>,
    /// Box filter of a supersampled frame.
    pub downsample: Duration,
}

impl Stats {
    /// Punctual lights evaluated per visible pixel.
    pub fn lights_per_pixel(&self) -> f64 {
        self.light_evals as f64 * 8.0 / self.visible_pixels.max(1) as f64
    }
}

impl Stats {
    pub fn total(&self) -> Duration {
        self.transform + self.front_end + self.tiles + self.downsample
    }
}

/// Switches for the frame's work-skipping (all on by default; tests turn them off to prove
/// they change no pixel).
#[derive(Clone, Copy, Debug)]
pub struct RenderOptions {
    /// Drop back faces and zero-area triangles before setup.
    pub cull_backfaces: bool,
    /// Skip the vertices of meshes whose bounding box is outside the view frustum.
    pub cull_meshes: bool,
    /// Hierarchical depth: reject a triangle's 8×8 block when it lies behind everything
    /// already drawn there.
    pub hiz: bool,
    /// Per-tile light lists: a light whose range cannot reach a tile is not evaluated there.
    pub light_culling: bool,
    /// Run the leanest compiled shader variant (no light loop without lights, no image
    /// light without an environment) instead of the all-features one.
    pub specialise: bool,
    /// Do not write background pixels that are black (the frame starts black).
    pub skip_black_background: bool,
    /// Debug view instead of the lit image.
    pub debug: DebugView,
    /// Supersampling: s×s shaded samples per pixel (1: one sample at the pixel centre).
    pub ssaa: u32,
    /// Image light by per-pixel importance sampling with this many samples instead of the
    /// split sum (0: split sum).
    pub ibl_mc_samples: u32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self::ALL_SKIPS
    }
}

impl RenderOptions {
    /// Every skip on (the default).
    pub const ALL_SKIPS: RenderOptions = RenderOptions {
        cull_backfaces: true,
        cull_meshes: true,
        hiz: true,
        light_culling: true,
        specialise: true,
        skip_black_background: true,
        debug: DebugView::Off,
        ssaa: 1,
        ibl_mc_samples: 0,
    };
    /// Every skip off except back-face culling, which decides what is visible: the
    /// reference point for "skips change no pixel".
    pub const NO_SKIPS: RenderOptions = RenderOptions {
        cull_backfaces: true,
        cull_meshes: false,
        hiz: false,
        light_culling: false,
        specialise: false,
        skip_black_background: false,
        debug: DebugView::Off,
        ssaa: 1,
        ibl_mc_samples: 0,
    };
}

/// Render `scene` at `width × height` with the given image light (None: the environment
/// gives no light; a uniform colour background is still drawn).
pub fn render(
    scene: &Scene,
    width: u32,
    height: u32,
    ibl: Option<&dyn ImageLight>,
    opts: RenderOptions,
) -> (Frame, Stats) {
    let s = opts.ssaa.max(1);
    if s == 1 {
        return render_once(scene, width, height, ibl, opts);
    }
    // Supersampling: an s×s ordered grid of samples per pixel, i.e. the frame at s times
    // the resolution, box-filtered down. Every sample is shaded (s² shader runs per pixel).
    let (big, mut stats) = render_once(scene, width * s, height * s, ibl, opts);
    let t = Instant::now();
    let frame = big.downsample(s, width, height);
    stats.downsample = t.elapsed();
    (frame, stats)
}

fn render_once(
    scene: &Scene,
    width: u32,
    height: u32,
    ibl: Option<&dyn ImageLight>,
    opts: RenderOptions,
) -> (Frame, Stats) {
    let mut stats = Stats::default();
    let cam = &scene.camera;
    let aspect = width as f32 / height as f32;
    let view_proj = cam.projection(aspect) * cam.view();

    let t0 = Instant::now();
    let verts: Vec<Option<transform::Vertices>> = scene
        .meshes
        .iter()
        .map(|m| {
            if opts.cull_meshes && transform::frustum_culls(m, view_proj) {
                None
            } else {
                Some(transform::transform_mesh(m, view_proj))
            }
        })
        .collect();
    stats.transform = t0.elapsed();

    let t1 = Instant::now();
    let grid = Grid::new(width, height);
    let textured = scene.is_textured();
    let double_sided: Vec<bool> = scene.materials.iter().map(|m| m.double_sided).collect();
    let masked: Vec<bool> = scene
        .materials
        .iter()
        .map(|m| m.alpha_cutoff.is_some())
        .collect();
    let binned = bin::front_end(
        &scene.meshes,
        &verts,
        grid,
        FrontOptions {
            cull_backfaces: opts.cull_backfaces,
            textured,
            double_sided: &double_sided,
            masked: &masked,
        },
    );
    stats.front_end = t1.elapsed();
    stats.front = binned.stats;

    let (right, up, back) = cam.basis();
    let t = (cam.fov_y.to_radians() * 0.5).tan();
    let env = &scene.environment;
    let uniform_bg = match env.source {
        crate::scene::EnvSource::Color(c) if env.background => c * env.intensity,
        _ => Vec3::ZERO,
    };
    let ctx = ShadeCtx {
        width,
        height,
        eye: cam.eye,
        forward: -back,
        right: right * (t * aspect),
        up: up * t,
        near: cam.near,
        materials: MaterialTable::new(&scene.materials),
        textures: &scene.textures,
        vertex_colors: scene.has_vertex_colors(),
        lights: &scene.lights,
        environment: ibl,
        background: uniform_bg,
        env_background: env.background,
        env_lighting: env.lighting,
        debug: opts.debug,
        variant: if opts.specialise {
            Variant::for_frame(&scene.lights, ibl, env.lighting, textured)
        } else {
            Variant {
                textures: textured,
                ..Variant::ALL_ON
            }
        },
        mc: match (opts.ibl_mc_samples, ibl) {
            (0, _) | (_, None) => None,
            (n, Some(l)) => Some(crate::shade::ibl_mc::McIbl {
                env: l.env_map(),
                dist: crate::pathtrace::sampling::EnvDistribution::new(l.env_map()),
                samples: n,
                seed: 0,
            }),
        },
    };
    stats.variant = Some(ctx.variant);

    let t2 = Instant::now();
    let mut frame = Frame::with_buffers(width, height, grid);
    let totals = Mutex::new(TileTotals::default());
    frame
        .color
        .par_chunks_mut(TILE_PIXELS)
        .zip(frame.ids.par_chunks_mut(TILE_PIXELS))
        .enumerate()
        .for_each(|(ti, (color, ids))| {
            let tt = render_tile(ti, &binned, &ctx, &opts, color, ids);
            totals.lock().map(|mut t| t.add(&tt)).ok();
        });
    stats.tiles = t2.elapsed();
    let tt = totals.into_inner().unwrap_or_default();
    stats.raster_cpu = tt.raster;
    stats.shade_cpu = tt.shade;
    stats.raster = tt.counters;
    stats.visible_pixels = tt.visible;
    stats.shaded_lanes = tt.lanes;
    stats.tiles_empty = tt.empty;
    stats.light_evals = tt.light_evals;
    stats.background_spans_skipped = tt.bg_skipped;
    (frame, stats)
}

#[derive(Default)]
struct TileTotals {
    raster: Duration,
    shade: Duration,
    counters: RasterCounters,
    visible: u64,
    lanes: u64,
    empty: u64,
    light_evals: u64,
    bg_skipped: u64,
}

impl TileTotals {
    fn add(&mut self, o: &TileTotals) {
        self.raster += o.raster;
        self.shade += o.shade;
        self.counters.add(&o.counters);
        self.light_evals += o.light_evals;
        self.bg_skipped += o.bg_skipped;
        self.visible += o.visible;
        self.lanes += o.lanes;
        self.empty += o.empty;
    }
}

/// World-space box around every visible point of a tile: the tile's pixel rectangle
/// swept over the depth range its visibility buffer holds (`None`: nothing visible).
fn visible_bounds(
    ctx: &ShadeCtx,
    rect: TileRect,
    ids: &[u32],
    depth: &[f32],
) -> Option<(Vec3, Vec3)> {
    let (mut zmin, mut zmax) = (f32::INFINITY, 0.0f32);
    for y in 0..(rect.y1 - rect.y0) {
        for x in 0..(rect.x1 - rect.x0) {
            let o = (y * TILE + x) as usize;
            if ids[o] != NO_TRIANGLE {
                zmin = zmin.min(depth[o]);
                zmax = zmax.max(depth[o]);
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

/// Raster then shade one tile into its slices of the frame.
fn render_tile(
    ti: usize,
    binned: &Binned,
    ctx: &ShadeCtx,
    opts: &RenderOptions,
    color: &mut [Vec3],
    ids: &mut [u32],
) -> TileTotals {
    let mut tt = TileTotals::default();
    let rect = binned.grid.rect(ti);
    let t0 = Instant::now();
    // Buffers may come from an earlier frame: each tile clears its own part (in parallel,
    // while it is about to be used anyway).
    color.fill(Vec3::ZERO);
    ids.fill(NO_TRIANGLE);
    let mut depth = [0.0f32; TILE_PIXELS];
    let count_overdraw = ctx.debug == DebugView::Overdraw;
    let mut overdraw = if count_overdraw {
        vec![0u32; TILE_PIXELS]
    } else {
        Vec::new()
    };
    let mut any = false;
    let mut hiz = HiZ::default();
    for chunk in &binned.chunks {
        for &i in chunk.tile_items(ti) {
            any = true;
            let tri = &chunk.tris[i as usize];
            let h = opts.hiz.then_some(&mut hiz);
            tile::raster_tri(tri, rect, &mut tt.counters, h, |y, x, mask, z| {
                let off = ((y - rect.y0) * TILE + (x - rect.x0)) as usize;
                let d: &mut [f32; 8] = (&mut depth[off..off + 8]).try_into().expect("span of 8");
                let old = F8::from(*d);
                let nearer = z.simd_gt(old);
                // Alpha-masked triangles cover only where their alpha passes; the alpha is
                // fetched only when some lane is nearer (or overdraw is being counted).
                let mask = if tri.masked && (count_overdraw || mask & nearer.to_bitmask() != 0) {
                    let id = tri.id as usize;
                    mask & ctx.alpha_pass8(&binned.shade[id], &binned.tex[id], x, y)
                } else {
                    mask
                };
                if count_overdraw {
                    for lane in 0..8 {
                        overdraw[off + lane] += mask >> lane & 1;
                    }
                }
                let pass = mask_from_bits(mask) & nearer;
                *d = select(pass, z, old).to_array();
                let mut bits = pass.to_bitmask();
                while bits != 0 {
                    let lane = bits.trailing_zeros() as usize;
                    ids[off + lane] = tri.id;
                    bits &= bits - 1;
                }
            });
        }
    }
    tt.raster = t0.elapsed();

    let t1 = Instant::now();
    if !any {
        tt.empty = 1;
    }
    let mut lights: Vec<u16> = Vec::new();
    if ctx.variant.lights && any {
        match (opts.light_culling, visible_bounds(ctx, rect, ids, &depth)) {
            (true, Some((lo, hi))) => tile_lights::cull(ctx.lights, lo, hi, &mut lights),
            (true, None) => {}
            (false, _) => tile_lights::all(ctx.lights, &mut lights),
        }
    }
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
                    // The frame starts black: nothing to write.
                    tt.bg_skipped += 1;
                    x += 8;
                    continue;
                }
                ctx.background8(ctx.ray8(x, y))
            } else {
                tt.visible += covered;
                tt.lanes += 8;
                tt.light_evals += lights.len() as u64;
                let d = F8::from(<[f32; 8]>::try_from(&depth[off..off + 8]).expect("span of 8"));
                ctx.shade8(&binned.shade, &binned.tex, lane_ids, d, x, y, &lights)
            };
            let n = ((rect.x1 - x) as usize).min(8);
            let (r, g, b) = (c.x.to_array(), c.y.to_array(), c.z.to_array());
            for (lane, px) in color[off..off + n].iter_mut().enumerate() {
                *px = Vec3::new(r[lane], g[lane], b[lane]);
            }
            x += 8;
        }
    }
    match ctx.debug {
        DebugView::Overdraw => {
            for (px, n) in color.iter_mut().zip(&overdraw) {
                *px = DebugView::overdraw_colour(*n);
            }
        }
        DebugView::Tiles => {
            let tint = if any {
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
    tt.shade = t1.elapsed();
    tt
}
