//! The sheen layer (glTF `KHR_materials_sheen`; TOML `sheen_color`, `sheen_roughness`):
//! every lane function against its scalar f64 twin for every lane, the lobe's albedo table
//! and the energy bound of the layered material, the rasterizer against the path tracer
//! (punctual lights exactly, image light by FLIP), the loaders.

use crate::common::{self, builtin};
use crate::materials::albedo_of;
use glam::{DVec3, Vec3};
use specula::internals::brdf::sheen::{self, SHEEN_NODES, oracle as so};
use specula::internals::brdf::{BrdfParams, Geometry, oracle};
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::pathtrace::{ReferenceSettings, render_reference};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::{Material, Scene};
use specula::internals::shade::ImageLight;
use specula::internals::simd::{F8, V3x8};

/// (sheen colour, sheen roughness) of the test materials: velvet-like (rough, bright),
/// satin-like (smooth), a coloured one, the roughness floor.
pub const SHEEN: [([f32; 3], f32); 4] = [
    ([1.0, 1.0, 1.0], 0.8),
    ([0.8, 0.8, 0.9], 0.3),
    ([1.0, 0.3, 0.1], 0.5),
    ([0.5, 0.5, 0.5], 0.0),
];

pub fn with_sheen(m: &mut Material, k: usize) {
    let (c, r) = SHEEN[k % SHEEN.len()];
    m.sheen_color = Vec3::from_array(c);
    m.sheen_roughness = r;
}

/// The built-in `spheres` with every other column sheened (SHEEN cycling down the rows).
pub fn sheen_spheres(w: u32, h: u32) -> Scene {
    let mut s = builtin("spheres", w, h);
    for (i, m) in s.materials.iter_mut().enumerate() {
        if i % 2 == 1 {
            with_sheen(m, i / 7);
        }
    }
    s
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-3)
}

fn dir(c: f32, phi: f32) -> Vec3 {
    let s = (1.0 - c * c).max(0.0).sqrt();
    Vec3::new(s * phi.cos(), s * phi.sin(), c)
}

#[test]
fn sheen_lane_functions_match_their_f64_twins_in_every_lane() {
    let mut worst: f64 = 0.0;
    let nodes = sheen::sheen_albedo_nodes(0.5);
    for r in [0.0f32, 0.07, 0.3, 0.6, 1.0] {
        let a = sheen::sheen_alpha(r);
        let a8 = F8::splat(a);
        // Charlie D over n·h in every lane (0 and 1 included: sin² = 1 and 0).
        let nh: [f32; 8] = [0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 0.99, 1.0];
        let d8 = sheen::charlie_d8(F8::from(nh), a8).to_array();
        for (&d, &x) in d8.iter().zip(&nh) {
            let want = so::charlie_d(x as f64, a as f64);
            assert!(d.is_finite() && d >= 0.0);
            worst = worst
                .max(rel(d as f64, want))
                .max(rel(sheen::charlie_d(x, a) as f64, want));
        }
        for &nvf in &[1e-4f32, 0.02, 0.3, 0.8, 1.0] {
            let v = dir(nvf, 0.0);
            let nv = specula::internals::brdf::shading_nv(nvf);
            let ls: [Vec3; 8] = std::array::from_fn(|i| {
                dir(
                    [-0.3, 0.05, 0.2, 0.5, 0.7, 0.9, 0.999, 1.0][i],
                    i as f32 * 0.8,
                )
            });
            let f8 = sheen::sheen_eval_cos8(
                a8,
                V3x8::splat(Vec3::Z),
                V3x8::splat(v),
                F8::splat(nv),
                V3x8::from_lanes(ls),
            )
            .to_array();
            let vis8 =
                sheen::sheen_vis8(F8::splat(nv), F8::from(ls.map(|l| l.z.max(1e-3)))).to_array();
            for (i, l) in ls.iter().enumerate() {
                let want =
                    so::sheen_eval_cos(a as f64, DVec3::Z, v.as_dvec3(), nv as f64, l.as_dvec3());
                let sc = sheen::sheen_eval_cos(a, Vec3::Z, v, nv, *l);
                assert!(f8[i].is_finite() && f8[i] >= 0.0);
                if want == 0.0 {
                    assert_eq!(f8[i], 0.0, "lane {i} is unlit");
                }
                worst = worst.max(rel(f8[i] as f64, want)).max(rel(sc as f64, want));
                let wv = so::sheen_vis(nv as f64, l.z.max(1e-3) as f64);
                worst = worst.max(rel(vis8[i] as f64, wv));
            }
        }
    }
    // The table lookup and the layer's scale.
    let nvs: [f32; 8] = [0.0, 0.01, 0.066, 0.5, 0.51, 0.93, 0.9999, 1.0];
    let flat: Vec<f32> = [[0.0; SHEEN_NODES], nodes].concat();
    let e8 = sheen::sheen_albedo_lookup8(&flat, [SHEEN_NODES as u32; 8], F8::from(nvs)).to_array();
    let colors: [Vec3; 8] = std::array::from_fn(|i| Vec3::new(0.1 * i as f32, 0.3, 0.05));
    let b8 = sheen::sheen_below_scale8(V3x8::from_lanes(colors), F8::from(e8)).to_array();
    let big: [f32; 8] = [0.0, 0.5, 0.99, 1.0, 1.01, 1.3, 1.8, 3.0];
    let n8 = sheen::sheen_norm8(F8::from(big)).to_array();
    for (&n, &b) in n8.iter().zip(&big) {
        let want = 1.0 / (b as f64).max(1.0);
        worst = worst
            .max(rel(n as f64, want))
            .max(rel(sheen::sheen_norm(b) as f64, want));
    }
    for (i, (&nv, &e)) in nvs.iter().zip(&e8).enumerate() {
        let want = so::sheen_albedo_lookup(&nodes, nv as f64);
        worst = worst
            .max(rel(e as f64, want))
            .max(rel(sheen::sheen_albedo_lookup(&nodes, nv) as f64, want));
        let wb = 1.0 - colors[i].max_element() as f64 * want.min(1.0);
        worst = worst.max(rel(b8[i] as f64, wb));
    }
    eprintln!("sheen lanes vs f64: worst relative error {worst:.2e}");
    // f32 against f64: Charlie's sin^(1/α) through wide's exp(ln x · p) with p = 0.5/α up
    // to ~102, where one ulp of the argument (|p ln x| up to ~100) is ~2^-17 relative in
    // the result. Measured worst 8.6e-5 (this commit, the α floor); bound 1.5e-4. A wrong
    // constant (π for 2π) is off by 50%.
    assert!(worst < 1.5e-4, "worst relative error {worst}");
}

#[test]
fn sheen_albedo_table_is_converged_and_normalised() {
    let mut worst_conv: f64 = 0.0;
    let mut worst_interp: f64 = 0.0;
    let mut peak: f64 = 0.0;
    let mut worst_norm: f64 = 0.0;
    for r in [0.0f32, 0.1, 0.3, 0.5, 0.8, 1.0] {
        let a = sheen::sheen_alpha(r) as f64;
        let nodes = sheen::sheen_albedo_nodes(r);
        for (i, &e) in nodes.iter().enumerate() {
            let nv = i as f64 / (SHEEN_NODES - 1) as f64;
            let fine = sheen::sheen_albedo(nv, a, 384);
            worst_conv = worst_conv.max((e as f64 - fine).abs() / fine.max(1.0));
            peak = peak.max(fine);
        }
        // Between the nodes: the normalised lobe's albedo E_true / max(E_table, 1).
        for k in 0..60 {
            let nv = (k as f64 + 0.5) / 60.0;
            let fine = sheen::sheen_albedo(nv, a, 384);
            peak = peak.max(fine);
            let got = sheen::sheen_albedo_lookup(&nodes, nv as f32);
            worst_interp = worst_interp.max((got.min(1.0) as f64 - fine.min(1.0)).abs());
            worst_norm = worst_norm.max(fine * sheen::sheen_norm(got) as f64);
        }
    }
    eprintln!(
        "sheen albedo: nodes vs 384-step quadrature {worst_conv:.2e} (relative), effective E \
         interpolation {worst_interp:.2e}, raw peak E {peak:.4}, normalised lobe worst {worst_norm:.4}"
    );
    // 96 steps against 384: measured 3.8e-3 relative (this commit; the node at n·v = 1e-4,
    // where E ≈ 5.7 and the integrand is steepest); bound 5e-3.
    assert!(worst_conv < 5e-3, "table not converged: {worst_conv}");
    // The raw lobe exceeds 1 at grazing views: that is why it is normalised (if this stops
    // being true the normalisation is dead code and the docs are wrong).
    assert!(peak > 1.0, "raw peak {peak}");
    // The normalised lobe: ≤ 1 up to the linear interpolation of E between nodes.
    assert!(
        worst_norm <= 1.0 + worst_interp.max(1e-3),
        "normalised sheen reflects {worst_norm}"
    );
}

#[test]
fn sheened_material_reflects_at_most_one_white_furnace() {
    // A = below·A_base + colour·E_true/max(E_table, 1), below = 1 − max(colour)·min(E_table, 1):
    // the layer adds at most max(colour)·(E_true − E_table)/max(E_table, 1) to max(A_base, 1)
    // (the base model itself can exceed 1 at grazing views, tests/materials.rs). That sum,
    // computed here from the quadratures, is the bound (+1e-3 quadrature rounding).
    let mut worst_excess: f64 = f64::NEG_INFINITY;
    let mut worst: f64 = 0.0;
    for &(c, r) in &SHEEN {
        let color = Vec3::from_array(c);
        let a = sheen::sheen_alpha(r);
        let nodes = sheen::sheen_albedo_nodes(r);
        for &metallic in &[0.0f64, 1.0] {
            for &base_r in &[0.2f64, 0.6, 1.0] {
                let p = oracle::Params::new(DVec3::ONE, metallic, base_r, 0.5);
                for &nv in &[0.05f64, 0.3, 0.7, 1.0] {
                    let v = DVec3::new((1.0 - nv * nv).sqrt(), 0.0, nv);
                    let e_tab = so::sheen_albedo_lookup(&nodes, nv);
                    let norm = 1.0 / e_tab.max(1.0);
                    let below = 1.0 - color.max_element() as f64 * e_tab.min(1.0);
                    let e_true = sheen::sheen_albedo(nv, a as f64, 384);
                    for g in Geometry::ALL {
                        let f = |l: DVec3| {
                            oracle::eval_cos_g(&p, DVec3::Z, v, l, g, false) * below
                                + color.as_dvec3()
                                    * (so::sheen_eval_cos(a as f64, DVec3::Z, v, nv, l) * norm)
                        };
                        let base = |l: DVec3| oracle::eval_cos_g(&p, DVec3::Z, v, l, g, false);
                        let total = albedo_of(&f, 192).max_element();
                        let ab = albedo_of(&base, 192).max_element();
                        let slack = color.max_element() as f64 * (e_true - e_tab).max(0.0) * norm;
                        worst = worst.max(total);
                        worst_excess = worst_excess.max(total - (ab.max(1.0) + slack));
                    }
                }
            }
        }
    }
    eprintln!(
        "sheen furnace (white base): worst albedo {worst:.4}, worst excess over the bound \
         {worst_excess:.2e}"
    );
    assert!(
        worst_excess <= 1e-3,
        "the sheen adds energy: {worst_excess}"
    );
}

#[test]
fn sheen_punctual_lights_agree_with_the_reference() {
    // The path tracer evaluates lights exactly too, with the same albedo table.
    crate::materials::assert_punctual_agreement("sheen", with_sheen);
}

#[test]
fn sheen_image_light_error_against_the_reference_is_bounded() {
    let (w, h) = (96, 54);
    let mut s = sheen_spheres(w, h);
    s.shadows = false;
    let ibl = Ibl::uncached(&s.environment, &IblSettings::for_geometry(s.geometry)).unwrap();
    let render_both = |s: &Scene| {
        let (frame, _) = render::render(
            s,
            w,
            h,
            Some(&ibl as &dyn ImageLight),
            RenderOptions::default(),
        );
        let set = ReferenceSettings {
            visibility: false,
            ..ReferenceSettings::for_scene(s, 64)
        };
        let reference = render_reference(s, ibl.env_map(), &set, false).unwrap();
        let (m, _) =
            specula::internals::compare::compare(&reference.radiance, &frame.linear(), w, h)
                .unwrap();
        m
    };
    let m = render_both(&s);
    let plain = render_both(&builtin("spheres", w, h));
    println!(
        "sheen spheres, default IBL vs 64 spp reference (visibility off): {}; plain spheres: {}",
        m.report(),
        plain.report()
    );
    // Relative to the plain spheres (the same settings): measured before the grazing
    // normalisation +0.0072 FLIP, +0.074 relMSE (the sheen's image light is the Lambert
    // approximation in the rasterizer, the true lobe in the path tracer). Bounds = plain +
    // 0.02 FLIP, + 0.1 relMSE (measured + ~35%).
    assert!(
        m.flip_mean < plain.flip_mean + 0.02,
        "FLIP mean {}",
        m.flip_mean
    );
    assert!(m.relmse < plain.relmse + 0.1, "relMSE {}", m.relmse);
}

#[test]
fn sheen_without_colour_keeps_the_bits() {
    // A sheen roughness without a colour is no sheen: the image is the plain one, bit for bit.
    let (w, h) = (96, 54);
    let s = builtin("spheres", w, h);
    let mut t = s.clone();
    for m in &mut t.materials {
        m.sheen_roughness = 0.7;
    }
    let ibl = Ibl::uncached(&s.environment, &IblSettings::for_geometry(s.geometry)).unwrap();
    let light = Some(&ibl as &dyn ImageLight);
    let (a, _) = render::render(&s, w, h, light, RenderOptions::default());
    let (b, _) = render::render(&t, w, h, light, RenderOptions::default());
    assert!(a.linear() == b.linear());
    let _ = BrdfParams::from_material(&t.materials[0]);
}

#[test]
fn toml_and_gltf_read_sheen_and_refuse_bad_values() {
    use crate::gltf_gen::{GenOptions, build, with_material_extensions, write_gltf_parts};
    use serde_json::json;
    use specula::internals::scene::gltf;
    use specula::internals::texture::TextureSet;
    let dir = common::temp_dir("materials-sheen");
    let scene = |extra: &str| {
        format!(
            "[camera]\neye = [0, 0, 3]\ntarget = [0, 0, 0]\n\n[[material]]\nname = \"m\"\n{extra}\n\n[[mesh]]\nsphere = {{ radius = 1.0 }}\nmaterial = \"m\"\n"
        )
    };
    let p = dir.join("ok.toml");
    std::fs::write(
        &p,
        scene("sheen_color = [1, 0.5, 0.25]\nsheen_roughness = 0.4"),
    )
    .unwrap();
    let s = specula::internals::scene::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    let m = &s.materials[0];
    assert_eq!(
        (m.sheen_color, m.sheen_roughness),
        (Vec3::new(1.0, 0.5, 0.25), 0.4)
    );
    for (bad, needle) in [
        (
            "sheen_color = [1.5, 0, 0]",
            "sheen_color and sheen_roughness must be in [0, 1]",
        ),
        ("sheen_roughness = -0.1", "must not be negative"),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, scene(bad)).unwrap();
        let e = specula::internals::scene::load(p.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.contains("bad.toml") && !e.contains('\n'),
            "{bad}: {e}"
        );
    }
    let mut g = build(&GenOptions::default());
    with_material_extensions(
        &mut g,
        json!({"KHR_materials_sheen": {
            "sheenColorFactor": [0.9, 0.5, 0.1],
            "sheenRoughnessFactor": 0.6,
            "sheenColorTexture": {"index": 0}
        }}),
    );
    let path = write_gltf_parts(&dir, "sheen", &g, false);
    let imp = gltf::import(&path, &mut TextureSet::new(), 0).unwrap_or_else(|e| panic!("{e}"));
    let m = &imp.materials[0];
    assert_eq!(
        (m.sheen_color, m.sheen_roughness),
        (Vec3::new(0.9, 0.5, 0.1), 0.6)
    );
    let w = imp.warnings.join("\n");
    assert!(!w.contains("is not supported"), "{w}");
    // The colour texture is read (tests/ext_textures.rs renders it): no "ignored" warning.
    assert!(!w.contains("ignored"), "{w}");
    assert!(m.textures.sheen_color.is_some());
    // Defaults: colour 0 (no sheen), roughness 0.
    let mut g = build(&GenOptions::default());
    with_material_extensions(&mut g, json!({"KHR_materials_sheen": {}}));
    let path = write_gltf_parts(&dir, "defaults", &g, false);
    let imp = gltf::import(&path, &mut TextureSet::new(), 0).unwrap();
    assert_eq!(
        (
            imp.materials[0].sheen_color,
            imp.materials[0].sheen_roughness
        ),
        (Vec3::ZERO, 0.0)
    );
    for (ext, needle) in [
        (
            json!({"KHR_materials_sheen": {"sheenColorFactor": [1, 2, 0]}}),
            "KHR_materials_sheen.sheenColorFactor must be three numbers in [0, 1]",
        ),
        (
            json!({"KHR_materials_sheen": {"sheenRoughnessFactor": "x"}}),
            "KHR_materials_sheen.sheenRoughnessFactor must be a number in [0, 1]",
        ),
    ] {
        let mut g = build(&GenOptions::default());
        with_material_extensions(&mut g, ext);
        let path = write_gltf_parts(&dir, "bad", &g, false);
        let e = gltf::import(&path, &mut TextureSet::new(), 0)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(needle) && e.contains("bad.gltf") && !e.contains('\n'),
            "{e}"
        );
    }
}

/// sheenRoughnessTexture's table over roughness (`sheen_albedo_rough`): the 8-lane twin
/// matches the scalar in every lane; at a row's roughness it is that roughness's own table;
/// between rows it stays near the exact table of the roughness in between (the error the
/// per-pixel roughness trades for one table for every material).
#[test]
fn sheen_albedo_over_roughness_matches_lanes_and_the_exact_tables() {
    let nvs: [f32; 8] = [1e-4, 0.03, 0.1, 0.27, 0.5, 0.66, 0.9, 1.0];
    let rs: [f32; 8] = [0.0, 0.07, 0.15, 0.33, 0.5, 0.71, 0.95, 1.0];
    let e8 = sheen::sheen_albedo_rough8(F8::from(rs), F8::from(nvs)).to_array();
    let mut lane = 0.0f32;
    for k in 0..8 {
        let e = sheen::sheen_albedo_rough(rs[k], nvs[k]);
        lane = lane.max((e8[k] - e).abs() / e.abs().max(1e-6));
    }
    // At the rows' roughnesses: the row is sheen_albedo_nodes of that roughness.
    let mut at_node = 0.0f32;
    for j in [0, 5, sheen::SHEEN_ROUGH_NODES - 1] {
        let r = sheen::rough_node(j);
        let nodes = sheen::sheen_albedo_nodes(r);
        for nv in nvs {
            let (a, b) = (
                sheen::sheen_albedo_rough(r, nv),
                sheen::sheen_albedo_lookup(&nodes, nv),
            );
            at_node = at_node.max((a - b).abs() / b.abs().max(1e-6));
        }
    }
    // Half-way between rows, against the exact table of that roughness (the quadrature of
    // sheen_albedo_nodes, n·v linear in both): absolute, as E enters the shading (E is
    // near 0 at n·v = 1 for smooth sheens, where a relative error says nothing).
    let (mut mid, mut mid_grazing) = (0.0f32, 0.0f32);
    for j in 0..sheen::SHEEN_ROUGH_NODES - 1 {
        let r = 0.5 * (sheen::rough_node(j) + sheen::rough_node(j + 1));
        let nodes = sheen::sheen_albedo_nodes(r);
        for i in 0..=100 {
            let nv = i as f32 / 100.0;
            let (a, b) = (
                sheen::sheen_albedo_rough(r, nv),
                sheen::sheen_albedo_lookup(&nodes, nv),
            );
            let d = (a - b).abs();
            if nv < 0.1 {
                mid_grazing = mid_grazing.max(d);
            } else {
                mid = mid.max(d);
            }
        }
    }
    eprintln!(
        "sheen albedo over roughness: lanes vs scalar {lane:.2e}, at the rows {at_node:.2e}, \
         half-way between rows vs the exact table {mid:.2e} (n·v ≥ 0.1), {mid_grazing:.2e} (n·v < 0.1), absolute"
    );
    assert!(lane < 1e-6, "lanes vs scalar {lane}");
    assert!(at_node < 1e-6, "at the rows {at_node}");
    assert!(
        mid < SHEEN_ROUGH_MID && mid_grazing < SHEEN_ROUGH_MID_GRAZING,
        "{mid} {mid_grazing}"
    );
}

/// Bounds of `sheen_albedo_over_roughness_matches_lanes_and_the_exact_tables`'s half-way
/// error (absolute, on the raw E before min(E, 1)). Measured 3.06e-2 (n·v ≥ 0.1) and 0.231
/// (n·v < 0.1, where the raw E of smooth sheens reaches 5.7 and changes fastest with
/// roughness); bounds 0.05 and 0.35.
const SHEEN_ROUGH_MID: f32 = 0.05;
const SHEEN_ROUGH_MID_GRAZING: f32 = 0.35;
