//! Image-based lighting: loader, cubemap sampling, SH9, DFG table, prefiltering, shading
//! furnaces, orientation with a sun map, and the on-disk cache. Each threshold says where
//! its number comes from.

use glam::{DVec3, Vec3};
use specula::internals::brdf::{BrdfParams, BrdfParams8, Geometry, oracle, shading_nv8};
use specula::internals::env::cache::{self, CacheStatus};
use specula::internals::env::cubemap::{self, Faces, dir_to_face, face_to_dir_f64};
use specula::internals::env::dfg::integrate_dfg;
use specula::internals::env::ibl::{DiffuseMode, Ibl, IblSettings, environment};
use specula::internals::env::{EnvMap, load, prefilter, sh, uv_to_dir};
use specula::internals::scene::EnvSource;
use specula::internals::simd::{F8, V3x8};
use std::path::PathBuf;
use std::sync::OnceLock;

/// PCG32 (O'Neill), deterministic.
struct Pcg(u64);
impl Pcg {
    fn new(seed: u64) -> Self {
        let mut p = Pcg(seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407));
        p.next();
        p
    }
    fn next(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let x = (((old >> 18) ^ old) >> 27) as u32;
        x.rotate_right((old >> 59) as u32)
    }
    fn f64(&mut self) -> f64 {
        self.next() as f64 / 4294967296.0
    }
    fn dir(&mut self) -> DVec3 {
        let z = 2.0 * self.f64() - 1.0;
        let phi = 2.0 * std::f64::consts::PI * self.f64();
        let s = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(s * phi.cos(), z, s * phi.sin())
    }
}

fn asset(name: &str) -> PathBuf {
    specula::internals::assets::root().join("env").join(name)
}

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("specula-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn small() -> IblSettings {
    IblSettings {
        face_size: 32,
        specular_mips: 5,
        prefilter_samples: 128,
        lut_size: 32,
        ..IblSettings::default()
    }
}

fn studio() -> &'static EnvMap {
    static M: OnceLock<EnvMap> = OnceLock::new();
    M.get_or_init(|| {
        load::load_environment(&environment(EnvSource::Map(asset("studio.exr")), 1.0, 30.0))
            .unwrap()
            .0
    })
}

fn studio_ibl() -> &'static Ibl {
    static I: OnceLock<Ibl> = OnceLock::new();
    I.get_or_init(|| Ibl::from_env_map(studio().clone(), &small()).unwrap())
}

/// With 8 bright lights taken out of the specular cube (`--ibl-lights 8`).
fn studio_ibl_lights() -> &'static Ibl {
    static I: OnceLock<Ibl> = OnceLock::new();
    I.get_or_init(|| {
        Ibl::from_env_map(
            studio().clone(),
            &IblSettings {
                bright_lights: 8,
                ..small()
            },
        )
        .unwrap()
    })
}

fn studio_ibl_cube() -> &'static Ibl {
    static I: OnceLock<Ibl> = OnceLock::new();
    I.get_or_init(|| {
        Ibl::from_env_map(
            studio().clone(),
            &IblSettings {
                diffuse: DiffuseMode::Cubemap,
                ..small()
            },
        )
        .unwrap()
    })
}

fn rel(a: DVec3, b: DVec3) -> f64 {
    (a - b).abs().max_element() / b.abs().max_element().max(1e-6)
}

/// Directions that stress the face selection: random, on the 12 edges, the 8 corners, the
/// 6 axes, and nearly-zero components of both signs.
fn test_dirs(rng: &mut Pcg, random: usize) -> Vec<DVec3> {
    let mut v: Vec<DVec3> = (0..random).map(|_| rng.dir()).collect();
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                v.push(DVec3::new(sx, sy, sz).normalize());
                let t = rng.f64() * 2.0 - 1.0;
                v.push(DVec3::new(sx, sy, t).normalize());
                v.push(DVec3::new(sx, t, sz).normalize());
                v.push(DVec3::new(t, sy, sz).normalize());
                v.push(DVec3::new(sx * 1e-9, sy, sz * 1e-7).normalize());
            }
        }
    }
    for a in [DVec3::X, DVec3::Y, DVec3::Z] {
        v.push(a);
        v.push(-a);
    }
    v
}

fn lanes8(d: &[DVec3]) -> V3x8 {
    V3x8::from_lanes(std::array::from_fn(|i| d[i].as_vec3()))
}

// ---------------------------------------------------------------------------------------
// furnaces

fn uniform_ibl(multiscatter: bool) -> Ibl {
    let env = environment(EnvSource::Color(Vec3::ONE), 1.0, 0.0);
    Ibl::uncached(
        &env,
        &IblSettings {
            multiscatter,
            ..IblSettings::default()
        },
    )
    .unwrap()
}

fn nv_pairs(rng: &mut Pcg, count: usize) -> Vec<(DVec3, DVec3)> {
    (0..count)
        .map(|_| {
            let n = rng.dir();
            let mut v = rng.dir();
            if v.dot(n) < 0.0 {
                v = -v;
            }
            (n, v)
        })
        .collect()
}

const ROUGHNESS: [f32; 11] = [0.045, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];

#[test]
fn white_furnace_lambert_and_metal() {
    let ibl = uniform_ibl(true);
    let mut rng = Pcg::new(1);
    let pairs = nv_pairs(&mut rng, 400);
    for r in ROUGHNESS {
        let lambert = BrdfParams::new(Vec3::ONE, 0.0, r, 0.0);
        let metal = BrdfParams::new(Vec3::ONE, 1.0, r, 0.5);
        for (n, v) in &pairs {
            let (n, v) = (n.as_vec3(), v.as_vec3());
            let a = ibl.shade(&lambert, n, v);
            // 0.1% from the brief: the diffuse weight 1 − E makes this exact up to f32 rounding.
            assert!(
                (a - Vec3::ONE).abs().max_element() < 1e-3,
                "lambert r={r} n={n} v={v}: {a}"
            );
            let m = ibl.shade(&metal, n, v);
            // 1% from the brief; Filament's compensation restores A+B → 1 for F0 = 1.
            assert!(
                (m - Vec3::ONE).abs().max_element() < 1e-2,
                "metal r={r} n={n} v={v}: {m}"
            );
        }
        // And the 8-lane shader on the same pairs.
        for c in pairs.chunks_exact(8) {
            let n = lanes8(&c.iter().map(|p| p.0).collect::<Vec<_>>());
            let v = lanes8(&c.iter().map(|p| p.1).collect::<Vec<_>>());
            for p in [lambert, metal] {
                let p8 = BrdfParams8::splat(&p);
                let o = ibl.shade8(&p8, n, v, shading_nv8(n.dot(v)));
                for i in 0..8 {
                    assert!(
                        (o.lane(i) - Vec3::ONE).abs().max_element() < 1e-2,
                        "lane {i}: {}",
                        o.lane(i)
                    );
                }
            }
        }
    }
}

/// Monte Carlo directional albedo ∫ f(l, v) (n·l) dl of the oracle BRDF (k = α/2), GGX
/// importance sampled with a seeded PCG; returns (mean, standard error) of the red channel.
fn mc_albedo(p: &oracle::Params, nv: f64, samples: usize, seed: u64) -> (f64, f64) {
    mc_albedo_g(p, nv, samples, seed, Geometry::SchlickGgx)
}

/// [`mc_albedo`] with geometry term `g` (Schlick-GGX with its image-light k).
fn mc_albedo_g(p: &oracle::Params, nv: f64, samples: usize, seed: u64, g: Geometry) -> (f64, f64) {
    let mut rng = Pcg::new(seed);
    let n = DVec3::Z;
    let v = DVec3::new((1.0 - nv * nv).sqrt(), 0.0, nv);
    let alpha = p.roughness * p.roughness;
    let (mut s, mut s2) = (0.0, 0.0);
    for _ in 0..samples {
        let h = specula::internals::brdf::sampling::sample_ggx_h((rng.f64(), rng.f64()), alpha);
        let vh = v.dot(h);
        let l = h * (2.0 * vh) - v;
        let x = if vh > 0.0 && l.z > 0.0 {
            let pdf = oracle::ggx_d(h.z, alpha) * h.z / (4.0 * vh);
            oracle::eval_cos_g(p, n, v, l, g, true).x / pdf
        } else {
            0.0
        };
        s += x;
        s2 += x * x;
    }
    let m = s / samples as f64;
    (m, ((s2 / samples as f64 - m * m) / samples as f64).sqrt())
}

#[test]
fn furnace_loss_without_multiscatter_matches_monte_carlo() {
    let ibl = uniform_ibl(false);
    let mut worst = 0.0f64;
    for r in [0.045, 0.2, 0.5, 0.8, 1.0] {
        let p = BrdfParams::new(Vec3::ONE, 1.0, r, 0.5);
        let po = oracle::Params::new(DVec3::ONE, 1.0, r as f64, 0.5);
        for nv in [0.1f64, 0.3, 0.6, 0.9, 1.0] {
            let n = Vec3::Z;
            let v = Vec3::new((1.0 - nv * nv).sqrt() as f32, 0.0, nv as f32);
            let got = ibl.shade(&p, n, v).x as f64;
            let (mc, se) = mc_albedo(&po, nv, 20000, 7);
            let err = (got - mc).abs();
            worst = worst.max(err);
            // 0.01 absolute + 4σ of the 20000-sample estimate: the table's bilinear error
            // between texel centres of the 64² default table plus its 1024-sample
            // quadrature; measured worst 0.0126 (σ ≈ 0.001 there).
            assert!(
                err < 0.01 + 4.0 * se,
                "r={r} nv={nv}: split sum {got:.4} vs MC {mc:.4} ± {se:.4}"
            );
        }
    }
    eprintln!("furnace loss vs MC: worst abs error {worst:.5}");
}

/// The white furnace of a rough F = 1 conductor (white metal, uniform white light), for
/// each geometry term: the split sum's A + B from the DFG table built for that term (the
/// default 64² table, 1024 samples per texel) against an independent Monte Carlo estimate
/// of the oracle BRDF's directional albedo with the same term; and with multiscatter on,
/// exactly 1 for every term.
#[test]
fn white_conductor_furnace_matches_monte_carlo_for_every_geometry() {
    let env = environment(EnvSource::Color(Vec3::ONE), 1.0, 0.0);
    let mut albedo_at_quarter = Vec::new();
    for g in Geometry::ALL {
        let ibl = Ibl::uncached(&env, &IblSettings::for_geometry(g)).unwrap();
        let ms = Ibl::uncached(
            &env,
            &IblSettings {
                multiscatter: true,
                ..IblSettings::for_geometry(g)
            },
        )
        .unwrap();
        let (mut worst, mut worst_at) = (0.0f64, (0.0, 0.0, 0.0));
        let mut worst_point = 0.0f64;
        let mut mean = 0.0f64;
        for r in [0.3f32, 0.5, 0.8, 1.0] {
            let p = BrdfParams::new(Vec3::ONE, 1.0, r, 0.5);
            let po = oracle::Params::new(DVec3::ONE, 1.0, r as f64, 0.5);
            for nv in [0.1f64, 0.3, 0.6, 0.9, 1.0] {
                let n = Vec3::Z;
                let v = Vec3::new((1.0 - nv * nv).sqrt() as f32, 0.0, nv as f32);
                let got = ibl.shade(&p, n, v).x as f64;
                let (mc, se) = mc_albedo_g(&po, nv, 200_000, 11, g);
                let err = (got - mc).abs();
                if err > worst {
                    (worst, worst_at) = (err, (r, nv, se));
                }
                // As in the Schlick-GGX furnace above: 0.01 for the table's bilinear
                // interpolation and quadrature, + 4σ of the estimate.
                assert!(
                    err < 0.01 + 4.0 * se,
                    "{g:?} r={r} nv={nv}: split sum {got:.4} vs MC {mc:.4} ± {se:.4}"
                );
                // The table's own integrand at exactly this point (no interpolation):
                // the Hammersley quadrature of the same G against the random estimate.
                let (a, b) = integrate_dfg(nv, r as f64, 4096, g);
                let e = (a + b - mc).abs();
                worst_point = worst_point.max(e);
                assert!(
                    e < 2e-3 + 4.0 * se,
                    "{g:?} r={r} nv={nv}: integrate_dfg {} vs MC {mc:.4} ± {se:.4}",
                    a + b
                );
                // Compensated: the energy single scattering loses comes back, for F0 = 1
                // exactly (f32 rounding of 1/E_ss).
                let e = ms.shade(&p, n, v).x;
                assert!(
                    (e - 1.0).abs() < 1e-5,
                    "{g:?} r={r} nv={nv}: multiscatter {e}"
                );
                if r == 0.5 {
                    mean += mc / 5.0;
                }
            }
        }
        eprintln!(
            "white conductor furnace, {}: worst |A+B − MC| {worst:.5} (roughness {}, n·v {}, σ {:.4}), at the point itself {worst_point:.5}; α = 0.25 albedo (mean over n·v = 0.1, 0.3, 0.6, 0.9, 1) {mean:.4}",
            g.name(),
            worst_at.0,
            worst_at.1,
            worst_at.2
        );
        albedo_at_quarter.push(mean);
    }
    // The exact terms keep more energy than Schlick-GGX with k = α/2, and the correlated
    // one more than the separable one (G1·G1 ≤ G2 ≤ min G1).
    let [schlick, smith, correlated] = albedo_at_quarter[..] else {
        unreachable!()
    };
    assert!(
        schlick < smith && smith < correlated,
        "{albedo_at_quarter:?}"
    );
}

#[test]
fn furnace_through_the_full_cube_path() {
    // A constant map that is not flagged uniform: conversion, mips, prefilter and SH all run.
    let env = EnvMap {
        width: 128,
        height: 64,
        texels: vec![Vec3::ONE; 128 * 64],
        rotation_y: 0.3,
    };
    let ibl = Ibl::from_env_map(
        env,
        &IblSettings {
            face_size: 16,
            prefilter_samples: 64,
            ..small()
        },
    )
    .unwrap();
    let mut rng = Pcg::new(3);
    for (n, v) in nv_pairs(&mut rng, 200) {
        for r in [0.045, 0.5, 1.0] {
            let (n, v) = (n.as_vec3(), v.as_vec3());
            let a = ibl.shade(&BrdfParams::new(Vec3::ONE, 0.0, r, 0.0), n, v);
            // 1e-3: the cube and prefilter average constants exactly (f32 rounding); SH9's
            // band-1/2 coefficients of a constant are zero only up to the equirect
            // quadrature error (measured 1.4e-3 on a 32×16 map, 1.2e-4 on 128×64).
            let irr = ibl.irradiance(n) / std::f32::consts::PI;
            assert!(
                (a - Vec3::ONE).abs().max_element() < 1e-3,
                "r={r}: {a} (irradiance/π {irr}, specular {})",
                ibl.specular(n, r)
            );
            assert!((ibl.specular(n, r) - Vec3::ONE).abs().max_element() < 1e-4);
        }
    }
}

// ---------------------------------------------------------------------------------------
// every lane against the f64 oracle

#[test]
fn cube_sampler_lanes_match_f64_oracle() {
    let ibl = studio_ibl();
    let cubes = ibl.cubes().unwrap();
    let mut rng = Pcg::new(11);
    let dirs = test_dirs(&mut rng, 2000);
    let top = cubes.radiance.level_count() as f64;
    let mut worst = 0.0f64;
    for c in dirs.chunks(8) {
        if c.len() < 8 {
            continue;
        }
        let lods: [f32; 8] = std::array::from_fn(|_| (rng.f64() * (top + 1.0) - 0.5) as f32);
        let d8 = lanes8(c);
        let s8 = ibl.sample_cube8(d8, F8::from(lods));
        let b8 = ibl.background8(d8);
        let r8 = ibl.specular8(d8, F8::from(lods.map(|x| (x / 6.0).clamp(0.0, 1.0))));
        for i in 0..8 {
            let d = c[i].as_vec3().as_dvec3();
            let lod = lods[i] as f64;
            let want = ibl.sample_cube_f64(d, lod);
            // 2e-4 relative: f32 texel coordinates (1 ulp of s·n ≈ 4e-6 texels at n = 32)
            // against texel contrasts up to ~50× in studio; measured worst 3e-5.
            let e = rel(s8.lane(i).as_dvec3(), want);
            worst = worst.max(e);
            assert!(e < 2e-4, "dir {d} lod {lod}: {} vs {want}", s8.lane(i));
            assert!(rel(ibl.sample_cube(d.as_vec3(), lod as f32).as_dvec3(), want) < 2e-4);
            assert!(rel(b8.lane(i).as_dvec3(), ibl.background_f64(d)) < 2e-4);
            let rr = (lods[i] / 6.0).clamp(0.0, 1.0) as f64;
            assert!(rel(r8.lane(i).as_dvec3(), ibl.specular_f64(d, rr)) < 2e-4);
        }
    }
    eprintln!("sample_cube8 vs f64: worst relative error {worst:.2e}");
}

#[test]
fn shade_irradiance_dfg_lanes_match_f64_oracle() {
    let mut rng = Pcg::new(12);
    for ibl in [studio_ibl(), studio_ibl_cube(), studio_ibl_lights()] {
        let dirs = test_dirs(&mut rng, 400);
        for c in dirs.chunks_exact(8) {
            let n8 = lanes8(c);
            let e8 = ibl.irradiance8(n8);
            for (i, d) in c.iter().enumerate() {
                let want = ibl.irradiance_f64(d.as_vec3().as_dvec3());
                // 2e-4 relative: f32 evaluation of 9 SH terms / bilinear weights (measured < 2e-5).
                assert!(
                    rel(e8.lane(i).as_dvec3(), want) < 2e-4,
                    "{} vs {want}",
                    e8.lane(i)
                );
            }
        }
        for _ in 0..50 {
            let nv: [f32; 8] = std::array::from_fn(|_| rng.f64() as f32);
            let ro: [f32; 8] = std::array::from_fn(|_| rng.f64() as f32);
            let (a8, b8) = ibl.dfg8(F8::from(nv), F8::from(ro));
            let (a8, b8) = (a8.to_array(), b8.to_array());
            for i in 0..8 {
                let (a, b) = ibl.dfg_f64(nv[i] as f64, ro[i] as f64);
                assert!((a8[i] as f64 - a).abs() < 1e-5 && (b8[i] as f64 - b).abs() < 1e-5);
            }
        }
        for _ in 0..60 {
            let pairs = nv_pairs(&mut rng, 8);
            let n8 = lanes8(&pairs.iter().map(|p| p.0).collect::<Vec<_>>());
            let v8 = lanes8(&pairs.iter().map(|p| p.1).collect::<Vec<_>>());
            let mats: [BrdfParams; 8] = std::array::from_fn(|_| {
                let base = Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32);
                BrdfParams::new(base, rng.f64().round() as f32, rng.f64() as f32, 0.5)
            });
            let p8 = BrdfParams8::from_lanes(&mats);
            let o8 = ibl.shade8(&p8, n8, v8, shading_nv8(n8.dot(v8)));
            for i in 0..8 {
                let want = ibl.shade_f64(
                    &mats[i],
                    pairs[i].0.as_vec3().as_dvec3(),
                    pairs[i].1.as_vec3().as_dvec3(),
                );
                let got = o8.lane(i).as_dvec3();
                let scalar = ibl
                    .shade(&mats[i], pairs[i].0.as_vec3(), pairs[i].1.as_vec3())
                    .as_dvec3();
                // 1e-3 relative: f32 reflection vector and n·v feed trilinear lookups whose
                // texel contrasts reach ~50×; measured worst 2e-4. With bright lights
                // (`cap_lights8`/`cap_lights` vs `cap_lights_f64`) 3e-2: a near-mirror lobe
                // (α = 0.002 at the clamped roughness 0.045) evaluated at a representative
                // point on a cap's edge depends on the angle from r to the edge at the
                // scale of α, which f32 gets to ~1e-6 rad (the edge direction comes from
                // r − d·(r·d)); measured worst 1.3e-2 (roughness 0.045, dielectric).
                let tol = if ibl.lights().is_empty() { 1e-3 } else { 3e-2 };
                assert!(rel(got, want) < tol, "lane {i}: {got} vs {want}");
                assert!(rel(scalar, want) < tol, "scalar: {scalar} vs {want}");
                assert!(got.is_finite());
            }
        }
    }
}

/// `--ibl-direction`: the split sum's lookup direction in 8 lanes and the scalar twin
/// against the f64 oracle, its known answers (reflect is the mirror direction; dominant is
/// the mirror at α = 0 and the normal at α = 1), and the shader honouring the choice.
#[test]
fn lookup_direction_lanes_match_f64_oracle() {
    use specula::internals::scene::IblDirection;
    use specula::internals::shade::ibl::{lookup_dir, lookup_dir_f64, lookup_dir8};
    let mut rng = Pcg::new(21);
    for d in IblDirection::ALL {
        for _ in 0..100 {
            let pairs = nv_pairs(&mut rng, 8);
            let alpha: [f32; 8] = std::array::from_fn(|_| rng.f64() as f32);
            let n8 = lanes8(&pairs.iter().map(|p| p.0).collect::<Vec<_>>());
            let v8 = lanes8(&pairs.iter().map(|p| p.1).collect::<Vec<_>>());
            let r8 = lookup_dir8(d, n8, v8, F8::from(alpha));
            for i in 0..8 {
                let (n, v) = (pairs[i].0.as_vec3(), pairs[i].1.as_vec3());
                let want = lookup_dir_f64(d, n.as_dvec3(), v.as_dvec3(), alpha[i] as f64);
                // 1e-5 absolute: a few f32 roundings of unit vectors (measured < 1e-6).
                let lane = (r8.lane(i).as_dvec3() - want).abs().max_element();
                let scalar = (lookup_dir(d, n, v, alpha[i]).as_dvec3() - want)
                    .abs()
                    .max_element();
                assert!(
                    lane < 1e-5 && scalar < 1e-5,
                    "{d:?} lane {i}: {lane:e} {scalar:e}"
                );
                // Unit to the f32 rounding of the inputs n and v.
                assert!((want.length() - 1.0).abs() < 1e-6, "{d:?}: not unit");
            }
        }
    }
    for _ in 0..50 {
        let (n, v) = nv_pairs(&mut rng, 1)[0];
        let mirror = n * (2.0 * n.dot(v)) - v;
        let a = rng.f64();
        assert!((lookup_dir_f64(IblDirection::Reflect, n, v, a) - mirror).length() < 1e-12);
        assert!((lookup_dir_f64(IblDirection::Dominant, n, v, 0.0) - mirror).length() < 1e-12);
        assert!((lookup_dir_f64(IblDirection::Dominant, n, v, 1.0) - n).length() < 1e-12);
        assert!((lookup_dir_f64(IblDirection::Centroid, n, v, 0.0) - mirror).length() < 1e-12);
        assert!((lookup_dir_f64(IblDirection::Centroid, n, v, 1.0) - n).length() < 1e-12);
        // Head-on (v = n) all three are n; at grazing view the centroid leans furthest to n.
        for d in IblDirection::ALL {
            assert!((lookup_dir_f64(d, n, n, a) - n).length() < 1e-9);
        }
        let tilt = |d| lookup_dir_f64(d, n, v, a).dot(n);
        assert!(tilt(IblDirection::Centroid) >= tilt(IblDirection::Dominant) - 1e-12);
        assert!(tilt(IblDirection::Dominant) >= tilt(IblDirection::Reflect) - 1e-12);
    }
    // The prepared light shades along its own choice, lanes and scalar against f64.
    let reflect = Ibl::from_env_map(
        studio().clone(),
        &IblSettings {
            direction: IblDirection::Reflect,
            ..small()
        },
    )
    .unwrap();
    let dominant = studio_ibl();
    let mut differ = 0;
    for _ in 0..40 {
        let pairs = nv_pairs(&mut rng, 8);
        let n8 = lanes8(&pairs.iter().map(|p| p.0).collect::<Vec<_>>());
        let v8 = lanes8(&pairs.iter().map(|p| p.1).collect::<Vec<_>>());
        let mats: [BrdfParams; 8] = std::array::from_fn(|_| {
            let base = Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32);
            BrdfParams::new(base, 1.0, 0.3 + 0.6 * rng.f64() as f32, 0.5)
        });
        let p8 = BrdfParams8::from_lanes(&mats);
        let o8 = reflect.shade8(&p8, n8, v8, shading_nv8(n8.dot(v8)));
        for i in 0..8 {
            let (n, v) = (pairs[i].0, pairs[i].1);
            let want = reflect.shade_f64(&mats[i], n, v);
            let scalar = reflect.shade(&mats[i], n.as_vec3(), v.as_vec3()).as_dvec3();
            // 1e-3 relative, as shade_irradiance_dfg_lanes_match_f64_oracle.
            assert!(rel(o8.lane(i).as_dvec3(), want) < 1e-3, "lane {i}");
            assert!(rel(scalar, want) < 1e-3, "scalar {i}");
            if rel(dominant.shade_f64(&mats[i], n, v), want) > 0.01 {
                differ += 1;
            }
        }
    }
    // Rough metals (roughness 0.3–0.9): most of 320 random views see a different
    // prefiltered texel along reflect and dominant (measured 2026-12-18: 315 differ by more
    // than 1%; the bound leaves room for another cube size, not for an ignored setting).
    eprintln!("{differ} of 320 rough-metal shadings differ by > 1% between the directions");
    assert!(
        differ > 200,
        "only {differ} of 320 shadings depend on the direction"
    );
}

#[test]
fn no_seams_across_face_edges() {
    let ibl = studio_ibl();
    let mut rng = Pcg::new(13);
    let eps = 1e-5;
    let mut worst = 0.0f64;
    for face in 0..6 {
        for k in 0..200 {
            // A point on one of the face's four edges (s or t at 0 or 1), away from corners.
            let a = 0.02 + 0.96 * rng.f64();
            let (s, t) = match k % 4 {
                0 => (0.0, a),
                1 => (1.0, a),
                2 => (a, 0.0),
                _ => (a, 1.0),
            };
            let on = face_to_dir_f64(face, s, t).normalize();
            let inward = (face_to_dir_f64(face, 0.5, 0.5).normalize() - on).normalize();
            let inside = (on + inward * eps).normalize();
            let outside = (on - inward * eps).normalize();
            assert_ne!(
                dir_to_face(inside.as_vec3()).0,
                dir_to_face(outside.as_vec3()).0
            );
            let further = (on + inward * (3.0 * eps)).normalize();
            for lod in [0.0, 1.0, 2.5] {
                let x = ibl.sample_cube(inside.as_vec3(), lod).as_dvec3();
                let y = ibl.sample_cube(outside.as_vec3(), lod).as_dvec3();
                let z = ibl.sample_cube(further.as_vec3(), lod).as_dvec3();
                // A seam is a jump independent of the distance; continuity means the change
                // across the edge (2ε) is no larger than the change over the next 2ε inside
                // the face (the local gradient), plus 2e-4 of the value: within half a texel of a cube
                // corner the border corner (a 3-texel mean) differs per face (measured 7e-5 at mip 2.5).
                let jump = (x - y).abs().max_element();
                // The two faces' along-edge coordinates agree on the edge but differ by O(ε)
                // off it, so the local change is measured along the edge too.
                let along = on.cross(inward).normalize();
                let w = ibl
                    .sample_cube((inside + along * (2.0 * eps)).normalize().as_vec3(), lod)
                    .as_dvec3();
                let slope = (z - x).abs().max_element().max((w - x).abs().max_element());
                let e = jump / (2.0 * slope + 2e-4 * x.max_element().max(1e-3));
                worst = worst.max(e);
                assert!(
                    e < 1.0,
                    "face {face} s={s} t={t} lod {lod}: {x} vs {y} (inside {z})"
                );
            }
        }
    }
    // Corners: the border corner is the mean of three texels, so continuity is approximate.
    for sx in [-1.0, 1.0] {
        for sy in [-1.0, 1.0] {
            for sz in [-1.0, 1.0] {
                let c = DVec3::new(sx, sy, sz).normalize();
                let vals: Vec<DVec3> = [DVec3::X, DVec3::Y, DVec3::Z]
                    .iter()
                    .map(|a| {
                        ibl.sample_cube(
                            (c + *a * c.dot(*a).signum() * 1e-6).normalize().as_vec3(),
                            0.0,
                        )
                        .as_dvec3()
                    })
                    .collect();
                let mean = (vals[0] + vals[1] + vals[2]) / 3.0;
                for v in &vals {
                    // 0.5 relative at the 8 corners: three faces' corner texels are averaged,
                    // and studio has contrasts of ~2× between neighbouring texels there.
                    assert!(rel(*v, mean) < 0.5, "corner {c}: {v} vs {mean}");
                }
            }
        }
    }
    eprintln!("edge seams: worst jump / local change {worst:.3}");
}

// ---------------------------------------------------------------------------------------
// accuracy of each piece against brute force

#[test]
fn sh9_matches_brute_force_irradiance() {
    let env = studio();
    let ibl = studio_ibl();
    let cube = studio_ibl_cube();
    let mut rng = Pcg::new(21);
    let normals: Vec<DVec3> = [DVec3::Y, -DVec3::Y, DVec3::X, -DVec3::Z]
        .into_iter()
        .chain((0..8).map(|_| rng.dir()))
        .collect();
    let peak = normals
        .iter()
        .map(|n| sh::irradiance_brute(env, *n).max_element())
        .fold(0.0, f64::max);
    let (mut worst_sh, mut worst_cube) = (0.0f64, 0.0f64);
    for n in normals {
        let want = sh::irradiance_brute(env, n);
        let got = ibl.irradiance(n.as_vec3()).as_dvec3();
        let cub = cube.irradiance(n.as_vec3()).as_dvec3();
        // Errors relative to the brightest irradiance of the map (Ramamoorthi & Hanrahan's
        // measure); the downward normal of studio gets far less light than the upward one.
        let scale = peak;
        let (es, ec) = (
            (got - want).abs().max_element() / scale,
            (cub - want).abs().max_element() / scale,
        );
        worst_sh = worst_sh.max(es);
        worst_cube = worst_cube.max(ec);
        // SH9 truncates at band 2: Ramamoorthi & Hanrahan report ~3% average error for
        // natural maps; studio's small bright lights ring: measured worst 0.093 of the peak
        // over these (fixed-seed) normals, 27% locally at +X where the cube is within 0.2%.
        // The pipeline has no randomness, so 0.1 is a regression bound, not a noise margin.
        assert!(es < 0.1, "SH9 at {n}: {got} vs {want}");
        // The irradiance cube is an exact convolution of a 32² radiance level: only the
        // source's discretisation and bilinear interpolation remain (measured 0.0011 of the peak).
        assert!(ec < 0.02, "cube at {n}: {cub} vs {want}");
    }
    eprintln!("irradiance vs brute force: SH9 worst {worst_sh:.4}, cube worst {worst_cube:.4}");
}

#[test]
fn dfg_table_matches_monte_carlo() {
    let ibl = studio_ibl();
    let mut worst = 0.0f64;
    for (nv, r) in [
        (0.05, 0.3),
        (0.25, 0.1),
        (0.5, 0.5),
        (0.8, 0.9),
        (0.95, 0.045),
        (0.3, 1.0),
    ] {
        let (a, b) = ibl.dfg(nv as f32, r as f32);
        // F0 = 1 measures A + B, F0 = 0 measures B (reflectance 0 dielectric, diffuse off).
        let white = oracle::Params::new(DVec3::ONE, 1.0, r, 0.5);
        let zero = oracle::Params {
            f0: DVec3::ZERO,
            f90: 1.0,
            diffuse: DVec3::ZERO,
            roughness: r.max(0.045),
        };
        let (ess, se1) = mc_albedo(&white, nv, 40000, 5);
        let (bb, se2) = mc_albedo(&zero, nv, 40000, 6);
        let e = ((a + b) as f64 - ess).abs().max((b as f64 - bb).abs());
        worst = worst.max(e);
        // 0.01 absolute: 4σ of the MC estimate plus bilinear interpolation between texel
        // centres of the 32² test table (measured worst 0.010 over these points).
        assert!(
            e < 0.01 + 4.0 * se1.max(se2),
            "nv={nv} r={r}: A+B={} vs {ess}, B={b} vs {bb}",
            a + b
        );
    }
    eprintln!("DFG vs MC: worst abs error {worst:.5}");
}

#[test]
fn prefiltered_texels_match_brute_force() {
    let env = studio();
    // 256 → the levels sum over the 16² mip of this 32² cube (prefilter::source_size).
    let s = IblSettings {
        prefilter_samples: 256,
        ..small()
    };
    let ibl = Ibl::from_env_map(env.clone(), &s).unwrap();
    let mip0 = Faces::from_env(env, s.face_size as usize);
    let mean = mip0
        .data
        .iter()
        .map(|v| v.max_element() as f64)
        .sum::<f64>()
        / mip0.data.len() as f64;
    let cubes = ibl.cubes().unwrap();
    let mut rng = Pcg::new(31);
    let mut worst = 0.0f64;
    for m in 1..s.specular_mips as usize {
        let lvl = cubes.specular.levels[m];
        let r = prefilter::level_roughness(m, s.specular_mips as usize) as f64;
        assert_eq!(prefilter::source_size(r as f32, 256, 32), 16);
        for _ in 0..8 {
            let (f, i, j) = (
                (rng.next() % 6) as usize,
                (rng.next() % lvl.size) as usize,
                (rng.next() % lvl.size) as usize,
            );
            let d =
                specula::internals::env::cubemap::texel_dir(f, lvl.size as usize, i, j).as_dvec3();
            let want = prefilter::convolve_brute(&mip0, d, r);
            let got = cubes.specular.texel(m, f, i, j).as_dvec3();
            // Relative to the texel, or to a tenth of the map's mean for dark texels (an
            // absolute error there is invisible next to the lights that cause it).
            let e = (got - want).abs().max_element() / want.max_element().max(0.1 * mean);
            worst = worst.max(e);
            // The levels are the exact sum over a coarser mip, so the error is that mip's
            // box filter under the lobe. Measured here: worst 0.028 (16² source of a 32²
            // cube, r ≥ 0.25). The filtered importance sampling this replaced, at 1024
            // samples: worst 0.16 on this test (0.06 at 8192). 0.25 still fails a lobe of
            // the wrong width (the neighbouring level's roughness is off by > 0.3).
            assert!(
                e < 0.1,
                "level {m} (r = {r}) texel {f},{i},{j}: {got} vs {want}"
            );
        }
    }
    eprintln!("prefilter vs brute force (16² source): worst error {worst:.4}");
}

#[test]
fn convolve8_lanes_equal_the_f64_sum() {
    // Same source texels, same weights: only f32 lanes against f64 differ. 5² faces give
    // a last chunk with padded lanes; the directions cover every face.
    let env = studio();
    let src = Faces::from_env(env, 5);
    let source = prefilter::Source::new(&src);
    let mut rng = Pcg::new(5);
    let mut worst = 0.0f64;
    for r in [0.05f64, 0.2, 0.5, 1.0] {
        for _ in 0..24 {
            let d = DVec3::new(
                rng.next() as f64 / u32::MAX as f64 - 0.5,
                rng.next() as f64 / u32::MAX as f64 - 0.5,
                rng.next() as f64 / u32::MAX as f64 - 0.5,
            )
            .normalize();
            let want = prefilter::convolve_brute(&src, d, r);
            let got = prefilter::convolve8(&source, d.as_vec3(), (r * r) as f32).as_dvec3();
            let e = (got - want).abs().max_element() / want.max_element();
            worst = worst.max(e);
            // f32 sums of 150 terms (weights spanning ~1e6 at r = 0.05) against f64; the
            // measured worst, printed below, is 2.9e-5 (a lane or weight error is far above).
            assert!(e < 1e-4, "r {r} dir {d}: {got} vs {want}");
            let want = sh::irradiance_faces_brute(&src, d);
            let got = prefilter::cosine8(&source, d.as_vec3()).as_dvec3();
            let e = (got - want).abs().max_element() / want.max_element();
            worst = worst.max(e);
            assert!(e < 1e-4, "irradiance dir {d}: {got} vs {want}");
        }
    }
    eprintln!("convolve8 / cosine8 vs f64: worst relative error {worst:.2e}");
}

#[test]
fn from_env_lanes_match_the_scalar_conversion() {
    // The 8-lane conversion (radiance8, weight table) against the scalar one it replaced
    // (EnvMap::radiance, f64 powf per sample). Size 5 gives k = 16 and rows of 1 280
    // samples; 24 gives k = 12, 2 304 a row (9 216 samples a face, not a multiple of 8
    // per texel pair). The measured worst, printed, is 1.9e-4 at 128² (radiance8's
    // polynomial atan2/acos against libm's); a wrong lane, weight or sample order is
    // off by far more.
    let env = studio();
    for size in [5, 24] {
        let got = Faces::from_env(env, size);
        let want = Faces::from_env_scalar(env, size);
        let mut worst = 0.0f32;
        for (g, w) in got.data.iter().zip(&want.data) {
            let e = (*g - *w).abs().max_element() / w.max_element().max(1e-3);
            worst = worst.max(e);
        }
        eprintln!("from_env {size}²: worst relative difference {worst:.2e}");
        assert!(worst < 1e-3, "size {size}: worst {worst}");
    }
}

#[test]
fn face_solid_angle_table_equals_the_per_texel_formula() {
    for n in [1, 2, 5, 32, 128] {
        let t = cubemap::face_solid_angles(n);
        for j in 0..n {
            for i in 0..n {
                let want = cubemap::texel_solid_angle(n, i, j);
                assert_eq!(
                    t[j * n + i].to_bits(),
                    want.to_bits(),
                    "n {n} texel {i},{j}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// loader

fn write_exr(
    path: &std::path::Path,
    w: usize,
    h: usize,
    f: impl Fn(usize, usize) -> (f32, f32, f32) + Sync,
) {
    exr::prelude::write_rgb_file(path, w, h, f).unwrap();
}

#[test]
fn loader_cleans_and_counts_bad_texels() {
    let dir = tmp_dir("loader");
    let p = dir.join("bad.exr");
    // 8×4: texel (1,0) negative, (2,0) NaN, (3,1) +Inf, (0,3) partly negative; others 0.5.
    write_exr(&p, 8, 4, |x, y| match (x, y) {
        (1, 0) => (-5.0, 1.0, 1.0),
        (2, 0) => (f32::NAN, 1.0, 1.0),
        (3, 1) => (1.0, f32::INFINITY, 1.0),
        (0, 3) => (2.0, -0.1, 2.0),
        _ => (0.5, 0.5, 0.5),
    });
    let env = environment(EnvSource::Map(p.clone()), 2.0, 90.0);
    let (map, warnings) = load::load_environment(&env).unwrap();
    assert_eq!((map.width, map.height), (8, 4));
    assert_eq!(
        warnings,
        vec![format!(
            "{}: replaced 2 negative and 2 non-finite texels with 0",
            p.display()
        )]
    );
    assert!(
        map.texels
            .iter()
            .all(|t| t.is_finite() && t.min_element() >= 0.0)
    );
    assert_eq!(map.texel(1, 0), Vec3::new(0.0, 2.0, 2.0));
    assert_eq!(map.texel(2, 0), Vec3::new(0.0, 2.0, 2.0));
    assert_eq!(map.texel(0, 3), Vec3::new(4.0, 0.0, 4.0));
    assert_eq!(map.texel(5, 2), Vec3::splat(1.0));
    assert!((map.rotation_y - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    // The bundled maps were cleaned once (examples/clean_env_maps.rs, assets/LICENSES.md):
    // loading any of them repairs nothing, so a plain render prints no warning.
    for e in std::fs::read_dir(asset("studio.exr").parent().unwrap()).unwrap() {
        let p = e.unwrap().path();
        let (_, w) =
            load::load_environment(&environment(EnvSource::Map(p.clone()), 1.0, 0.0)).unwrap();
        assert!(w.is_empty(), "{}: {w:?}", p.display());
    }
}

#[test]
fn loader_errors_name_the_file() {
    let dir = tmp_dir("errors");
    let missing = dir.join("missing.exr");
    let e = load::load_environment(&environment(EnvSource::Map(missing.clone()), 1.0, 0.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.exr") && !e.contains('\n'), "{e}");

    let good = dir.join("good.exr");
    write_exr(&good, 64, 32, |x, y| (x as f32, y as f32, 1.0));
    let bytes = std::fs::read(&good).unwrap();
    for (name, cut) in [
        ("truncated.exr", bytes.len() / 2),
        ("header-only.exr", 40),
        ("tiny.exr", 5),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let e = load::load_environment(&environment(EnvSource::Map(p.clone()), 1.0, 0.0))
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with(&p.display().to_string()) && !e.contains('\n'),
            "{name}: {e}"
        );
    }
    let garbage = dir.join("garbage.hdr");
    std::fs::write(
        &garbage,
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 0 +X 0\n",
    )
    .unwrap();
    let e = load::load_environment(&environment(EnvSource::Map(garbage.clone()), 1.0, 0.0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("garbage.hdr") && !e.contains('\n'), "{e}");
    let e = Ibl::prepare_with_cache(
        &environment(EnvSource::Map(missing), 1.0, 0.0),
        &small(),
        None,
    )
    .err()
    .unwrap();
    assert!(e.to_string().contains("missing.exr"));
}

// ---------------------------------------------------------------------------------------
// orientation with a sun

#[test]
fn sun_lights_the_side_that_faces_it_and_rotation_moves_it() {
    let settings = IblSettings {
        face_size: 64,
        prefilter_samples: 64,
        ..small()
    };
    let mut sun_dirs = Vec::new();
    for rot in [0.0f32, 90.0] {
        let env = environment(EnvSource::Map(asset("esplanade.exr")), 1.0, rot);
        let (map, _) = load::load_environment(&env).unwrap();
        let (k, peak) =
            map.texels.iter().enumerate().fold(
                (0, 0.0f32),
                |b, (k, t)| if t.x > b.1 { (k, t.x) } else { b },
            );
        assert!(peak > 2e4, "esplanade's sun is ~3e4 (README), found {peak}");
        let (i, j) = (k % map.width, k / map.width);
        let uv = (
            (i as f32 + 0.5) / map.width as f32,
            (j as f32 + 0.5) / map.height as f32,
        );
        let sun = map.to_world(uv_to_dir(uv.0, uv.1));
        assert!(
            (map.radiance(sun).x - peak).abs() < 1e-3 * peak,
            "EnvMap::radiance at the sun's texel centre"
        );
        assert!(sun.y > 0.0, "the sun is above the horizon");
        let ibl = Ibl::from_env_map(map.clone(), &settings).unwrap();
        let up = ibl.irradiance(sun).x;
        let down = ibl.irradiance(-sun).x;
        // The sun dominates esplanade's energy: measured ratio 6.2 (sky and ground light the far side).
        assert!(
            up > 5.0 * down,
            "irradiance facing the sun {up} vs away {down}"
        );
        // The background along the sun is the cube's area average of it (a 64² texel is
        // ~6× an equirect texel there), so compare energy, not peaks: the sun's power in a
        // 4° cone, from the cube's mip-0 texels and from the equirect's, agree.
        let cone = |d: Vec3| d.dot(sun) > 4f32.to_radians().cos();
        let cube_power: f64 = {
            let c = &ibl.cubes().unwrap().radiance;
            let n = c.levels[0].size as usize;
            let mut p = 0.0;
            for f in 0..6 {
                for jj in 0..n {
                    for ii in 0..n {
                        if cone(specula::internals::env::cubemap::texel_dir(f, n, ii, jj)) {
                            p += c.texel(0, f, ii, jj).x as f64
                                * specula::internals::env::cubemap::texel_solid_angle(n, ii, jj);
                        }
                    }
                }
            }
            p
        };
        let map_power: f64 = (0..map.height)
            .flat_map(|jj| (0..map.width).map(move |ii| (ii, jj)))
            .filter_map(|(ii, jj)| {
                let (u, v) = (
                    (ii as f32 + 0.5) / map.width as f32,
                    (jj as f32 + 0.5) / map.height as f32,
                );
                let d = map.to_world(uv_to_dir(u, v));
                let dw = (2.0 * std::f64::consts::PI / map.width as f64)
                    * (std::f64::consts::PI / map.height as f64)
                    * (v as f64 * std::f64::consts::PI).sin();
                cone(d).then(|| map.texel(ii, jj).x as f64 * dw)
            })
            .sum();
        // 10%: the cone's boundary cuts texels differently in the two parametrisations
        // (measured cube/map = 0.92).
        assert!(
            (cube_power / map_power - 1.0).abs() < 0.1,
            "sun power: cube {cube_power} vs map {map_power}"
        );
        let bg = ibl.background(sun).x;
        assert!(
            bg > 0.02 * peak && bg > 100.0 * ibl.background(-sun).x,
            "background along the sun {bg}"
        );
        // The brightest background direction in a 3° cone is within a cube texel of the sun.
        let (t, b) = prefilter::tangent_frame(sun);
        let mut best = (0.0f32, sun);
        for a in -15..=15 {
            for c in -15..=15 {
                let d = (sun + t * (a as f32 * 0.0035) + b * (c as f32 * 0.0035)).normalize();
                let v = ibl.background(d).x;
                if v > best.0 {
                    best = (v, d);
                }
            }
        }
        // The background is the equirect itself (texels of 2π/512 = 0.012 rad); 0.035 rad
        // also held when it was a 64² cube face (texels 0.031 rad at the centre).
        let off = best.1.dot(sun).clamp(-1.0, 1.0).acos();
        assert!(
            off < 0.035,
            "brightest background {off:.3} rad from the sun"
        );
        eprintln!(
            "sun rot {rot}: peak {peak}, up/down irradiance {:.1}, background {bg:.0}, power cube/map {:.4}",
            up / down,
            cube_power / map_power
        );
        sun_dirs.push(sun);
    }
    // rotation_y = 90° turns the environment counter-clockwise seen from above: (x, y, z) →
    // (z, y, −x), written out here, independent of EnvMap::to_world.
    let (s0, s90) = (sun_dirs[0], sun_dirs[1]);
    let expect = Vec3::new(s0.z, s0.y, -s0.x);
    assert!(
        (s90 - expect).length() < 0.02,
        "sun at 90°: {s90}, expected {expect}"
    );
}

// ---------------------------------------------------------------------------------------
// cache

#[test]
fn cache_hits_are_bit_identical_and_settings_miss() {
    let dir = tmp_dir("cache");
    // A map with texels to repair (the bundled ones are clean), so the hit's warnings are
    // checked against the miss's.
    let dirty = dir.join("dirty.exr");
    write_exr(&dirty, 32, 16, |x, y| {
        let v = (x as f32 * 0.3).sin() + (y as f32 * 0.2).cos();
        (v, 0.5 * v + 0.2, 1.0)
    });
    let env = environment(EnvSource::Map(dirty), 1.5, 20.0);
    let s = IblSettings {
        face_size: 16,
        prefilter_samples: 32,
        lut_size: 16,
        ..small()
    };
    let (a, ra) = Ibl::prepare_with_cache(&env, &s, Some(&dir)).unwrap();
    assert_eq!(ra.cache, CacheStatus::Miss);
    assert!(
        ra.warnings.iter().any(|w| w.contains("replaced")),
        "{:?}",
        ra.warnings
    );
    let (b, rb) = Ibl::prepare_with_cache(&env, &s, Some(&dir)).unwrap();
    assert_eq!(rb.cache, CacheStatus::Hit);
    assert_eq!(ra.cache_file, rb.cache_file);
    assert_eq!(
        rb.warnings, ra.warnings,
        "repairs are reported on a hit too"
    );
    assert_eq!(
        cache::encode(1, a.data()),
        cache::encode(1, b.data()),
        "bit-identical"
    );
    assert_eq!(a.env_map().texels, b.env_map().texels);
    // Different settings, intensity or rotation: a miss.
    let s2 = IblSettings {
        specular_mips: 4,
        ..s.clone()
    };
    assert_eq!(
        Ibl::prepare_with_cache(&env, &s2, Some(&dir))
            .unwrap()
            .1
            .cache,
        CacheStatus::Miss
    );
    // Another geometry term: another DFG table, another key; the default's key is the one
    // it was before the term was a setting (no hash input added for it).
    let key = |s: &IblSettings| cache::key(b"map", &env, s);
    let keys: Vec<u64> = Geometry::ALL
        .iter()
        .map(|&g| {
            key(&IblSettings {
                geometry: g,
                ..s.clone()
            })
        })
        .collect();
    assert!(keys[0] != keys[1] && keys[1] != keys[2] && keys[0] != keys[2]);
    let s3 = IblSettings {
        geometry: Geometry::Smith,
        ..s.clone()
    };
    let (d, rd) = Ibl::prepare_with_cache(&env, &s3, Some(&dir)).unwrap();
    assert_eq!(rd.cache, CacheStatus::Miss);
    assert_ne!(d.lut(), a.lut(), "the table follows the term");
    assert_eq!(d.cubes(), a.cubes(), "the cubes do not depend on it");
    assert_eq!(
        Ibl::prepare_with_cache(&env, &s3, Some(&dir))
            .unwrap()
            .1
            .cache,
        CacheStatus::Hit
    );
    let env2 = environment(EnvSource::Map(asset("park.exr")), 1.5, 21.0);
    assert_eq!(
        Ibl::prepare_with_cache(&env2, &s, Some(&dir))
            .unwrap()
            .1
            .cache,
        CacheStatus::Miss
    );
    // A corrupt file is ignored with a warning and rebuilt.
    let file = rb.cache_file.unwrap();
    let mut bytes = std::fs::read(&file).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&file, &bytes).unwrap();
    let (c, rc) = Ibl::prepare_with_cache(&env, &s, Some(&dir)).unwrap();
    assert_eq!(rc.cache, CacheStatus::Miss);
    assert!(
        rc.warnings.iter().any(|w| w.contains("corrupt")),
        "{:?}",
        rc.warnings
    );
    assert_eq!(cache::encode(1, c.data()), cache::encode(1, a.data()));
    std::fs::write(&file, b"short").unwrap();
    assert_eq!(
        Ibl::prepare_with_cache(&env, &s, Some(&dir))
            .unwrap()
            .1
            .cache,
        CacheStatus::Miss
    );
    // and now it is whole again
    assert_eq!(
        Ibl::prepare_with_cache(&env, &s, Some(&dir))
            .unwrap()
            .1
            .cache,
        CacheStatus::Hit
    );
    // A uniform environment needs no cache.
    let u = environment(EnvSource::Color(Vec3::ONE), 1.0, 0.0);
    assert_eq!(
        Ibl::prepare_with_cache(&u, &s, Some(&dir)).unwrap().1.cache,
        CacheStatus::NotUsed
    );
}

#[test]
fn bad_settings_are_errors() {
    let env = environment(EnvSource::Color(Vec3::ONE), 1.0, 0.0);
    for s in [
        IblSettings {
            face_size: 0,
            ..small()
        },
        IblSettings {
            face_size: 48,
            ..small()
        },
        IblSettings {
            specular_mips: 0,
            ..small()
        },
        IblSettings {
            lut_size: 1,
            ..small()
        },
        IblSettings {
            prefilter_samples: 0,
            ..small()
        },
    ] {
        assert!(Ibl::prepare_with_cache(&env, &s, None).is_err(), "{s:?}");
    }
}

/// SH9 is exact for radiance of band ≤ 2: irradiance from the coefficients equals the
/// brute-force integral of the same map (the studio errors above are truncation, not a bug).
#[test]
fn sh9_is_exact_for_band_limited_radiance() {
    let (w, h) = (256, 128);
    let mut t = Vec::new();
    for j in 0..h {
        for i in 0..w {
            let d = uv_to_dir((i as f32 + 0.5) / w as f32, (j as f32 + 0.5) / h as f32);
            let v = 1.0 + d.x + 0.5 * d.y * d.z + d.x * d.x;
            t.push(Vec3::new(v, 1.0 + d.y * d.y, 1.0 + d.z));
        }
    }
    let env = EnvMap {
        width: w,
        height: h,
        texels: t,
        rotation_y: 0.4,
    };
    let shc = sh::Sh9::from_env(&env);
    let mut rng = Pcg::new(5);
    for _ in 0..10 {
        let n = rng.dir();
        let want = sh::irradiance_brute(&env, n);
        let got = shc.irradiance_f64(n);
        // 1e-4 relative: both sides share the equirect quadrature; f32 coefficients remain
        // (measured 3e-5).
        assert!(rel(got, want) < 1e-4, "{n}: {got} vs {want}");
    }
}

/// The cache's bulk checksum notices every single-bit flip (each step is a bijection of the
/// state for a given word, so one changed word must change the sum), a changed length, and
/// differs from a plain byte-wise FNV-1a of the same bytes (it is not that hash renamed).
#[test]
fn cache_bulk_checksum_sees_every_bit_flip() {
    let sum = |b: &[u8]| {
        let mut h = cache::Fnv::default();
        h.write_bulk(b);
        h.0
    };
    let data: Vec<u8> = (0..203u32).map(|i| (i * 37 + 11) as u8).collect();
    let base = sum(&data);
    let mut seen = std::collections::HashSet::new();
    for i in 0..data.len() {
        for bit in 0..8 {
            let mut d = data.clone();
            d[i] ^= 1 << bit;
            let s = sum(&d);
            assert_ne!(s, base, "flip of bit {bit} in byte {i} not seen");
            seen.insert(s);
        }
    }
    // Distinct flips give distinct sums (no systematic collisions between positions).
    assert_eq!(seen.len(), data.len() * 8);
    let mut longer = data.clone();
    longer.push(0);
    assert_ne!(sum(&longer), base);
    let mut fnv = cache::Fnv::default();
    fnv.write(&data);
    assert_ne!(fnv.0, base);
}

/// `--ibl-lights`: the split sum with the map's bright regions shaded as cap lights — the
/// extraction's bookkeeping and the cap light's known answers.
#[test]
fn bright_lights_extraction_and_known_answers() {
    use specula::internals::brdf::{KMode, eval_cos};
    use specula::internals::env::lights::CapLight;
    use specula::internals::shade::ibl::{cap_lights, horizon_fraction, horizon_fraction8};
    let ibl = studio_ibl_lights();
    // (Its lanes against the oracle: `shade_irradiance_dfg_lanes_match_f64_oracle`.)
    // studio has a ring light and a soft box far above its mean: at least two lights.
    assert!(ibl.lights().len() >= 2, "{:?}", ibl.lights());
    assert!(ibl.lights().iter().all(|l| l.power.min_element() >= 0.0
        && (l.dir.length() - 1.0).abs() < 1e-4
        && (l.cos_r * l.cos_r + l.sin_r * l.sin_r - 1.0).abs() < 1e-4));
    // Horizon fraction: whole above, none below, half on the horizon; lanes = scalar.
    assert_eq!(horizon_fraction(0.5, 0.1), 1.0);
    assert_eq!(horizon_fraction(-0.5, 0.1), 0.0);
    assert!((horizon_fraction(0.0, 0.1) - 0.5).abs() < 1e-6);
    let nd = [-0.2f32, -0.05, 0.0, 0.03, 0.07, 0.1, 0.2, 0.5];
    let h8 = horizon_fraction8(F8::from(nd), 0.1).to_array();
    for i in 0..8 {
        assert!((h8[i] - horizon_fraction(nd[i], 0.1)).abs() < 1e-6);
    }
    // A tiny cap well above the horizon is a directional light: the BRDF at its direction
    // times its power (to the widening (α/(α + κ tan ρ))², under 0.1% at ρ = 0.01°).
    let p = BrdfParams::new(Vec3::new(0.9, 0.6, 0.3), 1.0, 0.5, 0.5);
    let (n, v) = (Vec3::Y, Vec3::new(0.6, 0.8, 0.0));
    let dir = Vec3::new(-0.3, 0.9, 0.3).normalize();
    let r = 0.01f32.to_radians();
    let cap = CapLight {
        dir,
        power: Vec3::new(2.0, 3.0, 4.0),
        cos_r: r.cos(),
        sin_r: r.sin(),
    };
    let spec = BrdfParams {
        diffuse: Vec3::ZERO,
        ..p
    };
    let want = eval_cos(&spec, n, v, dir, Geometry::SchlickGgx, KMode::Ibl) * cap.power;
    let got = cap_lights(&[cap], &p, n, v, Geometry::SchlickGgx);
    assert!(
        rel(got.as_dvec3(), want.as_dvec3()) < 1e-3,
        "{got} vs {want}"
    );
    // Below the horizon it gives nothing.
    let below = CapLight {
        dir: Vec3::new(0.0, -0.5, 0.8).normalize(),
        ..cap
    };
    assert_eq!(
        cap_lights(&[below], &p, n, v, Geometry::SchlickGgx),
        Vec3::ZERO
    );
}

/// The cap lights' lobe widening against the cap integrated numerically: a white conductor
/// under a uniform cap centred on its mirror direction, roughness 0.05–0.6 × n·v 1 and
/// 0.35 × radius 1°–12.4° (the two `studio` lights are 3.6° and 12.4°). Measured
/// (`examples/cap_widening.rs`, 2026-12-25): value / integrated 0.963–1.128 for the form in
/// use; the linear form α + ¼ tan ρ it replaced gave 1.75–3.53 at roughness 0.05 (a
/// polished metal saw a cap 1.75–3.5× too bright) and 0.80–0.95 on rough lobes. The
/// bounds sit just outside the measured range; the mirror limit (roughness 0.05, radius
/// 3.6°, small enough for the form's small-angle exactness: 0.997–0.998) is held to 4%.
#[test]
fn cap_light_widening_against_the_integrated_cap() {
    use specula::internals::env::lights::CapLight;
    use specula::internals::shade::ibl::{cap_integrated_f64, cap_lights, cap_lights_f64};
    let n = DVec3::Y;
    for rough in [0.05f32, 0.1, 0.2, 0.4, 0.6] {
        for nv in [1.0f64, 0.35] {
            let v = DVec3::new((1.0 - nv * nv).sqrt(), nv, 0.0);
            let r = n * (2.0 * nv) - v;
            for deg in [1.0f64, 3.6, 12.4] {
                let rho = deg.to_radians();
                let omega = std::f64::consts::TAU * (1.0 - rho.cos());
                let cap = CapLight {
                    dir: r.as_vec3(),
                    power: Vec3::splat(omega as f32),
                    cos_r: rho.cos() as f32,
                    sin_r: rho.sin() as f32,
                };
                let p = BrdfParams::new(Vec3::ONE, 1.0, rough, 0.5);
                let want = cap_integrated_f64(&p, n, v, r, rho.cos(), DVec3::ONE, 400).x;
                let got = cap_lights_f64(&[cap], &p, n, v, Geometry::SchlickGgx).x;
                let q = got / want;
                let what = format!("roughness {rough} n·v {nv} radius {deg}°: {got} vs {want}");
                assert!((0.95..=1.15).contains(&q), "{what} ({q:.3})");
                if rough == 0.05 && deg == 3.6 {
                    assert!((q - 1.0).abs() < 0.04, "mirror limit: {what} ({q:.3})");
                }
                // The f32 path agrees with its f64 oracle.
                let g32 = cap_lights(&[cap], &p, n.as_vec3(), v.as_vec3(), Geometry::SchlickGgx);
                assert!(
                    (g32.x as f64 - got).abs() <= 1e-3 * got.abs() + 1e-6,
                    "{what}: f32 {}",
                    g32.x
                );
            }
        }
    }
}
