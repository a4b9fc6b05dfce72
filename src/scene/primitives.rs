//! Built-in primitives: UV sphere and plane, with exact normals.

use super::Mesh;
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// A UV sphere of `segments` around the Y axis and `rings` from pole to pole, with
/// `2·segments·(rings−1)` triangles in all (64×32: 3968). Texture coordinates: u runs once
/// around (0 at +X, growing counter-clockwise seen from above, so the image reads upright
/// and unmirrored from outside), v from 0 at the north pole to 1 at the south pole. For
/// that the seam column is doubled (u = 0 and u = 1) and each pole is one vertex per
/// segment (at the segment's middle u); the copies share their position and normal bit
/// for bit, so the surface stays closed and watertight for the rasterizer.
pub fn uv_sphere(radius: f32, segments: u32, rings: u32) -> Mesh {
    let cols = segments + 1;
    // Sized up front: growing the four vectors by doubling was ~60% of the built-in
    // `spheres` scene's load (realloc + memcpy, callgrind).
    let nv = (2 * segments + (rings - 1) * cols) as usize;
    let mut positions = Vec::with_capacity(nv);
    let mut normals = Vec::with_capacity(nv);
    let mut uvs = Vec::with_capacity(nv);
    for s in 0..segments {
        positions.push(Vec3::Y * radius);
        normals.push(Vec3::Y);
        uvs.push(Vec2::new((s as f32 + 0.5) / segments as f32, 0.0));
    }
    for r in 1..rings {
        let theta = PI * r as f32 / rings as f32;
        let (st, ct) = theta.sin_cos();
        for s in 0..cols {
            // The seam column repeats column 0's angle exactly.
            let phi = 2.0 * PI * (s % segments) as f32 / segments as f32;
            let (sp, cp) = phi.sin_cos();
            let n = Vec3::new(st * cp, ct, -st * sp);
            positions.push(n * radius);
            normals.push(n);
            uvs.push(Vec2::new(
                s as f32 / segments as f32,
                r as f32 / rings as f32,
            ));
        }
    }
    let bottom = positions.len() as u32;
    for s in 0..segments {
        positions.push(-Vec3::Y * radius);
        normals.push(-Vec3::Y);
        uvs.push(Vec2::new((s as f32 + 0.5) / segments as f32, 1.0));
    }
    let ring = |r: u32, s: u32| segments + (r - 1) * cols + s;
    let mut indices = Vec::with_capacity((2 * segments * (rings - 1)) as usize);
    for s in 0..segments {
        indices.push([s, ring(1, s), ring(1, s + 1)]);
    }
    for r in 1..rings - 1 {
        for s in 0..segments {
            let (a, b, c, d) = (
                ring(r, s),
                ring(r + 1, s),
                ring(r + 1, s + 1),
                ring(r, s + 1),
            );
            indices.push([a, b, c]);
            indices.push([a, c, d]);
        }
    }
    for s in 0..segments {
        indices.push([ring(rings - 1, s), bottom + s, ring(rings - 1, s + 1)]);
    }
    Mesh {
        name: "sphere".into(),
        positions,
        normals,
        indices,
        uvs,
        ..Default::default()
    }
}

/// A plane in XZ facing +Y, centred on the origin, `sx` by `sz`. Texture coordinates run
/// from (0, 0) at the (−x, −z) corner to (1, 1) at (+x, +z): seen from above with −z up,
/// the image appears upright.
pub fn plane(sx: f32, sz: f32) -> Mesh {
    let (hx, hz) = (sx * 0.5, sz * 0.5);
    let positions = vec![
        Vec3::new(-hx, 0.0, -hz),
        Vec3::new(-hx, 0.0, hz),
        Vec3::new(hx, 0.0, hz),
        Vec3::new(hx, 0.0, -hz),
    ];
    Mesh {
        name: "plane".into(),
        positions,
        normals: vec![Vec3::Y; 4],
        indices: vec![[0, 1, 2], [0, 2, 3]],
        uvs: vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
        ],
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_faces_point_outward_ccw() {
        let m = uv_sphere(1.0, 8, 4);
        assert_eq!(m.indices.len(), 2 * 8 * 3);
        for t in &m.indices {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let n = (b - a).cross(c - a);
            assert!(n.dot(a + b + c) > 0.0, "triangle {t:?} winds inward");
        }
    }

    #[test]
    fn sphere_uvs_cover_the_unit_square_and_copies_share_positions() {
        let m = uv_sphere(2.0, 8, 4);
        assert_eq!(m.uvs.len(), m.positions.len());
        assert!(
            m.uvs
                .iter()
                .all(|uv| (0.0..=1.0).contains(&uv.x) && (0.0..=1.0).contains(&uv.y))
        );
        // Every triangle spans less than half the u range (no triangle wraps the seam).
        for t in &m.indices {
            let u = t.map(|i| m.uvs[i as usize].x);
            let span =
                u.iter().cloned().fold(0.0f32, f32::max) - u.iter().cloned().fold(1.0f32, f32::min);
            assert!(span <= 1.0 / 8.0 + 1e-6, "triangle {t:?} spans u {span}");
        }
        // Seam copies: u = 0 and u = 1 at the same position, bit for bit.
        let seam: Vec<_> = (0..m.positions.len())
            .filter(|&i| m.uvs[i].x == 1.0)
            .collect();
        assert_eq!(seam.len(), 3);
        for i in seam {
            let twin = (0..m.positions.len())
                .find(|&j| m.uvs[j].x == 0.0 && m.uvs[j].y == m.uvs[i].y)
                .unwrap();
            assert_eq!(m.positions[i], m.positions[twin]);
            assert_eq!(m.normals[i], m.normals[twin]);
        }
    }

    #[test]
    fn plane_faces_up() {
        let m = plane(2.0, 2.0);
        for t in &m.indices {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            assert!((b - a).cross(c - a).y > 0.0);
        }
    }
}
