//! Thin-walled specular transmission (glTF `KHR_materials_transmission`) and the
//! Beer-Lambert attenuation of `KHR_materials_volume`.
//!
//! Takes: a material's transmission weight t, its volume (thickness, attenuation colour and
//! distance), its dielectric Fresnel (the F0 / f90 of [`super::BrdfParams::with_specular`]
//! before the metal mix) and, per shading point, base colour, metallic and n·v. Produces:
//! the colour T by which the radiance arriving from straight behind the surface is
//! multiplied, and the scale (1 − t) of the Lambert lobe.
//!
//! The model (the extension text's `fresnel_mix(base = mix(diffuse, btdf, t), layer =
//! specular)`, with the BTDF thin-walled and specular):
//!
//! ```text
//! f_dielectric = (1 − t) · diffuse · (1 − F)  +  specular lobe       (reflection, as before)
//! T            = t · (1 − metallic) · base · A · (1 − F_d(n·v))      (straight through)
//! F_d(x)       = F0_d + (f90_d − F0_d)(1 − x)⁵,  F0_d = w · F0_ior,  f90_d = w · f90(F0_ior)
//! A            = attenuation_colour ^ (thickness / attenuation_distance)   (1 when thin)
//! ```
//!
//! Thin-walled means the two refractions (in and out) cancel: the ray leaves in the
//! direction it came, so T multiplies what the same camera ray finds past the surface —
//! in the rasterizer the blended layers behind it (`shade::blend`), in the path tracer the
//! continued ray. The lobe is a delta for every roughness (the extension's rough
//! transmission blurs what is behind; not done here, the same in both renderers so they
//! agree). Layers above the base (sheen, clear coat) scale T by what they let through, as
//! they scale everything below them.
//!
//! Energy: with a white base and t = 1 a dielectric reflects the specular lobe's albedo
//! E(n·v) and transmits 1 − F_d(n·v); tests/transmission.rs measures the sum (≤ 1 +
//! quadrature error for the exact geometry terms). With t < 1 the total is linear in t
//! between that and the base model.
//!
//! Measured alternatives: weighting T by 1 − E(n·v) (the lobe's directional albedo, a
//! table per roughness) would make the sum exactly 1; the extension text's 1 − F is used
//! because it needs no table in the WGSL shader and the sum is already bounded.

use super::{f90_of, schlick_w8};
use crate::scene::Material;
use crate::simd::{F8, V3x8};
use glam::Vec3;

/// Whether a material transmits.
#[inline]
pub fn has_transmission(m: &Material) -> bool {
    m.transmission > 0.0
}

/// The transmission weight clamped to [0, 1] (NaN: 0).
#[inline]
pub fn weight(m: &Material) -> f32 {
    if m.transmission > 0.0 {
        m.transmission.min(1.0)
    } else {
        0.0
    }
}

/// Beer-Lambert attenuation through the volume's thickness, per channel:
/// colour^(thickness / distance); 1 for a thin wall (thickness 0) or an infinite distance.
pub fn volume_attenuation(m: &Material) -> Vec3 {
    attenuation(m.attenuation_color, m.attenuation_distance, m.thickness)
}

/// [`volume_attenuation`] from its parts (the textured paths pass the thickness factor ×
/// thicknessTexture's G).
pub fn attenuation(c: Vec3, d: f32, thickness: f32) -> Vec3 {
    let thin = thickness.is_nan() || thickness <= 0.0;
    if thin || !d.is_finite() || d <= 0.0 {
        return Vec3::ONE;
    }
    let e = thickness / d;
    let f = |x: f32| x.clamp(0.0, 1.0).powf(e);
    Vec3::new(f(c.x), f(c.y), f(c.z))
}

/// t · A: the material's constant part of T (zero when it does not transmit).
pub fn tint(m: &Material) -> Vec3 {
    volume_attenuation(m) * weight(m)
}

/// The dielectric Fresnel of a material as (F0_d, f90_d): [`super::dielectric_f0`] and
/// Filament's f90 of it, both × the specular weight — the dielectric half of
/// [`super::BrdfParams::with_specular`].
pub fn dielectric_fresnel(m: &Material) -> (Vec3, f32) {
    let d = super::dielectric_f0(m);
    let w = m.specular.clamp(0.0, 1.0);
    (d * w, f90_of(d.x + d.y + d.z) * w)
}

/// T for one shading point: `tint` · base · (1 − metallic) · (1 − F_d(n·v)), `nv` the
/// shading n·v ([`super::shading_nv`]).
#[inline]
pub fn transmitted(tint: Vec3, base: Vec3, metallic: f32, f0: Vec3, f90: f32, nv: f32) -> Vec3 {
    let m = metallic.clamp(0.0, 1.0);
    let w = (1.0 - nv).clamp(0.0, 1.0).powi(5);
    let f = |f0: f32| 1.0 - (f90 - f0).mul_add(w, f0);
    let fr = Vec3::new(f(f0.x), f(f0.y), f(f0.z));
    (tint * base * fr * (1.0 - m)).max(Vec3::ZERO)
}

/// [`transmitted`], 8 lanes.
#[inline(always)]
pub fn transmitted8(tint: V3x8, base: V3x8, metallic: F8, f0: V3x8, f90: F8, nv: F8) -> V3x8 {
    let m = metallic.max(F8::ZERO).min(F8::ONE);
    let w = schlick_w8(nv);
    let f = |f0: F8| F8::ONE - (f90 - f0).mul_add(w, f0);
    let one_m = F8::ONE - m;
    let g = |t: F8, b: F8, f0: F8| (t * b * f(f0) * one_m).max(F8::ZERO);
    V3x8::new(
        g(tint.x, base.x, f0.x),
        g(tint.y, base.y, f0.y),
        g(tint.z, base.z, f0.z),
    )
}

/// The f64 oracle of [`transmitted`], from the formula in the module text.
pub fn transmitted_f64(
    tint: glam::DVec3,
    base: glam::DVec3,
    metallic: f64,
    f0: glam::DVec3,
    f90: f64,
    nv: f64,
) -> glam::DVec3 {
    let f = |f0: f64| 1.0 - (f0 + (f90 - f0) * (1.0 - nv).powi(5));
    let fr = glam::DVec3::new(f(f0.x), f(f0.y), f(f0.z));
    tint * base * fr * (1.0 - metallic.clamp(0.0, 1.0))
}
