//! Equirectangular map → cubemap with a mip chain, and its seamless 8-lane sampler.
//!
//! Takes: an [`EnvMap`] (rotation applied through [`EnvMap::radiance`], so the cube is in
//! world space with `rotation_y` baked in) and a face size. Produces: [`CubeMips`], the faces
//! of every mip level stored with a one-texel border, sampled bilinearly within a level and
//! trilinearly across levels by [`CubeMips::sample8`] and its scalar twins.
//!
//! Face convention (Vulkan / D3D, the OpenGL spec's table 8.19): faces in the order
//! +X, −X, +Y, −Y, +Z, −Z (index 0..5); for direction d with major axis component `ma`,
//!
//! ```text
//! face  sc    tc    ma        s = (sc/|ma| + 1)/2,  t = (tc/|ma| + 1)/2
//! +X    −z    −y    x         texel (i, j) covers s ∈ [i/n, (i+1)/n), t ∈ [j/n, (j+1)/n),
//! −X    +z    −y    x         row j = 0 at the top (t = 0)
//! +Y    +x    +z    y
//! −Y    +x    −z    y         ties between axes go to X, then Y (|x| ≥ |y|, |x| ≥ |z| → X;
//! +Z    +x    −y    z         else |y| ≥ |z| → Y; else Z), and a zero component counts as +
//! −Z    −x    −y    z
//! ```
//!
//! Conversion: each cube texel is the solid-angle-weighted mean of k×k bilinear samples of
//! the equirect map, k = clamp(2·⌈w / 4n⌉, 2, 16), so the sample spacing is at most half an
//! equirect texel and a small cube area-averages the 30000-nit sun of `esplanade` instead of
//! point-sampling it (which would make the sun flicker between 0 and its peak as the rotation
//! changes). Each coarser mip is the solid-angle-weighted 2×2 mean of the one above (sizes
//! must be powers of two), so energy is preserved down to 1×1.
//!
//! Seams: every face of every level carries a one-texel border whose values are the
//! neighbouring face's texels: a border texel takes the texel containing its centre's
//! direction, which is exactly the neighbour's edge row with the same along-edge index (the
//! projection shrinks the along-edge coordinate by n/(n+1), never enough to change the
//! index). Bilinear filtering at an edge then mixes the same two texels from either side, so
//! values are continuous across edges; a border corner is the mean of the three texels that
//! meet there (continuous to within that average at the 8 cube corners).
//!
//! Texel layout: one load per texel (with [`Rgba32f`], one 32-byte load per pair of
//! horizontal taps: the border makes x0 + 1 valid in every row, `simd::gather_rgba_pair8`);
//! chosen by measurement (then an ignored test, now the
//! `cube lookups` benches in `benches/stages.rs`; at the time 4 Mi random trilinear lookups of the 8-lane sampler on a 128² studio cube,
//! release build, x86-64-v3, this 2-core shared machine, median of 5 runs):
//!
//! ```text
//! format             bytes  time / lookup   max rel. error vs f32 (texel values)
//! Rgba32f [f32; 4]     16   17.4 / 22.7 ns  0 (reference)          2146 KiB (128², all mips)
//! Rgb9e5  u32           4   14.5 / 16.1 ns  1.95e-3 of max channel  536 KiB
//! ```
//!
//! (two runs on the shared machine; trilinear = 8 texel loads per lane.) RGB9E5 is 15–30%
//! faster (a quarter of the cache footprint outweighs the decode) but clamps at 65408: the
//! `esplanade` sun (29856) saturates at intensity ≥ 2.2, which silently removes energy
//! from the brightest, most important texels. We store [`Rgba32f`] ([`super::ibl::CubeTexel`]);
//! switching is that one type alias (the cache key includes the format name). A scaled
//! RGB9E5 (per-cube exponent bias) would remove the ceiling; not done yet.

use super::EnvMap;
use crate::simd::{
    F8, I8, V3x8, f8_bits_to_i8, gather_with, i8_bits_to_f8, nan_to8, select, splat, to_u32_lanes,
};
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Face count, in the order +X, −X, +Y, −Y, +Z, −Z.
pub const FACES: usize = 6;

// ---------------------------------------------------------------------------------------
// face geometry (scalar f32 and f64)

/// Direction → (face, s, t), s and t in [0, 1]. `d` need not be normalised; zero gives face 0.
#[inline]
pub fn dir_to_face(d: Vec3) -> (usize, f32, f32) {
    let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
    let (face, ma, sc, tc) = if ax >= ay && ax >= az {
        if d.x >= 0.0 {
            (0, ax, -d.z, -d.y)
        } else {
            (1, ax, d.z, -d.y)
        }
    } else if ay >= az {
        if d.y >= 0.0 {
            (2, ay, d.x, d.z)
        } else {
            (3, ay, d.x, -d.z)
        }
    } else if d.z >= 0.0 {
        (4, az, d.x, -d.y)
    } else {
        (5, az, -d.x, -d.y)
    };
    let inv = 1.0 / ma.max(1e-30);
    let st = |c: f32| {
        let v = 0.5 * (c * inv + 1.0);
        if v.is_nan() { 0.5 } else { v.clamp(0.0, 1.0) }
    };
    (face, st(sc), st(tc))
}

/// [`dir_to_face`] in f64 (the oracle's version).
pub fn dir_to_face_f64(d: DVec3) -> (usize, f64, f64) {
    let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
    let (face, ma, sc, tc) = if ax >= ay && ax >= az {
        if d.x >= 0.0 {
            (0, ax, -d.z, -d.y)
        } else {
            (1, ax, d.z, -d.y)
        }
    } else if ay >= az {
        if d.y >= 0.0 {
            (2, ay, d.x, d.z)
        } else {
            (3, ay, d.x, -d.z)
        }
    } else if d.z >= 0.0 {
        (4, az, d.x, -d.y)
    } else {
        (5, az, -d.x, -d.y)
    };
    let inv = 1.0 / ma.max(1e-300);
    let st = |c: f64| {
        let v = 0.5 * (c * inv + 1.0);
        if v.is_nan() { 0.5 } else { v.clamp(0.0, 1.0) }
    };
    (face, st(sc), st(tc))
}

/// (face, s, t) → direction (not normalised; on the unit cube). s, t may lie outside [0, 1]
/// (points on the face's plane beyond its edges, used for the borders).
pub fn face_to_dir_f64(face: usize, s: f64, t: f64) -> DVec3 {
    face_dir(face, 2.0 * s - 1.0, 2.0 * t - 1.0)
}

/// [`face_to_dir_f64`] from the centred face coordinates sc = 2s − 1, tc = 2t − 1.
fn face_dir(face: usize, sc: f64, tc: f64) -> DVec3 {
    match face {
        0 => DVec3::new(1.0, -tc, -sc),
        1 => DVec3::new(-1.0, -tc, sc),
        2 => DVec3::new(sc, 1.0, tc),
        3 => DVec3::new(sc, -1.0, -tc),
        4 => DVec3::new(sc, -tc, 1.0),
        _ => DVec3::new(-sc, -tc, -1.0),
    }
}

/// [`face_to_dir_f64`] in f32.
pub fn face_to_dir(face: usize, s: f32, t: f32) -> Vec3 {
    face_to_dir_f64(face, s as f64, t as f64).as_vec3()
}

/// Unit direction through the centre of texel (i, j) of a face of size n.
pub fn texel_dir(face: usize, n: usize, i: usize, j: usize) -> Vec3 {
    let n = n as f64;
    face_to_dir_f64(face, (i as f64 + 0.5) / n, (j as f64 + 0.5) / n)
        .normalize()
        .as_vec3()
}

/// Solid angle of the rectangle [0, x]×[0, y] on the plane at distance 1 (signed).
fn corner_solid_angle(x: f64, y: f64) -> f64 {
    (x * y).atan2((x * x + y * y + 1.0).sqrt())
}

/// Face coordinate in [−1, 1] of texel edge `k` of a face of size n.
fn edge_coord(n: usize, k: usize) -> f64 {
    2.0 * k as f64 / n as f64 - 1.0
}

/// Exact solid angle of texel (i, j) of a face of size n (sums to 4π over the cube).
pub fn texel_solid_angle(n: usize, i: usize, j: usize) -> f64 {
    let a = corner_solid_angle;
    let c = |k: usize| edge_coord(n, k);
    let (x0, x1, y0, y1) = (c(i), c(i + 1), c(j), c(j + 1));
    a(x1, y1) - a(x0, y1) - a(x1, y0) + a(x0, y0)
}

/// [`texel_solid_angle`] of every texel of one face (the same on all six), index j·n + i:
/// equal bit for bit, from one `atan2` per texel corner ((n + 1)² of them) instead of four
/// per texel — those `atan2`s were ~10% of a cold prepare's instructions (callgrind).
pub fn face_solid_angles(n: usize) -> Vec<f64> {
    let m = n + 1;
    let corners: Vec<f64> = (0..m * m)
        .map(|q| corner_solid_angle(edge_coord(n, q % m), edge_coord(n, q / m)))
        .collect();
    let a = |i: usize, j: usize| corners[j * m + i];
    (0..n * n)
        .map(|q| {
            let (i, j) = (q % n, q / n);
            a(i + 1, j + 1) - a(i, j + 1) - a(i + 1, j) + a(i, j)
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// f32 faces (the working form while building)

/// Six n×n faces of f32 RGB, no border: index `face·n² + j·n + i`.
#[derive(Clone, Debug, PartialEq)]
pub struct Faces {
    pub size: usize,
    pub data: Vec<Vec3>,
}

impl Faces {
    /// All texels equal to `c`.
    pub fn constant(size: usize, c: Vec3) -> Self {
        Self {
            size,
            data: vec![c; FACES * size * size],
        }
    }

    #[inline]
    pub fn at(&self, face: usize, i: usize, j: usize) -> Vec3 {
        self.data[(face * self.size + j) * self.size + i]
    }

    /// Build from a function of (face, i, j), in parallel over rows.
    pub fn from_fn(size: usize, f: impl Fn(usize, usize, usize) -> Vec3 + Sync) -> Self {
        let mut data = vec![Vec3::ZERO; FACES * size * size];
        data.par_chunks_mut(size.max(1))
            .enumerate()
            .for_each(|(row, out)| {
                let (face, j) = (row / size, row % size);
                for (i, o) in out.iter_mut().enumerate() {
                    *o = f(face, i, j);
                }
            });
        Self { size, data }
    }

    /// Area-averaged conversion of an equirect map (see the module doc for k).
    ///
    /// The k×k sub-samples of a row of texels go through [`EnvMap::radiance8`] 8 at a
    /// time, and their weights (solid angle per unit face area, 1/|d|³, the same on every
    /// face) come from one table of k·n × k·n entries: measured on the studio map at the
    /// default 128² (`examples/prepare_cost.rs`, one thread), the scalar loop it replaced
    /// (one `EnvMap::radiance` and one f64 `powf` per sample) took ~58 ms and ~200 M
    /// instructions.
    pub fn from_env(env: &EnvMap, size: usize) -> Self {
        if env.is_uniform() {
            return Self::constant(size, env.texels[0]);
        }
        let k = (2 * env.width.div_ceil(4 * size)).clamp(2, 16);
        let (n, nk) = (size as f64, size * k);
        // Sub-sample coordinate c ∈ (−1, 1) along one face axis, index i·k + a.
        let coord: Vec<f64> = (0..nk)
            .map(|q| 2.0 * ((q / k) as f64 + ((q % k) as f64 + 0.5) / k as f64) / n - 1.0)
            .collect();
        let weight: Vec<f64> = (0..nk * nk)
            .map(|q| {
                let (x, y) = (coord[q % nk], coord[q / nk]);
                let l2 = 1.0 + x * x + y * y;
                1.0 / (l2 * l2.sqrt())
            })
            .collect();
        let mut data = vec![Vec3::ZERO; FACES * size * size];
        data.par_chunks_mut(size.max(1))
            .enumerate()
            .for_each(|(row, out)| {
                let (face, j) = (row / size, row % size);
                // Every sub-sample of this row of texels, texel-major (i, then b, then a),
                // so that each texel's k² samples are consecutive.
                let dirs: Vec<Vec3> = (0..size)
                    .flat_map(|i| (0..k).flat_map(move |b| (0..k).map(move |a| (i, a, b))))
                    .map(|(i, a, b)| {
                        let (sc, tc) = (coord[i * k + a], coord[j * k + b]);
                        face_dir(face, sc, tc).normalize().as_vec3()
                    })
                    .collect();
                let mut rad = vec![Vec3::ZERO; dirs.len().next_multiple_of(8)];
                for (d8, r8) in dirs.chunks(8).zip(rad.chunks_exact_mut(8)) {
                    // The last chunk is padded with a valid direction; its lanes are unused.
                    let lanes = std::array::from_fn(|l| d8.get(l).copied().unwrap_or(Vec3::Y));
                    let v = env.radiance8(V3x8::from_lanes(lanes));
                    let (x, y, z) = (v.x.to_array(), v.y.to_array(), v.z.to_array());
                    for (l, r) in r8.iter_mut().enumerate() {
                        *r = Vec3::new(x[l], y[l], z[l]);
                    }
                }
                for (i, o) in out.iter_mut().enumerate() {
                    let (mut sum, mut wsum) = (DVec3::ZERO, 0.0);
                    for b in 0..k {
                        for a in 0..k {
                            let w = weight[(j * k + b) * nk + i * k + a];
                            sum += rad[(i * k + b) * k + a].as_dvec3() * w;
                            wsum += w;
                        }
                    }
                    *o = (sum / wsum).as_vec3();
                }
            });
        Self { size, data }
    }

    /// [`Faces::from_env`] one sample at a time through the scalar [`EnvMap::radiance`]
    /// (weights by f64 `powf`): the conversion before the 8-lane one, kept as its oracle
    /// (`tests/env.rs`).
    pub fn from_env_scalar(env: &EnvMap, size: usize) -> Self {
        if env.is_uniform() {
            return Self::constant(size, env.texels[0]);
        }
        let k = (2 * env.width.div_ceil(4 * size)).clamp(2, 16);
        let n = size as f64;
        Self::from_fn(size, |face, i, j| {
            let (mut sum, mut wsum) = (DVec3::ZERO, 0.0);
            for b in 0..k {
                for a in 0..k {
                    let s = (i as f64 + (a as f64 + 0.5) / k as f64) / n;
                    let t = (j as f64 + (b as f64 + 0.5) / k as f64) / n;
                    let d = face_to_dir_f64(face, s, t);
                    // Solid angle per unit face area: 1 / |d|³ on the unit cube.
                    let w = 1.0 / d.length_squared().powf(1.5);
                    sum += env.radiance(d.normalize().as_vec3()).as_dvec3() * w;
                    wsum += w;
                }
            }
            (sum / wsum).as_vec3()
        })
    }

    /// The next coarser level: solid-angle-weighted 2×2 mean (size must be even).
    pub fn downsample(&self) -> Self {
        let n = self.size;
        let h = n / 2;
        let omega = face_solid_angles(n);
        Self::from_fn(h, |face, i, j| {
            let (mut sum, mut wsum) = (DVec3::ZERO, 0.0);
            for (di, dj) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let (x, y) = (2 * i + di, 2 * j + dj);
                let w = omega[y * n + x];
                sum += self.at(face, x, y).as_dvec3() * w;
                wsum += w;
            }
            (sum / wsum).as_vec3()
        })
    }

    /// This level and every coarser one down to 1×1 (size must be a power of two).
    pub fn mip_chain(self) -> Vec<Faces> {
        let mut chain = vec![self];
        while chain.last().is_some_and(|f| f.size > 1) {
            let next = chain
                .last()
                .map(Faces::downsample)
                .unwrap_or_else(|| Faces::constant(1, Vec3::ZERO));
            chain.push(next);
        }
        chain
    }
}

// ---------------------------------------------------------------------------------------
// texel formats

/// A stored cube texel: one load per texel, decoded to linear RGB.
pub trait Texel: Copy + Send + Sync + Default + PartialEq + std::fmt::Debug + 'static {
    const NAME: &'static str;
    /// Number of 32-bit words per texel (for the cache file).
    const WORDS: usize;
    fn encode(c: Vec3) -> Self;
    fn decode(self) -> Vec3;
    fn gather8(table: &[Self], idx: [u32; 8]) -> V3x8;
    /// Texels `idx[i]` and `idx[i] + 1` (a bilinear lookup's two horizontal taps).
    #[inline(always)]
    fn gather_pair8(table: &[Self], idx: [u32; 8]) -> (V3x8, V3x8) {
        (
            Self::gather8(table, idx),
            Self::gather8(table, idx.map(|i| i + 1)),
        )
    }
    fn words(self) -> [u32; 4];
    fn from_words(w: &[u32]) -> Self;
}

/// RGBA32F: RGB in f32 plus one pad lane (16 bytes, aligned loads, exact).
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C, align(16))]
pub struct Rgba32f(pub [f32; 4]);

impl Texel for Rgba32f {
    const NAME: &'static str = "rgba32f";
    const WORDS: usize = 4;
    #[inline(always)]
    fn encode(c: Vec3) -> Self {
        Self([c.x, c.y, c.z, 0.0])
    }
    #[inline(always)]
    fn decode(self) -> Vec3 {
        Vec3::new(self.0[0], self.0[1], self.0[2])
    }
    #[inline(always)]
    fn gather8(table: &[Self], idx: [u32; 8]) -> V3x8 {
        let rows: &[[f32; 4]] = bytemuck::cast_slice(table);
        let [x, y, z] = crate::simd::gather_rgba8(rows, idx);
        V3x8::new(x, y, z)
    }
    #[inline(always)]
    fn gather_pair8(table: &[Self], idx: [u32; 8]) -> (V3x8, V3x8) {
        let rows: &[[f32; 4]] = bytemuck::cast_slice(table);
        let ([lr, lg, lb], [rr, rg, rb]) = crate::simd::gather_rgba_pair8(rows, idx);
        (V3x8::new(lr, lg, lb), V3x8::new(rr, rg, rb))
    }
    fn words(self) -> [u32; 4] {
        self.0.map(f32::to_bits)
    }
    fn from_words(w: &[u32]) -> Self {
        Self([0, 1, 2, 3].map(|k| f32::from_bits(w.get(k).copied().unwrap_or(0))))
    }
}

/// RGB9E5 shared-exponent (`EXT_texture_shared_exponent`): 9-bit mantissas, 5-bit exponent,
/// 4 bytes. Largest value 65408: brighter radiance is clamped.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Rgb9e5(pub u32);

impl Rgb9e5 {
    pub const MAX: f32 = 511.0 / 512.0 * 65536.0;
}

impl Texel for Rgb9e5 {
    const NAME: &'static str = "rgb9e5";
    const WORDS: usize = 1;
    fn encode(c: Vec3) -> Self {
        let cl = |x: f32| {
            if x.is_finite() {
                x.clamp(0.0, Self::MAX)
            } else {
                0.0
            }
        };
        let (r, g, b) = (cl(c.x), cl(c.y), cl(c.z));
        let maxc = r.max(g).max(b);
        if maxc < 2f32.powi(-24) {
            return Self(0);
        }
        let mut e = maxc.log2().floor().max(-16.0) as i32 + 16; // biased shared exponent
        let mut denom = 2f32.powi(e - 24);
        if (maxc / denom + 0.5).floor() >= 512.0 {
            denom *= 2.0;
            e += 1;
        }
        let m = |x: f32| ((x / denom + 0.5).floor() as u32).min(511);
        Self(m(r) | (m(g) << 9) | (m(b) << 18) | ((e.clamp(0, 31) as u32) << 27))
    }
    #[inline(always)]
    fn decode(self) -> Vec3 {
        let w = self.0;
        let scale = 2f32.powi((w >> 27) as i32 - 24);
        Vec3::new(
            (w & 511) as f32,
            ((w >> 9) & 511) as f32,
            ((w >> 18) & 511) as f32,
        ) * scale
    }
    #[inline(always)]
    fn gather8(table: &[Self], idx: [u32; 8]) -> V3x8 {
        let [bits] = gather_with(table, idx, |t| [f32::from_bits(t.0)]);
        let w = f8_bits_to_i8(bits);
        let m9 = I8::splat(511);
        let e = (w >> 27u32) & I8::splat(31);
        // 2^(e − 24) built from its float bits: biased exponent e − 24 + 127.
        let scale = i8_bits_to_f8((e + I8::splat(103)) << 23u32);
        let r = (w & m9).round_float();
        let g = ((w >> 9u32) & m9).round_float();
        let b = ((w >> 18u32) & m9).round_float();
        V3x8::new(r * scale, g * scale, b * scale)
    }
    fn words(self) -> [u32; 4] {
        [self.0, 0, 0, 0]
    }
    fn from_words(w: &[u32]) -> Self {
        Self(w.first().copied().unwrap_or(0))
    }
}

// ---------------------------------------------------------------------------------------
// the stored cube with borders

/// One mip level: face size and the index of its first texel in [`CubeMips::texels`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CubeLevel {
    pub size: u32,
    pub offset: u32,
}

/// A cubemap with mips, faces stored (size+2)² with a one-texel border.
#[derive(Clone, Debug, PartialEq)]
pub struct CubeMips<T: Texel> {
    pub levels: Vec<CubeLevel>,
    pub texels: Vec<T>,
    /// Per level (size as f32, offset as f32 bits): gathered per lane by the sampler.
    lane_info: Vec<[f32; 2]>,
}

impl<T: Texel> CubeMips<T> {
    /// Encode levels (each a [`Faces`], sizes arbitrary) and fill the borders.
    pub fn from_levels(levels: &[Faces]) -> Self {
        let mut out = Vec::new();
        let mut infos = Vec::new();
        for f in levels {
            let n = f.size;
            let s = n + 2;
            infos.push(CubeLevel {
                size: n as u32,
                offset: out.len() as u32,
            });
            let base = out.len();
            out.resize(base + FACES * s * s, T::default());
            let dst = &mut out[base..];
            for face in 0..FACES {
                for y in 0..s {
                    for x in 0..s {
                        dst[face * s * s + y * s + x] = T::encode(border_value(f, face, x, y));
                    }
                }
            }
        }
        Self::from_parts(infos, out)
    }

    /// Rebuild from stored parts (the cache). `None` if the layout does not add up.
    pub fn try_from_parts(levels: Vec<CubeLevel>, texels: Vec<T>) -> Option<Self> {
        let mut off = 0u64;
        for l in &levels {
            if l.offset as u64 != off || l.size == 0 {
                return None;
            }
            off += FACES as u64 * (l.size as u64 + 2).pow(2);
        }
        (off == texels.len() as u64 && !levels.is_empty()).then(|| Self::from_parts(levels, texels))
    }

    fn from_parts(levels: Vec<CubeLevel>, texels: Vec<T>) -> Self {
        let lane_info = levels
            .iter()
            .map(|l| [l.size as f32, f32::from_bits(l.offset)])
            .collect();
        Self {
            levels,
            texels,
            lane_info,
        }
    }

    pub fn level_count(&self) -> usize {
        self.levels.len()
    }

    /// Stored texel with border coordinates (x, y) ∈ [0, n+1]².
    #[inline]
    pub fn stored(&self, level: usize, face: usize, x: usize, y: usize) -> Vec3 {
        let l = self.levels[level];
        let s = l.size as usize + 2;
        self.texels[l.offset as usize + face * s * s + y * s + x].decode()
    }

    /// Interior texel (i, j) ∈ [0, n)².
    #[inline]
    pub fn texel(&self, level: usize, face: usize, i: usize, j: usize) -> Vec3 {
        self.stored(level, face, i + 1, j + 1)
    }

    /// Bytes of texel storage.
    pub fn bytes(&self) -> usize {
        self.texels.len() * std::mem::size_of::<T>()
    }

    // ---- scalar f32

    fn bilinear(&self, level: usize, face: usize, s: f32, t: f32) -> Vec3 {
        let n = self.levels[level].size as f32;
        let (x, y) = (s * n + 0.5, t * n + 0.5);
        let (x0, y0) = (x.floor().min(n), y.floor().min(n));
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as usize, y0 as usize);
        let a = self.stored(level, face, x0, y0);
        let b = self.stored(level, face, x0 + 1, y0);
        let c = self.stored(level, face, x0, y0 + 1);
        let d = self.stored(level, face, x0 + 1, y0 + 1);
        (a * (1.0 - fx) + b * fx) * (1.0 - fy) + (c * (1.0 - fx) + d * fx) * fy
    }

    /// Radiance along `d` at level of detail `lod` (trilinear, clamped to the chain).
    pub fn sample(&self, d: Vec3, lod: f32) -> Vec3 {
        let (face, s, t) = dir_to_face(d);
        let top = (self.levels.len() - 1) as f32;
        let lod = if lod.is_nan() {
            0.0
        } else {
            lod.clamp(0.0, top)
        };
        let l0 = lod.floor();
        let f = lod - l0;
        let l1 = (l0 + 1.0).min(top);
        let a = self.bilinear(l0 as usize, face, s, t);
        let b = self.bilinear(l1 as usize, face, s, t);
        a * (1.0 - f) + b * f
    }

    /// The f64 oracle of [`Self::sample`]: same texels (decoded), f64 face selection,
    /// coordinates and weights.
    pub fn sample_f64(&self, d: DVec3, lod: f64) -> DVec3 {
        let (face, s, t) = dir_to_face_f64(d);
        let top = (self.levels.len() - 1) as f64;
        let lod = if lod.is_nan() {
            0.0
        } else {
            lod.clamp(0.0, top)
        };
        let l0 = lod.floor();
        let f = lod - l0;
        let l1 = (l0 + 1.0).min(top);
        let bil = |level: usize| {
            let n = self.levels[level].size as f64;
            let (x, y) = (s * n + 0.5, t * n + 0.5);
            let (x0, y0) = (x.floor().min(n), y.floor().min(n));
            let (fx, fy) = (x - x0, y - y0);
            let (x0, y0) = (x0 as usize, y0 as usize);
            let g = |x, y| self.stored(level, face, x, y).as_dvec3();
            (g(x0, y0) * (1.0 - fx) + g(x0 + 1, y0) * fx) * (1.0 - fy)
                + (g(x0, y0 + 1) * (1.0 - fx) + g(x0 + 1, y0 + 1) * fx) * fy
        };
        bil(l0 as usize) * (1.0 - f) + bil(l1 as usize) * f
    }

    // ---- 8 lanes

    /// Bilinear at per-lane `level` (integral, in range), face and (s, t).
    #[inline(always)]
    fn bilinear8(&self, level: [u32; 8], face: I8, s: F8, t: F8) -> V3x8 {
        let [nf, offb] = gather_with(&self.lane_info, level, |l| *l);
        let n = nf.round_int();
        let stride = n + I8::splat(2);
        let x = s.mul_add(nf, splat(0.5));
        let y = t.mul_add(nf, splat(0.5));
        let x0 = x.floor().min(nf);
        let y0 = y.floor().min(nf);
        let (fx, fy) = (x - x0, y - y0);
        let base = f8_bits_to_i8(offb) + (face * stride + y0.trunc_int()) * stride + x0.trunc_int();
        // The two rows' left corners in integer lanes; each row's right corner is the next
        // texel (the border makes x0 + 1 valid), fetched with it as a pair.
        let lanes = |v: I8| v.to_array().map(|i| i as u32);
        let (a, b) = T::gather_pair8(&self.texels, lanes(base));
        let (c, d) = T::gather_pair8(&self.texels, lanes(base + stride));
        let lerp = |p: V3x8, q: V3x8, w: F8| (q - p).mul_add(w, p);
        lerp(lerp(a, b, fx), lerp(c, d, fx), fy)
    }

    /// [`Self::sample`], 8 lanes.
    #[inline]
    pub fn sample8(&self, d: V3x8, lod: F8) -> V3x8 {
        let (face, s, t) = dir_to_face8(d);
        let top = splat((self.levels.len() - 1) as f32);
        let lod = nan_to8(lod, F8::ZERO).max(F8::ZERO).min(top);
        let l0 = lod.floor();
        let f = lod - l0;
        let l1 = (l0 + F8::ONE).min(top);
        let a = self.bilinear8(to_u32_lanes(l0), face, s, t);
        if crate::simd::mask_bits(f.simd_eq(F8::ZERO)) == 0xFF {
            return a;
        }
        let b = self.bilinear8(to_u32_lanes(l1), face, s, t);
        (b - a).mul_add(f, a)
    }

    /// Bilinear at one level for all lanes (the background, mip 0).
    #[inline]
    pub fn sample_level8(&self, d: V3x8, level: usize) -> V3x8 {
        let (face, s, t) = dir_to_face8(d);
        self.bilinear8([level.min(self.levels.len() - 1) as u32; 8], face, s, t)
    }
}

/// [`dir_to_face`], 8 lanes: (face index as i32, s, t).
#[inline(always)]
pub fn dir_to_face8(d: V3x8) -> (I8, F8, F8) {
    let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
    let is_x = ax.simd_ge(ay) & ax.simd_ge(az);
    let is_y = !is_x & ay.simd_ge(az);
    let xp = d.x.simd_ge(F8::ZERO);
    let yp = d.y.simd_ge(F8::ZERO);
    let zp = d.z.simd_ge(F8::ZERO);
    let ma = select(is_x, ax, select(is_y, ay, az));
    let sc = select(
        is_x,
        select(xp, -d.z, d.z),
        select(is_y, d.x, select(zp, d.x, -d.x)),
    );
    let tc = select(is_x, -d.y, select(is_y, select(yp, d.z, -d.z), -d.y));
    let fx = select(xp, F8::ZERO, F8::ONE);
    let fy = select(yp, splat(2.0), splat(3.0));
    let fz = select(zp, splat(4.0), splat(5.0));
    let face = select(is_x, fx, select(is_y, fy, fz)).round_int();
    let inv = splat(0.5) / ma.max(splat(1e-30));
    let st = |c: F8| {
        nan_to8(c.mul_add(inv, splat(0.5)), splat(0.5))
            .max(F8::ZERO)
            .min(F8::ONE)
    };
    (face, st(sc), st(tc))
}

/// Value of stored texel (x, y) (border coordinates) of `face`: interior texels are copied;
/// border texels take the neighbour's texel containing their centre's direction; border
/// corners the mean of the three texels meeting there.
fn border_value(f: &Faces, face: usize, x: usize, y: usize) -> Vec3 {
    let n = f.size;
    let inside = |c: usize| c >= 1 && c <= n;
    match (inside(x), inside(y)) {
        (true, true) => f.at(face, x - 1, y - 1),
        (false, false) => {
            let cx = if x == 0 { 1 } else { n };
            let cy = if y == 0 { 1 } else { n };
            (f.at(face, cx - 1, cy - 1)
                + border_value(f, face, x, cy)
                + border_value(f, face, cx, y))
                / 3.0
        }
        _ => {
            let nn = n as f64;
            let d = face_to_dir_f64(face, (x as f64 - 0.5) / nn, (y as f64 - 0.5) / nn);
            let (fc, s, t) = dir_to_face_f64(d);
            let idx = |c: f64| ((c * nn).floor() as usize).min(n - 1);
            f.at(fc, idx(s), idx(t))
        }
    }
}

/// The radiance cube of an environment: mip 0 of `size` (a power of two) and the chain.
pub fn radiance_cube<T: Texel>(env: &EnvMap, size: usize) -> (Vec<Faces>, CubeMips<T>) {
    let chain = Faces::from_env(env, size).mip_chain();
    let cube = CubeMips::from_levels(&chain);
    (chain, cube)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_round_trip_and_convention() {
        // Face centres point along the face's axis.
        let axes = [
            Vec3::X,
            Vec3::NEG_X,
            Vec3::Y,
            Vec3::NEG_Y,
            Vec3::Z,
            Vec3::NEG_Z,
        ];
        for (f, a) in axes.iter().enumerate() {
            assert!((face_to_dir(f, 0.5, 0.5) - *a).length() < 1e-6);
            assert_eq!(dir_to_face(*a).0, f);
        }
        // +Z: s grows with +x, t grows with −y (row 0 at the top).
        let (f, s, t) = dir_to_face(Vec3::new(0.5, 0.5, 1.0));
        assert_eq!(f, 4);
        assert!((s - 0.75).abs() < 1e-6 && (t - 0.25).abs() < 1e-6);
        for face in 0..6 {
            for (s, t) in [(0.1, 0.2), (0.9, 0.4), (0.5, 0.99)] {
                let (f2, s2, t2) = dir_to_face(face_to_dir(face, s, t) * 3.0);
                assert_eq!(f2, face);
                assert!((s - s2).abs() < 1e-6 && (t - t2).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn solid_angles_sum_to_four_pi() {
        let n = 8;
        let sum: f64 = (0..n)
            .flat_map(|j| (0..n).map(move |i| texel_solid_angle(n, i, j)))
            .sum();
        assert!((sum * 6.0 - 4.0 * std::f64::consts::PI).abs() < 1e-12);
    }

    #[test]
    fn rgb9e5_round_trips_within_its_precision() {
        for c in [
            Vec3::new(1.0, 0.5, 0.25),
            Vec3::new(29856.0, 20000.0, 100.0),
            Vec3::new(1e-3, 0.0, 2e-3),
        ] {
            let d = Rgb9e5::encode(c).decode();
            let m = c.max_element();
            assert!((d - c).abs().max_element() <= m / 511.0, "{c} -> {d}");
        }
        let v = [Rgb9e5::encode(Vec3::new(3.0, 0.1, 7.5)); 8];
        let g = Rgb9e5::gather8(&v, [0; 8]).lane(3);
        assert_eq!(g, v[0].decode());
    }
}
