//! Wavefront OBJ meshes (and their MTL materials) through `tobj`.
//!
//! Takes: an `.obj` file (faces of any size are triangulated). Produces: indexed [`Mesh`]es
//! with one normal per vertex, plus warnings for what was repaired. Triangles that touch a
//! NaN/Inf vertex are dropped and counted; normals that are missing or unusable are
//! generated (area-weighted face normals).
//!
//! [`load`] ignores `mtllib` and merges all objects into one mesh (the TOML scene gives the
//! material). [`load_with_materials`] reads the MTL files too (relative to the OBJ; a missing
//! one is a warning) and gives one mesh per material, with the PBR extension of MTL mapped
//! to our metallic-roughness model:
//!
//! | MTL | material |
//! | --- | --- |
//! | `Kd`, `map_Kd` | base colour (map sRGB) |
//! | `Pr`, `map_Pr` | roughness (map linear, R channel) |
//! | `Pm`, `map_Pm` | metallic (map linear, R channel) |
//! | `Ke`, `map_Ke` | emissive (map sRGB) |
//! | `norm`, `map_Bump`, `bump` | tangent-space normal map (linear); `-bm s` → normal scale |
//!
//! `map_Pr` and `map_Pm` are combined into one linear texture in glTF's layout (G =
//! roughness, B = metallic, R unused), the smaller resampled (nearest) to the larger's size;
//! when only one is given the other channel is 1 so its factor alone applies. Without `Pr`
//! the roughness comes from the Phong exponent, roughness = √(2 / (Ns + 2)) (the exponent
//! whose Blinn-Phong lobe has the width of a GGX lobe of α = roughness², the usual
//! conversion), and 0.5 without `Ns`; without `Pm` metallic is 0 (MTL's classic materials are
//! dielectrics). Texture paths are relative to the MTL file; `-clamp on` selects clamped
//! wrapping; other texture options are ignored with a warning.

use super::{Material, MaterialTextures, Mesh};
use crate::error::{Error, Result};
use crate::texture::{ColorSpace, TextureSet, Wrap};
use glam::Vec3;
use std::cell::RefCell;
use std::path::{Path, PathBuf};

/// Load an OBJ file, ignoring its MTL files; returns the mesh (all objects merged) and
/// warnings.
pub fn load(path: &Path) -> Result<(Mesh, Vec<String>)> {
    let bytes = crate::assets::read(path)?;
    parse(&bytes, path)
}

/// Parse OBJ text (`path` names it in messages).
pub fn parse(bytes: &[u8], path: &Path) -> Result<(Mesh, Vec<String>)> {
    let models = read_models(bytes, path, |_| Err(tobj::LoadError::OpenFileFailed))?.0;
    let all: Vec<&tobj::Model> = models.iter().collect();
    build_mesh(&all, path, super::file_stem_or_empty(path))
}

fn read_models(
    bytes: &[u8],
    path: &Path,
    mtl: impl Fn(&Path) -> tobj::MTLLoadResult,
) -> Result<(Vec<tobj::Model>, Vec<tobj::Material>)> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let mut reader = std::io::BufReader::new(bytes);
    let (models, mats) = tobj::load_obj_buf(&mut reader, &opts, mtl)
        .map_err(|e| Error::file(path, format!("malformed OBJ: {e}")))?;
    Ok((models, mats.unwrap_or_default()))
}

/// An OBJ with its materials: each mesh with its index into `materials` (`None`: faces
/// without a known material).
#[derive(Debug, Default)]
pub struct ObjImport {
    pub meshes: Vec<(Mesh, Option<usize>)>,
    pub materials: Vec<Material>,
    pub warnings: Vec<String>,
}

/// Load an OBJ and its MTL materials (textures go into `textures`): one mesh per material.
/// An OBJ without materials gives exactly the mesh of [`load`].
pub fn load_with_materials(path: &Path, textures: &mut TextureSet) -> Result<ObjImport> {
    let bytes = crate::assets::read(path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    // (MTL file, number of materials it gave), in load order; and problems.
    let libs: RefCell<Vec<(PathBuf, usize)>> = RefCell::new(Vec::new());
    let problems: RefCell<Vec<String>> = RefCell::new(Vec::new());
    let (models, mtls) = read_models(&bytes, path, |p| {
        let full = crate::assets::normalize(&dir.join(p));
        let read = crate::assets::read(&full).map_err(|e| {
            problems
                .borrow_mut()
                .push(format!("{e}: materials ignored"));
            tobj::LoadError::OpenFileFailed
        })?;
        let res = tobj::load_mtl_buf(&mut std::io::BufReader::new(&read[..]));
        match &res {
            Ok((m, _)) => libs.borrow_mut().push((full.clone(), m.len())),
            Err(e) => problems.borrow_mut().push(format!(
                "{}: malformed MTL ({e}): materials ignored",
                full.display()
            )),
        }
        res
    })?;
    let mut out = ObjImport {
        warnings: problems.into_inner(),
        ..Default::default()
    };
    let libs = libs.into_inner();
    let mut lib_of = libs.iter().flat_map(|(f, n)| std::iter::repeat_n(f, *n));
    let mut cache = Vec::new();
    for m in &mtls {
        let mtl = lib_of.next().cloned().unwrap_or_else(|| path.to_path_buf());
        let mat = mtl_material(m, &mtl, textures, &mut cache, &mut out.warnings)?;
        out.materials.push(mat);
    }
    // Group the models by material, in order of first appearance.
    let mut groups: Vec<(Option<usize>, Vec<&tobj::Model>)> = Vec::new();
    for model in &models {
        let id = model.mesh.material_id.filter(|&i| i < mtls.len());
        match groups.iter_mut().find(|(g, _)| *g == id) {
            Some((_, list)) => list.push(model),
            None => groups.push((id, vec![model])),
        }
    }
    let stem = super::file_stem_or_empty(path);
    if groups.len() <= 1 {
        let all: Vec<&tobj::Model> = models.iter().collect();
        let (mesh, w) = build_mesh(&all, path, stem)?;
        out.warnings.extend(w);
        out.meshes.push((mesh, groups.first().and_then(|g| g.0)));
        return Ok(out);
    }
    for (id, list) in groups {
        if list.iter().all(|m| m.mesh.indices.is_empty()) {
            continue;
        }
        let name = match id {
            Some(i) => format!("{stem}/{}", mtls[i].name),
            None => format!("{stem}/(no material)"),
        };
        let (mesh, w) = build_mesh(&list, path, name)?;
        out.warnings.extend(w);
        out.meshes.push((mesh, id));
    }
    if out.meshes.is_empty() {
        return Err(Error::file(path, "OBJ contains no faces"));
    }
    Ok(out)
}

/// A texture map statement's file name and the options we read.
struct MapSpec {
    file: String,
    bump_scale: Option<f32>,
    clamp: bool,
    ignored: Vec<String>,
}

/// Parse `[-option args…]… file name` (the file name may contain spaces).
fn parse_map(s: &str) -> MapSpec {
    let toks: Vec<&str> = s.split_whitespace().collect();
    let mut spec = MapSpec {
        file: String::new(),
        bump_scale: None,
        clamp: false,
        ignored: Vec::new(),
    };
    let mut i = 0;
    while i < toks.len() && toks[i].starts_with('-') && toks[i].len() > 1 {
        let opt = &toks[i][1..];
        i += 1;
        let is_arg = |t: &str| t.parse::<f32>().is_ok() || t == "on" || t == "off";
        let max_args = match opt {
            "o" | "s" | "t" => 3,
            "mm" => 2,
            "imfchan" | "type" => 1,
            _ => 1,
        };
        let start = i;
        while i < toks.len()
            && i - start < max_args
            && (is_arg(toks[i]) || opt == "imfchan" || opt == "type")
        {
            i += 1;
        }
        let args = &toks[start..i];
        match (opt, args) {
            ("bm", [v]) => spec.bump_scale = v.parse().ok(),
            ("clamp", [v]) => spec.clamp = *v == "on",
            _ => spec.ignored.push(format!("-{opt}")),
        }
    }
    spec.file = toks[i.min(toks.len())..].join(" ");
    spec
}

fn param<'a>(m: &'a tobj::Material, key: &str) -> Option<&'a str> {
    m.unknown_param.get(key).map(String::as_str)
}

/// One MTL material (from file `mtl`, whose directory its texture paths start from) in our
/// model (see the module documentation).
fn mtl_material(
    m: &tobj::Material,
    mtl: &Path,
    textures: &mut TextureSet,
    cache: &mut Vec<((PathBuf, ColorSpace, Wrap), u32)>,
    warnings: &mut Vec<String>,
) -> Result<Material> {
    let what = format!("MTL material '{}'", m.name);
    let dir = mtl.parent().unwrap_or(Path::new(""));
    let bad = |msg: String| Error::file(mtl, msg);
    let scalar = |key: &str| -> Result<Option<f32>> {
        param(m, key)
            .map(|v| {
                v.trim()
                    .parse::<f32>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| bad(format!("{what}: {key} '{v}' is not a number")))
            })
            .transpose()
    };
    let base_color = Vec3::from_array(m.diffuse.unwrap_or([0.8; 3]));
    let emissive = Vec3::from_array(m.emissive.unwrap_or([0.0; 3]));
    for (key, v) in [("Kd", base_color), ("Ke", emissive)] {
        if !v.is_finite() || v.min_element() < 0.0 {
            return Err(bad(format!(
                "{what}: {key} must be finite and not negative"
            )));
        }
    }
    let roughness = match (scalar("Pr")?, m.shininess) {
        (Some(r), _) => r,
        (None, Some(ns)) if ns.is_finite() => (2.0 / (ns.max(0.0) + 2.0)).sqrt(),
        _ => 0.5,
    }
    .clamp(0.0, 1.0);
    let metallic = scalar("Pm")?.unwrap_or(0.0).clamp(0.0, 1.0);

    let mut load = |spec: &MapSpec, space: ColorSpace, slot: &str| -> Result<u32> {
        if !spec.ignored.is_empty() {
            warnings.push(format!(
                "{what} {slot}: texture options {} ignored",
                spec.ignored.join(" ")
            ));
        }
        let wrap = if spec.clamp {
            Wrap::Clamp
        } else {
            Wrap::Repeat
        };
        let file = crate::assets::normalize(&dir.join(&spec.file));
        let key = (file.clone(), space, wrap);
        if let Some((_, id)) = cache.iter().find(|(k, _)| *k == key) {
            return Ok(*id);
        }
        let id = textures.add_file(&file, space, [wrap; 2])?;
        cache.push((key, id));
        Ok(id)
    };
    let spec_of = |s: Option<&str>| s.map(parse_map).filter(|s| !s.file.is_empty());
    let mut tex = MaterialTextures::default();
    if let Some(s) = spec_of(m.diffuse_texture.as_deref()) {
        tex.base_color = Some(load(&s, ColorSpace::Srgb, "map_Kd")?);
    }
    if let Some(s) = spec_of(param(m, "map_Ke")) {
        tex.emissive = Some(load(&s, ColorSpace::Srgb, "map_Ke")?);
    }
    let mut normal_scale = 1.0;
    if let Some(s) = spec_of(param(m, "norm").or(m.normal_texture.as_deref())) {
        normal_scale = s.bump_scale.unwrap_or(1.0);
        tex.normal = Some(load(&s, ColorSpace::Linear, "normal map")?);
    }
    let pr = spec_of(param(m, "map_Pr"));
    let pm = spec_of(param(m, "map_Pm"));
    if pr.is_some() || pm.is_some() {
        let clamp = pr.as_ref().or(pm.as_ref()).is_some_and(|s| s.clamp);
        let wrap = if clamp { Wrap::Clamp } else { Wrap::Repeat };
        let read = |s: &Option<MapSpec>| -> Result<Option<image::GrayImage>> {
            s.as_ref()
                .map(|s| {
                    let file = crate::assets::normalize(&dir.join(&s.file));
                    let bytes = crate::assets::read(&file)?;
                    let img = image::load_from_memory(&bytes)
                        .map_err(|e| Error::file(&file, format!("cannot decode texture: {e}")))?;
                    let (w, h) = (img.width(), img.height());
                    let max = crate::texture::MAX_TEXTURE_DIM;
                    if w == 0 || h == 0 || w > max || h > max {
                        return Err(Error::file(
                            &file,
                            format!("texture is {w}x{h}: sides must be 1..={max}"),
                        ));
                    }
                    // The R channel holds the value.
                    let rgba = img.into_rgba8();
                    Ok(image::GrayImage::from_fn(w, h, |x, y| {
                        image::Luma([rgba.get_pixel(x, y)[0]])
                    }))
                })
                .transpose()
        };
        let (r, mm) = (read(&pr)?, read(&pm)?);
        let w = r.iter().chain(&mm).map(|i| i.width()).max().unwrap_or(1);
        let h = r.iter().chain(&mm).map(|i| i.height()).max().unwrap_or(1);
        if let (Some(a), Some(b)) = (&r, &mm)
            && a.dimensions() != b.dimensions()
        {
            warnings.push(format!(
                "{what}: map_Pr is {}x{} and map_Pm {}x{}: resampled (nearest) to {w}x{h}",
                a.width(),
                a.height(),
                b.width(),
                b.height()
            ));
        }
        let at = |img: &Option<image::GrayImage>, x: u32, y: u32| -> u8 {
            img.as_ref().map_or(255, |i| {
                let sx = (x as u64 * i.width() as u64 / w as u64) as u32;
                let sy = (y as u64 * i.height() as u64 / h as u64) as u32;
                i.get_pixel(sx, sy)[0]
            })
        };
        let mut rgba = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h {
            for x in 0..w {
                rgba.extend_from_slice(&[255, at(&r, x, y), at(&mm, x, y), 255]);
            }
        }
        let name = format!("{} map_Pr+map_Pm", m.name);
        tex.metallic_roughness =
            Some(textures.add_rgba8(&name, w, h, &rgba, ColorSpace::Linear, [wrap; 2]));
    }
    Ok(Material {
        name: m.name.clone(),
        base_color,
        metallic,
        roughness,
        reflectance: 0.5,
        emissive,
        textures: tex,
        normal_scale,
        occlusion_strength: 1.0,
        double_sided: false,
        uv_transforms: [glam::Affine2::IDENTITY; super::slot::COUNT],
        tex_coords: [0; super::slot::COUNT],
        alpha: 1.0,
        alpha_cutoff: None,
        ..Material::default()
    })
}

/// Merge `models` into one mesh named `name`.
fn build_mesh(models: &[&tobj::Model], path: &Path, name: String) -> Result<(Mesh, Vec<String>)> {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut indices = Vec::new();
    let mut uvs = Vec::new();
    let mut have_normals = true;
    // Texture coordinates only when every object has them; OBJ's v points up the image,
    // ours (glTF's) down it.
    let have_uvs = models
        .iter()
        .all(|m| m.mesh.texcoords.len() / 2 == m.mesh.positions.len() / 3);
    for m in models {
        let mesh = &m.mesh;
        let base = positions.len() as u32;
        let nv = mesh.positions.len() / 3;
        positions.extend(
            mesh.positions
                .chunks_exact(3)
                .map(|p| Vec3::new(p[0], p[1], p[2])),
        );
        if mesh.normals.len() == mesh.positions.len() {
            normals.extend(
                mesh.normals
                    .chunks_exact(3)
                    .map(|n| Vec3::new(n[0], n[1], n[2])),
            );
        } else {
            have_normals = false;
            normals.extend(std::iter::repeat_n(Vec3::ZERO, nv));
        }
        if have_uvs {
            uvs.extend(mesh.texcoords.chunks_exact(2).map(|t| {
                let uv = glam::Vec2::new(t[0], 1.0 - t[1]);
                if uv.is_finite() { uv } else { glam::Vec2::ZERO }
            }));
        }
        for t in mesh.indices.chunks_exact(3) {
            if t.iter().any(|&i| i as usize >= nv) {
                return Err(Error::file(
                    path,
                    format!(
                        "face index {} out of bounds",
                        t.iter().max().unwrap_or(&0) + 1
                    ),
                ));
            }
            indices.push([base + t[0], base + t[1], base + t[2]]);
        }
    }
    if indices.is_empty() {
        return Err(Error::file(path, "OBJ contains no faces"));
    }
    let mut warnings = Vec::new();
    let (indices, dropped) = drop_non_finite(&positions, indices);
    if dropped > 0 {
        warnings.push(format!(
            "{}: dropped {dropped} triangles with NaN/Inf vertices",
            path.display()
        ));
    }
    if indices.is_empty() {
        return Err(Error::file(path, "no triangle with finite vertices"));
    }
    let bad_normals = normals
        .iter()
        .filter(|n| !n.is_finite() || n.length_squared() < 1e-12)
        .count();
    if !have_normals || bad_normals > 0 {
        let generated = generate_normals(&positions, &indices);
        for (n, g) in normals.iter_mut().zip(&generated) {
            if !have_normals || !n.is_finite() || n.length_squared() < 1e-12 {
                *n = *g;
            }
        }
        if have_normals {
            warnings.push(format!(
                "{}: regenerated {bad_normals} unusable vertex normals",
                path.display()
            ));
        }
    }
    for n in &mut normals {
        *n = n.try_normalize().unwrap_or(Vec3::Y);
    }
    Ok((
        Mesh {
            name,
            positions,
            normals,
            indices,
            uvs,
            ..Default::default()
        },
        warnings,
    ))
}

/// Remove triangles that reference a non-finite vertex; returns the rest and the count.
pub fn drop_non_finite(positions: &[Vec3], indices: Vec<[u32; 3]>) -> (Vec<[u32; 3]>, usize) {
    let before = indices.len();
    let kept: Vec<_> = indices
        .into_iter()
        .filter(|t| t.iter().all(|&i| positions[i as usize].is_finite()))
        .collect();
    let dropped = before - kept.len();
    (kept, dropped)
}

/// Area-weighted vertex normals (zero-area faces contribute nothing; isolated vertices get +Y).
pub fn generate_normals(positions: &[Vec3], indices: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::ZERO; positions.len()];
    for t in indices {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a);
        if n.is_finite() {
            for &i in t {
                acc[i as usize] += n;
            }
        }
    }
    acc.into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Y))
        .collect()
}
