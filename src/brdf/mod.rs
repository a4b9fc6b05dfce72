//! The BRDF: one definition for the rasterizer, the path tracer and the WGSL shader.
//!
//! Takes: a surface's material (base colour, metallic, perceptual roughness, reflectance) and
//! the unit vectors n, v, l. Produces: the reflectance f(l, v) as linear RGB.
//!
//! ```text
//! f = c_diff/π · (1 − F)  +  D · F · Vis          (Vis = G / (4 (n·l)(n·v)))
//! D   = α² / (π ((n·h)² (α² − 1) + 1)²)            α = r², r = max(roughness, 0.045)
//! F   = F0 + (f90 − F0) (1 − l·h)⁵                 F0 = mix(0.16·reflectance², base, metallic)
//!                                                  f90 = saturate(16.5 · (F0.r + F0.g + F0.b))
//! G1  = n·x / ((n·x)(1 − k) + k)                   k = (r+1)²/8 punctual, α/2 image light
//! c_diff = base · (1 − metallic)
//! ```
//!
//! f90 is Filament's: 1 for every grey F0 ≥ 0.0203 (reflectance ≥ 0.36: all real materials; there this is exactly the
//! seed's Schlick, F0 + (1 − F0)(1 − l·h)⁵), and 0 at F0 = 0, so that `reflectance = 0`
//! really is the pure Lambert surface DESIGN.md promises (with f90 = 1 a "zero" F0 still
//! reflects (1 − l·h)⁵ at grazing angles and the white furnace is not 1).
//!
//! The split between diffuse and specular: the diffuse lobe is weighted by (1 − F) per
//! channel, with F evaluated at the half vector of the same (l, v) pair, so a white
//! dielectric never reflects more than it receives. n·v is taken as max(|n·v|, 1e-4)
//! (interpolated normals can face away at silhouettes); the 4(n·l)(n·v) denominator is folded
//! into `Vis`, so there is no 0/0 at grazing angles; h = normalize(l + v) is zero when
//! l = −v (no NaN; n·l ≤ 0 there, so it contributes nothing).
//!
//! This module is the shared physics below every renderer: the BRDF terms here, the punctual
//! lights' attenuation in [`lights`], the samplers with their densities in [`sampling`] and
//! tangent-space normal mapping in [`surface`]. The rasterizer's shader, the image-light
//! preparation, the path tracer and the GPU packing import it; it imports only `scene` (for
//! [`BrdfParams::from_material`]) and `simd`.
//!
//! Three versions of every term live side by side: scalar f32 (`ggx_d`), 8 lanes
//! (`ggx_d8`), and the f64 test oracle in [`oracle`], written from the textbook form
//! (unfolded G and denominator) so that it is an independent check, not a copy.

pub mod lights;
pub mod sampling;
pub mod surface;

use crate::scene::Material;
use crate::simd::{F8, V3x8, pow5_8, select, splat};
use glam::Vec3;
use std::f32::consts::PI;

/// Perceptual roughness is clamped to this from below: GGX with α → 0 is a delta lobe that
/// f32 cannot represent (D overflows; the seed's traps from three.js and Filament).
pub const MIN_ROUGHNESS: f32 = 0.045;
/// n·v is clamped to this from below (Filament uses 1e-5 with abs; we keep 1e-4).
pub const MIN_NV: f32 = 1e-4;

/// Which Schlick-GGX `k` remap to use: punctual lights (the seed's choice) or image light
/// (Karis 2013).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KMode {
    Punctual,
    Ibl,
}

/// Grazing reflectance from the sum of F0's channels (Filament's `saturate(50·0.33·ΣF0)`).
#[inline]
pub fn f90_of(f0_sum: f32) -> f32 {
    (16.5 * f0_sum).clamp(0.0, 1.0)
}

/// Perceptual roughness after the clamp.
#[inline]
pub fn clamp_roughness(r: f32) -> f32 {
    if r.is_nan() {
        1.0
    } else {
        r.clamp(MIN_ROUGHNESS, 1.0)
    }
}

/// Smith Schlick-GGX `k` for a clamped perceptual roughness.
#[inline]
pub fn smith_k(roughness: f32, mode: KMode) -> f32 {
    match mode {
        KMode::Punctual => (roughness + 1.0) * (roughness + 1.0) / 8.0,
        // k = α/2 with α = roughness² (Karis 2013), i.e. roughness²/2.
        KMode::Ibl => roughness * roughness / 2.0,
    }
}

/// Material constants the shader needs, derived once per material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrdfParams {
    /// Specular reflectance at normal incidence.
    pub f0: Vec3,
    /// Specular reflectance at grazing incidence (1 unless F0 ≈ 0).
    pub f90: f32,
    /// Lambert albedo, base · (1 − metallic).
    pub diffuse: Vec3,
    /// Clamped perceptual roughness.
    pub roughness: f32,
    /// α = roughness².
    pub alpha: f32,
}

impl BrdfParams {
    pub fn new(base_color: Vec3, metallic: f32, roughness: f32, reflectance: f32) -> Self {
        let metallic = metallic.clamp(0.0, 1.0);
        let r = clamp_roughness(roughness);
        let dielectric_f0 = Vec3::splat(0.16 * reflectance * reflectance);
        let f0 = dielectric_f0.lerp(base_color, metallic);
        Self {
            f0,
            f90: f90_of(f0.x + f0.y + f0.z),
            diffuse: base_color * (1.0 - metallic),
            roughness: r,
            alpha: r * r,
        }
    }

    /// The constants of a scene material (its authored factors; textures multiply them per
    /// pixel in the shaders).
    pub fn from_material(m: &Material) -> Self {
        Self::new(m.base_color, m.metallic, m.roughness, m.reflectance)
    }
}

// ---------------------------------------------------------------------------------------
// scalar f32

/// GGX / Trowbridge-Reitz normal distribution, D = α² / (π ((n·h)²(α² − 1) + 1)²).
///
/// Written as α² / (π (cos²·α² + sin²)²) with sin² = 1 − (n·h)² = (1 − n·h)(1 + n·h): the
/// textbook form cancels catastrophically in f32 near the peak when α² ≈ 4·10⁻⁶ (the
/// smallest roughness); this form does not (the f32 error at the peak drops from 0.6% to
/// f32 rounding).
#[inline]
pub fn ggx_d(nh: f32, alpha: f32) -> f32 {
    ggx_d_cs(nh * nh, (1.0 - nh) * (1.0 + nh), alpha)
}

/// [`ggx_d`] from cos²θh and sin²θh given separately; the shader passes sin²θh = |n × h|²,
/// which stays accurate when h ≈ n.
#[inline]
pub fn ggx_d_cs(cos2: f32, sin2: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let d = cos2.mul_add(a2, sin2);
    a2 / (PI * d * d)
}

/// Smith Schlick-GGX visibility, G / (4 (n·l)(n·v)) with the n·x factors cancelled.
#[inline]
pub fn smith_vis(nv: f32, nl: f32, k: f32) -> f32 {
    0.25 / ((nl * (1.0 - k) + k) * (nv * (1.0 - k) + k))
}

/// Schlick's Fresnel, one channel: F0 + (f90 − F0)(1 − l·h)⁵.
#[inline]
pub fn schlick_f(f0: f32, f90: f32, lh: f32) -> f32 {
    let w = (1.0 - lh).clamp(0.0, 1.0).powi(5);
    f0 + (f90 - f0) * w
}

/// Clamped n·v as the shader uses it.
#[inline]
pub fn shading_nv(nv: f32) -> f32 {
    nv.abs().max(MIN_NV)
}

/// The BRDF times n·l (the integrand of the reflectance equation per unit incident
/// radiance), f32 RGB. Zero where n·l ≤ 0.
pub fn eval_cos(p: &BrdfParams, n: Vec3, v: Vec3, l: Vec3, mode: KMode) -> Vec3 {
    let nl = n.dot(l);
    if nl.is_nan() || nl <= 0.0 {
        return Vec3::ZERO;
    }
    let nl = nl.min(1.0);
    let nv = shading_nv(n.dot(v));
    let h = (l + v).normalize_or_zero();
    let nh = n.dot(h).clamp(0.0, 1.0);
    let lh = l.dot(h).clamp(0.0, 1.0);
    // sin²θh from |n × h|²; h = 0 (l = −v) counts as perpendicular to n, as in the oracle.
    let sin2 = if h == Vec3::ZERO {
        1.0
    } else {
        n.cross(h).length_squared().min(1.0)
    };
    let d = ggx_d_cs(nh * nh, sin2, p.alpha);
    let vis = smith_vis(nv, nl, smith_k(p.roughness, mode));
    let f = Vec3::new(
        schlick_f(p.f0.x, p.f90, lh),
        schlick_f(p.f0.y, p.f90, lh),
        schlick_f(p.f0.z, p.f90, lh),
    );
    let spec = f * (d * vis);
    let diff = p.diffuse * (Vec3::ONE - f) / PI;
    (spec + diff) * nl
}

// ---------------------------------------------------------------------------------------
// 8 lanes

/// [`ggx_d`], 8 lanes.
#[inline(always)]
pub fn ggx_d8(nh: F8, alpha: F8) -> F8 {
    ggx_d_cs8(nh * nh, (F8::ONE - nh) * (F8::ONE + nh), alpha)
}

/// [`ggx_d_cs`], 8 lanes.
#[inline(always)]
pub fn ggx_d_cs8(cos2: F8, sin2: F8, alpha: F8) -> F8 {
    let a2 = alpha * alpha;
    let d = cos2.mul_add(a2, sin2);
    a2 / (splat(PI) * d * d)
}

/// [`smith_vis`], 8 lanes.
#[inline(always)]
pub fn smith_vis8(nv: F8, nl: F8, k: F8) -> F8 {
    let omk = F8::ONE - k;
    splat(0.25) / (nl.mul_add(omk, k) * nv.mul_add(omk, k))
}

/// Schlick weight (1 − l·h)⁵, 8 lanes; F = F0 + (1 − F0)·w per channel.
#[inline(always)]
pub fn schlick_w8(lh: F8) -> F8 {
    pow5_8((F8::ONE - lh).max(F8::ZERO).min(F8::ONE))
}

/// [`schlick_f`], 8 lanes.
#[inline(always)]
pub fn schlick_f8(f0: F8, f90: F8, lh: F8) -> F8 {
    (f90 - f0).mul_add(schlick_w8(lh), f0)
}

/// [`shading_nv`], 8 lanes.
#[inline(always)]
pub fn shading_nv8(nv: F8) -> F8 {
    nv.abs().max(splat(MIN_NV))
}

/// Per-lane material parameters (gathered per pixel from each pixel's triangle).
#[derive(Clone, Copy, Debug)]
pub struct BrdfParams8 {
    pub f0: V3x8,
    pub f90: F8,
    pub diffuse: V3x8,
    pub roughness: F8,
    pub alpha: F8,
}

impl BrdfParams8 {
    /// The same material in all lanes.
    pub fn splat(p: &BrdfParams) -> Self {
        Self {
            f0: V3x8::splat(p.f0),
            f90: splat(p.f90),
            diffuse: V3x8::splat(p.diffuse),
            roughness: splat(p.roughness),
            alpha: splat(p.alpha),
        }
    }
    /// 8-lane twin of [`BrdfParams::new`] (per-pixel material values, e.g. from textures);
    /// lane for lane the same operations, so the same bits.
    #[inline(always)]
    pub fn new8(base: V3x8, metallic: F8, roughness: F8, reflectance: F8) -> Self {
        let m = metallic.max(F8::ZERO).min(F8::ONE);
        let r = select(roughness.is_nan(), F8::ONE, roughness)
            .max(splat(MIN_ROUGHNESS))
            .min(F8::ONE);
        let d = splat(0.16) * reflectance * reflectance;
        let one_m = F8::ONE - m;
        let f0 = V3x8::new(
            d * one_m + base.x * m,
            d * one_m + base.y * m,
            d * one_m + base.z * m,
        );
        Self {
            f0,
            f90: (splat(16.5) * (f0.x + f0.y + f0.z))
                .max(F8::ZERO)
                .min(F8::ONE),
            diffuse: V3x8::new(base.x * one_m, base.y * one_m, base.z * one_m),
            roughness: r,
            alpha: r * r,
        }
    }
    /// One material per lane.
    pub fn from_lanes(p: &[BrdfParams; 8]) -> Self {
        Self {
            f0: V3x8::from_lanes(p.map(|m| m.f0)),
            f90: F8::from(p.map(|m| m.f90)),
            diffuse: V3x8::from_lanes(p.map(|m| m.diffuse)),
            roughness: F8::from(p.map(|m| m.roughness)),
            alpha: F8::from(p.map(|m| m.alpha)),
        }
    }
}

/// Terms of the BRDF that depend only on n and v, computed once per pixel and reused for
/// every light.
#[derive(Clone, Copy, Debug)]
pub struct Surface8 {
    pub n: V3x8,
    pub v: V3x8,
    pub nv: F8,
    /// Smith k for punctual lights.
    pub k: F8,
}

impl Surface8 {
    #[inline(always)]
    pub fn new(n: V3x8, v: V3x8, p: &BrdfParams8) -> Self {
        let nv = shading_nv8(n.dot(v));
        let r1 = p.roughness + F8::ONE;
        Self {
            n,
            v,
            nv,
            k: r1 * r1 * splat(0.125),
        }
    }
}

/// [`eval_cos`] for punctual lights, 8 lanes: the BRDF times n·l, zero where n·l ≤ 0.
#[inline(always)]
pub fn eval_cos8(p: &BrdfParams8, s: &Surface8, l: V3x8) -> V3x8 {
    let nl_raw = s.n.dot(l);
    let lit = nl_raw.simd_gt(F8::ZERO);
    let nl = nl_raw.max(F8::ZERO).min(F8::ONE);
    let h = (l + s.v).normalize_or_zero();
    let nh = s.n.dot(h).max(F8::ZERO).min(F8::ONE);
    let lh = l.dot(h).max(F8::ZERO).min(F8::ONE);
    // h = 0 (l = −v) counts as perpendicular to n: sin² = 1 there.
    let sin2 = select(
        h.length_squared().simd_gt(splat(0.5)),
        s.n.cross(h).length_squared().min(F8::ONE),
        F8::ONE,
    );
    let dv = ggx_d_cs8(nh * nh, sin2, p.alpha) * smith_vis8(s.nv, nl, s.k);
    let w = schlick_w8(lh);
    let inv_pi = splat(1.0 / PI);
    let chan = |f0: F8, diff: F8| {
        let f = (p.f90 - f0).mul_add(w, f0);
        let v = f.mul_add(dv, diff * (F8::ONE - f) * inv_pi) * nl;
        select(lit, v, F8::ZERO)
    };
    V3x8::new(
        chan(p.f0.x, p.diffuse.x),
        chan(p.f0.y, p.diffuse.y),
        chan(p.f0.z, p.diffuse.z),
    )
}

// ---------------------------------------------------------------------------------------
// f64 oracle

/// The test oracle: every term in f64, written from the textbook definitions (G as the
/// product of two G1, divided by 4 (n·l)(n·v) explicitly). Used by tests and by the path
/// tracer where precision matters more than speed.
pub mod oracle {
    use glam::DVec3;
    use std::f64::consts::PI;

    pub fn ggx_d(nh: f64, alpha: f64) -> f64 {
        let a2 = alpha * alpha;
        let c2 = nh * nh;
        // Trowbridge-Reitz in its tan form would be a2 / (π cos⁴ (a2 + tan²)²); the
        // polynomial form below is the same function and defined at nh = 0.
        a2 / (PI * (c2 * (a2 - 1.0) + 1.0).powi(2))
    }

    pub fn smith_g1(nx: f64, k: f64) -> f64 {
        nx / (nx * (1.0 - k) + k)
    }

    pub fn smith_g(nl: f64, nv: f64, k: f64) -> f64 {
        smith_g1(nl, k) * smith_g1(nv, k)
    }

    pub fn schlick_f(f0: f64, f90: f64, lh: f64) -> f64 {
        f0 + (f90 - f0) * (1.0 - lh).powf(5.0)
    }

    /// f90 = saturate(16.5 · ΣF0).
    pub fn f90(f0: DVec3) -> f64 {
        (16.5 * (f0.x + f0.y + f0.z)).clamp(0.0, 1.0)
    }

    pub fn k(roughness: f64, ibl: bool) -> f64 {
        // k = α/2 with α = roughness²: roughness²/2.
        if ibl {
            roughness * roughness / 2.0
        } else {
            (roughness + 1.0).powi(2) / 8.0
        }
    }

    /// Material in f64: (f0, diffuse, clamped perceptual roughness).
    #[derive(Clone, Copy, Debug)]
    pub struct Params {
        pub f0: DVec3,
        pub f90: f64,
        pub diffuse: DVec3,
        pub roughness: f64,
    }

    impl Params {
        pub fn new(base: DVec3, metallic: f64, roughness: f64, reflectance: f64) -> Self {
            let r = roughness.clamp(super::MIN_ROUGHNESS as f64, 1.0);
            let m = metallic.clamp(0.0, 1.0);
            let d0 = DVec3::splat(0.16 * reflectance * reflectance);
            let f0 = d0 + (base - d0) * m;
            Self {
                f0,
                f90: f90(f0),
                diffuse: base * (1.0 - m),
                roughness: r,
            }
        }
    }

    /// f(l, v) · (n·l), RGB; zero where n·l ≤ 0.
    pub fn eval_cos(p: &Params, n: DVec3, v: DVec3, l: DVec3, ibl: bool) -> DVec3 {
        let nl = n.dot(l);
        if nl <= 0.0 {
            return DVec3::ZERO;
        }
        let nl = nl.min(1.0);
        let nv = n.dot(v).abs().max(super::MIN_NV as f64);
        let hs = l + v;
        let h = if hs.length() > 1e-12 {
            hs.normalize()
        } else {
            DVec3::ZERO
        };
        let nh = n.dot(h).clamp(0.0, 1.0);
        let lh = l.dot(h).clamp(0.0, 1.0);
        let alpha = p.roughness * p.roughness;
        let d = ggx_d(nh, alpha);
        let g = smith_g(nl, nv, k(p.roughness, ibl));
        let f = DVec3::new(
            schlick_f(p.f0.x, p.f90, lh),
            schlick_f(p.f0.y, p.f90, lh),
            schlick_f(p.f0.z, p.f90, lh),
        );
        let spec = f * (d * g / (4.0 * nl * nv));
        let diff = p.diffuse * (DVec3::ONE - f) / PI;
        (spec + diff) * nl
    }
}
