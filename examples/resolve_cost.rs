//! Wall time of the resolve stage (tone map + sRGB + quantise of a tile-major frame):
//! `cargo run --release --example resolve_cost -- IMAGE.png N` builds a frame from the
//! image (decoded to linear, ×2 so the tone curve has work), resolves it N times on the
//! rayon pool, and prints the first run (fresh output pages) and the median of the rest.
use glam::Vec3;
use specula::internals::frame::Frame;
use specula::internals::raster::bin::Grid;
use specula::internals::raster::tile::{TILE, TILE_PIXELS};
use specula::internals::resolve;
use specula::internals::scene::Tonemap;
use std::time::Instant;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let img = image::open(&a[1]).expect("read PNG").into_rgb32f();
    let (w, h) = img.dimensions();
    let n: usize = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    let grid = Grid::new(w, h);
    let mut color = vec![Vec3::ZERO; grid.tiles() * TILE_PIXELS];
    for y in 0..h {
        for x in 0..w {
            let t = (y / TILE * grid.tiles_x + x / TILE) as usize;
            let o = t * TILE_PIXELS + ((y % TILE) * TILE + x % TILE) as usize;
            let p = img.get_pixel(x, y).0;
            color[o] = Vec3::from(p.map(|c| 2.0 * c * c));
        }
    }
    let ids = vec![0u32; color.len()];
    let frame = Frame {
        width: w,
        height: h,
        grid,
        color,
        ids,
        encoded: None,
    };
    let mut times = Vec::new();
    let mut sum = 0u64;
    for _ in 0..n {
        let t = Instant::now();
        let px = resolve::resolve(&frame, 0.0, Tonemap::Aces);
        times.push(t.elapsed().as_secs_f64() * 1e3);
        sum += px.iter().map(|b| *b as u64).sum::<u64>();
    }
    let first = times[0];
    let mut rest = times[1..].to_vec();
    rest.sort_by(f64::total_cmp);
    println!(
        "{w}x{h}: first {first:.2} ms, median of {} {:.2} ms (checksum {sum})",
        rest.len(),
        rest[rest.len() / 2]
    );
}
