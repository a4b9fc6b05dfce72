//! The scene's materials as structure-of-arrays, for per-lane gathers in the shader.
//!
//! Takes: the scene's [`Material`]s. Produces: a [`MaterialTable`] of the derived BRDF
//! constants ([`BrdfParams::from_material`]), the authored factors the textured variant
//! multiplies, texture ids and uv transforms per slot, and the alpha-mask inputs. Built
//! once per frame (a few hundred bytes per material).

use crate::brdf::{BrdfParams, BrdfParams8};
use crate::scene::Material;
use crate::simd::{V3x8, gather8, splat};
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
    pub normal_scale: Vec<f32>,
    pub occlusion_strength: Vec<f32>,
    /// Texture ids per slot (untextured slots read [`TextureSet::WHITE`], the normal slot
    /// [`TextureSet::FLAT_NORMAL`]): base colour, metallic-roughness, normal, occlusion,
    /// emissive.
    pub tex: [Vec<u32>; 5],
    /// Per slot and material: the uv transform (`Material::uv_transforms`) as
    /// [m00, m10, m01, m11, tx, ty] (u' = m00·u + m01·v + tx, v' = m10·u + m11·v + ty).
    pub uv_xform: [Vec<[f32; 6]>; 5],
    /// Per slot: some material's transform is not the identity.
    pub uv_xform_any: [bool; 5],
    /// Per slot and material: the slot reads texture coordinate set 1 (glTF `texCoord`).
    pub uv_set1: [Vec<bool>; 5],
    /// Per slot: some material's slot reads set 1.
    pub uv_set1_any: [bool; 5],
    /// Alpha factor and mask cutoff per material (cutoff < 0: not masked).
    pub opacity: Vec<f32>,
    pub alpha_cutoff: Vec<f32>,
}

/// [`MaterialTable::uv_xform`] of the identity map.
pub(super) const IDENTITY_XFORM: [f32; 6] = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0];

/// Slots of [`MaterialTable::tex`].
use crate::scene::slot::{
    BASE_COLOR as TEX_BASE, EMISSIVE as TEX_EMISSIVE, METALLIC_ROUGHNESS as TEX_MR,
    NORMAL as TEX_NORMAL, OCCLUSION as TEX_OCCLUSION,
};

impl MaterialTable {
    pub fn new(materials: &[Material]) -> Self {
        let mut t = Self::default();
        for m in materials {
            let p = BrdfParams::from_material(m);
            t.metallic.push(m.metallic);
            for c in 0..3 {
                t.base[c].push(m.base_color[c]);
                t.f0[c].push(p.f0[c]);
                t.diffuse[c].push(p.diffuse[c]);
                t.emissive[c].push(m.emissive[c]);
            }
            t.f90.push(p.f90);
            t.roughness.push(p.roughness);
            t.alpha.push(p.alpha);
            t.roughness_factor.push(m.roughness);
            t.reflectance.push(m.reflectance);
            t.normal_scale.push(m.normal_scale);
            t.occlusion_strength.push(m.occlusion_strength);
            let tx = &m.textures;
            let white = |o: Option<u32>| o.unwrap_or(TextureSet::WHITE);
            t.tex[TEX_BASE].push(white(tx.base_color));
            t.tex[TEX_MR].push(white(tx.metallic_roughness));
            t.tex[TEX_NORMAL].push(tx.normal.unwrap_or(TextureSet::FLAT_NORMAL));
            t.tex[TEX_OCCLUSION].push(white(tx.occlusion));
            t.tex[TEX_EMISSIVE].push(white(tx.emissive));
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
