//! Thin-walled transmission (glTF `KHR_materials_transmission`, TOML `transmission`) and the
//! Beer-Lambert attenuation of `KHR_materials_volume`: the transmitted colour scalar and
//! every lane against the f64 oracle, reflection + transmission bounded by 1, a closed form
//! (an emitter seen through glass), the rasterizer against the path tracer, the loaders.

use crate::blend::{layered, wall};
use crate::common;
use crate::materials::{
    albedo, assert_gltf_refuses, assert_toml_refuses, ext_material, material_toml, oracle_params,
};
use glam::{DVec3, Vec3};
use specula::internals::brdf::transmission::{
    self, dielectric_fresnel, transmitted, transmitted_f64, transmitted8, volume_attenuation,
};
use specula::internals::brdf::{Geometry, oracle};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::{Material, Scene, default_environment};
use specula::internals::simd::{F8, V3x8};

#[test]
fn transmitted_scalar_and_every_lane_match_the_oracle() {
    let mut worst_s: f64 = 0.0;
    let mut worst_l: f64 = 0.0;
    let mut n = 0;
    // A grid over every input, 8 combinations per call (one per lane).
    let mut lanes: Vec<(Vec3, Vec3, f32, Vec3, f32, f32)> = Vec::new();
    for &t in &[0.25f32, 1.0] {
        for &b in &[Vec3::new(0.9, 0.6, 0.3), Vec3::ONE] {
            for &m in &[0.0f32, 0.5, 1.0] {
                for &(ior, s) in &[(1.5f32, 1.0f32), (1.33, 0.5), (2.4, 1.0), (0.0, 1.0)] {
                    let mat = Material {
                        ior: Some(ior),
                        specular: s,
                        transmission: t,
                        ..Material::default()
                    };
                    let (f0, f90) = dielectric_fresnel(&mat);
                    for &nv in &[1e-4f32, 0.1, 0.5, 0.9, 1.0] {
                        lanes.push((Vec3::splat(t), b, m, f0, f90, nv));
                    }
                }
            }
        }
    }
    for chunk in lanes.chunks(8) {
        let l = |i: usize| chunk[i.min(chunk.len() - 1)];
        let v = |f: &dyn Fn(usize) -> Vec3| V3x8::from_lanes(std::array::from_fn(f));
        let s = |f: &dyn Fn(usize) -> f32| F8::from(std::array::from_fn::<f32, 8, _>(f));
        let out = transmitted8(
            v(&|i| l(i).0),
            v(&|i| l(i).1),
            s(&|i| l(i).2),
            v(&|i| l(i).3),
            s(&|i| l(i).4),
            s(&|i| l(i).5),
        );
        for (i, &(t, b, m, f0, f90, nv)) in chunk.iter().enumerate() {
            let o = transmitted_f64(
                t.as_dvec3(),
                b.as_dvec3(),
                m as f64,
                f0.as_dvec3(),
                f90 as f64,
                nv as f64,
            );
            let sc = transmitted(t, b, m, f0, f90, nv).as_dvec3();
            let ln = out.lane(i).as_dvec3();
            for c in 0..3 {
                worst_s = worst_s.max((sc[c] - o[c]).abs());
                worst_l = worst_l.max((ln[c] - o[c]).abs());
            }
            n += 1;
        }
    }
    println!(
        "transmitted vs f64 oracle ({n} cases): worst absolute error scalar {worst_s:.1e}, lanes {worst_l:.1e}"
    );
    // Absolute (T is in [0, 1]): 1 − F at grazing n·v cancels in f32 (measured relative
    // error 1.9e-4 where T ≈ 5e-4, i.e. a few ulp of 1); a few ulp of 1 is 1e-6.
    assert!(worst_s < 1e-6 && worst_l < 1e-6, "{worst_s} {worst_l}");
    // The oracle follows the extension text: at normal incidence a white ior-1.5 dielectric
    // with t = 1 transmits 1 − 0.04; a metal transmits nothing; t scales linearly.
    let one = DVec3::ONE;
    let o = transmitted_f64(one, one, 0.0, DVec3::splat(0.04), 1.0, 1.0);
    assert!((o - DVec3::splat(0.96)).abs().max_element() < 1e-12);
    assert_eq!(
        transmitted_f64(one, one, 1.0, DVec3::splat(0.04), 1.0, 1.0),
        DVec3::ZERO
    );
}

#[test]
fn volume_attenuation_is_beer_lambert_through_the_thickness() {
    let mut m = Material {
        transmission: 1.0,
        thickness: 0.5,
        attenuation_color: Vec3::new(0.5, 0.25, 1.0),
        attenuation_distance: 0.25,
        ..Material::default()
    };
    // Two distances of thickness: the colour squared.
    let a = volume_attenuation(&m);
    assert!(
        (a - Vec3::new(0.25, 0.0625, 1.0)).abs().max_element() < 1e-6,
        "{a}"
    );
    // exp(−σ d) with σ = −ln(c)/distance: the same number written the other way.
    let sigma = -(0.5f64.ln()) / 0.25;
    assert!((a.x as f64 - (-sigma * 0.5).exp()).abs() < 1e-6);
    m.thickness = 0.0;
    assert_eq!(
        volume_attenuation(&m),
        Vec3::ONE,
        "thin-walled: no attenuation"
    );
    m.thickness = 0.5;
    m.attenuation_distance = f32::INFINITY;
    assert_eq!(volume_attenuation(&m), Vec3::ONE, "infinite distance");
    assert_eq!(transmission::tint(&Material::default()), Vec3::ZERO);
}

#[test]
fn reflected_plus_transmitted_energy_is_at_most_one() {
    // White base, metallic 0, t = 1 (no Lambert lobe left): what is reflected is the
    // specular lobe's albedo, what passes is 1 − F_d(n·v). Over the ior / specular grid of
    // tests/materials.rs, the roughnesses the quadrature resolves and the exact geometry
    // terms (Schlick-GGX shadows more, so it is below these).
    let mut worst: f64 = 0.0;
    let mut at = (0usize, 0.0f32, 0.0f64, Geometry::Smith);
    for k in 0..crate::materials::EXT.len() {
        for &r in &[0.3f32, 0.6, 1.0] {
            let mut m = ext_material(Vec3::ONE, 0.0, r, k);
            m.transmission = 1.0;
            let p = oracle::Params {
                diffuse: DVec3::ZERO,
                ..oracle_params(&m)
            };
            let (f0, f90) = dielectric_fresnel(&m);
            for &nv in &[0.05f64, 0.1, 0.3, 0.5, 0.8, 1.0] {
                let t = transmitted_f64(DVec3::ONE, DVec3::ONE, 0.0, f0.as_dvec3(), f90 as f64, nv);
                for g in Geometry::ALL {
                    let e = albedo(&p, nv, g, 192) + t;
                    if e.max_element() > worst {
                        worst = e.max_element();
                        at = (k, r, nv, g);
                    }
                }
            }
        }
    }
    println!("reflected + transmitted (white, t = 1): worst {worst:.4} at {at:?}");
    // 1 + the quadrature's error (192×384 midpoint steps, ~1e-3 for α ≥ 0.09): the
    // specular lobe's albedo is below F_d(n·v) where masking removes energy.
    assert!(worst <= 1.001, "reflects + transmits {worst} > 1");
}

/// An emissive wall seen through a glass square of base colour `base`, transmission 1, no
/// reflection (reflectance 0: F = 0), no lights, black environment: exactly the wall's
/// emission × base × the volume's attenuation, and with alpha a, a·T·E + (1 − a)·E.
#[test]
fn an_emitter_seen_through_thin_glass_is_multiplied_by_its_tint() {
    let (w, h) = (64, 48);
    let mut s = layered(w, h, true);
    let e_wall = s.materials[0].emissive;
    let base = Vec3::new(0.9, 0.5, 0.2);
    for (i, m) in s.materials.iter_mut().enumerate().skip(1) {
        m.base_color = base;
        m.emissive = Vec3::ZERO;
        m.transmission = 1.0;
        m.blend = i == 2;
        m.alpha = if i == 2 { 0.5 } else { 1.0 };
    }
    // The far square (red, z = 0) is opaque-mode glass with a volume; only the pixels where
    // it alone covers the wall are checked.
    s.materials[1].thickness = 0.2;
    s.materials[1].attenuation_color = Vec3::new(0.5, 0.8, 1.0);
    s.materials[1].attenuation_distance = 0.4;
    s.meshes.truncate(2);
    s.meshes.push(wall(0.3, Vec3::new(0.9, -0.9, 0.5), 2));
    let (frame, _) = render::render(&s, w, h, None, RenderOptions::default());
    let lin = frame.linear();
    let a1 = volume_attenuation(&s.materials[1]);
    let through_red = e_wall * base * a1;
    let through_blue = e_wall * base * 0.5 + e_wall * 0.5;
    let count = |want: Vec3| {
        lin.iter()
            .filter(|c| (**c - want).abs().max_element() <= 1e-6 * want.max_element())
            .count()
    };
    let (red, blue, bare) = (count(through_red), count(through_blue), count(e_wall));
    println!(
        "thin glass closed form: {red} pixels through glass with volume, {blue} through 50% alpha glass, {bare} bare wall"
    );
    assert!(red > 200 && blue > 10 && bare > 200, "{red} {blue} {bare}");
    let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
    let set = specula::internals::pathtrace::ReferenceSettings {
        visibility: false,
        pixel_centres: true,
        ..specula::internals::pathtrace::ReferenceSettings::for_scene(&s, 1)
    };
    let r = specula::internals::pathtrace::render_reference(&s, &env, &set, false).unwrap();
    let ids = frame.id_rows();
    let mut worst: f32 = 0.0;
    for (i, (a, b)) in lin.iter().zip(&r.radiance).enumerate() {
        if ids[i] != specula::internals::scene::NO_TRIANGLE
            && (*a == through_red || *a == through_blue)
        {
            worst = worst.max((*a - *b).abs().max_element());
        }
    }
    println!("  path tracer at the same pixels: worst absolute difference {worst:.2e}");
    assert!(worst < 1e-5, "path tracer differs by {worst}");
}

pub fn glass_layers(w: u32, h: u32) -> Scene {
    let mut s = layered(w, h, false);
    // Red (z = 0): opaque-mode glass, t = 0.9. Blue (z = 0.5): alpha 0.6 over glass with
    // t = 0.5 and a volume.
    s.materials[1].blend = false;
    s.materials[1].transmission = 0.9;
    s.materials[1].roughness = 0.3;
    let b = &mut s.materials[2];
    b.alpha = 0.6;
    b.transmission = 0.5;
    b.thickness = 0.3;
    b.attenuation_color = Vec3::new(0.9, 0.6, 0.3);
    b.attenuation_distance = 0.5;
    s
}

#[test]
fn transmissive_layers_agree_with_the_path_tracer() {
    use specula::internals::env::ibl::{Ibl, IblSettings};
    use specula::internals::pathtrace::{ReferenceSettings, render_reference};
    use specula::internals::shade::ImageLight;
    let (w, h) = (128, 96);
    let mut s = glass_layers(w, h);
    // A non-uniform environment, so that the background seen through the glass matters.
    s.environment = default_environment();
    let ibl = Ibl::uncached(&s.environment, &IblSettings::for_geometry(s.geometry)).unwrap();
    let draw = |s: &Scene| {
        render::render(
            s,
            w,
            h,
            Some(&ibl as &dyn ImageLight),
            RenderOptions::default(),
        )
        .0
        .linear()
    };
    let reference = |seed: u64| {
        let set = ReferenceSettings {
            visibility: false,
            seed,
            ..ReferenceSettings::for_scene(&s, 64)
        };
        render_reference(&s, ibl.env_map(), &set, false).unwrap()
    };
    let (r1, r2) = (reference(1), reference(2));
    let cmp = |a: &[Vec3], b: &[Vec3]| specula::internals::compare::compare(a, b, w, h).unwrap().0;
    let m = cmp(&r1.radiance, &draw(&s));
    let noise = cmp(&r1.radiance, &r2.radiance);
    // The same glass with transmission off (red opaque, blue plain alpha): far off.
    let mut o = s.clone();
    for m in &mut o.materials {
        m.transmission = 0.0;
    }
    let mo = cmp(&r1.radiance, &draw(&o));
    // What the rasterizer's image light (split sum) costs without transmission: the same
    // scene with transmission off against its own reference.
    let set = ReferenceSettings {
        visibility: false,
        seed: 1,
        ..ReferenceSettings::for_scene(&o, 64)
    };
    let ro = render_reference(&o, ibl.env_map(), &set, false).unwrap();
    let base = cmp(&ro.radiance, &draw(&o));
    println!(
        "transmissive layers, raster vs 64 spp reference: {}\n  reference vs reference (seed 2): {}\n  transmission off vs the same reference: {}\n  transmission off, raster vs its own reference: {}",
        m.report(),
        noise.report(),
        mo.report(),
        base.report()
    );
    // Measured 2026-12-18 (128×96, 64 spp, seeds 1 and 2, studio environment): raster vs
    // reference FLIP mean 0.0446, reference vs reference 0.0220 (the noise), transmission
    // off vs the transmissive reference 0.2018. 0.055 is the measured value + 23%, a
    // quarter of the transmission-off error.
    assert!(m.flip_mean < 0.055, "FLIP mean {}", m.flip_mean);
    assert!(
        mo.flip_mean > 2.0 * m.flip_mean,
        "transmission off {} vs on {}",
        mo.flip_mean,
        m.flip_mean
    );
}

#[test]
fn frames_without_transmission_keep_their_bits_and_t0_is_opaque() {
    // transmission = 0 on an opaque material is the material of before (same bits).
    let (w, h) = (64, 48);
    let s = layered(w, h, false);
    let before = render::render(&s, w, h, None, RenderOptions::default())
        .0
        .linear();
    let mut t = s.clone();
    t.materials[0].thickness = 1.0;
    t.materials[0].attenuation_color = Vec3::splat(0.5);
    t.materials[0].attenuation_distance = 0.1;
    let after = render::render(&t, w, h, None, RenderOptions::default())
        .0
        .linear();
    assert!(
        before
            .iter()
            .zip(&after)
            .all(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits))
    );
    // A transmissive opaque-mode surface over the wall differs from the opaque one.
    let mut g = s.clone();
    g.materials[1].blend = false;
    g.materials[1].transmission = 1.0;
    let glass = render::render(&g, w, h, None, RenderOptions::default())
        .0
        .linear();
    assert!(glass.iter().zip(&before).filter(|(a, b)| a != b).count() > 500);
}

#[test]
fn toml_reads_transmission_and_volume_and_refuses_bad_values() {
    let dir = common::temp_dir("transmission-toml");
    let scene = material_toml;
    let p = dir.join("ok.toml");
    std::fs::write(
        &p,
        scene("transmission = 0.8\nthickness = 0.1\nattenuation_color = [1, 0.5, 0.25]\nattenuation_distance = 2.0"),
    )
    .unwrap();
    let s = specula::internals::scene::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    let m = &s.materials[0];
    assert_eq!(
        (
            m.transmission,
            m.thickness,
            m.attenuation_color,
            m.attenuation_distance
        ),
        (0.8, 0.1, Vec3::new(1.0, 0.5, 0.25), 2.0)
    );
    assert!(m.is_blended() && s.has_transmission());
    let p = dir.join("plain.toml");
    std::fs::write(&p, scene("")).unwrap();
    let s = specula::internals::scene::load(p.to_str().unwrap()).unwrap();
    let m = &s.materials[0];
    assert_eq!(
        (m.transmission, m.attenuation_distance),
        (0.0, f32::INFINITY)
    );
    assert!(!m.is_blended());
    assert_toml_refuses(
        &dir,
        &[
            (
                "transmission = 1.5",
                "transmission and attenuation_color must be in [0, 1]",
            ),
            ("transmission = -0.5", "must not be negative"),
            ("attenuation_color = [1, 2, 0]", "must be in [0, 1]"),
            ("thickness = -1", "must not be negative"),
            (
                "attenuation_distance = 0",
                "attenuation_distance = 0 must be a number > 0",
            ),
        ],
    );
}

#[test]
fn gltf_reads_transmission_and_volume_without_the_ignored_warning() {
    use crate::gltf_gen::{GenOptions, build, with_material_extensions, write_gltf_parts};
    use serde_json::json;
    use specula::internals::scene::gltf;
    use specula::internals::texture::TextureSet;
    let dir = common::temp_dir("transmission-gltf");
    let mut g = build(&GenOptions::default());
    with_material_extensions(
        &mut g,
        json!({
            "KHR_materials_transmission": {"transmissionFactor": 0.75, "transmissionTexture": {"index": 0}},
            "KHR_materials_volume": {
                "thicknessFactor": 0.2,
                "attenuationColor": [1.0, 0.5, 0.25],
                "attenuationDistance": 3.0
            }
        }),
    );
    let path = write_gltf_parts(&dir, "ext", &g, false);
    let imp = gltf::import(&path, &mut TextureSet::new(), 0).unwrap_or_else(|e| panic!("{e}"));
    let m = &imp.materials[0];
    assert_eq!(
        (
            m.transmission,
            m.thickness,
            m.attenuation_color,
            m.attenuation_distance
        ),
        (0.75, 0.2, Vec3::new(1.0, 0.5, 0.25), 3.0)
    );
    let w = imp.warnings.join("\n");
    assert!(
        !w.contains("is not supported") && !w.contains("KHR_materials_volume"),
        "{w}"
    );
    // The texture is read (tests/ext_textures.rs renders it): no "ignored" warning.
    assert!(!w.contains("ignored"), "{w}");
    assert!(m.textures.transmission.is_some());
    // Defaults: transmission 0, thin-walled, no attenuation.
    let mut g = build(&GenOptions::default());
    with_material_extensions(
        &mut g,
        json!({"KHR_materials_transmission": {}, "KHR_materials_volume": {}}),
    );
    let path = write_gltf_parts(&dir, "defaults", &g, false);
    let imp = gltf::import(&path, &mut TextureSet::new(), 0).unwrap();
    let m = &imp.materials[0];
    assert_eq!(
        (
            m.transmission,
            m.thickness,
            m.attenuation_color,
            m.attenuation_distance
        ),
        (0.0, 0.0, Vec3::ONE, f32::INFINITY)
    );
    assert_gltf_refuses(
        &dir,
        vec![
            (
                json!({"KHR_materials_transmission": {"transmissionFactor": 2.0}}),
                "KHR_materials_transmission.transmissionFactor must be a number in [0, 1]",
            ),
            (
                json!({"KHR_materials_volume": {"attenuationDistance": 0.0}}),
                "KHR_materials_volume.attenuationDistance must be a number > 0",
            ),
            (
                json!({"KHR_materials_volume": {"attenuationColor": [1, 2]}}),
                "attenuationColor must be three numbers in [0, 1]",
            ),
            (
                json!({"KHR_materials_volume": {"thicknessFactor": -1}}),
                "thicknessFactor must be a finite number >= 0",
            ),
        ],
    );
}
