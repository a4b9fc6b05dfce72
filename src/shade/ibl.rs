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
//! specular = prefiltered(d, lod = roughness·(N−1)) · E · comp,  d = dominant(r) or r
//!            ([`IblDirection`], `--ibl-direction`)
//! diffuse  = c_diff · irradiance(n)/π · (1 − E·comp)
//! + Σ_k cap_light_k                        only with `--ibl-lights N` ([`cap_lights8`]):
//!            the map's brightest regions, taken out of the prefiltered cube
//!            (`crate::env::lights`), as specular from cap lights with the exact BRDF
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
use crate::brdf::{self, BrdfParams, BrdfParams8, Geometry, KMode, MIN_NV, Surface8, shading_nv};
use crate::env::lights::CapLight;
use crate::env::{EnvMap, Ibl};
use crate::scene::IblDirection;
use crate::simd::{F8, V3x8, select, splat};
use glam::{DVec3, Vec3};

impl Ibl {
    /// The IBL contribution (diffuse + specular, split sum, multiscatter if on) for 8 pixels:
    /// outgoing radiance toward v. `nv` is the clamped n·v ([`crate::brdf::shading_nv8`]).
    pub fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8 {
        let r = lookup_dir8(self.settings().direction, n, v, p.alpha);
        let (a, b) = self.dfg8(nv, p.roughness);
        let spec = self.specular8(r, p.roughness);
        let irr = self.irradiance8(n);
        let out = self.combine8(p, (a, b), spec, irr);
        if self.lights().is_empty() {
            return out;
        }
        let add = cap_lights8(self.lights(), p, n, v, self.settings().geometry);
        let sum = out + add;
        // No NaN leaves the shader (as in combine8).
        V3x8::new(
            select(sum.x.simd_eq(sum.x), sum.x, F8::ZERO),
            select(sum.y.simd_eq(sum.y), sum.y, F8::ZERO),
            select(sum.z.simd_eq(sum.z), sum.z, F8::ZERO),
        )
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
        let r = lookup_dir(self.settings().direction, n, v, p.alpha);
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
        let out = Vec3::new(
            chan(p.f0.x, p.diffuse.x, spec.x, irr.x),
            chan(p.f0.y, p.diffuse.y, spec.y, irr.y),
            chan(p.f0.z, p.diffuse.z, spec.z, irr.z),
        );
        if self.lights().is_empty() {
            return out;
        }
        let sum = out + cap_lights(self.lights(), p, n, v, self.settings().geometry);
        Vec3::select(sum.cmpeq(sum), sum, Vec3::ZERO)
    }

    /// [`Self::shade`] in f64 (the oracle of both).
    pub fn shade_f64(&self, p: &BrdfParams, n: DVec3, v: DVec3) -> DVec3 {
        let ndv = n.dot(v);
        let nv = ndv.abs().max(MIN_NV as f64);
        let r = lookup_dir_f64(self.settings().direction, n, v, p.alpha as f64);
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
        ) + cap_lights_f64(self.lights(), p, n, v, self.settings().geometry)
    }
}

/// The specular the bright-region lights of [`crate::env::lights`] add (their diffuse
/// stays in the irradiance, which is built from the whole map): per light, the GGX
/// specular × n·l at the *representative point* — the direction on the cap closest to the
/// mirror direction r (Karis 2013, "Real Shading in Unreal Engine 4", sphere lights) — ×
/// the cap's ∫L dω, × the energy normalisation (α/α′)² with α′ = [`widened_alpha`]
/// for the cap's angular radius ρ. The BRDF is the image light's (k = α/2 for
/// Schlick-GGX), zero where n·l ≤ 0: the horizon and the lobe's stretch at grazing view
/// come from the real n and v, which is what the split sum's round lobe misses.
pub fn cap_lights(lights: &[CapLight], p: &BrdfParams, n: Vec3, v: Vec3, g: Geometry) -> Vec3 {
    let spec = BrdfParams {
        diffuse: Vec3::ZERO,
        ..*p
    };
    let r = n * (2.0 * n.dot(v)) - v;
    let mut out = Vec3::ZERO;
    for c in lights {
        let cd = r.dot(c.dir);
        let perp = (r - c.dir * cd).normalize_or_zero();
        let l = if cd >= c.cos_r {
            r
        } else {
            (c.dir * c.cos_r + perp * c.sin_r).normalize_or_zero()
        };
        let a2 = widened_alpha(p.alpha, n.dot(v), c.cos_r, c.sin_r);
        let norm = (p.alpha / a2) * (p.alpha / a2) * horizon_fraction(n.dot(c.dir), c.sin_r);
        out += brdf::eval_cos(&spec, n, v, l, g, KMode::Ibl) * c.power * norm;
    }
    out
}

/// The widening of the lobe by a cap light of angular radius ρ, added in quadrature:
/// α′² = α² + (κ tan ρ)² / (n·v) with κ = ½. A cap of radius ρ around the mirror direction
/// is, in half-vector space, an ellipse of radii ρ/2 and ρ/(2 v·h) (v·h = n·v there), so
/// its area-equivalent round width is κ tan ρ / √(n·v). It is exact at both limits: a
/// point-like cap (ρ ≪ α) leaves α′ = α, and a mirror (α ≪ ρ) sees the cap's radiance L,
/// since there the value is F·L·Ω / (4π α′² n·v) → F·L. The linear form α′ = α + κ tan ρ it
/// replaces was fitted to κ = ¼ on `textured`'s floor (roughness 0.4: cap part 6–9% low)
/// but gives F·L / (4κ² n·v) in the mirror limit, 4× at normal view and more at grazing:
/// polished metals seeing esplanade's sun came out far too bright (relMSE 0.022 → 17.65 with
/// `--quality high`, bench of 2026-12-25). Both forms against the cap integrated
/// numerically: `examples/cap_widening.rs`, docs/accuracy-grazing.md; test
/// `cap_light_widening_against_the_integrated_cap`.
pub const KAPPA: f32 = 0.5;

/// α′ of [`KAPPA`] for a cap with the given cos and sin of its radius, seen at `nv` = n·v
/// (clamped to [`brdf::MIN_NV`], 1): √(α² + (κ tan ρ)² / n·v), at most 1.
#[inline]
pub fn widened_alpha(alpha: f32, nv: f32, cos_r: f32, sin_r: f32) -> f32 {
    let w = KAPPA * sin_r / cos_r.max(0.05);
    let nv = nv.clamp(brdf::MIN_NV, 1.0);
    (alpha * alpha + w * w / nv).sqrt().min(1.0)
}

/// The fraction of a cap light above the surface's horizon: the cap as a disc of radius
/// sin ρ whose centre lies n·d above the horizon's great circle, its cut-off share
/// ½ + (asin x + x√(1 − x²))/π (x = n·d / sin ρ) approximated by the smoothstep
/// ½ + x(3 − x²)/4 (within 0.04). A cap wholly above keeps all its power, one wholly below
/// none; the soft box of `studio` sits on the horizon and is cut in half on a floor.
#[inline]
pub fn horizon_fraction(nd: f32, sin_r: f32) -> f32 {
    let x = (nd / sin_r.max(1e-4)).clamp(-1.0, 1.0);
    0.5 + 0.25 * x * (3.0 - x * x)
}

/// [`horizon_fraction`], 8 lanes.
#[inline(always)]
pub fn horizon_fraction8(nd: F8, sin_r: f32) -> F8 {
    let x = (nd * splat(1.0 / sin_r.max(1e-4)))
        .max(-F8::ONE)
        .min(F8::ONE);
    splat(0.5) + splat(0.25) * x * (splat(3.0) - x * x)
}

/// [`cap_lights`], 8 lanes.
pub fn cap_lights8(lights: &[CapLight], p: &BrdfParams8, n: V3x8, v: V3x8, g: Geometry) -> V3x8 {
    let spec = BrdfParams8 {
        diffuse: V3x8::zero(),
        ..*p
    };
    let surf = Surface8::image_light(n, v, &spec, g);
    let r = n * (splat(2.0) * n.dot(v)) - v;
    let nv = n.dot(v).max(splat(brdf::MIN_NV)).min(F8::ONE);
    let mut out = V3x8::zero();
    for c in lights {
        let d = V3x8::splat(c.dir);
        let cd = r.dot(d);
        let perp = (r - d * cd).normalize_or_zero();
        let edge = (d * splat(c.cos_r) + perp * splat(c.sin_r)).normalize_or_zero();
        let inside = cd.simd_ge(splat(c.cos_r));
        let l = V3x8::new(
            select(inside, r.x, edge.x),
            select(inside, r.y, edge.y),
            select(inside, r.z, edge.z),
        );
        let w = KAPPA * c.sin_r / c.cos_r.max(0.05);
        let a2 = (p.alpha * p.alpha + splat(w * w) / nv).sqrt().min(F8::ONE);
        let q = p.alpha / a2;
        let w = q * q * horizon_fraction8(n.dot(d), c.sin_r);
        let f = brdf::eval_cos8(&spec, &surf, l) * w;
        out += f.hadamard(V3x8::splat(c.power));
    }
    out
}

/// The f64 oracle's parameters for `p`'s specular part alone (no diffuse).
fn specular_oracle(p: &BrdfParams) -> brdf::oracle::Params {
    brdf::oracle::Params {
        f0: p.f0.as_dvec3(),
        f90: p.f90 as f64,
        diffuse: DVec3::ZERO,
        roughness: p.roughness as f64,
    }
}

/// [`cap_lights`], f64 (the oracle).
pub fn cap_lights_f64(
    lights: &[CapLight],
    p: &BrdfParams,
    n: DVec3,
    v: DVec3,
    g: Geometry,
) -> DVec3 {
    let spec = specular_oracle(p);
    let alpha = p.alpha as f64;
    let r = n * (2.0 * n.dot(v)) - v;
    let mut out = DVec3::ZERO;
    for c in lights {
        let dir = c.dir.as_dvec3();
        let (cos_r, sin_r) = (c.cos_r as f64, c.sin_r as f64);
        let cd = r.dot(dir);
        let perp = (r - dir * cd).normalize_or_zero();
        let l = if cd >= cos_r {
            r
        } else {
            (dir * cos_r + perp * sin_r).normalize_or_zero()
        };
        let w = KAPPA as f64 * sin_r / cos_r.max(0.05);
        let nv = n.dot(v).clamp(brdf::MIN_NV as f64, 1.0);
        let a2 = (alpha * alpha + w * w / nv).sqrt().min(1.0);
        let x = (n.dot(dir) / sin_r.max(1e-4)).clamp(-1.0, 1.0);
        let frac = 0.5 + 0.25 * x * (3.0 - x * x);
        let norm = (alpha / a2) * (alpha / a2) * frac;
        out += brdf::oracle::eval_cos_g(&spec, n, v, l, g, true) * c.power.as_dvec3() * norm;
    }
    out
}

/// The specular a cap of uniform radiance `radiance` (RGB) around `dir` with angular radius
/// acos `cos_r` adds, integrated numerically over a `rings` × `4·rings` polar grid of the
/// cap (midpoint rule, f64): the known answer [`cap_lights_f64`] approximates. The oracle
/// of the widening's tests and of `examples/cap_widening.rs`; not a shading path.
pub fn cap_integrated_f64(
    p: &BrdfParams,
    n: DVec3,
    v: DVec3,
    dir: DVec3,
    cos_r: f64,
    radiance: DVec3,
    rings: u32,
) -> DVec3 {
    let spec = specular_oracle(p);
    let rho = cos_r.clamp(-1.0, 1.0).acos();
    let (nt, np) = (rings.max(1), 4 * rings.max(1));
    let t = if dir.x.abs() < 0.9 {
        DVec3::X
    } else {
        DVec3::Y
    };
    let b1 = dir.cross(t).normalize();
    let b2 = dir.cross(b1);
    let (dth, dph) = (rho / nt as f64, std::f64::consts::TAU / np as f64);
    let mut sum = DVec3::ZERO;
    for i in 0..nt {
        let th = (i as f64 + 0.5) * dth;
        for j in 0..np {
            let ph = (j as f64 + 0.5) * dph;
            let l = dir * th.cos() + (b1 * ph.cos() + b2 * ph.sin()) * th.sin();
            sum += brdf::oracle::eval_cos_g(&spec, n, v, l, Geometry::SchlickGgx, true)
                * (th.sin() * dth * dph);
        }
    }
    sum * radiance
}

/// The direction the split sum reads the prefiltered radiance along, for the scene's
/// [`IblDirection`]: the mirror direction r = 2(n·v)n − v, or [`dominant_dir`] of it. (r is
/// unit for unit n and v, so `reflect` needs no normalisation.)
#[inline]
pub fn lookup_dir(d: IblDirection, n: Vec3, v: Vec3, alpha: f32) -> Vec3 {
    let r = n * (2.0 * n.dot(v)) - v;
    match d {
        IblDirection::Reflect => r,
        IblDirection::Dominant => dominant_dir(n, r, alpha),
        IblDirection::Centroid => centroid_dir(n, r, n.dot(v), alpha),
    }
}

/// [`lookup_dir`], 8 lanes (one choice for the frame, so the branch is uniform).
#[inline(always)]
pub fn lookup_dir8(d: IblDirection, n: V3x8, v: V3x8, alpha: F8) -> V3x8 {
    let r = n * (splat(2.0) * n.dot(v)) - v;
    match d {
        IblDirection::Reflect => r,
        IblDirection::Dominant => dominant_dir8(n, r, alpha),
        IblDirection::Centroid => centroid_dir8(n, r, n.dot(v), alpha),
    }
}

/// [`lookup_dir`], f64 (the oracle).
pub fn lookup_dir_f64(d: IblDirection, n: DVec3, v: DVec3, alpha: f64) -> DVec3 {
    let r = n * (2.0 * n.dot(v)) - v;
    match d {
        IblDirection::Reflect => r,
        IblDirection::Dominant => dominant_dir_f64(n, r, alpha),
        IblDirection::Centroid => centroid_dir_f64(n, r, n.dot(v), alpha),
    }
}

/// The mean direction of the specular lobe f(l, v)·(n·l) (F = 1), fitted: the dominant
/// direction's lerp factor t scaled by 1 − 0.8·α/(α + 0.3)·(1 − n·v). Why: at grazing view
/// the lobe is clipped by the horizon and weighted by n·l, so its mass sits far above r —
/// far more than [`dominant_dir`] (fitted independent of the view) moves it. The lobe's
/// mean direction, integrated numerically (Schlick-GGX, k = α/2, 6000 GGX samples per
/// point) over roughness 0.2–0.9 × n·v 0.05–0.9, lies at angles from n that this fit
/// matches within 5.0° (mean 2.0°); the dominant direction is up to 32.9° off (mean 8.4°),
/// the mirror direction up to 78°. (E.g. roughness 0.4, n·v = 0.3: mirror 72.5°, lobe mean
/// 58.4°, dominant 67.0°, this fit 59.5°.) Searched forms t·(1 − m·α/(α + c)·(1 − n·v)^p):
/// p = 1.25 is 0.2° better on average, not worth a pow. Image error in docs/performance.md.
#[inline]
pub fn centroid_dir(n: Vec3, r: Vec3, nv: f32, alpha: f32) -> Vec3 {
    let s = 1.0 - alpha;
    let g = 1.0 - 0.8 * alpha / (alpha + 0.3) * (1.0 - nv.clamp(0.0, 1.0));
    n.lerp(r, s * (s.sqrt() + alpha) * g).normalize_or_zero()
}

/// [`centroid_dir`], 8 lanes.
#[inline(always)]
pub fn centroid_dir8(n: V3x8, r: V3x8, nv: F8, alpha: F8) -> V3x8 {
    let s = F8::ONE - alpha;
    let w = splat(0.8) * alpha / (alpha + splat(0.3));
    let g = F8::ONE - w * (F8::ONE - nv.max(F8::ZERO).min(F8::ONE));
    let t = s * (s.sqrt() + alpha) * g;
    (n + (r - n) * t).normalize_or_zero()
}

/// [`centroid_dir`], f64.
pub fn centroid_dir_f64(n: DVec3, r: DVec3, nv: f64, alpha: f64) -> DVec3 {
    let s = 1.0 - alpha;
    let g = 1.0 - 0.8 * alpha / (alpha + 0.3) * (1.0 - nv.clamp(0.0, 1.0));
    n.lerp(r, s * (s.sqrt() + alpha) * g).normalize_or_zero()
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
