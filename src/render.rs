//! One frame, stage by stage — this file only sequences them:
//!
//! ```text
//! raster::transform (per mesh, frustum-culled)  →  raster::bin::front_end (clip, cull, setup,
//! bin; parallel)  →  per 64×64 tile, in parallel:  raster::visibility::raster_tile (nearest
//! triangle id + depth per pixel)  →  shade::tile::shade_tile (each visible pixel once, 8 at a
//! time)  →  Frame (frame.rs); a supersampled frame is box-filtered down (Frame::downsample)
//! ```
//!
//! Takes: a [`Scene`] and, when the scene has one, its prepared image light. Produces: a
//! [`Frame`] (linear radiance and the triangle id of every pixel) and [`Stats`] with the
//! time of each stage and the counters of what was skipped.
//!
//! Why a visibility buffer: the tile first resolves, for each pixel, the nearest triangle
//! (id + depth), and only then shades — so overdraw costs raster work only and every pixel
//! is shaded exactly once. Tiles are 64×64 and independent, written tile-major so that
//! rayon workers write disjoint memory with no locks.

pub use crate::frame::Frame;
use crate::raster::bin::{self, Binned, FrontOptions, FrontStats, Grid};
use crate::raster::tile::{RasterCounters, TILE, TILE_PIXELS};
use crate::raster::transform;
use crate::raster::visibility::{self, TileBuffers, VisibilityOptions};
use crate::scene::{NO_TRIANGLE, Scene};
use crate::shade::tile::{
    ShadeCounters, TileShadeOptions, TileVisible, TileVisibleMs, shade_tile, shade_tile_ms,
};
use crate::shade::{DebugView, ImageLight, MaterialTable, ShadeCtx, Variant};
use glam::Vec3;
use rayon::prelude::*;
use std::sync::Mutex;
use std::time::{Duration, Instant};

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
    /// Multisampled: (pixel, triangle) pairs merged into a pair of the same surface
    /// (shades saved against `RenderOptions::msaa_exact`).
    pub msaa_merged_pairs: u64,
    /// The shader variant the frame ran.
    pub variant: Option<Variant>,
    /// Box filter of a supersampled frame.
    pub downsample: Duration,
    /// The shadow pass (all maps; zero when skipped).
    pub shadows: Duration,
    /// What the shadow pass drew.
    pub shadow: crate::shadow::ShadowCounters,
    /// Frames whose shadow pass was skipped because no light casts a shadow (or shadows
    /// are off).
    pub shadows_skipped: u64,
    /// The image-light occlusion pass (lobe extraction + its shadow map; zero when skipped).
    pub occlusion: Duration,
    /// Texels of the environment lobe's shadow map.
    pub occlusion_texels: u64,
    /// Frames whose occlusion pass was skipped (off, shadows off, no image light, no
    /// dominant region in the map, nothing casts).
    pub occlusion_skipped: u64,
    /// Alpha-blended fragments composited (each pixel × layer once).
    pub blend_fragments: u64,
    /// What the blended layers cover where no opaque surface is ([`BlendCoverage`]).
    pub blend_coverage: BlendCoverage,
}

/// Row-major, one value per pixel: the coverage 1 − Π(1 − α) of the alpha-blended layers at
/// pixels no opaque surface covers (0 elsewhere). Empty when the frame drew no blended
/// fragment; what `--background transparent` writes as alpha there (`matte`). Stored at
/// the rendered resolution (supersampled frames: box-filtered with the colour).
#[derive(Clone, Default)]
pub struct BlendCoverage(pub Vec<f32>);

impl std::fmt::Debug for BlendCoverage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BlendCoverage({} pixels)", self.0.len())
    }
}

impl Stats {
    /// Punctual lights evaluated per visible pixel.
    pub fn lights_per_pixel(&self) -> f64 {
        self.light_evals as f64 * 8.0 / self.visible_pixels.max(1) as f64
    }
}

impl Stats {
    pub fn total(&self) -> Duration {
        self.transform
            + self.front_end
            + self.shadows
            + self.occlusion
            + self.tiles
            + self.downsample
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
    /// Image light by filtered importance sampling of the prepared cube with this many
    /// fixed GGX samples per pixel (0: split sum; `ibl_mc_samples` wins when both are set).
    pub ibl_fis_samples: u32,
    /// Multisampling: coverage and depth at 1, 4 or 8 standard sample positions per pixel,
    /// each (pixel, triangle) pair shaded once and resolved by coverage (1: off).
    pub msaa: u32,
    /// Multisampled: one shade per (pixel, triangle) pair even where a pixel's triangles are
    /// one smooth surface (the GPU's rule; off: such pixels shade once, docs/msaa.md).
    pub msaa_exact: bool,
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
        ibl_fis_samples: 0,
        msaa: 1,
        msaa_exact: false,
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
        ibl_fis_samples: 0,
        msaa: 1,
        msaa_exact: false,
    };
}

/// The frame options a scene with alpha-blended materials cannot take: multisampling
/// (blended fragments are composited per pixel, not per sample). The error is one line.
pub fn check_blend(scene: &Scene, msaa: u32) -> Result<(), String> {
    if msaa > 1 && scene.has_blend() {
        return Err(format!(
            "msaa = {msaa}: alpha-blended or transmissive materials (alphaMode BLEND, a TOML \
             `alpha` without `alpha_cutoff`, or transmission) are drawn without MSAA only; use \
             --ssaa instead"
        ));
    }
    Ok(())
}

/// Render `scene` at `width × height` with the given image light (None: the environment
/// gives no light; a uniform colour background is still drawn).
///
/// # Panics
/// When `ibl` was prepared for another geometry term than `scene.geometry` (its DFG table
/// would be another BRDF's): a caller's bug, which [`crate::env::IblSettings::geometry`]
/// documents.
pub fn render(
    scene: &Scene,
    width: u32,
    height: u32,
    ibl: Option<&dyn ImageLight>,
    opts: RenderOptions,
) -> (Frame, Stats) {
    render_encoded(scene, width, height, ibl, opts, None)
}

/// The 8-bit encode the tile pass can apply to each tile as it finishes: the exposure (EV)
/// and tone curve the frame will be resolved with ([`crate::resolve::resolve_background`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encode {
    pub exposure: f32,
    pub tonemap: crate::scene::Tonemap,
}

/// [`render`], and with `encode` each tile is also tone mapped and sRGB-encoded to 8 bits
/// right after it is shaded, while its 48 KiB of radiance is still in the core's cache
/// ([`Frame::encoded`]); the resolve then only rearranges bytes. The same function on the
/// same values as the resolve's own encode, so the bytes are the same. A supersampled
/// frame is encoded by the resolve (the box filter comes first).
pub fn render_encoded(
    scene: &Scene,
    width: u32,
    height: u32,
    ibl: Option<&dyn ImageLight>,
    opts: RenderOptions,
    encode: Option<Encode>,
) -> (Frame, Stats) {
    if let Some(l) = ibl {
        assert_eq!(
            l.geometry(),
            scene.geometry,
            "the image light was prepared for another geometry term than the scene's"
        );
    }
    // A sample count other than 1, 4 or 8 (refused by the CLI and the library API) reads 1.
    let opts = RenderOptions {
        msaa: crate::raster::msaa::check(opts.msaa).unwrap_or(1),
        ..opts
    };
    let s = opts.ssaa.max(1);
    if s == 1 {
        return render_once(scene, width, height, ibl, opts, encode);
    }
    // Supersampling: an s×s ordered grid of samples per pixel, i.e. the frame at s times
    // the resolution, box-filtered down. Every sample is shaded (s² shader runs per pixel).
    let (big, mut stats) = render_once(scene, width * s, height * s, ibl, opts, None);
    let t = Instant::now();
    let frame = big.downsample(s, width, height);
    stats.blend_coverage = downsample_coverage(&stats.blend_coverage, s, width, height);
    stats.downsample = t.elapsed();
    (frame, stats)
}

fn render_once(
    scene: &Scene,
    width: u32,
    height: u32,
    ibl: Option<&dyn ImageLight>,
    opts: RenderOptions,
    encode: Option<Encode>,
) -> (Frame, Stats) {
    let mut stats = Stats::default();
    let cam = &scene.camera;
    let aspect = width as f32 / height as f32;
    let view_proj = cam.projection(aspect) * cam.view();

    let t0 = Instant::now();
    // Meshes in parallel: serial, this stage was 1.8% of a 1-thread `spheres` frame
    // (11.6 M of 660 M instructions, 49 meshes), a cap on the 1 → 2 thread scaling.
    let verts: Vec<Option<transform::Vertices>> = scene
        .meshes
        .par_iter()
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
    // Per material: alpha-blended (empty when none is, or in the debug views drawn over
    // whole tiles, which show the opaque pass only; MSAA frames draw them opaque — the CLI
    // and the library API refuse that combination).
    let blended: Vec<bool> = if scene.has_blend()
        && opts.msaa <= 1
        && !matches!(opts.debug, DebugView::Overdraw | DebugView::Tiles)
    {
        scene.materials.iter().map(|m| m.is_blended()).collect()
    } else {
        Vec::new()
    };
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
            msaa: opts.msaa > 1,
            depth_only: false,
        },
    );
    stats.front_end = t1.elapsed();
    stats.front = binned.stats;

    let ts = Instant::now();
    let shadows = crate::shadow::prepare(scene, width, height);
    stats.shadows = ts.elapsed();
    match &shadows {
        Some(s) => stats.shadow = s.counters,
        None => stats.shadows_skipped = 1,
    }

    let to = Instant::now();
    let occlusion = match ibl {
        Some(l) if scene.environment.lighting => {
            crate::shade::occlusion::prepare(scene, Some(l.env_map()), width, height)
        }
        _ => None,
    };
    stats.occlusion = to.elapsed();
    match &occlusion {
        Some(o) => stats.occlusion_texels = o.texels(),
        None => stats.occlusion_skipped = 1,
    }

    let (right, up, back) = cam.basis();
    let t = (cam.fov_y.to_radians() * 0.5).tan();
    let env = &scene.environment;
    // `--background transparent|#rrggbb`: the environment is not drawn behind the geometry
    // (those pixels are filled after the tone map, in `resolve`), so it is not shaded.
    let env_behind = env.background && scene.background == crate::output::Background::Env;
    let uniform_bg = match env.source {
        crate::scene::EnvSource::Color(c) if env_behind => c * env.intensity,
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
        geometry: scene.geometry,
        environment: ibl,
        background: uniform_bg,
        env_background: env_behind,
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
                dist: crate::env::EnvDistribution::new(l.env_map()),
                samples: n,
                seed: 0,
                geometry: scene.geometry,
            }),
        },
        shadows: shadows.as_ref(),
        occlusion: occlusion.as_ref(),
        fis: match (opts.ibl_fis_samples, ibl.and_then(|l| l.prepared())) {
            (0, _) | (_, None) => None,
            (n, Some(l)) => Some(crate::shade::ibl_fis::FisIbl::new(l, n)),
        },
    };
    stats.variant = Some(ctx.variant);

    let t2 = Instant::now();
    let mut frame = Frame::with_buffers(width, height, grid);
    let totals = Mutex::new(TileTotals::default());
    // Blended frames keep the per-tile transmittance of their blended layers (tile-major,
    // 1 where nothing blended was drawn); turned into row-major coverage below.
    // Without blending: one (unused) value per tile.
    let chunk = if blended.is_empty() { 1 } else { TILE_PIXELS };
    let mut trans = vec![1.0f32; chunk * grid.tiles()];
    // The tiles' 8-bit pixels when asked for (one unused byte per tile otherwise).
    let enc_chunk = if encode.is_some() { TILE_PIXELS * 3 } else { 1 };
    let mut rgb8 = match encode {
        Some(_) => crate::frame::encoded_buffer(enc_chunk * grid.tiles()),
        None => vec![0u8; grid.tiles()],
    };
    frame
        .color
        .par_chunks_mut(TILE_PIXELS)
        .zip(frame.ids.par_chunks_mut(TILE_PIXELS))
        .zip(trans.par_chunks_mut(chunk))
        .zip(rgb8.par_chunks_mut(enc_chunk))
        .enumerate()
        .for_each(|(ti, (((color, ids), trans), rgb8))| {
            let tt = render_tile(ti, &binned, &ctx, &opts, &blended, color, ids, trans);
            if let Some(e) = encode {
                let r = grid.rect(ti);
                let size = ((r.x1 - r.x0) as usize, (r.y1 - r.y0) as usize);
                crate::tonemap::encode_tile(
                    color,
                    TILE as usize,
                    size,
                    e.exposure,
                    e.tonemap,
                    rgb8,
                );
            }
            totals.lock().map(|mut t| t.add(&tt)).ok();
        });
    frame.encoded = encode.map(|e| crate::frame::Encoded {
        exposure: e.exposure,
        tonemap: e.tonemap,
        rgb: rgb8,
    });
    stats.tiles = t2.elapsed();
    let tt = totals.into_inner().unwrap_or_default();
    stats.raster_cpu = tt.raster;
    stats.shade_cpu = tt.shade;
    stats.raster = tt.counters;
    stats.visible_pixels = tt.shaded.visible;
    stats.shaded_lanes = tt.shaded.lanes;
    stats.tiles_empty = tt.empty;
    stats.light_evals = tt.shaded.light_evals;
    stats.background_spans_skipped = tt.shaded.bg_skipped;
    stats.msaa_merged_pairs = tt.shaded.merged;
    stats.blend_fragments = tt.blend_fragments;
    if tt.blend_fragments > 0 {
        // Row-major coverage where no opaque surface is.
        let mut cov = Vec::with_capacity((width * height) as usize);
        for y in 0..height {
            for x in 0..width {
                let t = (y / TILE * grid.tiles_x + x / TILE) as usize;
                let o = t * TILE_PIXELS + ((y % TILE) * TILE + x % TILE) as usize;
                cov.push(if frame.ids[o] == NO_TRIANGLE {
                    1.0 - trans[o]
                } else {
                    0.0
                });
            }
        }
        stats.blend_coverage = BlendCoverage(cov);
    }
    (frame, stats)
}

#[derive(Default)]
struct TileTotals {
    raster: Duration,
    shade: Duration,
    counters: RasterCounters,
    shaded: ShadeCounters,
    empty: u64,
    blend_fragments: u64,
}

impl TileTotals {
    fn add(&mut self, o: &TileTotals) {
        self.raster += o.raster;
        self.shade += o.shade;
        self.counters.add(&o.counters);
        self.shaded.add(&o.shaded);
        self.empty += o.empty;
        self.blend_fragments += o.blend_fragments;
    }
}

/// Raster then shade one tile into its slices of the frame; then, when some material is
/// blended (`blended`, per material; empty when none), its blended fragments in front of
/// the opaque result are collected, shaded and composited (`trans`: the tile's
/// transmittance of the blended layers).
#[allow(clippy::too_many_arguments)]
fn render_tile(
    ti: usize,
    binned: &Binned,
    ctx: &ShadeCtx,
    opts: &RenderOptions,
    blended: &[bool],
    color: &mut [Vec3],
    ids: &mut [u32],
    trans: &mut [f32],
) -> TileTotals {
    let mut tt = TileTotals::default();
    let t0 = Instant::now();
    // Buffers may come from an earlier frame: each tile clears its ids (in parallel, while
    // they are about to be used anyway). Colour is cleared only in border tiles (the pixels
    // past the image edge): `shade_tile` writes every pixel of its rectangle. Skipping the
    // 48 KiB colour clear of the other tiles: see docs/performance.md, "Cost model".
    let rect = binned.grid.rect(ti);
    if rect.x1 - rect.x0 < TILE || rect.y1 - rect.y0 < TILE {
        color.fill(Vec3::ZERO);
    }
    ids.fill(NO_TRIANGLE);
    let mut depth = [0.0f32; TILE_PIXELS];
    let count_overdraw = ctx.debug == DebugView::Overdraw;
    let mut overdraw = if count_overdraw {
        vec![0u32; TILE_PIXELS]
    } else {
        Vec::new()
    };
    let vis_opts = VisibilityOptions {
        hiz: opts.hiz,
        count_overdraw,
    };
    if opts.msaa > 1 {
        return render_tile_ms(ti, binned, ctx, opts, color, ids, vis_opts, overdraw, t0);
    }
    let alpha =
        |id: usize, x: u32, y: u32| ctx.alpha_pass8(&binned.shade[id], &binned.tex[id], x, y);
    let mut buf = TileBuffers {
        ids,
        depth: &mut depth,
        overdraw: &mut overdraw,
    };
    let is_blend = |t: &crate::raster::setup::RasterTri| {
        let m = binned.shade[t.id as usize].material as usize;
        blended.get(m).copied().unwrap_or(false)
    };
    let any = if blended.is_empty() {
        visibility::raster_tile(ti, binned, vis_opts, alpha, &mut buf, &mut tt.counters)
    } else {
        visibility::raster_tile_except(
            ti,
            binned,
            vis_opts,
            alpha,
            is_blend,
            &mut buf,
            &mut tt.counters,
        )
    };
    tt.raster = t0.elapsed();

    let t1 = Instant::now();
    if !any {
        tt.empty = 1;
    }
    let vis = TileVisible {
        rect,
        ids: buf.ids,
        depth: buf.depth,
        overdraw: buf.overdraw,
        any,
    };
    let shade_opts = TileShadeOptions {
        light_culling: opts.light_culling,
        skip_black_background: opts.skip_black_background,
        msaa_merge: false,
    };
    tt.shaded = shade_tile(ctx, binned, &vis, shade_opts, color);
    tt.shade = t1.elapsed();
    if !blended.is_empty() && any {
        let t2 = Instant::now();
        let alpha8 = |id: usize, x: u32, y: u32| {
            let t = &binned.shade[id];
            // A transmissive material that is not alpha-blended covers fully.
            if ctx.materials.transmit_opaque[t.material as usize] {
                [1.0; 8]
            } else {
                ctx.alpha8(t, &binned.tex[id], x, y)
            }
        };
        BLEND_FRAGS.with_borrow_mut(|frags| {
            let kept = crate::raster::blend::collect_tile(
                ti,
                binned,
                is_blend,
                alpha8,
                buf.depth,
                &mut tt.counters,
                frags,
            );
            tt.raster += t2.elapsed();
            let t3 = Instant::now();
            if kept {
                let c = crate::shade::blend::composite_tile(
                    ctx, binned, rect, frags, shade_opts, color, trans,
                );
                tt.blend_fragments = c.visible;
                tt.shaded.lanes += c.lanes;
                tt.shaded.light_evals += c.light_evals;
            }
            tt.shade += t3.elapsed();
        });
    }
    tt
}

thread_local! {
    /// A worker's blended fragment lists, reused from tile to tile.
    static BLEND_FRAGS: std::cell::RefCell<crate::raster::blend::TileFragments> =
        std::cell::RefCell::new(Default::default());
}

/// Box-filter a supersampled frame's blend coverage (row-major, `s`× the size) down.
fn downsample_coverage(c: &BlendCoverage, s: u32, width: u32, height: u32) -> BlendCoverage {
    if c.0.is_empty() {
        return BlendCoverage::default();
    }
    let big_w = (width * s) as usize;
    let inv = 1.0 / (s * s) as f32;
    let mut out = Vec::with_capacity((width * height) as usize);
    for y in 0..height as usize {
        for x in 0..width as usize {
            let mut sum = 0.0;
            for j in 0..s as usize {
                for i in 0..s as usize {
                    sum += c.0[(y * s as usize + j) * big_w + x * s as usize + i];
                }
            }
            out.push(sum * inv);
        }
    }
    BlendCoverage(out)
}

thread_local! {
    /// A worker's multisampled tile planes (ids, sample depth, centre depth), reused from
    /// tile to tile: 12 bytes × samples × 4096 pixels, too large to allocate per tile.
    static MS_PLANES: std::cell::RefCell<(Vec<u32>, Vec<f32>, Vec<f32>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new(), Vec::new())) };
}

/// The multisampled tile: per-sample visibility, then shading per (pixel, triangle) pair
/// and the coverage resolve (`shade::tile::shade_tile_ms`). The frame's id per pixel is its
/// first sample's.
#[allow(clippy::too_many_arguments)]
fn render_tile_ms(
    ti: usize,
    binned: &Binned,
    ctx: &ShadeCtx,
    opts: &RenderOptions,
    color: &mut [Vec3],
    ids: &mut [u32],
    vis_opts: VisibilityOptions,
    mut overdraw: Vec<u32>,
    t0: Instant,
) -> TileTotals {
    let mut tt = TileTotals::default();
    let rect = binned.grid.rect(ti);
    let samples = crate::raster::msaa::positions(opts.msaa);
    let n = samples.len() * TILE_PIXELS;
    MS_PLANES.with_borrow_mut(|(pid, pdepth, pzc)| {
        pid.clear();
        pid.resize(n, NO_TRIANGLE);
        pdepth.clear();
        pdepth.resize(n, 0.0);
        pzc.resize(n, 0.0);
        let alpha =
            |id: usize, x: u32, y: u32| ctx.alpha_pass8(&binned.shade[id], &binned.tex[id], x, y);
        let mut buf = visibility::MsBuffers {
            ids: pid,
            depth: pdepth,
            zc: pzc,
            overdraw: &mut overdraw,
        };
        let any = visibility::raster_tile_ms(
            ti,
            binned,
            vis_opts,
            samples,
            alpha,
            &mut buf,
            &mut tt.counters,
        );
        ids.copy_from_slice(&pid[..TILE_PIXELS]);
        tt.raster = t0.elapsed();
        let t1 = Instant::now();
        if !any {
            tt.empty = 1;
        }
        let vis = TileVisibleMs {
            rect,
            samples: samples.len(),
            ids: pid,
            zc: pzc,
            overdraw: &overdraw,
            any,
        };
        let shade_opts = TileShadeOptions {
            light_culling: opts.light_culling,
            skip_black_background: opts.skip_black_background,
            msaa_merge: !opts.msaa_exact,
        };
        tt.shaded = shade_tile_ms(ctx, binned, &vis, shade_opts, color);
        tt.shade = t1.elapsed();
    });
    tt
}
