//! The split-sum DFG table: scale A and bias B on F0 over (n·v, roughness), and the
//! multiple-scattering energy compensation derived from it.
//!
//! Takes: a table size S (S×S texels) and a sample count. Produces: [`DfgLut`], where texel
//! (i, j) holds, for n·v = (i+½)/S and perceptual roughness r = (j+½)/S (α = r²),
//!
//! ```text
//! A = ∫ (1 − Fc) · f_spec/F · (n·l) dl,   B = ∫ Fc · f_spec/F · (n·l) dl,   Fc = (1 − v·h)⁵
//! ```
//! so the specular directional albedo is F0·A + B (Karis 2013). The geometry term G is the
//! scene's ([`Geometry`]; [`crate::env::IblSettings::geometry`]): by default Smith
//! Schlick-GGX with k = α/2, the image-light `k` of the BRDF ([`crate::brdf::KMode::Ibl`]),
//! else exact separable or height-correlated Smith-GGX — in each case the f64 oracle's
//! [`crate::brdf::oracle::geometry_g`], so the table is the exact directional albedo of the
//! BRDF the path tracer uses for environment light. Each texel is estimated in f64 with
//! `samples` GGX-importance-sampled half vectors on a Hammersley set (weight
//! G·(v·h)/((n·h)(n·v)), no noise from random seeds). Lookups are bilinear between texel
//! centres, clamped at the edges.
//!
//! Multiple scattering (Fdez-Agüera 2019 in Filament's form, documented in Filament's
//! "Energy loss in specular reflectance"): the single-scattering albedo of a white (F0 = 1)
//! surface is E_ss = A + B; the missing energy 1 − E_ss is added back by scaling the specular
//! by `1 + F0·(1/E_ss − 1)`. For F0 = 1 this restores exactly 1 (the white furnace); for
//! coloured metals it is Filament's approximation of Fdez-Agüera's F_avg·E_ms/(1 − F_avg·E_ms)
//! series (within about 1% of it for F0 ≥ 0.5 per Filament's notes); we take Filament's form
//! because it needs only A and B, already in the table.

use crate::brdf::Geometry;
use crate::brdf::sampling::{hammersley, sample_ggx_h};
use crate::simd::{F8, gather_pair2x8, gather_with, mask_bits, splat, to_u32_lanes};
use glam::DVec3;
use rayon::prelude::*;

/// (A, B) at one (n·v, roughness) by importance sampling, f64, for geometry term `g`.
pub fn integrate_dfg(nv: f64, roughness: f64, samples: u32, g: Geometry) -> (f64, f64) {
    integrate_dfg_with(nv, roughness, &half_vectors(roughness, samples), g)
}

/// The GGX-sampled half vectors of a roughness (Hammersley set of `samples` points): they do
/// not depend on n·v, so [`DfgLut::new`] draws them once per table row, not once per texel
/// (the sine, cosine and square roots were ~95% of the table's build time; same numbers).
pub fn half_vectors(roughness: f64, samples: u32) -> Vec<DVec3> {
    let alpha = roughness * roughness;
    (0..samples)
        .map(|i| sample_ggx_h(hammersley(i, samples), alpha))
        .collect()
}

/// [`integrate_dfg`] over given half vectors ([`half_vectors`] of `roughness`).
pub fn integrate_dfg_with(nv: f64, roughness: f64, hs: &[DVec3], g: Geometry) -> (f64, f64) {
    let nv = nv.clamp(crate::brdf::MIN_NV as f64, 1.0);
    // The BRDF's own G with the image-light k (α/2) for Schlick-GGX, so table and path
    // tracer share one model.
    let v = DVec3::new((1.0 - nv * nv).max(0.0).sqrt(), 0.0, nv);
    let geom = |nl: f64| crate::brdf::oracle::geometry_g(g, nl, nv, roughness, true);
    let (mut a, mut b) = (0.0, 0.0);
    for &h in hs {
        let vh = v.dot(h);
        let l = h * (2.0 * vh) - v;
        let (nl, nh) = (l.z, h.z);
        if nl > 0.0 && vh > 0.0 {
            let g_vis = geom(nl) * vh / (nh * nv);
            let fc = (1.0 - vh).powi(5);
            a += (1.0 - fc) * g_vis;
            b += fc * g_vis;
        }
    }
    let n = hs.len() as f64;
    (a / n, b / n)
}

/// The S×S table of (A, B).
#[derive(Clone, Debug, PartialEq)]
pub struct DfgLut {
    pub size: usize,
    /// (A, B) per texel, index j·S + i (i over n·v, j over roughness).
    pub ab: Vec<[f32; 2]>,
}

impl DfgLut {
    /// The table for geometry term `g`.
    pub fn new(size: usize, samples: u32, g: Geometry) -> Self {
        let size = size.max(1);
        let ab = (0..size)
            .into_par_iter()
            .flat_map_iter(|j| {
                let r = (j as f64 + 0.5) / size as f64;
                let hs = half_vectors(r, samples);
                (0..size).map(move |i| {
                    let (a, b) = integrate_dfg_with((i as f64 + 0.5) / size as f64, r, &hs, g);
                    [a as f32, b as f32]
                })
            })
            .collect();
        Self { size, ab }
    }

    #[inline]
    fn coords(&self, x: f32) -> (usize, usize, f32) {
        let s = self.size as f32;
        let p = if x.is_nan() {
            0.0
        } else {
            (x * s - 0.5).clamp(0.0, s - 1.0)
        };
        let p0 = p.floor();
        let i0 = p0 as usize;
        (i0, (i0 + 1).min(self.size - 1), p - p0)
    }

    /// (A, B) at (n·v, roughness), bilinear.
    pub fn lookup(&self, nv: f32, roughness: f32) -> (f32, f32) {
        let (i0, i1, fx) = self.coords(nv);
        let (j0, j1, fy) = self.coords(roughness);
        let t = |i: usize, j: usize| self.ab[j * self.size + i];
        let lerp =
            |p: [f32; 2], q: [f32; 2], w: f32| [p[0] + (q[0] - p[0]) * w, p[1] + (q[1] - p[1]) * w];
        let r = lerp(
            lerp(t(i0, j0), t(i1, j0), fx),
            lerp(t(i0, j1), t(i1, j1), fx),
            fy,
        );
        (r[0], r[1])
    }

    /// [`Self::lookup`] in f64 (the oracle).
    pub fn lookup_f64(&self, nv: f64, roughness: f64) -> (f64, f64) {
        let s = self.size as f64;
        let c = |x: f64| {
            let p = (x * s - 0.5).clamp(0.0, s - 1.0);
            let p0 = p.floor();
            (p0 as usize, (p0 as usize + 1).min(self.size - 1), p - p0)
        };
        let ((i0, i1, fx), (j0, j1, fy)) = (c(nv), c(roughness));
        let t = |i: usize, j: usize| {
            let v = self.ab[j * self.size + i];
            (v[0] as f64, v[1] as f64)
        };
        let lerp =
            |p: (f64, f64), q: (f64, f64), w: f64| (p.0 + (q.0 - p.0) * w, p.1 + (q.1 - p.1) * w);
        lerp(
            lerp(t(i0, j0), t(i1, j0), fx),
            lerp(t(i0, j1), t(i1, j1), fx),
            fy,
        )
    }

    /// [`Self::lookup`], 8 lanes: (A, B).
    #[inline]
    pub fn lookup8(&self, nv: F8, roughness: F8) -> (F8, F8) {
        let s = splat(self.size as f32);
        let top = splat(self.size as f32 - 1.0);
        let c = |x: F8| {
            let p = crate::simd::nan_to8(x.mul_add(s, splat(-0.5)), F8::ZERO)
                .max(F8::ZERO)
                .min(top);
            let p0 = p.floor();
            (p0, (p0 + F8::ONE).min(top), p - p0)
        };
        let ((x0, x1, fx), (y0, y1, fy)) = (c(nv), c(roughness));
        let row = |y: F8, x: F8| to_u32_lanes(y.mul_add(s, x));
        // Each row's two taps are neighbours unless x0 is the last column (x1 clamps to it):
        // then one pair load per row, else four generic gathers. Same texels either way.
        let (a00, b00, a10, b10, a01, b01, a11, b11) = if mask_bits(x0.simd_lt(top)) == 0xFF {
            let [a00, b00, a10, b10] = gather_pair2x8(&self.ab, row(y0, x0));
            let [a01, b01, a11, b11] = gather_pair2x8(&self.ab, row(y1, x0));
            (a00, b00, a10, b10, a01, b01, a11, b11)
        } else {
            let [a00, b00] = gather_with(&self.ab, row(y0, x0), |t| *t);
            let [a10, b10] = gather_with(&self.ab, row(y0, x1), |t| *t);
            let [a01, b01] = gather_with(&self.ab, row(y1, x0), |t| *t);
            let [a11, b11] = gather_with(&self.ab, row(y1, x1), |t| *t);
            (a00, b00, a10, b10, a01, b01, a11, b11)
        };
        let lerp = |p: F8, q: F8, w: F8| (q - p).mul_add(w, p);
        (
            lerp(lerp(a00, a10, fx), lerp(a01, a11, fx), fy),
            lerp(lerp(b00, b10, fx), lerp(b01, b11, fx), fy),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_normal_incidence_reflects_almost_everything() {
        // Roughness → 0 at n·v = 1: a mirror, G = 1, Fc = 0 → A = 1, B = 0.
        for g in Geometry::ALL {
            let (a, b) = integrate_dfg(1.0, 0.01, 256, g);
            assert!((a - 1.0).abs() < 1e-3 && b.abs() < 1e-3, "{g:?}: {a} {b}");
        }
    }
}
