//! The importance-sampled image light: lanes equal the scalar twin sample for sample, the
//! 8-lane map lookup matches the f64 oracle, and the estimate converges to the path
//! tracer's (visibility off) as the sample count grows.

use crate::common::{Rng, builtin};
use glam::Vec3;
use specula::internals::brdf::{BrdfParams, BrdfParams8, Geometry};
use specula::internals::env::EnvDistribution;
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::pathtrace::{ReferenceSettings, render_reference};
use specula::internals::render::{self, RenderOptions};
use specula::internals::shade::ibl_mc::McIbl;
use specula::internals::simd::V3x8;

fn esplanade() -> specula::internals::env::EnvMap {
    let s = builtin("bunny", 8, 8);
    specula::internals::env::load::load_environment(&s.environment)
        .unwrap()
        .0
}

#[test]
fn radiance8_lanes_match_the_f64_oracle() {
    let mut env = esplanade();
    let mut rng = Rng(11);
    for rot in [0.0f32, 1.3] {
        env.rotation_y = rot;
        for _ in 0..500 {
            let d: [Vec3; 8] = std::array::from_fn(|_| {
                Vec3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                )
                .normalize()
            });
            let got = env.radiance8(V3x8::from_lanes(d));
            for (i, di) in d.iter().enumerate() {
                let want = env.radiance_f64(di.as_dvec3());
                let e = (got.lane(i).as_dvec3() - want).abs().max_element()
                    / want.max_element().max(1e-3);
                // wide's atan2/acos are polynomial fits (~1e-6 rad): at the sun's edge a
                // texel of 3e4 next to one of 10 turns that into ~1e-3 relative.
                assert!(e < 2e-3, "lane {i}: {:?} vs {want:?}", got.lane(i));
                assert!(
                    (env.radiance(*di).as_dvec3() - want).abs().max_element()
                        / want.max_element().max(1e-3)
                        < 2e-3
                );
            }
        }
    }
}

#[test]
fn lanes_equal_the_scalar_twin_sample_for_sample() {
    let env = esplanade();
    let mut mc = McIbl {
        dist: EnvDistribution::new(&env),
        env: &env,
        samples: 8,
        seed: 3,
        geometry: Geometry::SchlickGgx,
    };
    let mut rng = Rng(5);
    for case in 0..60 {
        // Every geometry term in turn.
        mc.geometry = Geometry::ALL[case % 3];
        let mats: [BrdfParams; 8] = std::array::from_fn(|_| {
            BrdfParams::new(
                Vec3::new(rng.f32(), rng.f32(), rng.f32()),
                rng.f32().round(),
                rng.f32(),
                0.5,
            )
        });
        let n: [Vec3; 8] = std::array::from_fn(|_| {
            Vec3::new(
                rng.range(-1.0, 1.0),
                rng.range(0.2, 1.0),
                rng.range(-1.0, 1.0),
            )
            .normalize()
        });
        let v: [Vec3; 8] = std::array::from_fn(|i| {
            (n[i] + Vec3::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5), 0.3)).normalize()
        });
        let pixel: [u32; 8] = std::array::from_fn(|i| 1000 + i as u32 * 7);
        let out = mc.shade8(
            &BrdfParams8::from_lanes(&mats),
            V3x8::from_lanes(n),
            V3x8::from_lanes(v),
            pixel,
        );
        for i in 0..8 {
            let s = mc.shade(&mats[i], n[i], v[i], pixel[i]);
            let l = out.lane(i);
            assert!(l.is_finite() && l.min_element() >= 0.0);
            // Same samples; differences are f32 rounding and the polynomial trig of `wide`,
            // amplified where a sample lands on the sun.
            let e = ((l - s).abs() / s.max(Vec3::splat(1e-2))).max_element();
            assert!(e < 2e-2, "lane {i}: {l:?} vs scalar {s:?}");
        }
    }
}

#[test]
fn converges_to_the_reference() {
    let (w, h) = (96, 54);
    let s = builtin("bunny", w, h);
    let ibl = Ibl::uncached(
        &s.environment,
        &IblSettings {
            face_size: 32,
            prefilter_samples: 64,
            ..Default::default()
        },
    )
    .unwrap();
    let mut no_lights = s.clone();
    no_lights.lights.clear();
    let set = ReferenceSettings {
        visibility: false,
        pixel_centres: true,
        ..ReferenceSettings::for_scene(&no_lights, 256)
    };
    let reference = render_reference(&no_lights, ibl.env_map(), &set, false).unwrap();
    let mut errors = Vec::new();
    let mut relmse = Vec::new();
    for n in [4, 16, 64] {
        let opts = RenderOptions {
            ibl_mc_samples: n,
            ..Default::default()
        };
        let (f, _) = render::render(&no_lights, w, h, Some(&ibl), opts);
        let (m, _) =
            specula::internals::compare::compare(&reference.radiance, &f.linear(), w, h).unwrap();
        errors.push(m.flip_mean);
        relmse.push(m.relmse);
    }
    println!("relMSE at 4/16/64 samples: {relmse:?}");
    println!(
        "importance-sampled IBL on bunny vs 256 spp reference, FLIP mean at 4/16/64 samples: {errors:?}"
    );
    // Measured 0.102, 0.051, 0.032: error falls with the sample count, towards the
    // reference's own noise floor (256 spp).
    assert!(errors[0] > errors[1] && errors[1] > errors[2], "{errors:?}");
    assert!(errors[2] < 0.035, "{errors:?}");
    // No fireflies: with plain GGX-NDF sampling a silhouette pixel could reach 10³× its
    // value (relMSE 13 at 64 samples on spheres); with visible normals relMSE falls
    // steadily (measured 0.115, 0.031, 0.0094 here; the reference's own noise is part).
    assert!(relmse[2] < relmse[0] && relmse[2] < 0.02, "{relmse:?}");
}
