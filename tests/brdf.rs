//! Every BRDF term, scalar f32 and each of the 8 lanes, against the f64 oracle.

use glam::{DVec3, Vec3};
use specula::internals::brdf::{
    self, BrdfParams, BrdfParams8, Geometry, KMode, Surface8, oracle, sampling,
};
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
fn g1_terms_match_their_closed_forms_scalar_and_every_lane() {
    let nx8 = F8::from([1e-4, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0]);
    let (mut worst_schlick, mut worst_exact): (f64, f64) = (0.0, 0.0);
    for &r in &ROUGH {
        let rc = brdf::clamp_roughness(r);
        let alpha = rc * rc;
        // Schlick-GGX: n·x / ((n·x)(1 − k) + k), both k.
        for mode in [KMode::Punctual, KMode::Ibl] {
            let k = brdf::smith_k(rc, mode);
            let ko = oracle::k(rc as f64, mode == KMode::Ibl);
            let g8 = brdf::schlick_g1_8(nx8, F8::splat(k)).to_array();
            for (i, &nx) in nx8.to_array().iter().enumerate() {
                let want = oracle::smith_g1(nx as f64, ko);
                worst_schlick = worst_schlick
                    .max(rel(brdf::schlick_g1(nx, k) as f64, want))
                    .max(rel(g8[i] as f64, want));
            }
        }
        // Exact Smith-GGX: 2 n·x / (n·x + √(α² + (1 − α²) n·x²)) against the textbook
        // 1 / (1 + Λ), Λ = (√(1 + α² tan²θ) − 1)/2, and against the sampler's vector form;
        // its square root S_x against n·x (1 + 2Λ).
        let g8 = brdf::smith_g1_8(nx8, F8::splat(alpha)).to_array();
        let s8 = brdf::smith_s8(nx8, F8::splat(alpha)).to_array();
        for (i, &nx) in nx8.to_array().iter().enumerate() {
            let want = oracle::ggx_g1(nx as f64, alpha as f64);
            let w = Vec3::new((1.0 - nx * nx).sqrt(), 0.0, nx);
            let want_s = nx as f64 * (1.0 + 2.0 * oracle::ggx_lambda(nx as f64, alpha as f64));
            worst_exact = worst_exact
                .max(rel(brdf::smith_g1(nx, alpha) as f64, want))
                .max(rel(g8[i] as f64, want))
                .max(rel(sampling::smith_g1_ggx(w, alpha) as f64, want))
                .max(rel(brdf::smith_s(nx, alpha) as f64, want_s))
                .max(rel(s8[i] as f64, want_s));
        }
    }
    // f32 rounding of one division and one square root (measured in the output).
    eprintln!("G1 vs closed form: Schlick-GGX {worst_schlick:.2e}, exact {worst_exact:.2e}");
    assert!(worst_schlick < 1e-6 && worst_exact < 1e-6);
}

/// ∫ ⟨v·m⟩ D(m) dm over microfacet normals m: GGX's own parameterisation (u → cos²θm =
/// (1 − u)/(1 + (α² − 1)u) carries D(m)(n·m) dm to du dφ/2π), the azimuth in closed form
/// (∫ max(0, a cos φ + b) dφ, no kink left for the quadrature), the midpoint rule over
/// t = √(1 − u) (the integrand grows as 1/cos θm ∝ 1/√(1 − u) towards the horizon).
fn projected_microfacet_area(nv: f64, alpha: f64) -> f64 {
    use std::f64::consts::TAU;
    let sv = (1.0 - nv * nv).sqrt();
    let nu = 100_000;
    let mut s = 0.0;
    for i in 0..nu {
        let t = (i as f64 + 0.5) / nu as f64;
        let u = 1.0 - t * t;
        let c2 = t * t / (1.0 + (alpha * alpha - 1.0) * u);
        let (c, sn) = (c2.sqrt(), (1.0 - c2).max(0.0).sqrt());
        // v·m = a cos φ + b.
        let (a, b) = (sv * sn, nv * c);
        let phi_integral = if b >= a {
            TAU * b
        } else {
            2.0 * (b * (-b / a).acos() + (a * a - b * b).sqrt())
        };
        // du = 2t dt.
        s += phi_integral / (TAU * c) * 2.0 * t;
    }
    s / nu as f64
}

#[test]
fn exact_g1_is_the_smith_masking_of_ggx() {
    // The known answer (Heitz 2014, eq. 2 with the Smith assumption): the visible projected
    // microfacet area equals the projected macro area, G1(v) ∫ ⟨v·m⟩ D(m) dm = n·v. Checks
    // the oracle's Λ itself against the microfacet theory, by quadrature, not by formula.
    let mut worst: f64 = 0.0;
    for alpha in [0.1f64, 0.25, 0.5, 1.0] {
        for nv in [0.05f64, 0.2, 0.5, 0.8, 1.0] {
            let want = nv / projected_microfacet_area(nv, alpha);
            let got = oracle::ggx_g1(nv, alpha);
            worst = worst.max((got - want).abs());
            assert!(
                (got - want).abs() < 1e-5,
                "α={alpha} n·v={nv}: {got} vs {want}"
            );
        }
    }
    eprintln!("exact G1 vs the masking integral: worst {worst:.2e}");
}

#[test]
fn correlated_g_lies_between_the_product_and_the_smaller_g1() {
    for alpha in [0.002f64, 0.1, 0.5, 1.0] {
        for nl in [1e-3f64, 0.1, 0.5, 0.9, 1.0] {
            for nv in [1e-3f64, 0.1, 0.5, 0.9, 1.0] {
                let r = alpha.sqrt();
                let sep = oracle::geometry_g(Geometry::Smith, nl, nv, r, false);
                let cor = oracle::geometry_g(Geometry::SmithCorrelated, nl, nv, r, true);
                let (gl, gv) = (oracle::ggx_g1(nl, alpha), oracle::ggx_g1(nv, alpha));
                assert!((sep - gl * gv).abs() < 1e-12);
                assert!(
                    sep <= cor + 1e-12 && cor <= gl.min(gv) + 1e-12,
                    "{nl} {nv} {alpha}"
                );
            }
            // Seen from the normal, nothing is masked: G2(l, n) = G1(l).
            let g2 = oracle::geometry_g(Geometry::SmithCorrelated, nl, 1.0, alpha.sqrt(), false);
            assert!((g2 - oracle::ggx_g1(nl, alpha)).abs() < 1e-12);
        }
    }
}

#[test]
fn every_geometry_vis_matches_the_oracle_every_lane() {
    let nl8 = F8::from([1e-4, 0.01, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0]);
    for g in Geometry::ALL {
        let mut worst: f64 = 0.0;
        for &r in &ROUGH {
            let rc = brdf::clamp_roughness(r);
            let alpha = rc * rc;
            for mode in [KMode::Punctual, KMode::Ibl] {
                let k = brdf::smith_k(rc, mode);
                for &nv in &COS[1..] {
                    let (nv8, a8) = (F8::splat(nv), F8::splat(alpha));
                    let v8 = brdf::geometry_vis8(g, nv8, nl8, F8::splat(k), a8).to_array();
                    let direct = match g {
                        Geometry::SchlickGgx => brdf::smith_vis8(nv8, nl8, F8::splat(k)),
                        Geometry::Smith => brdf::smith_vis_separable8(nv8, nl8, a8),
                        Geometry::SmithCorrelated => brdf::smith_vis_correlated8(nv8, nl8, a8),
                    };
                    assert_eq!(direct.to_array(), v8, "the dispatch is the term itself");
                    // The view half alone (per pixel in the shader) against the oracle:
                    // n·v / G1(v) for Schlick-GGX, 2 n·v / G1(v) for Smith, n·v (1 + 2Λ(v))
                    // for the correlated term.
                    let (nv64, a64) = (nv as f64, alpha as f64);
                    let ko = oracle::k(rc as f64, mode == KMode::Ibl);
                    let want_view = match g {
                        Geometry::SchlickGgx => nv64 / oracle::smith_g1(nv64, ko),
                        Geometry::Smith => 2.0 * nv64 / oracle::ggx_g1(nv64, a64),
                        Geometry::SmithCorrelated => {
                            nv64 * (1.0 + 2.0 * oracle::ggx_lambda(nv64, a64))
                        }
                    };
                    let gv8 = brdf::geometry_view8(g, nv8, F8::splat(k), a8).to_array();
                    let gv = brdf::geometry_view(g, nv, k, alpha);
                    worst = worst.max(rel(gv as f64, want_view));
                    for (i, &nl) in nl8.to_array().iter().enumerate() {
                        worst = worst.max(rel(gv8[i] as f64, want_view));
                        let split8 = brdf::geometry_vis_view8(
                            g,
                            F8::splat(gv8[i]),
                            nv8,
                            F8::splat(nl),
                            F8::splat(k),
                            a8,
                        )
                        .to_array();
                        assert_eq!(split8[0], v8[i], "the halves compose to the whole");
                        let split = brdf::geometry_vis_view(g, gv, nv, nl, k, alpha);
                        assert_eq!(split, brdf::geometry_vis(g, mode, nv, nl, rc, alpha));
                    }
                    for (i, &nl) in nl8.to_array().iter().enumerate() {
                        let (nl64, nv64) = (nl as f64, nv as f64);
                        let want = oracle::geometry_g(g, nl64, nv64, rc as f64, mode == KMode::Ibl)
                            / (4.0 * nl64 * nv64);
                        let scalar = brdf::geometry_vis(g, mode, nv, nl, rc, alpha);
                        worst = worst
                            .max(rel(scalar as f64, want))
                            .max(rel(v8[i] as f64, want));
                    }
                }
            }
        }
        // The exact terms as Vis with n·x cancelled against the oracle's Λ form: f32
        // rounding of two square roots and a division (measured in the output).
        eprintln!("{g:?} Vis vs oracle: worst relative error {worst:.2e}");
        assert!(worst < 2e-6, "{g:?}: worst relative error {worst}");
    }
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
    for g in Geometry::ALL {
        let worst = full_brdf_worst(&cases, g);
        // Relative to max(value, 1e-3). Measured 7.8e-7 (Schlick-GGX) with sin²θh = |n×h|²
        // and true divisions; with `F8::recip` (12-bit) in normalize it was 49× off at
        // grazing l ≈ −v, and with the textbook D 0.6%: 5e-6 catches both.
        eprintln!("{g:?} eval_cos vs oracle: worst relative error {worst:.2e}");
        assert!(worst < 5e-6, "{g:?}: worst relative error {worst}");
    }
}

type Case = (Vec3, f32, f32, f32, Vec3, Vec3);

/// The worst relative error of the scalar and 8-lane BRDF against the oracle over `cases`.
fn full_brdf_worst(cases: &[Case], g: Geometry) -> f64 {
    let n = Vec3::Z;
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
        let s8 = Surface8::new(V3x8::splat(n), v8, &p8, g);
        let out8 = brdf::eval_cos8(&p8, &s8, l8);
        for i in 0..8 {
            let (base, metallic, r, refl, v, l) = b[i];
            let op = oracle::Params::new(base.as_dvec3(), metallic as f64, r as f64, refl as f64);
            let want = oracle::eval_cos_g(&op, DVec3::Z, v.as_dvec3(), l.as_dvec3(), g, false);
            let scalar = brdf::eval_cos(&params[i], n, v, l, g, KMode::Punctual);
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
    worst
}
