//! The filtered-importance-sampled image light: lanes equal the scalar twin, a constant
//! environment gives the split sum's answer exactly (the ratio estimator), the mode parses,
//! and on a glossy scene it is closer to the path tracer than the split sum.

use crate::common::{Rng, builtin};
use glam::Vec3;
use specula::internals::brdf::{BrdfParams, BrdfParams8, Geometry};
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::pathtrace::{ReferenceSettings, render_reference};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::EnvSource;
use specula::internals::scene::Quality;
use specula::internals::shade::ibl_fis::{self, FisIbl, IblMode, Preset};
use specula::internals::simd::V3x8;

fn ibl_for(scene: &str, geometry: Geometry) -> Ibl {
    let s = builtin(scene, 8, 8);
    Ibl::uncached(
        &s.environment,
        &IblSettings {
            face_size: 32,
            prefilter_samples: 64,
            geometry,
            ..Default::default()
        },
    )
    .unwrap()
}

#[test]
fn fis_lanes_equal_the_scalar_twin() {
    let mut rng = Rng(9);
    for g in Geometry::ALL {
        let ibl = ibl_for("bunny", g);
        for samples in [1, 4, 16] {
            let fis = FisIbl::new(&ibl, samples);
            for _ in 0..20 {
                let mats: [BrdfParams; 8] = std::array::from_fn(|_| {
                    BrdfParams::new(
                        Vec3::new(rng.f32(), rng.f32(), rng.f32()),
                        rng.f32().round(),
                        rng.f32(),
                        0.5,
                    )
                });
                // Normals all round the sphere (both signs of z: the frame's two branches),
                // views from head-on to grazing, some below the horizon (clamped n·v).
                let n: [Vec3; 8] = std::array::from_fn(|_| {
                    Vec3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                    )
                    .normalize()
                });
                let v: [Vec3; 8] = std::array::from_fn(|i| {
                    (n[i] * rng.range(-0.1, 1.0)
                        + Vec3::new(
                            rng.range(-1.0, 1.0),
                            rng.range(-1.0, 1.0),
                            rng.range(-1.0, 1.0),
                        ))
                    .normalize()
                });
                let nv = specula::internals::brdf::shading_nv8(
                    V3x8::from_lanes(n).dot(V3x8::from_lanes(v)),
                );
                let out = fis.shade8(
                    &BrdfParams8::from_lanes(&mats),
                    V3x8::from_lanes(n),
                    V3x8::from_lanes(v),
                    nv,
                );
                for i in 0..8 {
                    let s = fis.shade(&mats[i], n[i], v[i]);
                    let l = out.lane(i);
                    assert!(l.is_finite() && l.min_element() >= 0.0, "{l:?}");
                    // Same samples and lods; differences are f32 rounding (FMA order, wide's
                    // ln polynomial in the lod) amplified where a sample reads the sun:
                    // measured up to 5e-3 relative here.
                    let e = ((l - s).abs() / s.max(Vec3::splat(1e-2))).max_element();
                    assert!(
                        e < 2e-2,
                        "{g:?} N={samples} lane {i}: {l:?} vs scalar {s:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn fis_is_the_split_sum_under_a_constant_environment() {
    // A uniform map has no cube: FIS falls back to the split sum exactly. A constant map
    // *with* a cube (a flat equirect) gives the split sum's energy for any N because the
    // radiance ratio Σ w L / Σ w is then the constant.
    let mut s = builtin("spheres", 8, 8);
    let dir = std::env::temp_dir().join("specula_fis_flat");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("flat.exr");
    let flat = vec![Vec3::splat(0.75); 64 * 32];
    specula::internals::output::write_exr(&path, 64, 32, &flat).unwrap();
    s.environment.source = EnvSource::Map(path);
    let ibl = Ibl::uncached(
        &s.environment,
        &IblSettings {
            face_size: 16,
            prefilter_samples: 64,
            ..Default::default()
        },
    )
    .unwrap();
    let mut rng = Rng(3);
    for n_samples in [1, 3, 8] {
        let fis = FisIbl::new(&ibl, n_samples);
        for _ in 0..200 {
            let p = BrdfParams::new(
                Vec3::new(rng.f32(), rng.f32(), rng.f32()),
                rng.f32().round(),
                rng.f32(),
                0.5,
            );
            let n = Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            )
            .normalize();
            let v = (n + Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), 0.1)).normalize();
            let a = fis.shade(&p, n, v);
            let b = ibl.shade(&p, n, v);
            // Both read cubes of a constant map (trilinear of equal texels): f32 rounding.
            assert!(
                ((a - b).abs() / b.max(Vec3::splat(1e-3))).max_element() < 2e-3,
                "{a:?} vs split sum {b:?}"
            );
        }
    }
}

#[test]
fn ibl_mode_parses_and_rejects() {
    assert_eq!(IblMode::parse("fast"), Ok(IblMode::Fast));
    assert_eq!(IblMode::parse("fis"), Ok(IblMode::Fis(8)));
    assert_eq!(IblMode::parse("fis:4"), Ok(IblMode::Fis(4)));
    assert_eq!(IblMode::parse("mc:16"), Ok(IblMode::Mc(16)));
    assert_eq!(IblMode::Fis(4).name(), "fis:4");
    for bad in [
        "",
        "fis:0",
        "fis:x",
        "fis:100000",
        "fast:2",
        "split",
        "mc:-1",
    ] {
        let e = IblMode::parse(bad).unwrap_err();
        assert!(e.contains(bad), "{bad}: {e}");
    }
}

#[test]
fn split_sum_and_fis_against_the_reference() {
    let (w, h) = (96, 54);
    let mut s = builtin("spheres", w, h);
    s.lights.clear();
    let ibl = Ibl::uncached(
        &s.environment,
        &IblSettings {
            face_size: 64,
            prefilter_samples: 64,
            ..Default::default()
        },
    )
    .unwrap();
    let set = ReferenceSettings {
        visibility: false,
        pixel_centres: true,
        noise: Some(0.02),
        ..ReferenceSettings::for_scene(&s, 4096)
    };
    let reference = render_reference(&s, ibl.env_map(), &set, false).unwrap();
    let flip = |opts: RenderOptions| {
        let (f, _) = render::render(&s, w, h, Some(&ibl), opts);
        specula::internals::compare::compare(&reference.radiance, &f.linear(), w, h)
            .unwrap()
            .0
            .flip_mean
    };
    let fast = flip(RenderOptions::default());
    let fis: Vec<f64> = [2, 8, 32]
        .iter()
        .map(|&n| {
            flip(RenderOptions {
                ibl_fis_samples: n,
                ..Default::default()
            })
        })
        .collect();
    println!(
        "spheres {w}x{h} pixel centres, reference noise {:.4}: split sum FLIP {fast:.4}, fis 2/8/32 {fis:?}",
        reference.mean_rel_std_error
    );
    // Measured 2026-12-18 (reference noise 0.0195): split sum 0.0672, FIS 2/8/32
    // 0.0497/0.0443/0.0424; before the bright regions were split off (docs/accuracy-fis.md)
    // FIS was 0.119/0.131/0.114. FIS must beat the split sum at 8 and 32 samples, improve
    // from 2 to 32, and stay near what was measured (bound: 0.0424 plus ~0.01).
    assert!(fast < 0.09, "split sum {fast}");
    assert!(fis[2] < 0.055, "fis:32 {fis:?}");
    assert!(fis[2] < fis[0], "fis 2/8/32 {fis:?} must improve with N");
    assert!(fis[1] < fast && fis[2] < fast, "{fast} vs {fis:?}");
}

#[test]
fn fis_splits_the_bright_regions_off_once() {
    // `studio` has bright compact lights: the split finds FIS_LIGHTS of them, and a second
    // FisIbl reuses the same split (built once, on first use).
    let ibl = ibl_for("spheres", Geometry::SchlickGgx);
    let a = ibl.fis_split(ibl_fis::FIS_LIGHTS).unwrap();
    assert_eq!(a.lights.len(), ibl_fis::FIS_LIGHTS as usize);
    assert!(a.radiance.is_some());
    let b = ibl.fis_split(ibl_fis::FIS_LIGHTS).unwrap();
    assert!(std::ptr::eq(a, b));
    // The split conserves the map's power: a rough white metal facing up sees, through FIS,
    // within a few per cent of what Monte Carlo on the whole map sees.
    let p = BrdfParams::new(Vec3::ONE, 1.0, 0.9, 0.5);
    let n = Vec3::Y;
    let v = Vec3::new(0.3, 0.9, 0.1).normalize();
    let fis = FisIbl::new(&ibl, 64).shade(&p, n, v);
    let mc = specula::internals::shade::ibl_mc::McIbl {
        env: ibl.env_map(),
        dist: specula::internals::env::EnvDistribution::new(ibl.env_map()),
        samples: 20000,
        seed: 1,
        geometry: Geometry::SchlickGgx,
    }
    .shade(&p, n, v, 0);
    let e = ((fis - mc).abs() / mc).max_element();
    // Measured 2026-12-18 with the 32² test cube: 0.0118 (MC at 20k samples has ~1% noise);
    // 0.05 allows that and the cube's coarseness.
    println!("rough white metal: fis {fis:?} mc {mc:?} rel {e:.4}");
    assert!(e < 0.05, "fis {fis:?} vs mc {mc:?}");
}

#[test]
fn quality_presets_parse_and_map() {
    assert_eq!(Quality::parse("high"), Ok(Quality::High));
    for q in Quality::ALL {
        assert_eq!(Quality::parse(q.name()), Ok(q));
    }
    let e = Quality::parse("ultra").unwrap_err();
    assert!(e.contains("'ultra'") && e.contains("reference"), "{e}");
    // `default` changes nothing: every render with it is today's default.
    let d = Preset::of(Quality::Default);
    assert_eq!(
        (d.ibl, d.msaa, d.face_size, d.prefilter_samples),
        (None, None, None, None)
    );
    assert_eq!(Preset::of(Quality::High).ibl, Some(IblMode::Fis(8)));
    let r = Preset::of(Quality::Reference);
    assert_eq!(
        (r.ibl, r.msaa),
        (Some(IblMode::Fis(ibl_fis::MAX_SAMPLES)), Some(8))
    );
}
