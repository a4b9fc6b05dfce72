//! Clipping in homogeneous clip space: the near plane, and a guard band for x/y.
//!
//! Takes: a triangle's three clip-space vertices. Produces: either the triangle as it is
//! (the common case: all vertices in front of the near plane and inside the guard band), a
//! convex polygon of up to 9 vertices cut by the planes it crosses, or nothing.
//!
//! Why a guard band: clipping against the viewport edges would add vertices to every
//! triangle that touches the border; instead triangles are clipped only where their screen
//! coordinates would leave the range the fixed-point setup can represent
//! (|x|, |y| ≤ [`GUARD_PX`] pixels from the origin). Beyond it the triangle is cut, so
//! setup never overflows, whatever the input.
//!
//! Projection: reversed Z with an infinite far plane (see `Camera::projection`): clip
//! z = near and w = distance, so "in front of the near plane" is `w − z ≥ 0`.
//!
//! Shared edges stay watertight: the intersection of an edge with a plane is always
//! computed from the inside vertex towards the outside one, so two triangles sharing a cut
//! edge produce bit-identical new vertices.

use glam::{DVec4, Vec4};

/// Screen coordinates are kept within ±GUARD_PX pixels of the origin: 2^15, so that with
/// 8 sub-pixel bits a coordinate fits in 24 bits and an edge function in 50 bits of i64.
pub const GUARD_PX: f32 = 32768.0;

/// A clip plane: `dot(plane, v) ≥ 0` is inside.
pub type Plane = Vec4;

/// Planes for a viewport of `w × h` pixels: near, then guard band ±x, ±y expressed in clip
/// space (x_ndc ≤ gx ⇔ gx·w − x ≥ 0).
pub fn planes(w: u32, h: u32) -> [Plane; 5] {
    // Screen x = (x_ndc + 1) · W/2 must stay in [−G, G]: x_ndc ∈ [−1 − 2G/W ... ] — use the
    // tighter symmetric bound |x_ndc| ≤ 2G/W − 1 so both signs stay inside ±G.
    let gx = 2.0 * GUARD_PX / w as f32 - 1.0;
    let gy = 2.0 * GUARD_PX / h as f32 - 1.0;
    [
        Vec4::new(0.0, 0.0, -1.0, 1.0), // near: w − z ≥ 0
        Vec4::new(-1.0, 0.0, 0.0, gx),
        Vec4::new(1.0, 0.0, 0.0, gx),
        Vec4::new(0.0, -1.0, 0.0, gy),
        Vec4::new(0.0, 1.0, 0.0, gy),
    ]
}

/// Bit i set: the vertex is outside plane i.
#[inline]
pub fn outcode(v: Vec4, planes: &[Plane; 5]) -> u32 {
    let mut c = 0;
    for (i, p) in planes.iter().enumerate() {
        // NaN compares false: a NaN vertex is "outside" every plane and is rejected.
        let inside = p.dot(v) >= 0.0;
        if !inside {
            c |= 1 << i;
        }
    }
    c
}

/// Outcode against the real view frustum (not the guard band): used to drop triangles
/// entirely off screen before any setup.
#[inline]
pub fn frustum_outcode(v: Vec4) -> u32 {
    ((v.x > v.w) as u32)
        | ((v.x < -v.w) as u32) << 1
        | ((v.y > v.w) as u32) << 2
        | ((v.y < -v.w) as u32) << 3
        | ((v.z > v.w) as u32) << 4
}

/// Mask naming all five planes.
pub const ALL_PLANES: u32 = 0b11111;

/// Maximum vertices after clipping a triangle by 5 planes.
pub const MAX_POLY: usize = 8;

/// Clip a triangle against the planes named in `mask`. Returns the polygon's vertex count
/// (0 when nothing is left); the vertices are written to `out`.
pub fn clip_triangle(
    tri: [Vec4; 3],
    mask: u32,
    planes: &[Plane; 5],
    out: &mut [Vec4; MAX_POLY + 1],
) -> usize {
    // In f64, and each new vertex put exactly on its plane: with f32 and coordinates of
    // 10⁴–10⁵ against a near plane of 10⁻³ (the `stress` scene), the interpolated w missed
    // the plane by more than the near distance itself and setup saw w ≈ 0.
    let mut a = [DVec4::ZERO; MAX_POLY + 1];
    for (d, v) in a.iter_mut().zip(tri) {
        *d = v.as_dvec4();
    }
    let mut n = 3;
    let mut b = [DVec4::ZERO; MAX_POLY + 1];
    for (i, p) in planes.iter().enumerate() {
        if mask & (1 << i) == 0 {
            continue;
        }
        let p = p.as_dvec4();
        let mut m = 0;
        for k in 0..n {
            let cur = a[k];
            let nxt = a[(k + 1) % n];
            let dc = p.dot(cur);
            let dn = p.dot(nxt);
            let cin = dc >= 0.0;
            let nin = dn >= 0.0;
            if cin && m < MAX_POLY + 1 {
                b[m] = cur;
                m += 1;
            }
            if cin != nin && m < MAX_POLY + 1 {
                // Always interpolate from the inside vertex to the outside one.
                let (vi, di, vo, d_o) = if cin {
                    (cur, dc, nxt, dn)
                } else {
                    (nxt, dn, cur, dc)
                };
                let t = di / (di - d_o);
                b[m] = on_plane(vi + (vo - vi) * t, i, p);
                m += 1;
            }
        }
        n = m;
        std::mem::swap(&mut a, &mut b);
        if n < 3 {
            return 0;
        }
    }
    for (o, v) in out.iter_mut().zip(&a[..n]) {
        *o = v.as_vec4();
    }
    n
}

/// Move a vertex computed on plane `i` exactly onto it (it is off by rounding only): the
/// near plane fixes w = z, the guard planes x or y = ±g·w.
fn on_plane(mut v: DVec4, i: usize, p: DVec4) -> DVec4 {
    match i {
        0 => v.w = v.z,
        1 | 2 => v.x = -p.x * p.w * v.w,
        _ => v.y = -p.y * p.w * v.w,
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_plane_cut_keeps_front_part() {
        let pl = planes(100, 100);
        // One vertex behind the camera (w < 0).
        let tri = [
            Vec4::new(0.0, 0.0, 0.1, 1.0),
            Vec4::new(0.5, 0.0, 0.1, 1.0),
            Vec4::new(0.0, 0.0, 0.1, -1.0),
        ];
        let code = tri.iter().fold(0, |c, v| c | outcode(*v, &pl));
        let mut out = [Vec4::ZERO; MAX_POLY + 1];
        let n = clip_triangle(tri, code, &pl, &mut out);
        assert_eq!(n, 4);
        for v in &out[..n] {
            assert!(v.w - v.z >= -1e-6);
        }
    }

    #[test]
    fn huge_coordinates_against_a_tiny_near_plane_stay_on_it() {
        // From the `stress` scene (near 0.001, a 10⁵ floor): in f32 the cut gave w ≈ 1e-5
        // and 0, and setup overflowed.
        let pl = planes(96, 54);
        let tri = [
            Vec4::new(-23599.676, -3899.1042, 0.001, 49786.62),
            Vec4::new(-23599.676, 3898.6028, 0.001, -49780.652),
            Vec4::new(23599.676, 3898.6028, 0.001, -49780.652),
        ];
        let mut out = [Vec4::ZERO; MAX_POLY + 1];
        let n = clip_triangle(tri, ALL_PLANES, &pl, &mut out);
        assert!(n >= 3);
        for v in &out[..n] {
            assert!(
                v.w >= 0.001 * (1.0 - 1e-6),
                "{v:?} is in front of the near plane"
            );
            assert!(
                (v.x / v.w).abs() <= 2.0 * GUARD_PX / 96.0 * 1.000_001,
                "{v:?} left the guard band"
            );
        }
    }

    #[test]
    fn shared_edge_cut_is_bit_identical() {
        let pl = planes(100, 100);
        let a = Vec4::new(0.3, 0.1, 0.1, 2.0);
        let b = Vec4::new(-0.7, 0.4, 0.1, -3.0);
        let c1 = Vec4::new(0.9, -0.5, 0.1, 1.5);
        let c2 = Vec4::new(-0.2, -0.9, 0.1, 1.0);
        let mut o1 = [Vec4::ZERO; MAX_POLY + 1];
        let mut o2 = [Vec4::ZERO; MAX_POLY + 1];
        let n1 = clip_triangle([a, b, c1], 1, &pl, &mut o1);
        let n2 = clip_triangle([b, a, c2], 1, &pl, &mut o2);
        let cut1: Vec<_> = o1[..n1].iter().filter(|v| **v != a && **v != c1).collect();
        let cut2: Vec<_> = o2[..n2].iter().filter(|v| **v != a && **v != c2).collect();
        assert!(
            cut1.iter().any(|v| cut2.contains(v)),
            "{cut1:?} vs {cut2:?}"
        );
    }
}
