//! A procedural glTF 2.0 writer for tests: a textured quad or cube with every texture slot
//! filled, a two-level TRS node hierarchy, optionally a camera and KHR lights, written as
//! `.gltf` (buffer as a data URI or a separate `.bin`) or `.glb`. The content is fixed and
//! documented below so tests can assert exact values; [`build`] gives the JSON and binary
//! before writing so a test can break them on purpose.
//!
//! Content (all of it at its documented place):
//! - mesh 0 "shape", one primitive, material 0; vertices: quad = 4 corners (±1, ±1, 0) facing
//!   +Z; cube = 24 vertices of the cube [−1, 1]³, 4 per face, face normals. Each face's
//!   corners in order: uv (0,0), (1,0), (1,1), (0,1) at (−t + b), (t + b), (t − b), (−t − b)
//!   where t is the face tangent (u direction) and b = n × t; the quad's face has n = +Z,
//!   t = +X. Tangents (when asked) are (t, +1). Triangles [3,2,1], [3,1,0] per face
//!   (counter-clockwise seen from outside).
//! - node 0 "root": translation (1, 2, 3), rotation 90° about +Y, scale 2, child node 1;
//!   node 1 "child": translation (0.5, 0, 0), mesh 0. So object point p lands at
//!   T(1,2,3)·Ry(90°)·S(2)·(p + (0.5, 0, 0)); quad corner (1, 1, 0) lands at (1, 4, 0).
//! - material 0 "textured": baseColorFactor (1, 0.5, 0.25, 1), metallic 0.9, roughness 0.6,
//!   normal scale 0.8, occlusion strength 0.7, emissiveFactor (1, 1, 1) ×
//!   KHR_materials_emissive_strength 2, doubleSided.
//! - images (PNG, in buffer views): 0 base colour 4×4 checker, texel (x + y) even = sRGB
//!   grey 128, odd = (255, 64, 0); 1 metallic-roughness 2×2 (0, 128, 255); 2 normal 2×2
//!   (128, 128, 255); 3 occlusion 2×2 (64, 0, 0); 4 emissive 2×2 sRGB (255, 128, 0).
//! - samplers: 0 REPEAT/REPEAT (linear filters), 1 CLAMP_TO_EDGE (s) / MIRRORED_REPEAT (t).
//!   Textures: base colour, normal, emissive use sampler 0; metallic-roughness and occlusion
//!   sampler 1.
//! - camera (option): node 2 at (0, 0, 5), perspective yfov 0.8 rad, znear 0.1, aspect 1.5.
//! - lights (option): node 3 directional, white, intensity 3, rotated −90° about X (points
//!   down −Y); node 4 point at (0, 3, 0), colour (1, 0.5, 0.25), intensity 10, range 20;
//!   node 5 spot at (2, 0, 0) pointing −Z, white, intensity 5, cones 0.3 / 0.6 rad.

use serde_json::{Value, json};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shape {
    Quad,
    Cube,
}

/// What to generate.
#[derive(Clone, Debug)]
pub struct GenOptions {
    /// File stem of what is written.
    pub name: String,
    pub shape: Shape,
    /// Write a TANGENT attribute.
    pub tangents: bool,
    /// Add the camera node.
    pub camera: bool,
    /// Add the three KHR_lights_punctual lights.
    pub lights: bool,
    /// `.gltf` only: the buffer in `<name>.bin` instead of a data URI.
    pub external_bin: bool,
    /// Index component size in bytes: 1, 2 or 4.
    pub index_bytes: u8,
}

impl Default for GenOptions {
    fn default() -> Self {
        Self {
            name: "model".into(),
            shape: Shape::Quad,
            tangents: true,
            camera: false,
            lights: false,
            external_bin: false,
            index_bytes: 2,
        }
    }
}

/// The generated document before writing: the JSON (its buffer 0 has no `uri` yet) and the
/// binary buffer; `positions_offset` is where vertex 0's POSITION starts in `bin`.
#[derive(Clone)]
pub struct Generated {
    pub json: Value,
    pub bin: Vec<u8>,
    pub positions_offset: usize,
}

/// Standard base64 with padding.
pub fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for i in 0..4 {
            if i <= c.len() {
                out.push(A[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Pad to a multiple of 4 bytes (glTF's alignment of views and GLB chunks).
fn pad4(v: &mut Vec<u8>, byte: u8) {
    while !v.len().is_multiple_of(4) {
        v.push(byte);
    }
}

fn png(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> Vec<u8> {
    let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb(f(x, y)));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("encode png");
    out.into_inner()
}

/// An RGBA PNG of `w`×`h` texels `f(x, y)`.
pub fn png_rgba(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 4]) -> Vec<u8> {
    let img = image::RgbaImage::from_fn(w, h, |x, y| image::Rgba(f(x, y)));
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("encode png");
    out.into_inner()
}

/// Append `png` to `g` as a new image (in a buffer view) and a texture of it with sampler
/// 0; returns the texture's index.
pub fn add_texture(g: &mut Generated, png: &[u8]) -> usize {
    pad4(&mut g.bin, 0);
    let views = g.json["bufferViews"].as_array_mut().unwrap();
    views.push(json!({"buffer": 0, "byteOffset": g.bin.len(), "byteLength": png.len()}));
    let view = views.len() - 1;
    g.bin.extend_from_slice(png);
    pad4(&mut g.bin, 0);
    g.json["buffers"][0]["byteLength"] = json!(g.bin.len());
    let images = g.json["images"].as_array_mut().unwrap();
    images.push(json!({"bufferView": view, "mimeType": "image/png"}));
    let image = images.len() - 1;
    let textures = g.json["textures"].as_array_mut().unwrap();
    textures.push(json!({"source": image, "sampler": 0}));
    textures.len() - 1
}

/// The shape's vertices: positions, normals, uvs, tangents, and its triangle indices.
#[allow(clippy::type_complexity)]
fn geometry(
    shape: Shape,
) -> (
    Vec<[f32; 3]>,
    Vec<[f32; 3]>,
    Vec<[f32; 2]>,
    Vec<[f32; 4]>,
    Vec<u32>,
) {
    let faces: &[([f32; 3], [f32; 3])] = match shape {
        Shape::Quad => &[([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])],
        Shape::Cube => &[
            ([1.0, 0.0, 0.0], [0.0, 0.0, -1.0]),
            ([-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
            ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),
            ([0.0, -1.0, 0.0], [1.0, 0.0, 0.0]),
            ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
            ([0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]),
        ],
    };
    let (mut p, mut n, mut uv, mut t, mut idx) = (vec![], vec![], vec![], vec![], vec![]);
    for &(nn, tt) in faces {
        let b = [
            nn[1] * tt[2] - nn[2] * tt[1],
            nn[2] * tt[0] - nn[0] * tt[2],
            nn[0] * tt[1] - nn[1] * tt[0],
        ];
        let depth = if shape == Shape::Quad { 0.0 } else { 1.0 };
        let base = p.len() as u32;
        for (su, sv, u, v) in [
            (-1.0, 1.0, 0.0, 0.0),
            (1.0, 1.0, 1.0, 0.0),
            (1.0, -1.0, 1.0, 1.0),
            (-1.0, -1.0, 0.0, 1.0),
        ] {
            p.push(std::array::from_fn(|k| {
                nn[k] * depth + tt[k] * su + b[k] * sv
            }));
            n.push(nn);
            uv.push([u, v]);
            t.push([tt[0], tt[1], tt[2], 1.0]);
        }
        idx.extend([3, 2, 1, 3, 1, 0].map(|i| base + i));
    }
    (p, n, uv, t, idx)
}

/// Build the document (see the module documentation for its content).
pub fn build(opts: &GenOptions) -> Generated {
    let (pos, nrm, uv, tan, idx) = geometry(opts.shape);
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut push_view = |bin: &mut Vec<u8>, bytes: &[u8], target: Option<u32>| -> usize {
        pad4(bin, 0);
        let mut v = json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        bin.extend_from_slice(bytes);
        views.push(v);
        views.len() - 1
    };
    let f32s = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let positions_offset = bin.len();
    let vp = push_view(&mut bin, &f32s(&pos.concat()), Some(34962));
    let vn = push_view(&mut bin, &f32s(&nrm.concat()), Some(34962));
    let vu = push_view(&mut bin, &f32s(&uv.concat()), Some(34962));
    let vt = push_view(&mut bin, &f32s(&tan.concat()), Some(34962));
    let (ibytes, itype): (Vec<u8>, u32) = match opts.index_bytes {
        1 => (idx.iter().map(|&i| i as u8).collect(), 5121),
        4 => (idx.iter().flat_map(|i| i.to_le_bytes()).collect(), 5125),
        _ => (
            idx.iter().flat_map(|&i| (i as u16).to_le_bytes()).collect(),
            5123,
        ),
    };
    let vi = push_view(&mut bin, &ibytes, Some(34963));
    let images = [
        png(4, 4, |x, y| {
            if (x + y) % 2 == 0 {
                [128, 128, 128]
            } else {
                [255, 64, 0]
            }
        }),
        png(2, 2, |_, _| [0, 128, 255]),
        png(2, 2, |_, _| [128, 128, 255]),
        png(2, 2, |_, _| [64, 0, 0]),
        png(2, 2, |_, _| [255, 128, 0]),
    ];
    let image_views: Vec<usize> = images
        .iter()
        .map(|b| push_view(&mut bin, b, None))
        .collect();
    pad4(&mut bin, 0);
    let nv = pos.len();
    let mut attributes = json!({"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2});
    if opts.tangents {
        attributes["TANGENT"] = json!(3);
    }
    let (lo, hi) = pos
        .iter()
        .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), p| {
            (
                std::array::from_fn(|k| lo[k].min(p[k])),
                std::array::from_fn(|k| hi[k].max(p[k])),
            )
        });
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let mut nodes = vec![
        json!({"name": "root", "translation": [1.0, 2.0, 3.0], "rotation": [0.0, s, 0.0, s], "scale": [2.0, 2.0, 2.0], "children": [1]}),
        json!({"name": "child", "translation": [0.5, 0.0, 0.0], "mesh": 0}),
    ];
    let mut roots = vec![0];
    let mut extensions_used = vec!["KHR_materials_emissive_strength"];
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "specula tests/gltf_gen.rs"},
        "scene": 0,
        "buffers": [{"byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": [
            {"bufferView": vp, "componentType": 5126, "count": nv, "type": "VEC3", "min": lo, "max": hi},
            {"bufferView": vn, "componentType": 5126, "count": nv, "type": "VEC3"},
            {"bufferView": vu, "componentType": 5126, "count": nv, "type": "VEC2"},
            {"bufferView": vt, "componentType": 5126, "count": nv, "type": "VEC4"},
            {"bufferView": vi, "componentType": itype, "count": idx.len(), "type": "SCALAR"},
        ],
        "images": image_views.iter().map(|v| json!({"bufferView": v, "mimeType": "image/png"})).collect::<Vec<_>>(),
        "samplers": [
            {"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497},
            {"wrapS": 33071, "wrapT": 33648},
        ],
        "textures": [
            {"source": 0, "sampler": 0},
            {"source": 1, "sampler": 1},
            {"source": 2, "sampler": 0},
            {"source": 3, "sampler": 1},
            {"source": 4, "sampler": 0},
        ],
        "materials": [{
            "name": "textured",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1.0, 0.5, 0.25, 1.0],
                "metallicFactor": 0.9,
                "roughnessFactor": 0.6,
                "baseColorTexture": {"index": 0},
                "metallicRoughnessTexture": {"index": 1},
            },
            "normalTexture": {"index": 2, "scale": 0.8},
            "occlusionTexture": {"index": 3, "strength": 0.7},
            "emissiveTexture": {"index": 4},
            "emissiveFactor": [1.0, 1.0, 1.0],
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2.0}},
            "doubleSided": true,
        }],
        "meshes": [{"name": "shape", "primitives": [{"attributes": attributes, "indices": 4, "material": 0}]}],
    });
    if opts.camera {
        doc["cameras"] = json!([{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.1, "aspectRatio": 1.5}}]);
        roots.push(nodes.len());
        nodes.push(json!({"name": "camera", "translation": [0.0, 0.0, 5.0], "camera": 0}));
    }
    if opts.lights {
        extensions_used.push("KHR_lights_punctual");
        doc["extensions"] = json!({"KHR_lights_punctual": {"lights": [
            {"type": "directional", "color": [1.0, 1.0, 1.0], "intensity": 3.0},
            {"type": "point", "color": [1.0, 0.5, 0.25], "intensity": 10.0, "range": 20.0},
            {"type": "spot", "intensity": 5.0, "spot": {"innerConeAngle": 0.3, "outerConeAngle": 0.6}},
        ]}});
        for (i, node) in [
            json!({"name": "sun", "rotation": [-s, 0.0, 0.0, s]}),
            json!({"name": "bulb", "translation": [0.0, 3.0, 0.0]}),
            json!({"name": "spot", "translation": [2.0, 0.0, 0.0]}),
        ]
        .into_iter()
        .enumerate()
        {
            let mut node = node;
            node["extensions"] = json!({"KHR_lights_punctual": {"light": i}});
            roots.push(nodes.len());
            nodes.push(node);
        }
    }
    doc["nodes"] = json!(nodes);
    doc["scenes"] = json!([{"nodes": roots}]);
    doc["extensionsUsed"] = json!(extensions_used);
    Generated {
        json: doc,
        bin,
        positions_offset,
    }
}

/// Write `g` as `<dir>/<name>.gltf`: the buffer as a data URI, or as `<name>.bin` next to it.
pub fn write_gltf_parts(dir: &Path, name: &str, g: &Generated, external_bin: bool) -> PathBuf {
    let json = if external_bin {
        let bin = format!("{name}.bin");
        std::fs::write(dir.join(&bin), &g.bin).expect("write bin");
        let mut json = g.json.clone();
        json["buffers"][0]["uri"] = json!(bin);
        json
    } else {
        self_contained(g)
    };
    let path = dir.join(format!("{name}.gltf"));
    std::fs::write(&path, serde_json::to_string_pretty(&json).unwrap()).expect("write gltf");
    path
}

/// `g`'s JSON with its buffer as a data URI: a complete `.gltf`.
pub fn self_contained(g: &Generated) -> Value {
    let mut json = g.json.clone();
    json["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&g.bin)
    ));
    json
}

/// `g` as GLB bytes (JSON chunk, then the buffer as the BIN chunk).
pub fn glb_bytes(g: &Generated) -> Vec<u8> {
    let mut json = serde_json::to_vec(&g.json).unwrap();
    pad4(&mut json, b' ');
    let mut bin = g.bin.clone();
    pad4(&mut bin, 0);
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

/// Write the textured model as `<dir>/<opts.name>.gltf` (and `.bin` when asked); returns its
/// path.
pub fn write_textured_gltf(dir: &Path, opts: &GenOptions) -> PathBuf {
    write_gltf_parts(dir, &opts.name, &build(opts), opts.external_bin)
}

/// Write the textured model as `<dir>/<opts.name>.glb`; returns its path.
pub fn write_textured_glb(dir: &Path, opts: &GenOptions) -> PathBuf {
    let path = dir.join(format!("{}.glb", opts.name));
    std::fs::write(&path, glb_bytes(&build(opts))).expect("write glb");
    path
}

/// Give material 0 of `g` the material extensions in `ext` (an object of extension name →
/// its JSON, merged into the material's `extensions`) and list them in `extensionsUsed`.
pub fn with_material_extensions(g: &mut Generated, ext: Value) {
    if g.json["materials"][0].get("extensions").is_none() {
        g.json["materials"][0]["extensions"] = json!({});
    }
    for (k, v) in ext.as_object().expect("an object of extensions") {
        g.json["materials"][0]["extensions"][k] = v.clone();
        let used = g.json["extensionsUsed"]
            .as_array_mut()
            .expect("extensionsUsed");
        if !used.iter().any(|u| u == k) {
            used.push(json!(k));
        }
    }
}

/// Add a second column to `g`: material 1 = a copy of material 0 with the extensions `ext`
/// merged in, mesh 1 = mesh 0 with material 1, drawn by a new root node translated by
/// `offset` (world units) — the layout of Khronos's extension test models (the plain
/// material next to the extended one).
pub fn with_extended_column(g: &mut Generated, ext: Value, offset: [f32; 3]) {
    let mut mat = g.json["materials"][0].clone();
    mat["name"] = json!("extended");
    if mat.get("extensions").is_none() {
        mat["extensions"] = json!({});
    }
    for (k, v) in ext.as_object().expect("an object of extensions") {
        mat["extensions"][k] = v.clone();
        let used = g.json["extensionsUsed"]
            .as_array_mut()
            .expect("extensionsUsed");
        if !used.iter().any(|u| u == k) {
            used.push(json!(k));
        }
    }
    g.json["materials"].as_array_mut().unwrap().push(mat);
    let mut mesh = g.json["meshes"][0].clone();
    for p in mesh["primitives"].as_array_mut().unwrap() {
        p["material"] = json!(1);
    }
    g.json["meshes"].as_array_mut().unwrap().push(mesh);
    let meshes = g.json["meshes"].as_array().unwrap().len();
    let nodes = g.json["nodes"].as_array_mut().unwrap();
    // The original column is drawn by node 0 → node 1 (with its transforms); the new one by
    // a copy of that chain: a root at `offset` × node 0's own transform.
    let mut root = nodes[0].clone();
    let mut child = nodes[1].clone();
    child["mesh"] = json!(meshes - 1);
    let child_idx = nodes.len();
    nodes.push(child);
    root["children"] = json!([child_idx]);
    let t = root["translation"].as_array().cloned().unwrap_or_default();
    let tv: Vec<f64> = (0..3)
        .map(|i| t.get(i).and_then(Value::as_f64).unwrap_or(0.0) + offset[i] as f64)
        .collect();
    root["translation"] = json!(tv);
    root["name"] = json!("extended root");
    let root_idx = nodes.len();
    nodes.push(root);
    g.json["scenes"][0]["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!(root_idx));
}
