//! Punctual-light attenuation: the distance falloff and the spot cone, shared by every
//! renderer so that the rasterizer, the path tracer and the GPU shader light a point the same
//! way. Each scalar function has its 8-lane twin (`*8`) below it.
//!
//! Takes: squared distances, ranges and cosines. Produces: dimensionless attenuation factors
//! that multiply a light's `radiance` (its colour × intensity).
//!
//! ```text
//! point:  E = I · point_falloff(d², range)
//!         point_falloff = 1 / max(d², 1e-4) · (saturate(1 − (d/range)⁴))²   (range > 0)
//!                       = 1 / max(d², 1e-4)                              (range = 0)
//! spot:   E = I · point_falloff(d², range) · spot_cone(cos θ, cos_inner, cos_outer)
//!         spot_cone = t²,  t = saturate((cos θ − cos_outer) / (cos_inner − cos_outer))
//! directional: E = I (no attenuation)
//! ```
//!
//! The range window is the one from Karis 2013 (UE4) and glTF's KHR_lights_punctual: it
//! reaches zero smoothly at `range` and leaves the inverse square almost untouched well inside
//! it. The 1e-4 floor on d² keeps a light that sits on a surface finite.

use crate::scene::{Light, LightKind};
use crate::simd::{F8, V3x8, select, splat};
use glam::Vec3;

/// Smallest squared distance used by the inverse square law.
pub const MIN_DIST2: f32 = 1e-4;

/// Inverse-square falloff with the optional smooth range window (`range` ≤ 0: no window).
#[inline]
pub fn point_falloff(d2: f32, range: f32) -> f32 {
    let inv = 1.0 / d2.max(MIN_DIST2);
    if range > 0.0 {
        let r = d2 / (range * range);
        let w = (1.0 - r * r).clamp(0.0, 1.0);
        inv * w * w
    } else {
        inv
    }
}

/// Smooth spot cone: 1 inside the inner half-angle, 0 outside the outer one, t² between.
/// `cos_theta` is the cosine between the spot's axis and the direction from the light to the
/// shaded point. A hard edge when inner = outer.
#[inline]
pub fn spot_cone(cos_theta: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let span = cos_inner - cos_outer;
    if span <= 1e-6 {
        return if cos_theta >= cos_outer { 1.0 } else { 0.0 };
    }
    let t = ((cos_theta - cos_outer) / span).clamp(0.0, 1.0);
    t * t
}

/// Light arriving at a point from one punctual light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incident {
    /// Unit direction from the point towards the light.
    pub l: Vec3,
    /// Distance to the light (infinite for a directional light).
    pub distance: f32,
    /// Irradiance on a surface facing the light: radiance × attenuation.
    pub irradiance: Vec3,
}

/// The light `light` delivers at world point `p`; `None` where it delivers nothing (outside
/// the cone or the range, or the light sits exactly at `p`).
/// Directional `direction` is the direction the light travels; spot `direction` is the axis
/// it points along.
pub fn incident(light: &Light, p: Vec3) -> Option<Incident> {
    let (l, distance, atten) = match light.kind {
        LightKind::Directional { direction } => {
            (-direction.normalize_or_zero(), f32::INFINITY, 1.0)
        }
        LightKind::Point { position, range } => {
            let to = position - p;
            let d2 = to.length_squared();
            (to.normalize_or_zero(), d2.sqrt(), point_falloff(d2, range))
        }
        LightKind::Spot {
            position,
            direction,
            range,
            cos_inner,
            cos_outer,
        } => {
            let to = position - p;
            let d2 = to.length_squared();
            let l = to.normalize_or_zero();
            let cone = spot_cone(
                (-l).dot(direction.normalize_or_zero()),
                cos_inner,
                cos_outer,
            );
            (l, d2.sqrt(), point_falloff(d2, range) * cone)
        }
    };
    if l == Vec3::ZERO || atten <= 0.0 || !atten.is_finite() {
        return None;
    }
    Some(Incident {
        l,
        distance,
        irradiance: light.radiance * atten,
    })
}

/// [`point_falloff`], 8 lanes.
#[inline(always)]
pub fn point_falloff8(d2: F8, range: f32) -> F8 {
    let inv = F8::ONE / d2.max(splat(MIN_DIST2));
    if range > 0.0 {
        let r = d2 * splat(1.0 / (range * range));
        let w = (F8::ONE - r * r).max(F8::ZERO).min(F8::ONE);
        inv * w * w
    } else {
        inv
    }
}

/// [`spot_cone`], 8 lanes.
#[inline(always)]
pub fn spot_cone8(cos_theta: F8, cos_inner: f32, cos_outer: f32) -> F8 {
    let span = cos_inner - cos_outer;
    if span <= 1e-6 {
        return select(cos_theta.simd_ge(splat(cos_outer)), F8::ONE, F8::ZERO);
    }
    let t = ((cos_theta - splat(cos_outer)) / splat(span))
        .max(F8::ZERO)
        .min(F8::ONE);
    t * t
}

/// [`incident`], 8 lanes: the unit direction towards the light and the attenuation that
/// multiplies `light.radiance` (0 where the light delivers nothing).
#[inline(always)]
pub fn incident8(light: &Light, p: V3x8) -> (V3x8, F8) {
    match light.kind {
        LightKind::Directional { direction } => {
            (V3x8::splat(-direction.normalize_or_zero()), F8::ONE)
        }
        LightKind::Point { position, range } => {
            let to = V3x8::splat(position) - p;
            let d2 = to.length_squared();
            // A light exactly at the point delivers nothing (no direction), as in `incident`.
            let atten = select(d2.simd_gt(F8::ZERO), point_falloff8(d2, range), F8::ZERO);
            (to.normalize_or_zero(), atten)
        }
        LightKind::Spot {
            position,
            direction,
            range,
            cos_inner,
            cos_outer,
        } => {
            let to = V3x8::splat(position) - p;
            let d2 = to.length_squared();
            let l = to.normalize_or_zero();
            let cos_theta = -l.dot(V3x8::splat(direction.normalize_or_zero()));
            let atten = point_falloff8(d2, range) * spot_cone8(cos_theta, cos_inner, cos_outer);
            (l, select(d2.simd_gt(F8::ZERO), atten, F8::ZERO))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn falloff_is_inverse_square_and_fades_to_zero_at_range() {
        assert!((point_falloff(4.0, 0.0) - 0.25).abs() < 1e-7);
        assert_eq!(point_falloff(0.0, 0.0), 1e4);
        assert_eq!(point_falloff(9.0, 3.0), 0.0);
        assert_eq!(point_falloff(16.0, 3.0), 0.0);
        // d = 1, range = 2: (1 − 1/16)² / 1
        assert!((point_falloff(1.0, 2.0) - (15.0f32 / 16.0).powi(2)).abs() < 1e-6);
    }

    #[test]
    fn cone_is_smooth_between_inner_and_outer() {
        let (ci, co) = (0.9f32, 0.8f32);
        assert_eq!(spot_cone(0.95, ci, co), 1.0);
        assert_eq!(spot_cone(0.7, ci, co), 0.0);
        assert!((spot_cone(0.85, ci, co) - 0.25).abs() < 1e-5);
        assert_eq!(spot_cone(0.8, 0.8, 0.8), 1.0);
        assert_eq!(spot_cone(0.79, 0.8, 0.8), 0.0);
    }
}
