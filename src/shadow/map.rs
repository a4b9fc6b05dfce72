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
//! [`visibility::raster_tile`] per 64×64 tile in parallel (hierarchical depth on, the same
//! strict depth test). Faces are not culled: a floor plane or an open mesh casts from both
//! sides, and the normal-offset bias of the lookup ([`super::filter`]) handles the acne a
//! front face would otherwise give. Texels stay tile-major (the raster's own layout), so
//! the pass writes disjoint memory per tile with no copy; lookups compute the tile offset.

use crate::raster::bin::{self, FrontOptions, Grid};
use crate::raster::tile::{RasterCounters, TILE, TILE_PIXELS};
use crate::raster::transform;
use crate::raster::visibility::{self, TileBuffers, VisibilityOptions};
use crate::scene::{Mesh, NO_TRIANGLE};
use glam::{Mat4, Vec3};
use rayon::prelude::*;

/// Depth of an empty texel (no caster): farther than any receiver.
pub const EMPTY: f32 = f32::MAX;
/// Side of the blocks of [`ShadowMap::coarse`], texels (divides the 64-texel tile).
pub const COARSE: u32 = 32;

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
    /// Tile-major linear depths (see the module doc).
    pub depth: Vec<f32>,
    /// The nearest depth of each [`COARSE`]×[`COARSE`] block of texels, row-major: a
    /// receiver behind none of a kernel's blocks is lit without reading its taps.
    pub coarse: Vec<f32>,
    /// What the pass drew and skipped.
    pub counters: MapCounters,
}

/// Counters of one depth pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct MapCounters {
    pub triangles: u64,
    pub raster_tris: u64,
    pub meshes_skipped: u64,
    pub tiles_empty: u64,
    pub raster: RasterCounters,
}

impl ShadowMap {
    /// Index of texel (x, y) in [`ShadowMap::depth`].
    #[inline(always)]
    pub fn offset(&self, x: u32, y: u32) -> u32 {
        let tiles_x = self.size / TILE;
        (y / TILE * tiles_x + x / TILE) * TILE_PIXELS as u32 + (y % TILE) * TILE + x % TILE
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
}

/// Draw the depth of every casting mesh under `view_proj` into a `size × size` map
/// (`size` is rounded up to a multiple of 64).
pub fn render(
    meshes: &[Mesh],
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
                Some(transform::transform_mesh(m, view_proj))
            }
        })
        .collect();
    counters.meshes_skipped = verts.iter().filter(|v| v.is_none()).count() as u64;
    let grid = Grid::new(size, size);
    let binned = bin::front_end(
        meshes,
        &verts,
        grid,
        FrontOptions {
            cull_backfaces: false,
            ..FrontOptions::default()
        },
    );
    counters.triangles = binned.stats.triangles;
    counters.raster_tris = binned.stats.raster_tris;
    let to_linear = |z: f32| -> f32 {
        if z <= 0.0 {
            return EMPTY;
        }
        match projection {
            Projection::Ortho { near, far } => far - z * (far - near),
            Projection::Perspective { near } => near / z,
        }
    };
    let mut depth = vec![0.0f32; grid.tiles() * TILE_PIXELS];
    let per_tile: Vec<(RasterCounters, bool)> = depth
        .par_chunks_mut(TILE_PIXELS)
        .enumerate()
        .map(|(ti, out)| {
            let mut ids = vec![NO_TRIANGLE; TILE_PIXELS];
            let mut z = [0.0f32; TILE_PIXELS];
            let mut rc = RasterCounters::default();
            let mut buf = TileBuffers {
                ids: &mut ids,
                depth: &mut z,
                overdraw: &mut [],
            };
            let opts = VisibilityOptions {
                hiz: true,
                count_overdraw: false,
            };
            let any = visibility::raster_tile(ti, &binned, opts, |_, _, _| 0xFF, &mut buf, &mut rc);
            for (o, &zi) in out.iter_mut().zip(z.iter()) {
                *o = to_linear(zi);
            }
            (rc, any)
        })
        .collect();
    for (rc, any) in per_tile {
        counters.raster.add(&rc);
        counters.tiles_empty += !any as u64;
    }
    let nc = size / COARSE;
    let tiles_x = size / TILE;
    let coarse: Vec<f32> = (0..nc * nc)
        .into_par_iter()
        .map(|b| {
            let (bx, by) = (b % nc * COARSE, b / nc * COARSE);
            let mut m = EMPTY;
            for y in by..by + COARSE {
                let row = (y / TILE * tiles_x + bx / TILE) as usize * TILE_PIXELS
                    + ((y % TILE) * TILE + bx % TILE) as usize;
                for &z in &depth[row..row + COARSE as usize] {
                    m = m.min(z);
                }
            }
            m
        })
        .collect();
    ShadowMap {
        view_proj,
        projection,
        size,
        origin,
        axis,
        texel,
        depth,
        coarse,
        counters,
    }
}

/// Side of the tiles the depth is stored in (the raster's tile), for readers outside the
/// rasterizer (the WGSL renderer addresses [`ShadowMap::depth`] the same way).
pub const TILE_SIDE: u32 = TILE;
