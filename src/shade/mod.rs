//! The pixel shader: 8 visible pixels per call, each with its own triangle and material.
//!
//! Takes: a span of 8 pixels from the visibility buffer (triangle id and depth per lane)
//! and the frame's [`ShadeCtx`]. Produces: linear RGB radiance per lane.
//!
//! Per lane it reconstructs perspective-correct barycentrics from the triangle's
//! [`ShadeTri`] matrix (so clipping never has to interpolate attributes), the world position
//! from depth and the camera ray (no position gather), the interpolated normal, and then
//! evaluates emission + Σ punctual lights (Cook-Torrance, [`brdf::eval_cos8`]) + image
//! light. Lanes of a span may belong to different triangles and materials: attributes are
//! gathered per lane, so all 8 lanes do useful work except at background pixels.
//!
//! The files: [`tile`] runs this shader over a tile's visibility buffer (light lists,
//! background spans, debug overlays); [`materials`] holds the material table it gathers
//! from; [`ibl`] is the split-sum image light, [`ibl_fis`] its filtered-importance-sampled
//! refinement and [`ibl_mc`] the Monte Carlo one;
//! [`tile_lights`] culls lights per tile; [`debug`] names the debug views.
//!
//! No NaN or Inf leaves this module: a lane whose result is not finite is written as 0
//! (and counted by the stress tests, which expect the count to stay 0).

pub mod blend;
pub mod debug;
pub mod ibl;
pub mod ibl_fis;
pub mod ibl_mc;
pub mod materials;
pub mod occlusion;
pub mod tile;
pub mod tile_lights;

pub use debug::DebugView;
pub use materials::MaterialTable;

use crate::scene::NO_TRIANGLE;
use crate::scene::slot::{
    BASE_COLOR as TEX_BASE, EMISSIVE as TEX_EMISSIVE, METALLIC_ROUGHNESS as TEX_MR,
    NORMAL as TEX_NORMAL, OCCLUSION as TEX_OCCLUSION,
};
use materials::IDENTITY_XFORM;

use crate::brdf::lights;
use crate::brdf::surface::normal_map8;
use crate::brdf::{self as brdf, BrdfParams8, Surface8};
use crate::raster::setup::ShadeTri;
use crate::scene::Light;
use crate::simd::{
    F8, V3x8, gather_rows4, gather_rows8, gather_with, gather8, iota8, select, splat,
};
use crate::texture::TexTri;
use crate::texture::TextureSet;
use glam::Vec3;

/// Flag on an entry of a tile's light list (`tile::tile_light_list`): no blocker in the
/// light's shadow map lies before any visible point of the tile
/// (`shadow::Shadows::box_lit`), so its lookups would all return 1 and are skipped. The
/// low bits hold the light's index.
pub(crate) const SHADOW_FREE: u16 = 0x8000;

/// Image-based lighting as the shader sees it (implemented by `env::ibl::Ibl`).
pub trait ImageLight: Sync {
    /// Outgoing radiance towards `v` from the environment, for 8 pixels.
    fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8;
    /// Radiance seen along the unit directions `d` (the background).
    fn background8(&self, d: V3x8) -> V3x8;
    /// The cleaned equirectangular map (what the importance-sampled mode integrates).
    fn env_map(&self) -> &crate::env::EnvMap;
    /// The geometry term the image light was prepared for (its DFG table); a frame's
    /// scene must use the same one.
    fn geometry(&self) -> brdf::Geometry;
    /// The prepared split-sum data, when this image light has it (what [`ibl_fis`] reads).
    fn prepared(&self) -> Option<&crate::env::Ibl> {
        None
    }
}

/// What the shader needs for a frame.
pub struct ShadeCtx<'a> {
    pub width: u32,
    pub height: u32,
    pub eye: Vec3,
    /// Camera forward (unit), and right/up scaled so that the ray through NDC (x, y) is
    /// `forward + right·x + up·y` (unit forward component: its length along forward is 1).
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub near: f32,
    pub materials: MaterialTable,
    /// The scene's textures (read by the textured variant only).
    pub textures: &'a TextureSet,
    /// Some mesh has vertex colours (the textured variant then multiplies the base colour
    /// by the interpolated colour).
    pub vertex_colors: bool,
    pub lights: &'a [Light],
    /// The scene's specular geometry term (uniform over the frame: one well-predicted
    /// branch per light evaluation).
    pub geometry: brdf::Geometry,
    pub environment: Option<&'a dyn ImageLight>,
    /// Uniform background when there is no environment map (already × intensity; black when
    /// the scene hides the background).
    pub background: Vec3,
    /// Draw the environment map as background (when `environment` is set).
    pub env_background: bool,
    /// Add image light (when `environment` is set).
    pub env_lighting: bool,
    /// Debug output instead of (or over) the lit image.
    pub debug: DebugView,
    /// The compiled shader variant this frame runs.
    pub variant: Variant,
    /// Importance-sampled image light instead of the split sum (when set).
    pub mc: Option<ibl_mc::McIbl<'a>>,
    /// The frame's shadow maps (None: no light casts a shadow; the loop is unchanged).
    pub shadows: Option<&'a crate::shadow::Shadows>,
    /// Filtered importance sampling of the prepared cube instead of the split sum (when set).
    pub fis: Option<ibl_fis::FisIbl<'a>>,
    /// Image-light occlusion (None: off or skipped; the image light is unchanged).
    pub occlusion: Option<&'a occlusion::Occlusion>,
}

/// The shader variants compiled (const generics): each drops the code a scene does not
/// need. `Variant::ALL_ON` is what runs when specialisation is switched off.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Variant {
    /// Punctual-light loop.
    pub lights: bool,
    /// Image-light call.
    pub ibl: bool,
    /// Texture fetches, normal mapping and per-pixel material constants. Not part of
    /// [`Variant::ALL_ON`]: a scene without textures renders the same with or without it
    /// (every slot would read the 1×1 defaults), so it is on exactly when the scene reads a
    /// texture.
    pub textures: bool,
}

impl Variant {
    pub const ALL_ON: Variant = Variant {
        lights: true,
        ibl: true,
        textures: false,
    };
    /// The leanest variant that renders this frame exactly.
    pub fn for_frame(
        lights: &[Light],
        ibl: Option<&dyn ImageLight>,
        env_lighting: bool,
        textured: bool,
    ) -> Self {
        Variant {
            lights: !lights.is_empty(),
            ibl: ibl.is_some() && env_lighting,
            textures: textured,
        }
    }
    pub fn name(self) -> &'static str {
        match (self.lights, self.ibl, self.textures) {
            (true, true, false) => "lights+ibl",
            (true, false, false) => "lights",
            (false, true, false) => "ibl",
            (false, false, false) => "emission",
            (true, true, true) => "lights+ibl+textures",
            (true, false, true) => "lights+textures",
            (false, true, true) => "ibl+textures",
            (false, false, true) => "emission+textures",
        }
    }
}

impl<'a> ShadeCtx<'a> {
    /// The camera ray through pixel centres (x + i + ½, y + ½), unnormalised, with unit
    /// forward component.
    #[inline(always)]
    pub fn ray8(&self, x: u32, y: u32) -> V3x8 {
        let sx = splat(x as f32 + 0.5) + iota8();
        let ndc_x = sx * splat(2.0 / self.width as f32) - F8::ONE;
        let ndc_y = splat(1.0 - 2.0 * (y as f32 + 0.5) / self.height as f32);
        V3x8::splat(self.forward) + V3x8::splat(self.right) * ndc_x + V3x8::splat(self.up) * ndc_y
    }

    /// The camera rays through the pixel centres of `pos` (per lane: the same arithmetic
    /// as [`ShadeCtx::ray8`], so a span gives the same bits either way).
    #[inline(always)]
    pub fn ray8_at(&self, pos: Pos8) -> V3x8 {
        match pos {
            Pos8::Span(x, y) => self.ray8(x, y),
            Pos8::Lanes { x: px, y: py, .. } => {
                let sx = F8::from(px.map(|x| x as f32 + 0.5));
                let ndc_x = sx * splat(2.0 / self.width as f32) - F8::ONE;
                let ndc_y = F8::from(py.map(|y| 1.0 - 2.0 * (y as f32 + 0.5) / self.height as f32));
                V3x8::splat(self.forward)
                    + V3x8::splat(self.right) * ndc_x
                    + V3x8::splat(self.up) * ndc_y
            }
        }
    }

    /// True when the background is black everywhere (no environment drawn, black colour).
    pub fn background_is_black(&self) -> bool {
        !(self.environment.is_some() && self.env_background) && self.background == Vec3::ZERO
    }

    /// Radiance of the background along 8 rays.
    #[inline(always)]
    pub fn background8(&self, ray: V3x8) -> V3x8 {
        match self.environment {
            Some(ibl) if self.env_background => ibl.background8(ray.normalize_or_zero()),
            _ => V3x8::splat(self.background),
        }
    }

    /// Shade the 8 pixels (x..x+8, y). `ids[i]` is the triangle of lane i or
    /// [`NO_TRIANGLE`]; `depth` is the visibility buffer's z/w; `lights` indexes the
    /// punctual lights that can reach this tile (see `render`'s light culling). Returns
    /// radiance per lane; background lanes get the background.
    ///
    /// Dispatches to the compiled variant for this frame ([`Variant`]): a variant without
    /// lights has no light loop, one without image light no IBL call at all.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn shade8(
        &self,
        tris: &[ShadeTri],
        tex: &[TexTri],
        ids: [u32; 8],
        depth: F8,
        x: u32,
        y: u32,
        lights: &[u16],
    ) -> V3x8 {
        self.shade8_at(tris, tex, ids, depth, Pos8::Span(x, y), lights)
    }

    /// [`ShadeCtx::shade8`] for 8 lanes at any pixels (`pos`): multisampling packs the
    /// extra (pixel, triangle) pairs of several spans into one call. Per lane the same
    /// arithmetic as a span, so a pair gets the same bits in either. Shadow maps pick their
    /// kernel rotations per span (`shadow::filter::ROTATIONS`, lane i of span (x, y) reads
    /// pixel (x + i, y)'s): [`Pos8::Lanes`] names the span whose rotations its lanes use.
    #[inline]
    pub fn shade8_at(
        &self,
        tris: &[ShadeTri],
        tex: &[TexTri],
        ids: [u32; 8],
        depth: F8,
        pos: Pos8,
        lights: &[u16],
    ) -> V3x8 {
        self.shade8_transmit(tris, tex, ids, depth, pos, lights).0
    }

    /// [`ShadeCtx::shade8_at`] and, per lane, the colour T that multiplies what is seen
    /// straight through the surface (KHR_materials_transmission, [`brdf::transmission`]):
    /// zero for lanes whose material does not transmit and for background lanes.
    #[inline]
    pub fn shade8_transmit(
        &self,
        tris: &[ShadeTri],
        tex: &[TexTri],
        ids: [u32; 8],
        depth: F8,
        pos: Pos8,
        lights: &[u16],
    ) -> (V3x8, V3x8) {
        let a = (tris, tex, ids, depth, pos, lights);
        match (self.variant.lights, self.variant.ibl, self.variant.textures) {
            (true, true, false) => self.shade8_v::<true, true, false>(a),
            (true, false, false) => self.shade8_v::<true, false, false>(a),
            (false, true, false) => self.shade8_v::<false, true, false>(a),
            (false, false, false) => self.shade8_v::<false, false, false>(a),
            (true, true, true) => self.shade8_v::<true, true, true>(a),
            (true, false, true) => self.shade8_v::<true, false, true>(a),
            (false, true, true) => self.shade8_v::<false, true, true>(a),
            (false, false, true) => self.shade8_v::<false, false, true>(a),
        }
    }

    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn shade8_v<const LIGHTS: bool, const IBL: bool, const TEX: bool>(
        &self,
        (tris, tex, ids, depth, pos, lights): (&[ShadeTri], &[TexTri], [u32; 8], F8, Pos8, &[u16]),
    ) -> (V3x8, V3x8) {
        let ray = self.ray8_at(pos);
        let (x, y) = pos.first();
        let bg_bits = ids
            .iter()
            .enumerate()
            .fold(0u32, |m, (i, &id)| m | ((id == NO_TRIANGLE) as u32) << i);
        if bg_bits == 0xFF {
            return (self.background8(ray), V3x8::zero());
        }
        // Background lanes borrow a valid lane's triangle so every gather is in bounds and
        // the math stays finite; their result is replaced below.
        let fill = ids[(!bg_bits).trailing_zeros() as usize];
        let idx = ids.map(|i| if i == NO_TRIANGLE { fill } else { i });

        let (sx, sy) = pos.centres();
        // The triangle record (barycentric matrix, vertex normals, material: 19 floats)
        // transposed into lanes as 8 + 8 + 4 fields, in registers (`simd::gather_rows8`).
        let [m0x, m0y, m0z, m1x, m1y, m1z, m2x, m2y] = gather_rows8(tris, idx, |t| {
            [
                t.m[0].x, t.m[0].y, t.m[0].z, t.m[1].x, t.m[1].y, t.m[1].z, t.m[2].x, t.m[2].y,
            ]
        });
        let [m2z, n0x, n0y, n0z, n1x, n1y, n1z, n2x] = gather_rows8(tris, idx, |t| {
            [
                t.m[2].z, t.n[0].x, t.n[0].y, t.n[0].z, t.n[1].x, t.n[1].y, t.n[1].z, t.n[2].x,
            ]
        });
        let [n2y, n2z, mat, _] = gather_rows4(tris, idx, |t| {
            [t.n[2].y, t.n[2].z, f32::from_bits(t.material), 0.0]
        });
        let u0 = m0x.mul_add(sx, m0y.mul_add(sy, m0z));
        let u1 = m1x.mul_add(sx, m1y.mul_add(sy, m1z));
        let u2 = m2x.mul_add(sx, m2y.mul_add(sy, m2z));
        let inv = F8::ONE / (u0 + u1 + u2);
        let (b0, b1, b2) = (u0 * inv, u1 * inv, u2 * inv);
        let n = V3x8::new(
            n0x.mul_add(b0, n1x.mul_add(b1, n2x * b2)),
            n0y.mul_add(b0, n1y.mul_add(b1, n2y * b2)),
            n0z.mul_add(b0, n1z.mul_add(b1, n2z * b2)),
        )
        .normalize_or_zero();
        let mat_idx = mat.to_array().map(f32::to_bits);

        // World position from depth: distance along forward = near / (z/w).
        let dist = splat(self.near) / depth.max(splat(1e-30));
        let p = V3x8::splat(self.eye) + ray * dist;
        let v = (-ray).normalize_or_zero();

        // The clear coat's normal: the interpolated one, or its own map's
        // (clearcoatNormalTexture).
        let mut n_coat = n;
        // The textured base colour and metallic (what transmission reads), when textured.
        let mut base_metal = None;
        let mut ext = Ext8::default();
        let (params, emissive, n, ao) = if TEX {
            let bary = Bary8 {
                b: [b0, b1, b2],
                dx: [m0x, m1x, m2x],
                dy: [m0y, m1y, m2y],
                inv,
            };
            let t = self.textured8(tex, idx, mat_idx, &bary, n);
            if self.debug.is_false_colour() && self.debug != DebugView::Overdraw {
                let c = self.debug_values(t.n, t.base, t.roughness, t.metallic, dist);
                let c = V3x8::select(crate::simd::mask_from_bits(bg_bits), V3x8::zero(), c);
                return (c, V3x8::zero());
            }
            base_metal = Some((t.base, t.metallic));
            ext = t.ext;
            if let Some(nc) = ext.n_coat {
                n_coat = nc;
            }
            (t.params, t.emissive, t.n, t.ao)
        } else {
            if self.debug.is_false_colour() && self.debug != DebugView::Overdraw {
                let c = self.debug_colour(n, mat_idx, dist);
                let c = V3x8::select(crate::simd::mask_from_bits(bg_bits), V3x8::zero(), c);
                return (c, V3x8::zero());
            }
            let (params, emissive) = self.materials.gather(mat_idx);
            (params, emissive, n, F8::ONE)
        };
        let surf = Surface8::new(n, v, &params, self.geometry);
        // KHR_materials_clearcoat (brdf::coat_fresnel): only spans with a coated lane pay.
        let mut coat = if self.materials.coat_any {
            self.materials.gather_coat(mat_idx)
        } else {
            None
        };
        if let Some((w, cp)) = coat.as_mut() {
            if let Some(c) = ext.coat {
                *w = c;
            }
            if let Some(r) = ext.coat_roughness {
                // As `brdf::clamp_roughness`.
                cp.roughness = select(r.is_nan(), F8::ONE, r)
                    .max(splat(brdf::MIN_ROUGHNESS))
                    .min(F8::ONE);
                cp.alpha = cp.roughness * cp.roughness;
            }
        }
        let coat_surf = coat
            .as_ref()
            .map(|(_, cp)| Surface8::new(n_coat, v, cp, self.geometry));
        let mut c_coat = V3x8::zero();
        // KHR_materials_sheen (brdf::sheen): on the (mapped) base normal, below the coat.
        let mut sheen = if self.materials.sheen_any {
            self.materials.gather_sheen(mat_idx, surf.nv)
        } else {
            None
        };
        if let (Some(sh), Some(r)) = (sheen.as_mut(), ext.sheen_roughness) {
            // sheenRoughnessTexture × the factor: α and E(n·v) at the pixel's roughness
            // (brdf::sheen::sheen_albedo_rough, the table over roughness).
            let e = brdf::sheen::sheen_albedo_rough8(r, surf.nv);
            sh.alpha = brdf::sheen::sheen_alpha8(r);
            sh.e = e.min(F8::ONE);
            sh.norm = brdf::sheen::sheen_norm8(e);
            sh.below = brdf::sheen::sheen_below_scale8(sh.color, e);
        }
        if let (Some(sh), Some(t)) = (sheen.as_mut(), ext.sheen) {
            // sheenColorTexture × the factor; what is below keeps 1 − max(colour)·E.
            sh.color = sh.color.hadamard(t);
            sh.below = brdf::sheen::sheen_below_scale8(sh.color, sh.e);
        }
        let mut c_sheen = V3x8::zero();
        let mut c = emissive;
        if LIGHTS {
            // The light loop written out once per geometry term, each with the term as a
            // constant, so the branch in `eval_cos8` folds away: one branch per span, none
            // per light (a per-light branch cost the default 1.7·10⁻³ of its instructions;
            // DESIGN.md, "Geometry term").
            macro_rules! light_loop {
                ($g:expr, $coat:expr) => {{
                    let surf = Surface8 {
                        geometry: $g,
                        ..surf
                    };
                    for &tagged in lights {
                        let li = tagged & !SHADOW_FREE;
                        let light = &self.lights[li as usize];
                        let (l, mut falloff) = lights::incident8(light, p);
                        if let Some(s) = self.shadows.filter(|_| tagged & SHADOW_FREE == 0) {
                            // Only lanes the light reaches, facing it, ask the map.
                            let lit = falloff.simd_gt(F8::ZERO) & n.dot(l).simd_gt(F8::ZERO);
                            if lit.to_bitmask() != 0 {
                                falloff *= s.visibility8(li as usize, p, n, l, x, y);
                            }
                        }
                        // No lane lit (all behind the surface or out of range): the term
                        // is exactly zero, skip the BRDF (same bits: c + 0 = c).
                        let any = n.dot(l).simd_gt(F8::ZERO) & falloff.simd_gt(F8::ZERO);
                        if any.to_bitmask() == 0 {
                            continue;
                        }
                        let f = brdf::eval_cos8(&params, &surf, l);
                        c += f.hadamard(V3x8::splat(light.radiance)) * falloff;
                        if $coat {
                            if let Some(sh) = &sheen {
                                let f = brdf::sheen::sheen_eval_cos8(sh.alpha, n, v, surf.nv, l)
                                    * sh.norm;
                                c_sheen +=
                                    sh.color.hadamard(V3x8::splat(light.radiance)) * (f * falloff);
                            }
                            if let (Some((_, cp)), Some(cs)) = (&coat, &coat_surf) {
                                let cs = Surface8 {
                                    geometry: $g,
                                    ..*cs
                                };
                                let f = brdf::eval_cos8(cp, &cs, l);
                                c_coat += f.hadamard(V3x8::splat(light.radiance)) * falloff;
                            }
                        }
                    }
                }};
            }
            use brdf::Geometry as G;
            // `true`: some lane has a coat or a sheen (the layers' per-light terms run).
            match (surf.geometry, coat.is_some() || sheen.is_some()) {
                (G::SchlickGgx, false) => light_loop!(G::SchlickGgx, false),
                (G::Smith, false) => light_loop!(G::Smith, false),
                (G::SmithCorrelated, false) => light_loop!(G::SmithCorrelated, false),
                (G::SchlickGgx, true) => light_loop!(G::SchlickGgx, true),
                (G::Smith, true) => light_loop!(G::Smith, true),
                (G::SmithCorrelated, true) => light_loop!(G::SmithCorrelated, true),
            }
        }
        if let (true, Some(ibl), true) = (IBL, self.environment, self.env_lighting) {
            let e = match (&self.mc, &self.fis) {
                (Some(mc), _) => mc.shade8(&params, n, v, pos.pixel_index(self.width)),
                (None, Some(fis)) => fis.shade8(&params, n, v, surf.nv),
                (None, None) => ibl.shade8(&params, n, v, surf.nv),
            };
            let e = match self.occlusion {
                Some(o) => o.occluded8(e, &params, &surf, p, x, y),
                None => e,
            };
            // Occlusion (textured variant; 1 otherwise) dims the image light only.
            c += if TEX { e * ao } else { e };
            // The sheen's image light: the lobe as Lambertian with albedo colour · E(n·v)
            // (brdf::sheen), i.e. the estimator with diffuse = that albedo and no specular.
            if let Some(sh) = &sheen {
                let lp = BrdfParams8 {
                    f0: V3x8::zero(),
                    f90: F8::ZERO,
                    diffuse: sh.color * sh.e,
                    roughness: F8::ONE,
                    alpha: F8::ONE,
                };
                let e = match (&self.mc, &self.fis) {
                    (Some(mc), _) => {
                        let row = y * self.width + x;
                        mc.shade8(&lp, n, v, std::array::from_fn(|i| row + i as u32))
                    }
                    (None, Some(fis)) => fis.shade8(&lp, n, v, surf.nv),
                    (None, None) => ibl.shade8(&lp, n, v, surf.nv),
                };
                c_sheen += if TEX { e * ao } else { e };
            }
            // The coat's image light: the same estimator with the coat lobe's parameters.
            if let (Some((_, cp)), Some(cs)) = (&coat, &coat_surf) {
                let e = match (&self.mc, &self.fis) {
                    (Some(mc), _) => {
                        let row = y * self.width + x;
                        mc.shade8(cp, n_coat, v, std::array::from_fn(|i| row + i as u32))
                    }
                    (None, Some(fis)) => fis.shade8(cp, n_coat, v, cs.nv),
                    (None, None) => ibl.shade8(cp, n_coat, v, cs.nv),
                };
                c_coat += if TEX { e * ao } else { e };
            }
        }
        // Layering: what is below the sheen (emission included) keeps 1 − max(colour)·E,
        // the sheen adds its lobe; then the same below the coat with its weight w.
        let c = match &sheen {
            Some(sh) => c * sh.below + c_sheen,
            None => c,
        };
        let c = match (&coat, &coat_surf) {
            (Some((cc, _)), Some(cs)) => {
                let w = *cc * brdf::coat_fresnel8(cs.nv);
                c * (F8::ONE - w) + c_coat * w
            }
            _ => c,
        };
        let c = finite_or_zero(c);
        // KHR_materials_transmission: what passes straight through, below the layers.
        let tr = match self.materials.gather_transmission_if_any(mat_idx) {
            None => V3x8::zero(),
            Some(mut tr) => {
                if let Some(th) = ext.thickness {
                    // t (× its texel) · A(thickness · texel), A per lane as the path
                    // tracer's (`brdf::transmission::attenuation`).
                    let w = gather8(&self.materials.transmission, mat_idx);
                    let w = crate::simd::lanes(ext.transmission.map_or(w, |x| w * x));
                    let th = crate::simd::lanes(th);
                    tr.tint = V3x8::from_lanes(std::array::from_fn(|i| {
                        let (c, d, t) = self.materials.volume[mat_idx[i] as usize];
                        brdf::transmission::attenuation(c, d, t * th[i]) * w[i]
                    }));
                } else if let Some(tx) = ext.transmission {
                    tr.tint = tr.tint * tx;
                }
                if let Some((f0, f90)) = ext.fresnel {
                    tr.f0 = f0;
                    tr.f90 = f90;
                }
                let (base, metal) = base_metal.unwrap_or_else(|| {
                    let m = &self.materials;
                    let b = V3x8::new(
                        gather8(&m.base[0], mat_idx),
                        gather8(&m.base[1], mat_idx),
                        gather8(&m.base[2], mat_idx),
                    );
                    (b, gather8(&m.metallic, mat_idx))
                });
                let t =
                    brdf::transmission::transmitted8(tr.tint, base, metal, tr.f0, tr.f90, surf.nv);
                let t = match &sheen {
                    Some(sh) => t * sh.below,
                    None => t,
                };
                let t = match (&coat, &coat_surf) {
                    (Some((cc, _)), Some(cs)) => t * (F8::ONE - *cc * brdf::coat_fresnel8(cs.nv)),
                    _ => t,
                };
                let t = finite_or_zero(t);
                V3x8::select(crate::simd::mask_from_bits(bg_bits), V3x8::zero(), t)
            }
        };
        if bg_bits != 0 {
            let bg_mask = crate::simd::mask_from_bits(bg_bits);
            return (V3x8::select(bg_mask, self.background8(ray), c), tr);
        }
        (c, tr)
    }
}

/// The pixels of a shader call's 8 lanes: one span (x..x+8, y), or any 8 pixels
/// (x, y per lane; multisampling's packed pairs) with `span`, the span whose per-pixel
/// shadow kernel rotations the lanes take (the caller places pixels so they match theirs).
#[derive(Clone, Copy, Debug)]
pub enum Pos8 {
    Span(u32, u32),
    Lanes {
        x: [u32; 8],
        y: [u32; 8],
        span: (u32, u32),
    },
}

impl Pos8 {
    /// Pixel centres (x + ½, y + ½) per lane.
    #[inline(always)]
    fn centres(self) -> (F8, F8) {
        match self {
            Pos8::Span(x, y) => (splat(x as f32 + 0.5) + iota8(), splat(y as f32 + 0.5)),
            Pos8::Lanes { x: px, y: py, .. } => (
                F8::from(px.map(|x| x as f32 + 0.5)),
                F8::from(py.map(|y| y as f32 + 0.5)),
            ),
        }
    }
    /// The span whose shadow kernel rotations the lanes use.
    #[inline(always)]
    fn first(self) -> (u32, u32) {
        match self {
            Pos8::Span(x, y) => (x, y),
            Pos8::Lanes { span, .. } => span,
        }
    }
    /// y · width + x per lane.
    #[inline(always)]
    fn pixel_index(self, width: u32) -> [u32; 8] {
        match self {
            Pos8::Span(x, y) => std::array::from_fn(|i| y * width + x + i as u32),
            Pos8::Lanes { x: px, y: py, .. } => std::array::from_fn(|i| py[i] * width + px[i]),
        }
    }
}

impl ShadeCtx<'_> {
    /// Alpha masking of one alpha-masked triangle over the 8 pixels (x..x+8, y): bit i set
    /// where lane i's alpha (factor × the base colour map's alpha at that pixel's uv, the
    /// level from the same analytic derivatives as shading) is at least the cutoff. Runs in
    /// the raster loop, before the depth test, so a cut-out pixel never hides what is
    /// behind it. Per lane in scalar code: only masked triangles pay for it.
    pub fn alpha_pass8(&self, tri: &ShadeTri, tex: &TexTri, x: u32, y: u32) -> u32 {
        let cutoff = self.materials.alpha_cutoff[tri.material as usize];
        let a = self.alpha8(tri, tex, x, y);
        let mut bits = 0;
        for (lane, a) in a.iter().enumerate() {
            // NaN alpha (a degenerate lane) is not covered.
            if *a >= cutoff {
                bits |= 1 << lane;
            }
        }
        bits
    }

    /// The alpha of one triangle over the 8 pixels (x..x+8, y): the material's factor × the
    /// base colour map's alpha at each pixel's uv (the mask's input in [`Self::alpha_pass8`],
    /// a blended triangle's coverage in `shade::blend`). NaN on a degenerate lane.
    pub fn alpha8(&self, tri: &ShadeTri, tex: &TexTri, x: u32, y: u32) -> [f32; 8] {
        let m = &self.materials;
        let mat = tri.material as usize;
        let base_tex = m.tex[TEX_BASE][mat];
        let xf = m.uv_xform[TEX_BASE][mat];
        let set = if m.uv_set1[TEX_BASE][mat] {
            &tex.uv1
        } else {
            &tex.uv
        };
        let map = |u: f32, v: f32, tu: f32, tv: f32| {
            glam::Vec2::new(
                xf[0].mul_add(u, xf[2].mul_add(v, tu)),
                xf[1].mul_add(u, xf[3].mul_add(v, tv)),
            )
        };
        let sy = y as f32 + 0.5;
        let (sum_x, sum_y) = (
            tri.m[0].x + tri.m[1].x + tri.m[2].x,
            tri.m[0].y + tri.m[1].y + tri.m[2].y,
        );
        let mut out = [0.0f32; 8];
        for (lane, o) in out.iter_mut().enumerate() {
            let sx = (x + lane as u32) as f32 + 0.5;
            let u = tri.m.map(|r| r.x.mul_add(sx, r.y.mul_add(sy, r.z)));
            let inv = 1.0 / (u[0] + u[1] + u[2]);
            let b = u.map(|v| v * inv);
            let db = |k: usize, mk: f32, s: f32| (mk - b[k] * s) * inv;
            let at = |w: [f32; 3]| set[0] * w[0] + set[1] * w[1] + set[2] * w[2];
            let uv = at(b);
            let dx = at(std::array::from_fn(|k| db(k, tri.m[k].x, sum_x)));
            let dy = at(std::array::from_fn(|k| db(k, tri.m[k].y, sum_y)));
            *o = m.opacity[mat]
                * self.textures.sample_alpha_grad(
                    base_tex,
                    map(uv.x, uv.y, xf[4], xf[5]),
                    map(dx.x, dx.y, 0.0, 0.0),
                    map(dy.x, dy.y, 0.0, 0.0),
                );
        }
        out
    }
}

/// Perspective-correct barycentrics of 8 pixels and what their screen derivatives need:
/// b_k = u_k / Σu with u_k = M_k·(x, y, 1), so ∂b_k/∂x = (M_kx − b_k Σ_j M_jx) / Σu.
struct Bary8 {
    b: [F8; 3],
    /// M_kx and M_ky (the matrix's first two columns).
    dx: [F8; 3],
    dy: [F8; 3],
    /// 1 / Σu.
    inv: F8,
}

impl Bary8 {
    /// ∂b/∂x and ∂b/∂y per vertex.
    #[inline(always)]
    fn derivatives(&self) -> ([F8; 3], [F8; 3]) {
        let sx = self.dx[0] + self.dx[1] + self.dx[2];
        let sy = self.dy[0] + self.dy[1] + self.dy[2];
        let d = |m: &[F8; 3], s: F8| std::array::from_fn(|k| (m[k] - self.b[k] * s) * self.inv);
        (d(&self.dx, sx), d(&self.dy, sy))
    }
}

/// What the textured path hands back: the per-pixel material, the mapped normal and the
/// occlusion (plus the raw values, for the debug views).
struct Textured8 {
    params: BrdfParams8,
    emissive: V3x8,
    n: V3x8,
    ao: F8,
    base: V3x8,
    metallic: F8,
    roughness: F8,
    ext: Ext8,
}

/// The material extensions' per-pixel values where a texture gives them (`None`: the
/// material table's constants): the coat's weight, roughness factor and mapped normal, the
/// sheen colour's texel, the transmission weight's and thickness's texels, and the
/// transmitted share's Fresnel (F0_d, f90_d) when a specular texture changes it.
#[derive(Clone, Copy, Default)]
struct Ext8 {
    coat: Option<F8>,
    coat_roughness: Option<F8>,
    n_coat: Option<V3x8>,
    sheen: Option<V3x8>,
    sheen_roughness: Option<F8>,
    transmission: Option<F8>,
    thickness: Option<F8>,
    fresnel: Option<(V3x8, F8)>,
}

/// Σ_k a_k · b_k over the three vertices.
#[inline(always)]
fn interp8(a: [F8; 3], b: &[F8; 3]) -> F8 {
    a[0].mul_add(b[0], a[1].mul_add(b[1], a[2] * b[2]))
}

impl ShadeCtx<'_> {
    /// The textured material of 8 pixels (see DESIGN.md, "Textures"): factors × texels,
    /// the tangent-space normal map, occlusion. `n` is the interpolated unit normal.
    #[inline(always)]
    fn textured8(
        &self,
        tex: &[TexTri],
        idx: [u32; 8],
        mat: [u32; 8],
        bary: &Bary8,
        n: V3x8,
    ) -> Textured8 {
        let m = &self.materials;
        let [u0, v0, u1, v1, u2, v2] = gather_with(tex, idx, |t| {
            [
                t.uv[0].x, t.uv[0].y, t.uv[1].x, t.uv[1].y, t.uv[2].x, t.uv[2].y,
            ]
        });
        let (us, vs) = ([u0, u1, u2], [v0, v1, v2]);
        let (bx, by) = bary.derivatives();
        let (u, v) = (interp8(us, &bary.b), interp8(vs, &bary.b));
        let (dudx, dvdx) = (interp8(us, &bx), interp8(vs, &bx));
        let (dudy, dvdy) = (interp8(us, &by), interp8(vs, &by));
        let uv0 = [u, v, dudx, dvdx, dudy, dvdy];
        // Texture coordinate set 1, only when some material's slot reads it.
        let uv1 = if m.uv_set1_any.iter().any(|&a| a) {
            let [u0, v0, u1, v1, u2, v2] = gather_with(tex, idx, |t| {
                [
                    t.uv1[0].x, t.uv1[0].y, t.uv1[1].x, t.uv1[1].y, t.uv1[2].x, t.uv1[2].y,
                ]
            });
            let (us, vs) = ([u0, u1, u2], [v0, v1, v2]);
            [
                interp8(us, &bary.b),
                interp8(vs, &bary.b),
                interp8(us, &bx),
                interp8(vs, &bx),
                interp8(us, &by),
                interp8(vs, &by),
            ]
        } else {
            uv0
        };
        let textures = self.textures;
        // The footprint of the last map sampled: maps of one size and wrap mode share it
        // (the texel positions and weights are computed once per span, not once per map).
        let mut last: Option<crate::texture::Footprint8> = None;
        // A slot every lane leaves untextured reads as 1 without a fetch.
        let mut sample = |slot: usize, default: u32| -> Option<V3x8> {
            let ids = mat.map(|i| m.tex[slot][i as usize]);
            if ids.iter().all(|&t| t == default) {
                return None;
            }
            // The slot's coordinate set per lane (glTF texCoord): set 0 unless a material
            // says 1; a slot off set 0 skips the shared footprint below.
            let mut on_set0 = true;
            let [u, v, dudx, dvdx, dudy, dvdy] = if m.uv_set1_any[slot] {
                let s1 = mat.map(|i| m.uv_set1[slot][i as usize]);
                if s1.iter().all(|&b| b) {
                    on_set0 = false;
                    uv1
                } else if s1.iter().any(|&b| b) {
                    on_set0 = false;
                    let bits = (0..8).fold(0, |acc, i| acc | (s1[i] as u32) << i);
                    let mask = crate::simd::mask_from_bits(bits);
                    std::array::from_fn(|k| select(mask, uv1[k], uv0[k]))
                } else {
                    uv0
                }
            } else {
                uv0
            };
            if m.uv_xform_any[slot] {
                // KHR_texture_transform: uv' = A·uv + t, derivatives A·d (per lane).
                let x = mat.map(|i| m.uv_xform[slot][i as usize]);
                if x.iter().any(|x| *x != IDENTITY_XFORM) {
                    let c = |k: usize| F8::from(x.map(|x| x[k]));
                    let (a, b, cc, d, tx, ty) = (c(0), c(1), c(2), c(3), c(4), c(5));
                    let map = |u: F8, v: F8, tu: F8, tv: F8| {
                        (
                            a.mul_add(u, cc.mul_add(v, tu)),
                            b.mul_add(u, d.mul_add(v, tv)),
                        )
                    };
                    let (u2, v2) = map(u, v, tx, ty);
                    let (ux, vx) = map(dudx, dvdx, F8::ZERO, F8::ZERO);
                    let (uy, vy) = map(dudy, dvdy, F8::ZERO, F8::ZERO);
                    return Some(textures.sample_grad8(ids, u2, v2, ux, vx, uy, vy));
                }
            }
            if !on_set0 || ids.iter().any(|&t| t != ids[0]) {
                return Some(textures.sample_grad8(ids, u, v, dudx, dvdx, dudy, dvdy));
            }
            let t = ids[0];
            let f = match last.take() {
                Some(f) if textures.fits(t, &f) => f,
                _ => textures.footprint8(t, u, v, [dudx, dvdx, dudy, dvdy]),
            };
            let c = textures.fetch8(t, &f);
            last = Some(f);
            Some(c)
        };
        let factor3 = |a: &[Vec<f32>; 3]| {
            V3x8::new(
                gather8(&a[0], mat),
                gather8(&a[1], mat),
                gather8(&a[2], mat),
            )
        };
        let mut base = factor3(&m.base);
        if let Some(t) = sample(TEX_BASE, TextureSet::WHITE) {
            base = base.hadamard(t);
        }
        if self.vertex_colors {
            let c = gather_with(tex, idx, |t| {
                [
                    t.color[0].x,
                    t.color[0].y,
                    t.color[0].z,
                    t.color[1].x,
                    t.color[1].y,
                    t.color[1].z,
                    t.color[2].x,
                    t.color[2].y,
                    t.color[2].z,
                ]
            });
            let ch = |k: usize| interp8([c[k], c[k + 3], c[k + 6]], &bary.b);
            base = base.hadamard(V3x8::new(ch(0), ch(1), ch(2)));
        }
        let mut metallic = gather8(&m.metallic, mat);
        let mut roughness = gather8(&m.roughness_factor, mat);
        if let Some(t) = sample(TEX_MR, TextureSet::WHITE) {
            metallic *= t.z;
            roughness *= t.y;
        }
        let mut emissive = factor3(&m.emissive);
        if let Some(t) = sample(TEX_EMISSIVE, TextureSet::WHITE) {
            emissive = emissive.hadamard(t);
        }
        let mut ao = F8::ONE;
        if let Some(t) = sample(TEX_OCCLUSION, TextureSet::WHITE) {
            let s = gather8(&m.occlusion_strength, mat);
            ao = s.mul_add(t.x - F8::ONE, F8::ONE);
        }
        // The tangent frame (tangent, bitangent sign) at the pixels, for the normal maps.
        let frame = || {
            let tw = gather_with(tex, idx, |t| {
                [
                    t.t[0].x, t.t[0].y, t.t[0].z, t.t[0].w, t.t[1].x, t.t[1].y, t.t[1].z, t.t[1].w,
                    t.t[2].x, t.t[2].y, t.t[2].z, t.t[2].w,
                ]
            });
            let c = |k: usize| interp8([tw[k], tw[k + 4], tw[k + 8]], &bary.b);
            let tan = V3x8::new(c(0), c(1), c(2));
            let sign = select(c(3).simd_lt(F8::ZERO), -F8::ONE, F8::ONE);
            (tan, sign)
        };
        let map_normal = |t: V3x8, (tan, sign): (V3x8, F8), scale: F8| {
            let tn = V3x8::new(
                t.x.mul_add(splat(2.0), -F8::ONE) * scale,
                t.y.mul_add(splat(2.0), -F8::ONE) * scale,
                t.z.mul_add(splat(2.0), -F8::ONE),
            );
            normal_map8(n, tan, sign, tn)
        };
        let mut nm = n;
        if let Some(t) = sample(TEX_NORMAL, TextureSet::FLAT_NORMAL) {
            nm = map_normal(t, frame(), gather8(&m.normal_scale, mat));
        }
        // The material extensions' textures, each × its factor (glTF KHR_materials_*).
        let mut ext = Ext8::default();
        let (mut spec_w, mut spec_c) = (None, None);
        if m.ext_tex_any {
            use crate::scene::slot as s;
            let w = TextureSet::WHITE;
            if let Some(t) = sample(s::CLEARCOAT, w) {
                ext.coat = Some(gather8(&m.coat, mat) * t.x);
            }
            if let Some(t) = sample(s::CLEARCOAT_ROUGHNESS, w) {
                ext.coat_roughness = Some(gather8(&m.coat_roughness_factor, mat) * t.y);
            }
            if let Some(t) = sample(s::CLEARCOAT_NORMAL, TextureSet::FLAT_NORMAL) {
                ext.n_coat = Some(map_normal(t, frame(), gather8(&m.coat_normal_scale, mat)));
            }
            ext.sheen = sample(s::SHEEN_COLOR, w);
            ext.sheen_roughness = sample(s::SHEEN_ROUGHNESS, w)
                .map(|t| gather8(&m.sheen_roughness_factor, mat) * t.x);
            spec_w = sample(s::SPECULAR, w).map(|t| t.x);
            spec_c = sample(s::SPECULAR_COLOR, w);
            ext.transmission = sample(s::TRANSMISSION, w).map(|t| t.x);
            ext.thickness = sample(s::THICKNESS, w).map(|t| t.y);
        }
        // KHR_materials_ior / _specular: the general form only when some material uses it.
        let mut params = if m.specular_any {
            let d = match spec_c {
                // min(F0_ior · colour · texel, 1), as `brdf::dielectric_f0_with`.
                Some(t) => {
                    let f = gather8(&m.f0_ior, mat);
                    let c = factor3(&m.specular_color).hadamard(t);
                    V3x8::new(
                        (f * c.x).min(F8::ONE),
                        (f * c.y).min(F8::ONE),
                        (f * c.z).min(F8::ONE),
                    )
                }
                None => factor3(&m.dielectric_f0),
            };
            let w = gather8(&m.specular, mat);
            let w = spec_w.map_or(w, |t| w * t);
            if spec_w.is_some() || spec_c.is_some() {
                // The transmitted share's Fresnel (`brdf::transmission::dielectric_fresnel`).
                let wc = w.max(F8::ZERO).min(F8::ONE);
                let f90 = (splat(16.5) * (d.x + d.y + d.z)).max(F8::ZERO).min(F8::ONE);
                ext.fresnel = Some((d * wc, f90 * wc));
            }
            BrdfParams8::new_specular8(base, metallic, roughness, d, w)
        } else {
            BrdfParams8::new8(base, metallic, roughness, gather8(&m.reflectance, mat))
        };
        // KHR_materials_transmission: the Lambert lobe keeps 1 − t.
        if m.transmission_any {
            let t = gather8(&m.transmission, mat);
            let t = ext.transmission.map_or(t, |x| t * x);
            params.diffuse = params.diffuse * (F8::ONE - t);
        }
        Textured8 {
            params,
            emissive,
            n: nm,
            ao,
            base,
            metallic,
            roughness,
            ext,
        }
    }

    /// Debug false colours from per-pixel values (the textured path's).
    fn debug_values(&self, n: V3x8, base: V3x8, rough: F8, metal: F8, dist: F8) -> V3x8 {
        let half = splat(0.5);
        match self.debug {
            DebugView::Normals => V3x8::new(
                n.x.mul_add(half, half),
                n.y.mul_add(half, half),
                n.z.mul_add(half, half),
            ),
            DebugView::BaseColor => base,
            DebugView::Roughness => V3x8::new(rough, rough, rough),
            DebugView::Metallic => V3x8::new(metal, metal, metal),
            _ => {
                let d = F8::ONE / dist.mul_add(splat(0.25), F8::ONE);
                V3x8::new(d, d, d)
            }
        }
    }

    /// The false colour of a debug view for 8 lanes, from the material table.
    fn debug_colour(&self, n: V3x8, mat: [u32; 8], dist: F8) -> V3x8 {
        let m = &self.materials;
        let base = V3x8::new(
            gather8(&m.base[0], mat),
            gather8(&m.base[1], mat),
            gather8(&m.base[2], mat),
        );
        let rough = gather8(&m.roughness, mat);
        let metal = gather8(&m.metallic, mat);
        self.debug_values(n, base, rough, metal, dist)
    }
}

/// Make radiance safe to store: NaN → 0, negative → 0, +Inf → f32::MAX (an overflowing
/// light stays the brightest value, not black).
#[inline(always)]
pub fn finite_or_zero(c: V3x8) -> V3x8 {
    let f = |x: F8| select(x.is_nan(), F8::ZERO, x.max(F8::ZERO).min(splat(f32::MAX)));
    V3x8::new(f(c.x), f(c.y), f(c.z))
}
