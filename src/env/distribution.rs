//! Importance sampling of an environment map: the distribution the path tracer and the
//! importance-sampled image light draw directions from.
//!
//! Takes: an [`EnvMap`] (cleaned, rotation set). Produces: an [`EnvDistribution`] that
//! samples world directions with their density in solid angle, and evaluates that density.
//!
//! A 2D piecewise-constant distribution over the lat-long texels, weighted by luminance ×
//! sin θ, sampled by inverting the marginal (rows) and conditional (columns) CDFs. The
//! weight of a texel is the integral of the map's *bilinear* reconstruction over it (9/16
//! own, 3/32 per edge neighbour, 1/64 per corner), so every direction where
//! [`EnvMap::radiance`] is non-zero has a non-zero density. pdf(ω) = p(u, v) / (2π² sin θ).
//! A uniform map is sampled uniformly over the sphere. The chi-square tests in
//! `tests/pathtrace.rs` check sampler against density.

use super::{EnvMap, dir_to_uv, uv_to_dir};
use crate::brdf::sampling::{luminance, pdf_uniform_sphere, sample_uniform_sphere};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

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
