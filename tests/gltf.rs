//! glTF 2.0 and OBJ/MTL loading: node transforms, attributes, materials and texture slots,
//! cameras, lights, the default camera, every warning for what is ignored and every error
//! for what is broken. Models come from `gltf_gen` (documented content).

use crate::common::temp_dir;
use crate::gltf_gen::{self, GenOptions, Shape};
use glam::{Vec2, Vec3, Vec4};
use serde_json::json;
use specula::internals::scene::{self, EnvSource, LightKind, Scene};
use specula::internals::texture::{Wrap, srgb_to_linear};
use std::path::Path;

fn load(p: &Path) -> Scene {
    scene::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"))
}

fn load_err(p: &Path) -> String {
    match scene::load(p.to_str().unwrap()) {
        Ok(_) => panic!("{} loaded but should not", p.display()),
        Err(e) => e.to_string(),
    }
}

/// Level-0 texel (x, y) of texture `id`.
fn texel(s: &Scene, id: Option<u32>, x: u32, y: u32) -> [f32; 4] {
    let t = &s.textures.textures[id.expect("slot is set") as usize];
    let l = t.levels[0];
    s.textures.texel(t.format, l.offset + y * l.width + x)
}

fn push(array: &mut serde_json::Value, v: serde_json::Value) {
    array.as_array_mut().expect("a JSON array").push(v);
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-5
}

fn near(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-5
}

#[test]
fn gltf_nodes_attributes_materials_and_textures_are_read() {
    let d = temp_dir("gltf_read");
    let p = gltf_gen::write_textured_gltf(&d, &GenOptions::default());
    let s = load(&p);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.meshes.len(), 1);
    let m = &s.meshes[0];
    // Composed TRS: root T(1,2,3)·Ry(90°)·S(2) × child T(0.5,0,0).
    let world = |i: usize| m.transform.transform_point3(m.positions[i]);
    assert_eq!(m.positions[1], Vec3::new(1.0, 1.0, 0.0));
    assert!(close(world(1), Vec3::new(1.0, 4.0, 0.0)), "{}", world(1));
    assert_eq!(m.positions[3], Vec3::new(-1.0, -1.0, 0.0));
    assert!(close(world(3), Vec3::new(1.0, 0.0, 4.0)), "{}", world(3));
    assert_eq!(m.indices, [[3, 2, 1], [3, 1, 0]]);
    assert_eq!(m.uvs[0], glam::Vec2::new(0.0, 0.0));
    assert_eq!(m.uvs[2], glam::Vec2::new(1.0, 1.0));
    assert_eq!(m.normals, [Vec3::Z; 4]);
    assert_eq!(m.tangents, [Vec4::new(1.0, 0.0, 0.0, 1.0); 4]);

    let mat = &s.materials[m.material as usize];
    assert_eq!(mat.name, "textured");
    assert_eq!(mat.base_color, Vec3::new(1.0, 0.5, 0.25));
    assert!(near(mat.metallic, 0.9) && near(mat.roughness, 0.6));
    assert_eq!(mat.reflectance, 0.5);
    assert_eq!(mat.emissive, Vec3::splat(2.0), "emissiveFactor × strength");
    assert!(near(mat.normal_scale, 0.8) && near(mat.occlusion_strength, 0.7));
    assert!(mat.double_sided);
    let t = mat.textures;
    // Base colour: sRGB decoded; texel (0,0) is grey 128 → 0.2158605.
    let b0 = texel(&s, t.base_color, 0, 0);
    assert!(near(b0[0], 0.2158605) && near(b0[2], 0.2158605), "{b0:?}");
    let b1 = texel(&s, t.base_color, 1, 0);
    assert!(near(b1[0], 1.0) && near(b1[1], srgb_to_linear(64.0 / 255.0)) && b1[2] == 0.0);
    // Metallic-roughness, normal, occlusion: linear.
    let mr = texel(&s, t.metallic_roughness, 1, 1);
    assert!(near(mr[1], 128.0 / 255.0) && near(mr[2], 1.0), "{mr:?}");
    let n = texel(&s, t.normal, 0, 0);
    assert!(near(n[0], 128.0 / 255.0) && near(n[2], 1.0));
    assert!(near(texel(&s, t.occlusion, 0, 1)[0], 64.0 / 255.0));
    let e = texel(&s, t.emissive, 0, 0);
    assert!(
        near(e[0], 1.0) && near(e[1], 0.2158605) && e[2] == 0.0,
        "{e:?}"
    );
    // Wrap modes per sampler.
    let wrap = |id: Option<u32>| s.textures.textures[id.unwrap() as usize].wrap;
    assert_eq!(wrap(t.base_color), [Wrap::Repeat; 2]);
    assert_eq!(wrap(t.metallic_roughness), [Wrap::Clamp, Wrap::Mirror]);
    assert_eq!(wrap(t.occlusion), [Wrap::Clamp, Wrap::Mirror]);
    assert_eq!(wrap(t.emissive), [Wrap::Repeat; 2]);
    assert_eq!(s.textures.textures.len(), 2 + 5, "each image once");
    // No environment in a glTF: the built-in studio map; TOML's image defaults.
    assert!(
        matches!(&s.environment.source, EnvSource::Map(p) if p.ends_with("env/studio.exr")),
        "{:?}",
        s.environment
    );
    assert!(s.environment.background && s.environment.lighting);
    assert_eq!((s.image.width, s.image.height), (640, 360));
    assert!(s.is_textured());
}

#[test]
fn gltf_index_sizes_shared_images_and_default_material() {
    let d = temp_dir("gltf_index_sizes");
    for bytes in [1u8, 4] {
        let o = GenOptions {
            name: format!("i{bytes}"),
            index_bytes: bytes,
            ..Default::default()
        };
        let s = load(&gltf_gen::write_textured_gltf(&d, &o));
        assert_eq!(
            s.meshes[0].indices,
            [[3, 2, 1], [3, 1, 0]],
            "u{}",
            bytes * 8
        );
    }
    // One image used as sRGB (base colour) and linear (occlusion): added twice; used twice
    // with the same colour space and wrap: once. No material: the spec's default one.
    let mut g = gltf_gen::build(&GenOptions::default());
    g.json["textures"][3]["source"] = json!(0);
    g.json["textures"][3]["sampler"] = json!(0);
    g.json["textures"][4]["source"] = json!(0);
    let mut bare = g.json["meshes"][0]["primitives"][0].clone();
    bare.as_object_mut().unwrap().remove("material");
    push(&mut g.json["meshes"][0]["primitives"], bare);
    let s = load(&gltf_gen::write_gltf_parts(&d, "shared", &g, false));
    let t = s.materials[s.meshes[0].material as usize].textures;
    assert_eq!(
        t.base_color, t.emissive,
        "same image, space and wrap: decoded once"
    );
    assert_ne!(t.base_color, t.occlusion);
    assert!(
        near(texel(&s, t.occlusion, 0, 0)[0], 128.0 / 255.0),
        "linear copy"
    );
    assert_eq!(s.textures.textures.len(), 2 + 4);
    let dm = &s.materials[s.meshes[1].material as usize];
    assert_eq!(
        (dm.base_color, dm.metallic, dm.roughness),
        (Vec3::ONE, 1.0, 1.0)
    );
    assert!(!dm.textures.any());
}

#[test]
fn gltf_image_formats_are_converted() {
    let d = temp_dir("gltf_image_formats");
    // 16-bit grey (sRGB slot), 8-bit grey + alpha (sRGB slot), 16-bit RGB (linear slot).
    image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_pixel(2, 2, image::Luma([32768]))
        .save(d.join("grey16.png"))
        .unwrap();
    image::ImageBuffer::<image::LumaA<u8>, Vec<u8>>::from_pixel(2, 2, image::LumaA([128, 51]))
        .save(d.join("greya8.png"))
        .unwrap();
    image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::from_pixel(
        2,
        2,
        image::Rgb([0, 65535, 13107]),
    )
    .save(d.join("rgb16.png"))
    .unwrap();
    let mut g = gltf_gen::build(&GenOptions::default());
    g.json["images"][0] = json!({"uri": "grey16.png"});
    g.json["images"][4] = json!({"uri": "greya8.png"});
    g.json["images"][1] = json!({"uri": "rgb16.png"});
    let s = load(&gltf_gen::write_gltf_parts(&d, "formats", &g, false));
    let t = s.materials[0].textures;
    let b = texel(&s, t.base_color, 1, 1);
    let want = srgb_to_linear(32768.0 / 65535.0);
    assert!(
        near(b[0], want) && near(b[1], want) && near(b[2], want) && b[3] == 1.0,
        "{b:?}"
    );
    let e = texel(&s, t.emissive, 0, 0);
    assert!(
        near(e[0], 0.2158605) && near(e[2], 0.2158605) && near(e[3], 0.2),
        "{e:?}"
    );
    let mr = texel(&s, t.metallic_roughness, 0, 0);
    assert!(
        mr[0] == 0.0 && near(mr[1], 1.0) && near(mr[2], 0.2),
        "{mr:?}"
    );
}

#[test]
fn gltf_camera_and_lights_are_read() {
    let d = temp_dir("gltf_camera_lights");
    let o = GenOptions {
        camera: true,
        lights: true,
        ..Default::default()
    };
    let s = load(&gltf_gen::write_textured_glb(&d, &o));
    let c = &s.camera;
    assert!(close(c.eye, Vec3::new(0.0, 0.0, 5.0)));
    assert!(close((c.target - c.eye).normalize(), Vec3::NEG_Z));
    assert!(close(c.up.normalize(), Vec3::Y));
    assert!(near(c.fov_y, 0.8f32.to_degrees()) && near(c.near, 0.1));
    assert_eq!(s.lights.len(), 3);
    match s.lights[0].kind {
        LightKind::Directional { direction } => assert!(close(direction, Vec3::NEG_Y)),
        k => panic!("{k:?}"),
    }
    assert_eq!(s.lights[0].radiance, Vec3::splat(3.0));
    assert_eq!(
        s.lights[1].kind,
        LightKind::Point {
            position: Vec3::new(0.0, 3.0, 0.0),
            range: 20.0
        }
    );
    assert_eq!(s.lights[1].radiance, Vec3::new(10.0, 5.0, 2.5));
    match s.lights[2].kind {
        LightKind::Spot {
            position,
            direction,
            range,
            cos_inner,
            cos_outer,
        } => {
            assert!(close(position, Vec3::new(2.0, 0.0, 0.0)));
            assert!(close(direction, Vec3::NEG_Z));
            assert_eq!(range, 0.0);
            assert!(near(cos_inner, 0.3f32.cos()) && near(cos_outer, 0.6f32.cos()));
        }
        k => panic!("{k:?}"),
    }
    assert_eq!(s.lights[2].radiance, Vec3::splat(5.0));
}

#[test]
fn gltf_and_glb_of_the_same_content_load_identically() {
    let d = temp_dir("gltf_vs_glb");
    let o = GenOptions {
        shape: Shape::Cube,
        camera: true,
        lights: true,
        external_bin: true,
        ..Default::default()
    };
    let a = load(&gltf_gen::write_textured_gltf(&d, &o));
    let b = load(&gltf_gen::write_textured_glb(&d, &o));
    assert_eq!(a.meshes.len(), b.meshes.len());
    for (x, y) in a.meshes.iter().zip(&b.meshes) {
        assert_eq!(x.positions, y.positions);
        assert_eq!(x.normals, y.normals);
        assert_eq!(x.uvs, y.uvs);
        assert_eq!(x.tangents, y.tangents);
        assert_eq!(x.indices, y.indices);
        assert_eq!(x.transform, y.transform);
        assert_eq!(x.material, y.material);
    }
    assert_eq!(a.meshes[0].positions.len(), 24);
    assert_eq!(a.materials, b.materials);
    assert_eq!(a.lights, b.lights);
    assert_eq!(a.camera, b.camera);
    assert_eq!(a.textures, b.textures);
    assert_eq!(a.warnings, b.warnings);
}

/// Every vertex of `s` projects inside its image and in front of the camera.
fn assert_framed(s: &Scene) {
    let c = &s.camera;
    let vp = c.projection(s.image.aspect()) * c.view();
    for m in &s.meshes {
        for p in &m.positions {
            let w = m.transform.transform_point3(*p);
            let clip = vp * w.extend(1.0);
            assert!(clip.w > c.near, "{w} behind the near plane");
            let ndc = clip.truncate() / clip.w;
            assert!(
                ndc.x.abs() < 1.0 && ndc.y.abs() < 1.0,
                "{w} projects to {ndc} outside the image"
            );
        }
    }
}

#[test]
fn default_camera_frames_the_bounding_sphere() {
    let d = temp_dir("gltf_default_camera");
    let o = GenOptions {
        shape: Shape::Cube,
        ..Default::default()
    };
    let mut s = load(&gltf_gen::write_textured_gltf(&d, &o));
    assert_eq!(s.camera.fov_y, 45.0);
    s.image.width = 64;
    s.image.height = 36;
    assert_framed(&s);
    // Far from the origin and huge.
    let mut g = gltf_gen::build(&o);
    g.json["nodes"][0]["translation"] = json!([1000.0, -500.0, 20.0]);
    g.json["nodes"][0]["scale"] = json!([300.0, 300.0, 300.0]);
    let mut s = load(&gltf_gen::write_gltf_parts(&d, "far", &g, false));
    s.image.width = 64;
    s.image.height = 36;
    assert_framed(&s);
}

#[test]
fn gltf_mirrored_nodes_keep_front_faces_counter_clockwise() {
    let d = temp_dir("gltf_mirror");
    let mut g = gltf_gen::build(&GenOptions::default());
    g.json["nodes"][0]["scale"] = json!([-2.0, 2.0, 2.0]);
    let s = load(&gltf_gen::write_gltf_parts(&d, "mirror", &g, false));
    let m = &s.meshes[0];
    assert!(m.transform.determinant() < 0.0);
    assert_eq!(m.indices, [[3, 1, 2], [3, 0, 1]], "two corners swapped");
    assert!(
        m.tangents.iter().all(|t| t.w == -1.0),
        "bitangent sign negated"
    );
    let nm = m.normal_matrix();
    for t in &m.indices {
        let [a, b, c] = t.map(|i| m.transform.transform_point3(m.positions[i as usize]));
        let geometric = (b - a).cross(c - a);
        let shading = nm * m.normals[t[0] as usize];
        assert!(
            geometric.dot(shading) > 0.0,
            "winding agrees with the normal"
        );
    }
}

#[test]
fn gltf_ignored_features_are_warned_by_name() {
    let d = temp_dir("gltf_warnings");
    let mut g = gltf_gen::build(&GenOptions::default());
    let j = &mut g.json;
    j["materials"][0]["occlusionTexture"]["texCoord"] = json!(2);
    j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"scale": [2.0, 2.0]}});
    j["extensionsUsed"] = json!([
        "KHR_materials_emissive_strength",
        "KHR_texture_transform",
        "EXT_made_up"
    ]);
    let prim = &mut j["meshes"][0]["primitives"][0];
    prim["attributes"]["COLOR_1"] = json!(1);
    prim["targets"] = json!([{"POSITION": 1}]);
    let mut points = prim.clone();
    points["mode"] = json!(0);
    push(&mut j["meshes"][0]["primitives"], points);
    j["samplers"][0]["magFilter"] = json!(9728);
    j["skins"] = json!([{"joints": [1]}]);
    j["animations"] = json!([{
        "channels": [{"sampler": 0, "target": {"node": 1, "path": "translation"}}],
        "samplers": [{"input": 4, "output": 0}]
    }]);
    j["cameras"] = json!([{"type": "orthographic", "orthographic": {"xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}}]);
    j["nodes"][0]["camera"] = json!(0);
    let s = load(&gltf_gen::write_gltf_parts(&d, "ignored", &g, false));
    let all = s.warnings.join("\n");
    for needle in [
        "texCoord 2",
        "vertex colours",
        "morph targets",
        "mode POINTS",
        "sampler 0: filters",
        "skins ignored",
        "animations ignored",
        "orthographic camera",
        "extension EXT_made_up",
    ] {
        assert!(
            all.contains(needle),
            "no warning with {needle:?} in:\n{all}"
        );
    }
    // glTF's own names, never Rust debug text; every warning names the file.
    assert!(
        all.contains("magFilter NEAREST, minFilter LINEAR_MIPMAP_LINEAR"),
        "{all}"
    );
    assert!(!all.contains("Some(") && !all.contains("Semantic"), "{all}");
    assert!(
        s.warnings
            .iter()
            .all(|w| w.starts_with(&format!("{}", d.join("ignored.gltf").display()))),
        "{all}"
    );
    assert_eq!(s.meshes.len(), 1, "the points primitive is skipped");
    assert_eq!(s.camera.fov_y, 45.0, "orthographic → default camera");
    let mat = &s.materials[0];
    assert!(mat.textures.occlusion.is_none() && mat.textures.base_color.is_some());
    // KHR_texture_transform is read, not warned about.
    assert!(!all.contains("KHR_texture_transform"), "{all}");
}

#[test]
fn gltf_alpha_mask_is_read() {
    let d = temp_dir("gltf_alpha_mask");
    let mut g = gltf_gen::build(&GenOptions::default());
    g.json["materials"][0]["alphaMode"] = json!("MASK");
    g.json["materials"][0]["alphaCutoff"] = json!(0.3);
    g.json["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] =
        json!([1.0, 0.5, 0.25, 0.8]);
    let s = load(&gltf_gen::write_gltf_parts(&d, "mask", &g, false));
    let m = &s.materials[0];
    assert_eq!(m.alpha_cutoff, Some(0.3));
    assert_eq!(m.alpha, 0.8);
    assert!(s.has_alpha_masks());
    assert!(
        !s.warnings.iter().any(|w| w.contains("alphaMode")),
        "{:?}",
        s.warnings
    );
    // MASK without a cutoff takes the spec's default, ½.
    g.json["materials"][0]
        .as_object_mut()
        .unwrap()
        .remove("alphaCutoff");
    let s = load(&gltf_gen::write_gltf_parts(&d, "mask_default", &g, false));
    assert_eq!(s.materials[0].alpha_cutoff, Some(0.5));
}

#[test]
fn gltf_texture_transforms_are_read_per_slot() {
    use specula::internals::scene::slot;
    let d = temp_dir("gltf_uv_transform");
    let mut g = gltf_gen::build(&GenOptions::default());
    let j = &mut g.json;
    j["extensionsUsed"] = json!(["KHR_materials_emissive_strength", "KHR_texture_transform"]);
    j["extensionsRequired"] = json!(["KHR_texture_transform"]);
    // The extension's own example on the base colour; a plain scale on the normal map (a
    // texture info the crate keeps as JSON); a texCoord override to set 1 on occlusion and
    // to set 2 (not supported) on emissive.
    j["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = json!({
        "KHR_texture_transform": {"offset": [0.0, 1.0], "rotation": std::f32::consts::FRAC_PI_2, "scale": [0.5, 0.5]}
    });
    j["materials"][0]["normalTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"scale": [3.0, 2.0]}});
    j["materials"][0]["occlusionTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"texCoord": 1}});
    j["materials"][0]["emissiveTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"texCoord": 2}});
    j["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_1"] = json!(2);
    let s = load(&gltf_gen::write_gltf_parts(&d, "xform", &g, false));
    let m = &s.materials[0];
    let base = m.uv_transforms[slot::BASE_COLOR];
    // The example "utilizes only the lower left quadrant of the source image, rotated
    // clockwise 90°": the unit square's corners land on the quadrant [0, ½] × [½, 1].
    for (uv, expect) in [
        (Vec2::new(0.0, 0.0), Vec2::new(0.0, 1.0)),
        (Vec2::new(1.0, 0.0), Vec2::new(0.0, 0.5)),
        (Vec2::new(0.0, 1.0), Vec2::new(0.5, 1.0)),
        (Vec2::new(1.0, 1.0), Vec2::new(0.5, 0.5)),
    ] {
        let got = base.transform_point2(uv);
        assert!(
            (got - expect).length() < 1e-6,
            "{uv} -> {got}, expected {expect}"
        );
    }
    let n = m.uv_transforms[slot::NORMAL];
    assert!((n.transform_point2(Vec2::new(1.0, 1.0)) - Vec2::new(3.0, 2.0)).length() < 1e-6);
    assert_eq!(m.uv_transforms[slot::EMISSIVE], glam::Affine2::IDENTITY);
    // Set 1 is read (TEXCOORD_1, here the same accessor as TEXCOORD_0); set 2 is dropped
    // with a warning.
    assert!(m.textures.occlusion.is_some());
    assert_eq!(m.tex_coords[..5], [0, 0, 0, 1, 0]);
    assert_eq!(s.meshes[0].uvs1, s.meshes[0].uvs);
    assert!(m.textures.emissive.is_none(), "texCoord 2 drops the map");
    let all = s.warnings.join("\n");
    assert!(
        all.contains("emissiveTexture: texCoord 2 is not supported"),
        "{all}"
    );
    assert!(!all.contains("TEXCOORD_1"), "{all}");
    // Without TEXCOORD_1 in the primitive, the slot reads (0, 0), with a warning.
    let mut g2 = gltf_gen::build(&GenOptions::default());
    g2.json["materials"][0]["occlusionTexture"]["texCoord"] = json!(1);
    let s2 = load(&gltf_gen::write_gltf_parts(&d, "no_uv1", &g2, false));
    assert!(
        s2.warnings
            .iter()
            .any(|w| w.contains("reads TEXCOORD_1, which the primitive lacks")),
        "{:?}",
        s2.warnings
    );
    // A malformed transform is an error naming the file and the slot.
    malformed_transform_is_an_error(&d, &g);
}

fn malformed_transform_is_an_error(d: &std::path::Path, g: &gltf_gen::Generated) {
    let mut g = g.clone();
    g.json["materials"][0]["normalTexture"]["extensions"] =
        json!({"KHR_texture_transform": {"scale": [1.0, "two"]}});
    let p = gltf_gen::write_gltf_parts(d, "xform_bad", &g, false);
    let e = specula::internals::scene::load(p.to_str().unwrap())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("xform_bad")
            && e.contains("normalTexture")
            && e.contains("KHR_texture_transform"),
        "{e}"
    );
}

#[test]
fn gltf_vertex_colours_are_read_from_color_0() {
    // COLOR_0 pointed at the NORMAL accessor (VEC3 float, the quad's (0, 0, 1)): every vertex
    // gets that colour, and a scene with colours takes the per-pixel path.
    let d = temp_dir("gltf_colors");
    let mut g = gltf_gen::build(&GenOptions::default());
    let prim = &mut g.json["meshes"][0]["primitives"][0];
    let normals = prim["attributes"]["NORMAL"].clone();
    prim["attributes"]["COLOR_0"] = normals;
    let s = load(&gltf_gen::write_gltf_parts(&d, "colors", &g, false));
    let m = &s.meshes[0];
    assert_eq!(m.colors.len(), m.positions.len());
    assert!(m.colors.iter().all(|c| *c == Vec3::Z), "{:?}", m.colors);
    assert!(s.has_vertex_colors() && s.is_textured());
    assert!(!s.warnings.iter().any(|w| w.contains("vertex colours")));
}

#[test]
fn gltf_nan_positions_are_dropped_and_counted() {
    let d = temp_dir("gltf_nan");
    let o = GenOptions {
        shape: Shape::Cube,
        ..Default::default()
    };
    let mut g = gltf_gen::build(&o);
    // Vertex 1 (x) is in both triangles of face 0.
    let at = g.positions_offset + 12;
    g.bin[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let s = load(&gltf_gen::write_gltf_parts(&d, "nan", &g, false));
    assert_eq!(s.triangle_count(), 10);
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("dropped 2 triangles with NaN/Inf")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn broken_gltf_files_are_one_line_errors_naming_the_file() {
    let d = temp_dir("gltf_errors");
    let check = |p: &Path, needle: &str| {
        let e = load_err(p);
        let file = p.file_name().unwrap().to_str().unwrap();
        assert!(e.contains(file) && e.contains(needle), "{e}");
        assert!(!e.contains('\n'), "{e}");
    };
    // Missing .bin.
    let o = GenOptions {
        name: "nobin".into(),
        external_bin: true,
        ..Default::default()
    };
    let p = gltf_gen::write_textured_gltf(&d, &o);
    std::fs::remove_file(d.join("nobin.bin")).unwrap();
    check(&p, "buffer 0 ('nobin.bin'): file not found");
    // Truncated GLB, at several lengths.
    let glb = gltf_gen::glb_bytes(&gltf_gen::build(&GenOptions::default()));
    for cut in [0, 7, 12, 30, glb.len() / 2, glb.len() - 1] {
        let p = d.join(format!("cut{cut}.glb"));
        std::fs::write(&p, &glb[..cut]).unwrap();
        let e = load_err(&p);
        assert!(e.contains(&format!("cut{cut}.glb")), "{e}");
    }
    check(&d.join("cut30.glb"), "truncated GLB");
    // An empty .glb, and a .glb that is not one, are named as such (not parsed as JSON).
    check(&d.join("cut0.glb"), "empty file (0 bytes), expected a GLB");
    let p = d.join("text.glb");
    std::fs::write(&p, "PK\x03\x04 something else").unwrap();
    check(&p, "not a GLB file");
    // glTF 1.0: by its asset.version, by its id-keyed layout, and as a version 1 GLB.
    let p = d.join("old.gltf");
    std::fs::write(
        &p,
        r#"{"asset": {"version": "1.0"}, "meshes": {"m": {"primitives": []}}}"#,
    )
    .unwrap();
    check(&p, "glTF 1.0 is not supported; convert it to 2.0");
    let p = d.join("older.gltf");
    std::fs::write(&p, r#"{"meshes": {"m": {}}, "nodes": {"n": {}}}"#).unwrap();
    check(&p, "glTF 1.0 is not supported");
    let mut v1 = glb.clone();
    v1[4..8].copy_from_slice(&1u32.to_le_bytes());
    let p = d.join("v1.glb");
    std::fs::write(&p, &v1).unwrap();
    check(&p, "glTF 1.0 is not supported");
    // Bad JSON.
    let p = d.join("bad.gltf");
    std::fs::write(&p, "{ \"asset\": { \"version\": ").unwrap();
    check(&p, "malformed glTF");
    // Vertex index out of range.
    let mut g = gltf_gen::build(&GenOptions::default());
    let view = g.json["bufferViews"][4]["byteOffset"].as_u64().unwrap() as usize;
    g.bin[view..view + 2].copy_from_slice(&99u16.to_le_bytes());
    let p = gltf_gen::write_gltf_parts(&d, "badindex", &g, false);
    check(&p, "vertex index 99 out of range (4 vertices)");
    // Accessor past its view.
    let mut g = gltf_gen::build(&GenOptions::default());
    g.json["accessors"][0]["count"] = json!(1000);
    let p = gltf_gen::write_gltf_parts(&d, "badaccessor", &g, false);
    check(&p, "runs past the end of its buffer view");
    // Unsupported required extension.
    let mut g = gltf_gen::build(&GenOptions::default());
    // (KHR_texture_basisu is read since tests/texture_formats.rs; DDS images are not.)
    g.json["extensionsRequired"] = json!(["MSFT_texture_dds"]);
    g.json["extensionsUsed"] = json!(["MSFT_texture_dds"]);
    let p = gltf_gen::write_gltf_parts(&d, "dds", &g, false);
    check(&p, "requires extension MSFT_texture_dds");
    // No triangles at all.
    let mut g = gltf_gen::build(&GenOptions::default());
    g.json["meshes"][0]["primitives"][0]["mode"] = json!(1);
    let p = gltf_gen::write_gltf_parts(&d, "lines", &g, false);
    check(&p, "no triangles");
    // A node listed under two parents at every level: 2^24 paths, bounded, refused.
    let mut g = gltf_gen::build(&GenOptions::default());
    let mut nodes: Vec<serde_json::Value> = (0..24)
        .map(|i| json!({"children": [i + 1, i + 1]}))
        .collect();
    nodes.push(json!({"mesh": 0}));
    g.json["nodes"] = json!(nodes);
    g.json["scenes"] = json!([{"nodes": [0]}]);
    let p = gltf_gen::write_gltf_parts(&d, "shared_nodes", &g, false);
    check(&p, "nodes shared between parents");
    // Texture too large is refused naming the image (checked with a 1×9000 PNG).
    let mut g = gltf_gen::build(&GenOptions::default());
    let big = image::GrayImage::new(1, 9000);
    big.save(d.join("big.png")).unwrap();
    g.json["images"][0] = json!({"uri": "big.png", "name": "huge"});
    let p = gltf_gen::write_gltf_parts(&d, "bigtex", &g, false);
    check(&p, "image 'huge' is 1x9000");
}

/// Random byte damage to a GLB and to a `.gltf`'s text: every result is a scene or one error
/// line, never a panic (a deterministic miniature of `scripts/fuzz` target `gltf`).
#[test]
fn damaged_gltf_bytes_never_panic() {
    use specula::internals::texture::TextureSet;
    let o = GenOptions {
        camera: true,
        lights: true,
        ..Default::default()
    };
    let g = gltf_gen::build(&o);
    let glb = gltf_gen::glb_bytes(&g);
    let text = serde_json::to_vec(&gltf_gen::self_contained(&g)).unwrap();
    let json_len = serde_json::to_vec(&g.json).unwrap().len();
    let mut rng = crate::common::Rng(0x9e37_79b9_7f4a_7c15);
    let (mut loaded, mut refused) = (0, 0);
    for round in 0..3000u32 {
        let mut b = if round.is_multiple_of(2) {
            glb.clone()
        } else {
            text.clone()
        };
        for _ in 0..1 + rng.next_u64() % 4 {
            // Half the damage in the JSON (and the GLB header), half anywhere.
            let span = if rng.next_u64().is_multiple_of(2) {
                (20 + json_len).min(b.len())
            } else {
                b.len()
            };
            let i = (rng.next_u64() % span as u64) as usize;
            b[i] = match rng.next_u64() % 3 {
                0 => rng.next_u64() as u8,
                1 => b"0123456789"[(rng.next_u64() % 10) as usize],
                _ => 0xff,
            };
        }
        let mut set = TextureSet::new();
        match scene::gltf::import_bytes(&b, Path::new("damaged.glb"), &mut set, 0) {
            Ok(imp) => {
                for m in &imp.meshes {
                    let n = m.positions.len() as u32;
                    assert!(m.indices.iter().flatten().all(|&i| i < n));
                }
                loaded += 1;
            }
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("damaged.glb") && !e.contains('\n'), "{e}");
                refused += 1;
            }
        }
    }
    // Both outcomes happen: the damage is neither always fatal nor always harmless.
    assert!(
        loaded > 100 && refused > 100,
        "{loaded} loaded, {refused} refused"
    );
}

#[test]
fn gltf_inside_a_toml_scene() {
    let d = temp_dir("gltf_in_toml");
    let o = GenOptions {
        lights: true,
        ..Default::default()
    };
    gltf_gen::write_textured_glb(&d, &o);
    let cam = "[camera]\neye = [0.0, 0.0, 9.0]\ntarget = [0.0, 0.0, 0.0]\n";
    let toml = format!(
        "{cam}[[material]]\nname = \"red\"\nbase_color = [1.0, 0.0, 0.0]\n\
         [[mesh]]\nsphere = {{ radius = 1.0, segments = 8, rings = 4 }}\nmaterial = \"red\"\n\
         [[mesh]]\ngltf = \"model.glb\"\ntranslate = [0.0, 10.0, 0.0]\n"
    );
    std::fs::write(d.join("s.toml"), toml).unwrap();
    let s = load(&d.join("s.toml"));
    assert_eq!(s.meshes.len(), 2);
    let m = &s.meshes[1];
    // entry × node: the quad corner (1, 1, 0) lands at (1, 4, 0) + (0, 10, 0).
    let w = m.transform.transform_point3(m.positions[1]);
    assert!(close(w, Vec3::new(1.0, 14.0, 0.0)), "{w}");
    assert_eq!(s.materials[0].name, "red");
    assert_eq!(s.materials[m.material as usize].name, "textured");
    assert!(
        s.materials[m.material as usize]
            .textures
            .base_color
            .is_some()
    );
    assert_eq!(s.lights.len(), 3);
    assert_eq!(
        s.lights[1].kind,
        LightKind::Point {
            position: Vec3::new(0.0, 13.0, 0.0),
            range: 20.0
        }
    );
    assert_eq!(
        s.camera.eye,
        Vec3::new(0.0, 0.0, 9.0),
        "the TOML camera wins"
    );
    // A mirroring entry on top of the node: winding and tangent sign flipped once more.
    std::fs::write(
        d.join("m.toml"),
        format!("{cam}[[mesh]]\ngltf = \"model.glb\"\nscale = [-1.0, 1.0, 1.0]\n"),
    )
    .unwrap();
    let mirrored = load(&d.join("m.toml"));
    let mm = &mirrored.meshes[0];
    assert!(mm.transform.determinant() < 0.0);
    assert_eq!(mm.indices, [[3, 1, 2], [3, 0, 1]]);
    assert!(mm.tangents.iter().all(|t| t.w == -1.0));
    // `material` does not go with `gltf`.
    let bad = format!(
        "{cam}[[material]]\nname = \"red\"\n[[mesh]]\ngltf = \"model.glb\"\nmaterial = \"red\"\n"
    );
    std::fs::write(d.join("bad.toml"), bad).unwrap();
    let e = load_err(&d.join("bad.toml"));
    assert!(
        e.contains("bad.toml") && e.contains("`material` does not apply to `gltf`"),
        "{e}"
    );
}

const TWO_MATERIAL_OBJ: &str = "mtllib pbr.mtl\n\
    v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n\
    vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
    usemtl metal\nf 1/1 2/2 3/3\n\
    usemtl plastic\nf 1/1 3/3 4/4\n";

const PBR_MTL: &str = "newmtl metal\nKd 0.9 0.8 0.7\nPr 0.25\nPm 1.0\nKe 0.5 0.0 0.0\n\
    map_Kd base.png\nmap_Pr rough.png\nmap_Pm metal.png\nnorm -bm 0.5 normal.png\nmap_Ke glow.png\n\
    newmtl plastic\nKd 0.1 0.2 0.3\nNs 198\n";

fn write_pbr_obj(d: &Path) {
    std::fs::write(d.join("two.obj"), TWO_MATERIAL_OBJ).unwrap();
    std::fs::write(d.join("pbr.mtl"), PBR_MTL).unwrap();
    let save = |name: &str, w: u32, h: u32, c: [u8; 3]| {
        image::RgbImage::from_pixel(w, h, image::Rgb(c))
            .save(d.join(name))
            .unwrap()
    };
    save("base.png", 2, 2, [128, 128, 128]);
    save("rough.png", 4, 4, [200, 0, 0]);
    save("metal.png", 2, 2, [100, 0, 0]);
    save("normal.png", 2, 2, [128, 128, 255]);
    save("glow.png", 2, 2, [255, 255, 255]);
}

#[test]
fn mtl_pbr_keys_are_mapped_and_the_obj_split_per_material() {
    let d = temp_dir("mtl_pbr");
    write_pbr_obj(&d);
    let s = load(&d.join("two.obj"));
    assert_eq!(s.meshes.len(), 2, "one mesh per material");
    assert_eq!(s.triangle_count(), 2);
    let metal = &s.materials[s.meshes[0].material as usize];
    assert_eq!(metal.name, "metal");
    assert_eq!(metal.base_color, Vec3::new(0.9, 0.8, 0.7));
    assert_eq!((metal.roughness, metal.metallic), (0.25, 1.0));
    assert_eq!(metal.emissive, Vec3::new(0.5, 0.0, 0.0));
    assert_eq!(metal.normal_scale, 0.5, "-bm");
    let t = metal.textures;
    assert!(
        near(texel(&s, t.base_color, 0, 0)[0], 0.2158605),
        "map_Kd is sRGB"
    );
    assert!(t.normal.is_some() && t.emissive.is_some());
    // map_Pr (4×4) and map_Pm (2×2) combined: G = roughness map, B = metallic map.
    let info = &s.textures.textures[t.metallic_roughness.unwrap() as usize];
    assert_eq!((info.width(), info.height()), (4, 4));
    let mr = texel(&s, t.metallic_roughness, 3, 3);
    assert!(
        near(mr[1], 200.0 / 255.0) && near(mr[2], 100.0 / 255.0),
        "{mr:?}"
    );
    assert!(
        s.warnings.iter().any(|w| w.contains("resampled")),
        "{:?}",
        s.warnings
    );
    // The OBJ's uvs (v flipped to glTF's down-the-image convention), tangents generated.
    let m = &s.meshes[0];
    assert_eq!(m.uvs.len(), m.positions.len());
    assert!(m.uvs.contains(&glam::Vec2::new(0.0, 1.0)));
    assert_eq!(m.tangents.len(), m.positions.len());
    let plastic = &s.materials[s.meshes[1].material as usize];
    assert_eq!(plastic.name, "plastic");
    assert!(near(plastic.roughness, 0.1), "sqrt(2 / (198 + 2))");
    assert_eq!(plastic.metallic, 0.0);
    assert!(!plastic.textures.any());
    // Loaded directly: default camera framing it, default environment.
    let mut framed = s.clone();
    framed.image.width = 64;
    framed.image.height = 36;
    assert_framed(&framed);
    assert!(matches!(s.environment.source, EnvSource::Map(_)));

    // In TOML: no `material` → the MTL materials; `material` → it overrides all.
    let cam = "[camera]\neye = [0.0, 0.0, 5.0]\ntarget = [0.0, 0.0, 0.0]\n";
    std::fs::write(
        d.join("a.toml"),
        format!("{cam}[[mesh]]\nobj = \"two.obj\"\n"),
    )
    .unwrap();
    let a = load(&d.join("a.toml"));
    let names: Vec<&str> = a
        .meshes
        .iter()
        .map(|m| a.materials[m.material as usize].name.as_str())
        .collect();
    assert_eq!(names, ["metal", "plastic"]);
    std::fs::write(
        d.join("b.toml"),
        format!(
            "{cam}[[material]]\nname = \"grey\"\n[[mesh]]\nobj = \"two.obj\"\nmaterial = \"grey\"\n"
        ),
    )
    .unwrap();
    let b = load(&d.join("b.toml"));
    assert_eq!(b.meshes.len(), 1);
    assert_eq!(b.materials[b.meshes[0].material as usize].name, "grey");
}

#[test]
fn missing_mtl_is_a_warning() {
    let d = temp_dir("mtl_missing");
    std::fs::write(
        d.join("lonely.obj"),
        TWO_MATERIAL_OBJ.replace("pbr.mtl", "gone.mtl"),
    )
    .unwrap();
    let s = load(&d.join("lonely.obj"));
    assert_eq!(s.meshes.len(), 1);
    assert_eq!(s.triangle_count(), 2);
    assert_eq!(s.materials[s.meshes[0].material as usize].name, "default");
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("gone.mtl") && w.contains("file not found")),
        "{:?}",
        s.warnings
    );
}

#[test]
fn mtl_bad_values_and_missing_maps_are_errors_naming_the_file() {
    let d = temp_dir("mtl_errors");
    let obj = TWO_MATERIAL_OBJ.replace("pbr.mtl", "bad.mtl");
    std::fs::write(d.join("m.obj"), obj).unwrap();
    std::fs::write(d.join("bad.mtl"), "newmtl metal\nPr rough\n").unwrap();
    let e = load_err(&d.join("m.obj"));
    assert!(
        e.contains("bad.mtl") && e.contains("Pr 'rough' is not a number"),
        "{e}"
    );
    std::fs::write(d.join("bad.mtl"), "newmtl metal\nmap_Kd nowhere.png\n").unwrap();
    let e = load_err(&d.join("m.obj"));
    assert!(
        e.contains("nowhere.png") && e.contains("file not found"),
        "{e}"
    );
}

#[test]
fn cli_renders_a_glb_and_rejects_a_broken_gltf() {
    use std::process::Command;
    let d = temp_dir("gltf_cli");
    let glb = gltf_gen::write_textured_glb(&d, &GenOptions::default());
    let out = d.join("out.png");
    let o = Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(["render", glb.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--width", "64", "--height", "36"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    // A clean model under the bundled studio map: nothing to warn about.
    assert!(!stderr.contains("warning"), "{stderr}");
    let img = image::open(&out).expect("png decodes");
    assert_eq!((img.width(), img.height()), (64, 36));
    // Nor does a plain render of a built-in scene.
    let o = Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(["render", "textured", "-o", out.to_str().unwrap()])
        .args(["--width", "32", "--height", "18", "-q"])
        .output()
        .unwrap();
    assert!(
        o.status.success() && o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let broken = d.join("broken.gltf");
    std::fs::write(&broken, "{ not json").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_specula"))
        .args([
            "render",
            broken.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].contains("broken.gltf") && lines[0].contains("malformed glTF"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn gltf_warnings_of_one_kind_are_one_line_with_a_count() {
    use specula::internals::scene::gltf::summarize;
    let w = |v: &[&str]| summarize(v.iter().map(|s| s.to_string()).collect());
    assert_eq!(
        w(&[
            "material 'a': alphaMode BLEND ignored (drawn opaque)",
            "2 skins ignored",
            "material 'b': alphaMode BLEND ignored (drawn opaque)",
            "material 'a': alphaMode BLEND ignored (drawn opaque)",
            "material 'c': alphaMode BLEND ignored (drawn opaque)",
            "material 'd': alphaMode BLEND ignored (drawn opaque)",
            "mesh 0 primitive 1: mode POINTS is not supported (TRIANGLES only), skipped",
        ]),
        [
            "alphaMode BLEND ignored (drawn opaque) (4 times: material 'a', material 'b', material 'c' and 1 more)",
            "2 skins ignored",
            "mesh 0 primitive 1: mode POINTS is not supported (TRIANGLES only), skipped",
        ]
    );
    // Through a real file: three materials whose occlusion maps read texCoord 2, one line.
    let d = temp_dir("gltf_warning_counts");
    let mut g = gltf_gen::build(&GenOptions::default());
    let mat = g.json["materials"][0].clone();
    g.json["materials"] = json!([mat.clone(), mat.clone(), mat]);
    for i in 0..3 {
        g.json["materials"][i]["occlusionTexture"]["texCoord"] = json!(2);
        g.json["materials"][i]["name"] = json!(format!("glass{i}"));
    }
    let prim = g.json["meshes"][0]["primitives"][0].clone();
    for i in 1..3 {
        let mut p = prim.clone();
        p["material"] = json!(i);
        push(&mut g.json["meshes"][0]["primitives"], p);
    }
    let s = load(&gltf_gen::write_gltf_parts(&d, "texcoord2", &g, false));
    let tc: Vec<&String> = s
        .warnings
        .iter()
        .filter(|w| w.contains("texCoord 2"))
        .collect();
    assert_eq!(tc.len(), 1, "{:?}", s.warnings);
    assert!(tc[0].contains("3 times: material 'glass0'"), "{tc:?}");
}

/// KHR_mesh_quantization: the Stanford bunny through gltfpack with and without quantization
/// (scripts/make-test-models; 16-bit positions, 8-bit normals, the dequantization in the
/// node transform) renders the same picture as the float file.
#[test]
fn quantized_mesh_renders_like_its_float_original() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf");
    let (w, h) = (128, 96);
    let render = |f: &str| {
        let s = load(&dir.join(f));
        assert!(s.warnings.is_empty(), "{f}: {:?}", s.warnings);
        let tris = s.triangle_count();
        let p = specula::Prepared::new(s).unwrap();
        let opts = specula::RenderOptions::default();
        (tris, p.render_size(w, h, &opts).unwrap())
    };
    let (qt, quant) = render("bunny_quant.glb");
    let (ft, float) = render("bunny_float.glb");
    let bytes = std::fs::read(dir.join("bunny_quant.glb")).unwrap();
    assert!(bytes.windows(21).any(|w| w == b"KHR_mesh_quantization"));
    assert_eq!(qt, ft);
    assert!(
        quant.stats().unwrap().visible_pixels > 2000,
        "the bunny is in view"
    );
    let m = specula::compare(&float, &quant).unwrap();
    println!(
        "quantized vs float bunny: FLIP mean {:.4}, RMSE {:.2e}",
        m.flip_mean, m.rmse
    );
    // Measured: FLIP mean 0.0023, RMSE 1.2e-3 (here and with `specula compare` on the CLI's
    // 128x96 renders): the 16-bit position grid along the silhouette. A misread attribute
    // (signed as unsigned, normalisation dropped) moves or blackens the whole bunny.
    assert!(m.flip_mean < 0.005, "FLIP mean {}", m.flip_mean);
}

/// The JSON chunk of a GLB, edited by `f`, and the GLB rebuilt around it (BIN unchanged).
pub(crate) fn glb_edit(
    bytes: &[u8],
    f: impl FnOnce(&mut serde_json::Value, &mut Vec<u8>),
) -> Vec<u8> {
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
    let json_len = u32_at(12);
    let mut json: serde_json::Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    let bin_at = 20 + json_len;
    let bin_len = u32_at(bin_at);
    let mut bin = bytes[bin_at + 8..bin_at + 8 + bin_len].to_vec();
    f(&mut json, &mut bin);
    let mut j = serde_json::to_vec(&json).unwrap();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let total = 12 + 8 + j.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// Render a test model of tests/data/gltf at 128×96 (no warning allowed).
fn render_test_model(f: &str) -> (usize, specula::Image) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf");
    let s = load(&dir.join(f));
    assert!(s.warnings.is_empty(), "{f}: {:?}", s.warnings);
    let tris = s.triangle_count();
    let p = specula::Prepared::new(s).unwrap();
    let opts = specula::RenderOptions::default();
    (tris, p.render_size(128, 96, &opts).unwrap())
}

#[test]
fn meshopt_compressed_mesh_renders_like_its_float_original() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf");
    let (ft, float) = render_test_model("bunny_float.glb");
    // Measured here: bunny_meshopt.glb (gltfpack -cc: 16-bit positions, 8-bit octahedral
    // normals) FLIP mean 0.0032, RMSE 2.7e-3; bunny_meshopt_exp.glb (-c -vpf: exponential
    // float positions) FLIP mean 0.0023, RMSE 1.3e-3 (`specula compare` on the CLI's 128x96
    // renders: 0.0027 and 0.0020); gltfpack -c without filters renders bit-identical to
    // bunny_quant.glb (CLI, RMSE 0). Bound 0.005: a wrong filter, stride or index decode scrambles the
    // bunny (FLIP mean > 0.05) or fails the index checks.
    for (f, filter) in [
        ("bunny_meshopt.glb", "OCTAHEDRAL"),
        ("bunny_meshopt_exp.glb", "EXPONENTIAL"),
    ] {
        let bytes = std::fs::read(dir.join(f)).unwrap();
        let has = |s: &str| bytes.windows(s.len()).any(|w| w == s.as_bytes());
        assert!(
            has("EXT_meshopt_compression") && has(filter) && has("TRIANGLES"),
            "{f}"
        );
        let (t, img) = render_test_model(f);
        assert_eq!(t, ft, "{f}");
        assert!(
            img.stats().unwrap().visible_pixels > 2000,
            "{f}: the bunny is in view"
        );
        let m = specula::compare(&float, &img).unwrap();
        println!(
            "{f} vs float bunny: FLIP mean {:.4}, RMSE {:.2e}",
            m.flip_mean, m.rmse
        );
        assert!(m.flip_mean < 0.005, "{f}: FLIP mean {}", m.flip_mean);
    }
}

#[test]
fn broken_meshopt_data_is_a_one_line_error_naming_the_file() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf");
    let good = std::fs::read(dir.join("bunny_meshopt.glb")).unwrap();
    let d = temp_dir("gltf_meshopt_broken");
    let ext = |j: &mut serde_json::Value, view: usize| {
        j["bufferViews"][view]["extensions"]["EXT_meshopt_compression"].clone()
    };
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "header",
            // The vertex stream's header byte (0xA0 | version) zeroed.
            glb_edit(&good, |j, bin| {
                let at = ext(j, 0)["byteOffset"].as_u64().unwrap() as usize;
                bin[at] = 0;
            }),
            "buffer view 0: EXT_meshopt_compression: compressed data cannot be decoded",
        ),
        (
            "truncated",
            glb_edit(&good, |j, _| {
                j["bufferViews"][2]["extensions"]["EXT_meshopt_compression"]["byteLength"] =
                    json!(100);
            }),
            "buffer view 2: EXT_meshopt_compression: compressed data cannot be decoded (TRIANGLES",
        ),
        (
            "outside",
            glb_edit(&good, |j, _| {
                j["bufferViews"][1]["extensions"]["EXT_meshopt_compression"]["byteOffset"] =
                    json!(1 << 30);
            }),
            "lie outside buffer 0",
        ),
        (
            "filter",
            glb_edit(&good, |j, _| {
                j["bufferViews"][1]["extensions"]["EXT_meshopt_compression"]["filter"] =
                    json!("SPIRAL");
            }),
            "unknown filter \"SPIRAL\"",
        ),
        (
            "stride",
            glb_edit(&good, |j, _| {
                j["bufferViews"][0]["extensions"]["EXT_meshopt_compression"]["byteStride"] =
                    json!(6);
            }),
            "byteStride 6 is not allowed for mode ATTRIBUTES",
        ),
        (
            "fallback",
            glb_edit(&good, |j, _| {
                j["buffers"][1]["byteLength"] = json!(1u64 << 40);
            }),
            "fallback buffer of 1099511627776 bytes",
        ),
    ];
    for (name, bytes, want) in cases {
        let p = d.join(format!("{name}.glb"));
        std::fs::write(&p, bytes).unwrap();
        let e = load_err(&p);
        assert!(e.contains(&*p.to_string_lossy()), "{name}: {e}");
        assert!(e.contains(want), "{name}: {e}");
        assert!(!e.contains('\n'), "{name}: {e}");
    }
}

/// A meshopt buffer for `decode`: compressed blobs packed 4-aligned in buffer 0, their
/// decoded views laid out in fallback buffer 1.
struct MeshoptCase {
    bin: Vec<u8>,
    views: Vec<serde_json::Value>,
    fallback: usize,
}

impl MeshoptCase {
    fn add(&mut self, blob: &[u8], mode: &str, filter: &str, stride: usize, count: usize) {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let size = stride * count;
        self.views.push(json!({
            "buffer": 1, "byteOffset": self.fallback, "byteLength": size,
            "extensions": {"EXT_meshopt_compression": {
                "buffer": 0, "byteOffset": self.bin.len(), "byteLength": blob.len(),
                "byteStride": stride, "count": count, "mode": mode, "filter": filter}}
        }));
        self.bin.extend_from_slice(blob);
        self.fallback += size;
    }
}

#[test]
fn meshopt_modes_and_filters_decode_to_what_was_encoded() {
    use specula::internals::scene::gltf_meshopt;
    let n = 64;
    let unit = |i: usize, w: f32| {
        let v = Vec4::new(
            (i as f32 * 0.7).sin(),
            (i as f32 * 1.3).cos(),
            (i as f32 * 0.37).sin() - 0.3,
            w,
        );
        let t = v.truncate().normalize();
        [t.x, t.y, t.z, w]
    };
    let normals: Vec<[f32; 4]> = (0..n).map(|i| unit(i, 1.0)).collect();
    let quats: Vec<[f32; 4]> = (0..n)
        .map(|i| {
            let q = Vec4::new(
                (i as f32).sin(),
                (i as f32 * 2.1).cos(),
                0.3,
                (i as f32 * 0.5).cos(),
            )
            .normalize();
            q.to_array()
        })
        .collect();
    let floats: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            [
                i as f32 * 0.013 - 0.4,
                1e3 * (i as f32).sin(),
                -7.5e-4 * i as f32,
            ]
        })
        .collect();
    let tris: Vec<u32> = (0..n as u32 * 3)
        .map(|i| (i * 7 + i / 3) % n as u32)
        .collect();
    let seq: Vec<u32> = (0..n as u32 * 2).map(|i| (i * 5) % 97 + 1000).collect();

    let mut c = MeshoptCase {
        bin: Vec::new(),
        views: Vec::new(),
        fallback: 0,
    };
    let oct8 = meshopt::encode_filter_oct::<i8>(&normals, 8);
    c.add(
        &meshopt::encode_vertex_buffer(&oct8).unwrap(),
        "ATTRIBUTES",
        "OCTAHEDRAL",
        4,
        n,
    );
    let oct16 = meshopt::encode_filter_oct::<i16>(&normals, 16);
    c.add(
        &meshopt::encode_vertex_buffer(&oct16).unwrap(),
        "ATTRIBUTES",
        "OCTAHEDRAL",
        8,
        n,
    );
    let quat = meshopt::encode_filter_quat(&quats, 12);
    c.add(
        &meshopt::encode_vertex_buffer(&quat).unwrap(),
        "ATTRIBUTES",
        "QUATERNION",
        8,
        n,
    );
    let exp = meshopt::encode_filter_exp(&floats, 24, meshopt::EncodeExpMode::SharedVector);
    c.add(
        &meshopt::encode_vertex_buffer(&exp).unwrap(),
        "ATTRIBUTES",
        "EXPONENTIAL",
        12,
        n,
    );
    let plain: Vec<[u8; 8]> = (0..n)
        .map(|i| [i as u8, 3, 0, 255, 9, i as u8 / 2, 1, 2])
        .collect();
    c.add(
        &meshopt::encode_vertex_buffer(&plain).unwrap(),
        "ATTRIBUTES",
        "NONE",
        8,
        n,
    );
    let t = meshopt::encode_index_buffer(&tris, n).unwrap();
    c.add(&t, "TRIANGLES", "NONE", 2, tris.len());
    c.add(&t, "TRIANGLES", "NONE", 4, tris.len());
    let s = meshopt::encode_index_sequence(&seq, 1100).unwrap();
    c.add(&s, "INDICES", "NONE", 2, seq.len());
    c.add(&s, "INDICES", "NONE", 4, seq.len());

    let root_json = json!({
        "asset": {"version": "2.0"},
        "buffers": [
            {"byteLength": c.bin.len()},
            {"byteLength": c.fallback, "extensions": {"EXT_meshopt_compression": {"fallback": true}}}
        ],
        "bufferViews": c.views,
    });
    let root: ::gltf::json::Root = serde_json::from_value(root_json.clone()).unwrap();
    let len = gltf_meshopt::fallback_len(&root, 1).unwrap();
    assert_eq!(len, Some(c.fallback));
    assert_eq!(gltf_meshopt::fallback_len(&root, 0).unwrap(), None);
    let mut buffers = vec![
        ::gltf::buffer::Data(c.bin.clone()),
        ::gltf::buffer::Data(vec![0; c.fallback]),
    ];
    gltf_meshopt::decode(&root, &mut buffers).unwrap();
    let out = &buffers[1].0;
    let view = |k: usize| {
        let v = &root_json["bufferViews"][k];
        let o = v["byteOffset"].as_u64().unwrap() as usize;
        &out[o..o + v["byteLength"].as_u64().unwrap() as usize]
    };
    let i16s = |b: &[u8]| -> Vec<f32> {
        b.chunks(2)
            .map(|c| i16::from_le_bytes([c[0], c[1]]) as f32 / 32767.0)
            .collect()
    };
    for i in 0..n {
        let want = Vec3::from_slice(&normals[i]);
        let b = &view(0)[i * 4..i * 4 + 3];
        let got8 = Vec3::new(b[0] as i8 as f32, b[1] as i8 as f32, b[2] as i8 as f32) / 127.0;
        // 8-bit octahedral: about 1/127 per axis.
        assert!(
            (got8 - want).abs().max_element() < 0.03,
            "oct8 {i}: {got8} vs {want}"
        );
        let g = i16s(&view(1)[i * 8..i * 8 + 6]);
        let got16 = Vec3::new(g[0], g[1], g[2]);
        assert!(
            (got16 - want).abs().max_element() < 1e-3,
            "oct16 {i}: {got16} vs {want}"
        );
        let q = i16s(&view(2)[i * 8..i * 8 + 8]);
        let (got, want) = (Vec4::from_slice(&q), Vec4::from_array(quats[i]));
        // 12-bit components; q and -q are the same rotation.
        let err = (got - want)
            .abs()
            .max_element()
            .min((got + want).abs().max_element());
        assert!(err < 2e-3, "quat {i}: {got} vs {want}");
        for k in 0..3 {
            let b = &view(3)[i * 12 + k * 4..i * 12 + k * 4 + 4];
            let got = f32::from_le_bytes(b.try_into().unwrap());
            let want = floats[i][k];
            // 24-bit mantissa with the exponent shared per vector: relative to the largest.
            let scale = floats[i].iter().fold(0f32, |m, v| m.max(v.abs()));
            assert!(
                (got - want).abs() <= scale * 1e-6,
                "exp {i}.{k}: {got} vs {want}"
            );
        }
        assert_eq!(&view(4)[i * 8..i * 8 + 8], &plain[i], "plain vertex {i}");
    }
    let u16s: Vec<u32> = view(5)
        .chunks(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]) as u32)
        .collect();
    let u32s: Vec<u32> = view(6)
        .chunks(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    // The triangle codec may rotate a triangle's corners (winding kept): compare as rotations.
    let canon = |t: &[u32]| {
        let r = (0..3).min_by_key(|&k| t[k]).unwrap();
        [t[r], t[(r + 1) % 3], t[(r + 2) % 3]]
    };
    for (k, (a, b)) in u16s.chunks(3).zip(tris.chunks(3)).enumerate() {
        assert_eq!(canon(a), canon(b), "triangle {k} (16-bit)");
    }
    assert_eq!(u16s, u32s, "16- and 32-bit triangle outputs agree");
    let s16: Vec<u32> = view(7)
        .chunks(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]) as u32)
        .collect();
    let s32: Vec<u32> = view(8)
        .chunks(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert_eq!(s16, seq);
    assert_eq!(s32, seq);
}

#[test]
fn draco_compressed_mesh_renders_like_its_float_original() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf");
    let bytes = std::fs::read(dir.join("bunny_draco.glb")).unwrap();
    assert!(
        bytes
            .windows(26)
            .any(|w| w == b"KHR_draco_mesh_compression")
    );
    let (ft, float) = render_test_model("bunny_float.glb");
    let (dt, draco) = render_test_model("bunny_draco.glb");
    assert_eq!(dt, ft, "same triangle count");
    assert!(
        draco.stats().unwrap().visible_pixels > 2000,
        "the bunny is in view"
    );
    let m = specula::compare(&float, &draco).unwrap();
    println!(
        "draco vs float bunny: FLIP mean {:.4}, RMSE {:.2e}",
        m.flip_mean, m.rmse
    );
    // Measured here: FLIP mean 0.0036, RMSE 6.3e-3 (gltf-pipeline -d quantises positions
    // to 11 bits, normals to 8); bound DRACO_FLIP. A misread attribute id, a lost point map
    // or swapped indices scramble the bunny (FLIP mean > 0.05).
    assert!(m.flip_mean < DRACO_FLIP, "FLIP mean {}", m.flip_mean);
}

/// Bound on the Draco bunny's FLIP mean against the float one (measured 0.0036, see the
/// test that uses it; coarser quantisation than gltfpack's, hence above meshopt's 0.005).
const DRACO_FLIP: f64 = 0.01;

#[test]
fn broken_draco_data_is_a_one_line_error_naming_the_file() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf");
    let good = std::fs::read(dir.join("bunny_draco.glb")).unwrap();
    let d = temp_dir("gltf_draco_broken");
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "truncated",
            glb_edit(&good, |j, _| {
                let l = j["bufferViews"][0]["byteLength"].as_u64().unwrap();
                j["bufferViews"][0]["byteLength"] = json!(l / 2);
            }),
            "mesh 0 primitive 0: KHR_draco_mesh_compression: the Draco stream cannot be decoded",
        ),
        (
            "garbled",
            glb_edit(&good, |_, bin| {
                for i in (40..bin.len()).step_by(7) {
                    bin[i] ^= 0x5a;
                }
            }),
            "KHR_draco_mesh_compression",
        ),
        (
            "id",
            glb_edit(&good, |j, _| {
                j["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["attributes"]
                    ["NORMAL"] = json!(7);
            }),
            "attribute NORMAL: id 7 is not in the Draco stream",
        ),
    ];
    for (name, bytes, want) in cases {
        let p = d.join(format!("{name}.glb"));
        std::fs::write(&p, bytes).unwrap();
        let e = load_err(&p);
        assert!(e.contains(&*p.to_string_lossy()), "{name}: {e}");
        assert!(e.contains(want), "{name}: {e}");
        assert!(!e.contains('\n'), "{name}: {e}");
    }
}

/// The bunny with a camera node named 'closeup' 0.6 in front of it, 20° field of view: it
/// sees only the middle of the bunny.
fn bunny_with_closeup_camera(d: &Path) -> std::path::PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf");
    let good = std::fs::read(dir.join("bunny_float.glb")).unwrap();
    let bytes = glb_edit(&good, |j, _| {
        j["cameras"] = json!([{"name": "closeup", "type": "perspective",
            "perspective": {"yfov": 0.35, "znear": 0.01}}]);
        let nodes = j["nodes"].as_array_mut().unwrap();
        nodes.push(json!({"camera": 0, "translation": [0.1, 0.2, 0.6]}));
        let n = nodes.len() - 1;
        push(&mut j["scenes"][0]["nodes"], json!(n));
    });
    let p = d.join("closeup.glb");
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Normalised device coordinates of `p` through `cam` (None when behind the eye).
fn ndc(cam: &scene::Camera, aspect: f32, p: Vec3) -> Option<glam::Vec2> {
    let c = cam.projection(aspect) * cam.view() * p.extend(1.0);
    (c.w > 0.0).then(|| glam::Vec2::new(c.x / c.w, c.y / c.w))
}

#[test]
fn fit_keeps_every_corner_of_the_model_in_view() {
    use specula::internals::scene::{CameraSource, fit};
    let d = temp_dir("gltf_fit");
    let p = bunny_with_closeup_camera(&d);
    let (s, source) = scene::load_described(p.to_str().unwrap()).unwrap();
    assert_eq!(source, CameraSource::File("closeup".into()));
    let (lo, hi) = fit::world_bounds(&s.meshes).unwrap();
    let corners: Vec<Vec3> = (0..8)
        .map(|i| Vec3::select(glam::BVec3::new(i & 1 != 0, i & 2 != 0, i & 4 != 0), hi, lo))
        .collect();
    let inside = |cam: &scene::Camera, aspect: f32| {
        corners
            .iter()
            .all(|&c| ndc(cam, aspect, c).is_some_and(|n| n.abs().max_element() <= 1.0))
    };
    for aspect in [16.0 / 9.0, 1.0, 0.5] {
        // The file's own camera cuts the bunny off, whatever the aspect.
        assert!(
            !inside(&s.camera, aspect),
            "aspect {aspect}: the close-up sees it all"
        );
        let f = fit::fit_camera(&s.camera, &s.meshes, aspect);
        assert!(
            inside(&f, aspect),
            "aspect {aspect}: a corner is outside the fitted view"
        );
        // Same view direction, up and field of view.
        let dir = |c: &scene::Camera| (c.target - c.eye).normalize();
        assert!((dir(&f) - dir(&s.camera)).length() < 1e-5);
        assert_eq!((f.up, f.fov_y), (s.camera.up, s.camera.fov_y));
        // Not absurdly far: some corner uses at least half of the narrower half-extent.
        let most = corners
            .iter()
            .map(|&c| ndc(&f, aspect, c).unwrap().abs().max_element())
            .fold(0.0f32, f32::max);
        assert!(
            most > 0.5,
            "aspect {aspect}: fitted view is too far ({most})"
        );
    }
}

#[test]
fn cli_fit_says_which_camera_it_used() {
    use std::process::Command;
    let d = temp_dir("gltf_fit_cli");
    let closeup = bunny_with_closeup_camera(&d);
    let plain = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/gltf/bunny_float.glb");
    let out = d.join("out.png");
    let run = |model: &Path, fit: bool| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_specula"));
        c.args([
            "render",
            model.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ])
        .args(["--width", "32", "--height", "24"]);
        if fit {
            c.arg("--fit");
        }
        let o = c.output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{e}");
        e
    };
    let e = run(&closeup, false);
    assert!(e.contains("camera: the file's camera 'closeup'"), "{e}");
    let e = run(&closeup, true);
    assert!(
        e.contains("camera: fitted to the model, view direction of the file's camera 'closeup'"),
        "{e}"
    );
    let e = run(&plain, true);
    assert!(
        e.contains("fitted to the model, view direction of the default camera"),
        "{e}"
    );
    let e = run(&plain, false);
    assert!(
        e.contains("camera: the default camera (the file has none)"),
        "{e}"
    );
}

/// Real third-party models that `scripts/install-test-deps` fetches into .deps/models/
/// (SPECULA_TEST_MODELS overrides the folder): file, the warnings each must print (their
/// text after the file name), and a minimum of covered pixels at 128×96 under the default
/// camera.
const REAL_MODELS: &[(&str, &[&str], u64)] = &[
    // @pmndrs/assets 1.7.0 (npm, CC0): glTF-Transform output, KHR_draco_mesh_compression.
    // Minimum coverage: well under what they cover (printed by the test), above nothing.
    // The bunny's material is alphaMode BLEND: drawn blended, no warning.
    ("pmndrs/bunny.glb", &[], 300),
    ("pmndrs/pmndrs.glb", &[], 300),
    ("pmndrs/suzi.glb", &[], 300),
];

#[test]
fn real_third_party_models_render() {
    let dir = std::env::var_os("SPECULA_TEST_MODELS")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join(".deps/models"));
    let ci = std::env::var("CI").is_ok_and(|v| v == "true");
    for &(file, warnings, min_pixels) in REAL_MODELS {
        let p = dir.join(file);
        if !p.exists() {
            // Under CI a missing model fails the run; elsewhere the skip is said out loud.
            assert!(
                !ci,
                "{}: missing; scripts/install-test-deps fetches it",
                p.display()
            );
            eprintln!(
                "SKIPPED {}: missing (run scripts/install-test-deps)",
                p.display()
            );
            continue;
        }
        let s = load(&p);
        let prefix = format!("{}: ", p.display());
        let got: Vec<String> = s
            .warnings
            .iter()
            .map(|w| w.strip_prefix(&prefix).unwrap_or(w).to_string())
            .collect();
        assert_eq!(got, warnings, "{file}: warnings");
        let prepared = specula::Prepared::new(s).unwrap();
        let img = prepared
            .render_size(128, 96, &specula::RenderOptions::default())
            .unwrap();
        assert!(
            img.linear().iter().all(|c| c.is_finite()),
            "{file}: NaN or inf pixel"
        );
        // Opaque pixels plus those only alpha-blended surfaces cover (the bunny's).
        let st = img.stats().unwrap();
        let blended = st.blend_coverage.0.iter().filter(|&&c| c > 0.0).count() as u64;
        let covered = st.visible_pixels + blended;
        println!("{file}: {covered} covered pixels of 128x96");
        assert!(
            covered >= min_pixels,
            "{file}: only {covered} pixels covered"
        );
    }
}
