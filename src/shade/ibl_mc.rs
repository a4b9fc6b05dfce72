//! Importance-sampled image light: per-pixel Monte Carlo integration of the environment
//! with the same BRDF, in the 8-wide shader — the slow, accurate end of the time/error curve.
//!
//! Takes: the cleaned equirectangular map (the one the path tracer samples), a sample
//! count, and per pixel the material, n and v. Produces: an unbiased estimate of
//! ∫ L(l) f(l, v) (n·l) dl, the integral the split sum approximates, with the scene's
//! geometry term (Schlick-GGX: the image-light k = α/2) like the reference. It converges to
//! the path tracer with visibility off.
//!
//! Each sample is a pair: one direction from the BRDF — the path tracer's own lobe mixture
//! ([`BrdfLobes`]: GGX visible normals with a Fresnel-weighted probability, else cosine) —
//! and one from the environment map's distribution ([`EnvDistribution`], sin θ-weighted),
//! combined with the balance heuristic. Measured on `studio`: BRDF sampling alone gave
//! relMSE 16 at 1024 samples (fireflies from its small window); adding the environment
//! technique fixed the window, and replacing plain NDF sampling by visible normals fixed the
//! rest — NDF sampling weights by F·G·(v·h)/((n·v)(n·h)), unbounded at silhouettes where
//! n·v → 0 (single pixels of 3·10³ at 16 samples), visible normals by G2/G1, bounded. Random numbers are a hash of
//! (pixel, sample, seed): deterministic and independent of the thread count.
//! [`McIbl::shade`] is the scalar twin, sample for sample.

use crate::brdf::sampling::{BrdfLobes, Onb, pdf_brdf, sample_brdf};
use crate::brdf::{self, BrdfParams, BrdfParams8, Geometry, KMode, Surface8};
use crate::env::EnvDistribution;
use crate::env::EnvMap;
use crate::simd::{F8, V3x8, select, splat};
use glam::{Vec2, Vec3};
use wide::u32x8;

/// The Monte Carlo image light of a frame.
pub struct McIbl<'a> {
    pub env: &'a EnvMap,
    /// The map's sampling distribution (`None` only for a black map).
    pub dist: Option<EnvDistribution>,
    pub samples: u32,
    pub seed: u32,
    /// The scene's geometry term.
    pub geometry: Geometry,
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

impl McIbl<'_> {
    /// Outgoing radiance towards `v` from the environment, estimated with `samples`
    /// samples, for pixel index `pixel` (y·width + x). Scalar twin of [`Self::shade8`].
    pub fn shade(&self, p: &BrdfParams, n: Vec3, v: Vec3, pixel: u32) -> Vec3 {
        let frame = Onb::new(n);
        let lobes = BrdfLobes::new(frame.to_local(v), p.alpha, p.f0, p.diffuse);
        let pdf_env = |l: Vec3| self.dist.as_ref().map_or(0.0, |d| d.pdf(l));
        let mut sum = Vec3::ZERO;
        for k in 0..self.samples {
            let [u0, u1, u2, u3, u4] = uniforms(pixel, k, self.seed);
            let lb = frame.to_world(sample_brdf(&lobes, u0, Vec2::new(u1, u2)));
            let le = self
                .dist
                .as_ref()
                .and_then(|d| d.sample((u3 as f64, u4 as f64)))
                .map(|(d, _)| d);
            for l in std::iter::once(lb).chain(le) {
                if n.dot(l) <= 0.0 {
                    continue;
                }
                let pdf = pdf_brdf(&lobes, frame.to_local(l)) + pdf_env(l);
                if pdf > 0.0 {
                    sum += self.env.radiance(l)
                        * brdf::eval_cos(p, n, v, l, self.geometry, KMode::Ibl)
                        / pdf;
                }
            }
        }
        sum / self.samples.max(1) as f32
    }

    /// [`Self::shade`], 8 lanes (`pixel[i]` is lane i's pixel index). Directions are drawn
    /// per lane with the path tracer's samplers; the BRDF and the map are evaluated 8-wide.
    pub fn shade8(&self, p: &BrdfParams8, n: V3x8, v: V3x8, pixel: [u32; 8]) -> V3x8 {
        let lanes = |x: V3x8| -> [Vec3; 8] { std::array::from_fn(|i| x.lane(i)) };
        let (nl, vl, f0, diff) = (lanes(n), lanes(v), lanes(p.f0), lanes(p.diffuse));
        let alpha = p.alpha.to_array();
        let frames: [Onb; 8] = std::array::from_fn(|i| Onb::new(nl[i]));
        let lobes: [BrdfLobes; 8] = std::array::from_fn(|i| {
            BrdfLobes::new(frames[i].to_local(vl[i]), alpha[i], f0[i], diff[i])
        });
        // Image-light Smith k = α/2 for Schlick-GGX, as the reference uses.
        let surf = Surface8::image_light(n, v, p, self.geometry);
        let px = u32x8::from(pixel);
        let all = F8::splat(f32::from_bits(u32::MAX));
        let mut sum = V3x8::zero();
        let add = |dirs: [Vec3; 8], valid: F8, sum: &mut V3x8| {
            let pdf = F8::from(std::array::from_fn::<f32, 8, _>(|i| {
                let env = self.dist.as_ref().map_or(0.0, |d| d.pdf(dirs[i]));
                pdf_brdf(&lobes[i], frames[i].to_local(dirs[i])) + env
            }));
            let l = V3x8::from_lanes(dirs);
            let ok = valid & n.dot(l).simd_gt(F8::ZERO) & pdf.simd_gt(F8::ZERO);
            let w = select(ok, F8::ONE / select(ok, pdf, F8::ONE), F8::ZERO);
            let f = brdf::eval_cos8(p, &surf, l);
            *sum += self.env.radiance8(l).hadamard(f) * w;
        };
        for k in 0..self.samples {
            let [u0, u1, u2, u3, u4] = uniforms8(px, k, self.seed).map(|u| u.to_array());
            let lb: [Vec3; 8] = std::array::from_fn(|i| {
                frames[i].to_world(sample_brdf(&lobes[i], u0[i], Vec2::new(u1[i], u2[i])))
            });
            add(lb, all, &mut sum);
            if let Some(d) = &self.dist {
                let mut dirs = [Vec3::ZERO; 8];
                let mut valid = [0u32; 8];
                for i in 0..8 {
                    if let Some((dir, _)) = d.sample((u3[i] as f64, u4[i] as f64)) {
                        dirs[i] = dir;
                        valid[i] = u32::MAX;
                    }
                }
                add(dirs, F8::from(valid.map(f32::from_bits)), &mut sum);
            }
        }
        sum * splat(1.0 / self.samples.max(1) as f32)
    }
}
