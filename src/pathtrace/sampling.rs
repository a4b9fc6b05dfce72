//! Random numbers and the sampling strategies of the one-bounce integrator.
//!
//! Takes: uniform numbers in [0, 1)² (from [`Rng`]), a view direction and roughness, or an
//! [`EnvMap`]. Produces: directions with their probability densities **in solid angle**.
//! Every `sample_*` sits directly above its `pdf_*`, and the two are checked against each
//! other by chi-square tests (`tests/pathtrace.rs`): a density that does not match its
//! sampler biases multiple importance sampling silently, so neither is trusted alone.
//!
//! Local frames are z-up: the shading normal is +z ([`Frame`]).
//!
//! - uniform sphere: pdf = 1/4π (the environment distribution of a uniform map).
//! - cosine hemisphere (Shirley–Chiu concentric disk, lifted): pdf = cos θ / π.
//! - GGX visible normals (Heitz 2018, "Sampling the GGX Distribution of Visible Normals"):
//!   h ~ D_v(h) = G1(v) max(0, v·h) D(h) / v_z with the exact Smith G1 of GGX (the sampler's
//!   own normalisation, independent of the Schlick-GGX G that the BRDF uses); reflected
//!   l = 2(v·h)h − v has pdf D_v(h) / (4 v·h).
//! - environment map: a 2D piecewise-constant distribution over the lat-long texels,
//!   weighted by luminance × sin θ, sampled by inverting the marginal (rows) and conditional
//!   (columns) CDFs. The weight of a texel is the integral of the map's *bilinear*
//!   reconstruction over it (9/16 own, 3/32 per edge neighbour, 1/64 per corner), so every
//!   direction where [`EnvMap::radiance`] is non-zero has a non-zero density.
//!   pdf(ω) = p(u, v) / (2π² sin θ).

use crate::env::{EnvMap, dir_to_uv, uv_to_dir};
use crate::shade::brdf::ggx_d;
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// PCG32 (O'Neill 2014): small, fast, and good enough for Monte Carlo. Seeded per pixel from
/// (seed, pixel index) so an image does not depend on how pixels are spread over threads.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
    inc: u64,
}

/// SplitMix64 finaliser: decorrelates nearby seeds.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// A generator for stream `stream` (e.g. a pixel index) of the sequence `seed`.
    pub fn new(seed: u64, stream: u64) -> Self {
        let mut r = Self {
            state: 0,
            inc: (mix64(stream ^ 0xDA3E_39CB_94B9_5BDB) << 1) | 1,
        };
        r.next_u32();
        r.state = r.state.wrapping_add(mix64(seed));
        r.next_u32();
        r
    }

    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        let old = self.state;
        self.state = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in [0, 1): 24 random bits, so the result is never rounded up to 1.
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// Uniform in [0, 1) with 53 bits (for inverting f64 CDFs).
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        let hi = (self.next_u32() as u64) << 21;
        let lo = (self.next_u32() >> 11) as u64;
        (hi | lo) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    #[inline]
    pub fn next_2d(&mut self) -> Vec2 {
        Vec2::new(self.next_f32(), self.next_f32())
    }
}

/// An orthonormal frame around a unit normal (Duff et al. 2017, via glam).
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub t: Vec3,
    pub b: Vec3,
    pub n: Vec3,
}

impl Frame {
    pub fn new(n: Vec3) -> Self {
        let (t, b) = n.any_orthonormal_pair();
        Self { t, b, n }
    }
    #[inline]
    pub fn to_local(&self, d: Vec3) -> Vec3 {
        Vec3::new(d.dot(self.t), d.dot(self.b), d.dot(self.n))
    }
    #[inline]
    pub fn to_world(&self, d: Vec3) -> Vec3 {
        self.t * d.x + self.b * d.y + self.n * d.z
    }
}

// ---------------------------------------------------------------------------------------
// uniform sphere

pub fn sample_uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

pub fn pdf_uniform_sphere() -> f32 {
    1.0 / (4.0 * PI)
}

// ---------------------------------------------------------------------------------------
// cosine hemisphere (local, z up)

/// Shirley–Chiu concentric map of [0, 1)² onto the unit disk (area preserving).
pub fn sample_concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, PI / 4.0 * (o.y / o.x))
    } else {
        (o.y, PI / 2.0 - PI / 4.0 * (o.x / o.y))
    };
    let (s, c) = theta.sin_cos();
    Vec2::new(r * c, r * s)
}

pub fn sample_cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = sample_concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Density of [`sample_cosine_hemisphere`] at a local direction with z = `cos_theta`.
pub fn pdf_cosine_hemisphere(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) / PI
}

// ---------------------------------------------------------------------------------------
// GGX visible normals (local, z up; isotropic α)

/// Exact Smith masking of GGX for a local direction with z > 0.
#[inline]
pub fn smith_g1_ggx(w: Vec3, alpha: f32) -> f32 {
    let z = w.z;
    if z <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    2.0 * z / (z + (a2 * (w.x * w.x + w.y * w.y) + z * z).sqrt())
}

/// A microfacet normal h drawn from the distribution of normals visible from `v`
/// (local, v.z > 0), Heitz 2018, listing 1.
pub fn sample_ggx_vndf(v: Vec3, alpha: f32, u: Vec2) -> Vec3 {
    let vh = Vec3::new(alpha * v.x, alpha * v.y, v.z).normalize();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 {
        Vec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt()
    } else {
        Vec3::X
    };
    let t2 = vh.cross(t1);
    let r = u.x.sqrt();
    let (sp, cp) = (2.0 * PI * u.y).sin_cos();
    let p1 = r * cp;
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * (r * sp);
    let nh = t1 * p1 + t2 * p2 + vh * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    Vec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(0.0)).normalize()
}

/// Density of [`sample_ggx_vndf`] over microfacet normals h (solid angle of h).
pub fn pdf_ggx_vndf(v: Vec3, h: Vec3, alpha: f32) -> f32 {
    if v.z <= 0.0 || h.z <= 0.0 {
        return 0.0;
    }
    let vh = v.dot(h);
    if vh <= 0.0 {
        return 0.0;
    }
    smith_g1_ggx(v, alpha) * vh * ggx_d(h.z, alpha) / v.z
}

/// An incident direction l: `v` reflected about a visible GGX normal. May point below the
/// surface (the BRDF is zero there; the sample still counts).
pub fn sample_ggx_reflect(v: Vec3, alpha: f32, u: Vec2) -> Vec3 {
    let h = sample_ggx_vndf(v, alpha, u);
    (2.0 * v.dot(h) * h - v).normalize_or_zero()
}

/// Density of [`sample_ggx_reflect`] over l (solid angle): D_v(h) / (4 v·h),
/// h = normalize(v + l), which simplifies to G1(v) D(h) / (4 v_z).
pub fn pdf_ggx_reflect(v: Vec3, l: Vec3, alpha: f32) -> f32 {
    let h = (v + l).normalize_or_zero();
    if v.z <= 0.0 || h.z <= 0.0 || v.dot(h) <= 0.0 {
        return 0.0;
    }
    smith_g1_ggx(v, alpha) * ggx_d(h.z, alpha) / (4.0 * v.z)
}

// ---------------------------------------------------------------------------------------
// the BRDF mixture: GGX VNDF for the specular lobe, cosine for the diffuse lobe

/// The lobe mixture the integrator samples the BRDF with, in a local frame where the
/// shading normal is +z. `v` is the view direction used for sampling: if the real view is
/// below the shading hemisphere (interpolated normals at silhouettes) its z is mirrored, so
/// the sampler stays defined; the density is that of what is actually sampled, so the
/// estimator stays unbiased.
#[derive(Clone, Copy, Debug)]
pub struct BrdfLobes {
    pub v: Vec3,
    pub alpha: f32,
    /// Probability of sampling the specular lobe.
    pub p_spec: f32,
}

impl BrdfLobes {
    /// `f0`, `diffuse`: the material's; the specular probability is the luminance of the
    /// Fresnel-weighted albedo estimate F(n·v) against diffuse·(1 − F(n·v)), kept in
    /// [0.1, 0.9] so both lobes always cover their directions.
    pub fn new(v_local: Vec3, alpha: f32, f0: Vec3, diffuse: Vec3) -> Self {
        let z = v_local.z.abs().max(1e-4);
        let v = Vec3::new(v_local.x, v_local.y, z).normalize();
        let w = (1.0 - v.z).clamp(0.0, 1.0).powi(5);
        let f = f0 + (Vec3::ONE - f0) * w;
        let ws = luminance(f);
        let wd = luminance(diffuse * (Vec3::ONE - f));
        let p = if ws + wd > 0.0 { ws / (ws + wd) } else { 0.5 };
        Self {
            v,
            alpha,
            p_spec: p.clamp(0.1, 0.9),
        }
    }
}

/// Draw l (local) from the lobe mixture: `u_lobe` picks the lobe, `u` drives it.
pub fn sample_brdf(lobes: &BrdfLobes, u_lobe: f32, u: Vec2) -> Vec3 {
    if u_lobe < lobes.p_spec {
        sample_ggx_reflect(lobes.v, lobes.alpha, u)
    } else {
        sample_cosine_hemisphere(u)
    }
}

/// Density of [`sample_brdf`] at local l: the mixture of the two lobe densities.
pub fn pdf_brdf(lobes: &BrdfLobes, l: Vec3) -> f32 {
    lobes.p_spec * pdf_ggx_reflect(lobes.v, l, lobes.alpha)
        + (1.0 - lobes.p_spec) * pdf_cosine_hemisphere(l.z)
}

/// Rec. 709 luminance of linear RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

// ---------------------------------------------------------------------------------------
// environment map

/// Importance sampling of an [`EnvMap`] (directions in world space, rotation included).
#[derive(Clone, Debug)]
pub struct EnvDistribution {
    kind: EnvKind,
    rotation_y: f32,
}

#[derive(Clone, Debug)]
enum EnvKind {
    /// Uniform map: uniform sphere sampling.
    Uniform,
    Map {
        w: usize,
        h: usize,
        /// p(u, v) per texel: density over [0, 1]² (integrates to 1).
        density: Vec<f32>,
        /// Row CDF, h + 1 entries from 0 to 1.
        marginal: Vec<f64>,
        /// Per row, w + 1 entries from 0 to 1.
        conditional: Vec<f64>,
    },
}

impl EnvDistribution {
    /// Build the distribution; `None` when the map is black (nothing to sample).
    pub fn new(env: &EnvMap) -> Option<Self> {
        if env.is_uniform() {
            let c = env.texels[0];
            let y = luminance(c);
            if y.is_nan() || y <= 0.0 {
                return None;
            }
            return Some(Self {
                kind: EnvKind::Uniform,
                rotation_y: env.rotation_y,
            });
        }
        let (w, h) = (env.width, env.height);
        let lum: Vec<f64> = env
            .texels
            .iter()
            .map(|c| luminance(c.max(Vec3::ZERO)) as f64)
            .collect();
        let at = |i: i64, j: i64| -> f64 {
            let i = i.rem_euclid(w as i64) as usize;
            let j = j.clamp(0, h as i64 - 1) as usize;
            lum[j * w + i]
        };
        let mut weight = vec![0.0f64; w * h];
        for j in 0..h {
            let sin_t = ((j as f64 + 0.5) / h as f64 * std::f64::consts::PI).sin();
            for i in 0..w {
                let (ii, jj) = (i as i64, j as i64);
                let own = at(ii, jj);
                let edges = at(ii - 1, jj) + at(ii + 1, jj) + at(ii, jj - 1) + at(ii, jj + 1);
                let corners = at(ii - 1, jj - 1)
                    + at(ii + 1, jj - 1)
                    + at(ii - 1, jj + 1)
                    + at(ii + 1, jj + 1);
                let filtered = own * (9.0 / 16.0) + edges * (3.0 / 32.0) + corners * (1.0 / 64.0);
                weight[j * w + i] = filtered * sin_t;
            }
        }
        let total: f64 = weight.iter().sum();
        if total.is_nan() || total <= 0.0 || total.is_infinite() {
            return None;
        }
        let mut marginal = Vec::with_capacity(h + 1);
        let mut conditional = Vec::with_capacity(h * (w + 1));
        marginal.push(0.0);
        let mut acc = 0.0;
        for j in 0..h {
            let row = &weight[j * w..(j + 1) * w];
            let row_sum: f64 = row.iter().sum();
            acc += row_sum;
            marginal.push(acc / total);
            let mut c = 0.0;
            conditional.push(0.0);
            for (i, &x) in row.iter().enumerate() {
                c += x;
                // An empty row is never chosen; give it a flat CDF so it is well formed.
                conditional.push(if row_sum > 0.0 {
                    c / row_sum
                } else {
                    (i + 1) as f64 / w as f64
                });
            }
            *conditional.last_mut().expect("row has w ≥ 1 entries") = 1.0;
        }
        *marginal.last_mut().expect("h ≥ 1") = 1.0;
        let scale = (w * h) as f64 / total;
        let density = weight.iter().map(|&x| (x * scale) as f32).collect();
        Some(Self {
            kind: EnvKind::Map {
                w,
                h,
                density,
                marginal,
                conditional,
            },
            rotation_y: env.rotation_y,
        })
    }

    fn to_world(&self, d: Vec3) -> Vec3 {
        if self.rotation_y == 0.0 {
            return d;
        }
        let (s, c) = self.rotation_y.sin_cos();
        Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
    }

    fn to_map(&self, d: Vec3) -> Vec3 {
        if self.rotation_y == 0.0 {
            return d;
        }
        let (s, c) = (-self.rotation_y).sin_cos();
        Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
    }

    /// A world direction and its solid-angle density (> 0), or `None` for a degenerate draw
    /// at a pole.
    pub fn sample(&self, u: (f64, f64)) -> Option<(Vec3, f32)> {
        match &self.kind {
            EnvKind::Uniform => {
                let d = sample_uniform_sphere(Vec2::new(u.0 as f32, u.1 as f32));
                Some((d, pdf_uniform_sphere()))
            }
            EnvKind::Map {
                w,
                h,
                density,
                marginal,
                conditional,
            } => {
                let (w, h) = (*w, *h);
                let (j, dv) = invert_cdf(marginal, u.0);
                let row = &conditional[j * (w + 1)..(j + 1) * (w + 1)];
                let (i, du) = invert_cdf(row, u.1);
                let uu = ((i as f64 + du) / w as f64) as f32;
                let vv = ((j as f64 + dv) / h as f64) as f32;
                let sin_t = (vv * PI).sin();
                let p = density[j * w + i];
                if sin_t <= 1e-6 || p <= 0.0 {
                    return None;
                }
                let d = self.to_world(uv_to_dir(uu, vv));
                Some((d, p / (2.0 * PI * PI * sin_t)))
            }
        }
    }

    /// Solid-angle density of [`Self::sample`] at world direction `d` (unit).
    pub fn pdf(&self, d: Vec3) -> f32 {
        match &self.kind {
            EnvKind::Uniform => pdf_uniform_sphere(),
            EnvKind::Map { w, h, density, .. } => {
                let m = self.to_map(d);
                let sin_t = (1.0 - m.y * m.y).max(0.0).sqrt();
                if sin_t <= 1e-6 {
                    return 0.0;
                }
                let (u, v) = dir_to_uv(m);
                let i = ((u * *w as f32) as usize).min(w - 1);
                let j = ((v * *h as f32) as usize).min(h - 1);
                density[j * w + i] / (2.0 * PI * PI * sin_t)
            }
        }
    }
}

/// Find the interval k of a CDF (0 = c[0] ≤ … ≤ c[n] = 1) containing x, and where in it x
/// falls, in [0, 1). Empty intervals are never returned.
fn invert_cdf(cdf: &[f64], x: f64) -> (usize, f64) {
    let n = cdf.len() - 1;
    // First index whose value exceeds x, minus one: the interval with c[k] ≤ x < c[k+1].
    let k = cdf
        .partition_point(|&c| c <= x)
        .saturating_sub(1)
        .min(n - 1);
    let width = cdf[k + 1] - cdf[k];
    let t = if width > 0.0 {
        ((x - cdf[k]) / width).clamp(0.0, 1.0 - f64::EPSILON)
    } else {
        0.5
    };
    (k, t)
}
