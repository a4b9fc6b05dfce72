//! Diffuse irradiance: order-2 spherical harmonics (SH9) and an optional irradiance cubemap.
//!
//! Takes: the cleaned equirect [`EnvMap`] (for SH9) or the radiance cube (for the irradiance
//! cubemap). Produces: irradiance E(n) = ∫ L(ω) max(0, n·ω) dω, so a Lambert surface of
//! albedo c reflects c·E/π.
//!
//! SH9 (Ramamoorthi & Hanrahan 2001): the radiance is projected on the 9 real SH basis
//! functions with each equirect texel weighted by its solid angle (2π/w)(π/h) sin θ, the
//! weights rescaled to sum to exactly 4π (so a constant map projects to exactly its constant
//! in band 0, up to f64 rounding), directions taken in world space (`rotation_y` applied).
//! The clamped cosine is then applied per band, Â₀ = π, Â₁ = 2π/3, Â₂ = π/4, and the
//! coefficients are stored premultiplied by Â_l and the basis constants, so evaluation is 9
//! multiply-adds per channel. SH9 keeps band ≤ 2 only: a small bright source (a sun) rings,
//! so the result is clamped at 0 and has an error of several per cent on such maps (measured
//! in `tests/env.rs`: `sh9_matches_brute_force_irradiance`). A uniform environment is stored
//! exactly: c₀ = π·L, all others 0.
//!
//! The irradiance cubemap ([`irradiance_faces`]) is the exact cosine convolution of the
//! radiance cube at a level of at most 32² per face (the sun is area-averaged into it, so
//! its energy is kept); it costs 6n²·6·32² multiply-adds to build and one bilinear lookup to
//! use, and has no ringing.

use super::EnvMap;
use super::cubemap::{FACES, Faces, texel_dir, texel_solid_angle};
use crate::simd::{F8, V3x8, splat};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::f64::consts::PI;

/// SH9 irradiance, premultiplied: E(n) = Σ c_k · b_k(n) with
/// b = (1, y, z, x, xy, yz, 3z²−1, xz, x²−y²).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sh9 {
    pub c: [Vec3; 9],
}

/// Real SH basis constants in the order of [`Sh9::c`] (Y00, Y1−1, Y10, Y11, Y2−2, Y2−1, Y20,
/// Y21, Y22) applied to the polynomials b_k.
const K: [f64; 9] = [
    0.282_094_791_773_878_1,
    0.488_602_511_902_919_9,
    0.488_602_511_902_919_9,
    0.488_602_511_902_919_9,
    1.092_548_430_592_079_2,
    1.092_548_430_592_079_2,
    0.315_391_565_252_520_05,
    1.092_548_430_592_079_2,
    0.546_274_215_296_039_6,
];
/// The clamped cosine's SH coefficients per band, per coefficient k.
const A_HAT: [f64; 9] = [
    PI,
    2.0 * PI / 3.0,
    2.0 * PI / 3.0,
    2.0 * PI / 3.0,
    PI / 4.0,
    PI / 4.0,
    PI / 4.0,
    PI / 4.0,
    PI / 4.0,
];

#[inline]
fn basis_poly(d: DVec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        1.0,
        y,
        z,
        x,
        x * y,
        y * z,
        3.0 * z * z - 1.0,
        x * z,
        x * x - y * y,
    ]
}

impl Sh9 {
    /// Exactly constant irradiance π·L (a uniform environment).
    pub fn uniform(l: Vec3) -> Self {
        let mut c = [Vec3::ZERO; 9];
        c[0] = l * std::f32::consts::PI;
        Self { c }
    }

    /// Project an equirect map (world directions) and convolve with the clamped cosine.
    pub fn from_env(env: &EnvMap) -> Self {
        if env.is_uniform() {
            return Self::uniform(env.texels[0]);
        }
        let (w, h) = (env.width, env.height);
        let (sum, wsum) = (0..h)
            .into_par_iter()
            .map(|j| {
                let v = (j as f64 + 0.5) / h as f64;
                let dw = (2.0 * PI / w as f64) * (PI / h as f64) * (v * PI).sin();
                let mut acc = [DVec3::ZERO; 9];
                for i in 0..w {
                    let u = (i as f64 + 0.5) / w as f64;
                    let d = env
                        .to_world(super::uv_to_dir(u as f32, v as f32))
                        .as_dvec3()
                        .normalize();
                    let l = env.texel(i, j).as_dvec3() * dw;
                    for (a, b) in acc.iter_mut().zip(basis_poly(d)) {
                        *a += l * b;
                    }
                }
                (acc, dw * w as f64)
            })
            .reduce(
                || ([DVec3::ZERO; 9], 0.0),
                |(mut a, wa), (b, wb)| {
                    for (x, y) in a.iter_mut().zip(b) {
                        *x += y;
                    }
                    (a, wa + wb)
                },
            );
        let norm = 4.0 * PI / wsum;
        // L_k = K_k · Σ L b_k dω; irradiance coefficient = Â · L_k · K_k (basis evaluated again).
        let c = std::array::from_fn(|k| (sum[k] * (norm * K[k] * K[k] * A_HAT[k])).as_vec3());
        Self { c }
    }

    /// Irradiance at unit normal n (clamped at 0).
    pub fn irradiance(&self, n: Vec3) -> Vec3 {
        let b = basis_poly(n.as_dvec3()).map(|x| x as f32);
        let e = self
            .c
            .iter()
            .zip(b)
            .fold(Vec3::ZERO, |e, (c, b)| e + *c * b);
        e.max(Vec3::ZERO)
    }

    /// [`Self::irradiance`] in f64 (the oracle).
    pub fn irradiance_f64(&self, n: DVec3) -> DVec3 {
        let b = basis_poly(n);
        let e = self
            .c
            .iter()
            .zip(b)
            .fold(DVec3::ZERO, |e, (c, b)| e + c.as_dvec3() * b);
        e.max(DVec3::ZERO)
    }

    /// [`Self::irradiance`], 8 lanes.
    #[inline]
    pub fn irradiance8(&self, n: V3x8) -> V3x8 {
        let (x, y, z) = (n.x, n.y, n.z);
        let b = [
            F8::ONE,
            y,
            z,
            x,
            x * y,
            y * z,
            splat(3.0) * z * z - F8::ONE,
            x * z,
            x * x - y * y,
        ];
        let e = self
            .c
            .iter()
            .zip(b)
            .fold(V3x8::zero(), |e, (c, b)| V3x8::splat(*c).mul_add(b, e));
        V3x8::new(e.x.max(F8::ZERO), e.y.max(F8::ZERO), e.z.max(F8::ZERO))
    }
}

/// Brute-force irradiance of an equirect map at normal n: Σ L max(0, n·ω) dω over all texels
/// (the test oracle of SH9).
pub fn irradiance_brute(env: &EnvMap, n: DVec3) -> DVec3 {
    if env.is_uniform() {
        return env.texels[0].as_dvec3() * PI;
    }
    let (w, h) = (env.width, env.height);
    let (mut sum, mut wsum) = (DVec3::ZERO, 0.0);
    for j in 0..h {
        let v = (j as f64 + 0.5) / h as f64;
        let dw = (2.0 * PI / w as f64) * (PI / h as f64) * (v * PI).sin();
        for i in 0..w {
            let u = (i as f64 + 0.5) / w as f64;
            let d = env
                .to_world(super::uv_to_dir(u as f32, v as f32))
                .as_dvec3()
                .normalize();
            sum += env.texel(i, j).as_dvec3() * (dw * n.dot(d).max(0.0));
            wsum += dw;
        }
    }
    sum * (4.0 * PI / wsum)
}

/// Irradiance cube of face size `size` from a radiance level `src` (exact convolution:
/// Σ L·max(0, n·l)·dω over every source texel, 8 texels at a time through
/// [`super::prefilter::cosine8`], f32 sums). Its f64 scalar twin is [`irradiance_faces_brute`].
/// It replaced a scalar f64 loop over the same 6·32² × 6·32² pairs (not timed on its own;
/// the whole cold prepare is measured in docs/performance.md, "Cold CLI").
pub fn irradiance_faces(src: &Faces, size: usize) -> Faces {
    let source = super::prefilter::Source::new(src);
    Faces::from_fn(size, |face, i, j| {
        super::prefilter::cosine8(&source, texel_dir(face, size, i, j))
    })
}

/// [`irradiance_faces`]' value at one direction `n` (unit) in f64, one texel at a time:
/// the oracle of its 8-lane sum.
pub fn irradiance_faces_brute(src: &Faces, n: DVec3) -> DVec3 {
    let m = src.size;
    let mut e = DVec3::ZERO;
    for f in 0..FACES {
        for j in 0..m {
            for i in 0..m {
                let d = texel_dir(f, m, i, j).as_dvec3();
                let c = n.dot(d);
                if c > 0.0 {
                    e += src.at(f, i, j).as_dvec3() * texel_solid_angle(m, i, j) * c;
                }
            }
        }
    }
    e
}
