//! Punctual lights: where light comes from and how strong it is at a shaded point.
//!
//! Takes: a [`Light`] and surface positions. Produces: the unit direction towards the light
//! `l` and the irradiance scale `E` (radiance × falloff) so that the reflected radiance is
//! `f(l, v)·(n·l)·E`. The same formulas, scalar and 8-lane, are used by the rasterizer and
//! the path tracer:
//!
//! ```text
//! directional:  l = −direction,  E = radiance
//! point:        E = radiance · window(d, range) / max(d², 1e-4)
//!               window = (saturate(1 − (d/range)⁴))²   (1 when range = 0: no limit)
//! spot:         point × cone²,  cone = saturate((cos θ − cos_outer) / (cos_inner − cos_outer))
//! ```
//! (the range window and the squared cone are Filament's and UE4's smooth falloffs).

use crate::scene::{Light, LightKind};
use crate::simd::{F8, V3x8, splat};
use glam::Vec3;

/// d² is clamped to this from below: a point light inside a surface gives a large but
/// finite irradiance (1e4 × intensity), never Inf.
pub const MIN_D2: f32 = 1e-4;

/// The smooth range window, as a function of d² (1 when `range` ≤ 0).
#[inline]
pub fn range_window(d2: f32, range: f32) -> f32 {
    if range <= 0.0 {
        return 1.0;
    }
    let r = d2 / (range * range);
    let x = (1.0 - r * r).clamp(0.0, 1.0);
    x * x
}

/// Inverse-square falloff with the range window.
#[inline]
pub fn point_falloff(d2: f32, range: f32) -> f32 {
    range_window(d2, range) / d2.max(MIN_D2)
}

/// The spot cone's smooth edge: 1 inside the inner cone, 0 outside the outer one.
#[inline]
pub fn spot_cone(cos_theta: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let t = ((cos_theta - cos_outer) / (cos_inner - cos_outer).max(1e-4)).clamp(0.0, 1.0);
    t * t
}

/// Direction towards the light and irradiance scale at point `p`.
pub fn incident(light: &Light, p: Vec3) -> (Vec3, Vec3) {
    match light.kind {
        LightKind::Directional { direction } => (-direction, light.radiance),
        LightKind::Point { position, range } => {
            let d = position - p;
            let d2 = d.length_squared();
            (
                d.normalize_or_zero(),
                light.radiance * point_falloff(d2, range),
            )
        }
        LightKind::Spot {
            position,
            direction,
            range,
            cos_inner,
            cos_outer,
        } => {
            let d = position - p;
            let d2 = d.length_squared();
            let l = d.normalize_or_zero();
            let cone = spot_cone((-l).dot(direction), cos_inner, cos_outer);
            (l, light.radiance * (point_falloff(d2, range) * cone))
        }
    }
}

/// [`range_window`], 8 lanes.
#[inline(always)]
pub fn range_window8(d2: F8, range: f32) -> F8 {
    if range <= 0.0 {
        return F8::ONE;
    }
    let r = d2 * splat(1.0 / (range * range));
    let x = (F8::ONE - r * r).max(F8::ZERO).min(F8::ONE);
    x * x
}

/// [`point_falloff`], 8 lanes.
#[inline(always)]
pub fn point_falloff8(d2: F8, range: f32) -> F8 {
    range_window8(d2, range) / d2.max(splat(MIN_D2))
}

/// [`spot_cone`], 8 lanes.
#[inline(always)]
pub fn spot_cone8(cos_theta: F8, cos_inner: f32, cos_outer: f32) -> F8 {
    let inv = 1.0 / (cos_inner - cos_outer).max(1e-4);
    let t = ((cos_theta - splat(cos_outer)) * splat(inv))
        .max(F8::ZERO)
        .min(F8::ONE);
    t * t
}

/// [`incident`], 8 lanes: direction towards the light and the scalar falloff that
/// multiplies `light.radiance`.
#[inline(always)]
pub fn incident8(light: &Light, p: V3x8) -> (V3x8, F8) {
    match light.kind {
        LightKind::Directional { direction } => (V3x8::splat(-direction), F8::ONE),
        LightKind::Point { position, range } => {
            let d = V3x8::splat(position) - p;
            let d2 = d.length_squared();
            (d.normalize_or_zero(), point_falloff8(d2, range))
        }
        LightKind::Spot {
            position,
            direction,
            range,
            cos_inner,
            cos_outer,
        } => {
            let d = V3x8::splat(position) - p;
            let d2 = d.length_squared();
            let l = d.normalize_or_zero();
            let cos_theta = -l.dot(V3x8::splat(direction));
            (
                l,
                point_falloff8(d2, range) * spot_cone8(cos_theta, cos_inner, cos_outer),
            )
        }
    }
}
