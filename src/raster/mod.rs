//! The rasterizer's stages, in data-flow order: [`transform`] → [`clip`] → [`setup`] →
//! [`bin`] (the parallel front end) → [`tile`] (coverage and depth per tile).

pub mod bin;
pub mod clip;
pub mod setup;
pub mod tile;
pub mod transform;

use crate::scene::Mesh;
use bin::{FrontOptions, Grid};

/// How many triangles cover each pixel (row-major), with no depth test: the same front end
/// (clip, cull, setup, bin) and tile rasterizer as a frame, with a counting sink. Used by
/// the fill-rule and watertightness tests.
pub fn coverage_counts(
    meshes: &[Mesh],
    verts: &[Option<transform::Vertices>],
    grid: Grid,
    opts: FrontOptions,
) -> Vec<u32> {
    let binned = bin::front_end(meshes, verts, grid, opts);
    let mut counts = vec![0u32; (grid.width * grid.height) as usize];
    let mut ctr = tile::RasterCounters::default();
    for t in 0..grid.tiles() {
        let rect = grid.rect(t);
        for chunk in &binned.chunks {
            for &i in chunk.tile_items(t) {
                tile::raster_tri(
                    &chunk.tris[i as usize],
                    rect,
                    &mut ctr,
                    None,
                    |y, x, mask, _| {
                        for lane in 0..8 {
                            if mask >> lane & 1 == 1 {
                                counts[(y * grid.width + x + lane) as usize] += 1;
                            }
                        }
                    },
                );
            }
        }
    }
    counts
}
