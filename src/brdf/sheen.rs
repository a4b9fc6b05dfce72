//! The sheen layer (glTF `KHR_materials_sheen`): a retro-reflective fabric lobe on top of
//! the base material.
//!
//! Takes: the sheen colour (sheenColorFactor, RGB in [0, 1]) and perceptual roughness
//! (sheenRoughnessFactor), n, v, l. Produces: the lobe times n·l, the lobe's directional
//! albedo E(n·v) per material as a 16-node table, and the scale of the layer below.
//!
//! ```text
//! f_sheen = sheen_color · D(h) · V(n·v, n·l)
//! D(h)    = (2 + 1/α) · sin(θ_h)^(1/α) / (2π)          Charlie (Estevez & Kulla 2017), α = r²
//! V       = 1 / (4 (n·l + n·v − n·l · n·v))            Ashikhmin/Neubelt visibility (2013)
//! f       = f_sheen / max(E(n·v), 1) + f_below · (1 − max(sheen_color) · min(E(n·v), 1))
//! ```
//! The normalisation by max(E, 1): this D·V pair reflects more than 1 at grazing views
//! (measured E up to 5.7 at n·v = 1e-4, tests/sheen.rs), so there the lobe is scaled to
//! albedo 1. The 16 nodes are coarse near grazing, where E falls steeply: the effective
//! albedo min(E, 1) is off by up to 0.14 between the first two nodes (measured).
//! The visibility is the documented, cheap one of Neubelt & Pettineo ("Crafting a Next-Gen
//! Material Pipeline for The Order: 1886", SIGGRAPH 2013) instead of the extension text's
//! fitted Charlie visibility (its λ curve needs a table of fit constants; this one is one
//! division). E(n·v) = ∫ D V (n·l) dl is integrated numerically here (f64 midpoint rule,
//! [`sheen_albedo`]) at 16 n·v nodes for the material's roughness and linearly interpolated
//! between them — by all three renderers, so they shade the same model; the WGSL shader gets
//! the 16 nodes in its material rows. Energy: the sheen reflects at most
//! max(colour) · E(n·v) (the lobe's albedo is measured ≤ 1 in tests/materials.rs), the
//! layer below keeps 1 − max(colour) · E(n·v), so the sum is bounded whenever the base is.
//! The scale multiplies everything below (base BRDF, image light and emission), the same
//! layering rule as the clear coat ([`super::coat_fresnel`]).
//!
//! The rasterizer lights the lobe exactly for punctual lights; for the image light it uses
//! the lobe's albedo times the cosine-weighted irradiance (the lobe as Lambertian with albedo
//! colour · E(n·v), good for the wide lobes fabric uses); the path tracer integrates the
//! true lobe (MIS with a cosine-sampled component), so the agreement tests measure that
//! approximation.

use crate::simd::{F8, V3x8, select, splat};
use glam::Vec3;

/// Sheen roughness is clamped to this from below: α = 0.0049, 1/α ≈ 204 keeps
/// sin^(1/α) and (2 + 1/α) finite in f32 (Filament's sheen uses the same floor, 0.07).
pub const MIN_SHEEN_ROUGHNESS: f32 = 0.07;
/// n·v nodes of the albedo table: n·v = i / (NODES − 1).
pub const SHEEN_NODES: usize = 16;

/// α of a sheen roughness (clamped to [`MIN_SHEEN_ROUGHNESS`], 1; NaN → 1).
#[inline]
pub fn sheen_alpha(roughness: f32) -> f32 {
    let r = if roughness.is_nan() {
        1.0
    } else {
        roughness.clamp(MIN_SHEEN_ROUGHNESS, 1.0)
    };
    r * r
}

/// Charlie D from n·h (sin²θ_h = 1 − n·h²).
#[inline]
pub fn charlie_d(nh: f32, alpha: f32) -> f32 {
    let inv = 1.0 / alpha;
    let sin2 = (1.0 - nh * nh).max(0.0);
    (2.0 + inv) * sin2.powf(0.5 * inv) * (0.5 / std::f32::consts::PI)
}

/// [`charlie_d`], 8 lanes.
#[inline(always)]
pub fn charlie_d8(nh: F8, alpha: F8) -> F8 {
    let inv = F8::ONE / alpha;
    let sin2 = (F8::ONE - nh * nh).max(F8::ZERO);
    // powf through exp/ln: 0^x = 0 (ln 0 = −inf, exp(−inf) = 0).
    let p = select(
        sin2.simd_gt(F8::ZERO),
        (sin2.ln() * (splat(0.5) * inv)).exp(),
        F8::ZERO,
    );
    (splat(2.0) + inv) * p * splat(0.5 / std::f32::consts::PI)
}

/// The Ashikhmin/Neubelt visibility 1 / (4 (n·l + n·v − n·l n·v)); n·l, n·v in (0, 1].
#[inline]
pub fn sheen_vis(nv: f32, nl: f32) -> f32 {
    0.25 / (nl + nv - nl * nv)
}

/// [`sheen_vis`], 8 lanes.
#[inline(always)]
pub fn sheen_vis8(nv: F8, nl: F8) -> F8 {
    splat(0.25) / (nl + nv - nl * nv)
}

/// The sheen lobe times n·l for one light (colour not applied): D · V · n·l, zero where
/// n·l ≤ 0. `nv` is the shader's clamped n·v ([`super::shading_nv`]).
#[inline]
pub fn sheen_eval_cos(alpha: f32, n: Vec3, v: Vec3, nv: f32, l: Vec3) -> f32 {
    let nl = n.dot(l);
    if nl <= 0.0 {
        return 0.0;
    }
    let nl = nl.min(1.0);
    let h = (l + v).normalize_or_zero();
    let nh = n.dot(h).clamp(0.0, 1.0);
    charlie_d(nh, alpha) * sheen_vis(nv, nl) * nl
}

/// [`sheen_eval_cos`], 8 lanes.
#[inline(always)]
pub fn sheen_eval_cos8(alpha: F8, n: V3x8, v: V3x8, nv: F8, l: V3x8) -> F8 {
    let nl_raw = n.dot(l);
    let lit = nl_raw.simd_gt(F8::ZERO);
    let nl = nl_raw.max(splat(1e-30)).min(F8::ONE);
    let h = (l + v).normalize_or_zero();
    let nh = n.dot(h).max(F8::ZERO).min(F8::ONE);
    select(
        lit,
        charlie_d8(nh, alpha) * sheen_vis8(nv, nl) * nl,
        F8::ZERO,
    )
}

/// The lobe's directional albedo ∫ D V (n·l) dl at `nv` for α, f64 midpoint rule over
/// (θ_l, φ_l) with `nt` × 2`nt` cells (`nt` = 96 is within 3.8e-3 relative of 384 at the
/// steepest node, n·v = 1e-4; tests/sheen.rs).
pub fn sheen_albedo(nv: f64, alpha: f64, nt: usize) -> f64 {
    use std::f64::consts::PI;
    let nv = nv.clamp(super::MIN_NV as f64, 1.0);
    let v = glam::DVec3::new((1.0 - nv * nv).max(0.0).sqrt(), 0.0, nv);
    let inv = 1.0 / alpha;
    let np = 2 * nt;
    let (dt, dp) = (0.5 * PI / nt as f64, 2.0 * PI / np as f64);
    let mut sum = 0.0;
    for i in 0..nt {
        let t = (i as f64 + 0.5) * dt;
        let (st, ct) = t.sin_cos();
        for j in 0..np {
            let p = (j as f64 + 0.5) * dp;
            let l = glam::DVec3::new(st * p.cos(), st * p.sin(), ct);
            let h = (l + v).normalize_or_zero();
            let sin2 = (1.0 - h.z * h.z).max(0.0);
            let d = (2.0 + inv) * sin2.powf(0.5 * inv) / (2.0 * PI);
            let vis = 0.25 / (ct + nv - ct * nv);
            sum += d * vis * ct * st;
        }
    }
    sum * dt * dp
}

/// The albedo table of one sheen roughness: E at n·v = i / 15 (f32, from [`sheen_albedo`]).
pub fn sheen_albedo_nodes(roughness: f32) -> [f32; SHEEN_NODES] {
    let a = sheen_alpha(roughness) as f64;
    std::array::from_fn(|i| sheen_albedo(i as f64 / (SHEEN_NODES - 1) as f64, a, 96) as f32)
}

/// E(n·v) from a table: linear between the nodes.
#[inline]
pub fn sheen_albedo_lookup(nodes: &[f32; SHEEN_NODES], nv: f32) -> f32 {
    let t = nv.clamp(0.0, 1.0) * (SHEEN_NODES - 1) as f32;
    let i = (t as usize).min(SHEEN_NODES - 2);
    let f = t - i as f32;
    nodes[i] + (nodes[i + 1] - nodes[i]) * f
}

/// [`sheen_albedo_lookup`], 8 lanes, each lane reading the table at `base[lane]` of `flat`
/// (materials' tables one after another).
#[inline(always)]
pub fn sheen_albedo_lookup8(flat: &[f32], base: [u32; 8], nv: F8) -> F8 {
    let t = nv.max(F8::ZERO).min(F8::ONE) * splat((SHEEN_NODES - 1) as f32);
    let tl = crate::simd::lanes(t);
    let i: [u32; 8] = std::array::from_fn(|k| (tl[k] as u32).min(SHEEN_NODES as u32 - 2));
    let f = t - F8::from(std::array::from_fn::<f32, 8, _>(|k| i[k] as f32));
    let e0 = crate::simd::gather8(flat, std::array::from_fn(|k| base[k] + i[k]));
    let e1 = crate::simd::gather8(flat, std::array::from_fn(|k| base[k] + i[k] + 1));
    (e1 - e0).mul_add(f, e0)
}

/// Roughness nodes of [`sheen_albedo_table`] (sheenRoughnessTexture's per-pixel roughness):
/// evenly spaced over the clamped range [0.07, 1].
pub const SHEEN_ROUGH_NODES: usize = 24;

/// The albedo tables of [`SHEEN_ROUGH_NODES`] roughnesses, one [`sheen_albedo_nodes`] row
/// each, row `j` at roughness 0.07 + 0.93 · j / 23; computed once, on first use (only a
/// material with a sheenRoughnessTexture reads it; ~7·10⁶ integrand evaluations).
pub fn sheen_albedo_table() -> &'static [f32] {
    static TABLE: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        (0..SHEEN_ROUGH_NODES)
            .flat_map(|j| sheen_albedo_nodes(rough_node(j)))
            .collect()
    })
}

/// Roughness of row `j` of [`sheen_albedo_table`].
pub fn rough_node(j: usize) -> f32 {
    let span = 1.0 - MIN_SHEEN_ROUGHNESS;
    MIN_SHEEN_ROUGHNESS + span * j as f32 / (SHEEN_ROUGH_NODES - 1) as f32
}

/// The row coordinate of roughness `r` in [`sheen_albedo_table`] (clamped as
/// [`sheen_alpha`] clamps; NaN → 1).
#[inline]
fn rough_coord(r: f32) -> f32 {
    let r = if r.is_nan() {
        1.0
    } else {
        r.clamp(MIN_SHEEN_ROUGHNESS, 1.0)
    };
    (r - MIN_SHEEN_ROUGHNESS) * ((SHEEN_ROUGH_NODES - 1) as f32 / (1.0 - MIN_SHEEN_ROUGHNESS))
}

/// E(n·v) at a per-pixel roughness `r`: [`sheen_albedo_table`], linear in n·v within a row
/// ([`sheen_albedo_lookup`]) and linear between the two rows around `r`. At a node's
/// roughness it is that roughness's own table (bit for bit).
#[inline]
pub fn sheen_albedo_rough(r: f32, nv: f32) -> f32 {
    let flat = sheen_albedo_table();
    let t = rough_coord(r);
    let j = (t as usize).min(SHEEN_ROUGH_NODES - 2);
    let f = t - j as f32;
    let row = |j: usize| -> &[f32; SHEEN_NODES] {
        flat[j * SHEEN_NODES..(j + 1) * SHEEN_NODES]
            .try_into()
            .expect("a row")
    };
    let e0 = sheen_albedo_lookup(row(j), nv);
    let e1 = sheen_albedo_lookup(row(j + 1), nv);
    (e1 - e0).mul_add(f, e0)
}

/// [`sheen_albedo_rough`], 8 lanes (each lane its own roughness and n·v).
#[inline(always)]
pub fn sheen_albedo_rough8(r: F8, nv: F8) -> F8 {
    let flat = sheen_albedo_table();
    let rl = crate::simd::lanes(r);
    let t: [f32; 8] = std::array::from_fn(|k| rough_coord(rl[k]));
    let j: [u32; 8] = std::array::from_fn(|k| (t[k] as u32).min(SHEEN_ROUGH_NODES as u32 - 2));
    let f = F8::from(std::array::from_fn::<f32, 8, _>(|k| t[k] - j[k] as f32));
    let n = SHEEN_NODES as u32;
    let e0 = sheen_albedo_lookup8(flat, j.map(|j| j * n), nv);
    let e1 = sheen_albedo_lookup8(flat, j.map(|j| (j + 1) * n), nv);
    (e1 - e0).mul_add(f, e0)
}

/// [`sheen_alpha`], 8 lanes.
#[inline(always)]
pub fn sheen_alpha8(roughness: F8) -> F8 {
    let l = crate::simd::lanes(roughness);
    F8::from(std::array::from_fn::<f32, 8, _>(|k| sheen_alpha(l[k])))
}

/// The scale of the layer below the sheen: 1 − max(colour) · min(E(n·v), 1).
#[inline]
pub fn sheen_below_scale(color: Vec3, e: f32) -> f32 {
    1.0 - color.max_element() * e.min(1.0)
}

/// The lobe's normalisation 1 / max(E(n·v), 1): Charlie with this visibility reflects more
/// than it receives at grazing views (tests/sheen.rs),
/// so there the lobe is scaled to albedo 1; elsewhere it is 1 (no change). Measured raw E:
/// up to 5.7 at n·v = 1e-4 (tests/sheen.rs).
#[inline]
pub fn sheen_norm(e: f32) -> f32 {
    1.0 / e.max(1.0)
}

/// [`sheen_norm`], 8 lanes.
#[inline(always)]
pub fn sheen_norm8(e: F8) -> F8 {
    F8::ONE / e.max(F8::ONE)
}

/// [`sheen_below_scale`], 8 lanes.
#[inline(always)]
pub fn sheen_below_scale8(color: V3x8, e: F8) -> F8 {
    F8::ONE - color.x.max(color.y).max(color.z) * e.min(F8::ONE)
}

/// Whether a material has a sheen layer (some channel of its colour above 0).
pub fn has_sheen(m: &crate::scene::Material) -> bool {
    m.sheen_color.max_element() > 0.0
}

/// f64 twins for the lane tests.
pub mod oracle {
    /// Charlie D in f64.
    pub fn charlie_d(nh: f64, alpha: f64) -> f64 {
        let inv = 1.0 / alpha;
        let sin2 = (1.0 - nh * nh).max(0.0);
        (2.0 + inv) * sin2.powf(0.5 * inv) / (2.0 * std::f64::consts::PI)
    }
    /// The visibility in f64.
    pub fn sheen_vis(nv: f64, nl: f64) -> f64 {
        0.25 / (nl + nv - nl * nv)
    }
    /// D · V · n·l in f64 (zero where n·l ≤ 0).
    pub fn sheen_eval_cos(
        alpha: f64,
        n: glam::DVec3,
        v: glam::DVec3,
        nv: f64,
        l: glam::DVec3,
    ) -> f64 {
        let nl = n.dot(l);
        if nl <= 0.0 {
            return 0.0;
        }
        let nl = nl.min(1.0);
        let h = (l + v).normalize_or_zero();
        let nh = n.dot(h).clamp(0.0, 1.0);
        charlie_d(nh, alpha) * sheen_vis(nv, nl) * nl
    }
    /// Linear table lookup in f64.
    pub fn sheen_albedo_lookup(nodes: &[f32; super::SHEEN_NODES], nv: f64) -> f64 {
        let t = nv.clamp(0.0, 1.0) * (super::SHEEN_NODES - 1) as f64;
        let i = (t as usize).min(super::SHEEN_NODES - 2);
        let f = t - i as f64;
        nodes[i] as f64 + (nodes[i + 1] as f64 - nodes[i] as f64) * f
    }
}
