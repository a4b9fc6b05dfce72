//! Importance-sampled image light: per-pixel Monte Carlo integration of the environment
//! with the same BRDF, in the 8-wide shader — the slow, accurate end of the time/error curve.
//!
//! Takes: the cleaned equirectangular map (the one the path tracer samples), a sample
//! count, and per pixel the material, n and v. Produces: an unbiased estimate of
//! ∫ L(l) f(l, v) (n·l) dl, the integral the split sum approximates, with the image-light
//! Smith k (α/2) like the reference. It converges to the path tracer with visibility off.
//!
//! Each sample is a pair: one direction from the BRDF (the GGX lobe — normal-distribution
//! sampling reflected about h — with probability `p_spec`, else the cosine lobe) and one
//! from the environment map's own distribution (the path tracer's [`EnvDistribution`],
//! sin θ-weighted), combined with the balance heuristic. BRDF sampling alone measured
//! relMSE 16 at 1024 samples on `studio` (its small bright window makes fireflies); with
//! the environment technique the estimate converges smoothly. Random numbers are a hash of
//! (pixel, sample, seed): deterministic and independent of the thread count.
//! [`McIbl::shade`] is the scalar twin, sample for sample.

use crate::env::EnvMap;
use crate::pathtrace::sampling::EnvDistribution;
use crate::shade::brdf::{self, BrdfParams, BrdfParams8, KMode, Surface8};
use crate::simd::{F8, V3x8, select, splat};
use glam::Vec3;
use std::f32::consts::{FRAC_1_PI, TAU};
use wide::u32x8;

/// The Monte Carlo image light of a frame.
pub struct McIbl<'a> {
    pub env: &'a EnvMap,
    /// The map's sampling distribution (`None` only for a black map).
    pub dist: Option<EnvDistribution>,
    pub samples: u32,
    pub seed: u32,
}

/// The 32-bit integer hash (a "lowbias32" variant by Chris Wellons): well mixed, cheap in
/// 8 lanes.
#[inline(always)]
fn hash(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    x
}

/// [`hash`], 8 lanes.
#[inline(always)]
fn hash8(mut x: u32x8) -> u32x8 {
    x ^= x >> 16u32;
    x *= u32x8::splat(0x7feb_352d);
    x ^= x >> 15u32;
    x *= u32x8::splat(0x846c_a68b);
    x ^= x >> 16u32;
    x
}

/// Uniform [0, 1) from the top 24 bits.
#[inline(always)]
fn unit(h: u32) -> f32 {
    (h >> 8) as f32 * (1.0 / 16_777_216.0)
}

#[inline(always)]
fn unit8(h: u32x8) -> F8 {
    let top: [u32; 8] = (h >> 8u32).to_array();
    F8::from(top.map(|v| v as f32)) * splat(1.0 / 16_777_216.0)
}

/// Five uniforms for sample `k` of pixel `pixel`: lobe choice, BRDF direction (2),
/// environment direction (2).
#[inline(always)]
fn uniforms(pixel: u32, k: u32, seed: u32) -> [f32; 5] {
    let mut h = hash(pixel ^ hash(k.wrapping_mul(0x9e37_79b9) ^ seed));
    std::array::from_fn(|_| {
        let u = unit(h);
        h = hash(h);
        u
    })
}

#[inline(always)]
fn uniforms8(pixel: u32x8, k: u32, seed: u32) -> [F8; 5] {
    let mut h = hash8(pixel ^ u32x8::splat(hash(k.wrapping_mul(0x9e37_79b9) ^ seed)));
    std::array::from_fn(|_| {
        let u = unit8(h);
        h = hash8(h);
        u
    })
}

/// Probability of sampling the specular lobe: its share of a rough albedo estimate, in
/// [0.05, 1] (1 for metals, which have no diffuse lobe).
#[inline(always)]
fn p_spec(f0: Vec3, diffuse: Vec3) -> f32 {
    let lum = |c: Vec3| c.dot(Vec3::new(0.2126, 0.7152, 0.0722));
    let s = lum(f0).max(0.04);
    let d = lum(diffuse) * (1.0 - s);
    (s / (s + d)).clamp(0.05, 1.0)
}

/// Orthonormal basis around unit `n` (Duff et al. 2017, branchless).
#[inline(always)]
fn basis(n: Vec3) -> (Vec3, Vec3) {
    let s = 1.0f32.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        Vec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

#[inline(always)]
fn basis8(n: V3x8) -> (V3x8, V3x8) {
    let s = select(n.z.simd_ge(F8::ZERO), F8::ONE, -F8::ONE);
    let a = -F8::ONE / (s + n.z);
    let b = n.x * n.y * a;
    (
        V3x8::new(F8::ONE + s * n.x * n.x * a, s * b, -s * n.x),
        V3x8::new(b, s + n.y * n.y * a, -n.y),
    )
}

impl McIbl<'_> {
    /// Outgoing radiance towards `v` from the environment, estimated with `samples`
    /// samples, for pixel index `pixel` (y·width + x). Scalar twin of [`Self::shade8`].
    pub fn shade(&self, p: &BrdfParams, n: Vec3, v: Vec3, pixel: u32) -> Vec3 {
        let (t, b) = basis(n);
        let ps = p_spec(p.f0, p.diffuse);
        let a2 = p.alpha * p.alpha;
        let pdf_brdf = |l: Vec3| {
            let h = (l + v).normalize_or_zero();
            let nh = n.dot(h).clamp(0.0, 1.0);
            let ggx = brdf::ggx_d(nh, p.alpha) * nh / (4.0 * v.dot(h).abs().max(1e-7));
            ps * ggx + (1.0 - ps) * n.dot(l).max(0.0) * FRAC_1_PI
        };
        let pdf_env = |l: Vec3| self.dist.as_ref().map_or(0.0, |d| d.pdf(l));
        let mut sum = Vec3::ZERO;
        for k in 0..self.samples {
            let [u0, u1, u2, u3, u4] = uniforms(pixel, k, self.seed);
            let (sp, cp) = (TAU * u2).sin_cos();
            let lb = if u0 < ps {
                let c2 = (1.0 - u1) / (1.0 + (a2 - 1.0) * u1);
                let (ch, sh) = (c2.sqrt(), (1.0 - c2).max(0.0).sqrt());
                let h = t * (sh * cp) + b * (sh * sp) + n * ch;
                h * (2.0 * v.dot(h)) - v
            } else {
                let r = u1.sqrt();
                t * (r * cp) + b * (r * sp) + n * (1.0 - u1).max(0.0).sqrt()
            };
            let le = self
                .dist
                .as_ref()
                .and_then(|d| d.sample((u3 as f64, u4 as f64)))
                .map(|(d, _)| d);
            for l in std::iter::once(lb).chain(le) {
                if n.dot(l) <= 0.0 {
                    continue;
                }
                let pdf = pdf_brdf(l) + pdf_env(l);
                if pdf > 0.0 {
                    sum += self.env.radiance(l) * brdf::eval_cos(p, n, v, l, KMode::Ibl) / pdf;
                }
            }
        }
        sum / self.samples.max(1) as f32
    }

    /// [`Self::shade`], 8 lanes (`pixel[i]` is lane i's pixel index).
    pub fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, pixel: [u32; 8]) -> V3x8 {
        let (t, b) = basis8(n);
        let lanes = |x: V3x8| -> [Vec3; 8] { std::array::from_fn(|i| x.lane(i)) };
        let (f0, diff) = (lanes(p.f0), lanes(p.diffuse));
        let ps = F8::from(std::array::from_fn::<f32, 8, _>(|i| p_spec(f0[i], diff[i])));
        let a2 = p.alpha * p.alpha;
        // Image-light Smith k = α/2 for the BRDF evaluation, as the reference uses.
        let surf = Surface8 {
            n,
            v,
            nv: brdf::shading_nv8(n.dot(v)),
            k: p.alpha * splat(0.5),
        };
        let px = u32x8::from(pixel);
        let pdf_env8 = |l: V3x8| -> F8 {
            match &self.dist {
                Some(d) => F8::from(std::array::from_fn::<f32, 8, _>(|i| d.pdf(l.lane(i)))),
                None => F8::ZERO,
            }
        };
        let pdf_brdf8 = |l: V3x8| -> F8 {
            let hv = (l + v).normalize_or_zero();
            let nh = n.dot(hv).max(F8::ZERO).min(F8::ONE);
            let ggx =
                brdf::ggx_d8(nh, p.alpha) * nh / (splat(4.0) * v.dot(hv).abs().max(splat(1e-7)));
            ps * ggx + (F8::ONE - ps) * n.dot(l).max(F8::ZERO) * splat(FRAC_1_PI)
        };
        let mut sum = V3x8::zero();
        let add = |l: V3x8, valid: F8, sum: &mut V3x8| {
            let pdf = pdf_brdf8(l) + pdf_env8(l);
            let ok = valid & n.dot(l).simd_gt(F8::ZERO) & pdf.simd_gt(F8::ZERO);
            let w = select(ok, F8::ONE / select(ok, pdf, F8::ONE), F8::ZERO);
            let f = brdf::eval_cos8(p, &surf, l);
            *sum += self.env.radiance8(l).hadamard(f) * w;
        };
        for k in 0..self.samples {
            let [u0, u1, u2, u3, u4] = uniforms8(px, k, self.seed);
            let (sp, cp) = (splat(TAU) * u2).sin_cos();
            let c2 = (F8::ONE - u1) / a2.mul_add(u1, F8::ONE - u1);
            let (ch, sh) = (c2.sqrt(), (F8::ONE - c2).max(F8::ZERO).sqrt());
            let h = t * (sh * cp) + b * (sh * sp) + n * ch;
            let l_spec = h * (splat(2.0) * v.dot(h)) - v;
            let r = u1.sqrt();
            let l_diff = t * (r * cp) + b * (r * sp) + n * (F8::ONE - u1).max(F8::ZERO).sqrt();
            add(
                V3x8::select(u0.simd_lt(ps), l_spec, l_diff),
                F8::splat(f32::from_bits(u32::MAX)),
                &mut sum,
            );
            if let Some(d) = &self.dist {
                let (ua, ub) = (u3.to_array(), u4.to_array());
                let mut dirs = [Vec3::ZERO; 8];
                let mut valid = [0u32; 8];
                for i in 0..8 {
                    if let Some((dir, _)) = d.sample((ua[i] as f64, ub[i] as f64)) {
                        dirs[i] = dir;
                        valid[i] = u32::MAX;
                    }
                }
                add(
                    V3x8::from_lanes(dirs),
                    F8::from(valid.map(f32::from_bits)),
                    &mut sum,
                );
            }
        }
        sum * splat(1.0 / self.samples.max(1) as f32)
    }
}
