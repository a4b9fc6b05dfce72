//! The frame buffer: linear radiance and the triangle id of every pixel, tile by tile.
//!
//! Takes: nothing but a size (the renderer fills it tile by tile, each rayon worker in its
//! own disjoint 64×64 slice). Produces: pixel access by (x, y), row-major copies for
//! output and tests, and the box filter of a supersampled frame.
//!
//! Tile-major storage (64×64 pixels per tile, row stride 64; pixels past the image edge in
//! border tiles unused) lets workers write without locks. A 1080p frame is 33 MB; dropped
//! frames give their buffers to a small pool that the next frame of the same or smaller
//! size reuses, because fresh pages cost more than the rendering's own first touch.

use crate::raster::bin::Grid;
use crate::raster::tile::{TILE, TILE_PIXELS};
use crate::scene::NO_TRIANGLE;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::Mutex;

/// A rendered frame: linear radiance and triangle ids, stored tile by tile (64×64 each,
/// row stride 64; pixels past the image edge in border tiles are unused).
pub struct Frame {
    pub width: u32,
    pub height: u32,
    pub grid: Grid,
    pub color: Vec<Vec3>,
    pub ids: Vec<u32>,
    /// The 8-bit sRGB pixels, when the tile pass encoded them as each tile finished
    /// (`render::render_encoded`): what `resolve` copies instead of tone mapping again.
    pub encoded: Option<Encoded>,
}

/// A frame's pixels tone mapped and sRGB-encoded by the tile pass: tile-major like
/// [`Frame::color`], 3 bytes a pixel (`TILE_PIXELS * 3` per tile; bytes past the image edge
/// of border tiles are stale), valid for this exposure and tone curve only, and only while
/// [`Frame::color`] is unchanged (whoever edits the radiance sets `encoded` to None).
pub struct Encoded {
    pub exposure: f32,
    pub tonemap: crate::scene::Tonemap,
    pub rgb: Vec<u8>,
}

/// Encoded-pixel buffers of dropped frames (see [`FRAME_POOL`]).
static ENCODED_POOL: Mutex<Vec<Vec<u8>>> = Mutex::new(Vec::new());

/// A buffer of `n` bytes for [`Encoded::rgb`], from a dropped frame when one is large
/// enough (contents stale: the tile pass writes every byte that is read), else fresh.
pub(crate) fn encoded_buffer(n: usize) -> Vec<u8> {
    let reused = ENCODED_POOL.lock().ok().and_then(|mut pool| {
        let i = pool.iter().position(|b| b.capacity() >= n)?;
        Some(pool.swap_remove(i))
    });
    let mut b = reused.unwrap_or_default();
    b.resize(n, 0);
    b.truncate(n);
    b
}

/// Buffers of dropped frames, reused by the next frame of the same or smaller size: a
/// 1080p frame is 33 MB, and fresh pages cost more than the rendering's own first touch.
/// Contents are stale; the renderer clears each tile's part before use.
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
        if let Some(e) = self.encoded.take()
            && let Ok(mut pool) = ENCODED_POOL.lock()
            && pool.len() < 2
        {
            pool.push(e.rgb);
        }
    }
}

impl Frame {
    /// A frame whose buffers (not cleared) come from the pool when one is large enough.
    pub(crate) fn with_buffers(width: u32, height: u32, grid: Grid) -> Frame {
        let n = grid.tiles() * TILE_PIXELS;
        let reused = FRAME_POOL.lock().ok().and_then(|mut pool| {
            let i = pool.iter().position(|(c, _)| c.capacity() >= n)?;
            Some(pool.swap_remove(i))
        });
        // A fresh frame is zero-allocated (`calloc`: pages the kernel maps on first touch,
        // no fill; ids 0 until each tile sets its own to NO_TRIANGLE, as it does for reused
        // buffers): the tiles' first writes fault the pages in, in parallel. Filling 33 MB
        // here (`resize`) was a serial memset plus 8 k page faults on one thread before the
        // tiles started.
        let (mut color, mut ids) =
            reused.unwrap_or_else(|| (bytemuck::zeroed_vec(n), vec![0u32; n]));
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
            encoded: None,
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
            encoded: None,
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
