//! Every BRDF term, scalar f32 and each of the 8 lanes, against the f64 oracle.

use glam::{DVec3, Vec3};
use specula::internals::brdf::{self, BrdfParams, BrdfParams8, KMode, Surface8, oracle};
use specula::internals::simd::{F8, V3x8};

const ROUGH: [f32; 8] = [0.0, 1e-8, 0.045, 0.1, 0.3, 0.5, 0.8, 1.0];
const COS: [f32; 9] = [0.0, 1e-4, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0];

/// Relative error with a floor, so values near 0 are compared absolutely.
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-3)
}

#[test]
fn ggx_d_scalar_and_lanes_match_oracle() {
    let mut worst: f64 = 0.0;
    for &r in &ROUGH {
        let alpha = brdf::clamp_roughness(r).powi(2);
        for chunk in COS.chunks(8) {
            let mut nh = [1.0f32; 8];
            nh[..chunk.len()].copy_from_slice(chunk);
            let d8 = brdf::ggx_d8(F8::from(nh), F8::splat(alpha)).to_array();
            for i in 0..8 {
                let want = oracle::ggx_d(nh[i] as f64, alpha as f64);
                worst = worst
                    .max(rel(brdf::ggx_d(nh[i], alpha) as f64, want))
                    .max(rel(d8[i] as f64, want));
            }
        }
    }
    // The textbook nh²(α²−1)+1 lost 0.6% at the peak for α = 0.045² in f32; the
    // (1−nh)(1+nh) form measured 2.2e-7 (f32 rounding). 1e-6 leaves 4× margin.
    assert!(worst < 1e-6, "worst relative error {worst}");
}

#[test]
fn smith_vis_matches_oracle_g_over_denominator() {
    let mut worst: f64 = 0.0;
    for &r in &ROUGH {
        let rc = brdf::clamp_roughness(r);
        for mode in [KMode::Punctual, KMode::Ibl] {
            let k = brdf::smith_k(rc, mode);
            let ko = oracle::k(rc as f64, mode == KMode::Ibl);
            assert!(rel(k as f64, ko) < 1e-6);
            for &nv in &COS[1..] {
                let nl8 = F8::from([1e-4, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0]);
                let v8 = brdf::smith_vis8(F8::splat(nv), nl8, F8::splat(k)).to_array();
                for (i, &nl) in nl8.to_array().iter().enumerate() {
                    let want =
                        oracle::smith_g(nl as f64, nv as f64, ko) / (4.0 * nl as f64 * nv as f64);
                    worst = worst
                        .max(rel(brdf::smith_vis(nv, nl, k) as f64, want))
                        .max(rel(v8[i] as f64, want));
                }
            }
        }
    }
    // Same function with n·x cancelled: only f32 rounding remains (measured 2.7e-7).
    assert!(worst < 1e-6, "worst relative error {worst}");
}

#[test]
fn schlick_f_matches_oracle_including_endpoints() {
    for &f0 in &[0.0f32, 0.001, 0.04, 0.5, 1.0] {
        let f90 = brdf::f90_of(3.0 * f0);
        assert!((f90 as f64 - oracle::f90(glam::DVec3::splat(f0 as f64))).abs() < 1e-7);
        let lh8 = F8::from([0.0, 1e-4, 0.1, 0.3, 0.5, 0.7, 0.99, 1.0]);
        let f8 = brdf::schlick_f8(F8::splat(f0), F8::splat(f90), lh8).to_array();
        for (i, &lh) in lh8.to_array().iter().enumerate() {
            let want = oracle::schlick_f(f0 as f64, f90 as f64, lh as f64);
            assert!((brdf::schlick_f(f0, f90, lh) as f64 - want).abs() < 1e-6);
            assert!((f8[i] as f64 - want).abs() < 1e-6, "lane {i}");
        }
    }
    // F0 = 0 is no specular at all (pure Lambert); every grey F0 ≥ 1/49.5 ≈ 0.0202 (all
    // real materials) has f90 = 1, the seed's Schlick exactly.
    assert_eq!(brdf::f90_of(0.0), 0.0);
    assert_eq!(brdf::f90_of(3.0 * 0.0203), 1.0);
    assert!(brdf::f90_of(3.0 * 0.0200) < 1.0);
}

/// Unit vector at polar angle acos(c) from +Z, azimuth phi.
fn dir(c: f32, phi: f32) -> Vec3 {
    let s = (1.0 - c * c).max(0.0).sqrt();
    Vec3::new(s * phi.cos(), s * phi.sin(), c)
}

#[test]
fn full_brdf_scalar_and_every_lane_match_oracle() {
    let n = Vec3::Z;
    let mats = [
        (Vec3::new(0.9, 0.6, 0.3), 0.0, 0.5),
        (Vec3::new(1.0, 0.78, 0.34), 1.0, 0.5),
        (Vec3::splat(0.5), 0.5, 0.0),
    ];
    let mut cases = Vec::new();
    for &(base, metallic, refl) in &mats {
        for &r in &ROUGH {
            for &nv in &COS {
                for &nl in &COS {
                    for &phi in &[0.0f32, 1.0, std::f32::consts::PI] {
                        cases.push((base, metallic, r, refl, dir(nv, 0.0), dir(nl, phi)));
                    }
                }
                // l = −v: h is undefined; n·l ≤ 0, so the contribution must be exactly 0.
                let v = dir(nv, 0.3);
                cases.push((base, metallic, r, refl, v, -v));
            }
        }
    }
    let mut worst: f64 = 0.0;
    for batch in cases.chunks(8) {
        let mut b = batch.to_vec();
        while b.len() < 8 {
            b.push(b[0]);
        }
        let params: [BrdfParams; 8] =
            std::array::from_fn(|i| BrdfParams::new(b[i].0, b[i].1, b[i].2, b[i].3));
        let p8 = BrdfParams8::from_lanes(&params);
        let v8 = V3x8::from_lanes(std::array::from_fn(|i| b[i].4));
        let l8 = V3x8::from_lanes(std::array::from_fn(|i| b[i].5));
        let s8 = Surface8::new(V3x8::splat(n), v8, &p8);
        let out8 = brdf::eval_cos8(&p8, &s8, l8);
        for i in 0..8 {
            let (base, metallic, r, refl, v, l) = b[i];
            let op = oracle::Params::new(base.as_dvec3(), metallic as f64, r as f64, refl as f64);
            let want = oracle::eval_cos(&op, DVec3::Z, v.as_dvec3(), l.as_dvec3(), false);
            let scalar = brdf::eval_cos(&params[i], n, v, l, KMode::Punctual);
            let lane = out8.lane(i);
            for c in 0..3 {
                assert!(
                    scalar[c].is_finite()
                        && lane[c].is_finite()
                        && scalar[c] >= 0.0
                        && lane[c] >= 0.0
                );
                worst = worst
                    .max(rel(scalar[c] as f64, want[c]))
                    .max(rel(lane[c] as f64, want[c]));
            }
            if l.dot(n) <= 0.0 {
                assert_eq!(lane, Vec3::ZERO, "no light from below the horizon");
            }
        }
    }
    // Relative to max(value, 1e-3). Measured 7.8e-7 with sin²θh = |n×h|² and true
    // divisions; with `F8::recip` (12-bit) in normalize it was 49× off at grazing l ≈ −v,
    // and with the textbook D 0.6%: 5e-6 catches both.
    assert!(worst < 5e-6, "worst relative error {worst}");
}
