//! Built-in primitives: UV sphere and plane, with exact normals.

use super::Mesh;
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// A UV sphere of `segments` around the Y axis and `rings` from pole to pole. The poles are
/// single vertices (fans), so the mesh is closed and watertight, with
/// `2·segments·(rings−1)` triangles in all (64×32: 3968).
pub fn uv_sphere(radius: f32, segments: u32, rings: u32) -> Mesh {
    let mut positions = vec![Vec3::Y * radius];
    let mut normals = vec![Vec3::Y];
    for r in 1..rings {
        let theta = PI * r as f32 / rings as f32;
        let (st, ct) = theta.sin_cos();
        for s in 0..segments {
            let phi = 2.0 * PI * s as f32 / segments as f32;
            let (sp, cp) = phi.sin_cos();
            let n = Vec3::new(st * cp, ct, -st * sp);
            positions.push(n * radius);
            normals.push(n);
        }
    }
    positions.push(-Vec3::Y * radius);
    normals.push(-Vec3::Y);
    let bottom = positions.len() as u32 - 1;
    let ring = |r: u32, s: u32| 1 + (r - 1) * segments + s % segments;
    let mut indices = Vec::new();
    for s in 0..segments {
        indices.push([0, ring(1, s), ring(1, s + 1)]);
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
        indices.push([ring(rings - 1, s), bottom, ring(rings - 1, s + 1)]);
    }
    Mesh {
        name: "sphere".into(),
        positions,
        normals,
        indices,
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
    fn plane_faces_up() {
        let m = plane(2.0, 2.0);
        for t in &m.indices {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            assert!((b - a).cross(c - a).y > 0.0);
        }
    }
}
