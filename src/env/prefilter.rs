//! Prefiltered specular radiance: one cube level per roughness, GGX-convolved with filtered
//! importance sampling.
//!
//! Takes: the radiance cube with its full mip chain ([`CubeMips`], mip 0 of size n₀), the
//! number of levels N, the face size of level 0 and a sample count M. Produces: N levels
//! ([`Faces`]); level m is for perceptual roughness r_m = m/(N−1) and has face size
//! max(n₀ >> m, min(n₀, 4)) (rougher lobes need fewer texels).
//!
//! Level m texel with direction N holds Σ L(l_i)(n·l_i) / Σ (n·l_i) over GGX-sampled l_i with
//! n = v = r = N (Karis 2013): the split sum's "prefiltered radiance". Level 0 (r = 0) is the
//! radiance cube's mip 0 itself, a mirror.
//!
//! No geometry term appears: with n = v the masking G1(v) is 1 for every term, and Karis'
//! weight (n·l) leaves the shadowing G1(l) to the DFG table, which carries the scene's
//! [`crate::brdf::Geometry`] (`IblSettings::geometry`). So the prefiltered levels are the
//! same for `schlick-ggx`, `smith` and `smith-correlated`; a scene's term changes only the
//! table (the cache keeps both in one file, keyed by the term).
//!
//! Filtered importance sampling (Křivánek & Colbert 2008): each sample reads the source at
//! lod = ½·log2(Ω_s/Ω_p) + 1, where Ω_s = 1/(M·pdf(l)) is the solid angle the sample stands
//! for (pdf(l) = D(h)/4 when n = v) and Ω_p = 4π/(6n₀²) a source texel's; so each sample
//! averages over its own footprint instead of point-sampling. Without it, a 256-sample
//! convolution of `esplanade` puts the 30000-nit sun into a few samples of some texels and
//! not others (fireflies, blotches); with it the sun is already spread over the sample's
//! footprint. Because n = v, pdf and lod depend only on the sample, not the texel: the
//! sample set (tangent-space l, n·l, lod) is computed once per level and rotated into each
//! texel's frame; samples run 8 at a time through [`CubeMips::sample8`], texels in parallel
//! (rayon, rows).
//!
//! The estimator's bias (FIS blurs slightly more than the exact lobe) and its noise are
//! measured against a brute-force convolution over every mip-0 texel in `tests/env.rs`
//! (`prefiltered_texels_match_brute_force`).

use super::cubemap::{CubeMips, Faces, Texel, texel_dir};
use crate::brdf::sampling::{hammersley, sample_ggx_h};
use crate::simd::{F8, V3x8};
use glam::{DVec3, Vec3};

/// Face size of prefiltered level `m` for a mip-0 size `n0`.
pub fn level_size(n0: usize, m: usize) -> usize {
    (n0 >> m.min(31)).max(n0.min(4)).max(1)
}

/// Perceptual roughness of level `m` of `count`.
pub fn level_roughness(m: usize, count: usize) -> f32 {
    if count <= 1 {
        0.0
    } else {
        m as f32 / (count - 1) as f32
    }
}

/// An orthonormal basis (t, b) around unit n (Duff et al. 2017, branchless).
pub fn tangent_frame(n: Vec3) -> (Vec3, Vec3) {
    let s = 1f32.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        Vec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

/// Tangent-space samples of one level: (l, n·l, lod), only those with n·l > 0.
pub fn level_samples(
    roughness: f32,
    samples: u32,
    n0: usize,
    top_lod: f32,
) -> Vec<(Vec3, f32, f32)> {
    let alpha = (roughness as f64).powi(2);
    let omega_p = 4.0 * std::f64::consts::PI / (6.0 * (n0 * n0) as f64);
    (0..samples)
        .filter_map(|i| {
            let h = sample_ggx_h(hammersley(i, samples), alpha);
            let l = h * (2.0 * h.z) - DVec3::Z;
            if l.z <= 0.0 {
                return None;
            }
            let d = crate::brdf::oracle::ggx_d(h.z, alpha);
            let pdf = d / 4.0;
            let omega_s = 1.0 / (samples as f64 * pdf);
            let lod = (0.5 * (omega_s / omega_p).log2() + 1.0).clamp(0.0, top_lod as f64);
            Some((l.as_vec3(), l.z as f32, lod as f32))
        })
        .collect()
}

/// Prefilter one texel direction `n` with a sample set.
pub fn prefilter_dir<T: Texel>(src: &CubeMips<T>, n: Vec3, set: &[(Vec3, f32, f32)]) -> Vec3 {
    let (t, b) = tangent_frame(n);
    let (vt, vb, vn) = (V3x8::splat(t), V3x8::splat(b), V3x8::splat(n));
    let mut sum = V3x8::zero();
    let mut wsum = F8::ZERO;
    for chunk in set.chunks(8) {
        let mut lx = [0.0f32; 8];
        let mut ly = [0.0f32; 8];
        let mut lz = [1.0f32; 8];
        let mut w = [0.0f32; 8];
        let mut lod = [0.0f32; 8];
        for (k, (l, nl, ld)) in chunk.iter().enumerate() {
            (lx[k], ly[k], lz[k], w[k], lod[k]) = (l.x, l.y, l.z, *nl, *ld);
        }
        let dir = vt * F8::from(lx) + vb * F8::from(ly) + vn * F8::from(lz);
        let w = F8::from(w);
        sum = src.sample8(dir, F8::from(lod)).mul_add(w, sum);
        wsum += w;
    }
    let total = wsum.reduce_add();
    let s = Vec3::new(sum.x.reduce_add(), sum.y.reduce_add(), sum.z.reduce_add());
    if total > 0.0 {
        s / total
    } else {
        src.sample(n, 0.0)
    }
}

/// All prefiltered levels. `mip0` is the radiance cube's mip 0 as [`Faces`] (level 0 is a copy,
/// resampled if `face_size` differs), `src` the stored radiance cube with its chain.
pub fn prefilter<T: Texel>(
    src: &CubeMips<T>,
    mip0: &Faces,
    levels: usize,
    face_size: usize,
    samples: u32,
) -> Vec<Faces> {
    let n0 = src.levels[0].size as usize;
    let top = (src.level_count() - 1) as f32;
    (0..levels.max(1))
        .map(|m| {
            let size = level_size(face_size, m);
            let r = level_roughness(m, levels);
            if m == 0 && size == mip0.size {
                return mip0.clone();
            }
            if m == 0 {
                return Faces::from_fn(size, |f, i, j| src.sample(texel_dir(f, size, i, j), 0.0));
            }
            let set = level_samples(r, samples.max(1), n0, top);
            Faces::from_fn(size, |f, i, j| {
                prefilter_dir(src, texel_dir(f, size, i, j), &set)
            })
        })
        .collect()
}

/// The exact GGX convolution (n = v = r = `n`) over every texel of a radiance level
/// (`Σ L D(h) (n·l) dω / Σ D(h) (n·l) dω`, h = normalize(n + l)): the test oracle of
/// [`prefilter_dir`].
pub fn convolve_brute(src: &Faces, n: DVec3, roughness: f64) -> DVec3 {
    let alpha = roughness * roughness;
    let m = src.size;
    let (mut sum, mut wsum) = (DVec3::ZERO, 0.0);
    for f in 0..super::cubemap::FACES {
        for j in 0..m {
            for i in 0..m {
                let l = texel_dir(f, m, i, j).as_dvec3().normalize();
                let nl = n.dot(l);
                if nl <= 0.0 {
                    continue;
                }
                let h = (n + l).normalize();
                let w = crate::brdf::oracle::ggx_d(n.dot(h), alpha)
                    * nl
                    * super::cubemap::texel_solid_angle(m, i, j);
                sum += src.at(f, i, j).as_dvec3() * w;
                wsum += w;
            }
        }
    }
    sum / wsum
}
