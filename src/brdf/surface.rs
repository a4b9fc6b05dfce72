//! Tangent-space normal mapping, shared by the rasterizer's shader and the path tracer.
//!
//! Takes: the interpolated unit normal, tangent and bitangent sign of a surface point and
//! the decoded, scaled map normal. Produces: the shading normal. The 8-lane function sits
//! above its scalar twin; the two are written from the same formula so their lanes agree
//! (tests/textures.rs checks them against each other).

use crate::simd::{F8, V3x8, splat};
use glam::Vec3;

/// Tangent-space normal mapping (scalar twin: [`normal_map`]): with unit normal `n`,
/// interpolated tangent `t` (any length), bitangent sign `sign` (±1) and the decoded,
/// scaled map normal `tn`: T = normalize(t − n (n·t)), B = sign · n × T,
/// result = normalize(tn.x T + tn.y B + tn.z n). Where t has no component off n (no
/// tangent frame) the result is `n`.
#[inline(always)]
pub fn normal_map8(n: V3x8, t: V3x8, sign: F8, tn: V3x8) -> V3x8 {
    let t = t - n * n.dot(t);
    let ok = t.length_squared().simd_gt(splat(1e-12));
    let t = t.normalize_or_zero();
    let b = n.cross(t) * sign;
    let mapped = (t * tn.x + b * tn.y + n * tn.z).normalize_or_zero();
    // A map normal that cancels to zero keeps the mesh normal too.
    let ok = ok & mapped.length_squared().simd_gt(F8::ZERO);
    V3x8::select(ok, mapped, n)
}

/// Scalar twin of [`normal_map8`].
pub fn normal_map(n: Vec3, t: Vec3, sign: f32, tn: Vec3) -> Vec3 {
    let t = t - n * n.dot(t);
    if t.length_squared() <= 1e-12 {
        return n;
    }
    let t = t.normalize();
    let b = n.cross(t) * sign;
    let mapped = (t * tn.x + b * tn.y + n * tn.z).normalize_or_zero();
    if mapped == Vec3::ZERO { n } else { mapped }
}
