//! glTF 2.0 scenes (`.gltf` with external or data-URI buffers and images, and `.glb`)
//! through the `gltf` crate.
//!
//! Takes: a glTF file. Produces: meshes in world placement (one [`Mesh`] per triangle
//! primitive, `transform` = the node's composed world matrix), metallic-roughness materials
//! with their textures (added to a [`TextureSet`]), KHR_lights_punctual lights and the first
//! perspective camera — either as a whole [`Scene`] ([`load`], used by `specula render
//! model.glb`) or as parts to merge into a TOML scene ([`import`], `[[mesh]] gltf = …`).
//!
//! Why here and not in the renderers: the renderers take a validated [`Scene`] and nothing
//! else, so everything a glTF can hold that they do not do is decided here, once — dropped
//! with a warning naming it (alpha modes, colour sets past COLOR_0, skins, morph targets, animations,
//! texture coordinate sets past 1, nearest filtering, unknown extensions)
//! or refused with one error line naming the file (a required extension we lack, broken
//! buffers, accessors or indices out of range). Nothing in a file can make this module panic:
//! every accessor is bounds-checked before the `gltf` reader touches it and every index is
//! checked before use.
//!
//! Compressed meshes: `KHR_mesh_quantization`'s integer attributes (bytes or shorts,
//! normalised or not) are read by [`read_quantized`] since the crate's reader takes floats
//! only; `EXT_meshopt_compression` views are decoded into their buffers right after the
//! buffers load (`gltf_meshopt`), before anything reads an accessor;
//! `KHR_draco_mesh_compression` primitives are decoded and rewritten as ordinary ones
//! right after that (`gltf_draco`).
//!
//! Texture images: PNG and JPEG through the crate; WebP (`EXT_texture_webp`) and KTX2
//! (`KHR_texture_basisu`) through `gltf_image`, which also picks the image a texture's
//! extension names over its core `source` (docs/textures-compressed.md).
//!
//! Conventions kept from glTF: the default material is white, metallic 1, roughness 1;
//! F0 of dielectrics is 0.04 (our `reflectance` 0.5) unless `KHR_materials_ior` /
//! `KHR_materials_specular` set it; `KHR_materials_clearcoat`, `_sheen`,
//! `_transmission` / `_volume` likewise (factors and textures — each texture multiplies its
//! factor, `Ctx::ext_texture`; see `brdf::transmission`); base colour, emissive,
//! sheenColorTexture and specularColorTexture are sRGB, the others linear
//! (specularTexture and sheenRoughnessTexture are their alpha); point and spot intensities are candela (our radiant intensity),
//! directional intensity is lux (our illuminance). A node whose transform mirrors (negative
//! determinant) gets its triangles' winding swapped and its tangents' bitangent sign
//! negated, so front faces stay counter-clockwise in world space and the renderer's
//! B = w · N × T (world vectors) still points where the file meant.

use super::CameraSource;
use super::{Camera, Light, LightKind, Material, MaterialTextures, Mesh, Scene, obj};
use super::{gltf_draco, gltf_image, gltf_meshopt};
use crate::error::{Error, Result};
use crate::texture::{ColorSpace, MAX_TEXTURE_DIM, TextureSet, Wrap};
use glam::{Affine2, Mat4, Vec2, Vec3, Vec4};
use std::path::Path;

/// Node hierarchies deeper than this are refused (glTF forbids cycles; this bounds the
/// recursion whatever the file says).
const MAX_DEPTH: usize = 128;

/// Bound on node visits while walking the hierarchy.
const MAX_NODE_VISITS: usize = 1 << 20;

/// Extensions whose content we read.
const HANDLED: &[&str] = &[
    "EXT_meshopt_compression",
    "EXT_texture_webp",
    "KHR_draco_mesh_compression",
    "KHR_lights_punctual",
    "KHR_mesh_quantization",
    "KHR_materials_clearcoat",
    "KHR_materials_emissive_strength",
    "KHR_materials_ior",
    "KHR_materials_sheen",
    "KHR_materials_specular",
    "KHR_materials_transmission",
    "KHR_materials_volume",
    "KHR_texture_basisu",
    "KHR_texture_transform",
];

/// What a glTF file holds, ready to merge into a scene. Mesh material indices already
/// include the offset given to [`import`].
#[derive(Debug, Default)]
pub struct Imported {
    pub meshes: Vec<Mesh>,
    pub materials: Vec<Material>,
    pub lights: Vec<Light>,
    /// The first perspective camera of the scene, if any.
    pub camera: Option<Camera>,
    /// That camera's name for messages: the glTF camera's name, else `camera N`.
    pub camera_name: Option<String>,
    pub warnings: Vec<String>,
}

/// Load a glTF file as a whole scene: its camera (or one framing the model), the built-in
/// studio environment, default image settings.
pub fn load(path: &Path) -> Result<Scene> {
    load_described(path).map(|(s, _)| s)
}

/// [`load`], and which camera the scene got (the file's own, by name, or the default).
pub fn load_described(path: &Path) -> Result<(Scene, CameraSource)> {
    let mut textures = TextureSet::new();
    let imp = import(path, &mut textures, 0)?;
    let source = match &imp.camera_name {
        Some(n) if imp.camera.is_some() => CameraSource::File(n.clone()),
        _ => CameraSource::Default,
    };
    let scene = super::standalone_scene(
        path,
        imp.camera,
        imp.materials,
        imp.meshes,
        imp.lights,
        textures,
        imp.warnings,
    );
    Ok((scene, source))
}

/// Read a glTF file: meshes, materials (their indices start at `material_offset`), textures
/// (added to `textures`), lights and camera.
pub fn import(path: &Path, textures: &mut TextureSet, material_offset: u32) -> Result<Imported> {
    let bytes = crate::assets::read(path)?;
    import_bytes(&bytes, path, textures, material_offset)
}

/// [`import`] of a file's bytes already in memory; `path` names it in messages and its
/// directory resolves external buffers and images.
pub fn import_bytes(
    bytes: &[u8],
    path: &Path,
    textures: &mut TextureSet,
    material_offset: u32,
) -> Result<Imported> {
    let err = |m: String| Error::file(path, m);
    let is_glb_name = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb"));
    check_glb_header(bytes, is_glb_name).map_err(err)?;
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).map_err(|e| err(json_error(bytes, &e)))?;
    let version = &document.as_json().asset.version;
    if !version.starts_with('2') {
        return Err(err(format!(
            "glTF {version} is not supported; convert it to 2.0"
        )));
    }
    // gltf-json's own validation indexes POSITION accessors unchecked.
    let root = document.as_json();
    for (mi, mesh) in root.meshes.iter().enumerate() {
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            for (sem, acc) in &prim.attributes {
                if acc.value() >= root.accessors.len() {
                    return Err(err(format!(
                        "mesh {mi} primitive {pi}: attribute {} refers to accessor {} of {}",
                        sem.to_string(),
                        acc.value(),
                        root.accessors.len()
                    )));
                }
            }
        }
    }
    for ext in document.extensions_required() {
        if !HANDLED.contains(&ext) {
            return Err(err(format!(
                "requires extension {ext}, which is not supported (supported: {})",
                HANDLED.join(", ")
            )));
        }
    }
    // The crate's validation refuses required extensions it does not know, even those
    // this module reads itself (checked above).
    let mut json = document.into_json();
    json.extensions_required.retain(|e| {
        e != "KHR_mesh_quantization" && e != gltf_meshopt::NAME && e != gltf_draco::NAME
    });
    // Texture images in WebP / KTX2 (`gltf_image`): their required extensions too, and a
    // texture with only an extension image gets it as its core `source`.
    json.extensions_required
        .retain(|e| e != gltf_image::WEBP && e != gltf_image::BASISU);
    gltf_image::fill_sources(&mut json).map_err(err)?;
    // A Draco primitive's accessors have no buffer view until `gltf_draco` gives them one,
    // which the crate's validation refuses: such a file is validated after decoding.
    let draco = gltf_draco::used(&json);
    let document = if draco {
        gltf::Document::from_json_without_validation(json)
    } else {
        gltf::Document::from_json(json)
            .map_err(|e| err(format!("invalid glTF: {}", validation_message(&e))))?
    };
    precheck(document.as_json()).map_err(err)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut buffers = load_buffers(&document, base, blob).map_err(err)?;
    gltf_meshopt::decode(document.as_json(), &mut buffers).map_err(err)?;
    // Draco primitives become ordinary ones (new buffers, views and accessors); the result
    // is validated now.
    let document = if draco {
        let mut json = document.into_json();
        gltf_draco::expand(&mut json, &mut buffers).map_err(err)?;
        gltf::Document::from_json(json)
            .map_err(|e| err(format!("invalid glTF: {}", validation_message(&e))))?
    } else {
        document
    };
    let images = predecode_images(&document, &buffers, base);
    let mut ctx = Ctx {
        document: &document,
        buffers: &buffers,
        base,
        images,
        cache: Vec::new(),
        warned_samplers: Vec::new(),
        textures,
        warnings: Vec::new(),
    };
    let mut imp = ctx.read(material_offset).map_err(err)?;
    for w in &mut imp.warnings {
        *w = format!("{}: {w}", path.display());
    }
    Ok(imp)
}

/// Decode every image a texture uses, in parallel (PNG and JPEG decoding is most of a
/// textured model's load; two 2048² maps: see docs/performance.md). An image that fails here
/// (a bad buffer view, a broken file) is left out and decoded again where a material uses it,
/// which reports the error as before; an image no texture uses is never decoded.
fn predecode_images(
    document: &gltf::Document,
    buffers: &[gltf::buffer::Data],
    base: &Path,
) -> Vec<Option<std::rc::Rc<gltf::image::Data>>> {
    use rayon::prelude::*;
    let used: Vec<usize> = document
        .textures()
        .map(|t| gltf_image::texture_images(&t, document).0.index())
        .collect();
    let images: Vec<gltf::Image> = document.images().collect();
    let decoded: Vec<Option<gltf::image::Data>> = images
        .par_iter()
        .map(|image| {
            if !used.contains(&image.index()) {
                return None;
            }
            if let gltf::image::Source::View { view, .. } = image.source() {
                let end = view.offset().checked_add(view.length());
                let len = buffers.get(view.buffer().index()).map(|b| b.len());
                if !matches!((end, len), (Some(e), Some(l)) if e <= l) {
                    return None;
                }
            }
            decode_image(image, base, buffers).ok()
        })
        .collect();
    decoded
        .into_iter()
        .map(|d| d.map(std::rc::Rc::new))
        .collect()
}

/// One image decoded: WebP and KTX2 by `gltf_image`, the rest (PNG, JPEG) by the crate.
/// The caller has checked that a buffer view lies inside its buffer.
fn decode_image(
    image: &gltf::Image,
    base: &Path,
    buffers: &[gltf::buffer::Data],
) -> std::result::Result<gltf::image::Data, gltf_image::Failure> {
    match gltf_image::decode(image, base, buffers)? {
        Some(d) => Ok(d),
        None => gltf::image::Data::from_source(image.source(), Some(base), buffers)
            .map_err(|e| gltf_image::Failure::Broken(import_error(&e))),
    }
}

/// Each warning once, and one line per kind: warnings `"<subject>: <problem>"` that share
/// the problem (say twenty materials with `alphaMode BLEND`) become
/// `"<problem> (20 times: <s1>, <s2>, <s3> and 17 more)"`, in order of first appearance.
/// A mesh used by several nodes repeats its primitives' warnings: they count once.
pub fn summarize(warnings: Vec<String>) -> Vec<String> {
    let mut seen = std::collections::HashSet::new();
    let mut groups: Vec<(String, Vec<String>)> = Vec::new();
    for w in warnings.into_iter().filter(|w| seen.insert(w.clone())) {
        let (subject, problem) = match w.split_once(": ") {
            Some((s, p)) => (s.to_string(), p.to_string()),
            None => (String::new(), w),
        };
        match groups.iter_mut().find(|(p, _)| *p == problem) {
            Some((_, subjects)) => subjects.push(subject),
            None => groups.push((problem, vec![subject])),
        }
    }
    groups
        .into_iter()
        .map(|(problem, subjects)| match subjects.len() {
            1 if subjects[0].is_empty() => problem,
            1 => format!("{}: {problem}", subjects[0]),
            n => {
                let shown = subjects[..n.min(3)].join(", ");
                let more = if n > 3 {
                    format!(" and {} more", n - 3)
                } else {
                    String::new()
                };
                format!("{problem} ({n} times: {shown}{more})")
            }
        })
        .collect()
}

/// Refuse before the `gltf` crate reads it: an empty file; a `.glb` without the GLB magic
/// (it would be parsed as JSON); a GLB of version 1 (glTF 1.0's KHR_binary_glTF); a GLB
/// whose header does not fit the file.
fn check_glb_header(bytes: &[u8], glb_name: bool) -> std::result::Result<(), String> {
    if bytes.is_empty() {
        return Err(format!(
            "empty file (0 bytes), expected {}",
            if glb_name { "a GLB" } else { "glTF JSON" }
        ));
    }
    if !bytes.starts_with(b"glTF") {
        if glb_name && !bytes.trim_ascii_start().starts_with(b"{") {
            return Err(format!(
                "not a GLB file: it does not start with the 'glTF' magic ({} bytes)",
                bytes.len()
            ));
        }
        return Ok(());
    }
    if bytes.len() >= 8 {
        let version = u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]);
        if version == 1 {
            return Err("glTF 1.0 is not supported (a version 1 GLB); convert it to 2.0".into());
        }
        if version != 2 {
            return Err(format!("GLB version {version} is not supported (only 2)"));
        }
    }
    if bytes.len() < 12 {
        return Err(format!(
            "truncated GLB: {} bytes, the header alone is 12",
            bytes.len()
        ));
    }
    let declared = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize;
    if declared < 20 || declared > bytes.len() {
        return Err(format!(
            "truncated GLB: the header says {declared} bytes, the file has {}",
            bytes.len()
        ));
    }
    Ok(())
}

/// Refuse what passes the `gltf` crate's validation but would make its accessors panic
/// (they `unwrap` these): an image with neither `uri` nor `bufferView`, or a `bufferView`
/// without `mimeType`; a camera or spot light without its type's object; a relative URI that
/// does not percent-decode to UTF-8.
fn precheck(root: &gltf::json::Root) -> std::result::Result<(), String> {
    use gltf::json::validation::Checked;
    let uri_ok = |what: String, uri: &str| -> std::result::Result<(), String> {
        if uri.contains(':') || percent_decodes(uri) {
            Ok(())
        } else {
            Err(format!(
                "{what}: URI '{uri}' is not valid percent-encoded UTF-8"
            ))
        }
    };
    for (i, b) in root.buffers.iter().enumerate() {
        if let Some(u) = &b.uri {
            uri_ok(format!("buffer {i}"), u)?;
        }
    }
    for (i, img) in root.images.iter().enumerate() {
        match (&img.buffer_view, &img.mime_type, &img.uri) {
            (Some(_), Some(_), _) => {}
            (Some(_), None, _) => {
                return Err(format!("image {i}: bufferView without mimeType"));
            }
            (None, _, Some(u)) => uri_ok(format!("image {i}"), u)?,
            (None, _, None) => return Err(format!("image {i}: neither uri nor bufferView")),
        }
    }
    for (i, c) in root.cameras.iter().enumerate() {
        let ok = match c.type_ {
            Checked::Valid(gltf::json::camera::Type::Perspective) => c.perspective.is_some(),
            Checked::Valid(gltf::json::camera::Type::Orthographic) => c.orthographic.is_some(),
            Checked::Invalid => false,
        };
        if !ok {
            return Err(format!("camera {i}: its type's parameters are missing"));
        }
    }
    let lights = root
        .extensions
        .as_ref()
        .and_then(|e| e.khr_lights_punctual.as_ref())
        .map_or(&[][..], |l| &l.lights[..]);
    for (i, l) in lights.iter().enumerate() {
        use gltf::json::extensions::scene::khr_lights_punctual::Type;
        let ok = match l.type_ {
            Checked::Valid(Type::Spot) => l.spot.is_some(),
            Checked::Valid(_) => true,
            Checked::Invalid => false,
        };
        if !ok {
            return Err(format!(
                "light {i}: invalid type or spot parameters missing"
            ));
        }
    }
    Ok(())
}

/// True when `%XX` escapes in `s` are well formed and decode to UTF-8.
fn percent_decodes(s: &str) -> bool {
    gltf_image::percent_decode(s).is_some()
}

/// A JSON parse error as one line; a glTF 1.0 file (its `asset.version`, or no `asset` and
/// the 1.0 layout of objects keyed by id) is named as such.
fn json_error(bytes: &[u8], e: &gltf::Error) -> String {
    let json = if bytes.starts_with(b"glTF") {
        None
    } else {
        serde_json::from_slice::<serde_json::Value>(bytes).ok()
    };
    if let Some(j) = json {
        let version = j
            .get("asset")
            .and_then(|a| a.get("version"))
            .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string));
        let keyed = ["meshes", "accessors", "buffers", "nodes"]
            .iter()
            .any(|k| j.get(k).is_some_and(serde_json::Value::is_object));
        match version {
            Some(v) if v.starts_with('1') || v.starts_with("0.") => {
                return format!("glTF {v} is not supported; convert it to 2.0");
            }
            None if keyed => {
                return "glTF 1.0 is not supported (no asset.version, objects keyed by id); convert it to 2.0".into();
            }
            Some(v) if !v.starts_with('2') => {
                return format!("glTF version {v} is not supported (only 2.x)");
            }
            _ => {}
        }
    }
    format!("malformed glTF: {e}")
}

/// The first few validation problems on one line.
fn validation_message(e: &gltf::Error) -> String {
    match e {
        gltf::Error::Validation(list) => {
            let parts: Vec<String> = list
                .iter()
                .take(3)
                .map(|(p, e)| format!("{}: {e}", p.as_str()))
                .collect();
            let more = list.len().saturating_sub(3);
            if more > 0 {
                format!("{} (and {more} more)", parts.join("; "))
            } else {
                parts.join("; ")
            }
        }
        other => other.to_string(),
    }
}

fn load_buffers(
    doc: &gltf::Document,
    base: &Path,
    mut blob: Option<Vec<u8>>,
) -> std::result::Result<Vec<gltf::buffer::Data>, String> {
    let mut out = Vec::new();
    for b in doc.buffers() {
        // A meshopt fallback buffer has a length and no data: its views are decoded into it.
        if let Some(len) = gltf_meshopt::fallback_len(doc.as_json(), b.index())? {
            out.push(gltf::buffer::Data(vec![0; len]));
            continue;
        }
        let what = match b.source() {
            gltf::buffer::Source::Bin => format!("buffer {} (GLB binary chunk)", b.index()),
            gltf::buffer::Source::Uri(u) if u.starts_with("data:") => {
                format!("buffer {} (data URI)", b.index())
            }
            gltf::buffer::Source::Uri(u) => format!("buffer {} ('{u}')", b.index()),
        };
        let data = gltf::buffer::Data::from_source_and_blob(b.source(), Some(base), &mut blob)
            .map_err(|e| format!("{what}: {}", import_error(&e)))?;
        if data.len() < b.length() {
            return Err(format!(
                "{what} holds {} bytes, the file declares {}",
                data.len(),
                b.length()
            ));
        }
        out.push(data);
    }
    Ok(out)
}

fn import_error(e: &gltf::Error) -> String {
    match e {
        gltf::Error::Io(io) if io.kind() == std::io::ErrorKind::NotFound => "file not found".into(),
        gltf::Error::Io(io) => format!("cannot read: {io}"),
        gltf::Error::MissingBlob => "the GLB has no binary chunk".into(),
        other => other.to_string(),
    }
}

/// Loader state: the document, its buffers, decoded images and the texture cache.
struct Ctx<'a> {
    document: &'a gltf::Document,
    buffers: &'a [gltf::buffer::Data],
    base: &'a Path,
    images: Vec<Option<std::rc::Rc<gltf::image::Data>>>,
    /// (image index, colour space, wrap) → texture id.
    cache: Vec<(TexKey, u32)>,
    warned_samplers: Vec<Option<usize>>,
    textures: &'a mut TextureSet,
    warnings: Vec<String>,
}

type Res<T> = std::result::Result<T, String>;

/// The extension texture slots a material's extensions fill (`Ctx::ext_texture`): texture
/// ids and, in the material's arrays, uv transforms and coordinate sets.
struct ExtSlots<'a> {
    tex: [Option<u32>; super::slot::COUNT],
    xf: &'a mut [Affine2; super::slot::COUNT],
    tc: &'a mut [u8; super::slot::COUNT],
}

/// How an extension slot decodes its image: a colour space, or (`None`, [`ALPHA`]) the
/// image's alpha as linear grey.
type Space = Option<ColorSpace>;
const ALPHA: Space = None;

/// A decoded texture's identity: image index, colour space, wrap modes, and whether its
/// alpha was copied into R, G and B (a slot that reads A: `KHR_materials_specular`'s
/// specularTexture).
type TexKey = (usize, ColorSpace, [Wrap; 2], bool);

fn named(kind: &str, index: usize, name: Option<&str>) -> String {
    match name {
        Some(n) if !n.is_empty() => format!("{kind} '{n}'"),
        _ => format!("{kind} {index}"),
    }
}

impl Ctx<'_> {
    fn read(&mut self, material_offset: u32) -> Res<Imported> {
        let doc = self.document;
        for ext in doc.extensions_used() {
            if !HANDLED.contains(&ext) {
                self.warnings
                    .push(format!("extension {ext} is not supported and is ignored"));
            }
        }
        if doc.animations().count() > 0 {
            self.warnings.push(format!(
                "{} animations ignored (the first frame's pose is not applied either: the rest pose is drawn)",
                doc.animations().count()
            ));
        }
        if doc.skins().count() > 0 {
            self.warnings.push(format!(
                "{} skins ignored (meshes are drawn unskinned)",
                doc.skins().count()
            ));
        }
        let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
            Some(s) => s.nodes().collect(),
            None => {
                // No scene: every node that is nobody's child is a root.
                let mut child = vec![false; doc.nodes().count()];
                for n in doc.nodes() {
                    for c in n.children() {
                        if let Some(f) = child.get_mut(c.index()) {
                            *f = true;
                        }
                    }
                }
                doc.nodes().filter(|n| !child[n.index()]).collect()
            }
        };
        let mut out = Imported::default();
        let mut default_material = None;
        let mut material_map: Vec<Option<u32>> = vec![None; doc.materials().count()];
        let mut ortho_warned = false;
        let mut stack: Vec<(gltf::Node, Mat4, usize)> = roots
            .into_iter()
            .rev()
            .map(|n| (n, Mat4::IDENTITY, 0))
            .collect();
        let mut visits = 0usize;
        while let Some((node, parent, depth)) = stack.pop() {
            // A valid glTF is a forest; a node listed under several parents (invalid) could
            // multiply the walk, so it is bounded.
            visits += 1;
            if visits > MAX_NODE_VISITS {
                return Err(format!(
                    "node hierarchy visits more than {MAX_NODE_VISITS} nodes (nodes shared between parents?)"
                ));
            }
            if depth > MAX_DEPTH {
                return Err(format!(
                    "node hierarchy deeper than {MAX_DEPTH} levels (a cycle?)"
                ));
            }
            let node_name = named("node", node.index(), node.name());
            let local = Mat4::from_cols_array_2d(&node.transform().matrix());
            let world = parent * local;
            if !world.is_finite() {
                return Err(format!("{node_name}: transform is not finite"));
            }
            if let Some(cam) = node.camera() {
                match cam.projection() {
                    gltf::camera::Projection::Perspective(p) => {
                        if out.camera.is_none() {
                            out.camera =
                                Some(camera_from(&world, p.yfov(), p.znear(), &node_name)?);
                            out.camera_name = Some(match cam.name() {
                                Some(n) if !n.is_empty() => n.to_string(),
                                _ => format!("camera {}", cam.index()),
                            });
                        }
                    }
                    gltf::camera::Projection::Orthographic(_) => {
                        if !ortho_warned {
                            self.warnings.push(format!(
                                "{}: orthographic camera ignored (only perspective cameras are supported)",
                                named("camera", cam.index(), cam.name())
                            ));
                            ortho_warned = true;
                        }
                    }
                }
            }
            if let Some(light) = node.light() {
                out.lights.push(light_from(&light, &world)?);
            }
            if let Some(mesh) = node.mesh() {
                let mesh_name = named("mesh", mesh.index(), mesh.name());
                if mesh.weights().is_some()
                    || mesh.primitives().any(|p| p.morph_targets().count() > 0)
                {
                    self.warnings.push(format!(
                        "{mesh_name}: morph targets ignored (base shape drawn)"
                    ));
                }
                for prim in mesh.primitives() {
                    let Some(mut m) = self.primitive(&prim, &mesh_name)? else {
                        continue;
                    };
                    let mat = prim.material();
                    m.material = match mat.index() {
                        None => *default_material.get_or_insert_with(|| {
                            out.materials.push(gltf_default_material());
                            material_offset + out.materials.len() as u32 - 1
                        }),
                        Some(i) => match material_map.get(i).copied().flatten() {
                            Some(id) => id,
                            None => {
                                let converted = self.material(&mat)?;
                                out.materials.push(converted);
                                let id = material_offset + out.materials.len() as u32 - 1;
                                if let Some(slot) = material_map.get_mut(i) {
                                    *slot = Some(id);
                                }
                                id
                            }
                        },
                    };
                    m.transform = world;
                    let local_mat = &out.materials[(m.material - material_offset) as usize];
                    let t = &local_mat.textures;
                    let textured = [
                        t.base_color,
                        t.metallic_roughness,
                        t.normal,
                        t.occlusion,
                        t.emissive,
                    ];
                    if m.uvs1.is_empty()
                        && textured
                            .iter()
                            .zip(local_mat.tex_coords)
                            .any(|(t, set)| t.is_some() && set == 1)
                    {
                        self.warnings.push(format!(
                            "{}: a texture reads TEXCOORD_1, which the primitive lacks (read at (0, 0))",
                            m.name
                        ));
                    }
                    if local_mat.textures.normal.is_some() && m.tangents.len() != m.positions.len()
                    {
                        // Generated here, before mirroring, so mirrored nodes get their
                        // sign flipped like tangents from the file.
                        super::tangents::generate(&mut m);
                    }
                    if world.determinant() < 0.0 {
                        m.flip_handedness();
                    }
                    out.meshes.push(m);
                }
            }
            let children: Vec<gltf::Node> = node.children().collect();
            for c in children.into_iter().rev() {
                stack.push((c, world, depth + 1));
            }
        }
        if out.meshes.is_empty() {
            return Err(
                "no triangles to draw (no mesh with a triangle primitive in the scene)".into(),
            );
        }
        out.warnings = summarize(std::mem::take(&mut self.warnings));
        Ok(out)
    }

    /// Check an accessor can be read without leaving its buffer (the `gltf` reader slices
    /// with `get`, but computes `count − 1` and products unchecked).
    fn check_accessor(&self, acc: &gltf::Accessor, what: &str) -> Res<()> {
        let bad = |m: &str| Err(format!("{what}: accessor {} {m}", acc.index()));
        if acc.sparse().is_some() {
            return bad("is sparse, which is not supported");
        }
        if acc.count() == 0 {
            return bad("has count 0");
        }
        let Some(view) = acc.view() else {
            return bad("has no buffer view");
        };
        let Some(buf) = self.buffers.get(view.buffer().index()) else {
            return bad("refers to a missing buffer");
        };
        let elem = acc.size();
        let stride = view.stride().unwrap_or(elem).max(elem);
        let view_end = view.offset().checked_add(view.length());
        if view_end.is_none_or(|e| e > buf.len()) {
            return bad("lies in a buffer view that runs past the end of its buffer");
        }
        let need = (acc.count() - 1)
            .checked_mul(stride)
            .and_then(|x| x.checked_add(elem))
            .and_then(|x| x.checked_add(acc.offset()));
        if need.is_none_or(|n| n > view.length()) {
            return bad("runs past the end of its buffer view");
        }
        Ok(())
    }

    /// One triangle primitive as a mesh in object space (transform and material unset), or
    /// `None` (with a warning) when it cannot be drawn.
    fn primitive(&mut self, prim: &gltf::Primitive, mesh_name: &str) -> Res<Option<Mesh>> {
        let what = format!("{mesh_name} primitive {}", prim.index());
        if prim.mode() != gltf::mesh::Mode::Triangles {
            use gltf::mesh::Mode as M;
            let mode = match prim.mode() {
                M::Points => "POINTS",
                M::Lines => "LINES",
                M::LineLoop => "LINE_LOOP",
                M::LineStrip => "LINE_STRIP",
                M::TriangleStrip => "TRIANGLE_STRIP",
                M::TriangleFan => "TRIANGLE_FAN",
                M::Triangles => "TRIANGLES",
            };
            self.warnings.push(format!(
                "{what}: mode {mode} is not supported (TRIANGLES only), skipped"
            ));
            return Ok(None);
        }
        for (sem, acc) in prim.attributes() {
            let sem_name = sem.to_string();
            self.check_accessor(&acc, &format!("{what} {sem_name}"))?;
            check_type(&sem, &acc)
                .map_err(|m| format!("{what} {sem_name}: accessor {} {m}", acc.index()))?;
            if let gltf::Semantic::Colors(set) = sem
                && set != 0
            {
                self.warnings.push(format!(
                    "{what}: vertex colours ({sem_name}) ignored (only COLOR_0 is read)"
                ));
            }
        }
        if let Some(acc) = prim.indices() {
            self.check_accessor(&acc, &format!("{what} indices"))?;
            use gltf::accessor::{DataType as T, Dimensions as D};
            if acc.dimensions() != D::Scalar || !matches!(acc.data_type(), T::U8 | T::U16 | T::U32)
            {
                return Err(format!(
                    "{what} indices: accessor {} must be SCALAR of unsigned bytes, shorts or ints",
                    acc.index()
                ));
            }
        }
        let buffers = self.buffers;
        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
        let unreadable = |attr: &str| format!("{what}: {attr} cannot be read");
        // Attributes in KHR_mesh_quantization's integer types are read here, the float ones
        // (all others) by the crate's reader.
        let quantized = |sem: gltf::Semantic| {
            prim.get(&sem)
                .filter(|a| a.data_type() != gltf::accessor::DataType::F32)
                .map(|a| read_quantized(&a, buffers))
        };
        let positions: Vec<Vec3> = match quantized(gltf::Semantic::Positions) {
            Some(q) => q.iter().map(|v| Vec3::new(v[0], v[1], v[2])).collect(),
            None => {
                let Some(pos) = reader.read_positions() else {
                    self.warnings
                        .push(format!("{what}: no POSITION attribute, skipped"));
                    return Ok(None);
                };
                pos.map(Vec3::from_array).collect()
            }
        };
        let nv = positions.len();
        if nv > u32::MAX as usize {
            return Err(format!("{what}: too many vertices"));
        }
        let mut normals: Vec<Vec3> = match prim.get(&gltf::Semantic::Normals) {
            None => Vec::new(),
            Some(_) if let Some(q) = quantized(gltf::Semantic::Normals) => {
                q.iter().map(|v| Vec3::new(v[0], v[1], v[2])).collect()
            }
            Some(_) => reader
                .read_normals()
                .ok_or_else(|| unreadable("NORMAL"))?
                .map(Vec3::from_array)
                .collect(),
        };
        let mut uvs: Vec<Vec2> = match prim.get(&gltf::Semantic::TexCoords(0)) {
            None => Vec::new(),
            Some(_) if let Some(q) = quantized(gltf::Semantic::TexCoords(0)) => {
                q.iter().map(|v| Vec2::new(v[0], v[1])).collect()
            }
            Some(_) => reader
                .read_tex_coords(0)
                .ok_or_else(|| unreadable("TEXCOORD_0"))?
                .into_f32()
                .map(Vec2::from_array)
                .collect(),
        };
        let mut uvs1: Vec<Vec2> = match prim.get(&gltf::Semantic::TexCoords(1)) {
            None => Vec::new(),
            Some(_) if let Some(q) = quantized(gltf::Semantic::TexCoords(1)) => {
                q.iter().map(|v| Vec2::new(v[0], v[1])).collect()
            }
            Some(_) => reader
                .read_tex_coords(1)
                .ok_or_else(|| unreadable("TEXCOORD_1"))?
                .into_f32()
                .map(Vec2::from_array)
                .collect(),
        };
        let mut tangents: Vec<Vec4> = match prim.get(&gltf::Semantic::Tangents) {
            None => Vec::new(),
            Some(_) if let Some(q) = quantized(gltf::Semantic::Tangents) => {
                q.iter().map(|v| Vec4::from_array(*v)).collect()
            }
            Some(_) => reader
                .read_tangents()
                .ok_or_else(|| unreadable("TANGENT"))?
                .map(Vec4::from_array)
                .collect(),
        };
        // COLOR_0 is linear RGB(A); alpha is dropped (alpha modes are not drawn either).
        let mut colors: Vec<Vec3> = match prim.get(&gltf::Semantic::Colors(0)) {
            None => Vec::new(),
            Some(_) => reader
                .read_colors(0)
                .ok_or_else(|| unreadable("COLOR_0"))?
                .into_rgb_f32()
                .map(|c| {
                    let c = Vec3::from_array(c);
                    // Clean what a file can hold: NaN → 0, negative → 0.
                    Vec3::select(c.cmpge(Vec3::ZERO), c, Vec3::ZERO)
                })
                .collect(),
        };
        let mut mismatched = |attr: &str, len: usize| {
            let bad = len != 0 && len != nv;
            if bad {
                self.warnings.push(format!(
                    "{what}: {attr} has {len} entries for {nv} vertices, ignored"
                ));
            }
            bad
        };
        if mismatched("NORMAL", normals.len()) {
            normals.clear();
        }
        if mismatched("TEXCOORD_0", uvs.len()) {
            uvs.clear();
        }
        if mismatched("TEXCOORD_1", uvs1.len()) {
            uvs1.clear();
        }
        if mismatched("TANGENT", tangents.len()) {
            tangents.clear();
        }
        if mismatched("COLOR_0", colors.len()) {
            colors.clear();
        }
        let flat: Vec<u32> = match prim.indices() {
            None => (0..nv as u32).collect(),
            Some(_) => reader
                .read_indices()
                .ok_or_else(|| unreadable("the indices"))?
                .into_u32()
                .collect(),
        };
        if !flat.len().is_multiple_of(3) {
            self.warnings.push(format!(
                "{what}: {} indices is not a multiple of 3, the last {} ignored",
                flat.len(),
                flat.len() % 3
            ));
        }
        if let Some(&bad) = flat.iter().find(|&&i| i as usize >= nv) {
            return Err(format!(
                "{what}: vertex index {bad} out of range ({nv} vertices)"
            ));
        }
        let indices: Vec<[u32; 3]> = flat.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
        let (indices, dropped) = obj::drop_non_finite(&positions, indices);
        if dropped > 0 {
            self.warnings.push(format!(
                "{what}: dropped {dropped} triangles with NaN/Inf vertices"
            ));
        }
        if indices.is_empty() {
            self.warnings
                .push(format!("{what}: no drawable triangles, skipped"));
            return Ok(None);
        }
        // Normals: generate when absent, repair unusable ones, normalise.
        let generated = obj::generate_normals(&positions, &indices);
        if normals.is_empty() {
            normals = generated;
        } else {
            let mut bad = 0;
            for (n, g) in normals.iter_mut().zip(&generated) {
                match n.try_normalize() {
                    Some(u) => *n = u,
                    None => {
                        *n = *g;
                        bad += 1;
                    }
                }
            }
            if bad > 0 {
                self.warnings
                    .push(format!("{what}: regenerated {bad} unusable vertex normals"));
            }
        }
        let bad_uv = uvs.iter().chain(&uvs1).filter(|u| !u.is_finite()).count();
        if bad_uv > 0 {
            self.warnings.push(format!(
                "{what}: {bad_uv} NaN/Inf texture coordinates set to 0"
            ));
            for u in uvs.iter_mut().chain(&mut uvs1) {
                if !u.is_finite() {
                    *u = Vec2::ZERO;
                }
            }
        }
        for t in &mut tangents {
            // Unusable tangents become zero: "no normal map here".
            *t = match Vec3::new(t.x, t.y, t.z).try_normalize() {
                Some(xyz) if t.w.is_finite() => xyz.extend(if t.w < 0.0 { -1.0 } else { 1.0 }),
                _ => Vec4::ZERO,
            };
        }
        Ok(Some(Mesh {
            name: what,
            positions,
            normals,
            indices,
            uvs,
            uvs1,
            tangents,
            colors,
            ..Default::default()
        }))
    }

    fn material(&mut self, m: &gltf::Material) -> Res<Material> {
        let name = named("material", m.index().unwrap_or(0), m.name());
        let pbr = m.pbr_metallic_roughness();
        let alpha_cutoff = match m.alpha_mode() {
            gltf::material::AlphaMode::Opaque => None,
            gltf::material::AlphaMode::Mask => {
                let c = m.alpha_cutoff().unwrap_or(0.5);
                if !c.is_finite() || c < 0.0 {
                    return Err(format!("{name}: alphaCutoff = {c} must be finite and >= 0"));
                }
                Some(c)
            }
            gltf::material::AlphaMode::Blend => None,
        };
        let bc = pbr.base_color_factor();
        let strength = m.emissive_strength().unwrap_or(1.0);
        let emissive = Vec3::from_array(m.emissive_factor()) * strength;
        let base_color = Vec3::new(bc[0], bc[1], bc[2]);
        if !base_color.is_finite()
            || base_color.min_element() < 0.0
            || !emissive.is_finite()
            || emissive.min_element() < 0.0
        {
            return Err(format!(
                "{name}: base colour and emissive must be finite and not negative"
            ));
        }
        let unit = |x: f32, what: &str| -> Res<f32> {
            if (0.0..=1.0).contains(&x) {
                Ok(x)
            } else {
                Err(format!("{name}: {what} = {x} must be in [0, 1]"))
            }
        };
        let metallic = unit(pbr.metallic_factor(), "metallicFactor")?;
        let roughness = unit(pbr.roughness_factor(), "roughnessFactor")?;
        let mut textures = MaterialTextures::default();
        use super::slot;
        let mut uv_transforms = [Affine2::IDENTITY; slot::COUNT];
        let mut tex_coords = [0u8; slot::COUNT];
        if let Some(t) = pbr.base_color_texture() {
            let what = format!("{name} baseColorTexture");
            let (tc, xf) = info_transform(&t, &what)?;
            uv_transforms[slot::BASE_COLOR] = xf;
            tex_coords[slot::BASE_COLOR] = u8::from(tc == 1);
            textures.base_color = self.texture(&t.texture(), tc, ColorSpace::Srgb, &what)?;
        }
        if let Some(t) = pbr.metallic_roughness_texture() {
            let what = format!("{name} metallicRoughnessTexture");
            let (tc, xf) = info_transform(&t, &what)?;
            uv_transforms[slot::METALLIC_ROUGHNESS] = xf;
            tex_coords[slot::METALLIC_ROUGHNESS] = u8::from(tc == 1);
            textures.metallic_roughness =
                self.texture(&t.texture(), tc, ColorSpace::Linear, &what)?;
        }
        if let Some(t) = m.emissive_texture() {
            let what = format!("{name} emissiveTexture");
            let (tc, xf) = info_transform(&t, &what)?;
            uv_transforms[slot::EMISSIVE] = xf;
            tex_coords[slot::EMISSIVE] = u8::from(tc == 1);
            textures.emissive = self.texture(&t.texture(), tc, ColorSpace::Srgb, &what)?;
        }
        let mut normal_scale = 1.0;
        if let Some(t) = m.normal_texture() {
            normal_scale = t.scale();
            if !normal_scale.is_finite() {
                return Err(format!("{name}: normalTexture.scale must be finite"));
            }
            let what = format!("{name} normalTexture");
            let (tc, xf) = uv_transform(
                t.extension_value("KHR_texture_transform"),
                t.tex_coord(),
                &what,
            )?;
            uv_transforms[slot::NORMAL] = xf;
            tex_coords[slot::NORMAL] = u8::from(tc == 1);
            textures.normal = self.texture(&t.texture(), tc, ColorSpace::Linear, &what)?;
        }
        let mut occlusion_strength = 1.0;
        if let Some(t) = m.occlusion_texture() {
            occlusion_strength = unit(t.strength(), "occlusionTexture.strength")?;
            let what = format!("{name} occlusionTexture");
            let (tc, xf) = uv_transform(
                t.extension_value("KHR_texture_transform"),
                t.tex_coord(),
                &what,
            )?;
            uv_transforms[slot::OCCLUSION] = xf;
            tex_coords[slot::OCCLUSION] = u8::from(tc == 1);
            textures.occlusion = self.texture(&t.texture(), tc, ColorSpace::Linear, &what)?;
        }
        let mut ext = ExtSlots {
            tex: [None; slot::COUNT],
            xf: &mut uv_transforms,
            tc: &mut tex_coords,
        };
        let (ior, specular, specular_color) = self.specular_ext(m, &name, &mut ext)?;
        let (clearcoat, clearcoat_roughness, clearcoat_normal_scale) =
            self.clearcoat_ext(m, &name, &mut ext)?;
        let (sheen_color, sheen_roughness) = self.sheen_ext(m, &name, &mut ext)?;
        let (transmission, thickness, attenuation_color, attenuation_distance) =
            self.transmission_ext(m, &name, &mut ext)?;
        let t = ext.tex;
        textures.clearcoat = t[slot::CLEARCOAT];
        textures.clearcoat_roughness = t[slot::CLEARCOAT_ROUGHNESS];
        textures.clearcoat_normal = t[slot::CLEARCOAT_NORMAL];
        textures.sheen_color = t[slot::SHEEN_COLOR];
        textures.specular = t[slot::SPECULAR];
        textures.specular_color = t[slot::SPECULAR_COLOR];
        textures.transmission = t[slot::TRANSMISSION];
        textures.thickness = t[slot::THICKNESS];
        textures.sheen_roughness = t[slot::SHEEN_ROUGHNESS];
        Ok(Material {
            name: m.name().map(str::to_string).unwrap_or(name),
            base_color,
            metallic,
            roughness,
            reflectance: 0.5,
            emissive,
            textures,
            normal_scale,
            occlusion_strength,
            double_sided: m.double_sided(),
            uv_transforms,
            tex_coords,
            alpha: pbr.base_color_factor()[3].clamp(0.0, 1.0),
            alpha_cutoff,
            blend: m.alpha_mode() == gltf::material::AlphaMode::Blend,
            ior,
            specular,
            specular_color,
            clearcoat,
            clearcoat_roughness,
            clearcoat_normal_scale,
            sheen_color,
            sheen_roughness,
            transmission,
            thickness,
            attenuation_color,
            attenuation_distance,
        })
    }

    /// `KHR_materials_transmission` (transmissionFactor) and `KHR_materials_volume`
    /// (thicknessFactor, attenuationColor, attenuationDistance): (transmission, thickness,
    /// attenuation colour, attenuation distance; infinite: none), and their textures
    /// (transmissionTexture R, thicknessTexture G; linear) into `ext`.
    fn transmission_ext(
        &mut self,
        m: &gltf::Material,
        name: &str,
        ext: &mut ExtSlots,
    ) -> Res<(f32, f32, Vec3, f32)> {
        let num =
            |v: &serde_json::Value, ext: &str, key: &str, ok: &dyn Fn(f32) -> bool, rule: &str| {
                match v.get(key) {
                    None => Ok(None),
                    Some(x) => x
                        .as_f64()
                        .map(|x| x as f32)
                        .filter(|x| ok(*x))
                        .map(Some)
                        .ok_or_else(|| format!("{name}: {ext}.{key} must be {rule}")),
                }
            };
        let mut out = (0.0, 0.0, Vec3::ONE, f32::INFINITY);
        const TR: &str = "KHR_materials_transmission";
        if let Some(v) = m.extension_value(TR) {
            let unit = |x: f32| (0.0..=1.0).contains(&x);
            out.0 = num(v, TR, "transmissionFactor", &unit, "a number in [0, 1]")?.unwrap_or(0.0);
            let k = super::slot::TRANSMISSION;
            self.ext_texture(
                v,
                TR,
                "transmissionTexture",
                name,
                k,
                Some(ColorSpace::Linear),
                ext,
            )?;
        }
        const VO: &str = "KHR_materials_volume";
        if let Some(v) = m.extension_value(VO) {
            let nonneg = |x: f32| x.is_finite() && x >= 0.0;
            out.1 = num(v, VO, "thicknessFactor", &nonneg, "a finite number >= 0")?.unwrap_or(0.0);
            let pos = |x: f32| x > 0.0;
            out.3 =
                num(v, VO, "attenuationDistance", &pos, "a number > 0")?.unwrap_or(f32::INFINITY);
            if let Some(c) = v.get("attenuationColor") {
                let in_unit = |x: &serde_json::Value| {
                    x.as_f64()
                        .map(|x| x as f32)
                        .filter(|x| (0.0..=1.0).contains(x))
                };
                out.2 = c
                    .as_array()
                    .filter(|a| a.len() == 3)
                    .and_then(|a| {
                        Some(Vec3::new(in_unit(&a[0])?, in_unit(&a[1])?, in_unit(&a[2])?))
                    })
                    .ok_or_else(|| {
                        format!("{name}: {VO}.attenuationColor must be three numbers in [0, 1]")
                    })?;
            }
            let k = super::slot::THICKNESS;
            self.ext_texture(
                v,
                VO,
                "thicknessTexture",
                name,
                k,
                Some(ColorSpace::Linear),
                ext,
            )?;
        }
        Ok(out)
    }

    /// `KHR_materials_sheen` (sheenColorFactor, sheenRoughnessFactor) and sheenColorTexture
    /// (sRGB) and sheenRoughnessTexture (A) into `ext`.
    fn sheen_ext(
        &mut self,
        m: &gltf::Material,
        name: &str,
        ext: &mut ExtSlots,
    ) -> Res<(Vec3, f32)> {
        const EXT: &str = "KHR_materials_sheen";
        let Some(v) = m.extension_value(EXT) else {
            return Ok((Vec3::ZERO, 0.0));
        };
        let in_unit = |x: &serde_json::Value| {
            x.as_f64()
                .map(|x| x as f32)
                .filter(|x| (0.0..=1.0).contains(x))
        };
        let color = match v.get("sheenColorFactor") {
            None => Vec3::ZERO,
            Some(c) => c
                .as_array()
                .filter(|a| a.len() == 3)
                .and_then(|a| Some(Vec3::new(in_unit(&a[0])?, in_unit(&a[1])?, in_unit(&a[2])?)))
                .ok_or_else(|| {
                    format!("{name}: {EXT}.sheenColorFactor must be three numbers in [0, 1]")
                })?,
        };
        let rough = match v.get("sheenRoughnessFactor") {
            None => 0.0,
            Some(x) => in_unit(x).ok_or_else(|| {
                format!("{name}: {EXT}.sheenRoughnessFactor must be a number in [0, 1]")
            })?,
        };
        let k = super::slot::SHEEN_COLOR;
        self.ext_texture(
            v,
            EXT,
            "sheenColorTexture",
            name,
            k,
            Some(ColorSpace::Srgb),
            ext,
        )?;
        // Its alpha, as linear grey (as specularTexture's).
        let k = super::slot::SHEEN_ROUGHNESS;
        self.ext_texture(v, EXT, "sheenRoughnessTexture", name, k, ALPHA, ext)?;
        Ok((color, rough))
    }

    /// `KHR_materials_clearcoat` (clearcoatFactor, clearcoatRoughnessFactor, the coat
    /// normal map's scale) and its textures (clearcoatTexture R, clearcoatRoughnessTexture
    /// G, clearcoatNormalTexture; linear) into `ext`.
    fn clearcoat_ext(
        &mut self,
        m: &gltf::Material,
        name: &str,
        ext: &mut ExtSlots,
    ) -> Res<(f32, f32, f32)> {
        const EXT: &str = "KHR_materials_clearcoat";
        let Some(v) = m.extension_value(EXT) else {
            return Ok((0.0, 0.0, 1.0));
        };
        let unit = |key: &str| -> Res<f32> {
            match v.get(key) {
                None => Ok(0.0),
                Some(x) => x
                    .as_f64()
                    .map(|x| x as f32)
                    .filter(|x| (0.0..=1.0).contains(x))
                    .ok_or_else(|| format!("{name}: {EXT}.{key} must be a number in [0, 1]")),
            }
        };
        let (cc, r) = (unit("clearcoatFactor")?, unit("clearcoatRoughnessFactor")?);
        use super::slot;
        let lin = Some(ColorSpace::Linear);
        self.ext_texture(v, EXT, "clearcoatTexture", name, slot::CLEARCOAT, lin, ext)?;
        let k = slot::CLEARCOAT_ROUGHNESS;
        self.ext_texture(v, EXT, "clearcoatRoughnessTexture", name, k, lin, ext)?;
        let k = slot::CLEARCOAT_NORMAL;
        let scale = match self.ext_texture(v, EXT, "clearcoatNormalTexture", name, k, lin, ext)? {
            None => 1.0,
            Some(info) => match info.get("scale") {
                None => 1.0,
                Some(x) => x
                    .as_f64()
                    .map(|x| x as f32)
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        format!("{name}: {EXT}.clearcoatNormalTexture.scale must be finite")
                    })?,
            },
        };
        Ok((cc, r, scale))
    }

    /// `KHR_materials_ior` (ior) and `KHR_materials_specular` (specularFactor,
    /// specularColorFactor) from the material's extension JSON, and its textures
    /// (specularTexture's A, linear; specularColorTexture RGB, sRGB) into `ext`.
    fn specular_ext(
        &mut self,
        m: &gltf::Material,
        name: &str,
        ext: &mut ExtSlots,
    ) -> Res<(Option<f32>, f32, Vec3)> {
        let num = |v: &serde_json::Value, key: &str, ext: &str| -> Res<Option<f32>> {
            match v.get(key) {
                None => Ok(None),
                Some(x) => x
                    .as_f64()
                    .map(|x| x as f32)
                    .filter(|x| x.is_finite())
                    .map(Some)
                    .ok_or_else(|| format!("{name}: {ext}.{key} must be a finite number")),
            }
        };
        let mut ior = None;
        if let Some(v) = m.extension_value("KHR_materials_ior") {
            let n = num(v, "ior", "KHR_materials_ior")?.unwrap_or(1.5);
            if !(n == 0.0 || n >= 1.0) {
                return Err(format!(
                    "{name}: KHR_materials_ior.ior = {n} must be 0 or at least 1"
                ));
            }
            ior = Some(n);
        }
        let (mut specular, mut color) = (1.0, Vec3::ONE);
        if let Some(v) = m.extension_value("KHR_materials_specular") {
            const EXT: &str = "KHR_materials_specular";
            specular = num(v, "specularFactor", EXT)?.unwrap_or(1.0);
            if !(0.0..=1.0).contains(&specular) {
                return Err(format!(
                    "{name}: {EXT}.specularFactor = {specular} must be in [0, 1]"
                ));
            }
            if let Some(c) = v.get("specularColorFactor") {
                let c = c
                    .as_array()
                    .filter(|a| a.len() == 3)
                    .and_then(|a| {
                        let f = |x: &serde_json::Value| x.as_f64().map(|x| x as f32);
                        Some(Vec3::new(f(&a[0])?, f(&a[1])?, f(&a[2])?))
                    })
                    .filter(|c| c.is_finite() && c.min_element() >= 0.0)
                    .ok_or_else(|| {
                        format!(
                            "{name}: {EXT}.specularColorFactor must be three finite numbers >= 0"
                        )
                    })?;
                color = c;
            }
            use super::slot;
            self.ext_texture(v, EXT, "specularTexture", name, slot::SPECULAR, ALPHA, ext)?;
            let (k, srgb) = (slot::SPECULAR_COLOR, Some(ColorSpace::Srgb));
            self.ext_texture(v, EXT, "specularColorTexture", name, k, srgb, ext)?;
        }
        Ok((ior, specular, color))
    }

    /// An extension's textureInfo `key` of `v` (JSON: index, texCoord, its
    /// KHR_texture_transform) into slot `k` of `ext`, decoded in `space` (or, for the
    /// [`ALPHA`] pseudo-space, its alpha as linear grey). Returns the info (for a normal
    /// map's scale), `None` when absent.
    #[allow(clippy::too_many_arguments)]
    fn ext_texture<'v>(
        &mut self,
        v: &'v serde_json::Value,
        ext_name: &str,
        key: &str,
        name: &str,
        k: usize,
        space: Space,
        ext: &mut ExtSlots,
    ) -> Res<Option<&'v serde_json::Value>> {
        let Some(info) = v.get(key) else {
            return Ok(None);
        };
        let what = format!("{name} {ext_name}.{key}");
        let n = self.document.textures().len();
        let index = info.get("index").and_then(serde_json::Value::as_u64);
        let Some(tex) = index.and_then(|i| self.document.textures().nth(i as usize)) else {
            return Err(match index {
                Some(i) => format!("{what}: texture index {i} out of range (the file has {n})"),
                None => format!("{what}: 'index' must be a texture index"),
            });
        };
        let tc = match info.get("texCoord") {
            None => 0,
            Some(t) => t
                .as_u64()
                .and_then(|t| u32::try_from(t).ok())
                .ok_or_else(|| format!("{what}: texCoord must be a non-negative integer"))?,
        };
        let xf = info
            .get("extensions")
            .and_then(|e| e.get("KHR_texture_transform"));
        let (tc, xf) = uv_transform(xf, tc, &what)?;
        let (space, alpha) = match space {
            Some(s) => (s, false),
            None => (ColorSpace::Linear, true),
        };
        ext.xf[k] = xf;
        ext.tc[k] = u8::from(tc == 1);
        ext.tex[k] = self.texture_channel(&tex, tc, space, alpha, &what)?;
        Ok(Some(info))
    }

    /// A texture slot's id (decoded once per image, colour space and wrap modes), or
    /// `None` when it reads a texture coordinate set past 1 (warned).
    fn texture(
        &mut self,
        tex: &gltf::Texture,
        tex_coord: u32,
        space: ColorSpace,
        what: &str,
    ) -> Res<Option<u32>> {
        self.texture_channel(tex, tex_coord, space, false, what)
    }

    /// [`Self::texture`]; with `alpha` the image's alpha as grey (R = G = B = A), or
    /// `None` when the image has no alpha channel (it reads as 1, the same).
    fn texture_channel(
        &mut self,
        tex: &gltf::Texture,
        tex_coord: u32,
        space: ColorSpace,
        alpha: bool,
        what: &str,
    ) -> Res<Option<u32>> {
        if tex_coord > 1 {
            self.warnings.push(format!(
                "{what}: texCoord {tex_coord} is not supported (only sets 0 and 1), texture ignored"
            ));
            return Ok(None);
        }
        let sampler = tex.sampler();
        let wrap = [wrap_of(sampler.wrap_s()), wrap_of(sampler.wrap_t())];
        use gltf::texture::{MagFilter, MinFilter};
        let odd_min = !matches!(
            sampler.min_filter(),
            None | Some(MinFilter::Linear) | Some(MinFilter::LinearMipmapLinear)
        );
        let odd_mag = matches!(sampler.mag_filter(), Some(MagFilter::Nearest));
        if (odd_min || odd_mag) && !self.warned_samplers.contains(&sampler.index()) {
            self.warned_samplers.push(sampler.index());
            let mag = sampler.mag_filter().map_or("default", |f| match f {
                MagFilter::Nearest => "NEAREST",
                MagFilter::Linear => "LINEAR",
            });
            let min = sampler.min_filter().map_or("default", |f| match f {
                MinFilter::Nearest => "NEAREST",
                MinFilter::Linear => "LINEAR",
                MinFilter::NearestMipmapNearest => "NEAREST_MIPMAP_NEAREST",
                MinFilter::LinearMipmapNearest => "LINEAR_MIPMAP_NEAREST",
                MinFilter::NearestMipmapLinear => "NEAREST_MIPMAP_LINEAR",
                MinFilter::LinearMipmapLinear => "LINEAR_MIPMAP_LINEAR",
            });
            self.warnings.push(format!(
                "{}: filters magFilter {mag}, minFilter {min} ignored (textures are always sampled trilinear)",
                named("sampler", sampler.index().unwrap_or(0), sampler.name()),
            ));
        }
        let (image, fallback) = gltf_image::texture_images(tex, self.document);
        let key = (image.index(), space, wrap, alpha);
        if let Some((_, id)) = self.cache.iter().find(|(k, _)| *k == key) {
            return Ok(Some(*id));
        }
        let image_name = |image: &gltf::Image| {
            named(
                "image",
                image.index(),
                image.name().or(match image.source() {
                    gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => Some(uri),
                    _ => None,
                }),
            )
        };
        let img_name = image_name(&image);
        // A format refused on purpose (a Basis KTX2) falls back on the core image if the
        // texture has one; broken data is an error either way.
        let (img_name, data) = match (self.image(&image), fallback) {
            (Ok(d), _) => (img_name, d),
            (Err(gltf_image::Failure::Unsupported(m)), Some(fb)) => {
                let fb_name = image_name(&fb);
                let d = self
                    .image(&fb)
                    .map_err(|e| format!("{fb_name}: {}", e.message()))?;
                self.warnings.push(format!(
                    "{img_name}: {m}; its fallback {fb_name} is used instead"
                ));
                (fb_name, d)
            }
            (Err(e), _) => return Err(format!("{img_name}: {}", e.message())),
        };
        let id = if alpha {
            match alpha_as_grey(&data) {
                Some(grey) => add_image(self.textures, &img_name, &grey, space, wrap)?,
                None => return Ok(None),
            }
        } else {
            add_image(self.textures, &img_name, &data, space, wrap)?
        };
        self.cache.push((key, id));
        Ok(Some(id))
    }

    fn image(
        &mut self,
        image: &gltf::Image,
    ) -> std::result::Result<std::rc::Rc<gltf::image::Data>, gltf_image::Failure> {
        let i = image.index();
        if let Some(Some(d)) = self.images.get(i) {
            return Ok(d.clone());
        }
        if let gltf::image::Source::View { view, .. } = image.source() {
            let ok = self.buffers.get(view.buffer().index()).is_some_and(|b| {
                view.offset()
                    .checked_add(view.length())
                    .is_some_and(|e| e <= b.len())
            });
            if !ok {
                return Err(gltf_image::Failure::Broken(
                    "its buffer view runs past the end of its buffer".into(),
                ));
            }
        }
        let data = decode_image(image, self.base, self.buffers)?;
        let d = std::rc::Rc::new(data);
        if let Some(slot) = self.images.get_mut(i) {
            *slot = Some(d.clone());
        }
        Ok(d)
    }
}

/// The accessor types the `gltf` reader assumes for the attributes we read (it only
/// debug-asserts them): POSITION, NORMAL VEC3 float; TANGENT VEC4 float; TEXCOORD VEC2
/// float or normalised unsigned byte/short; COLOR VEC3/VEC4 float or unsigned byte/short.
fn check_type(sem: &gltf::Semantic, acc: &gltf::Accessor) -> std::result::Result<(), &'static str> {
    use gltf::Semantic as S;
    use gltf::accessor::{DataType as T, Dimensions as D};
    let (dims, ty) = (acc.dimensions(), acc.data_type());
    let ok = match sem {
        // KHR_mesh_quantization's types too (read by `read_quantized`).
        S::Positions => dims == D::Vec3 && matches!(ty, T::F32 | T::I8 | T::U8 | T::I16 | T::U16),
        S::Normals => {
            dims == D::Vec3 && (ty == T::F32 || matches!(ty, T::I8 | T::I16) && acc.normalized())
        }
        S::Tangents => {
            dims == D::Vec4 && (ty == T::F32 || matches!(ty, T::I8 | T::I16) && acc.normalized())
        }
        S::TexCoords(_) => {
            dims == D::Vec2 && matches!(ty, T::F32 | T::I8 | T::U8 | T::I16 | T::U16)
        }
        S::Colors(_) => matches!(dims, D::Vec3 | D::Vec4) && matches!(ty, T::F32 | T::U8 | T::U16),
        S::Joints(_) => dims == D::Vec4 && matches!(ty, T::U8 | T::U16),
        S::Weights(_) => dims == D::Vec4 && matches!(ty, T::F32 | T::U8 | T::U16),
        #[allow(unreachable_patterns)]
        _ => true,
    };
    if ok {
        Ok(())
    } else {
        Err("has a type or component type this attribute does not allow")
    }
}

/// An integer accessor (KHR_mesh_quantization: byte or short, signed or not, normalised or
/// not) as floats, up to 4 components (the rest 0). Normalised values follow the glTF
/// rule: unsigned c / max, signed max(c / max, −1). The accessor was bounds-checked
/// ([`Ctx::check_accessor`]) and its type checked ([`check_type`]) before.
fn read_quantized(acc: &gltf::Accessor, buffers: &[gltf::buffer::Data]) -> Vec<[f32; 4]> {
    use gltf::accessor::DataType as T;
    let (Some(view), n) = (acc.view(), acc.dimensions().multiplicity()) else {
        return Vec::new();
    };
    let Some(buf) = buffers.get(view.buffer().index()) else {
        return Vec::new();
    };
    let elem = acc.size();
    let stride = view.stride().unwrap_or(elem).max(elem);
    let base = view.offset() + acc.offset();
    let norm = acc.normalized();
    let (size, max) = match acc.data_type() {
        T::I8 => (1, 127.0),
        T::U8 => (1, 255.0),
        T::I16 => (2, 32767.0),
        T::U16 => (2, 65535.0),
        _ => (4, 1.0),
    };
    let comp = |b: &[u8]| -> f32 {
        let v = match acc.data_type() {
            T::I8 => b[0] as i8 as f32,
            T::U8 => b[0] as f32,
            T::I16 => i16::from_le_bytes([b[0], b[1]]) as f32,
            T::U16 => u16::from_le_bytes([b[0], b[1]]) as f32,
            T::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            T::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        };
        if norm { (v / max).max(-1.0) } else { v }
    };
    (0..acc.count())
        .map(|i| {
            let at = base + i * stride;
            std::array::from_fn(|c| {
                let o = at + c * size;
                match buf.get(o..o + size) {
                    Some(b) if c < n => comp(b),
                    _ => 0.0,
                }
            })
        })
        .collect()
}

/// `KHR_texture_transform` of a plain texture info (base colour, metallic-roughness,
/// emissive), which the crate parses itself: see [`uv_transform`].
fn info_transform(t: &gltf::texture::Info, what: &str) -> Res<(u32, Affine2)> {
    let Some(x) = t.texture_transform() else {
        return Ok((t.tex_coord(), Affine2::IDENTITY));
    };
    let (o, r, s) = (x.offset(), x.rotation(), x.scale());
    if !o.iter().chain(&s).chain(&[r]).all(|v| v.is_finite()) {
        return Err(format!(
            "{what}: KHR_texture_transform offset, rotation and scale must be finite"
        ));
    }
    let tc = x.tex_coord().unwrap_or(t.tex_coord());
    Ok((tc, crate::texture::khr_uv_transform(o, r, s)))
}

/// A texture slot's `KHR_texture_transform` as an affine uv map, and the texture coordinate
/// set it selects (its `texCoord` overrides the slot's). The normal and occlusion texture
/// infos keep the extension as JSON (the crate parses it only on plain infos). Absent:
/// identity and `tex_coord`.
fn uv_transform(
    ext: Option<&serde_json::Value>,
    tex_coord: u32,
    what: &str,
) -> Res<(u32, Affine2)> {
    let Some(v) = ext else {
        return Ok((tex_coord, Affine2::IDENTITY));
    };
    let bad = || {
        format!(
            "{what}: KHR_texture_transform is malformed (offset, rotation, scale must be finite numbers)"
        )
    };
    let pair = |key: &str, default: [f32; 2]| -> Res<[f32; 2]> {
        match v.get(key) {
            None => Ok(default),
            Some(a) => {
                let a = a.as_array().filter(|a| a.len() == 2).ok_or_else(bad)?;
                let f =
                    |x: &serde_json::Value| x.as_f64().map(|x| x as f32).filter(|x| x.is_finite());
                Ok([f(&a[0]).ok_or_else(bad)?, f(&a[1]).ok_or_else(bad)?])
            }
        }
    };
    let offset = pair("offset", [0.0, 0.0])?;
    let scale = pair("scale", [1.0, 1.0])?;
    let rotation = match v.get("rotation") {
        None => 0.0,
        Some(r) => r
            .as_f64()
            .map(|x| x as f32)
            .filter(|x| x.is_finite())
            .ok_or_else(bad)?,
    };
    let tc = match v.get("texCoord") {
        None => tex_coord,
        Some(t) => t
            .as_u64()
            .and_then(|t| u32::try_from(t).ok())
            .ok_or_else(bad)?,
    };
    Ok((
        tc,
        crate::texture::khr_uv_transform(offset, rotation, scale),
    ))
}

/// A decoded image with its alpha copied into R, G and B (same format and size), or `None`
/// when it has no alpha channel.
fn alpha_as_grey(d: &gltf::image::Data) -> Option<gltf::image::Data> {
    use gltf::image::Format as F;
    let (channels, bytes) = match d.format {
        F::R8G8 => (2, 1),
        F::R8G8B8A8 => (4, 1),
        F::R16G16 => (2, 2),
        F::R16G16B16A16 => (4, 2),
        F::R32G32B32A32FLOAT => (4, 4),
        _ => return None,
    };
    let mut pixels = d.pixels.clone();
    let a = (channels - 1) * bytes;
    for p in pixels.chunks_exact_mut(channels * bytes) {
        for c in 0..channels - 1 {
            p.copy_within(a..a + bytes, c * bytes);
        }
    }
    Some(gltf::image::Data {
        pixels,
        format: d.format,
        width: d.width,
        height: d.height,
    })
}

fn wrap_of(w: gltf::texture::WrappingMode) -> Wrap {
    match w {
        gltf::texture::WrappingMode::Repeat => Wrap::Repeat,
        gltf::texture::WrappingMode::ClampToEdge => Wrap::Clamp,
        gltf::texture::WrappingMode::MirroredRepeat => Wrap::Mirror,
    }
}

/// The spec's default material: white, fully metallic, fully rough.
fn gltf_default_material() -> Material {
    Material {
        name: "glTF default".into(),
        base_color: Vec3::ONE,
        metallic: 1.0,
        roughness: 1.0,
        ..Material::default()
    }
}

/// Add a decoded glTF image to the set. 8-bit images go through the 8-bit path (sRGB or
/// linear per `space`); 16-bit ones are scaled to [0, 1] and sRGB-decoded when `space` is
/// sRGB; float ones are linear values taken as they are. Grey images fill R, G and B; grey
/// + alpha images are grey and alpha (the `image` crate's luma-alpha).
fn add_image(
    set: &mut TextureSet,
    name: &str,
    d: &gltf::image::Data,
    space: ColorSpace,
    wrap: [Wrap; 2],
) -> Res<u32> {
    use gltf::image::Format as F;
    let (w, h) = (d.width, d.height);
    if w == 0 || h == 0 || w > MAX_TEXTURE_DIM || h > MAX_TEXTURE_DIM {
        return Err(format!(
            "{name} is {w}x{h}: texture sides must be 1..={MAX_TEXTURE_DIM}"
        ));
    }
    let (channels, bytes) = match d.format {
        F::R8 => (1, 1),
        F::R8G8 => (2, 1),
        F::R8G8B8 => (3, 1),
        F::R8G8B8A8 => (4, 1),
        F::R16 => (1, 2),
        F::R16G16 => (2, 2),
        F::R16G16B16 => (3, 2),
        F::R16G16B16A16 => (4, 2),
        F::R32G32B32FLOAT => (3, 4),
        F::R32G32B32A32FLOAT => (4, 4),
    };
    let n = (w as usize) * (h as usize);
    if d.pixels.len() != n * channels * bytes {
        return Err(format!("{name}: decoded size does not match {w}x{h}"));
    }
    let expand = |p: [f32; 4]| -> [f32; 4] {
        match channels {
            1 => [p[0], p[0], p[0], 1.0],
            2 => [p[0], p[0], p[0], p[1]],
            3 => [p[0], p[1], p[2], 1.0],
            _ => p,
        }
    };
    match bytes {
        1 => Ok(set.add_u8(name, w, h, &d.pixels, channels, space, wrap)),
        2 => {
            let decode = |v: f32| match space {
                ColorSpace::Srgb => crate::texture::srgb_to_linear(v),
                ColorSpace::Linear => v,
            };
            let texels = d
                .pixels
                .chunks_exact(channels * 2)
                .map(|p| {
                    let ch = |c: usize| {
                        p.get(2 * c..2 * c + 2)
                            .map(|b| u16::from_ne_bytes([b[0], b[1]]) as f32 / 65535.0)
                            .unwrap_or(0.0)
                    };
                    let q = expand(std::array::from_fn(ch));
                    [decode(q[0]), decode(q[1]), decode(q[2]), q[3]]
                })
                .collect();
            Ok(set.add_linear(name, w, h, texels, wrap))
        }
        _ => {
            let texels: Vec<[f32; 4]> = d
                .pixels
                .chunks_exact(channels * 4)
                .map(|p| {
                    expand(std::array::from_fn(|c| {
                        p.get(4 * c..4 * c + 4)
                            .map(|b| f32::from_ne_bytes([b[0], b[1], b[2], b[3]]))
                            .unwrap_or(0.0)
                    }))
                })
                .collect();
            if texels.iter().flatten().any(|v| !v.is_finite() || *v < 0.0) {
                return Err(format!("{name} holds NaN, Inf or negative texels"));
            }
            Ok(set.add_linear(name, w, h, texels, wrap))
        }
    }
}

/// A perspective camera at a node: eye at its origin, looking down its −Z, up its +Y.
fn camera_from(world: &Mat4, yfov: f32, znear: f32, node: &str) -> Res<Camera> {
    let eye = world.transform_point3(Vec3::ZERO);
    let dir = world.transform_vector3(Vec3::NEG_Z).normalize_or_zero();
    let cam = Camera {
        eye,
        target: eye + dir,
        up: world.transform_vector3(Vec3::Y),
        fov_y: yfov.to_degrees(),
        near: znear,
    };
    cam.validate().map_err(|m| format!("{node}: {m}"))?;
    Ok(cam)
}

fn light_from(l: &gltf::khr_lights_punctual::Light, world: &Mat4) -> Res<Light> {
    use gltf::khr_lights_punctual::Kind;
    let name = named("light", l.index(), l.name());
    let color = Vec3::from_array(l.color());
    let range = l.range().unwrap_or(0.0);
    let intensity = l.intensity();
    let ok = |x: f32| x.is_finite() && x >= 0.0;
    if !(color.is_finite() && ok(color.min_element()) && ok(intensity) && ok(range)) {
        return Err(format!(
            "{name}: colour, intensity and range must be finite and not negative"
        ));
    }
    let position = world.transform_point3(Vec3::ZERO);
    let direction = || {
        world
            .transform_vector3(Vec3::NEG_Z)
            .try_normalize()
            .ok_or_else(|| format!("{name}: its node's transform has no −Z direction"))
    };
    let kind = match l.kind() {
        Kind::Directional => LightKind::Directional {
            direction: direction()?,
        },
        Kind::Point => LightKind::Point { position, range },
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => {
            let half_pi = std::f32::consts::FRAC_PI_2;
            if !(0.0..=half_pi).contains(&outer_cone_angle)
                || !(0.0..=outer_cone_angle).contains(&inner_cone_angle)
            {
                return Err(format!(
                    "{name}: need 0 <= innerConeAngle <= outerConeAngle <= pi/2"
                ));
            }
            LightKind::Spot {
                position,
                direction: direction()?,
                range,
                cos_inner: inner_cone_angle.cos(),
                cos_outer: outer_cone_angle.cos(),
            }
        }
    };
    Ok(Light::new(kind, color * intensity))
}
