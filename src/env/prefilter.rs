//! Prefiltered specular radiance: one cube level per roughness, the GGX convolution summed
//! exactly over the texels of a radiance mip.
//!
//! Takes: the radiance cube's mip chain ([`Faces`], mip 0 of size n₀, a power of two), the
//! number of levels N, the face size of level 0 and a budget M (`prefilter_samples`).
//! Produces: N levels ([`Faces`]); level m is for perceptual roughness r_m = m/(N−1) and
//! has face size max(n₀ >> m, min(n₀, 4)) (rougher lobes need fewer texels).
//!
//! Level m texel with direction N holds Σ L(l)·D(h)·(n·l)·dω / Σ D(h)·(n·l)·dω with
//! n = v = r = N (Karis 2013: the split sum's "prefiltered radiance"), summed over every
//! texel l of one source mip ([`convolve8`]). Level 0 (r = 0) is mip 0 itself, a mirror.
//! The source mip has face size S = √M (rounded up to a power of two; M = 1024 → 32), finer
//! for lobes sharper than r = 0.2 (S·0.2/r), at most n₀ ([`source_size`]): M still buys
//! accuracy with time, as a sample count did. With n = v the half vector's cos²θ_h is
//! (1 + n·l)/2, so D needs no square root, and its constant α²/π cancels in the ratio.
//!
//! No geometry term appears: with n = v the masking G1(v) is 1 for every term, and Karis'
//! weight (n·l) leaves the shadowing G1(l) to the DFG table, which carries the scene's
//! [`crate::brdf::Geometry`] (`IblSettings::geometry`). So the prefiltered levels are the
//! same for `schlick-ggx`, `smith` and `smith-correlated`; a scene's term changes only the
//! table (the cache keeps both in one file, keyed by the term).
//!
//! Why a sum over texels and not importance sampling: the previous prefilter drew M = 1024
//! GGX samples per texel through the trilinear cube sampler with filtered importance
//! sampling (Křivánek & Colbert 2008; [`level_samples`], [`prefilter_dir`], kept as the
//! measured alternative). Against the exact convolution over all of mip 0 (studio map, the
//! default 128² cube, 48 random texels per level, `examples/prefilter_error.rs`) its error
//! was 0.31–0.93 worst and 0.08–0.20 RMS (relative, per level), from FIS's blur of lobe
//! tails read at coarse mips; fewer samples were worse (256: 0.66–3.9 worst). The sum over
//! mip 2 (32²) is 0.004–0.037 worst, 0.001–0.008 RMS, and costs 6·32² = 6144 weighted
//! texels per output texel, 8 lanes at a time with no gathers — versus 1024 trilinear
//! lookups: a cold run's prefilter went from ~550 ms to ~75 ms of CPU (docs/performance.md,
//! "Cold CLI"). Chunks of 8 source texels wholly behind the output
//! direction are skipped by a bounding cone ([`Source`]). All levels' texels run on the
//! rayon pool (rows).

use super::cubemap::{CubeMips, FACES, Faces, Texel, face_solid_angles, texel_dir};
use crate::brdf::sampling::{hammersley, sample_ggx_h};
use crate::simd::{F8, V3x8, mask_bits, splat};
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
    level_samples_with(roughness, samples, n0, top_lod, 1.0)
}

/// [`level_samples`] with the lod bias `bias` in place of Křivánek & Colbert's +1.
pub fn level_samples_with(
    roughness: f32,
    samples: u32,
    n0: usize,
    top_lod: f32,
    bias: f32,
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
            let lod = (0.5 * (omega_s / omega_p).log2() + bias as f64).clamp(0.0, top_lod as f64);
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

/// Face size of the source mip that level `roughness` sums over, for a budget of
/// `samples` and a mip 0 of `n0` (see the module doc).
pub fn source_size(roughness: f32, samples: u32, n0: usize) -> usize {
    let base = (samples.max(1) as f64).sqrt();
    let want = base * (0.2 / roughness.max(1e-3) as f64).max(1.0);
    (want.ceil() as usize).next_power_of_two().min(n0).max(1)
}

/// All prefiltered levels. `chain` is the radiance cube's mip chain as [`Faces`] (mip 0
/// first; level 0 is a copy, resampled if `face_size` differs), `src` the stored radiance
/// cube (only read to resample level 0).
pub fn prefilter<T: Texel>(
    src: &CubeMips<T>,
    chain: &[Faces],
    levels: usize,
    face_size: usize,
    samples: u32,
) -> Vec<Faces> {
    let n0 = chain[0].size;
    let mut sources: Vec<Option<Source>> = (0..chain.len()).map(|_| None).collect();
    (0..levels.max(1))
        .map(|m| {
            let size = level_size(face_size, m);
            let r = level_roughness(m, levels);
            if m == 0 && size == n0 {
                return chain[0].clone();
            }
            if m == 0 {
                return Faces::from_fn(size, |f, i, j| src.sample(texel_dir(f, size, i, j), 0.0));
            }
            let want = source_size(r, samples, n0);
            let k = chain.iter().rposition(|f| f.size >= want).unwrap_or(0);
            let source = sources[k].get_or_insert_with(|| Source::new(&chain[k]));
            let alpha = r * r;
            Faces::from_fn(size, |f, i, j| {
                convolve8(source, texel_dir(f, size, i, j), alpha)
            })
        })
        .collect()
}

/// The texels of one radiance mip as 8-lane chunks: unit direction, radiance and solid
/// angle (structure of arrays; the last chunk padded with zero solid angle), and per chunk
/// a cone (unit axis, sine of its half angle) that holds its 8 directions.
///
/// Layout, chosen by measurement (`examples/prepare_cost.rs`, one thread, studio map,
/// default settings): each chunk's seven vectors lie together ([`Chunk`]), and the cones
/// are kept 8 to a group in lanes ([`ConeGroup`]), so that the loops test 8 chunks per
/// compare and visit only the chunks in front. With one scalar cone test and three
/// separate arrays per chunk the prefilter took ~130 ms and the irradiance cube ~12 ms.
pub struct Source {
    chunks: Vec<Chunk>,
    cones: Vec<ConeGroup>,
}

/// 8 source texels: direction, radiance, solid angle.
struct Chunk {
    dir: [F8; 3],
    rgb: [F8; 3],
    omega: F8,
}

/// The cones of 8 consecutive chunks: axes and −sin of the half angles, lane k for chunk
/// 8g + k. Padding lanes have a zero axis and −sin = 1, so they never pass the test.
struct ConeGroup {
    axis: [F8; 3],
    neg_sin: F8,
}

impl Source {
    pub fn new(faces: &Faces) -> Self {
        let m = faces.size;
        let omega = face_solid_angles(m);
        let all: Vec<(Vec3, Vec3, f32)> = (0..FACES)
            .flat_map(|f| (0..m * m).map(move |k| (f, k % m, k / m)))
            .map(|(f, i, j)| {
                (
                    texel_dir(f, m, i, j),
                    faces.at(f, i, j),
                    omega[j * m + i] as f32,
                )
            })
            .collect();
        let mut chunks = Vec::new();
        let mut cones: Vec<(Vec3, f32)> = Vec::new();
        for chunk in all.chunks(8) {
            let mut d = [[0.0f32; 8]; 3];
            let mut c = [[0.0f32; 8]; 3];
            let mut w = [0.0f32; 8];
            let mut axis = Vec3::ZERO;
            for (k, (dir, rgb, om)) in chunk.iter().enumerate() {
                (d[0][k], d[1][k], d[2][k]) = (dir.x, dir.y, dir.z);
                (c[0][k], c[1][k], c[2][k]) = (rgb.x, rgb.y, rgb.z);
                w[k] = *om;
                axis += *dir;
            }
            let axis = axis.normalize_or(chunk[0].0);
            let cos = chunk
                .iter()
                .map(|(dir, _, _)| axis.dot(*dir))
                .fold(1.0f32, f32::min);
            // Widened a little against rounding: a chunk is skipped only when surely behind.
            // A cone wider than a hemisphere (chunks of a cube of 1 or 2 texels a face) is
            // never skipped.
            let sin = if cos <= 0.0 {
                2.0
            } else {
                (1.0 - cos * cos).max(0.0).sqrt() + 1e-4
            };
            chunks.push(Chunk {
                dir: d.map(F8::from),
                rgb: c.map(F8::from),
                omega: F8::from(w),
            });
            cones.push((axis, sin));
        }
        let cones = cones
            .chunks(8)
            .map(|g| {
                let lane = |k: usize| g.get(k).copied().unwrap_or((Vec3::ZERO, -1.0));
                let v: [(Vec3, f32); 8] = std::array::from_fn(lane);
                ConeGroup {
                    axis: [
                        F8::from(v.map(|(a, _)| a.x)),
                        F8::from(v.map(|(a, _)| a.y)),
                        F8::from(v.map(|(a, _)| a.z)),
                    ],
                    neg_sin: F8::from(v.map(|(_, s)| -s)),
                }
            })
            .collect();
        Source { chunks, cones }
    }

    /// Call `f` on every chunk not wholly more than 90° from unit `n`, in order. A skipped
    /// chunk would add exactly zero (every weight has a factor max(0, n·l)), so skipping
    /// changes no bit of a sum.
    #[inline(always)]
    fn for_each_in_front(&self, n: Vec3, mut f: impl FnMut(&Chunk)) {
        let (nx, ny, nz) = (splat(n.x), splat(n.y), splat(n.z));
        for (g, cone) in self.cones.iter().enumerate() {
            let [ax, ay, az] = cone.axis;
            let cos = az.mul_add(nz, ay.mul_add(ny, ax * nx));
            let mut front = mask_bits(cos.simd_ge(cone.neg_sin));
            let base = &self.chunks[g * 8..(g * 8 + 8).min(self.chunks.len())];
            while front != 0 {
                f(&base[front.trailing_zeros() as usize]);
                front &= front - 1;
            }
        }
    }
}

/// The GGX convolution (n = v = r = `n`, unit; `alpha` = roughness²) over every texel of
/// a [`Source`], 8 texels at a time: Σ L·D·(n·l)·dω / Σ D·(n·l)·dω. Its scalar f64 twin is
/// [`convolve_brute`] (tested lane for lane in `tests/env.rs`).
pub fn convolve8(src: &Source, n: Vec3, alpha: f32) -> Vec3 {
    let (nx, ny, nz) = (splat(n.x), splat(n.y), splat(n.z));
    // D ∝ 1 / (cos²θ_h (α² − 1) + 1)², cos²θ_h = (1 + n·l)/2: t = (n·l)·k + (k + 1).
    let k = 0.5 * (alpha * alpha - 1.0);
    let (vk, vk1) = (splat(k), splat(k + 1.0));
    let (mut sr, mut sg, mut sb, mut sw) = (F8::ZERO, F8::ZERO, F8::ZERO, F8::ZERO);
    src.for_each_in_front(n, |c| {
        let [dx, dy, dz] = c.dir;
        let nl = dz.mul_add(nz, dy.mul_add(ny, dx * nx)).max(F8::ZERO);
        let t = nl.mul_add(vk, vk1);
        let w = nl * c.omega / (t * t);
        let [r, g, b] = c.rgb;
        sr = w.mul_add(r, sr);
        sg = w.mul_add(g, sg);
        sb = w.mul_add(b, sb);
        sw += w;
    });
    let total = sw.reduce_add();
    if total > 0.0 {
        Vec3::new(sr.reduce_add(), sg.reduce_add(), sb.reduce_add()) / total
    } else {
        Vec3::ZERO
    }
}

/// Irradiance-style cosine convolution Σ L·max(0, n·l)·dω over every texel of a
/// [`Source`], 8 texels at a time (the irradiance cube, `sh::irradiance_faces`).
pub fn cosine8(src: &Source, n: Vec3) -> Vec3 {
    let (nx, ny, nz) = (splat(n.x), splat(n.y), splat(n.z));
    let (mut sr, mut sg, mut sb) = (F8::ZERO, F8::ZERO, F8::ZERO);
    src.for_each_in_front(n, |c| {
        let [dx, dy, dz] = c.dir;
        let w = dz.mul_add(nz, dy.mul_add(ny, dx * nx)).max(F8::ZERO) * c.omega;
        let [r, g, b] = c.rgb;
        sr = w.mul_add(r, sr);
        sg = w.mul_add(g, sg);
        sb = w.mul_add(b, sb);
    });
    Vec3::new(sr.reduce_add(), sg.reduce_add(), sb.reduce_add())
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
