//! Filtered importance sampling (FIS) of the image light: the glossy mode between the split
//! sum and Monte Carlo, deterministic (no noise), a few cube lookups per pixel.
//!
//! Takes: the prepared [`Ibl`] (its DFG table, irradiance, and [`Ibl::fis_split`]: the
//! map's [`FIS_LIGHTS`] brightest regions as cap lights plus the radiance cube, full mip
//! chain, of the rest), a sample count N and per pixel the material, n and v. Produces:
//! outgoing radiance towards v, with the split sum's diffuse term and energy bookkeeping
//! but the specular integrated over the *actual* lobe for this view:
//!
//! ```text
//! h_i    = GGX visible normal for (v, α) at the fixed point u_i   (Dupuy & Benyoub 2023)
//! l_i    = reflect(−v, h_i),  pdf_i = G1(v) D(h_i) / (4 n·v)
//! lod_i  = ½ log2(Ω_s / Ω_texel),  Ω_s = 1 / (N pdf_i),  Ω_texel = 4π / (6 face²)
//! w_i    = Vis(n·v, n·l_i) (n·l_i)                 (∝ f cos / pdf without D and F)
//! spec   = Σ w_i L_rest(l_i, lod_i) / Σ w_i          (the radiance the lobe sees)
//! out    = spec · E · comp + c_diff · E_irr/π · (1 − E·comp)    (as [`Ibl::shade8`])
//!        + Σ_caps [ rep + t (Σ_j f(l_j) cos · ∫L dω / M − rep) ]
//!          l_j: the cap's M = CAP_POINTS fixed points; rep: its representative point
//!          ([`cap_lights`]); t = clamp(2α / spacing − ½, 0, 1)
//! ```
//!
//! Why this way: the split sum's prefiltered cube assumes n = v = r, so the lobe it reads
//! is round and centred on r; at grazing view the true lobe is stretched and pulled off r.
//! FIS (Křivánek & Colbert 2008) follows the true lobe with visible-normal samples and
//! hides the few-sample noise by reading each sample at the mip whose texel covers its
//! share of the lobe. On its own that was *worse* than the split sum (spheres-studio
//! 960×540 FLIP 0.0912/0.0888/0.0790 at 2/8/32 against 0.0585): `studio` keeps most of its
//! power in two small bright regions, and a fixed pattern of lobe samples hits or misses
//! them in bands (the estimator itself is consistent: within 5–12% of Monte Carlo at 1024
//! samples; a lod bias of −1/−2 did not help). Monte Carlo finds them with its environment
//! technique; here they are split off and integrated at fixed points with the exact BRDF,
//! and FIS reads only the smooth rest: 0.0484/0.0431/0.0411 (docs/accuracy-fis.md, every
//! bench scene). The pattern u_i is one fixed Hammersley set (φ stratified), the same for
//! every pixel: no noise, the same image for every thread count. Σ w L / Σ w normalises
//! the weights, so a constant map gives the split sum's white-furnace answer for any N.
//! [`FisIbl::shade`] is the scalar twin, sample for sample.

use super::ibl::{cap_lights, cap_lights8};
use crate::brdf::{self, BrdfParams, BrdfParams8, Geometry, KMode, shading_nv};
use crate::env::Ibl;
use crate::env::cubemap::CubeMips;
use crate::env::ibl::CubeTexel;
use crate::env::lights::CapLight;
use crate::scene::Quality;
use crate::simd::{F8, V3x8, select, splat};
use glam::Vec3;
use std::f32::consts::{PI, TAU};

/// Bright regions split off the map and shaded as cap lights when the scene's
/// `bright_lights` is 0 (with it set, its count is used).
pub const FIS_LIGHTS: u32 = 2;

/// Fixed directions per split-off light (measured on `spheres-studio` 960×540, FIS 8: 8
/// points FLIP 0.0431, 32 points 0.0429, one point per FIS sample 0.0431).
pub const CAP_POINTS: u32 = 8;

/// The most samples per pixel (the pattern is fixed per frame, the cost is linear in N).
pub const MAX_SAMPLES: u32 = 256;

/// The FIS image light of a frame.
pub struct FisIbl<'a> {
    pub ibl: &'a Ibl,
    /// The scene's geometry term (the image light's).
    pub geometry: Geometry,
    /// Per sample: (cos φ, sin φ, u2).
    pattern: Vec<(f32, f32, f32)>,
    /// The radiance the samples read: the map's cube, or with bright regions split off
    /// ([`Ibl::fis_split`]) the cube of the rest.
    radiance: Option<&'a CubeMips<CubeTexel>>,
    /// The split-off lights.
    lights: &'a [CapLight],
    /// Per light, its [`CAP_POINTS`] fixed directions (equal solid angle), each one's
    /// ∫L dω, and 1 / (twice their angular spacing).
    cap_points: Vec<(Vec<Vec3>, Vec3, f32)>,
    /// log2 of the texel solid angle at mip 0.
    log2_texel: f32,
    max_lod: f32,
}

/// `m` directions spread evenly (equal solid angle, a golden-angle spiral) over the cap of
/// `c`, and the ∫L dω each stands for (the cap taken as uniform).
fn cap_points(c: &CapLight, m: u32) -> (Vec<Vec3>, Vec3, f32) {
    let (t, b) = c.dir.any_orthonormal_pair();
    let golden = PI * (3.0 - 5.0f32.sqrt());
    let dirs = (0..m)
        .map(|j| {
            let ct = 1.0 - (1.0 - c.cos_r) * (j as f32 + 0.5) / m as f32;
            let st = (1.0 - ct * ct).max(0.0).sqrt();
            let (sp, cp) = (golden * j as f32).sin_cos();
            (c.dir * ct + (t * cp + b * sp) * st).normalize()
        })
        .collect();
    // Angular spacing of m points on a cap of radius ρ: √(π ρ² / m).
    let spacing = c.sin_r.asin().max(1e-4) * (PI / m as f32).sqrt();
    (dirs, c.power / m as f32, 2.0 / spacing)
}

/// Van der Corput radical inverse in base 2.
fn radical_inverse(i: u32) -> f32 {
    i.reverse_bits() as f32 * (1.0 / 4_294_967_296.0)
}

impl<'a> FisIbl<'a> {
    /// `samples` in 1..=[`MAX_SAMPLES`] (clamped).
    pub fn new(ibl: &'a Ibl, samples: u32) -> Self {
        let n = samples.clamp(1, MAX_SAMPLES);
        let pattern = (0..n)
            .map(|i| {
                let phi = TAU * (i as f32 + 0.5) / n as f32;
                let u2 = (radical_inverse(i) + 0.5 / n as f32).fract();
                (phi.cos(), phi.sin(), u2)
            })
            .collect();
        let (face, levels) = ibl.cubes().map_or((1, 1), |c| {
            (c.radiance.levels[0].size.max(1), c.radiance.levels.len())
        });
        let texel = 4.0 * PI / (6.0 * (face * face) as f32);
        let split = ibl.fis_split(FIS_LIGHTS);
        let radiance = split
            .and_then(|s| s.radiance.as_ref())
            .or(ibl.cubes().map(|c| &c.radiance));
        let lights: &[CapLight] = split.map_or(&[], |s| &s.lights);
        let cap_points = lights.iter().map(|c| cap_points(c, CAP_POINTS)).collect();
        Self {
            cap_points,
            ibl,
            geometry: ibl.settings().geometry,
            pattern,
            radiance,
            lights,
            log2_texel: texel.log2(),
            max_lod: (levels - 1) as f32,
        }
    }

    /// The split-off lights' specular: the exact BRDF summed over each cap's fixed points
    /// where the lobe is wider than their spacing, the representative point
    /// ([`cap_lights`]) where it is narrower (8 points seen in a polished metal are 8
    /// highlights: relMSE on `spheres-studio` 0.09 → 0.35 with the points alone), blended
    /// linearly in between: weight of the points clamp(2α / spacing − ½, 0, 1).
    fn lights_spec(&self, p: &BrdfParams, n: Vec3, v: Vec3) -> Vec3 {
        let spec = BrdfParams {
            diffuse: Vec3::ZERO,
            ..*p
        };
        let mut out = Vec3::ZERO;
        for (c, (dirs, w, inv)) in self.lights.iter().zip(&self.cap_points) {
            let rep = cap_lights(std::slice::from_ref(c), p, n, v, self.geometry);
            let t = (p.alpha * inv - 0.5).clamp(0.0, 1.0);
            if t == 0.0 {
                out += rep;
                continue;
            }
            let mut f = Vec3::ZERO;
            for &l in dirs {
                f += brdf::eval_cos(&spec, n, v, l, self.geometry, KMode::Ibl);
            }
            out += rep + (f * *w - rep) * t;
        }
        out
    }

    /// [`Self::lights_spec`], 8 lanes.
    fn lights_spec8(&self, p: &BrdfParams8, n: V3x8, v: V3x8) -> V3x8 {
        let spec = BrdfParams8 {
            diffuse: V3x8::zero(),
            ..*p
        };
        let surf = brdf::Surface8::image_light(n, v, &spec, self.geometry);
        let mut out = V3x8::zero();
        for (c, (dirs, w, inv)) in self.lights.iter().zip(&self.cap_points) {
            let rep = cap_lights8(std::slice::from_ref(c), p, n, v, self.geometry);
            let t = (p.alpha * splat(*inv) - splat(0.5))
                .max(F8::ZERO)
                .min(F8::ONE);
            if crate::simd::mask_bits(t.simd_gt(F8::ZERO)) == 0 {
                out += rep;
                continue;
            }
            let mut f = V3x8::zero();
            for &l in dirs {
                f += brdf::eval_cos8(&spec, &surf, V3x8::splat(l));
            }
            out += rep + (f.hadamard(V3x8::splat(*w)) - rep) * t;
        }
        out
    }

    pub fn samples(&self) -> u32 {
        self.pattern.len() as u32
    }

    /// Outgoing radiance towards `v` for one pixel; scalar twin of [`Self::shade8`].
    pub fn shade(&self, p: &BrdfParams, n: Vec3, v: Vec3) -> Vec3 {
        let Some(radiance) = self.radiance else {
            return self.ibl.shade(p, n, v);
        };
        let nv = shading_nv(n.dot(v));
        let alpha = p.alpha;
        let k = brdf::smith_k(p.roughness, KMode::Ibl);
        let gv = brdf::geometry_view(self.geometry, nv, k, alpha);
        let g1v = brdf::smith_g1(nv, alpha);
        // Frame around n (Duff et al. 2017).
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let t = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let bt = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        let vl = Vec3::new(v.dot(t), v.dot(bt), nv);
        let vs = Vec3::new(alpha * vl.x, alpha * vl.y, vl.z).normalize_or_zero();
        let n_s = self.pattern.len() as f32;
        let (mut sum, mut wsum) = (Vec3::ZERO, 0.0f32);
        for &(c, s, u2) in &self.pattern {
            let z = (1.0 - u2).mul_add(1.0 + vs.z, -vs.z);
            let st = (1.0 - z * z).max(0.0).sqrt();
            let hs = Vec3::new(st * c + vs.x, st * s + vs.y, z + vs.z);
            let h = Vec3::new(alpha * hs.x, alpha * hs.y, hs.z.max(0.0)).normalize_or_zero();
            let vh = vl.dot(h);
            let l = h * (2.0 * vh) - vl;
            let nl = l.z;
            if nl <= 0.0 {
                continue;
            }
            let w = brdf::geometry_vis_view(self.geometry, gv, nv, nl, k, alpha) * nl;
            let pdf = g1v * brdf::ggx_d(h.z, alpha) / (4.0 * nv);
            let lod =
                (0.5 * (-(pdf * n_s).max(1e-30).log2() - self.log2_texel)).clamp(0.0, self.max_lod);
            let lw = t * l.x + bt * l.y + n * l.z;
            sum += radiance.sample(lw, lod) * w;
            wsum += w;
        }
        // Every sample under the horizon: the mirror direction, at the lod of the roughness
        // (from the same cube, so split-off lights are not counted twice).
        let spec = if wsum > 0.0 {
            sum / wsum
        } else {
            radiance.sample(n * (2.0 * n.dot(v)) - v, p.roughness * self.max_lod)
        };
        let (a, b) = self.ibl.dfg(nv, p.roughness);
        let irr = self.ibl.irradiance(n);
        let inv_ess = if self.ibl.settings().multiscatter {
            1.0 / (a + b).max(1e-4) - 1.0
        } else {
            0.0
        };
        let fb = p.f90 * b;
        let chan = |f0: f32, c: f32, l: f32, e_irr: f32| {
            let ec = f0.mul_add(a, fb) * f0.mul_add(inv_ess, 1.0);
            let out = l.mul_add(
                ec,
                c * e_irr * std::f32::consts::FRAC_1_PI * (1.0 - ec).max(0.0),
            );
            if out.is_nan() { 0.0 } else { out }
        };
        let out = Vec3::new(
            chan(p.f0.x, p.diffuse.x, spec.x, irr.x),
            chan(p.f0.y, p.diffuse.y, spec.y, irr.y),
            chan(p.f0.z, p.diffuse.z, spec.z, irr.z),
        );
        if self.cap_points.is_empty() {
            return out;
        }
        let sum = out + self.lights_spec(p, n, v);
        Vec3::select(sum.cmpeq(sum), sum, Vec3::ZERO)
    }

    /// [`Self::shade`], 8 lanes (`nv` is the clamped n·v).
    pub fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, nv: F8) -> V3x8 {
        let Some(radiance) = self.radiance else {
            return self.ibl.shade8(p, n, v, nv);
        };
        let alpha = p.alpha;
        let k = p.roughness * p.roughness * splat(0.5); // smith_k(_, Ibl) = α/2
        let gv = brdf::geometry_view8(self.geometry, nv, k, alpha);
        let g1v = brdf::smith_g1_8(nv, alpha);
        let sign = select(n.z.simd_ge(F8::ZERO), F8::ONE, -F8::ONE);
        let a = -F8::ONE / (sign + n.z);
        let b = n.x * n.y * a;
        let t = V3x8::new(sign * n.x * n.x * a + F8::ONE, sign * b, -sign * n.x);
        let bt = V3x8::new(b, n.y * n.y * a + sign, -n.y);
        let (vx, vy, vz) = (v.dot(t), v.dot(bt), nv);
        let vs = V3x8::new(alpha * vx, alpha * vy, vz).normalize_or_zero();
        let n_s = splat(self.pattern.len() as f32);
        let inv_ln2 = splat(std::f32::consts::LOG2_E);
        let mut sum = V3x8::zero();
        let mut wsum = F8::ZERO;
        for &(c, s, u2) in &self.pattern {
            let z = splat(1.0 - u2).mul_add(F8::ONE + vs.z, -vs.z);
            let st = (F8::ONE - z * z).max(F8::ZERO).sqrt();
            let hs = V3x8::new(
                st.mul_add(splat(c), vs.x),
                st.mul_add(splat(s), vs.y),
                z + vs.z,
            );
            let h = V3x8::new(alpha * hs.x, alpha * hs.y, hs.z.max(F8::ZERO)).normalize_or_zero();
            let vh = vx * h.x + vy * h.y + vz * h.z;
            let two_vh = splat(2.0) * vh;
            let (lx, ly, lz) = (h.x * two_vh - vx, h.y * two_vh - vy, h.z * two_vh - vz);
            let ok = lz.simd_gt(F8::ZERO);
            if crate::simd::mask_bits(ok) == 0 {
                continue;
            }
            let nl = select(ok, lz, F8::ONE);
            let w = select(
                ok,
                brdf::geometry_vis_view8(self.geometry, gv, nv, nl, k, alpha) * nl,
                F8::ZERO,
            );
            let pdf = g1v * brdf::ggx_d8(h.z, alpha) / (splat(4.0) * nv);
            let lod = (splat(0.5)
                * (-((pdf * n_s).max(splat(1e-30)).ln() * inv_ln2) - splat(self.log2_texel)))
            .max(F8::ZERO)
            .min(splat(self.max_lod));
            let lw = t * lx + bt * ly + n * lz;
            sum = radiance.sample8(lw, lod).mul_add(w, sum);
            wsum += w;
        }
        let has = wsum.simd_gt(F8::ZERO);
        let fallback = radiance.sample8(
            n * (splat(2.0) * n.dot(v)) - v,
            p.roughness * splat(self.max_lod),
        );
        let inv_w = F8::ONE / select(has, wsum, F8::ONE);
        let spec = V3x8::select(has, sum * inv_w, fallback);
        let (a, b) = self.ibl.dfg8(nv, p.roughness);
        let irr = self.ibl.irradiance8(n);
        let out = self.ibl.combine8(p, (a, b), spec, irr);
        if self.cap_points.is_empty() {
            return out;
        }
        let sum = out + self.lights_spec8(p, n, v);
        V3x8::new(
            select(sum.x.simd_eq(sum.x), sum.x, F8::ZERO),
            select(sum.y.simd_eq(sum.y), sum.y, F8::ZERO),
            select(sum.z.simd_eq(sum.z), sum.z, F8::ZERO),
        )
    }
}

/// What a [`Quality`] preset sets; `None`: the knob keeps its default (or the scene's
/// value). Explicit flags override every field. Chosen by measurement (docs/accuracy-fis.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Preset {
    pub ibl: Option<IblMode>,
    pub msaa: Option<u32>,
    pub face_size: Option<u32>,
    pub prefilter_samples: Option<u32>,
}

impl Preset {
    /// `draft`: a 64² cube prefiltered with 256 samples (cheaper preparation of a new map,
    /// the frame as the default); `default`: nothing changed; `high`: FIS with 8 samples;
    /// `reference`: FIS at [`MAX_SAMPLES`] and 8× MSAA.
    pub fn of(q: Quality) -> Self {
        let none = Self {
            ibl: None,
            msaa: None,
            face_size: None,
            prefilter_samples: None,
        };
        match q {
            Quality::Default => none,
            Quality::Draft => Self {
                face_size: Some(64),
                prefilter_samples: Some(256),
                ..none
            },
            Quality::High => Self {
                ibl: Some(IblMode::Fis(8)),
                ..none
            },
            Quality::Reference => Self {
                ibl: Some(IblMode::Fis(MAX_SAMPLES)),
                msaa: Some(8),
                ..none
            },
        }
    }
}

/// How the image light is integrated: the quality setting `--ibl fast|fis[:N]|mc[:N]`
/// (CLI only; no TOML key yet).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IblMode {
    /// The split sum (the default).
    Fast,
    /// Filtered importance sampling with N fixed samples per pixel ([`FisIbl`]).
    Fis(u32),
    /// Monte Carlo with N random samples per pixel ([`super::ibl_mc::McIbl`]).
    Mc(u32),
}

/// Samples of `fis` without a count: the bench's "high" point (see docs/quality.md).
pub const FIS_DEFAULT_SAMPLES: u32 = 8;
/// Samples of `mc` without a count.
pub const MC_DEFAULT_SAMPLES: u32 = 64;

impl IblMode {
    /// `fast`, `fis`, `fis:N`, `mc`, `mc:N` (N ≥ 1; FIS at most [`MAX_SAMPLES`]).
    pub fn parse(s: &str) -> Result<Self, String> {
        let (name, n) = match s.split_once(':') {
            Some((a, b)) => (a, Some(b)),
            None => (s, None),
        };
        let count = |default: u32, max: u32| -> Result<u32, String> {
            match n {
                None => Ok(default),
                Some(t) => match t.trim().parse::<u32>() {
                    Ok(v) if (1..=max).contains(&v) => Ok(v),
                    _ => Err(format!(
                        "image-light mode '{s}': the sample count must be in 1..={max}"
                    )),
                },
            }
        };
        match name.trim() {
            "fast" if n.is_none() => Ok(Self::Fast),
            "fis" => count(FIS_DEFAULT_SAMPLES, MAX_SAMPLES).map(Self::Fis),
            "mc" => count(MC_DEFAULT_SAMPLES, 1 << 20).map(Self::Mc),
            _ => Err(format!(
                "unknown image-light mode '{s}' (use fast, fis, fis:N, mc or mc:N)"
            )),
        }
    }

    /// (FIS samples, MC samples) for the render options (0: off).
    pub fn samples(self) -> (u32, u32) {
        match self {
            Self::Fast => (0, 0),
            Self::Fis(n) => (n, 0),
            Self::Mc(n) => (0, n),
        }
    }

    pub fn name(self) -> String {
        match self {
            Self::Fast => "fast".into(),
            Self::Fis(n) => format!("fis:{n}"),
            Self::Mc(n) => format!("mc:{n}"),
        }
    }
}
