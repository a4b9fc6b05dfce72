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
//! No NaN or Inf leaves this module: a lane whose result is not finite is written as 0
//! (and counted by the stress tests, which expect the count to stay 0).

pub mod brdf;
pub mod ibl_mc;
pub mod lights;
pub mod tile_lights;

use crate::raster::setup::ShadeTri;
use crate::scene::{Light, Material};
use crate::simd::{F8, V3x8, gather_with, gather8, iota8, select, splat};
use brdf::{BrdfParams8, Surface8};
use glam::Vec3;

/// Marks a pixel no triangle covers.
pub const NO_TRIANGLE: u32 = u32::MAX;

/// What the shader writes: the lit image, or one of the debug views (false colours in
/// [0, 1], to be resolved without exposure or tone mapping).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DebugView {
    #[default]
    Off,
    /// World normal × ½ + ½.
    Normals,
    BaseColor,
    Roughness,
    Metallic,
    /// 1 / (1 + distance / 4): near is bright.
    Depth,
    /// Fragments rasterized per pixel (before the depth test): 0 black, 1 blue, 2 green,
    /// 3 yellow, 4 and more red.
    Overdraw,
    /// The lit image with the 64×64 tile grid drawn over it; tiles no triangle touches
    /// are tinted.
    Tiles,
}

impl DebugView {
    pub const ALL: [DebugView; 8] = [
        DebugView::Off,
        DebugView::Normals,
        DebugView::BaseColor,
        DebugView::Roughness,
        DebugView::Metallic,
        DebugView::Depth,
        DebugView::Overdraw,
        DebugView::Tiles,
    ];
    pub fn name(self) -> &'static str {
        match self {
            DebugView::Off => "off",
            DebugView::Normals => "normals",
            DebugView::BaseColor => "base-color",
            DebugView::Roughness => "roughness",
            DebugView::Metallic => "metallic",
            DebugView::Depth => "depth",
            DebugView::Overdraw => "overdraw",
            DebugView::Tiles => "tiles",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == s)
    }
    /// True for the false-colour views (resolved without exposure and tone mapping).
    pub fn is_false_colour(self) -> bool {
        !matches!(self, DebugView::Off | DebugView::Tiles)
    }
    /// Colour of an overdraw count.
    pub fn overdraw_colour(count: u32) -> Vec3 {
        match count {
            0 => Vec3::ZERO,
            1 => Vec3::new(0.1, 0.2, 1.0),
            2 => Vec3::new(0.1, 0.9, 0.2),
            3 => Vec3::new(1.0, 0.9, 0.1),
            _ => Vec3::new(1.0, 0.1, 0.1),
        }
    }
}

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
}

impl MaterialTable {
    pub fn new(materials: &[Material]) -> Self {
        let mut t = Self::default();
        for m in materials {
            let p = m.brdf();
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
        }
        t
    }

    /// Per-lane material constants. When all 8 lanes share one material (most spans: a
    /// material covers whole objects) the constants are broadcast instead of gathered —
    /// 11 broadcasts instead of 11 × 8 loads.
    #[inline(always)]
    fn gather(&self, idx: [u32; 8]) -> (BrdfParams8, V3x8) {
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

/// Image-based lighting as the shader sees it (implemented by `env::ibl::Ibl`).
pub trait ImageLight: Sync {
    /// Outgoing radiance towards `v` from the environment, for 8 pixels.
    fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8;
    /// Radiance seen along the unit directions `d` (the background).
    fn background8(&self, d: V3x8) -> V3x8;
    /// The cleaned equirectangular map (what the importance-sampled mode integrates).
    fn env_map(&self) -> &crate::env::EnvMap;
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
    pub lights: &'a [Light],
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
}

/// The shader variants compiled (const generics): each drops the code a scene does not
/// need. `Variant::ALL_ON` is what runs when specialisation is switched off.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Variant {
    /// Punctual-light loop.
    pub lights: bool,
    /// Image-light call.
    pub ibl: bool,
}

impl Variant {
    pub const ALL_ON: Variant = Variant {
        lights: true,
        ibl: true,
    };
    /// The leanest variant that renders this frame exactly.
    pub fn for_frame(lights: &[Light], ibl: Option<&dyn ImageLight>, env_lighting: bool) -> Self {
        Variant {
            lights: !lights.is_empty(),
            ibl: ibl.is_some() && env_lighting,
        }
    }
    pub fn name(self) -> &'static str {
        match (self.lights, self.ibl) {
            (true, true) => "lights+ibl",
            (true, false) => "lights",
            (false, true) => "ibl",
            (false, false) => "emission",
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
    pub fn shade8(
        &self,
        tris: &[ShadeTri],
        ids: [u32; 8],
        depth: F8,
        x: u32,
        y: u32,
        lights: &[u16],
    ) -> V3x8 {
        match (self.variant.lights, self.variant.ibl) {
            (true, true) => self.shade8_v::<true, true>(tris, ids, depth, x, y, lights),
            (true, false) => self.shade8_v::<true, false>(tris, ids, depth, x, y, lights),
            (false, true) => self.shade8_v::<false, true>(tris, ids, depth, x, y, lights),
            (false, false) => self.shade8_v::<false, false>(tris, ids, depth, x, y, lights),
        }
    }

    #[inline(always)]
    fn shade8_v<const LIGHTS: bool, const IBL: bool>(
        &self,
        tris: &[ShadeTri],
        ids: [u32; 8],
        depth: F8,
        x: u32,
        y: u32,
        lights: &[u16],
    ) -> V3x8 {
        let ray = self.ray8(x, y);
        let bg_bits = ids
            .iter()
            .enumerate()
            .fold(0u32, |m, (i, &id)| m | ((id == NO_TRIANGLE) as u32) << i);
        if bg_bits == 0xFF {
            return self.background8(ray);
        }
        // Background lanes borrow a valid lane's triangle so every gather is in bounds and
        // the math stays finite; their result is replaced below.
        let fill = ids[(!bg_bits).trailing_zeros() as usize];
        let idx = ids.map(|i| if i == NO_TRIANGLE { fill } else { i });

        let sx = splat(x as f32 + 0.5) + iota8();
        let sy = splat(y as f32 + 0.5);
        let [m0x, m0y, m0z, m1x, m1y, m1z, m2x, m2y, m2z] = gather_with(tris, idx, |t| {
            [
                t.m[0].x, t.m[0].y, t.m[0].z, t.m[1].x, t.m[1].y, t.m[1].z, t.m[2].x, t.m[2].y,
                t.m[2].z,
            ]
        });
        let u0 = m0x.mul_add(sx, m0y.mul_add(sy, m0z));
        let u1 = m1x.mul_add(sx, m1y.mul_add(sy, m1z));
        let u2 = m2x.mul_add(sx, m2y.mul_add(sy, m2z));
        let inv = F8::ONE / (u0 + u1 + u2);
        let (b0, b1, b2) = (u0 * inv, u1 * inv, u2 * inv);
        let [n0x, n0y, n0z, n1x, n1y, n1z, n2x, n2y, n2z] = gather_with(tris, idx, |t| {
            [
                t.n[0].x, t.n[0].y, t.n[0].z, t.n[1].x, t.n[1].y, t.n[1].z, t.n[2].x, t.n[2].y,
                t.n[2].z,
            ]
        });
        let n = V3x8::new(
            n0x.mul_add(b0, n1x.mul_add(b1, n2x * b2)),
            n0y.mul_add(b0, n1y.mul_add(b1, n2y * b2)),
            n0z.mul_add(b0, n1z.mul_add(b1, n2z * b2)),
        )
        .normalize_or_zero();
        let mat = gather_with(tris, idx, |t| [f32::from_bits(t.material)]);
        let mat_idx = mat[0].to_array().map(f32::to_bits);

        // World position from depth: distance along forward = near / (z/w).
        let dist = splat(self.near) / depth.max(splat(1e-30));
        let p = V3x8::splat(self.eye) + ray * dist;
        let v = (-ray).normalize_or_zero();

        if self.debug.is_false_colour() && self.debug != DebugView::Overdraw {
            let c = self.debug_colour(n, mat_idx, dist);
            return V3x8::select(crate::simd::mask_from_bits(bg_bits), V3x8::zero(), c);
        }
        let (params, emissive) = self.materials.gather(mat_idx);
        let surf = Surface8::new(n, v, &params);
        let mut c = emissive;
        if LIGHTS {
            for &li in lights {
                let light = &self.lights[li as usize];
                let (l, falloff) = lights::incident8(light, p);
                let f = brdf::eval_cos8(&params, &surf, l);
                c += f.hadamard(V3x8::splat(light.radiance)) * falloff;
            }
        }
        if let (true, Some(ibl), true) = (IBL, self.environment, self.env_lighting) {
            c += match &self.mc {
                Some(mc) => {
                    let row = y * self.width + x;
                    mc.shade8(&params, n, v, std::array::from_fn(|i| row + i as u32))
                }
                None => ibl.shade8(&params, n, v, surf.nv),
            };
        }
        let c = finite_or_zero(c);
        if bg_bits != 0 {
            let bg_mask = crate::simd::mask_from_bits(bg_bits);
            return V3x8::select(bg_mask, self.background8(ray), c);
        }
        c
    }
}

impl ShadeCtx<'_> {
    /// The false colour of a debug view for 8 lanes.
    fn debug_colour(&self, n: V3x8, mat: [u32; 8], dist: F8) -> V3x8 {
        let m = &self.materials;
        let half = splat(0.5);
        match self.debug {
            DebugView::Normals => V3x8::new(
                n.x.mul_add(half, half),
                n.y.mul_add(half, half),
                n.z.mul_add(half, half),
            ),
            DebugView::BaseColor => V3x8::new(
                gather8(&m.base[0], mat),
                gather8(&m.base[1], mat),
                gather8(&m.base[2], mat),
            ),
            DebugView::Roughness => {
                let r = gather8(&m.roughness, mat);
                V3x8::new(r, r, r)
            }
            DebugView::Metallic => {
                let r = gather8(&m.metallic, mat);
                V3x8::new(r, r, r)
            }
            _ => {
                let d = F8::ONE / dist.mul_add(splat(0.25), F8::ONE);
                V3x8::new(d, d, d)
            }
        }
    }
}

/// Make radiance safe to store: NaN → 0, negative → 0, +Inf → f32::MAX (an overflowing
/// light stays the brightest value, not black).
#[inline(always)]
pub fn finite_or_zero(c: V3x8) -> V3x8 {
    let f = |x: F8| select(x.is_nan(), F8::ZERO, x.max(F8::ZERO).min(splat(f32::MAX)));
    V3x8::new(f(c.x), f(c.y), f(c.z))
}
