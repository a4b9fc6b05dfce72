//! The environment's brightest compact regions as a few spherical-cap lights, taken out of
//! the split sum and shaded with the exact BRDF.
//!
//! Takes: the cleaned equirect ([`EnvMap`]) and a light count K. Produces: the map with the
//! extracted radiance removed (what the prefiltered specular cube is built from, see
//! [`super::prepare`]) and K [`CapLight`]s (direction, ∫L dω of the extracted radiance,
//! angular radius), which [`crate::shade::ibl`] adds back per pixel as specular from
//! area lights.
//!
//! Why: on `textured-studio` the default image light's error (FLIP 0.136 against a
//! reference of noise 0.038, where Monte Carlo image light with 16 samples reaches 0.048)
//! sits on the polished gold floor squares seen at grazing view. Measured there
//! (`examples` probes, 2026-12-18, floor normal, roughness 0.25–0.6): the radiance cube is
//! not the problem — Monte Carlo integration over the cube's mip 0 equals the equirect's to
//! 0.3% — and neither is light leaking from below the horizon (lowering the lookup level so
//! the lobe stays above it makes the error *worse*). The error is the lobe's shape meeting
//! a map whose power is concentrated: `studio` keeps 56% of its power in texels brighter
//! than 100× its mean (the ring light and the soft box), so whether the true, stretched,
//! horizon-clipped GGX lobe at grazing view reaches one of them decides the pixel, and the
//! split sum's round lobe at the dominant direction (or filtered importance sampling's
//! box-filtered mips, still off by up to 1.6× at 256 samples) gets that wrong both ways.
//! Evaluating those few regions as area lights with the real BRDF (its horizon through
//! n·l, its stretch through the real v) and prefiltering only the rest removes most of it.
//!
//! Extraction: the excess of every texel over `THRESHOLD` × the map's mean luminance
//! (solid-angle weighted) is the bright part; the brightest excess texel (by power) seeds a
//! light that gathers all excess within `CONE_DEG` of it; repeated K times. A light's
//! direction is the power-weighted mean direction, its radius from the mean resultant
//! length m of its texels (a uniform cap of half-angle θ has m = (1 + cos θ)/2). Excess
//! left after K lights stays in the map. A uniform map, or one without texels over the
//! threshold, gives no light. The shading of a light: [`crate::shade::ibl::cap_lights`].
//!
//! Measured (960×540, rasterizer vs the bench's cached references, visibility off; FLIP
//! mean; docs/accuracy-grazing.md has the table, the commands and the reference noise):
//! `textured-studio` 0.1356 → 0.0655 with 8 lights, `spheres-studio` 0.0585 → 0.0505, but
//! `spheres-esplanade` 0.0471 → 0.0540 and `suzanne-esplanade` 0.0324 → 0.0357, so it is a
//! knob (`--ibl-lights N`), off by default. Threshold 1× (vs 2× and 5×: 0.0725 and 0.0814
//! on `textured`) and the 20° cone (10° and 40° within 0.0004) were chosen on `textured`.

use super::{EnvMap, luminance_f64 as luminance, uv_to_dir};
use glam::{DVec3, Vec3};

/// A texel is bright where its luminance exceeds this multiple of the map's mean.
pub const THRESHOLD: f64 = 1.0;
/// Half-angle of the cone a light gathers excess radiance from, degrees.
pub const CONE_DEG: f64 = 20.0;
/// The most lights accepted by the settings.
pub const MAX_LIGHTS: u32 = 8;

/// One extracted light: a spherical cap of radiance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CapLight {
    /// World direction of the cap's centre (unit).
    pub dir: Vec3,
    /// ∫ L dω of the extracted radiance (RGB): the irradiance it delivers on a surface
    /// facing it.
    pub power: Vec3,
    /// cos and sin of the cap's angular radius.
    pub cos_r: f32,
    pub sin_r: f32,
}

/// Split `env` into (the map without its `count` brightest regions, those regions as
/// lights). Deterministic (sequential f64 sums).
pub fn extract(env: &EnvMap, count: u32) -> (EnvMap, Vec<CapLight>) {
    let (w, h) = (env.width, env.height);
    if count == 0 || env.is_uniform() || w == 0 || h == 0 {
        return (env.clone(), Vec::new());
    }
    let texel_dw = |j: usize| {
        let theta = std::f64::consts::PI * (j as f64 + 0.5) / h as f64;
        (std::f64::consts::TAU / w as f64) * (std::f64::consts::PI / h as f64) * theta.sin()
    };
    let (mut sum, mut wsum) = (0.0f64, 0.0f64);
    for j in 0..h {
        let dw = texel_dw(j);
        for i in 0..w {
            sum += luminance(env.texel(i, j).as_dvec3()) * dw;
            wsum += dw;
        }
    }
    let t = THRESHOLD * sum / wsum.max(1e-300);
    let mut rest = env.texels.clone();
    // The excess of each bright texel (zero elsewhere).
    let mut excess: Vec<Vec3> = env
        .texels
        .iter()
        .map(|&c| {
            let l = luminance(c.as_dvec3());
            if l > t {
                c - c * (t / l) as f32
            } else {
                Vec3::ZERO
            }
        })
        .collect();
    let dir = |x: usize| {
        let (i, j) = (x % w, x / w);
        env.to_world(uv_to_dir(
            (i as f32 + 0.5) / w as f32,
            (j as f32 + 0.5) / h as f32,
        ))
    };
    let cos_cone = CONE_DEG.to_radians().cos() as f32;
    let mut lights = Vec::new();
    for _ in 0..count {
        let mut best = (0.0f64, usize::MAX);
        for (x, e) in excess.iter().enumerate() {
            let p = luminance(e.as_dvec3()) * texel_dw(x / w);
            if p > best.0 {
                best = (p, x);
            }
        }
        if best.1 == usize::MAX {
            break;
        }
        let seed = dir(best.1);
        let (mut power, mut mean, mut wl) = (DVec3::ZERO, DVec3::ZERO, 0.0f64);
        for x in 0..w * h {
            if excess[x] == Vec3::ZERO {
                continue;
            }
            let d = dir(x);
            if d.dot(seed) < cos_cone {
                continue;
            }
            let e = excess[x].as_dvec3() * texel_dw(x / w);
            power += e;
            let l = luminance(e);
            mean += d.as_dvec3() * l;
            wl += l;
            rest[x] = (rest[x] - excess[x]).max(Vec3::ZERO);
            excess[x] = Vec3::ZERO;
        }
        let m = mean.length() / wl.max(1e-300);
        let cos_r = (2.0 * m - 1.0).clamp(0.0, 1.0);
        lights.push(CapLight {
            dir: mean.normalize_or_zero().as_vec3(),
            power: power.as_vec3(),
            cos_r: cos_r as f32,
            sin_r: (1.0 - cos_r * cos_r).max(0.0).sqrt() as f32,
        });
    }
    let map = EnvMap {
        texels: rest,
        ..env.clone()
    };
    (map, lights)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dim map with one bright square: one light, at the square, carrying its excess;
    /// the power of map + light equals the original's.
    #[test]
    fn one_bright_patch_becomes_one_light_and_power_is_kept() {
        let (w, h) = (64usize, 32usize);
        let mut texels = vec![Vec3::splat(0.1); w * h];
        for j in 10..13 {
            for i in 20..23 {
                texels[j * w + i] = Vec3::splat(500.0);
            }
        }
        let env = EnvMap {
            width: w,
            height: h,
            texels,
            rotation_y: 0.0,
        };
        let (rest, lights) = extract(&env, 4);
        assert_eq!(lights.len(), 1);
        let centre = uv_to_dir(21.5 / w as f32, 11.5 / h as f32);
        assert!(lights[0].dir.dot(centre) > 0.999, "{:?}", lights[0]);
        let power = |m: &EnvMap| {
            let mut s = DVec3::ZERO;
            for j in 0..h {
                let th = std::f64::consts::PI * (j as f64 + 0.5) / h as f64;
                let dw =
                    std::f64::consts::TAU / w as f64 * std::f64::consts::PI / h as f64 * th.sin();
                for i in 0..w {
                    s += m.texel(i, j).as_dvec3() * dw;
                }
            }
            s
        };
        let total = power(&rest) + lights[0].power.as_dvec3();
        let before = power(&env);
        assert!(((total - before).length() / before.length()) < 1e-5);
        // The rest is capped at the threshold: no texel stays far above the mean.
        assert!(rest.texels.iter().all(|c| c.x < 100.0));
    }
}
