//! The material extensions' textures (glTF `KHR_materials_clearcoat`, `_sheen`,
//! `_specular`, `_transmission`, `_volume`): a constant texture that scales a factor by v
//! renders as the factor × v does, in the rasterizer and in the path tracer; the textured
//! rasterizer agrees with the path tracer (tests/agreement.rs's bound); the coat's own
//! normal map changes the coat only; bad texture references are refused in one line.

use crate::gltf_gen::{
    GenOptions, add_texture, build, png_rgba, with_material_extensions, write_gltf_parts,
};
use glam::{Vec2, Vec3, Vec4};
use serde_json::{Value, json};
use specula::internals::pathtrace::{ReferenceSettings, render_reference};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::{Camera, Light, LightKind, Material, Mesh, NO_TRIANGLE, Scene};
use specula::internals::texture::srgb_to_linear;

/// Worst difference (relative to the peak) between a sheen roughness texture of value v and
/// the factor × v: the interpolation between the table's roughness rows. Measured 1.10e-4
/// (raster and path tracer alike, roughness 0.9 × 128/255); bound 2.5e-4.
const SHEEN_ROUGH_TEX_DIFF: f32 = 2.5e-4;

const W: u32 = 96;
const H: u32 = 96;

/// The generated quad (facing +X, centred at (1, 2, 2)) with a plain dielectric material
/// (base colour factor only; the constant metallic-roughness and flat normal maps stay, so
/// the textured shaders run), `ext` as its extensions after `textures` (RGBA texels, each a
/// 2×2 constant texture, indices 5, 6, … in order) were added; behind it an emissive wall
/// (what transmission shows), two point lights, no image light, no shadows.
fn scene(name: &str, ext: Value, textures: &[[u8; 4]]) -> Scene {
    let pngs: Vec<Vec<u8>> = textures
        .iter()
        .map(|&t| png_rgba(2, 2, move |_, _| t))
        .collect();
    scene_png(name, ext, &pngs)
}

/// [`scene`] with any PNGs as the textures 5, 6, …
pub(crate) fn scene_png(name: &str, ext: Value, pngs: &[Vec<u8>]) -> Scene {
    let dir = crate::common::temp_dir("ext-textures");
    let mut g = build(&GenOptions::default());
    for png in pngs {
        add_texture(&mut g, png);
    }
    let mat = &mut g.json["materials"][0];
    mat["pbrMetallicRoughness"] = json!({
        "baseColorFactor": [0.6, 0.3, 0.2, 1.0],
        "metallicFactor": 0.0,
        "roughnessFactor": 0.5,
        "metallicRoughnessTexture": {"index": 1},
    });
    for k in ["occlusionTexture", "emissiveTexture", "extensions"] {
        mat.as_object_mut().unwrap().remove(k);
    }
    mat["emissiveFactor"] = json!([0.0, 0.0, 0.0]);
    with_material_extensions(&mut g, ext);
    let path = write_gltf_parts(&dir, name, &g, false);
    let mut s =
        specula::internals::scene::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    s.image.width = W;
    s.image.height = H;
    s.camera = Camera {
        eye: Vec3::new(10.0, 2.5, 2.5),
        target: Vec3::new(1.0, 2.0, 2.0),
        up: Vec3::Y,
        fov_y: 35.0,
        near: 0.1,
    };
    s.shadows = false;
    s.environment.lighting = false;
    s.environment.background = false;
    let point = |p: Vec3, r: f32| Light {
        kind: LightKind::Point {
            position: p,
            range: 0.0,
        },
        radiance: Vec3::splat(r),
        cast_shadows: false,
        size: 0.0,
    };
    s.lights = vec![
        point(Vec3::new(8.0, 5.0, 4.0), 60.0),
        point(Vec3::new(5.0, -1.0, -1.0), 25.0),
    ];
    // The wall at x = −3 behind the quad: emission only (black, no specular).
    let m = s.materials.len() as u32;
    s.materials.push(Material {
        name: "wall".into(),
        base_color: Vec3::ZERO,
        specular: 0.0,
        emissive: Vec3::new(0.4, 0.7, 1.0),
        double_sided: true,
        ..Material::default()
    });
    let c = |y: f32, z: f32| Vec3::new(-3.0, y, z);
    s.meshes.push(Mesh {
        name: "wall".into(),
        positions: vec![c(-6.0, -6.0), c(-6.0, 10.0), c(10.0, 10.0), c(10.0, -6.0)],
        normals: vec![Vec3::X; 4],
        indices: vec![[0, 2, 1], [0, 3, 2]],
        uvs: vec![Vec2::ZERO; 4],
        tangents: vec![Vec4::new(0.0, 0.0, 1.0, 1.0); 4],
        material: m,
        ..Mesh::default()
    });
    s
}

fn raster(s: &Scene) -> (Vec<Vec3>, Vec<u32>) {
    let (frame, _) = render::render(s, W, H, None, RenderOptions::default());
    (frame.linear(), frame.id_rows())
}

fn traced(s: &Scene) -> Vec<Vec3> {
    let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
    let set = ReferenceSettings {
        visibility: false,
        pixel_centres: true,
        ..ReferenceSettings::for_scene(s, 1)
    };
    render_reference(s, &env, &set, false).unwrap().radiance
}

/// Worst |a − b| over the image, relative to b's peak.
fn worst_diff(a: &[Vec3], b: &[Vec3]) -> f32 {
    let peak = b.iter().map(|c| c.max_element()).fold(1e-6, f32::max);
    a.iter()
        .zip(b)
        .map(|(a, b)| (*a - *b).abs().max_element())
        .fold(0.0, f32::max)
        / peak
}

/// Rasterizer against path tracer on interior pixels (all 8 neighbours on the same
/// triangle): worst relative error, as tests/materials.rs's `assert_punctual_agreement`.
fn agreement(r: &[Vec3], ids: &[u32], p: &[Vec3]) -> (usize, f32) {
    let peak = p.iter().map(|c| c.max_element()).fold(0.0, f32::max);
    let (w, h) = (W as usize, H as usize);
    let (mut n, mut worst) = (0, 0.0f32);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let id = ids[y * w + x];
            if id == NO_TRIANGLE || !(0..9).all(|k| ids[(y + k / 3 - 1) * w + x + k % 3 - 1] == id)
            {
                continue;
            }
            let (a, b) = (r[y * w + x], p[y * w + x]);
            worst = worst.max(((a - b).abs() / b.max(Vec3::splat(1e-3 * peak))).max_element());
            n += 1;
        }
    }
    (n, worst)
}

/// The test cases: (label, the extensions with the texture (index 5), its texel, the
/// same extensions with the factor × the texel's value and no texture, the extensions with
/// the factor alone).
fn cases() -> Vec<(&'static str, Value, [u8; 4], Value, Value)> {
    let v = 128.0 / 255.0;
    let s = srgb_to_linear(v);
    let sc = [
        srgb_to_linear(64.0 / 255.0),
        srgb_to_linear(200.0 / 255.0),
        1.0,
    ];
    let cc = |f: f64, r: f64, tex: Option<&str>| {
        let mut e = json!({"clearcoatFactor": f, "clearcoatRoughnessFactor": r});
        if let Some(k) = tex {
            e[k] = json!({"index": 5});
        }
        json!({ "KHR_materials_clearcoat": e })
    };
    let sheen = |c: [f32; 3], tex: bool| {
        let mut e = json!({"sheenColorFactor": c, "sheenRoughnessFactor": 0.4});
        if tex {
            e["sheenColorTexture"] = json!({"index": 5});
        }
        json!({ "KHR_materials_sheen": e })
    };
    let sheen_r = |r: f32, tex: bool| {
        let mut e = json!({"sheenColorFactor": [0.9, 0.8, 0.7], "sheenRoughnessFactor": r});
        if tex {
            e["sheenRoughnessTexture"] = json!({"index": 5});
        }
        json!({ "KHR_materials_sheen": e })
    };
    let spec = |f: f32, c: [f32; 3], key: Option<&str>| {
        let mut e = json!({"specularFactor": f, "specularColorFactor": c});
        if let Some(k) = key {
            e[k] = json!({"index": 5});
        }
        json!({"KHR_materials_ior": {"ior": 1.8}, "KHR_materials_specular": e})
    };
    let glass = |t: f32, thick: f32, key: Option<&str>| {
        let mut tr = json!({"transmissionFactor": t});
        let mut vo = json!({"thicknessFactor": thick, "attenuationColor": [0.3, 0.6, 0.9], "attenuationDistance": 0.5});
        match key {
            Some("transmissionTexture") => tr["transmissionTexture"] = json!({"index": 5}),
            Some(k) => vo[k] = json!({"index": 5}),
            None => {}
        }
        json!({"KHR_materials_transmission": tr, "KHR_materials_volume": vo})
    };
    let (v64, vf) = (v as f64, v);
    vec![
        (
            "clearcoatTexture",
            cc(1.0, 0.3, Some("clearcoatTexture")),
            [128, 0, 0, 255],
            cc(v64, 0.3, None),
            cc(1.0, 0.3, None),
        ),
        (
            "clearcoatRoughnessTexture",
            cc(1.0, 0.6, Some("clearcoatRoughnessTexture")),
            [0, 128, 0, 255],
            cc(1.0, 0.6 * v64, None),
            cc(1.0, 0.6, None),
        ),
        (
            "sheenColorTexture",
            sheen([1.0, 0.8, 0.6], true),
            [128, 128, 128, 255],
            sheen([s, 0.8 * s, 0.6 * s], false),
            sheen([1.0, 0.8, 0.6], false),
        ),
        (
            "sheenRoughnessTexture",
            sheen_r(0.9, true),
            [255, 255, 255, 128],
            sheen_r(0.9 * vf, false),
            sheen_r(0.9, false),
        ),
        (
            "specularTexture",
            spec(1.0, [1.0; 3], Some("specularTexture")),
            [255, 255, 255, 128],
            spec(vf, [1.0; 3], None),
            spec(1.0, [1.0; 3], None),
        ),
        (
            "specularColorTexture",
            spec(0.9, [1.0; 3], Some("specularColorTexture")),
            [64, 200, 255, 255],
            spec(0.9, sc, None),
            spec(0.9, [1.0; 3], None),
        ),
        (
            "transmissionTexture",
            glass(1.0, 0.0, Some("transmissionTexture")),
            [128, 0, 0, 255],
            glass(vf, 0.0, None),
            glass(1.0, 0.0, None),
        ),
        (
            "thicknessTexture",
            glass(0.8, 1.0, Some("thicknessTexture")),
            [0, 128, 0, 255],
            glass(0.8, vf, None),
            glass(0.8, 1.0, None),
        ),
    ]
}

#[test]
fn an_extension_texture_scales_its_factor_in_the_rasterizer_and_the_path_tracer() {
    for (label, with_tex, texel, scaled, full) in cases() {
        let st = scene("tex", with_tex, &[texel]);
        assert!(
            st.warnings.iter().all(|w| !w.contains("ignored")),
            "{label}: {:?}",
            st.warnings
        );
        let (rt, ids) = raster(&st);
        let ss = scene("scaled", scaled, &[texel]);
        let (rs, _) = raster(&ss);
        let (rf, _) = raster(&scene("full", full, &[texel]));
        let pt = traced(&st);
        let ps = traced(&ss);
        let d_raster = worst_diff(&rt, &rs);
        let d_traced = worst_diff(&pt, &ps);
        let changed = rt.iter().zip(&rf).filter(|(a, b)| a != b).count();
        let (n, agree) = agreement(&rt, &ids, &pt);
        println!(
            "{label}: texture vs factor × texel: raster {d_raster:.2e}, path tracer \
             {d_traced:.2e}; {changed} pixels differ from the factor alone; raster vs path \
             tracer {n} px, worst relative {agree:.2e}"
        );
        // Both sides multiply the same f32 factor by the same decoded texel (the texture
        // is constant, so every mip level and filter weight gives that texel up to
        // rounding): equal up to a few ulps of the peak. The sheen roughness texture's
        // albedo E comes from the table over roughness (brdf::sheen::sheen_albedo_rough)
        // where the factor alone has its own roughness's table: SHEEN_ROUGH_TEX_DIFF.
        let tol = if label == "sheenRoughnessTexture" {
            SHEEN_ROUGH_TEX_DIFF
        } else {
            1e-5
        };
        assert!(d_raster < tol, "{label}: raster {d_raster}");
        assert!(d_traced < tol, "{label}: path tracer {d_traced}");
        assert!(changed > 500, "{label}: only {changed} pixels changed");
        assert!(n > 1500, "{label}: {n} interior pixels");
        // tests/agreement.rs's bound: the same closed form in f32 on both sides.
        assert!(agree < 1e-3, "{label}: raster vs path tracer {agree}");
    }
}

#[test]
fn the_coat_normal_map_tilts_the_coat_only() {
    // A strongly tilted constant normal (texel (230, 128, 180)) on the coat.
    let coat = json!({"KHR_materials_clearcoat": {
        "clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.2,
        "clearcoatNormalTexture": {"index": 5, "scale": 1.0}}});
    let st = scene("coatn", coat, &[[230, 128, 180, 255]]);
    assert!(st.materials[0].textures.clearcoat_normal.is_some());
    let (rt, ids) = raster(&st);
    let flat = json!({"KHR_materials_clearcoat": {
        "clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.2}});
    let (rf, _) = raster(&scene("coatf", flat, &[[230, 128, 180, 255]]));
    let changed = rt.iter().zip(&rf).filter(|(a, b)| a != b).count();
    let (n, agree) = agreement(&rt, &ids, &traced(&st));
    println!(
        "clearcoatNormalTexture: {changed} pixels differ from the flat coat; raster vs path \
         tracer {n} px, worst relative {agree:.2e}"
    );
    assert!(changed > 500, "only {changed} pixels changed");
    assert!(agree < 1e-3, "raster vs path tracer {agree}");
    // Without the coat the map does nothing (it is the coat's normal, not the base's).
    let uncoated = json!({"KHR_materials_clearcoat": {
        "clearcoatFactor": 0.0, "clearcoatNormalTexture": {"index": 5}}});
    let (ru, _) = raster(&scene("coat0", uncoated, &[[230, 128, 180, 255]]));
    let (rp, _) = raster(&scene("plain", json!({}), &[[230, 128, 180, 255]]));
    assert!(worst_diff(&ru, &rp) < 1e-6);
}

#[test]
fn bad_extension_texture_references_are_refused_in_one_line() {
    let dir = crate::common::temp_dir("ext-textures-bad");
    crate::materials::assert_gltf_refuses(
        &dir,
        vec![
            (
                json!({"KHR_materials_clearcoat": {"clearcoatFactor": 1.0, "clearcoatTexture": {"index": 99}}}),
                "clearcoatTexture: texture index 99 out of range",
            ),
            (
                json!({"KHR_materials_sheen": {"sheenColorFactor": [1.0, 1.0, 1.0], "sheenColorTexture": {"index": -1}}}),
                "sheenColorTexture: 'index' must be a texture index",
            ),
            (
                json!({"KHR_materials_specular": {"specularTexture": {"index": 0, "texCoord": "x"}}}),
                "specularTexture: texCoord must be a non-negative integer",
            ),
            (
                json!({"KHR_materials_transmission": {"transmissionFactor": 1.0, "transmissionTexture": {"index": 0, "extensions": {"KHR_texture_transform": {"scale": [1.0]}}}}}),
                "KHR_texture_transform is malformed",
            ),
        ],
    );
}

/// `--backend wgpu` reads every extension texture but sheenRoughnessTexture (its blend
/// pass draws transmission, with its transmission and thickness textures): it says so once,
/// in one line naming the material, and nothing about the textures it reads.
// Needs the wgpu backend built in (without it the CLI refuses `--backend wgpu`).
#[cfg(feature = "gpu")]
#[test]
fn wgpu_backend_names_the_materials_whose_extension_textures_it_drops() {
    let dir = crate::common::temp_dir("ext-textures-wgpu");
    let mut g = build(&GenOptions::default());
    let t = add_texture(&mut g, &png_rgba(2, 2, |_, _| [128, 0, 0, 255]));
    with_material_extensions(
        &mut g,
        json!({"KHR_materials_clearcoat": {"clearcoatFactor": 1.0, "clearcoatTexture": {"index": t}},
               "KHR_materials_transmission": {"transmissionFactor": 0.5,
                   "transmissionTexture": {"index": t}},
               "KHR_materials_sheen": {"sheenColorFactor": [1.0, 1.0, 1.0],
                   "sheenRoughnessFactor": 0.5, "sheenRoughnessTexture": {"index": t}}}),
    );
    let path = write_gltf_parts(&dir, "coated", &g, false);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_specula"))
        .arg("render")
        .arg(&path)
        .args(["--backend", "wgpu", "--width", "32", "--height", "32", "-o"])
        .arg(dir.join("out.png"))
        .output()
        .expect("run specula");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let lines = |needle: &str| err.lines().filter(|l| l.contains(needle)).count();
    assert_eq!(
        lines("material 'textured': the sheen roughness texture is not read by the wgpu backend"),
        1,
        "{err}"
    );
    assert_eq!(lines("not read"), 1, "{err}");
    assert_eq!(lines("transmission"), 0, "{err}");
    assert_eq!(lines("clearcoat"), 0, "{err}");
    // The CPU backend reads them: no such warning.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_specula"))
        .arg("render")
        .arg(&path)
        .args(["--width", "32", "--height", "32", "-o"])
        .arg(dir.join("cpu.png"))
        .output()
        .expect("run specula");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        !err.contains("ignored") && !err.contains("not read"),
        "{err}"
    );
}
