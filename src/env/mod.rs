//! The environment: equirectangular HDR maps and what image lighting derives from them.
//!
//! Takes: an [`crate::scene::Environment`] (a uniform colour or a map file). Produces: an
//! [`EnvMap`] of cleaned linear radiance with the scene's intensity and rotation applied,
//! which every renderer samples the same way.
//!
//! The files, in data-flow order: [`load`] (EXR/HDR decode and cleaning) → [`cubemap`]
//! (equirect → bordered cube faces, mips, 8-lane seamless sampling) → [`prefilter`]
//! (GGX-prefiltered specular levels), [`sh`] (SH9 and the irradiance cube), [`dfg`] (the
//! split sum's scale/bias table) → [`prepare`] (builds them, through the on-disk [`cache`])
//! → [`ibl`] (the prepared data and its lookups). [`distribution`] importance-samples the
//! map for the path tracer and the Monte Carlo image light. The split-sum shader itself is
//! `shade::ibl`.
//!
//! Orientation (fixed by a test with a sun map): row 0 is the zenith (+Y), the last row the
//! nadir; the map's centre column (u = 0.5) looks along −Z (the default view direction), and
//! u increases towards +X, so a camera looking along −Z sees the map unmirrored:
//!
//! ```text
//! u = 0.5 + atan2(d.x, −d.z) / 2π        v = acos(d.y) / π
//! d = (sin θ sin φ, cos θ, −sin θ cos φ)   θ = v π,  φ = (u − 0.5) 2π
//! ```
//! `rotation_y` turns the environment about +Y by that many degrees (counter-clockwise seen
//! from above): the radiance arriving from direction d is the map's at R(−rotation_y)·d.

pub mod cache;
pub mod cubemap;
pub mod dfg;
pub mod distribution;
pub mod ibl;
pub mod lights;
pub mod load;
pub mod prefilter;
pub mod prepare;
pub mod sh;

pub use distribution::EnvDistribution;
pub use ibl::{DiffuseMode, Ibl, IblSettings};
pub use load::load_environment;
pub use prepare::{PrepareReport, prepare_scene_light};

use crate::simd::{F8, I8, V3x8, gather_rgb_pair8, gather_with, i8_bits_to_f8, mask_bits, splat};
use glam::Vec3;
use std::f32::consts::{PI, TAU};

/// An equirectangular radiance map, `width × height` texels, row-major from the zenith row.
/// Texel (i, j) covers u ∈ [i/w, (i+1)/w), v ∈ [j/h, (j+1)/h); its value is at the centre.
#[derive(Clone, Debug)]
pub struct EnvMap {
    pub width: usize,
    pub height: usize,
    /// Linear RGB radiance, finite and non-negative, intensity already applied.
    pub texels: Vec<Vec3>,
    /// Rotation about +Y in radians (applied at lookup via [`EnvMap::to_map`]).
    pub rotation_y: f32,
}

/// Rec. 709 luminance of linear RGB in f64: the measure by which the map's bright regions
/// are found ([`lights::extract`], `shade::occlusion`).
pub fn luminance_f64(c: glam::DVec3) -> f64 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Map direction (unit) → (u, v) in [0, 1]², in the map's own frame.
#[inline]
pub fn dir_to_uv(d: Vec3) -> (f32, f32) {
    let u = 0.5 + d.x.atan2(-d.z) / (2.0 * PI);
    let v = d.y.clamp(-1.0, 1.0).acos() / PI;
    (u.rem_euclid(1.0), v)
}

/// (u, v) → unit direction, in the map's own frame.
#[inline]
pub fn uv_to_dir(u: f32, v: f32) -> Vec3 {
    let (st, ct) = (v * PI).sin_cos();
    let (sp, cp) = ((u - 0.5) * 2.0 * PI).sin_cos();
    Vec3::new(st * sp, ct, -st * cp)
}

impl EnvMap {
    /// A map of one constant radiance (a uniform environment), 1×1 texel.
    pub fn uniform(radiance: Vec3) -> Self {
        Self {
            width: 1,
            height: 1,
            texels: vec![radiance],
            rotation_y: 0.0,
        }
    }

    /// True for a map with a single texel (uniform radiance).
    pub fn is_uniform(&self) -> bool {
        self.texels.len() == 1
    }

    /// World direction → the map's frame (undo `rotation_y`).
    #[inline]
    pub fn to_map(&self, d: Vec3) -> Vec3 {
        if self.rotation_y == 0.0 {
            return d;
        }
        let (s, c) = (-self.rotation_y).sin_cos();
        Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
    }

    /// The map's frame → world direction (apply `rotation_y`).
    #[inline]
    pub fn to_world(&self, d: Vec3) -> Vec3 {
        let (s, c) = self.rotation_y.sin_cos();
        Vec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z)
    }

    #[inline]
    pub fn texel(&self, i: usize, j: usize) -> Vec3 {
        self.texels[j * self.width + i]
    }

    /// Radiance arriving from world direction `d`: bilinear between texel centres,
    /// wrapping in u and clamping in v.
    pub fn radiance(&self, d: Vec3) -> Vec3 {
        if self.is_uniform() {
            return self.texels[0];
        }
        let (u, v) = dir_to_uv(self.to_map(d));
        let x = u * self.width as f32 - 0.5;
        let y = (v * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let w = self.width as i64;
        let i0 = (x0 as i64).rem_euclid(w) as usize;
        let i1 = (x0 as i64 + 1).rem_euclid(w) as usize;
        let j0 = y0 as usize;
        let j1 = (j0 + 1).min(self.height - 1);
        let top = self.texel(i0, j0).lerp(self.texel(i1, j0), fx);
        let bot = self.texel(i0, j1).lerp(self.texel(i1, j1), fx);
        top.lerp(bot, fy)
    }

    /// [`EnvMap::radiance`] in f64 (the test oracle of both).
    pub fn radiance_f64(&self, d: glam::DVec3) -> glam::DVec3 {
        if self.is_uniform() {
            return self.texels[0].as_dvec3();
        }
        let (s, c) = (-(self.rotation_y as f64)).sin_cos();
        let m = glam::DVec3::new(c * d.x + s * d.z, d.y, -s * d.x + c * d.z).normalize();
        let u = (0.5 + m.x.atan2(-m.z) / std::f64::consts::TAU).rem_euclid(1.0);
        let v = m.y.clamp(-1.0, 1.0).acos() / std::f64::consts::PI;
        let x = u * self.width as f64 - 0.5;
        let y = (v * self.height as f64 - 0.5).clamp(0.0, (self.height - 1) as f64);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let w = self.width as i64;
        let i0 = (x0 as i64).rem_euclid(w) as usize;
        let i1 = (x0 as i64 + 1).rem_euclid(w) as usize;
        let j0 = y0 as usize;
        let j1 = (j0 + 1).min(self.height - 1);
        let t = |i, j| self.texel(i, j).as_dvec3();
        let top = t(i0, j0) * (1.0 - fx) + t(i1, j0) * fx;
        let bot = t(i0, j1) * (1.0 - fx) + t(i1, j1) * fx;
        top * (1.0 - fy) + bot * fy
    }

    /// [`EnvMap::radiance`], 8 lanes: bilinear between texel centres, wrapping in u.
    pub fn radiance8(&self, d: V3x8) -> V3x8 {
        let m = self;
        if m.is_uniform() {
            return V3x8::splat(m.texels[0]);
        }
        let (s, c) = (-m.rotation_y).sin_cos();
        let d = if m.rotation_y == 0.0 {
            d
        } else {
            V3x8::new(
                splat(c) * d.x + splat(s) * d.z,
                d.y,
                splat(-s) * d.x + splat(c) * d.z,
            )
        };
        let (w, h) = (m.width as f32, m.height as f32);
        let u = splat(0.5) + d.x.atan2(-d.z) * splat(1.0 / TAU);
        let u = u - u.floor();
        let v = d.y.max(-F8::ONE).min(F8::ONE).acos() * splat(1.0 / PI);
        let x = u * splat(w) - splat(0.5);
        let y = (v * splat(h) - splat(0.5))
            .max(F8::ZERO)
            .min(splat(h - 1.0));
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        // Texel indices in integer lanes: x0 ∈ [−1, w − 1] wraps, y0 + 1 clamps.
        let (wi, hi) = (I8::splat(m.width as i32), I8::splat(m.height as i32 - 1));
        let x0i = x0.round_int();
        let i0 = x0i.simd_lt(I8::ZERO).select(x0i + wi, x0i);
        let i1 = x0i + I8::ONE;
        let i1 = i1.simd_ge(wi).select(i1 - wi, i1);
        let j0 = y0.round_int();
        let j1 = (j0 + I8::ONE).min(hi);
        // Clamped again so that a NaN direction (round_int → i32::MIN) still reads a texel.
        let wmax = wi - I8::ONE;
        let idx = |i: I8, j: I8| -> [u32; 8] {
            let (i, j) = (i.max(I8::ZERO).min(wmax), j.max(I8::ZERO).min(hi));
            (j * wi + i).to_array().map(|v| v as u32)
        };
        let g = |i: [u32; 8]| {
            let [r, gg, bb] = gather_with(&m.texels, i, |t| [t.x, t.y, t.z]);
            V3x8::new(r, gg, bb)
        };
        let lerp = |a: V3x8, b: V3x8, t: F8| (b - a).mul_add(t, a);
        // Fast path: no lane at the wrap column (i1 = i0 + 1) and no NaN lane, so each row's
        // two taps are neighbours: one pair gather per row instead of two generic gathers.
        // Same texels, same lerps: the same bits as the general path below.
        let inside =
            !i0.simd_lt(I8::ZERO) & i0.simd_lt(wmax) & !j0.simd_lt(I8::ZERO) & !j0.simd_gt(hi);
        if mask_bits(i8_bits_to_f8(inside)) == 0xFF {
            let texels: &[[f32; 3]] = bytemuck::cast_slice(&m.texels);
            let at = |j: I8| (j * wi + i0).to_array().map(|v| v as u32);
            let ([tlr, tlg, tlb], [trr, trg, trb]) = gather_rgb_pair8(texels, at(j0));
            let ([blr, blg, blb], [brr, brg, brb]) = gather_rgb_pair8(texels, at(j1));
            let top = lerp(V3x8::new(tlr, tlg, tlb), V3x8::new(trr, trg, trb), fx);
            let bot = lerp(V3x8::new(blr, blg, blb), V3x8::new(brr, brg, brb), fx);
            return lerp(top, bot, fy);
        }
        let (r0, r1) = (j0, j1);
        let top_l = g(idx(i0, r0));
        let top_r = g(idx(i1, r0));
        let bot_l = g(idx(i0, r1));
        let bot_r = g(idx(i1, r1));
        let top = lerp(top_l, top_r, fx);
        let bot = lerp(bot_l, bot_r, fx);
        lerp(top, bot, fy)
    }
}

/// Whether a scene needs its environment prepared at all: not when it gives no light and
/// no background (black, zero intensity, or both uses switched off). Skipping it skips the
/// whole image-lighting code path in the shader.
pub fn needs_preparing(env: &crate::scene::Environment) -> bool {
    (env.lighting || env.background) && !env.is_black()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uv_round_trip_and_centre_is_minus_z() {
        let d = uv_to_dir(0.5, 0.5);
        assert!((d - Vec3::NEG_Z).length() < 1e-6);
        assert!((uv_to_dir(0.75, 0.5) - Vec3::X).length() < 1e-6);
        assert!((uv_to_dir(0.3, 0.0) - Vec3::Y).length() < 1e-6);
        for (u, v) in [(0.1, 0.2), (0.6, 0.9), (0.99, 0.5)] {
            let (u2, v2) = dir_to_uv(uv_to_dir(u, v));
            assert!(
                (u - u2).abs() < 1e-5 && (v - v2).abs() < 1e-5,
                "{u},{v} -> {u2},{v2}"
            );
        }
    }

    #[test]
    fn rotation_turns_counter_clockwise_from_above() {
        let m = EnvMap {
            width: 1,
            height: 1,
            texels: vec![Vec3::ONE],
            rotation_y: PI / 2.0,
        };
        // Rotating the environment by +90° about +Y carries what was at −Z to −X.
        assert!((m.to_world(Vec3::NEG_Z) - Vec3::NEG_X).length() < 1e-6);
        assert!(
            (m.to_map(m.to_world(Vec3::new(0.3, 0.2, 0.9))) - Vec3::new(0.3, 0.2, 0.9)).length()
                < 1e-6
        );
    }
}
