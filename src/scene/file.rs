//! The TOML scene format: parse, check, and turn into a [`Scene`].
//!
//! Takes: the text of a scene file and the directory its relative paths start from.
//! Produces: a validated [`Scene`] or one error line `file: line N: problem`.
//!
//! Every table denies unknown keys (a typo such as `roughnes` is an error naming the key,
//! not a silently ignored setting). Angles are in degrees. See `assets/scenes/example.toml`
//! for the format and README for the full reference.

use super::{
    Camera, EnvSource, Environment, Geometry, ImageSettings, Light, LightKind, Material,
    MaterialTextures, Mesh, Scene, Tonemap, obj, primitives,
};
use crate::error::{Error, Result};
use crate::texture::{ColorSpace, TextureSet, Wrap};
use glam::{EulerRot, Mat4, Quat, Vec3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileScene {
    camera: FileCamera,
    #[serde(default)]
    image: FileImage,
    #[serde(default)]
    environment: Option<FileEnv>,
    #[serde(default, rename = "material")]
    materials: Vec<FileMaterial>,
    #[serde(default, rename = "mesh")]
    meshes: Vec<FileMesh>,
    #[serde(default, rename = "light")]
    lights: Vec<FileLight>,
    #[serde(default)]
    render: FileRender,
}

/// `[render]`: how every renderer shades the scene.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct FileRender {
    /// The specular geometry term (`schlick-ggx`, `smith`, `smith-correlated`).
    #[serde(default, deserialize_with = "geometry_name")]
    geometry: Option<Geometry>,
    /// The split sum's lookup direction (`reflect`, `dominant`).
    #[serde(default, deserialize_with = "ibl_direction_name")]
    ibl_direction: Option<super::IblDirection>,
    /// Shadow maps (`on`/`off`; default off).
    #[serde(default, deserialize_with = "on_off")]
    shadows: Option<bool>,
    /// Image-light occlusion (`on`/`off`; default off).
    #[serde(default, deserialize_with = "on_off")]
    occlusion: Option<bool>,
    /// Quality preset (`draft`, `default`, `high`, `reference`).
    #[serde(default, deserialize_with = "quality_name")]
    quality: Option<super::Quality>,
    /// `env`, `transparent` or `#rrggbb` (default `env`).
    #[serde(default, deserialize_with = "background_name")]
    background: Option<crate::output::Background>,
}

/// A `--background` value; anything else is a parse error at its line.
fn background_name<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<crate::output::Background>, D::Error> {
    let s = String::deserialize(d)?;
    crate::output::Background::parse(&s)
        .map(Some)
        .map_err(serde::de::Error::custom)
}

/// A quality preset by name; anything else is a parse error at its line.
fn quality_name<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<super::Quality>, D::Error> {
    let s = String::deserialize(d)?;
    super::Quality::parse(&s)
        .map(Some)
        .map_err(serde::de::Error::custom)
}

/// `on` or `off`; anything else is a parse error at its line.
fn on_off<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Option<bool>, D::Error> {
    let s = String::deserialize(d)?;
    match s.as_str() {
        "on" => Ok(Some(true)),
        "off" => Ok(Some(false)),
        _ => Err(serde::de::Error::custom(format!(
            "unknown value '{s}' (one of: on, off)"
        ))),
    }
}

/// An image-light lookup direction by name; an unknown name is a parse error at its line.
fn ibl_direction_name<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<super::IblDirection>, D::Error> {
    let s = String::deserialize(d)?;
    super::IblDirection::parse(&s).map(Some).ok_or_else(|| {
        serde::de::Error::custom(format!(
            "unknown ibl_direction '{s}' (one of: {})",
            super::IblDirection::NAMES
        ))
    })
}

/// A geometry term by name; an unknown name is a parse error at its line.
fn geometry_name<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> std::result::Result<Option<Geometry>, D::Error> {
    let s = String::deserialize(d)?;
    Geometry::parse(&s).map(Some).ok_or_else(|| {
        serde::de::Error::custom(format!(
            "unknown geometry '{s}' (one of: {})",
            Geometry::NAMES
        ))
    })
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileCamera {
    eye: [f32; 3],
    target: [f32; 3],
    #[serde(default = "default_up")]
    up: [f32; 3],
    #[serde(default = "default_fov")]
    fov_y: f32,
    #[serde(default = "default_near")]
    near: f32,
}
fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}
fn default_fov() -> f32 {
    45.0
}
fn default_near() -> f32 {
    0.05
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileImage {
    #[serde(default = "default_w")]
    width: u32,
    #[serde(default = "default_h")]
    height: u32,
    #[serde(default)]
    exposure: f32,
    #[serde(default = "default_tonemap")]
    tonemap: String,
    #[serde(default = "default_msaa")]
    msaa: u32,
}
fn default_msaa() -> u32 {
    1
}
fn default_w() -> u32 {
    640
}
fn default_h() -> u32 {
    360
}
fn default_tonemap() -> String {
    "aces".into()
}
impl Default for FileImage {
    fn default() -> Self {
        Self {
            width: default_w(),
            height: default_h(),
            exposure: 0.0,
            tonemap: default_tonemap(),
            msaa: 1,
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileEnv {
    color: Option<[f32; 3]>,
    map: Option<String>,
    #[serde(default = "one")]
    intensity: f32,
    #[serde(default)]
    rotation_y: f32,
    #[serde(default = "yes")]
    background: bool,
    #[serde(default = "yes")]
    lighting: bool,
}
fn one() -> f32 {
    1.0
}
fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileMaterial {
    name: String,
    #[serde(default = "default_base")]
    base_color: [f32; 3],
    #[serde(default)]
    metallic: f32,
    #[serde(default = "half")]
    roughness: f32,
    #[serde(default = "half")]
    reflectance: f32,
    #[serde(default)]
    emissive: [f32; 3],
    /// Texture files (PNG/JPEG), glTF's channel conventions: base colour and emissive are
    /// sRGB; metallic (B) / roughness (G), normal and occlusion (R) are linear. Each
    /// multiplies the factor above (the normal map perturbs the mesh normal).
    base_color_map: Option<String>,
    metallic_roughness_map: Option<String>,
    normal_map: Option<String>,
    occlusion_map: Option<String>,
    emissive_map: Option<String>,
    #[serde(default = "one")]
    normal_scale: f32,
    #[serde(default = "one")]
    occlusion_strength: f32,
    /// Texture wrap mode: "repeat" (default), "clamp" or "mirror".
    #[serde(default = "default_wrap")]
    wrap: String,
    #[serde(default)]
    double_sided: bool,
    /// Alpha factor (times the base colour map's alpha). With `alpha_cutoff`: the mask's
    /// input; without: the material is alpha-blended.
    alpha: Option<f32>,
    /// Alpha masking: covered only where alpha >= this (cut-out leaves, fences).
    alpha_cutoff: Option<f32>,
    /// Index of refraction of the dielectric (glTF KHR_materials_ior): replaces
    /// `reflectance`; 1 or more, or 0 (Fresnel = 1).
    ior: Option<f32>,
    /// Dielectric specular weight and F0 colour (glTF KHR_materials_specular).
    #[serde(default = "one")]
    specular: f32,
    #[serde(default = "ones")]
    specular_color: [f32; 3],
    /// Clear-coat layer weight and roughness (glTF KHR_materials_clearcoat), in [0, 1].
    #[serde(default)]
    clearcoat: f32,
    #[serde(default)]
    clearcoat_roughness: f32,
    /// Sheen colour and roughness (glTF KHR_materials_sheen), in [0, 1]; colour 0: none.
    #[serde(default)]
    sheen_color: [f32; 3],
    #[serde(default)]
    sheen_roughness: f32,
    /// Thin-walled transmission weight (glTF KHR_materials_transmission), in [0, 1].
    #[serde(default)]
    transmission: f32,
    /// Volume (glTF KHR_materials_volume): thickness ≥ 0 (0: thin-walled), attenuation
    /// colour in [0, 1] and distance > 0 (absent: no attenuation).
    #[serde(default)]
    thickness: f32,
    #[serde(default = "ones")]
    attenuation_color: [f32; 3],
    attenuation_distance: Option<f32>,
}
fn ones() -> [f32; 3] {
    [1.0; 3]
}
fn default_wrap() -> String {
    "repeat".into()
}
fn default_base() -> [f32; 3] {
    [0.8, 0.8, 0.8]
}
fn half() -> f32 {
    0.5
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Scale {
    Uniform(f32),
    PerAxis([f32; 3]),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileMesh {
    obj: Option<String>,
    /// A glTF file (`.gltf`/`.glb`): all its meshes, materials, textures and lights, placed
    /// by their nodes and then by this entry's transform.
    gltf: Option<String>,
    sphere: Option<FileSphere>,
    plane: Option<FilePlane>,
    material: Option<String>,
    #[serde(default)]
    translate: [f32; 3],
    /// Euler angles in degrees, applied X then Y then Z.
    #[serde(default)]
    rotate: [f32; 3],
    scale: Option<Scale>,
    /// The mesh occludes lights (default true).
    #[serde(default = "yes")]
    cast_shadows: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSphere {
    #[serde(default = "one")]
    radius: f32,
    #[serde(default = "default_seg")]
    segments: u32,
    #[serde(default = "default_rings")]
    rings: u32,
}
fn default_seg() -> u32 {
    64
}
fn default_rings() -> u32 {
    32
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FilePlane {
    /// Side lengths along X and Z (the plane faces +Y).
    #[serde(default = "default_plane")]
    size: [f32; 2],
    /// Texture coordinates run from (0, 0) to this (default [1, 1]): > 1 tiles a texture.
    #[serde(default = "unit2")]
    uv_scale: [f32; 2],
}
fn unit2() -> [f32; 2] {
    [1.0, 1.0]
}
fn default_plane() -> [f32; 2] {
    [2.0, 2.0]
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileLight {
    #[serde(rename = "type")]
    kind: String,
    #[serde(default = "white")]
    color: [f32; 3],
    #[serde(default = "one")]
    intensity: f32,
    direction: Option<[f32; 3]>,
    position: Option<[f32; 3]>,
    /// 0 or absent: no range limit.
    #[serde(default)]
    range: f32,
    /// Spot cone half-angles, degrees.
    inner_angle: Option<f32>,
    outer_angle: Option<f32>,
    /// The light is occluded by shadow casters (default true).
    #[serde(default = "yes")]
    cast_shadows: bool,
    /// Point and spot lights: the emitter's radius (soft shadows), world units.
    radius: Option<f32>,
    /// Directional light: the emitter's angular diameter (soft shadows), degrees (the sun:
    /// 0.53).
    angular_diameter: Option<f32>,
}
fn white() -> [f32; 3] {
    [1.0, 1.0, 1.0]
}

/// Read and parse a scene file.
pub fn parse_file(path: &Path) -> Result<Scene> {
    let text = crate::assets::read_text(path)?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into());
    parse_str(&text, path, &base, &name)
}

/// 1-based line of a byte offset.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|b| *b == b'\n')
        .count()
        + 1
}

/// Deserialize TOML `text`, with a parse error as one line naming `path` and the line
/// (scene files here, job files in `batch`).
pub fn from_toml<T: serde::de::DeserializeOwned>(text: &str, path: &Path) -> Result<T> {
    toml::from_str(text).map_err(|e| {
        let at = e
            .span()
            .map(|s| format!("line {}: ", line_of(text, s.start)))
            .unwrap_or_default();
        Error::file(path, format!("{at}{}", e.message()))
    })
}

/// Parse scene text; `path` is used in error messages, `base` for relative paths.
pub fn parse_str(text: &str, path: &Path, base: &Path, name: &str) -> Result<Scene> {
    let fs: FileScene = from_toml(text, path)?;
    build(fs, path, base, name)
}

fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from_array(a)
}

fn finite(path: &Path, what: &str, vals: &[f32]) -> Result<()> {
    if vals.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::file(path, format!("{what} must be finite")))
    }
}

fn non_negative(path: &Path, what: &str, vals: &[f32]) -> Result<()> {
    finite(path, what, vals)?;
    if vals.iter().all(|v| *v >= 0.0) {
        Ok(())
    } else {
        Err(Error::file(path, format!("{what} must not be negative")))
    }
}

fn build(fs: FileScene, path: &Path, base: &Path, name: &str) -> Result<Scene> {
    let camera = file_camera(&fs.camera, path)?;
    let image = file_image(&fs.image, path)?;
    let geometry = fs.render.geometry.unwrap_or_default();
    let environment = file_environment(fs.environment, path, base)?;
    let mut textures = TextureSet::new();
    let mut materials = file_materials(&fs.materials, path, base, &mut textures)?;
    let (meshes, gltf_lights, warnings) =
        file_meshes(&fs.meshes, path, base, &mut materials, &mut textures)?;
    lights_from_gltf_limit(path, fs.lights.len() + gltf_lights.len())?;
    let mut lights = Vec::with_capacity(fs.lights.len() + gltf_lights.len());
    for (i, l) in fs.lights.iter().enumerate() {
        lights.push(file_light(l, path, i)?);
    }
    lights.extend(gltf_lights);

    let mut scene = Scene {
        name: name.to_string(),
        base_dir: base.to_path_buf(),
        camera,
        image,
        environment,
        materials,
        meshes,
        lights,
        geometry,
        ibl_direction: fs.render.ibl_direction.unwrap_or_default(),
        shadows: fs.render.shadows.unwrap_or(true),
        occlusion: fs.render.occlusion.unwrap_or(false),
        quality: fs.render.quality.unwrap_or_default(),
        background: fs.render.background.unwrap_or_default(),
        textures: std::sync::Arc::new(textures),
        warnings,
    };
    super::complete_textured_meshes(&mut scene);
    Ok(scene)
}

fn file_camera(c: &FileCamera, path: &Path) -> Result<Camera> {
    let camera = Camera {
        eye: v3(c.eye),
        target: v3(c.target),
        up: v3(c.up),
        fov_y: c.fov_y,
        near: c.near,
    };
    camera.validate().map_err(|m| Error::file(path, m))?;
    Ok(camera)
}

fn file_image(fi: &FileImage, path: &Path) -> Result<ImageSettings> {
    let tonemap = Tonemap::parse(&fi.tonemap).ok_or_else(|| {
        Error::file(
            path,
            format!(
                "unknown tonemap '{}' (one of: {})",
                fi.tonemap,
                Tonemap::NAMES
            ),
        )
    })?;
    let image = ImageSettings {
        width: fi.width,
        height: fi.height,
        exposure: fi.exposure,
        tonemap,
        msaa: fi.msaa,
    };
    image.validate().map_err(|m| Error::file(path, m))?;
    Ok(image)
}

fn file_environment(fe: Option<FileEnv>, path: &Path, base: &Path) -> Result<Environment> {
    Ok(match fe {
        None => Environment {
            source: EnvSource::Color(Vec3::ZERO),
            intensity: 1.0,
            rotation_y: 0.0,
            background: true,
            lighting: true,
        },
        Some(e) => {
            let source = match (e.color, e.map) {
                (Some(_), Some(_)) => {
                    return Err(Error::file(
                        path,
                        "environment: give either `color` or `map`, not both",
                    ));
                }
                (Some(col), None) => {
                    non_negative(path, "environment color", &col)?;
                    EnvSource::Color(v3(col))
                }
                (None, Some(m)) => EnvSource::Map(crate::assets::normalize(&base.join(m))),
                (None, None) => EnvSource::Color(Vec3::ZERO),
            };
            non_negative(path, "environment intensity", &[e.intensity])?;
            finite(path, "environment rotation_y", &[e.rotation_y])?;
            Environment {
                source,
                intensity: e.intensity,
                rotation_y: e.rotation_y,
                background: e.background,
                lighting: e.lighting,
            }
        }
    })
}

fn file_materials(
    fms: &[FileMaterial],
    path: &Path,
    base: &Path,
    textures: &mut TextureSet,
) -> Result<Vec<Material>> {
    let mut materials = Vec::with_capacity(fms.len());
    for m in fms {
        let what = format!("material '{}'", m.name);
        non_negative(path, &what, &m.base_color)?;
        non_negative(path, &what, &m.emissive)?;
        non_negative(path, &what, &[m.metallic, m.roughness, m.reflectance])?;
        if materials.iter().any(|x: &Material| x.name == m.name) {
            return Err(Error::file(
                path,
                format!("material '{}' is defined twice", m.name),
            ));
        }
        if m.metallic > 1.0 || m.roughness > 1.0 || m.reflectance > 1.0 {
            return Err(Error::file(
                path,
                format!("{what}: metallic, roughness and reflectance must be in [0, 1]"),
            ));
        }
        finite(path, &what, &[m.normal_scale])?;
        non_negative(
            path,
            &what,
            &[m.alpha.unwrap_or(1.0), m.alpha_cutoff.unwrap_or(0.0)],
        )?;
        non_negative(path, &what, &[m.occlusion_strength])?;
        if m.occlusion_strength > 1.0 {
            return Err(Error::file(
                path,
                format!("{what}: occlusion_strength must be in [0, 1]"),
            ));
        }
        specular_ext_valid(path, &what, m.ior, m.specular, &m.specular_color)?;
        non_negative(path, &what, &[m.clearcoat, m.clearcoat_roughness])?;
        if m.clearcoat > 1.0 || m.clearcoat_roughness > 1.0 {
            return Err(Error::file(
                path,
                format!("{what}: clearcoat and clearcoat_roughness must be in [0, 1]"),
            ));
        }
        non_negative(path, &what, &m.sheen_color)?;
        non_negative(path, &what, &[m.sheen_roughness])?;
        if m.sheen_color.iter().any(|&c| c > 1.0) || m.sheen_roughness > 1.0 {
            return Err(Error::file(
                path,
                format!("{what}: sheen_color and sheen_roughness must be in [0, 1]"),
            ));
        }
        non_negative(path, &what, &[m.transmission, m.thickness])?;
        non_negative(path, &what, &m.attenuation_color)?;
        if m.transmission > 1.0 || m.attenuation_color.iter().any(|&c| c > 1.0) {
            return Err(Error::file(
                path,
                format!("{what}: transmission and attenuation_color must be in [0, 1]"),
            ));
        }
        if let Some(d) = m.attenuation_distance
            && (d.is_nan() || d <= 0.0)
        {
            return Err(Error::file(
                path,
                format!("{what}: attenuation_distance = {d} must be a number > 0"),
            ));
        }
        let wrap = match m.wrap.as_str() {
            "repeat" => Wrap::Repeat,
            "clamp" => Wrap::Clamp,
            "mirror" => Wrap::Mirror,
            other => {
                return Err(Error::file(
                    path,
                    format!("{what}: unknown wrap '{other}' (one of: repeat, clamp, mirror)"),
                ));
            }
        };
        let mut map = |file: &Option<String>, space: ColorSpace| -> Result<Option<u32>> {
            file.as_ref()
                .map(|f| {
                    textures.add_file(&crate::assets::normalize(&base.join(f)), space, [wrap; 2])
                })
                .transpose()
        };
        let textures = MaterialTextures {
            base_color: map(&m.base_color_map, ColorSpace::Srgb)?,
            metallic_roughness: map(&m.metallic_roughness_map, ColorSpace::Linear)?,
            normal: map(&m.normal_map, ColorSpace::Linear)?,
            occlusion: map(&m.occlusion_map, ColorSpace::Linear)?,
            emissive: map(&m.emissive_map, ColorSpace::Srgb)?,
            ..MaterialTextures::default()
        };
        materials.push(Material {
            name: m.name.clone(),
            base_color: v3(m.base_color),
            metallic: m.metallic,
            roughness: m.roughness,
            reflectance: m.reflectance,
            emissive: v3(m.emissive),
            textures,
            normal_scale: m.normal_scale,
            occlusion_strength: m.occlusion_strength,
            double_sided: m.double_sided,
            uv_transforms: [glam::Affine2::IDENTITY; super::slot::COUNT],
            tex_coords: [0; super::slot::COUNT],
            alpha: m.alpha.unwrap_or(1.0).min(1.0),
            alpha_cutoff: m.alpha_cutoff,
            blend: m.alpha.is_some() && m.alpha_cutoff.is_none(),
            ior: m.ior,
            specular: m.specular,
            specular_color: v3(m.specular_color),
            clearcoat: m.clearcoat,
            clearcoat_roughness: m.clearcoat_roughness,
            clearcoat_normal_scale: 1.0,
            sheen_color: v3(m.sheen_color),
            sheen_roughness: m.sheen_roughness,
            transmission: m.transmission,
            thickness: m.thickness,
            attenuation_color: v3(m.attenuation_color),
            attenuation_distance: m.attenuation_distance.unwrap_or(f32::INFINITY),
        });
    }
    Ok(materials)
}

/// `ior` is 0 or at least 1 (and finite), `specular` in [0, 1], `specular_color` finite
/// and not negative.
fn specular_ext_valid(
    path: &Path,
    what: &str,
    ior: Option<f32>,
    specular: f32,
    color: &[f32; 3],
) -> Result<()> {
    non_negative(path, what, color)?;
    non_negative(path, what, &[specular])?;
    if specular > 1.0 {
        return Err(Error::file(
            path,
            format!("{what}: specular must be in [0, 1]"),
        ));
    }
    if let Some(n) = ior
        && !(n == 0.0 || (n >= 1.0 && n.is_finite()))
    {
        return Err(Error::file(
            path,
            format!("{what}: ior = {n} must be 0 or a finite number >= 1"),
        ));
    }
    Ok(())
}

/// The meshes of the `[[mesh]]` entries, the lights their glTF files bring (placed by the
/// entries' transforms) and the loaders' warnings. `materials` grows by the imported ones.
fn file_meshes(
    entries: &[FileMesh],
    path: &Path,
    base: &Path,
    materials: &mut Vec<Material>,
    textures: &mut TextureSet,
) -> Result<(Vec<Mesh>, Vec<Light>, Vec<String>)> {
    let mut warnings = Vec::new();
    let mut meshes = Vec::with_capacity(entries.len());
    // Lights that come with glTF meshes, placed by their entries.
    let mut gltf_lights = Vec::new();
    // `material = "…"` names one of the scene file's own materials, never an imported one.
    let defined = materials.len();
    let mut default_id: Option<u32> = None;
    for (i, m) in entries.iter().enumerate() {
        let sources = [
            m.obj.is_some(),
            m.gltf.is_some(),
            m.sphere.is_some(),
            m.plane.is_some(),
        ];
        if sources.iter().filter(|s| **s).count() != 1 {
            return Err(Error::file(
                path,
                format!(
                    "mesh {}: give exactly one of `obj`, `gltf`, `sphere` or `plane`",
                    i + 1
                ),
            ));
        }
        if m.gltf.is_some() && m.material.is_some() {
            return Err(Error::file(
                path,
                format!(
                    "mesh {}: `material` does not apply to `gltf` (the glTF's own materials are used)",
                    i + 1
                ),
            ));
        }
        let material = match &m.material {
            None => None,
            // A scene material, or the default one once it exists (as before imports).
            Some(n) if n == "default" && default_id.is_some() => default_id,
            Some(n) => Some(
                materials[..defined]
                    .iter()
                    .position(|x| &x.name == n)
                    .ok_or_else(|| {
                        Error::file(
                            path,
                            format!("mesh {}: material '{n}' is not defined", i + 1),
                        )
                    })? as u32,
            ),
        };
        let transform = entry_transform(m, path, i)?;
        if let Some(g) = &m.gltf {
            let p = crate::assets::normalize(&base.join(g));
            let imp = super::gltf::import(&p, textures, materials.len() as u32)?;
            materials.extend(imp.materials);
            warnings.extend(imp.warnings);
            let mirrored = transform.determinant() < 0.0;
            for mut mesh in imp.meshes {
                mesh.transform = transform * mesh.transform;
                mesh.cast_shadows = super::CastShadows(m.cast_shadows);
                if mirrored {
                    mesh.flip_handedness();
                }
                meshes.push(mesh);
            }
            gltf_lights.extend(imp.lights.into_iter().map(|l| place_light(l, &transform)));
            continue;
        }
        if let (Some(o), None) = (&m.obj, material) {
            // No material given: the OBJ's MTL materials, when it has any.
            let p: PathBuf = crate::assets::normalize(&base.join(o));
            let imp = obj::load_with_materials(&p, textures)?;
            warnings.extend(imp.warnings);
            let offset = materials.len() as u32;
            let has_mtl = !imp.materials.is_empty();
            materials.extend(imp.materials);
            for (mut mesh, id) in imp.meshes {
                mesh.material = match id {
                    Some(id) if has_mtl => offset + id as u32,
                    _ => default_material(materials, defined, &mut default_id),
                };
                mesh.transform = transform;
                mesh.cast_shadows = super::CastShadows(m.cast_shadows);
                meshes.push(mesh);
            }
            continue;
        }
        let material = match material {
            Some(id) => id,
            None => default_material(materials, defined, &mut default_id),
        };
        let mut mesh = entry_mesh(m, path, base, i, &mut warnings)?;
        mesh.transform = transform;
        mesh.material = material;
        mesh.cast_shadows = super::CastShadows(m.cast_shadows);
        meshes.push(mesh);
    }
    Ok((meshes, gltf_lights, warnings))
}

/// The mesh of one entry that is an OBJ with a given material, a sphere or a plane.
fn entry_mesh(
    m: &FileMesh,
    path: &Path,
    base: &Path,
    i: usize,
    warnings: &mut Vec<String>,
) -> Result<Mesh> {
    Ok(if let Some(o) = &m.obj {
        let p: PathBuf = crate::assets::normalize(&base.join(o));
        let (mesh, w) = obj::load(&p)?;
        warnings.extend(w);
        mesh
    } else if let Some(s) = &m.sphere {
        if !(s.radius.is_finite() && s.radius > 0.0) {
            return Err(Error::file(
                path,
                format!("mesh {}: sphere radius must be > 0", i + 1),
            ));
        }
        if !(3..=4096).contains(&s.segments) || !(2..=4096).contains(&s.rings) {
            return Err(Error::file(
                path,
                format!(
                    "mesh {}: sphere needs 3..=4096 segments and 2..=4096 rings",
                    i + 1
                ),
            ));
        }
        primitives::uv_sphere(s.radius, s.segments, s.rings)
    } else {
        let pl = m.plane.as_ref().expect("one source is given");
        if pl.size.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(Error::file(
                path,
                format!("mesh {}: plane size must be > 0", i + 1),
            ));
        }
        finite(
            path,
            &format!("mesh {}: plane uv_scale", i + 1),
            &pl.uv_scale,
        )?;
        let mut m = primitives::plane(pl.size[0], pl.size[1]);
        for uv in &mut m.uvs {
            *uv *= glam::Vec2::from_array(pl.uv_scale);
        }
        m
    })
}

fn file_light(l: &FileLight, path: &Path, i: usize) -> Result<Light> {
    let what = format!("light {} ({})", i + 1, l.kind);
    non_negative(path, &what, &l.color)?;
    non_negative(path, &what, &[l.intensity, l.range])?;
    let need = |v: Option<[f32; 3]>, key: &str| -> Result<Vec3> {
        let v = v.ok_or_else(|| Error::file(path, format!("{what} needs `{key}`")))?;
        finite(path, &what, &v)?;
        Ok(v3(v))
    };
    let dir = |v: Option<[f32; 3]>| -> Result<Vec3> {
        let d = need(v, "direction")?;
        if d.length() == 0.0 {
            return Err(Error::file(path, format!("{what}: direction is zero")));
        }
        Ok(d.normalize())
    };
    let deny = |v: bool, key: &str| -> Result<()> {
        if v {
            Err(Error::file(
                path,
                format!("{what}: `{key}` does not apply to this type"),
            ))
        } else {
            Ok(())
        }
    };
    non_negative(
        path,
        &what,
        &[l.radius.unwrap_or(0.0), l.angular_diameter.unwrap_or(0.0)],
    )?;
    let directional = l.kind == "directional";
    deny(directional && l.radius.is_some(), "radius")?;
    deny(
        !directional && l.angular_diameter.is_some(),
        "angular_diameter",
    )?;
    if l.angular_diameter.unwrap_or(0.0) > 90.0 {
        return Err(Error::file(
            path,
            format!("{what}: angular_diameter must be at most 90 degrees"),
        ));
    }
    let size = if directional {
        l.angular_diameter.unwrap_or(0.0).to_radians()
    } else {
        l.radius.unwrap_or(0.0)
    };
    let kind = match l.kind.as_str() {
        "directional" => {
            deny(l.position.is_some(), "position")?;
            deny(l.range != 0.0, "range")?;
            deny(
                l.inner_angle.is_some() || l.outer_angle.is_some(),
                "inner_angle/outer_angle",
            )?;
            LightKind::Directional {
                direction: dir(l.direction)?,
            }
        }
        "point" => {
            deny(l.direction.is_some(), "direction")?;
            deny(
                l.inner_angle.is_some() || l.outer_angle.is_some(),
                "inner_angle/outer_angle",
            )?;
            LightKind::Point {
                position: need(l.position, "position")?,
                range: l.range,
            }
        }
        "spot" => {
            let outer = l.outer_angle.unwrap_or(45.0);
            let inner = l.inner_angle.unwrap_or(0.0);
            finite(path, &what, &[inner, outer])?;
            if !(0.0..=90.0).contains(&outer) || !(0.0..=outer).contains(&inner) {
                return Err(Error::file(
                    path,
                    format!("{what}: need 0 <= inner_angle <= outer_angle <= 90"),
                ));
            }
            LightKind::Spot {
                position: need(l.position, "position")?,
                direction: dir(l.direction)?,
                range: l.range,
                cos_inner: inner.to_radians().cos(),
                cos_outer: outer.to_radians().cos(),
            }
        }
        other => {
            return Err(Error::file(
                path,
                format!(
                    "light {}: unknown type '{other}' (one of: directional, point, spot)",
                    i + 1
                ),
            ));
        }
    };
    Ok(Light {
        kind,
        radiance: v3(l.color) * l.intensity,
        cast_shadows: l.cast_shadows,
        size,
    })
}

/// Refuse more lights than the renderers index (u16).
fn lights_from_gltf_limit(path: &Path, n: usize) -> Result<()> {
    if n > u16::MAX as usize {
        return Err(Error::file(
            path,
            format!("{n} lights: at most {} are supported", u16::MAX),
        ));
    }
    Ok(())
}

/// A `[[mesh]]` entry's object → world matrix: scale, then rotate (X, Y, Z), then translate.
fn entry_transform(m: &FileMesh, path: &Path, i: usize) -> Result<Mat4> {
    finite(
        path,
        &format!("mesh {} translate/rotate", i + 1),
        &[m.translate, m.rotate].concat(),
    )?;
    let scale = match m.scale {
        None => Vec3::ONE,
        Some(Scale::Uniform(s)) => Vec3::splat(s),
        Some(Scale::PerAxis(s)) => v3(s),
    };
    if !scale.is_finite() || scale.cmpeq(Vec3::ZERO).any() {
        return Err(Error::file(
            path,
            format!("mesh {}: scale must be finite and non-zero", i + 1),
        ));
    }
    let r = Vec3::from_array(m.rotate) * (std::f32::consts::PI / 180.0);
    Ok(Mat4::from_scale_rotation_translation(
        scale,
        Quat::from_euler(EulerRot::ZYX, r.z, r.y, r.x),
        v3(m.translate),
    ))
}

/// A light imported with a glTF mesh, moved by the mesh entry's transform.
fn place_light(mut l: Light, t: &Mat4) -> Light {
    let dir = |d: Vec3| t.transform_vector3(d).try_normalize().unwrap_or(d);
    l.kind = match l.kind {
        LightKind::Directional { direction } => LightKind::Directional {
            direction: dir(direction),
        },
        LightKind::Point { position, range } => LightKind::Point {
            position: t.transform_point3(position),
            range,
        },
        LightKind::Spot {
            position,
            direction,
            range,
            cos_inner,
            cos_outer,
        } => LightKind::Spot {
            position: t.transform_point3(position),
            direction: dir(direction),
            range,
            cos_inner,
            cos_outer,
        },
    };
    l
}

/// The material of meshes that name none: the scene's own "default", else
/// [`Material::default`] added once.
fn default_material(materials: &mut Vec<Material>, defined: usize, id: &mut Option<u32>) -> u32 {
    *id.get_or_insert_with(|| {
        match materials[..defined]
            .iter()
            .position(|x| x.name == "default")
        {
            Some(i) => i as u32,
            None => {
                materials.push(Material::default());
                materials.len() as u32 - 1
            }
        }
    })
}
