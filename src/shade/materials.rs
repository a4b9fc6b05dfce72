//! The scene's materials as structure-of-arrays, for per-lane gathers in the shader.
//!
//! Takes: the scene's [`Material`]s. Produces: a [`MaterialTable`] of the derived BRDF
//! constants ([`BrdfParams::from_material`]), the authored factors the textured variant
//! multiplies, texture ids and uv transforms per slot, and the alpha-mask inputs. Built
//! once per frame (a few hundred bytes per material).

use crate::brdf::{self, BrdfParams, BrdfParams8};
use crate::scene::Material;
use crate::simd::{F8, V3x8, gather8, splat};
use crate::texture::TextureSet;

/// Materials as structure-of-arrays, for per-lane gathers.
#[derive(Clone, Debug, Default)]
pub struct MaterialTable {
    /// Base colour and metallic as authored (debug views only).
    pub base: [Vec<f32>; 3],
    pub metallic: Vec<f32>,
    pub f0: [Vec<f32>; 3],
    pub f90: Vec<f32>,
    pub diffuse: [Vec<f32>; 3],
    pub emissive: [Vec<f32>; 3],
    pub roughness: Vec<f32>,
    pub alpha: Vec<f32>,
    /// The authored factors the textured path multiplies per pixel.
    pub roughness_factor: Vec<f32>,
    pub reflectance: Vec<f32>,
    /// Dielectric F0 per channel before the specular weight ([`brdf::dielectric_f0`]) and
    /// the weight (`Material::specular`): read per pixel by the textured path only when
    /// `specular_any` (else it reads `reflectance`, as before the extensions).
    pub dielectric_f0: [Vec<f32>; 3],
    pub specular: Vec<f32>,
    /// Some material uses `ior` / `specular` / `specular_color` ([`brdf::has_specular_ext`]).
    pub specular_any: bool,
    /// Clear coat per material: the weight (`Material::clearcoat`) and the coat lobe's
    /// clamped roughness and α ([`BrdfParams::coat`]); `coat_any`: some material has one
    /// (the shader's coated light loop runs only for spans that have a coated lane).
    pub coat: Vec<f32>,
    pub coat_roughness: Vec<f32>,
    pub coat_alpha: Vec<f32>,
    pub coat_any: bool,
    /// Sheen per material (KHR_materials_sheen, [`brdf::sheen`]): colour (zero: none), α,
    /// and the lobe's albedo table (`SHEEN_NODES` floats per material, one after another);
    /// `sheen_any`: some material has one.
    pub sheen_color: [Vec<f32>; 3],
    pub sheen_alpha: Vec<f32>,
    pub sheen_albedo: Vec<f32>,
    pub sheen_any: bool,
    /// Transmission per material (KHR_materials_transmission / _volume,
    /// [`brdf::transmission`]): the weight t (the Lambert lobe keeps 1 − t, already in
    /// `diffuse`), the constant tint t · A, and the dielectric Fresnel (F0_d, f90_d) the
    /// transmitted share is 1 − of; `transmission_any`: some material transmits.
    pub transmission: Vec<f32>,
    pub trans_tint: [Vec<f32>; 3],
    pub trans_f0: [Vec<f32>; 3],
    pub trans_f90: Vec<f32>,
    pub transmission_any: bool,
    /// Transmits and is not alpha-blended (alphaMode OPAQUE): drawn in the blend pass with
    /// alpha 1 (only T lets what is behind through).
    pub transmit_opaque: Vec<bool>,
    pub normal_scale: Vec<f32>,
    pub occlusion_strength: Vec<f32>,
    /// Texture ids per slot (untextured slots read [`TextureSet::WHITE`], the normal slots
    /// [`TextureSet::FLAT_NORMAL`]): base colour, metallic-roughness, normal, occlusion,
    /// emissive, then the extensions' ([`crate::scene::slot`]).
    pub tex: [Vec<u32>; SLOTS],
    /// Per slot and material: the uv transform (`Material::uv_transforms`) as
    /// [m00, m10, m01, m11, tx, ty] (u' = m00·u + m01·v + tx, v' = m10·u + m11·v + ty).
    pub uv_xform: [Vec<[f32; 6]>; SLOTS],
    /// Per slot: some material's transform is not the identity.
    pub uv_xform_any: [bool; SLOTS],
    /// Per slot and material: the slot reads texture coordinate set 1 (glTF `texCoord`).
    pub uv_set1: [Vec<bool>; SLOTS],
    /// Per slot: some material's slot reads set 1.
    pub uv_set1_any: [bool; SLOTS],
    /// Some material has an extension texture (clear coat, sheen colour, specular,
    /// transmission, thickness): the textured path then samples those slots.
    pub ext_tex_any: bool,
    /// What the extension textures multiply per pixel: F0 of the ior (or reflectance)
    /// before the specular colour, the specular colour factor, the coat's roughness factor
    /// and normal-map scale, and the volume (thickness factor, attenuation colour and
    /// distance: `brdf::transmission::attenuation`).
    pub f0_ior: Vec<f32>,
    pub specular_color: [Vec<f32>; 3],
    pub coat_roughness_factor: Vec<f32>,
    pub coat_normal_scale: Vec<f32>,
    /// sheenRoughnessFactor (what sheenRoughnessTexture multiplies).
    pub sheen_roughness_factor: Vec<f32>,
    pub volume: Vec<(glam::Vec3, f32, f32)>,
    /// Alpha factor and mask cutoff per material (cutoff < 0: not masked).
    pub opacity: Vec<f32>,
    pub alpha_cutoff: Vec<f32>,
}

/// [`MaterialTable::uv_xform`] of the identity map.
pub(super) const IDENTITY_XFORM: [f32; 6] = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0];

/// Number of texture slots.
pub(super) const SLOTS: usize = crate::scene::slot::COUNT;

/// Slots of [`MaterialTable::tex`].
use crate::scene::slot::NORMAL as TEX_NORMAL;

impl MaterialTable {
    pub fn new(materials: &[Material]) -> Self {
        let mut t = Self::default();
        for m in materials {
            let p = BrdfParams::from_material(m);
            let tw = brdf::transmission::weight(m);
            let (tf0, tf90) = brdf::transmission::dielectric_fresnel(m);
            let tint = brdf::transmission::tint(m);
            for c in 0..3 {
                t.trans_tint[c].push(tint[c]);
                t.trans_f0[c].push(tf0[c]);
            }
            t.trans_f90.push(tf90);
            t.transmission.push(tw);
            t.transmission_any |= tw > 0.0;
            t.transmit_opaque.push(tw > 0.0 && !m.blend);
            t.metallic.push(m.metallic);
            for c in 0..3 {
                t.base[c].push(m.base_color[c]);
                t.f0[c].push(p.f0[c]);
                t.diffuse[c].push(p.diffuse[c] * (1.0 - tw));
                t.emissive[c].push(m.emissive[c]);
            }
            t.f90.push(p.f90);
            t.roughness.push(p.roughness);
            t.alpha.push(p.alpha);
            t.roughness_factor.push(m.roughness);
            t.reflectance.push(m.reflectance);
            let d = brdf::dielectric_f0(m);
            for c in 0..3 {
                t.dielectric_f0[c].push(d[c]);
            }
            t.specular.push(m.specular);
            let tx = &m.textures;
            t.specular_any |=
                brdf::has_specular_ext(m) || tx.specular.is_some() || tx.specular_color.is_some();
            t.f0_ior.push(brdf::ior_or_reflectance_f0(m));
            for c in 0..3 {
                t.specular_color[c].push(m.specular_color[c]);
            }
            t.coat_roughness_factor.push(m.clearcoat_roughness);
            t.coat_normal_scale.push(m.clearcoat_normal_scale);
            t.sheen_roughness_factor.push(m.sheen_roughness);
            t.volume
                .push((m.attenuation_color, m.attenuation_distance, m.thickness));
            t.ext_tex_any |= tx.any_extension();
            let c = BrdfParams::coat(m.clearcoat_roughness);
            let cc = if m.clearcoat > 0.0 {
                m.clearcoat.min(1.0)
            } else {
                0.0
            };
            t.coat.push(cc);
            t.coat_roughness.push(c.roughness);
            t.coat_alpha.push(c.alpha);
            t.coat_any |= cc > 0.0;
            let has_sheen = brdf::sheen::has_sheen(m);
            let sc = if has_sheen {
                m.sheen_color
            } else {
                glam::Vec3::ZERO
            };
            for c in 0..3 {
                t.sheen_color[c].push(sc[c]);
            }
            t.sheen_alpha
                .push(brdf::sheen::sheen_alpha(m.sheen_roughness));
            if has_sheen {
                t.sheen_albedo
                    .extend(brdf::sheen::sheen_albedo_nodes(m.sheen_roughness));
            } else {
                t.sheen_albedo.extend([0.0; brdf::sheen::SHEEN_NODES]);
            }
            t.sheen_any |= has_sheen;
            t.normal_scale.push(m.normal_scale);
            t.occlusion_strength.push(m.occlusion_strength);
            for (k, id) in tx.slots().into_iter().enumerate() {
                let normal = k == TEX_NORMAL || k == crate::scene::slot::CLEARCOAT_NORMAL;
                let none = if normal {
                    TextureSet::FLAT_NORMAL
                } else {
                    TextureSet::WHITE
                };
                t.tex[k].push(id.unwrap_or(none));
            }
            t.opacity.push(m.alpha);
            t.alpha_cutoff.push(m.alpha_cutoff.unwrap_or(-1.0));
            for (k, a) in m.uv_transforms.iter().enumerate() {
                let (c0, c1, tr) = (a.matrix2.x_axis, a.matrix2.y_axis, a.translation);
                t.uv_xform[k].push([c0.x, c0.y, c1.x, c1.y, tr.x, tr.y]);
                t.uv_xform_any[k] |= *a != glam::Affine2::IDENTITY;
            }
            for (k, &set) in m.tex_coords.iter().enumerate() {
                t.uv_set1[k].push(set == 1);
                t.uv_set1_any[k] |= set == 1;
            }
        }
        t
    }

    /// The coat of 8 lanes (weight per lane, the coat lobe as [`BrdfParams8`]), or `None`
    /// when no lane's material has one.
    #[inline(always)]
    pub(super) fn gather_coat(&self, idx: [u32; 8]) -> Option<(F8, BrdfParams8)> {
        if !idx.iter().any(|&i| self.coat[i as usize] > 0.0) {
            return None;
        }
        let p = BrdfParams8 {
            f0: V3x8::splat(glam::Vec3::ONE),
            f90: F8::ONE,
            diffuse: V3x8::zero(),
            roughness: gather8(&self.coat_roughness, idx),
            alpha: gather8(&self.coat_alpha, idx),
        };
        Some((gather8(&self.coat, idx), p))
    }

    /// The sheen of 8 lanes at the shader's n·v (colour, α, albedo E(n·v) and the scale of
    /// what is below), or `None` when no lane's material has one.
    #[inline(always)]
    pub(super) fn gather_sheen(&self, idx: [u32; 8], nv: F8) -> Option<Sheen8> {
        if !idx.iter().any(|&i| {
            let i = i as usize;
            self.sheen_color[0][i] > 0.0
                || self.sheen_color[1][i] > 0.0
                || self.sheen_color[2][i] > 0.0
        }) {
            return None;
        }
        let c = &self.sheen_color;
        let color = V3x8::new(
            gather8(&c[0], idx),
            gather8(&c[1], idx),
            gather8(&c[2], idx),
        );
        let base = idx.map(|i| i * brdf::sheen::SHEEN_NODES as u32);
        let e = brdf::sheen::sheen_albedo_lookup8(&self.sheen_albedo, base, nv);
        Some(Sheen8 {
            color,
            alpha: gather8(&self.sheen_alpha, idx),
            e: e.min(F8::ONE),
            norm: brdf::sheen::sheen_norm8(e),
            below: brdf::sheen::sheen_below_scale8(color, e),
        })
    }

    /// Per-lane material constants. When all 8 lanes share one material (most spans: a
    /// material covers whole objects) the constants are broadcast instead of gathered —
    /// 11 broadcasts instead of 11 × 8 loads.
    #[inline(always)]
    pub(super) fn gather(&self, idx: [u32; 8]) -> (BrdfParams8, V3x8) {
        if idx.iter().all(|&i| i == idx[0]) {
            let i = idx[0] as usize;
            let v = |a: &[Vec<f32>; 3]| V3x8::new(splat(a[0][i]), splat(a[1][i]), splat(a[2][i]));
            let p = BrdfParams8 {
                f0: v(&self.f0),
                f90: splat(self.f90[i]),
                diffuse: v(&self.diffuse),
                roughness: splat(self.roughness[i]),
                alpha: splat(self.alpha[i]),
            };
            return (p, v(&self.emissive));
        }
        let v = |a: &[Vec<f32>; 3]| {
            V3x8::new(
                gather8(&a[0], idx),
                gather8(&a[1], idx),
                gather8(&a[2], idx),
            )
        };
        let p = BrdfParams8 {
            f0: v(&self.f0),
            f90: gather8(&self.f90, idx),
            diffuse: v(&self.diffuse),
            roughness: gather8(&self.roughness, idx),
            alpha: gather8(&self.alpha, idx),
        };
        (p, v(&self.emissive))
    }
}

/// The transmission of 8 lanes ([`MaterialTable::gather_transmission`]).
#[derive(Clone, Copy, Debug)]
pub struct Transmission8 {
    /// t · A, the dielectric F0_d and f90_d.
    pub tint: V3x8,
    pub f0: V3x8,
    pub f90: F8,
}

impl MaterialTable {
    /// [`Self::gather_transmission`] when some material transmits (one flag test
    /// otherwise).
    #[inline(always)]
    pub(super) fn gather_transmission_if_any(&self, idx: [u32; 8]) -> Option<Transmission8> {
        if self.transmission_any {
            self.gather_transmission(idx)
        } else {
            None
        }
    }

    /// The transmission constants of 8 lanes, or `None` when no lane's material transmits.
    #[inline(always)]
    pub(super) fn gather_transmission(&self, idx: [u32; 8]) -> Option<Transmission8> {
        if !idx.iter().any(|&i| self.transmission[i as usize] > 0.0) {
            return None;
        }
        let v = |a: &[Vec<f32>; 3]| {
            V3x8::new(
                gather8(&a[0], idx),
                gather8(&a[1], idx),
                gather8(&a[2], idx),
            )
        };
        Some(Transmission8 {
            tint: v(&self.trans_tint),
            f0: v(&self.trans_f0),
            f90: gather8(&self.trans_f90, idx),
        })
    }
}

/// The sheen layer of 8 lanes ([`MaterialTable::gather_sheen`]).
#[derive(Clone, Copy, Debug)]
pub struct Sheen8 {
    pub color: V3x8,
    pub alpha: F8,
    /// The lobe's albedo after normalisation, min(E(n·v), 1), the normalisation
    /// 1 / max(E, 1) and 1 − max(colour) · min(E, 1).
    pub e: F8,
    pub norm: F8,
    pub below: F8,
}
