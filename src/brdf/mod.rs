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
//! G   = G1(l)·G1(v), G1 = n·x / ((n·x)(1 − k) + k)  k = (r+1)²/8 punctual, α/2 image light
//! c_diff = base · (1 − metallic)
//! ```
//!
//! G is the seed's Smith Schlick-GGX by default; a scene may choose another geometry term
//! ([`Geometry`], TOML `[render] geometry`, `--geometry`), the same one in every renderer:
//!
//! ```text
//! schlick-ggx       G = G1(l)·G1(v), Schlick's G1 above        Vis = 1/(4 ((n·l)(1−k)+k)((n·v)(1−k)+k))
//! smith             G = G1(l)·G1(v), G1(x) = 2 n·x / (n·x + √(α² + (1−α²)(n·x)²))
//!                                                              Vis = 1/((n·l + S_l)(n·v + S_v))
//! smith-correlated  G = 1/(1 + Λ(l) + Λ(v)), Λ(x) = (√(1 + α² tan²θx) − 1)/2
//!                                                              Vis = ½/((n·l) S_v + (n·v) S_l)
//!                   with S_x = √(α² + (1−α²)(n·x)²)
//! ```
//! The exact terms (pbrt, Mitsuba; height-correlated: Heitz 2014, the glTF specification,
//! Filament, the Khronos sample viewer) have no `k`: the same G for lights and image light.
//! Schlick-GGX with k = α/2 shadows more than exact Smith at grazing angles (on a white
//! F = 1 conductor at α = 0.25 under `studio` the path tracer was ~11% darker than a
//! renderer using exact Smith), so users comparing with Blender, Mitsuba, pbrt or the glTF
//! viewers pick `smith` or `smith-correlated`. The choice lives with the [`Scene`] (see
//! [`Geometry`]) and is uniform over a frame: the rasterizer's light loop is written out
//! once per term with the term a constant, so the branch in [`eval_cos8`] folds away and
//! the default's frame costs what it did (DESIGN.md, "Geometry term").
//!
//! [`Scene`]: crate::scene::Scene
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
//! glTF's material extensions enter here and nowhere else: `KHR_materials_ior` and
//! `KHR_materials_specular` change the dielectric's F0, f90 and weight
//! ([`BrdfParams::with_specular`], [`dielectric_f0`]); `KHR_materials_clearcoat` is a second
//! lobe of this same BRDF layered on top ([`coat_fresnel`], [`BrdfParams::coat`]). Both keep
//! the structure above, so a material without them has the bits it had before.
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
pub mod sheen;
pub mod surface;
pub mod transmission;

pub use crate::scene::Geometry;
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
/// (Karis 2013). Only [`Geometry::SchlickGgx`] has a `k`; the exact terms ignore the mode.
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
        let d = Vec3::splat(0.16 * reflectance * reflectance);
        Self::with_specular(base_color, metallic, roughness, d, 1.0)
    }

    /// The general form (glTF `KHR_materials_ior` / `KHR_materials_specular`): the dielectric
    /// F0 per channel before the specular weight, `dielectric_f0` ([`dielectric_f0`]), and
    /// the weight `specular` (specularFactor, 1 by default) that scales the dielectric's
    /// F0 and f90 — so the dielectric Fresnel is weight · F_d and Lambert keeps
    /// 1 − weight · F_d. With weight 1 every operation below is the one [`Self::new`] had
    /// (×1 and +0 are exact), so materials without the extensions keep their bits.
    pub fn with_specular(
        base_color: Vec3,
        metallic: f32,
        roughness: f32,
        dielectric_f0: Vec3,
        specular: f32,
    ) -> Self {
        let metallic = metallic.clamp(0.0, 1.0);
        let r = clamp_roughness(roughness);
        let w = specular.clamp(0.0, 1.0);
        // f90 from the unweighted F0 (Filament's rule), then weighted: mix(w, 1, metallic).
        let fu = dielectric_f0.lerp(base_color, metallic);
        let f0 = (dielectric_f0 * w).lerp(base_color, metallic);
        Self {
            f0,
            f90: f90_of(fu.x + fu.y + fu.z) * (1.0 - w).mul_add(metallic, w),
            diffuse: base_color * (1.0 - metallic),
            roughness: r,
            alpha: r * r,
        }
    }

    /// The constants of a scene material (its authored factors; textures multiply them per
    /// pixel in the shaders).
    pub fn from_material(m: &Material) -> Self {
        Self::with_specular(
            m.base_color,
            m.metallic,
            m.roughness,
            dielectric_f0(m),
            m.specular,
        )
    }
}

/// The clear coat (glTF `KHR_materials_clearcoat`): a GGX layer with F0 = 0.04 (ior 1.5) on
/// top of the material, weighted by w = clearcoat · Fc(n_c·v), Fc(x) = 0.04 + 0.96 (1 − x)⁵
/// (the Fresnel at the view angle, as the extension text's energy-conserving layering);
/// everything below — base BRDF, image light and emission — is scaled by 1 − w:
///
/// ```text
/// f_coated = f_base · (1 − w) + w · D(α_c) · Vis(α_c)      (no Fresnel inside the layer)
/// ```
/// The layer's lobe is exactly the BRDF with F0 = f90 = 1 and no diffuse
/// ([`BrdfParams::coat`]), so every renderer evaluates it with its one BRDF (and image-light)
/// code at the coat's roughness and normal. Energy: ∫ D Vis (n·l) ≤ 1, so the layer reflects
/// at most w and the base gets 1 − w: bounded whenever the base is.
#[inline]
pub fn coat_fresnel(nv: f32) -> f32 {
    let x = (1.0 - nv.abs()).clamp(0.0, 1.0);
    0.96f32.mul_add(x.powi(5), 0.04)
}

/// [`coat_fresnel`], 8 lanes.
#[inline(always)]
pub fn coat_fresnel8(nv: F8) -> F8 {
    let x = (F8::ONE - nv.abs()).max(F8::ZERO).min(F8::ONE);
    splat(0.96).mul_add(pow5_8(x), splat(0.04))
}

impl BrdfParams {
    /// The clear coat's lobe as a BRDF: F0 = f90 = 1 (the layer's Fresnel is its weight, see
    /// [`coat_fresnel`]), no diffuse, the coat's (clamped) roughness.
    pub fn coat(roughness: f32) -> Self {
        let r = clamp_roughness(roughness);
        Self {
            f0: Vec3::ONE,
            f90: 1.0,
            diffuse: Vec3::ZERO,
            roughness: r,
            alpha: r * r,
        }
    }
}

/// F0 of an index of refraction against air, ((n − 1)/(n + 1))² (1 at n = 0: glTF's
/// specular-glossiness compatibility mode, Fresnel = 1).
#[inline]
pub fn ior_f0(ior: f32) -> f32 {
    let x = (ior - 1.0) / (ior + 1.0);
    x * x
}

/// A material's dielectric F0 per channel before the specular weight:
/// min(F0_ior · specular_color, 1) with F0_ior from `ior` (glTF `KHR_materials_ior`) or,
/// without one, 0.16 · reflectance² (the project's parameter; 0.04 at 0.5 = ior 1.5).
/// With specular_color = 1 (the default) it is F0_ior itself, bit for bit.
pub fn dielectric_f0(m: &Material) -> Vec3 {
    dielectric_f0_with(ior_or_reflectance_f0(m), m.specular_color)
}

/// The F0 of a material's `ior`, or without one 0.16 · reflectance² (before the specular
/// colour).
#[inline]
pub fn ior_or_reflectance_f0(m: &Material) -> f32 {
    match m.ior {
        Some(n) => ior_f0(n),
        None => 0.16 * m.reflectance * m.reflectance,
    }
}

/// [`dielectric_f0`] from its parts: min(f0 · colour, 1) (the textured paths pass the
/// colour × specularColorTexture).
#[inline]
pub fn dielectric_f0_with(f0: f32, color: Vec3) -> Vec3 {
    (Vec3::splat(f0) * color).min(Vec3::ONE)
}

/// Whether a material uses `ior` / `specular` / `specular_color` (the textured shaders then
/// take the general path; the others keep the one-gather path of before).
pub fn has_specular_ext(m: &Material) -> bool {
    m.ior.is_some() || m.specular != 1.0 || m.specular_color != Vec3::ONE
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

/// S_x = √(α² + (1 − α²)(n·x)²), the square root both exact Smith terms share
/// (S_x / n·x = √(1 + α² tan²θx) = 1 + 2Λ(x)).
#[inline]
pub fn smith_s(nx: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    (nx * nx).mul_add(1.0 - a2, a2).sqrt()
}

/// Exact Smith-GGX masking, G1(x) = 2 n·x / (n·x + S_x) = 1 / (1 + Λ(x)).
#[inline]
pub fn smith_g1(nx: f32, alpha: f32) -> f32 {
    2.0 * nx / (nx + smith_s(nx, alpha))
}

/// Schlick-GGX masking, G1(x) = n·x / ((n·x)(1 − k) + k) (the seed's; [`smith_vis`] is its
/// product over l and v folded with the denominator).
#[inline]
pub fn schlick_g1(nx: f32, k: f32) -> f32 {
    nx / nx.mul_add(1.0 - k, k)
}

/// Separable exact Smith-GGX visibility, G1(l)·G1(v) / (4 (n·l)(n·v)) with the n·x
/// factors cancelled: 1 / ((n·l + S_l)(n·v + S_v)).
#[inline]
pub fn smith_vis_separable(nv: f32, nl: f32, alpha: f32) -> f32 {
    1.0 / ((nl + smith_s(nl, alpha)) * (nv + smith_s(nv, alpha)))
}

/// Height-correlated Smith-GGX visibility, G2 / (4 (n·l)(n·v)) with
/// G2 = 1 / (1 + Λ(l) + Λ(v)): ½ / ((n·l) S_v + (n·v) S_l) (Heitz 2014; Filament's
/// `V_SmithGGXCorrelated`).
#[inline]
pub fn smith_vis_correlated(nv: f32, nl: f32, alpha: f32) -> f32 {
    0.5 / nl.mul_add(smith_s(nv, alpha), nv * smith_s(nl, alpha))
}

/// The visibility Vis = G / (4 (n·l)(n·v)) of a geometry term; `mode` picks the
/// Schlick-GGX `k` (ignored by the exact terms). Written as its two halves,
/// [`geometry_view`] and [`geometry_vis_view`], with the operations of the terms above in
/// their order (the same bits).
#[inline]
pub fn geometry_vis(g: Geometry, mode: KMode, nv: f32, nl: f32, roughness: f32, alpha: f32) -> f32 {
    let k = smith_k(roughness, mode);
    geometry_vis_view(g, geometry_view(g, nv, k, alpha), nv, nl, k, alpha)
}

/// The factor of a geometry term's visibility that depends on v only (per pixel):
/// (n·v)(1 − k) + k for Schlick-GGX, n·v + S_v for Smith, S_v for height-correlated Smith.
#[inline]
pub fn geometry_view(g: Geometry, nv: f32, k: f32, alpha: f32) -> f32 {
    match g {
        Geometry::SchlickGgx => nv * (1.0 - k) + k,
        Geometry::Smith => nv + smith_s(nv, alpha),
        Geometry::SmithCorrelated => smith_s(nv, alpha),
    }
}

/// [`geometry_vis`] from the view factor `gv` ([`geometry_view`]) and n·l.
#[inline]
pub fn geometry_vis_view(g: Geometry, gv: f32, nv: f32, nl: f32, k: f32, alpha: f32) -> f32 {
    match g {
        Geometry::SchlickGgx => 0.25 / ((nl * (1.0 - k) + k) * gv),
        Geometry::Smith => 1.0 / ((nl + smith_s(nl, alpha)) * gv),
        Geometry::SmithCorrelated => 0.5 / nl.mul_add(gv, nv * smith_s(nl, alpha)),
    }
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
/// radiance), f32 RGB, with geometry term `g` (`mode` picks Schlick-GGX's `k`). Zero where
/// n·l ≤ 0.
pub fn eval_cos(p: &BrdfParams, n: Vec3, v: Vec3, l: Vec3, g: Geometry, mode: KMode) -> Vec3 {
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
    let vis = geometry_vis(g, mode, nv, nl, p.roughness, p.alpha);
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

/// [`smith_s`], 8 lanes.
#[inline(always)]
pub fn smith_s8(nx: F8, alpha: F8) -> F8 {
    let a2 = alpha * alpha;
    (nx * nx).mul_add(F8::ONE - a2, a2).sqrt()
}

/// [`smith_g1`], 8 lanes.
#[inline(always)]
pub fn smith_g1_8(nx: F8, alpha: F8) -> F8 {
    splat(2.0) * nx / (nx + smith_s8(nx, alpha))
}

/// [`schlick_g1`], 8 lanes.
#[inline(always)]
pub fn schlick_g1_8(nx: F8, k: F8) -> F8 {
    nx / nx.mul_add(F8::ONE - k, k)
}

/// [`smith_vis_separable`], 8 lanes.
#[inline(always)]
pub fn smith_vis_separable8(nv: F8, nl: F8, alpha: F8) -> F8 {
    F8::ONE / ((nl + smith_s8(nl, alpha)) * (nv + smith_s8(nv, alpha)))
}

/// [`smith_vis_correlated`], 8 lanes.
#[inline(always)]
pub fn smith_vis_correlated8(nv: F8, nl: F8, alpha: F8) -> F8 {
    splat(0.5) / nl.mul_add(smith_s8(nv, alpha), nv * smith_s8(nl, alpha))
}

/// [`geometry_vis`], 8 lanes: `k` is Schlick-GGX's (used by that term only), `alpha` the
/// exact terms'. Split in two as the shader uses it: [`geometry_view8`] once per pixel,
/// then [`geometry_vis_view8`] per light — the same operations as the terms above, so the
/// same bits. `g` is one value for every lane (and every pixel of a frame).
#[inline(always)]
pub fn geometry_vis8(g: Geometry, nv: F8, nl: F8, k: F8, alpha: F8) -> F8 {
    geometry_vis_view8(g, geometry_view8(g, nv, k, alpha), nv, nl, k, alpha)
}

/// [`geometry_view`], 8 lanes.
#[inline(always)]
pub fn geometry_view8(g: Geometry, nv: F8, k: F8, alpha: F8) -> F8 {
    match g {
        Geometry::SchlickGgx => nv.mul_add(F8::ONE - k, k),
        Geometry::Smith => nv + smith_s8(nv, alpha),
        Geometry::SmithCorrelated => smith_s8(nv, alpha),
    }
}

/// [`geometry_vis_view`], 8 lanes: [`geometry_vis8`] from the view factor `gv`
/// ([`geometry_view8`]) and n·l (per light).
#[inline(always)]
pub fn geometry_vis_view8(g: Geometry, gv: F8, nv: F8, nl: F8, k: F8, alpha: F8) -> F8 {
    match g {
        Geometry::SchlickGgx => splat(0.25) / (nl.mul_add(F8::ONE - k, k) * gv),
        Geometry::Smith => F8::ONE / ((nl + smith_s8(nl, alpha)) * gv),
        Geometry::SmithCorrelated => splat(0.5) / nl.mul_add(gv, nv * smith_s8(nl, alpha)),
    }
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
    /// 8-lane twin of [`BrdfParams::with_specular`]: dielectric F0 `d` per channel before
    /// the weight, weight `specular` per lane; the same operations lane for lane.
    #[inline(always)]
    pub fn new_specular8(base: V3x8, metallic: F8, roughness: F8, d: V3x8, specular: F8) -> Self {
        let m = metallic.max(F8::ZERO).min(F8::ONE);
        let r = select(roughness.is_nan(), F8::ONE, roughness)
            .max(splat(MIN_ROUGHNESS))
            .min(F8::ONE);
        let w = specular.max(F8::ZERO).min(F8::ONE);
        let one_m = F8::ONE - m;
        let fu = V3x8::new(
            d.x * one_m + base.x * m,
            d.y * one_m + base.y * m,
            d.z * one_m + base.z * m,
        );
        let f0 = V3x8::new(
            (d.x * w) * one_m + base.x * m,
            (d.y * w) * one_m + base.y * m,
            (d.z * w) * one_m + base.z * m,
        );
        let f90 = (splat(16.5) * (fu.x + fu.y + fu.z))
            .max(F8::ZERO)
            .min(F8::ONE);
        Self {
            f0,
            f90: f90 * (F8::ONE - w).mul_add(m, w),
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
/// every light, and the frame's geometry term.
#[derive(Clone, Copy, Debug)]
pub struct Surface8 {
    pub n: V3x8,
    pub v: V3x8,
    pub nv: F8,
    /// Schlick-GGX k (punctual, or image light for [`Surface8::image_light`]); unused by
    /// the exact geometry terms.
    pub k: F8,
    pub geometry: Geometry,
    /// The visibility's view factor, [`geometry_view8`] (reused for every light).
    pub gv: F8,
}

impl Surface8 {
    /// For punctual lights: k = (r+1)²/8.
    #[inline(always)]
    pub fn new(n: V3x8, v: V3x8, p: &BrdfParams8, geometry: Geometry) -> Self {
        let nv = shading_nv8(n.dot(v));
        let r1 = p.roughness + F8::ONE;
        let k = r1 * r1 * splat(0.125);
        Self {
            n,
            v,
            nv,
            k,
            geometry,
            gv: geometry_view8(geometry, nv, k, p.alpha),
        }
    }

    /// For image light sampled direction by direction (the Monte Carlo image light):
    /// k = α/2, as the reference uses for the environment.
    #[inline(always)]
    pub fn image_light(n: V3x8, v: V3x8, p: &BrdfParams8, geometry: Geometry) -> Self {
        let nv = shading_nv8(n.dot(v));
        let k = p.alpha * splat(0.5);
        Self {
            n,
            v,
            nv,
            k,
            geometry,
            gv: geometry_view8(geometry, nv, k, p.alpha),
        }
    }
}

/// [`eval_cos`], 8 lanes (punctual lights, or image light with [`Surface8::image_light`]):
/// the BRDF times n·l, zero where n·l ≤ 0.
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
    let vis = geometry_vis_view8(s.geometry, s.gv, s.nv, nl, s.k, p.alpha);
    let dv = ggx_d_cs8(nh * nh, sin2, p.alpha) * vis;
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

    /// Smith's Λ for GGX in its textbook tan form, Λ = (√(1 + α² tan²θ) − 1)/2
    /// (Walter et al. 2007; Heitz 2014, eq. 72).
    pub fn ggx_lambda(nx: f64, alpha: f64) -> f64 {
        let tan2 = (1.0 - nx * nx).max(0.0) / (nx * nx);
        ((1.0 + alpha * alpha * tan2).sqrt() - 1.0) / 2.0
    }

    /// Exact Smith-GGX masking, 1 / (1 + Λ).
    pub fn ggx_g1(nx: f64, alpha: f64) -> f64 {
        1.0 / (1.0 + ggx_lambda(nx, alpha))
    }

    /// G(l, v) of a geometry term, from its definition (not folded with 4(n·l)(n·v)).
    pub fn geometry_g(g: super::Geometry, nl: f64, nv: f64, roughness: f64, ibl: bool) -> f64 {
        let alpha = roughness * roughness;
        match g {
            super::Geometry::SchlickGgx => smith_g(nl, nv, k(roughness, ibl)),
            super::Geometry::Smith => ggx_g1(nl, alpha) * ggx_g1(nv, alpha),
            super::Geometry::SmithCorrelated => {
                1.0 / (1.0 + ggx_lambda(nl, alpha) + ggx_lambda(nv, alpha))
            }
        }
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

    impl Params {
        /// glTF's dielectric Fresnel with `KHR_materials_ior` and `KHR_materials_specular`,
        /// from the extension texts: dielectric_f0 = min(((ior − 1)/(ior + 1))² ·
        /// specular_color, 1) · specular, dielectric_f90 = specular (times Filament's
        /// f90 rule on the unweighted F0, as [`Params::new`]), then mixed with the metal
        /// (F0 = base, f90 = 1) by `metallic`.
        pub fn with_ior_specular(
            base: DVec3,
            metallic: f64,
            roughness: f64,
            ior: f64,
            specular: f64,
            specular_color: DVec3,
        ) -> Self {
            let r = roughness.clamp(super::MIN_ROUGHNESS as f64, 1.0);
            let m = metallic.clamp(0.0, 1.0);
            let w = specular.clamp(0.0, 1.0);
            let x = (ior - 1.0) / (ior + 1.0);
            let du = (DVec3::splat(x * x) * specular_color).min(DVec3::ONE);
            let fu = du + (base - du) * m;
            let dw = du * w;
            Self {
                f0: dw + (base - dw) * m,
                f90: f90(fu) * (w * (1.0 - m) + m),
                diffuse: base * (1.0 - m),
                roughness: r,
            }
        }
    }

    /// The clear coat from the extension text: clearcoat_fresnel = 0.04 + 0.96 (1 − |v·n_c|)⁵,
    /// f = f_base · (1 − c·Fc) + c·Fc · D G / (4 |v·n_c| |l·n_c|), with G the frame's term at
    /// the coat's roughness; returns f · (n·l) for the base's normal `n` and n_c = `nc`.
    #[allow(clippy::too_many_arguments)]
    pub fn eval_cos_coated(
        p: &Params,
        clearcoat: f64,
        coat_roughness: f64,
        n: DVec3,
        nc: DVec3,
        v: DVec3,
        l: DVec3,
        g: super::Geometry,
        ibl: bool,
    ) -> DVec3 {
        let fc = 0.04 + 0.96 * (1.0 - nc.dot(v).abs().min(1.0)).powi(5);
        let w = clearcoat * fc;
        let coat = Params {
            f0: DVec3::ONE,
            f90: 1.0,
            diffuse: DVec3::ZERO,
            roughness: coat_roughness.clamp(super::MIN_ROUGHNESS as f64, 1.0),
        };
        eval_cos_g(p, n, v, l, g, ibl) * (1.0 - w) + eval_cos_g(&coat, nc, v, l, g, ibl) * w
    }

    /// f(l, v) · (n·l), RGB, with the seed's Schlick-GGX; zero where n·l ≤ 0.
    pub fn eval_cos(p: &Params, n: DVec3, v: DVec3, l: DVec3, ibl: bool) -> DVec3 {
        eval_cos_g(p, n, v, l, super::Geometry::SchlickGgx, ibl)
    }

    /// [`eval_cos`] with geometry term `g` (`ibl` picks Schlick-GGX's k).
    pub fn eval_cos_g(
        p: &Params,
        n: DVec3,
        v: DVec3,
        l: DVec3,
        g: super::Geometry,
        ibl: bool,
    ) -> DVec3 {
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
        let g = geometry_g(g, nl, nv, p.roughness, ibl);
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
