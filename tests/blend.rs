//! Alpha blending (`alphaMode: BLEND`, TOML `alpha` without `alpha_cutoff`): the
//! rasterizer's per-tile fragment lists composited back to front, against closed forms,
//! against itself (skips, threads, alpha 1 = opaque), and against the path tracer.

use crate::common::temp_dir;
use glam::{Mat4, Vec3};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::primitives::plane;
use specula::internals::scene::*;

/// A plane of `size` facing +Z at (x, y, z).
pub fn wall(size: f32, at: Vec3, material: u32) -> Mesh {
    let mut m = plane(size, size);
    m.transform = Mat4::from_translation(at) * Mat4::from_rotation_x(std::f32::consts::FRAC_PI_2);
    m.material = material;
    m
}

fn mat(name: &str, base: Vec3, emissive: Vec3, alpha: f32, blend: bool) -> Material {
    Material {
        name: name.into(),
        base_color: base,
        emissive,
        alpha,
        blend,
        ..Default::default()
    }
}

/// An opaque back wall at z = −1 and two overlapping blended squares in front of it (z = 0
/// and z = 0.5), seen from z = 4; the squares' corners stick out past the wall's top corners
/// so some pixels show a square over the background only. `emissive_only`: black base
/// colours, no reflectance, no lights, black environment: every surface shades to its
/// emission exactly.
pub fn layered(w: u32, h: u32, emissive_only: bool) -> Scene {
    let (e, b) = if emissive_only {
        (1.0, 0.0)
    } else {
        (0.0, 1.0)
    };
    let mut materials = vec![
        mat(
            "wall",
            Vec3::splat(0.6) * b,
            Vec3::new(0.2, 0.3, 0.1) * e,
            1.0,
            false,
        ),
        mat(
            "red",
            Vec3::new(0.9, 0.2, 0.1) * b,
            Vec3::new(2.0, 0.5, 0.0) * e,
            0.5,
            true,
        ),
        mat(
            "blue",
            Vec3::new(0.1, 0.3, 0.9) * b,
            Vec3::new(0.0, 0.25, 1.5) * e,
            0.4,
            true,
        ),
    ];
    if emissive_only {
        for m in &mut materials {
            m.reflectance = 0.0;
        }
    }
    let meshes = vec![
        wall(2.4, Vec3::new(0.0, -0.3, -1.0), 0),
        wall(1.4, Vec3::new(-0.45, 0.45, 0.0), 1),
        wall(1.2, Vec3::new(0.45, 0.35, 0.5), 2),
    ];
    let lights = if emissive_only {
        Vec::new()
    } else {
        vec![Light::new(
            LightKind::Point {
                position: Vec3::new(1.0, 2.0, 3.0),
                range: 0.0,
            },
            Vec3::splat(12.0),
        )]
    };
    Scene {
        name: "layers".into(),
        base_dir: ".".into(),
        camera: Camera {
            eye: Vec3::new(0.0, 0.0, 4.0),
            target: Vec3::ZERO,
            up: Vec3::Y,
            fov_y: 40.0,
            near: 0.05,
        },
        image: ImageSettings {
            width: w,
            height: h,
            exposure: 0.0,
            tonemap: Tonemap::None,
            msaa: 1,
        },
        environment: Environment {
            source: EnvSource::Color(Vec3::splat(if emissive_only { 0.0 } else { 0.3 })),
            intensity: 1.0,
            rotation_y: 0.0,
            background: true,
            lighting: true,
        },
        materials,
        meshes,
        lights,
        geometry: Default::default(),
        ibl_direction: Default::default(),
        shadows: false,
        occlusion: false,
        quality: Default::default(),
        background: Default::default(),
        textures: Default::default(),
        warnings: Vec::new(),
    }
}

fn bits(s: &Scene, opts: RenderOptions) -> Vec<u32> {
    let (w, h) = (s.image.width, s.image.height);
    let (f, _) = render::render(s, w, h, None, opts);
    f.linear()
        .iter()
        .flat_map(|c| c.to_array().map(f32::to_bits))
        .collect()
}

/// Where the camera ray through pixel (x, y) crosses the plane z = `z`.
fn hit(s: &Scene, x: u32, y: u32, z: f32) -> Vec3 {
    let (w, h) = (s.image.width as f32, s.image.height as f32);
    let d = s.camera.ray_dir(
        w / h,
        2.0 * (x as f32 + 0.5) / w - 1.0,
        1.0 - 2.0 * (y as f32 + 0.5) / h,
    );
    s.camera.eye + d * ((z - s.camera.eye.z) / d.z)
}

fn inside(p: Vec3, centre: Vec3, size: f32, margin: f32) -> Option<bool> {
    let (dx, dy) = ((p.x - centre.x).abs(), (p.y - centre.y).abs());
    let h = size * 0.5;
    if dx < h - margin && dy < h - margin {
        Some(true)
    } else if dx > h + margin || dy > h + margin {
        Some(false)
    } else {
        None
    }
}

#[test]
fn blended_layers_composite_back_to_front_with_over() {
    let (w, h) = (96, 72);
    let s = layered(w, h, true);
    let (f, st) = render::render(&s, w, h, None, RenderOptions::default());
    let em: Vec<Vec3> = s.materials.iter().map(|m| m.emissive).collect();
    let (ar, ab) = (0.5, 0.4);
    let mut seen = [0u32; 8];
    for y in 0..h {
        for x in 0..w {
            let margin = 0.03;
            let (Some(wall), Some(red), Some(blue)) = (
                inside(hit(&s, x, y, -1.0), Vec3::new(0.0, -0.3, -1.0), 2.4, margin),
                inside(hit(&s, x, y, 0.0), Vec3::new(-0.45, 0.45, 0.0), 1.4, margin),
                inside(hit(&s, x, y, 0.5), Vec3::new(0.45, 0.35, 0.5), 1.2, margin),
            ) else {
                continue;
            };
            let mut c = if wall { em[0] } else { Vec3::ZERO };
            if red {
                c = em[1] * ar + c * (1.0 - ar);
            }
            if blue {
                c = em[2] * ab + c * (1.0 - ab);
            }
            seen[wall as usize + 2 * red as usize + 4 * blue as usize] += 1;
            let got = f.pixel(x, y);
            assert!(
                (got - c).abs().max_element() < 1e-5,
                "pixel ({x}, {y}) wall {wall} red {red} blue {blue}: {got} vs {c}"
            );
            // The frame's id is the opaque surface's (none over the background).
            assert_eq!(f.id(x, y) != NO_TRIANGLE, wall, "({x}, {y})");
        }
    }
    // Every combination of layers occurs (and was checked).
    for (k, n) in seen.iter().enumerate() {
        assert!(*n > 10, "combination {k}: {n} pixels");
    }
    assert!(st.blend_fragments > 0);
    // The order of the meshes in the scene does not matter: sorted per pixel by depth.
    let mut r = s.clone();
    r.meshes.swap(1, 2);
    r.meshes.swap(0, 1);
    let (g, _) = render::render(&r, w, h, None, RenderOptions::default());
    for (a, b) in f.linear().iter().zip(g.linear()) {
        assert!((*a - b).abs().max_element() < 1e-6, "{a} vs {b}");
    }
}

#[test]
fn alpha_one_blending_equals_the_opaque_image_bit_for_bit() {
    // At alpha 1 "over" keeps the surface's own shading exactly (1·S + 0·C), so the image
    // must be the opaque one: the blended pass sees the same pixels with the same shader.
    let (w, h) = (96, 72);
    let mut s = layered(w, h, false);
    for m in &mut s.materials {
        m.alpha = 1.0;
    }
    let blended = bits(&s, RenderOptions::default());
    for m in &mut s.materials {
        m.blend = false;
    }
    assert!(!s.has_blend());
    let opaque = bits(&s, RenderOptions::default());
    assert_eq!(blended, opaque);
}

#[test]
fn blending_is_the_same_with_skips_off_and_on_one_or_two_threads() {
    let (w, h) = (160, 120);
    let mut s = layered(w, h, false);
    s.shadows = true;
    let on = bits(&s, RenderOptions::ALL_SKIPS);
    let off = bits(&s, RenderOptions::NO_SKIPS);
    assert!(on == off, "skips change blended pixels");
    for n in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap();
        let t = pool.install(|| bits(&s, RenderOptions::ALL_SKIPS));
        assert!(t == on, "{n} threads");
    }
    // Supersampled too (the blend coverage is filtered with the colour).
    let (_, st) = render::render(
        &s,
        w,
        h,
        None,
        RenderOptions {
            ssaa: 2,
            ..Default::default()
        },
    );
    assert_eq!(st.blend_coverage.0.len(), (w * h) as usize);
}

#[test]
fn a_scene_without_blended_materials_never_enters_the_blend_pass() {
    let s = crate::common::builtin("textured", 96, 54);
    assert!(!s.has_blend());
    let (_, st) = render::render(&s, 96, 54, None, RenderOptions::default());
    assert_eq!(st.blend_fragments, 0);
    assert!(st.blend_coverage.0.is_empty());
}

#[test]
fn msaa_with_blended_materials_is_refused_in_one_line() {
    let s = layered(32, 24, false);
    let e = render::check_blend(&s, 4).unwrap_err();
    assert!(e.contains("msaa = 4") && e.contains("alpha-blended") && !e.contains('\n'));
    assert!(render::check_blend(&s, 1).is_ok());
    let mut o = s.clone();
    for m in &mut o.materials {
        m.blend = false;
    }
    assert!(render::check_blend(&o, 8).is_ok());
}

#[test]
fn toml_alpha_without_cutoff_blends_and_gltf_blend_loads_without_warning() {
    let dir = temp_dir("blend_toml");
    let p = dir.join("s.toml");
    std::fs::write(
        &p,
        r#"
[camera]
eye = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
[[material]]
name = "glass"
alpha = 0.3
[[material]]
name = "cut"
alpha = 0.3
alpha_cutoff = 0.5
[[material]]
name = "plain"
[[mesh]]
sphere = { radius = 1.0, segments = 16, rings = 8 }
material = "glass"
"#,
    )
    .unwrap();
    let s = specula::internals::scene::load(p.to_str().unwrap()).expect("loads");
    let by = |n: &str| s.materials.iter().find(|m| m.name == n).unwrap().clone();
    assert!(by("glass").is_blended() && by("glass").alpha == 0.3);
    assert!(!by("cut").is_blended());
    assert!(!by("plain").is_blended());

    // glTF: the generator's quad with alphaMode BLEND.
    let mut g = crate::gltf_gen::build(&crate::gltf_gen::GenOptions::default());
    g.json["materials"][0]["alphaMode"] = serde_json::json!("BLEND");
    g.json["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] =
        serde_json::json!([1.0, 0.5, 0.25, 0.35]);
    let path = crate::gltf_gen::write_gltf_parts(&dir, "blend", &g, false);
    let s = specula::internals::scene::load(path.to_str().unwrap()).expect("loads");
    assert!(s.materials[0].is_blended() && (s.materials[0].alpha - 0.35).abs() < 1e-6);
    assert!(
        !s.warnings.iter().any(|w| w.contains("BLEND")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn blended_layers_agree_with_the_path_tracer() {
    use specula::internals::env::ibl::{Ibl, IblSettings};
    use specula::internals::pathtrace::{ReferenceSettings, render_reference};
    use specula::internals::shade::ImageLight;
    let (w, h) = (128, 96);
    let s = layered(w, h, false);
    let ibl = Ibl::uncached(&s.environment, &IblSettings::for_geometry(s.geometry)).unwrap();
    let (frame, _) = render::render(
        &s,
        w,
        h,
        Some(&ibl as &dyn ImageLight),
        RenderOptions::default(),
    );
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
    let m = cmp(&r1.radiance, &frame.linear());
    let noise = cmp(&r1.radiance, &r2.radiance);
    println!(
        "blended layers, raster vs 64 spp reference: {}\n  reference vs reference (seed 2): {}",
        m.report(),
        noise.report()
    );
    // With the blend pass off (every material opaque) the same comparison fails by far:
    // the test can tell blending from no blending.
    let mut o = s.clone();
    for m in &mut o.materials {
        m.blend = false;
    }
    let (opaque, _) = render::render(
        &o,
        w,
        h,
        Some(&ibl as &dyn ImageLight),
        RenderOptions::default(),
    );
    let mo = cmp(&r1.radiance, &opaque.linear());
    println!("  opaque raster vs the same reference: {}", mo.report());
    // Measured 2026-12-18 (this test, 128×96, 64 spp, seeds 1 and 2): raster vs reference
    // FLIP mean 0.0149, reference vs reference 0.0083 (the noise floor), opaque raster vs
    // reference 0.1712. 0.025 is 1.7× the measured value and well under the opaque one.
    assert!(m.flip_mean < 0.025, "FLIP mean {}", m.flip_mean);
    assert!(
        mo.flip_mean > 2.0 * m.flip_mean,
        "opaque {} vs blended {}",
        mo.flip_mean,
        m.flip_mean
    );
}

/// The pixels of [`layered`] classified by which surfaces the camera ray crosses (wall,
/// red, blue), leaving out those within a margin of an edge.
fn classified(s: &Scene) -> Vec<(u32, u32, bool, bool, bool)> {
    let (w, h) = (s.image.width, s.image.height);
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let margin = 0.03;
            if let (Some(wall), Some(red), Some(blue)) = (
                inside(hit(s, x, y, -1.0), Vec3::new(0.0, -0.3, -1.0), 2.4, margin),
                inside(hit(s, x, y, 0.0), Vec3::new(-0.45, 0.45, 0.0), 1.4, margin),
                inside(hit(s, x, y, 0.5), Vec3::new(0.45, 0.35, 0.5), 1.2, margin),
            ) {
                out.push((x, y, wall, red, blue));
            }
        }
    }
    out
}

#[test]
fn transparent_and_colour_backgrounds_take_the_blended_coverage() {
    use specula::internals::matte;
    use specula::internals::output::Background;
    use specula::internals::{resolve, tonemap};
    let (w, h) = (96, 72);
    let mut s = layered(w, h, true);
    s.background = Background::Transparent;
    let (f, st) = render::render(&s, w, h, None, RenderOptions::default());
    let cov = &st.blend_coverage;
    assert_eq!(cov.0.len(), (w * h) as usize);
    let op = Tonemap::None;
    let (mut rgba, ch) = resolve::resolve_background(&f, 0.0, op, Background::Transparent);
    assert_eq!(ch, 4);
    matte::apply(&mut rgba, ch, &f, cov, Background::Transparent, 0.0, op);
    let bg = [10u8, 200, 60];
    let (mut rgb, ch3) = resolve::resolve_background(&f, 0.0, op, Background::Colour(bg));
    matte::apply(&mut rgb, ch3, &f, cov, Background::Colour(bg), 0.0, op);
    let alpha = matte::alpha(&f, cov);
    let mut lin = resolve::linear_background(&f, Background::Colour(bg));
    matte::apply_linear(&mut lin, &f, cov, Background::Colour(bg));
    let bg_lin = Background::Colour(bg).linear().unwrap();
    let em: Vec<Vec3> = s.materials.iter().map(|m| m.emissive).collect();
    let (ar, ab) = (0.5f32, 0.4f32);
    let mut checked = [0u32; 3];
    for (x, y, wall, red, blue) in classified(&s) {
        let i = (y * w + x) as usize;
        // Coverage 1 − Π(1 − α) and premultiplied radiance of the layers over nothing.
        let (mut c, mut t) = (Vec3::ZERO, 1.0f32);
        if red {
            (c, t) = (em[1] * ar + c * (1.0 - ar), t * (1.0 - ar));
        }
        if blue {
            (c, t) = (em[2] * ab + c * (1.0 - ab), t * (1.0 - ab));
        }
        let a = if wall { 1.0 } else { 1.0 - t };
        assert!(
            (alpha[i] - a).abs() < 1e-6,
            "({x}, {y}): alpha {} vs {a}",
            alpha[i]
        );
        if wall {
            assert_eq!(rgba[i * 4 + 3], 255);
            continue;
        }
        assert_eq!(rgba[i * 4 + 3], (a * 255.0).round() as u8, "({x}, {y})");
        checked[red as usize + blue as usize] += 1;
        if a == 0.0 {
            assert_eq!(
                &rgb[i * 3..i * 3 + 3],
                &bg,
                "({x}, {y}): exactly the colour"
            );
            assert_eq!(lin[i], bg_lin);
            continue;
        }
        // Straight colour: the layers' radiance ÷ coverage, encoded.
        let straight = tonemap::encode_pixel(c / a, 1.0, op);
        assert_eq!(&rgba[i * 4..i * 4 + 3], &straight, "({x}, {y})");
        // Over a colour: the transparent pixel composited over it in display space.
        for j in 0..3 {
            let want = a * straight[j] as f32 + (1.0 - a) * bg[j] as f32;
            assert!(
                (rgb[i * 3 + j] as f32 - want).abs() <= 0.5 + 1e-3,
                "({x}, {y})"
            );
        }
        // Linear: radiance + (1 − coverage) × the colour.
        assert!((lin[i] - (c + bg_lin * (1.0 - a))).abs().max_element() < 1e-5);
    }
    // Background alone, one layer, two layers: each seen.
    assert!(checked.iter().all(|&n| n > 10), "{checked:?}");
    // With the environment behind, nothing is changed.
    let before = rgb.clone();
    matte::apply(&mut rgb, ch3, &f, cov, Background::Env, 0.0, op);
    assert_eq!(rgb, before);
}

#[test]
fn a_blended_mesh_out_of_view_leaves_the_image_bit_identical() {
    // The blend pass runs (a blended material is drawn) but covers no pixel: every pixel
    // must be what the frame without blending gives, bit for bit (the opaque pass and the
    // shader are the same code with blending on or off).
    let (w, h) = (96, 72);
    let mut s = layered(w, h, false);
    for m in &mut s.materials[1..] {
        m.blend = false;
        m.alpha = 1.0;
    }
    let plain = bits(&s, RenderOptions::default());
    s.materials
        .push(mat("far", Vec3::ONE, Vec3::ZERO, 0.5, true));
    s.meshes.push(wall(0.5, Vec3::new(0.0, 0.0, 8.0), 3)); // behind the camera
    assert!(s.has_blend());
    let (f, st) = render::render(&s, w, h, None, RenderOptions::default());
    assert_eq!(st.blend_fragments, 0);
    let with: Vec<u32> = f
        .linear()
        .iter()
        .flat_map(|c| c.to_array().map(f32::to_bits))
        .collect();
    assert!(with == plain, "an unseen blended mesh changed pixels");
}
