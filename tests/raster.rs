//! Rasterization rules: watertight shared edges, the top-left rule, near-plane clipping,
//! far-off and degenerate triangles. Triangles are given directly in clip space (w = 1
//! unless a test needs perspective) and counted with the frame's own front end and tile
//! rasterizer, without a depth test.

use crate::common::Rng;
use glam::{Vec2, Vec3, Vec4};
use specula::internals::raster::bin::{self, FrontOptions, Grid};
use specula::internals::raster::tile;
use specula::internals::raster::transform::Vertices;
use specula::internals::scene::{Mesh, primitives};

/// How many triangles cover each pixel (row-major), with no depth test: the same front end
/// (clip, cull, setup, bin) and tile rasterizer as a frame, with a counting sink. Used by
/// the fill-rule and watertightness tests.
fn coverage_counts(
    meshes: &[Mesh],
    verts: &[Option<Vertices>],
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

const W: u32 = 96;
const H: u32 = 80;

/// Screen pixel coordinates (y down) → clip space with w = 1.
fn clip_of(p: Vec2) -> Vec4 {
    Vec4::new(
        p.x / W as f32 * 2.0 - 1.0,
        1.0 - p.y / H as f32 * 2.0,
        0.5,
        1.0,
    )
}

/// Count coverage of triangles given as clip-space vertex lists + index triples.
fn count(clip: Vec<Vec4>, indices: Vec<[u32; 3]>, cull: bool) -> Vec<u32> {
    let n = clip.len();
    let mesh = Mesh {
        positions: vec![Vec3::ZERO; n],
        normals: vec![Vec3::Z; n],
        indices,
        ..Default::default()
    };
    let verts = Vertices {
        clip,
        world: vec![Vec3::ZERO; n],
        normal: vec![Vec3::Z; n],
        tangent: Vec::new(),
    };
    coverage_counts(
        &[mesh],
        &[Some(verts)],
        Grid::new(W, H),
        FrontOptions {
            cull_backfaces: cull,
            ..Default::default()
        },
    )
}

/// Order a screen triangle (pixel coordinates, y down) as a front face: counter-clockwise
/// as seen on screen, which is a negative cross product in y-down coordinates.
fn front(a: Vec2, b: Vec2, c: Vec2) -> [Vec2; 3] {
    let area = (b - a).perp_dot(c - a); // y-down screen: negative = front
    if area < 0.0 { [a, b, c] } else { [a, c, b] }
}

fn inside_convex(poly: &[Vec2], p: Vec2) -> Option<bool> {
    // Some(true) strictly inside, Some(false) strictly outside, None within 0.01 px of an
    // edge (vertices are snapped to 1/256 px, so exact edge positions move by up to 0.003).
    let mut sign = 0.0f32;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let e = (b - a).perp_dot(p - a) / (b - a).length();
        if e.abs() < 1e-2 {
            return None;
        }
        if sign == 0.0 {
            sign = e.signum();
        } else if e.signum() != sign {
            return Some(false);
        }
    }
    Some(true)
}

#[test]
fn two_triangles_sharing_an_edge_cover_each_pixel_once() {
    let mut rng = Rng(7);
    for _ in 0..300 {
        // A random convex quad, split along a diagonal.
        let c = Vec2::new(rng.range(20.0, 76.0), rng.range(20.0, 60.0));
        // Four points on a circle in angular order: always a convex quad.
        let r = rng.range(5.0, 19.0);
        let q: Vec<Vec2> = (0..4)
            .map(|i| {
                let a = (i as f32 + rng.range(-0.4, 0.4)) * std::f32::consts::FRAC_PI_2;
                c + Vec2::new(a.cos(), a.sin()) * r
            })
            .collect();
        let t1 = front(q[0], q[1], q[2]);
        let t2 = front(q[0], q[2], q[3]);
        let clip: Vec<Vec4> = t1.iter().chain(t2.iter()).map(|p| clip_of(*p)).collect();
        let counts = count(clip, vec![[0, 1, 2], [3, 4, 5]], true);
        for y in 0..H {
            for x in 0..W {
                let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let n = counts[(y * W + x) as usize];
                assert!(n <= 1, "pixel ({x},{y}) covered {n} times");
                match inside_convex(&q, p) {
                    Some(true) => assert_eq!(n, 1, "hole at ({x},{y})"),
                    Some(false) => {
                        assert_eq!(n, 0, "pixel ({x},{y}) outside the quad {q:?} covered")
                    }
                    None => {}
                }
            }
        }
    }
}

#[test]
fn fan_of_64_triangles_is_watertight() {
    let c = Vec2::new(48.3, 40.6);
    let rim: Vec<Vec2> = (0..64)
        .map(|i| {
            let a = i as f32 / 64.0 * std::f32::consts::TAU;
            c + Vec2::new(a.cos(), a.sin()) * 30.0
        })
        .collect();
    let mut clip = vec![clip_of(c)];
    clip.extend(rim.iter().map(|p| clip_of(*p)));
    let mut idx = Vec::new();
    for i in 0..64u32 {
        let t = [0, 1 + i, 1 + (i + 1) % 64];
        // Order each as a front face.
        let p = t.map(|k| clip[k as usize]);
        let area = (p[1].x - p[0].x) * (p[2].y - p[0].y) - (p[1].y - p[0].y) * (p[2].x - p[0].x);
        idx.push(if area > 0.0 { t } else { [t[0], t[2], t[1]] });
    }
    let counts = count(clip, idx, true);
    let mut covered = 0;
    for y in 0..H {
        for x in 0..W {
            let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let n = counts[(y * W + x) as usize];
            assert!(n <= 1, "({x},{y}) covered {n} times");
            if let Some(true) = inside_convex(&rim, p) {
                assert_eq!(n, 1, "hole at ({x},{y})");
            }
            covered += n;
        }
    }
    assert!(covered > 2700, "fan covers ~π·30² px, got {covered}");
}

#[test]
fn closed_mesh_covers_each_pixel_once_front_and_twice_without_culling() {
    let m = primitives::uv_sphere(1.0, 48, 24);
    let clip: Vec<Vec4> = m
        .positions
        .iter()
        .map(|p| {
            let q = *p * 30.0 + Vec3::new(47.3, 40.2, 0.0);
            let mut v = clip_of(Vec2::new(q.x, q.y));
            // Front of the sphere (+z towards the viewer) is nearer: z only matters for depth.
            v.z = 0.5 + p.z * 0.1;
            v
        })
        .collect();
    // Screen y is down but the sphere's y is up in its own space: flip the winding by
    // mirroring y, so outward faces towards +z are front faces.
    let clip: Vec<Vec4> = clip
        .iter()
        .map(|v| Vec4::new(v.x, -v.y, v.z, v.w))
        .collect();
    let culled = count(clip.clone(), m.indices.clone(), true);
    let both = count(clip, m.indices.clone(), false);
    let mut inside = 0;
    for i in 0..culled.len() {
        assert!(
            culled[i] <= 1,
            "pixel {i} covered {} times by front faces",
            culled[i]
        );
        assert_eq!(
            both[i],
            2 * culled[i],
            "pixel {i}: front and back coverage differ"
        );
        inside += culled[i];
    }
    assert!(
        inside > 2500,
        "sphere silhouette covers ~π·30² px, got {inside}"
    );
}

#[test]
fn top_left_rule_on_pixel_aligned_edges() {
    // A square whose edges pass exactly through pixel centres: x = 10.5 and 20.5,
    // y = 30.5 and 40.5. Top-left: the left column and top row are in, right and bottom out.
    let (x0, x1, y0, y1) = (10.5, 20.5, 30.5, 40.5);
    let a = Vec2::new(x0, y0);
    let b = Vec2::new(x1, y0);
    let c = Vec2::new(x1, y1);
    let d = Vec2::new(x0, y1);
    let t1 = front(a, b, c);
    let t2 = front(a, c, d);
    let clip: Vec<Vec4> = t1.iter().chain(t2.iter()).map(|p| clip_of(*p)).collect();
    let counts = count(clip, vec![[0, 1, 2], [3, 4, 5]], true);
    for y in 0..H {
        for x in 0..W {
            let want = (10..20).contains(&x) && (30..40).contains(&y);
            assert_eq!(counts[(y * W + x) as usize], want as u32, "pixel ({x},{y})");
        }
    }
}

#[test]
fn degenerate_and_subpixel_triangles() {
    // Zero area: collinear and repeated vertices.
    let p = |x: f32, y: f32| clip_of(Vec2::new(x, y));
    let clip = vec![
        p(10.0, 10.0),
        p(20.0, 20.0),
        p(30.0, 30.0),
        p(40.5, 10.5),
        p(40.5, 10.5),
        p(50.0, 30.0),
    ];
    let counts = count(clip, vec![[0, 1, 2], [3, 4, 5]], false);
    assert!(counts.iter().all(|&c| c == 0));
    // A grid of 0.25-pixel squares (two triangles each): every pixel centre inside the grid
    // is covered exactly once.
    let n = 40;
    let mut clip = Vec::new();
    let mut idx = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            clip.push(p(30.1 + i as f32 * 0.25, 20.2 + j as f32 * 0.25));
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            // Counter-clockwise as seen on screen = front face.
            idx.push([a, c, b]);
            idx.push([a, d, c]);
        }
    }
    let counts = count(clip, idx, true);
    let mut total = 0;
    for y in 0..H {
        for x in 0..W {
            let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
            let inside = cx > 30.1 && cx < 40.1 && cy > 20.2 && cy < 30.2;
            assert_eq!(
                counts[(y * W + x) as usize],
                inside as u32,
                "pixel ({x},{y})"
            );
            total += counts[(y * W + x) as usize];
        }
    }
    assert_eq!(total, 100);
}

#[test]
fn triangles_far_outside_the_screen_are_clipped_not_overflowed() {
    let p = |x: f32, y: f32| clip_of(Vec2::new(x, y));
    // Entirely off screen, at huge coordinates: nothing drawn.
    let off = vec![p(1e7, 1e7), p(2e7, 1e7), p(1e7, 3e7)];
    assert!(
        count(off, vec![[0, 2, 1], [0, 1, 2]], false)
            .iter()
            .all(|&c| c == 0)
    );
    // Two huge triangles forming a quad far beyond the guard band cover the whole screen
    // exactly once.
    let (a, b, c, d) = (p(-1e6, -1e6), p(1e6, -1e6), p(1e6, 1e6), p(-1e6, 1e6));
    let counts = count(vec![a, b, c, d], vec![[0, 2, 1], [0, 3, 2]], true);
    assert!(
        counts.iter().all(|&c| c == 1),
        "{} pixels not covered once",
        counts.iter().filter(|&&c| c != 1).count()
    );
}

#[test]
fn triangle_crossing_the_near_plane_is_clipped_not_dropped() {
    use specula::internals::scene::Camera;
    // A floor quad running from behind the camera to far in front of it.
    let cam = Camera {
        eye: Vec3::new(0.0, 1.0, 0.0),
        target: Vec3::new(0.0, 1.0, -1.0),
        up: Vec3::Y,
        fov_y: 60.0,
        near: 0.1,
    };
    let vp = cam.projection(W as f32 / H as f32) * cam.view();
    let world = [
        Vec3::new(-50.0, 0.0, 20.0),
        Vec3::new(50.0, 0.0, 20.0),
        Vec3::new(50.0, 0.0, -1000.0),
        Vec3::new(-50.0, 0.0, -1000.0),
    ];
    let clip: Vec<Vec4> = world.iter().map(|p| vp * p.extend(1.0)).collect();
    assert!(clip[0].w < 0.0, "the near vertices are behind the camera");
    let counts = count(clip, vec![[0, 1, 2], [0, 2, 3]], true);
    // Horizon at the screen's middle row; the far edge at z = −1000 is 1/1000 below it.
    for y in 0..H {
        for x in 0..W {
            let c = counts[(y * W + x) as usize];
            if y > H / 2 {
                assert_eq!(c, 1, "hole in the floor at ({x},{y})");
            } else if y < H / 2 {
                assert_eq!(c, 0, "sky covered at ({x},{y})");
            }
        }
    }
}

/// `simd::store_rgb8` (the shade loop's span store) writes lane i's (r, g, b) to pixel i,
/// bit for bit, for full spans and for the shorter spans at an image edge, and touches
/// nothing past the span.
#[test]
fn store_rgb8_writes_every_lane_and_nothing_more() {
    use specula::internals::simd::{F8, V3x8, store_rgb8};
    let lane = |k: f32| {
        F8::from(std::array::from_fn::<f32, 8, _>(|i| {
            k * 10.0 + i as f32 + 0.25
        }))
    };
    let c = V3x8::new(lane(1.0), lane(2.0), lane(3.0));
    for n in 0..=8 {
        let sentinel = [-7.0f32; 3];
        let mut buf = [sentinel; 10];
        store_rgb8(c, &mut buf[1..1 + n]);
        for (i, px) in buf.iter().enumerate() {
            let want = if (1..=n).contains(&i) {
                let l = (i - 1) as f32 + 0.25;
                [10.0 + l, 20.0 + l, 30.0 + l]
            } else {
                sentinel
            };
            assert_eq!(
                px.map(f32::to_bits),
                want.map(f32::to_bits),
                "n = {n}, pixel {i}"
            );
        }
    }
}
