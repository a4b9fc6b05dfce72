//! The material extensions (glTF `KHR_materials_ior`, `KHR_materials_specular`; TOML `ior`,
//! `specular`, `specular_color`): their F0 / f90 / weight, scalar and every lane against
//! the f64 oracle written from the extension texts; energy bounded; materials without them
//! keep their bits; the rasterizer against the path tracer; the loaders.

use crate::common::{self, builtin};
use glam::{DVec3, Vec3};
use specula::internals::brdf::{self, BrdfParams, BrdfParams8, Geometry, KMode, Surface8, oracle};
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::pathtrace::{ReferenceSettings, render_reference};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::{Material, NO_TRIANGLE, Scene};
use specula::internals::shade::ImageLight;
use specula::internals::simd::{F8, V3x8};

/// (ior, specular, specular colour) of the test materials: water, diamond, half and no
/// specular, a coloured F0, a colour that clamps (F0 = min(0.04·5, 1)), ior 0 (Fresnel 1).
pub const EXT: [(Option<f32>, f32, [f32; 3]); 8] = [
    (Some(1.33), 1.0, [1.0; 3]),
    (Some(2.4), 1.0, [1.0; 3]),
    (Some(1.5), 0.5, [1.0; 3]),
    (Some(1.5), 0.0, [1.0; 3]),
    (None, 1.0, [1.0, 0.3, 0.1]),
    (Some(1.5), 1.0, [5.0; 3]),
    (Some(1.8), 0.7, [0.5, 1.0, 1.0]),
    (Some(0.0), 1.0, [1.0; 3]),
];

pub fn with_ext(m: &mut Material, k: usize) {
    let (ior, s, c) = EXT[k % EXT.len()];
    m.ior = ior;
    m.specular = s;
    m.specular_color = Vec3::from_array(c);
}

/// The built-in `spheres` (roughness across, metallic down the rows) with the rows'
/// materials given the extensions of [`EXT`] (row r: EXT[r]) and the metallic of all but
/// the last row set to 0, so each row is a dielectric of another ior / specular.
pub fn ext_spheres(w: u32, h: u32) -> Scene {
    let mut s = builtin("spheres", w, h);
    let n = s.materials.len();
    for (i, m) in s.materials.iter_mut().enumerate() {
        let row = i * 7 / n.max(1);
        with_ext(m, row);
        if row < 6 {
            m.metallic = 0.0;
        }
    }
    s
}

const ROUGH: [f32; 5] = [0.0, 0.045, 0.3, 0.6, 1.0];
const METAL: [f32; 3] = [0.0, 0.5, 1.0];
const BASE: [Vec3; 2] = [Vec3::new(0.9, 0.6, 0.3), Vec3::ONE];

pub fn ext_material(base: Vec3, metallic: f32, roughness: f32, k: usize) -> Material {
    let mut m = Material {
        base_color: base,
        metallic,
        roughness,
        ..Material::default()
    };
    with_ext(&mut m, k);
    m
}

fn all_ext_materials() -> Vec<Material> {
    let mut v = Vec::new();
    for &b in &BASE {
        for &m in &METAL {
            for &r in &ROUGH {
                for k in 0..EXT.len() {
                    v.push(ext_material(b, m, r, k));
                }
            }
        }
    }
    v
}

pub fn oracle_params(m: &Material) -> oracle::Params {
    let ior = m.ior.map_or(1.5, f64::from);
    oracle::Params::with_ior_specular(
        m.base_color.as_dvec3(),
        m.metallic as f64,
        m.roughness as f64,
        ior,
        m.specular as f64,
        m.specular_color.as_dvec3(),
    )
}

fn lanes8(m: &[Material; 8]) -> BrdfParams8 {
    let v = |f: &dyn Fn(&Material) -> Vec3| V3x8::from_lanes(std::array::from_fn(|i| f(&m[i])));
    let s = |f: &dyn Fn(&Material) -> f32| F8::from(std::array::from_fn::<f32, 8, _>(|i| f(&m[i])));
    BrdfParams8::new_specular8(
        v(&|m| m.base_color),
        s(&|m| m.metallic),
        s(&|m| m.roughness),
        v(&|m| brdf::dielectric_f0(m)),
        s(&|m| m.specular),
    )
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-3)
}

fn dir(c: f32, phi: f32) -> Vec3 {
    let s = (1.0 - c * c).max(0.0).sqrt();
    Vec3::new(s * phi.cos(), s * phi.sin(), c)
}

#[test]
fn ior_and_specular_params_scalar_and_every_lane_match_the_oracle() {
    let mats = all_ext_materials();
    let (mut worst_p, mut worst_f): (f64, f64) = (0.0, 0.0);
    for chunk in mats.chunks(8) {
        let m: [Material; 8] = std::array::from_fn(|i| chunk[i % chunk.len()].clone());
        let p8 = lanes8(&m);
        let scalar: [BrdfParams; 8] = std::array::from_fn(|i| BrdfParams::from_material(&m[i]));
        let from = BrdfParams8::from_lanes(&scalar);
        // The lanes are the scalar twin's operations: the same bits.
        for (a, b) in [
            (p8.f0.x, from.f0.x),
            (p8.f0.y, from.f0.y),
            (p8.f0.z, from.f0.z),
            (p8.f90, from.f90),
            (p8.diffuse.x, from.diffuse.x),
            (p8.roughness, from.roughness),
        ] {
            assert_eq!(a.to_array(), b.to_array());
        }
        for (i, mi) in m.iter().enumerate() {
            let o = oracle_params(mi);
            let p = &scalar[i];
            for c in 0..3 {
                worst_p = worst_p.max(rel(p.f0[c] as f64, o.f0[c]));
                worst_p = worst_p.max(rel(p.diffuse[c] as f64, o.diffuse[c]));
            }
            worst_p = worst_p.max(rel(p.f90 as f64, o.f90));
        }
        // The whole BRDF with these parameters, lanes against the oracle.
        for g in Geometry::ALL {
            for &nv in &[0.05f32, 0.4, 1.0] {
                for &(nl, phi) in &[(0.1f32, 2.0f32), (0.6, 0.5), (0.9, 3.1), (0.99, 0.0)] {
                    let (v, l) = (dir(nv, 0.0), dir(nl, phi));
                    let s8 = Surface8::new(V3x8::splat(Vec3::Z), V3x8::splat(v), &p8, g);
                    let out = brdf::eval_cos8(&p8, &s8, V3x8::splat(l));
                    for (i, mi) in m.iter().enumerate() {
                        let want = oracle::eval_cos_g(
                            &oracle_params(mi),
                            DVec3::Z,
                            v.as_dvec3(),
                            l.as_dvec3(),
                            g,
                            false,
                        );
                        let sc = brdf::eval_cos(&scalar[i], Vec3::Z, v, l, g, KMode::Punctual);
                        for c in 0..3 {
                            assert!(out.lane(i)[c].is_finite() && out.lane(i)[c] >= 0.0);
                            worst_f = worst_f
                                .max(rel(out.lane(i)[c] as f64, want[c]))
                                .max(rel(sc[c] as f64, want[c]));
                        }
                    }
                }
            }
        }
    }
    eprintln!("ior/specular: params worst rel {worst_p:.2e}, BRDF worst rel {worst_f:.2e}");
    // f32 rounding of ((n−1)/(n+1))² and of the mixes: measured 6e-8 / 2e-6 (the BRDF bound
    // is tests/brdf.rs's 5e-6, which a wrong weight, f90 or clamp misses by orders).
    assert!(worst_p < 1e-6, "params: {worst_p}");
    assert!(worst_f < 5e-6, "BRDF: {worst_f}");
}

#[test]
fn the_oracle_follows_the_extension_texts() {
    // KHR_materials_ior: ior 1.5 → F0 0.04; KHR_materials_specular: f0 = min(F0·colour, 1)
    // · specular, f90 = specular (grey F0 ≥ 0.0203, where Filament's rule gives 1).
    let o = oracle::Params::with_ior_specular(
        DVec3::ONE,
        0.0,
        0.5,
        1.5,
        0.5,
        DVec3::new(2.0, 1.0, 30.0),
    );
    assert!(
        (o.f0 - DVec3::new(0.04, 0.02, 0.5)).abs().max_element() < 1e-12,
        "{:?}",
        o.f0
    );
    assert!((o.f90 - 0.5).abs() < 1e-12);
    // ior 0: Fresnel is 1 at every angle.
    let o = oracle::Params::with_ior_specular(DVec3::ONE, 0.0, 0.5, 0.0, 1.0, DVec3::ONE);
    assert_eq!((o.f0, o.f90), (DVec3::ONE, 1.0));
    // Metal: F0 = base, f90 = 1, whatever the dielectric's weight.
    let o = oracle::Params::with_ior_specular(DVec3::splat(0.7), 1.0, 0.5, 2.0, 0.0, DVec3::ONE);
    assert_eq!((o.f0, o.f90), (DVec3::splat(0.7), 1.0));
    assert_eq!(brdf::ior_f0(1.5), 0.04f32.max(brdf::ior_f0(1.5)));
    assert!((brdf::ior_f0(1.5) - 0.04).abs() < 1e-8);
}

#[test]
fn materials_without_the_extensions_keep_their_bits() {
    // The formula before the extensions, written out here: F0 = mix(0.16·r², base, m),
    // f90 = saturate(16.5·ΣF0).
    let old = |base: Vec3, metallic: f32, rough: f32, refl: f32| {
        let m = metallic.clamp(0.0, 1.0);
        let f0 = Vec3::splat(0.16 * refl * refl).lerp(base, m);
        (
            f0,
            (16.5 * (f0.x + f0.y + f0.z)).clamp(0.0, 1.0),
            base * (1.0 - m),
            rough,
        )
    };
    for &b in &BASE {
        for &metallic in &[0.0f32, 0.25, 0.5, 0.9, 1.0] {
            for &r in &ROUGH {
                for &refl in &[0.0f32, 0.1, 0.35, 0.5, 0.7, 1.0] {
                    let m = Material {
                        base_color: b,
                        metallic,
                        roughness: r,
                        reflectance: refl,
                        ..Material::default()
                    };
                    assert!(!brdf::has_specular_ext(&m));
                    let p = BrdfParams::from_material(&m);
                    let (f0, f90, diffuse, _) = old(b, metallic, r, refl);
                    assert_eq!((p.f0, p.f90, p.diffuse), (f0, f90, diffuse));
                    // The textured path's general form with the defaults: new8's bits.
                    let d = brdf::dielectric_f0(&m);
                    let a = BrdfParams8::new_specular8(
                        V3x8::splat(b),
                        F8::splat(metallic),
                        F8::splat(r),
                        V3x8::splat(d),
                        F8::splat(1.0),
                    );
                    let o = BrdfParams8::new8(
                        V3x8::splat(b),
                        F8::splat(metallic),
                        F8::splat(r),
                        F8::splat(refl),
                    );
                    assert_eq!(a.f0.x.to_array(), o.f0.x.to_array());
                    assert_eq!(a.f0.z.to_array(), o.f0.z.to_array());
                    assert_eq!(a.f90.to_array(), o.f90.to_array());
                    assert_eq!(a.alpha.to_array(), o.alpha.to_array());
                }
            }
        }
    }
}

/// ∫ f(l, v) (n·l) dl of the oracle BRDF over the hemisphere, midpoint rule in (θ, φ)
/// (θ steps of π/2/`nt`, so a lobe of α = 0.09 spans ~30 steps).
pub fn albedo(p: &oracle::Params, nv: f64, g: Geometry, nt: usize) -> DVec3 {
    let v = DVec3::new((1.0 - nv * nv).sqrt(), 0.0, nv);
    let np = 2 * nt;
    let (dt, dp) = (
        std::f64::consts::FRAC_PI_2 / nt as f64,
        std::f64::consts::PI / np as f64,
    );
    let mut sum = DVec3::ZERO;
    for i in 0..nt {
        let t = (i as f64 + 0.5) * dt;
        let (st, ct) = t.sin_cos();
        // Symmetric in φ about the plane of v: integrate φ ∈ [0, π] and double.
        for j in 0..np {
            let ph = (j as f64 + 0.5) * dp;
            let l = DVec3::new(st * ph.cos(), st * ph.sin(), ct);
            sum += oracle::eval_cos_g(p, DVec3::Z, v, l, g, false) * st;
        }
    }
    sum * (2.0 * dt * dp)
}

#[test]
fn reflected_energy_is_at_most_one_for_every_ior_and_specular() {
    // White base (the worst case for the diffuse + specular sum) over the grid of EXT, three
    // roughnesses the quadrature resolves, metallic 0 and 0.5, three view angles.
    //
    // The extensions change F0 / f90 only, so what they are responsible for is the specular
    // lobe: with F ≤ 1 it reflects at most 1 (single-scattering GGX). The sum with the
    // Lambert term weighted by 1 − F(l·h) is the project's base model and is not bounded by
    // 1 at grazing views even without any extension (measured here: the plain F0 = 0.04
    // material's worst is printed; ~1.24 at n·v = 0.1, roughness 0.3), so it is reported,
    // not asserted.
    let mut worst: f64 = 0.0;
    let mut worst_sum: f64 = 0.0;
    let mut worst_plain: f64 = 0.0;
    for k in 0..EXT.len() {
        for &r in &[0.3f32, 0.6, 1.0] {
            for &metallic in &[0.0f32, 0.5] {
                let p = oracle_params(&ext_material(Vec3::ONE, metallic, r, k));
                let spec = oracle::Params {
                    diffuse: DVec3::ZERO,
                    ..p
                };
                let plain = oracle::Params::new(DVec3::ONE, metallic as f64, r as f64, 0.5);
                for &nv in &[0.1, 0.5, 1.0] {
                    for g in Geometry::ALL {
                        worst = worst.max(albedo(&spec, nv, g, 192).max_element());
                        worst_sum = worst_sum.max(albedo(&p, nv, g, 192).max_element());
                        if k == 0 {
                            worst_plain = worst_plain.max(albedo(&plain, nv, g, 192).max_element());
                        }
                    }
                }
            }
        }
    }
    eprintln!(
        "ior/specular furnace (white base): specular lobe worst {worst:.4}; lobe + Lambert \
         worst {worst_sum:.4} (the plain material without extensions: {worst_plain:.4})"
    );
    // 1 + the quadrature's error: 192×384 midpoint steps resolve α ≥ 0.09 lobes to ~1e-3.
    assert!(worst <= 1.001, "specular lobe reflects {worst} > 1");
    // And the image-light form (split sum, 1 − E diffuse weight) under a white furnace.
    let s = builtin("furnace", 16, 16);
    let ibl = Ibl::uncached(
        &s.environment,
        &IblSettings {
            multiscatter: true,
            ..IblSettings::default()
        },
    )
    .unwrap();
    let mut worst_ibl: f32 = 0.0;
    for m in all_ext_materials() {
        let mut m = m;
        m.base_color = Vec3::ONE;
        let p8 = BrdfParams8::splat(&BrdfParams::from_material(&m));
        for &nv in &[0.02f32, 0.3, 0.7, 1.0] {
            let (n, v) = (V3x8::splat(Vec3::Z), V3x8::splat(dir(nv, 0.0)));
            let o = ibl.shade8(&p8, n, v, brdf::shading_nv8(n.dot(v)));
            worst_ibl = worst_ibl.max(o.lane(0).max_element());
        }
    }
    eprintln!("ior/specular furnace (image light, multiscatter): worst {worst_ibl:.5}");
    // 1 − E weights the diffuse by exactly what the specular leaves: 1 up to f32 rounding and
    // the furnace environment's own rounding (tests/env.rs bounds Lambert at 1e-3).
    assert!(worst_ibl <= 1.001, "image light reflects {worst_ibl}");
}

/// The `lights` scene with `edit(material, index)` applied to every material, rasterized
/// and path traced (pixel centres, visibility off): interior pixels (all 8 neighbours on the
/// same triangle) agree within tests/agreement.rs's bound — the same closed form in f32 on
/// both sides — and the edit changed the image (the extension is not ignored).
pub fn assert_punctual_agreement(label: &str, edit: impl Fn(&mut Material, usize)) {
    let (w, h) = (160, 90);
    let mut s = builtin("lights", w, h);
    for (i, m) in s.materials.iter_mut().enumerate() {
        edit(m, i);
    }
    s.shadows = false;
    let (frame, _) = render::render(&s, w, h, None, RenderOptions::default());
    let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
    let set = ReferenceSettings {
        visibility: false,
        pixel_centres: true,
        ..ReferenceSettings::for_scene(&s, 1)
    };
    let reference = render_reference(&s, &env, &set, false).unwrap();
    let ids = frame.id_rows();
    let raster = frame.linear();
    let peak = reference
        .radiance
        .iter()
        .map(|c| c.max_element())
        .fold(0.0, f32::max);
    let (mut compared, mut worst) = (0, 0.0f32);
    let wu = w as usize;
    for y in 1..h as usize - 1 {
        for x in 1..wu - 1 {
            let id = ids[y * wu + x];
            if id == NO_TRIANGLE || !(0..9).all(|k| ids[(y + k / 3 - 1) * wu + x + k % 3 - 1] == id)
            {
                continue;
            }
            let (a, b) = (raster[y * wu + x], reference.radiance[y * wu + x]);
            worst = worst.max(((a - b).abs() / b.max(Vec3::splat(1e-3 * peak))).max_element());
            compared += 1;
        }
    }
    println!("{label} punctual agreement: {compared} pixels, worst relative error {worst:.2e}");
    assert!(compared > 5000);
    // tests/agreement.rs's bound: the same closed form in f32 on both sides.
    assert!(worst < 1e-3, "{label}: worst relative error {worst}");
    let (plain, _) = render::render(
        &builtin("lights", w, h),
        w,
        h,
        None,
        RenderOptions::default(),
    );
    let diff = plain
        .linear()
        .iter()
        .zip(&raster)
        .filter(|(a, b)| a != b)
        .count();
    assert!(diff > 5000, "{label}: only {diff} pixels changed");
}

#[test]
fn ior_and_specular_punctual_lights_agree_with_the_reference() {
    assert_punctual_agreement("ior/specular", |m, i| with_ext(m, i + 1));
}

#[test]
fn ior_and_specular_image_light_error_against_the_reference_is_bounded() {
    let m = image_light_error(ext_spheres(96, 54), "ext spheres");
    // Measured at this commit (the reference's seed is fixed): FLIP 0.2152, relMSE 0.1089
    // (the plain spheres under the same settings: 0.1724 / 0.1167, tests/sheen.rs; the
    // ior-0 and high-F0 rows are mirror-like, where the split sum errs most). Bounds =
    // measured + ~7% / ~20% for other CPUs' float differences.
    assert!(m.flip_mean < 0.23, "FLIP mean {}", m.flip_mean);
    assert!(m.relmse < 0.13, "relMSE {}", m.relmse);
}

/// The default image light (shadows off) of `s` against a 64-spp reference with visibility
/// off (the rasterizer's integral), printed with `label`.
fn image_light_error(mut s: Scene, label: &str) -> specula::internals::compare::Metrics {
    let (w, h) = (s.image.width, s.image.height);
    s.shadows = false;
    let ibl = Ibl::uncached(&s.environment, &IblSettings::for_geometry(s.geometry)).unwrap();
    let (frame, _) = render::render(
        &s,
        w,
        h,
        Some(&ibl as &dyn ImageLight),
        RenderOptions::default(),
    );
    let set = ReferenceSettings {
        visibility: false,
        ..ReferenceSettings::for_scene(&s, 64)
    };
    let reference = render_reference(&s, ibl.env_map(), &set, false).unwrap();
    let (m, _) =
        specula::internals::compare::compare(&reference.radiance, &frame.linear(), w, h).unwrap();
    println!(
        "{label}, default IBL vs 64 spp reference (visibility off): {}",
        m.report()
    );
    m
}

#[test]
fn toml_reads_ior_and_specular_and_refuses_bad_values() {
    let dir = common::temp_dir("materials-toml");
    let scene = material_toml;
    let p = dir.join("ok.toml");
    std::fs::write(&p, scene("ior = 1.33\nspecular = 0.5\nspecular_color = [1, 0.5, 0.25]\nclearcoat = 0.75\nclearcoat_roughness = 0.2")).unwrap();
    let s = specula::internals::scene::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    let m = &s.materials[0];
    assert_eq!(
        (m.ior, m.specular, m.specular_color),
        (Some(1.33), 0.5, Vec3::new(1.0, 0.5, 0.25))
    );
    assert_eq!((m.clearcoat, m.clearcoat_roughness), (0.75, 0.2));
    let p = dir.join("plain.toml");
    std::fs::write(&p, scene("")).unwrap();
    let s = specula::internals::scene::load(p.to_str().unwrap()).unwrap();
    assert!(!brdf::has_specular_ext(&s.materials[0]));
    assert_toml_refuses(
        &dir,
        &[
            ("ior = 0.5", "ior = 0.5 must be 0 or a finite number >= 1"),
            ("specular = 1.5", "specular must be in [0, 1]"),
            ("specular_color = [1, -1, 0]", "must not be negative"),
            ("specular = nan", "must be finite"),
            (
                "clearcoat = 1.5",
                "clearcoat and clearcoat_roughness must be in [0, 1]",
            ),
            ("clearcoat_roughness = -0.1", "must not be negative"),
        ],
    );
}

/// A TOML scene of one sphere whose one material `m` has the lines `extra`.
pub fn material_toml(extra: &str) -> String {
    format!(
        "[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n\n[[material]]\nname = \"m\"\n{extra}\n\n[[mesh]]\nsphere = {{ radius = 1.0 }}\nmaterial = \"m\"\n"
    )
}

/// Each (material line, needle): [`material_toml`] with that line, written to
/// `dir`/bad.toml, is refused in one line that names the file and contains the needle.
pub fn assert_toml_refuses(dir: &std::path::Path, cases: &[(&str, &str)]) {
    for (bad, needle) in cases {
        let p = dir.join("bad.toml");
        std::fs::write(&p, material_toml(bad)).unwrap();
        let e = specula::internals::scene::load(p.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.contains("bad.toml") && !e.contains('\n'),
            "{bad}: {e}"
        );
    }
}

/// Each (material extensions, needle): the generated glTF with those extensions, written
/// to `dir`/bad.gltf, is refused in one line that names the file and contains the needle.
pub fn assert_gltf_refuses(dir: &std::path::Path, cases: Vec<(serde_json::Value, &str)>) {
    use crate::gltf_gen::{GenOptions, build, with_material_extensions, write_gltf_parts};
    use specula::internals::scene::gltf;
    use specula::internals::texture::TextureSet;
    for (ext, needle) in cases {
        let mut g = build(&GenOptions::default());
        with_material_extensions(&mut g, ext);
        let path = write_gltf_parts(dir, "bad", &g, false);
        let e = gltf::import(&path, &mut TextureSet::new(), 0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.contains("bad.gltf") && !e.contains('\n'),
            "{e}"
        );
    }
}

#[test]
fn gltf_reads_ior_and_specular_without_the_ignored_warning() {
    use crate::gltf_gen::{GenOptions, build, with_material_extensions, write_gltf_parts};
    use serde_json::json;
    use specula::internals::scene::gltf;
    use specula::internals::texture::TextureSet;
    let dir = common::temp_dir("materials-gltf");
    let mut g = build(&GenOptions::default());
    with_material_extensions(
        &mut g,
        json!({
            "KHR_materials_ior": {"ior": 1.33},
            "KHR_materials_specular": {
                "specularFactor": 0.5,
                "specularColorFactor": [1.0, 0.5, 0.25],
                "specularTexture": {"index": 0}
            }
        }),
    );
    let path = write_gltf_parts(&dir, "ext", &g, false);
    let imp = gltf::import(&path, &mut TextureSet::new(), 0).unwrap_or_else(|e| panic!("{e}"));
    let m = &imp.materials[0];
    assert_eq!(
        (m.ior, m.specular, m.specular_color),
        (Some(1.33), 0.5, Vec3::new(1.0, 0.5, 0.25))
    );
    let w = imp.warnings.join("\n");
    assert!(
        !w.contains("KHR_materials_ior") && !w.contains("is not supported"),
        "{w}"
    );
    // The texture is read (tests/ext_textures.rs renders it): no "ignored" warning.
    assert!(!w.contains("ignored"), "{w}");
    // Texture 0 is an RGB PNG: specularTexture reads its alpha, which is 1 without an alpha
    // channel (the glTF rule), so the slot stays empty.
    assert!(m.textures.specular.is_none());
    // An extension without values takes the defaults: ior 1.5, specular 1, colour 1.
    let mut g = build(&GenOptions::default());
    with_material_extensions(
        &mut g,
        json!({"KHR_materials_ior": {}, "KHR_materials_specular": {}}),
    );
    let path = write_gltf_parts(&dir, "defaults", &g, false);
    let imp = gltf::import(&path, &mut TextureSet::new(), 0).unwrap();
    let m = &imp.materials[0];
    assert_eq!(
        (m.ior, m.specular, m.specular_color),
        (Some(1.5), 1.0, Vec3::ONE)
    );
    assert_gltf_refuses(
        &dir,
        vec![
            (
                json!({"KHR_materials_ior": {"ior": 0.5}}),
                "KHR_materials_ior.ior = 0.5 must be 0 or at least 1",
            ),
            (
                json!({"KHR_materials_specular": {"specularFactor": 2.0}}),
                "specularFactor = 2 must be in [0, 1]",
            ),
            (
                json!({"KHR_materials_specular": {"specularColorFactor": [1, -1, 0]}}),
                "specularColorFactor must be three finite numbers >= 0",
            ),
            (
                json!({"KHR_materials_ior": {"ior": "x"}}),
                "KHR_materials_ior.ior must be a finite number",
            ),
        ],
    );
}

// ---------------------------------------------------------------------------------------
// KHR_materials_clearcoat

/// (clearcoat, clearcoat roughness) of the coated test materials.
pub const COAT: [(f32, f32); 4] = [(1.0, 0.0), (1.0, 0.3), (0.5, 0.1), (1.0, 0.8)];

pub fn with_coat(m: &mut Material, k: usize) {
    let (c, r) = COAT[k % COAT.len()];
    m.clearcoat = c;
    m.clearcoat_roughness = r;
}

/// The built-in `spheres` with every other column coated (COAT cycling down the rows).
pub fn coat_spheres(w: u32, h: u32) -> Scene {
    let mut s = builtin("spheres", w, h);
    for (i, m) in s.materials.iter_mut().enumerate() {
        if i % 2 == 1 {
            with_coat(m, i / 7);
        }
    }
    s
}

#[test]
fn clearcoat_scalar_and_every_lane_match_the_oracle() {
    let mut worst: f64 = 0.0;
    for &(cc, cr) in &COAT {
        for &(base, metallic, r) in &[
            (Vec3::new(0.9, 0.2, 0.1), 0.0, 0.5),
            (Vec3::new(1.0, 0.8, 0.3), 1.0, 0.2),
        ] {
            let m = Material {
                base_color: base,
                metallic,
                roughness: r,
                ..Material::default()
            };
            let p = BrdfParams::from_material(&m);
            let cp = BrdfParams::coat(cr);
            let op = oracle::Params::new(base.as_dvec3(), metallic as f64, r as f64, 0.5);
            for g in Geometry::ALL {
                for &nv in &[0.02f32, 0.3, 0.8, 1.0] {
                    let v = dir(nv, 0.0);
                    let n8 = V3x8::splat(Vec3::Z);
                    let v8 = V3x8::splat(v);
                    let p8 = BrdfParams8::splat(&p);
                    let c8 = BrdfParams8::splat(&cp);
                    let s8 = Surface8::new(n8, v8, &p8, g);
                    let cs8 = Surface8::new(n8, v8, &c8, g);
                    let w8 = F8::splat(cc) * brdf::coat_fresnel8(cs8.nv);
                    let w = cc * brdf::coat_fresnel(nv);
                    assert_eq!(w8.to_array()[0], w, "coat_fresnel8 is coat_fresnel's bits");
                    let ls: [Vec3; 8] = std::array::from_fn(|i| {
                        dir(
                            [0.05, 0.2, 0.5, 0.7, 0.9, 0.97, 0.999, 1.0][i],
                            i as f32 * 0.8,
                        )
                    });
                    let l8 = V3x8::from_lanes(ls);
                    let f8 = brdf::eval_cos8(&p8, &s8, l8) * (F8::ONE - w8)
                        + brdf::eval_cos8(&c8, &cs8, l8) * w8;
                    for (i, &l) in ls.iter().enumerate() {
                        let want = oracle::eval_cos_coated(
                            &op,
                            cc as f64,
                            cr as f64,
                            DVec3::Z,
                            DVec3::Z,
                            v.as_dvec3(),
                            l.as_dvec3(),
                            g,
                            false,
                        );
                        let sc = brdf::eval_cos(&p, Vec3::Z, v, l, g, KMode::Punctual) * (1.0 - w)
                            + brdf::eval_cos(&cp, Vec3::Z, v, l, g, KMode::Punctual) * w;
                        for c in 0..3 {
                            let got = f8.lane(i)[c];
                            assert!(got.is_finite() && got >= 0.0);
                            worst = worst
                                .max(rel(got as f64, want[c]))
                                .max(rel(sc[c] as f64, want[c]));
                        }
                    }
                }
            }
        }
    }
    eprintln!("clearcoat vs oracle: worst relative error {worst:.2e}");
    // As the base BRDF (tests/brdf.rs: 5e-6); a wrong weight (v·h for n·v, or 1 − F0 on the
    // layer) is off by percents.
    assert!(worst < 5e-6, "worst relative error {worst}");
}

#[test]
fn clearcoat_reflected_energy_is_at_most_one() {
    // The layering adds no energy: the coated albedo is (1 − w)·A_base + w·A_coat, so at
    // most max(A_base, A_coat), and the coat's lobe (F = 1) reflects at most 1. (A_base
    // itself can exceed 1 at grazing views: the base model, see
    // reflected_energy_is_at_most_one_for_every_ior_and_specular.)
    let mut worst_excess: f64 = f64::NEG_INFINITY;
    let mut worst_coat: f64 = 0.0;
    for &(cc, cr) in &[(1.0f64, 0.3f64), (1.0, 0.6), (0.5, 0.3), (1.0, 1.0)] {
        for k in [0usize, 1, 7] {
            for &metallic in &[0.0f32, 1.0] {
                let p = oracle_params(&ext_material(Vec3::ONE, metallic, 0.5, k));
                for &nv in &[0.1f64, 0.5, 1.0] {
                    for g in Geometry::ALL {
                        let v = DVec3::new((1.0 - nv * nv).sqrt(), 0.0, nv);
                        let f = |l: DVec3| {
                            oracle::eval_cos_coated(&p, cc, cr, DVec3::Z, DVec3::Z, v, l, g, false)
                        };
                        let base = |l: DVec3| {
                            oracle::eval_cos_coated(&p, 0.0, cr, DVec3::Z, DVec3::Z, v, l, g, false)
                        };
                        let cp = oracle::Params {
                            f0: DVec3::ONE,
                            f90: 1.0,
                            diffuse: DVec3::ZERO,
                            roughness: cr.max(brdf::MIN_ROUGHNESS as f64),
                        };
                        let coat = |l: DVec3| oracle::eval_cos_g(&cp, DVec3::Z, v, l, g, false);
                        let a = albedo_of(&f, 192).max_element();
                        let (ab, ac) = (
                            albedo_of(&base, 192).max_element(),
                            albedo_of(&coat, 192).max_element(),
                        );
                        worst_coat = worst_coat.max(ac);
                        worst_excess = worst_excess.max(a - ab.max(ac));
                    }
                }
            }
        }
    }
    eprintln!(
        "clearcoat furnace (white base): coated − max(base, coat lobe) worst {worst_excess:.2e}; \
         coat lobe worst {worst_coat:.4}"
    );
    // Quadrature rounding only (the identity is exact); 1 + the quadrature's 1e-3 for the lobe.
    assert!(worst_excess <= 1e-6, "the coat adds energy: {worst_excess}");
    assert!(worst_coat <= 1.001, "coat lobe reflects {worst_coat} > 1");
}

/// [`albedo`] of any f(l)·(n·l) with v in the xz plane (also tests/sheen.rs).
pub(crate) fn albedo_of(f: &dyn Fn(DVec3) -> DVec3, nt: usize) -> DVec3 {
    let np = 2 * nt;
    let (dt, dp) = (
        std::f64::consts::FRAC_PI_2 / nt as f64,
        std::f64::consts::PI / np as f64,
    );
    let mut sum = DVec3::ZERO;
    for i in 0..nt {
        let t = (i as f64 + 0.5) * dt;
        let (st, ct) = t.sin_cos();
        for j in 0..np {
            let ph = (j as f64 + 0.5) * dp;
            sum += f(DVec3::new(st * ph.cos(), st * ph.sin(), ct)) * st;
        }
    }
    sum * (2.0 * dt * dp)
}

#[test]
fn clearcoat_punctual_lights_agree_with_the_reference() {
    assert_punctual_agreement("clearcoat", with_coat);
}

#[test]
fn clearcoat_image_light_error_against_the_reference_is_bounded() {
    let m = image_light_error(coat_spheres(96, 54), "coated spheres");
    // Measured at this commit: FLIP 0.1690, relMSE 0.1252 (plain spheres 0.1724 / 0.1167).
    // Bounds = measured + ~7% / ~12%.
    assert!(m.flip_mean < 0.18, "FLIP mean {}", m.flip_mean);
    assert!(m.relmse < 0.14, "relMSE {}", m.relmse);
}

#[test]
fn gltf_clearcoat_column_differs_from_the_plain_one() {
    use crate::gltf_gen::{GenOptions, build, with_extended_column, write_gltf_parts};
    use serde_json::json;
    let dir = common::temp_dir("materials-clearcoat");
    let mut g = build(&GenOptions::default());
    // A plain, smooth-ish dielectric so the coat shows: no textures on the material.
    let mat = &mut g.json["materials"][0];
    mat["pbrMetallicRoughness"] = json!({"baseColorFactor": [0.6, 0.1, 0.05, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7});
    for k in ["normalTexture", "occlusionTexture", "emissiveTexture"] {
        mat.as_object_mut().unwrap().remove(k);
    }
    mat["emissiveFactor"] = json!([0.0, 0.0, 0.0]);
    with_extended_column(
        &mut g,
        json!({"KHR_materials_clearcoat": {"clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.05}}),
        [0.0, 0.0, -5.0],
    );
    let path = write_gltf_parts(&dir, "coat", &g, false);
    let (w, h) = (128, 64);
    let mut s =
        specula::internals::scene::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.materials.len(), 2);
    assert_eq!(
        (s.materials[1].clearcoat, s.materials[1].clearcoat_roughness),
        (1.0, 0.05)
    );
    assert_eq!(s.materials[0].clearcoat, 0.0);
    s.image.width = w;
    s.image.height = h;
    // Both quads face +X (node 0 turns +Z to +X), centred at (1, 2, 2) and (1, 2, −3).
    s.camera = specula::internals::scene::Camera {
        eye: Vec3::new(12.0, 2.0, -0.5),
        target: Vec3::new(1.0, 2.0, -0.5),
        up: Vec3::Y,
        fov_y: 30.0,
        near: 0.1,
    };
    let settings = IblSettings {
        face_size: 32,
        specular_mips: 5,
        prefilter_samples: 32,
        lut_size: 32,
        ..IblSettings::default()
    };
    let ibl = Ibl::uncached(&s.environment, &settings).unwrap();
    let (frame, _) = render::render(
        &s,
        w,
        h,
        Some(&ibl as &dyn ImageLight),
        RenderOptions::default(),
    );
    let ids = frame.id_rows();
    let lin = frame.linear();
    let tris0 = s.meshes[0].indices.len() as u32;
    let mean = |mesh1: bool| {
        let px: Vec<Vec3> = ids
            .iter()
            .zip(&lin)
            .filter(|(i, _)| **i != NO_TRIANGLE && (**i >= tris0) == mesh1)
            .map(|(_, c)| *c)
            .collect();
        assert!(px.len() > 50, "column {mesh1} covers {} pixels", px.len());
        px.iter().copied().sum::<Vec3>() / px.len() as f32
    };
    let (plain, coated) = (mean(false), mean(true));
    eprintln!("clearcoat columns: plain {plain}, coated {coated}");
    assert!(
        (coated - plain).abs().max_element() > 0.02 * plain.max_element(),
        "plain {plain} coated {coated}"
    );
}
