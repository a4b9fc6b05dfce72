//! The split-sum image-light shader: what [`Ibl`] contributes to 8 pixels at a time, with
//! its scalar f32 twin and f64 oracle, and the [`ImageLight`] interface the tile shader calls.
//!
//! Takes: the per-lane [`BrdfParams8`], normal, view vector and clamped n·v, and the
//! prepared [`Ibl`] (lookups in `env::ibl`). Produces: outgoing radiance toward v.
//!
//! Shading (split sum, per colour channel, r = reflect(−v, n) = 2(n·v)n − v):
//!
//! ```text
//! (A, B)   = DFG(n·v, roughness)            E = F0·A + f90·B (specular directional albedo)
//! comp     = 1 + F0·(1/(A+B) − 1)  if multiscatter, else 1
//! specular = prefiltered(dominant(r), lod = roughness·(N−1)) · E · comp
//! diffuse  = c_diff · irradiance(n)/π · (1 − E·comp)
//! ```
//! The diffuse weight: the BRDF weights Lambert by (1 − F(l·h)) per light direction; under
//! image light we weight it by 1 − (the specular lobe's total directional albedo), i.e.
//! diffuse gets exactly the energy the specular lobe does not reflect. This is Filament's
//! `(1 − E)` with the multiscatter factor included, so the white furnace gives exactly 1 for
//! every F0 and roughness (a white dielectric neither gains nor loses energy); Filament's
//! plain `(1 − E)` gains E·(comp − 1) ≤ 0.04·(1/E_ss − 1)·E, up to about 2% at grazing
//! angles for F0 = 0.04. (Integrating the BRDF's own (1 − F(l·h)) Lambert weight instead
//! gives a white Lambert albedo below 1 by up to a few per cent at grazing angles; the
//! split-sum form is the one that conserves energy by construction.)
//!

use super::ImageLight;
use crate::brdf::{BrdfParams, BrdfParams8, MIN_NV, shading_nv};
use crate::env::{EnvMap, Ibl};
use crate::simd::{F8, V3x8, select, splat};
use glam::{DVec3, Vec3};

impl Ibl {
    /// The IBL contribution (diffuse + specular, split sum, multiscatter if on) for 8 pixels:
    /// outgoing radiance toward v. `nv` is the clamped n·v ([`crate::brdf::shading_nv8`]).
    pub fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8 {
        let r = dominant_dir8(n, n * (splat(2.0) * n.dot(v)) - v, p.alpha);
        let (a, b) = self.dfg8(nv, p.roughness);
        let spec = self.specular8(r, p.roughness);
        let irr = self.irradiance8(n);
        self.combine8(p, (a, b), spec, irr)
    }

    /// The split sum's last step, shared by every specular estimate of the prepared light
    /// (the split sum's prefiltered lookup, [`super::ibl_fis`]'s filtered samples): specular
    /// radiance `spec` × the DFG energy `(a, b)` (with multiscatter compensation when on),
    /// plus Lambert diffuse from irradiance `irr` weighted by the energy the specular lobe
    /// leaves. No NaN leaves it.
    pub(crate) fn combine8(
        &self,
        p: &BrdfParams8,
        (a, b): (F8, F8),
        spec: V3x8,
        irr: V3x8,
    ) -> V3x8 {
        let ms = self.settings().multiscatter;
        let inv_ess = if ms {
            F8::ONE / (a + b).max(splat(1e-4)) - F8::ONE
        } else {
            F8::ZERO
        };
        let inv_pi = splat(std::f32::consts::FRAC_1_PI);
        let fb = p.f90 * b;
        let chan = |f0: F8, c: F8, l: F8, e_irr: F8| {
            let e = f0.mul_add(a, fb);
            let comp = f0.mul_add(inv_ess, F8::ONE);
            let ec = e * comp;
            let wd = (F8::ONE - ec).max(F8::ZERO);
            let out = l.mul_add(ec, c * e_irr * inv_pi * wd);
            // No NaN leaves the shader (a NaN normal from upstream gives black, not NaN).
            select(out.simd_eq(out), out, F8::ZERO)
        };
        V3x8::new(
            chan(p.f0.x, p.diffuse.x, spec.x, irr.x),
            chan(p.f0.y, p.diffuse.y, spec.y, irr.y),
            chan(p.f0.z, p.diffuse.z, spec.z, irr.z),
        )
    }

    /// [`Self::shade8`] for one pixel (n·v clamped here).
    pub fn shade(&self, p: &BrdfParams, n: Vec3, v: Vec3) -> Vec3 {
        let ndv = n.dot(v);
        let nv = shading_nv(ndv);
        let r = dominant_dir(n, n * (2.0 * ndv) - v, p.alpha);
        let (a, b) = self.dfg(nv, p.roughness);
        let spec = self.specular(r, p.roughness);
        let irr = self.irradiance(n);
        let inv_ess = if self.settings().multiscatter {
            1.0 / (a + b).max(1e-4) - 1.0
        } else {
            0.0
        };
        let fb = p.f90 * b;
        let chan = |f0: f32, c: f32, l: f32, e_irr: f32| {
            let ec = (f0 * a + fb) * (1.0 + f0 * inv_ess);
            let out = l * ec + c * e_irr * std::f32::consts::FRAC_1_PI * (1.0 - ec).max(0.0);
            if out.is_nan() { 0.0 } else { out }
        };
        Vec3::new(
            chan(p.f0.x, p.diffuse.x, spec.x, irr.x),
            chan(p.f0.y, p.diffuse.y, spec.y, irr.y),
            chan(p.f0.z, p.diffuse.z, spec.z, irr.z),
        )
    }

    /// [`Self::shade`] in f64 (the oracle of both).
    pub fn shade_f64(&self, p: &BrdfParams, n: DVec3, v: DVec3) -> DVec3 {
        let ndv = n.dot(v);
        let nv = ndv.abs().max(MIN_NV as f64);
        let r = dominant_dir_f64(n, n * (2.0 * ndv) - v, p.alpha as f64);
        let rough = p.roughness as f64;
        let (a, b) = self.dfg_f64(nv, rough);
        let spec = self.specular_f64(r, rough);
        let irr = self.irradiance_f64(n);
        let inv_ess = if self.settings().multiscatter {
            1.0 / (a + b).max(1e-4) - 1.0
        } else {
            0.0
        };
        let fb = p.f90 as f64 * b;
        let chan = |f0: f64, c: f64, l: f64, e_irr: f64| {
            let ec = (f0 * a + fb) * (1.0 + f0 * inv_ess);
            l * ec + c * e_irr / std::f64::consts::PI * (1.0 - ec).max(0.0)
        };
        let (f0, c) = (p.f0.as_dvec3(), p.diffuse.as_dvec3());
        DVec3::new(
            chan(f0.x, c.x, spec.x, irr.x),
            chan(f0.y, c.y, spec.y, irr.y),
            chan(f0.z, c.z, spec.z, irr.z),
        )
    }
}

/// The lookup direction of the prefiltered radiance: the mirror direction r pulled towards
/// n as the surface gets rough (Filament's "dominant direction", after Lagarde &
/// de Rousiers 2014): s = 1 − α, d = normalize(mix(n, r, s·(√s + α))). The split sum
/// prefilters with n = v = r; a rough lobe at grazing view peaks between r and n. Measured
/// on `spheres` (IBL only, 384×216, vs the 256-spp reference at pixel centres):
/// FLIP mean 0.114 → 0.096 with SH9 diffuse (0.065 with the irradiance cube).
#[inline]
pub fn dominant_dir(n: Vec3, r: Vec3, alpha: f32) -> Vec3 {
    let s = 1.0 - alpha;
    n.lerp(r, s * (s.sqrt() + alpha)).normalize_or_zero()
}

/// [`dominant_dir`], 8 lanes.
#[inline(always)]
pub fn dominant_dir8(n: V3x8, r: V3x8, alpha: F8) -> V3x8 {
    let s = F8::ONE - alpha;
    let t = s * (s.sqrt() + alpha);
    (n + (r - n) * t).normalize_or_zero()
}

/// [`dominant_dir`], f64.
pub fn dominant_dir_f64(n: DVec3, r: DVec3, alpha: f64) -> DVec3 {
    let s = 1.0 - alpha;
    n.lerp(r, s * (s.sqrt() + alpha)).normalize_or_zero()
}

impl ImageLight for Ibl {
    #[inline]
    fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8 {
        Ibl::shade8(self, p, n, v, nv)
    }
    #[inline]
    fn background8(&self, d: V3x8) -> V3x8 {
        Ibl::background8(self, d)
    }
    fn env_map(&self) -> &EnvMap {
        Ibl::env_map(self)
    }
    fn geometry(&self) -> crate::brdf::Geometry {
        self.settings().geometry
    }
    fn prepared(&self) -> Option<&Ibl> {
        Some(self)
    }
}
