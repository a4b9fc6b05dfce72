//! The scene model every renderer takes: camera, image settings, environment, materials,
//! meshes (object space plus a transform) and punctual lights.
//!
//! Takes: a TOML scene file, a glTF (`.gltf`/`.glb`) or OBJ file, or a built-in name
//! ([`load`]). Produces: a validated [`Scene`]
//! in which every vertex is finite, every material reference resolved and every number in
//! range, so the stages after it need no checks of their own.
//!
//! Conventions: right-handed world, +Y up; the camera looks along −Z in view space; the
//! vertical field of view is in degrees; radiance is linear RGB, unbounded f32.

pub mod basis;
pub mod builtin;
pub mod file;
pub mod fit;
pub mod gltf;
pub mod gltf_draco;
pub mod gltf_image;
pub mod gltf_meshopt;
pub mod obj;
pub mod primitives;
pub mod procedural;
pub mod tangents;

use crate::error::{Error, Result};
use glam::{Mat3, Mat4, Vec2, Vec3, Vec4};
use std::path::{Path, PathBuf};

/// Largest width or height accepted.
pub const MAX_DIM: u32 = 16384;
/// Largest pixel count accepted (8192², 256 MiB of f32 RGBA): refused before allocating.
pub const MAX_PIXELS: u64 = 8192 * 8192;

#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view, degrees, in (0, 180).
    pub fov_y: f32,
    /// Distance of the near clipping plane.
    pub near: f32,
}

impl Camera {
    /// Check the camera can form a view: eye ≠ target, up not parallel to the view
    /// direction, fov in (0°, 180°), near > 0.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let all = [self.eye, self.target, self.up];
        if all.iter().any(|v| !v.is_finite()) || !self.fov_y.is_finite() || !self.near.is_finite() {
            return Err("camera values must be finite".into());
        }
        let dir = self.target - self.eye;
        if dir.length() < 1e-12 * self.eye.length().max(1.0) {
            return Err("camera eye and target are the same point".into());
        }
        if self.up.length() == 0.0 {
            return Err("camera up vector is zero".into());
        }
        if dir.normalize().cross(self.up.normalize()).length() < 1e-6 {
            return Err("camera up vector is parallel to the view direction".into());
        }
        if !(self.fov_y > 0.0 && self.fov_y < 180.0) {
            return Err(format!(
                "camera fov_y = {} must be in (0, 180) degrees",
                self.fov_y
            ));
        }
        if self.near <= 0.0 {
            return Err(format!("camera near = {} must be > 0", self.near));
        }
        Ok(())
    }

    /// World → view (right-handed, looking along −Z).
    pub fn view(&self) -> Mat4 {
        let (r, u, b) = self.basis();
        let e = self.eye;
        Mat4::from_cols(
            Vec4::new(r.x, u.x, b.x, 0.0),
            Vec4::new(r.y, u.y, b.y, 0.0),
            Vec4::new(r.z, u.z, b.z, 0.0),
            Vec4::new(-r.dot(e), -u.dot(e), -b.dot(e), 1.0),
        )
    }

    /// View → clip: reversed-Z with an infinite far plane (depth = near / distance, in (0, 1]),
    /// which keeps f32 depth precise far away and needs no far clipping.
    /// clip = (f/aspect·x, f·y, near, −z) for view-space (x, y, z), f = 1/tan(fov_y/2).
    pub fn projection(&self, aspect: f32) -> Mat4 {
        let f = 1.0 / (self.fov_y.to_radians() * 0.5).tan();
        Mat4::from_cols(
            Vec4::new(f / aspect, 0.0, 0.0, 0.0),
            Vec4::new(0.0, f, 0.0, 0.0),
            Vec4::new(0.0, 0.0, 0.0, -1.0),
            Vec4::new(0.0, 0.0, self.near, 0.0),
        )
    }

    /// Camera basis: (right, up, back) as world vectors.
    pub fn basis(&self) -> (Vec3, Vec3, Vec3) {
        let back = (self.eye - self.target).normalize();
        let right = self.up.cross(back).normalize();
        (right, back.cross(right), back)
    }

    /// World-space direction (normalised) through NDC point (x, y), each in [−1, 1]
    /// (y up).
    pub fn ray_dir(&self, aspect: f32, ndc_x: f32, ndc_y: f32) -> Vec3 {
        self.rays(aspect).dir(ndc_x, ndc_y)
    }

    /// [`Self::ray_dir`] with the basis and the field of view's tangent computed once (for
    /// the path tracer, which asks for millions of directions): the same arithmetic, so
    /// the same directions bit for bit.
    pub fn rays(&self, aspect: f32) -> CameraRays {
        let (r, u, b) = self.basis();
        let t = (self.fov_y.to_radians() * 0.5).tan();
        CameraRays { r, u, b, t, aspect }
    }
}

/// A camera's ray directions through NDC points ([`Camera::rays`]).
#[derive(Clone, Copy, Debug)]
pub struct CameraRays {
    r: Vec3,
    u: Vec3,
    b: Vec3,
    t: f32,
    aspect: f32,
}

impl CameraRays {
    /// World-space direction (normalised) through NDC point (x, y), as [`Camera::ray_dir`].
    #[inline]
    pub fn dir(&self, ndc_x: f32, ndc_y: f32) -> Vec3 {
        let t = self.t;
        (self.r * (ndc_x * t * self.aspect) + self.u * (ndc_y * t) - self.b).normalize()
    }
}

/// The tone-mapping operator applied by `resolve`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tonemap {
    /// Clamp to [0, 1].
    None,
    /// Narkowicz's fit of the ACES filmic curve.
    Aces,
    /// Reinhard, x / (1 + x) per channel.
    Reinhard,
}

impl Tonemap {
    pub const NAMES: &'static str = "none, aces, reinhard";
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "none" => Some(Self::None),
            "aces" => Some(Self::Aces),
            "reinhard" => Some(Self::Reinhard),
            _ => None,
        }
    }
}

/// The microfacet shadowing-masking (geometry) term of the specular BRDF, one choice per
/// scene for every renderer (TOML `[render] geometry`, `--geometry`). It lives here, with the
/// scene, because it is part of *what* is rendered: the rasterizer's lights and image light,
/// the path tracer and the WGSL shader all read it from the [`Scene`], and the image
/// light's DFG table is built for it ([`crate::env::IblSettings::geometry`]). The formulas
/// are in `brdf` (which re-exports this type).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Geometry {
    /// Smith with Schlick's G1 = n·x / ((n·x)(1 − k) + k), k = (r+1)²/8 for punctual lights
    /// and α/2 for image light: the seed's model, the default.
    #[default]
    SchlickGgx,
    /// Exact separable Smith-GGX, G = G1(l)·G1(v) (pbrt, Mitsuba).
    Smith,
    /// Height-correlated Smith-GGX, G = 1 / (1 + Λ(l) + Λ(v)) (the glTF specification's
    /// BRDF, Filament, the Khronos sample viewer).
    SmithCorrelated,
}

impl Geometry {
    pub const ALL: [Geometry; 3] = [Self::SchlickGgx, Self::Smith, Self::SmithCorrelated];
    pub const NAMES: &'static str = "schlick-ggx, smith, smith-correlated";
    /// The name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::SchlickGgx => "schlick-ggx",
            Self::Smith => "smith",
            Self::SmithCorrelated => "smith-correlated",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|g| g.name() == s)
    }
}

/// `--geometry schlick-ggx|smith|smith-correlated`. Written out rather than derived: the
/// derive would show the variants' doc comments in `--help`.
impl clap::ValueEnum for Geometry {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

/// Where the split sum reads its prefiltered radiance (TOML `[render] ibl_direction`, CLI
/// `--ibl-direction`): the mirror direction r = reflect(−v, n), or r pulled towards n as the
/// lobe widens (the "dominant direction"). Only the rasterizer and the WGSL renderer use it
/// (`shade::ibl`, pbr.wgsl); the path tracer integrates the lobe and has no such choice.
/// Measured in docs/performance.md ("Split-sum lookup direction").
/// A quality preset: `draft`, `default`, `high`, `reference` (mapped to the image-light
/// and anti-aliasing knobs by `shade::ibl_fis::Preset::of`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Quality {
    Draft,
    #[default]
    Default,
    High,
    Reference,
}

impl Quality {
    pub const ALL: [Self; 4] = [Self::Draft, Self::Default, Self::High, Self::Reference];
    pub const NAMES: &'static str = "draft, default, high, reference";

    pub fn name(self) -> &'static str {
        match self {
            Self::Draft => "draft",
            Self::Default => "default",
            Self::High => "high",
            Self::Reference => "reference",
        }
    }

    /// By name; an unknown one is an error naming it.
    pub fn parse(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|q| q.name() == s)
            .ok_or_else(|| format!("unknown quality '{s}' (one of: {})", Self::NAMES))
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum IblDirection {
    /// r = 2(n·v)n − v.
    Reflect,
    /// `shade::ibl::dominant_dir`: normalize(mix(n, r, s(√s + α))), s = 1 − α.
    #[default]
    Dominant,
    /// `shade::ibl::centroid_dir`: the dominant direction's factor scaled down at grazing
    /// view, fitted to the mean direction of the f·cos lobe over (n·v, α).
    Centroid,
}

impl IblDirection {
    pub const ALL: [IblDirection; 3] = [Self::Reflect, Self::Dominant, Self::Centroid];
    pub const NAMES: &'static str = "reflect, dominant, centroid";
    /// The name in scene files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Reflect => "reflect",
            Self::Dominant => "dominant",
            Self::Centroid => "centroid",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|d| d.name() == s)
    }
}

/// `--ibl-direction reflect|dominant|centroid` (written out, as for [`Geometry`]).
impl clap::ValueEnum for IblDirection {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }
    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct ImageSettings {
    pub width: u32,
    pub height: u32,
    /// Exposure in EV: radiance is scaled by 2^exposure before tone mapping.
    pub exposure: f32,
    pub tonemap: Tonemap,
    /// Multisampling (`[image] msaa`): 1 (off), 4 or 8 samples per pixel; `--msaa` wins.
    pub msaa: u32,
}

impl ImageSettings {
    /// Refuse sizes that are zero or too large to allocate sensibly.
    pub fn validate(&self) -> std::result::Result<(), String> {
        validate_size(self.width, self.height)?;
        if !self.exposure.is_finite() {
            return Err("image exposure must be finite".into());
        }
        if !matches!(self.msaa, 1 | 4 | 8) {
            return Err(format!("image msaa = {} must be 1, 4 or 8", self.msaa));
        }
        Ok(())
    }
    pub fn aspect(&self) -> f32 {
        self.width as f32 / self.height as f32
    }
}

impl Default for ImageSettings {
    /// The TOML format's defaults: 640×360, exposure 0, ACES.
    fn default() -> Self {
        Self {
            width: 640,
            height: 360,
            exposure: 0.0,
            tonemap: Tonemap::Aces,
            msaa: 1,
        }
    }
}

/// Refuse a zero or absurd resolution before anything is allocated.
pub fn validate_size(w: u32, h: u32) -> std::result::Result<(), String> {
    if w == 0 || h == 0 {
        return Err(format!(
            "image size {w}x{h}: width and height must be at least 1"
        ));
    }
    if w > MAX_DIM || h > MAX_DIM || (w as u64) * (h as u64) > MAX_PIXELS {
        return Err(format!(
            "image size {w}x{h} is too large (at most {MAX_DIM} per side and {MAX_PIXELS} pixels)"
        ));
    }
    Ok(())
}

/// Where the surroundings' light comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvSource {
    /// Uniform radiance in every direction.
    Color(Vec3),
    /// An equirectangular HDR map (EXR or Radiance .hdr).
    Map(PathBuf),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    pub source: EnvSource,
    /// Multiplies the radiance.
    pub intensity: f32,
    /// Rotation of the map about +Y, degrees.
    pub rotation_y: f32,
    /// Draw the environment behind the geometry (otherwise black).
    pub background: bool,
    /// Light the scene with the environment (image-based lighting).
    pub lighting: bool,
}

impl Environment {
    /// True when the environment contributes no light and no background.
    pub fn is_black(&self) -> bool {
        self.intensity == 0.0 || matches!(self.source, EnvSource::Color(c) if c == Vec3::ZERO)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub base_color: Vec3,
    pub metallic: f32,
    pub roughness: f32,
    pub reflectance: f32,
    pub emissive: Vec3,
    /// Texture slots (indices into [`Scene::textures`]); `None` samples as 1 (the factors
    /// above alone).
    pub textures: MaterialTextures,
    /// Normal-map strength: the map's x and y are scaled by it (glTF `normalTexture.scale`).
    pub normal_scale: f32,
    /// Occlusion strength: ao = 1 + strength · (texel − 1) (glTF `occlusionTexture.strength`).
    pub occlusion_strength: f32,
    /// Both faces are drawn; back faces are shaded with the normal (and tangent frame)
    /// reversed, as glTF's `doubleSided`.
    pub double_sided: bool,
    /// Per texture slot (base colour, metallic-roughness, normal, occlusion, emissive — the
    /// order of [`MaterialTextures`]' fields): the affine map applied to the mesh's uvs
    /// before that slot is sampled (glTF `KHR_texture_transform`; identity by default).
    /// The extension slots follow ([`slot`]).
    pub uv_transforms: [glam::Affine2; slot::COUNT],
    /// Per texture slot (same order): the texture coordinate set it reads, 0 ([`Mesh::uvs`])
    /// or 1 ([`Mesh::uvs1`]) — glTF's `texCoord`.
    pub tex_coords: [u8; slot::COUNT],
    /// Alpha factor (glTF `baseColorFactor.a`); times the base colour map's alpha.
    pub alpha: f32,
    /// Alpha masking (glTF `alphaMode: MASK`): a pixel is covered only where the alpha is
    /// at least this. `None`: opaque (alpha is not read).
    pub alpha_cutoff: Option<f32>,
    /// Index of refraction of the dielectric (glTF `KHR_materials_ior`, TOML `ior`): its F0
    /// is ((ior − 1)/(ior + 1))² instead of 0.16 · `reflectance`²; 0 means Fresnel = 1
    /// (glTF's specular-glossiness compatibility). `None`: `reflectance` decides.
    pub ior: Option<f32>,
    /// Dielectric specular weight (glTF `KHR_materials_specular` specularFactor, TOML
    /// `specular`, in [0, 1]): scales the dielectric's Fresnel, the energy it gives up goes
    /// to Lambert. 1 by default.
    pub specular: f32,
    /// Dielectric F0 colour (specularColorFactor, TOML `specular_color`, ≥ 0): F0 =
    /// min(F0_ior · colour, 1) · `specular`. 1 by default.
    pub specular_color: Vec3,
    /// Clear-coat layer weight (glTF `KHR_materials_clearcoat` clearcoatFactor, TOML
    /// `clearcoat`, in [0, 1]; 0: no layer) and its perceptual roughness
    /// (clearcoatRoughnessFactor, TOML `clearcoat_roughness`). See `brdf::coat_fresnel`.
    pub clearcoat: f32,
    pub clearcoat_roughness: f32,
    /// Strength of the coat's own normal map (`clearcoatNormalTexture.scale`, as
    /// `normal_scale`).
    pub clearcoat_normal_scale: f32,
    /// Sheen layer (glTF `KHR_materials_sheen` sheenColorFactor, TOML `sheen_color`, RGB in
    /// [0, 1]; zero: none) and its perceptual roughness (sheenRoughnessFactor, TOML
    /// `sheen_roughness`). See `brdf::sheen`.
    pub sheen_color: Vec3,
    pub sheen_roughness: f32,
    /// Alpha blending (glTF `alphaMode: BLEND`): drawn over what is behind it with its alpha
    /// (premultiplied "over", back to front); ignored when `alpha_cutoff` is set.
    pub blend: bool,
    /// Thin-walled transmission weight (glTF `KHR_materials_transmission`
    /// transmissionFactor, TOML `transmission`, in [0, 1]; 0: none): the share of the
    /// dielectric's non-reflected light that passes straight through the surface, tinted by
    /// the base colour, instead of being scattered by the Lambert lobe. See
    /// `brdf::transmission`.
    pub transmission: f32,
    /// Volume below a transmissive surface (glTF `KHR_materials_volume`): thicknessFactor
    /// (TOML `thickness`, ≥ 0; 0: thin-walled, no attenuation), attenuationColor (TOML
    /// `attenuation_color`, in [0, 1]) and attenuationDistance (TOML
    /// `attenuation_distance`, > 0; infinite: no attenuation). Light crossing the surface
    /// is attenuated by colour^(thickness / distance) (Beer-Lambert through `thickness`).
    pub thickness: f32,
    pub attenuation_color: Vec3,
    pub attenuation_distance: f32,
}

impl Material {
    /// Drawn in the blend pass: `blend` set and no alpha mask, or transmissive
    /// ([`Material::transmission`] > 0) and no alpha mask (what is behind shows through).
    pub fn is_blended(&self) -> bool {
        (self.blend || self.transmission > 0.0) && self.alpha_cutoff.is_none()
    }
}

/// Index of each texture slot in [`Material::uv_transforms`].
pub mod slot {
    pub const BASE_COLOR: usize = 0;
    pub const METALLIC_ROUGHNESS: usize = 1;
    pub const NORMAL: usize = 2;
    pub const OCCLUSION: usize = 3;
    pub const EMISSIVE: usize = 4;
    /// The material extensions' textures (glTF `KHR_materials_*`): clearcoatTexture (R),
    /// clearcoatRoughnessTexture (G), clearcoatNormalTexture, sheenColorTexture (RGB,
    /// sRGB), specularTexture (its A, stored as grey), specularColorTexture (RGB, sRGB),
    /// transmissionTexture (R), thicknessTexture (G), sheenRoughnessTexture (its A, stored
    /// as grey).
    pub const CLEARCOAT: usize = 5;
    pub const CLEARCOAT_ROUGHNESS: usize = 6;
    pub const CLEARCOAT_NORMAL: usize = 7;
    pub const SHEEN_COLOR: usize = 8;
    pub const SPECULAR: usize = 9;
    pub const SPECULAR_COLOR: usize = 10;
    pub const TRANSMISSION: usize = 11;
    pub const THICKNESS: usize = 12;
    pub const SHEEN_ROUGHNESS: usize = 13;
    /// Number of slots.
    pub const COUNT: usize = 14;
}

/// A material's texture slots, each an index into [`Scene::textures`] (texture coordinate
/// set 0). glTF's channel use: base colour RGB (sRGB), metallic in B and roughness in G
/// (linear), tangent-space normal RGB (linear), occlusion R (linear), emissive RGB (sRGB);
/// the extension slots as [`slot`] says (each multiplies its factor; the coat's normal map
/// replaces the coat's interpolated normal).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MaterialTextures {
    pub base_color: Option<u32>,
    pub metallic_roughness: Option<u32>,
    pub normal: Option<u32>,
    pub occlusion: Option<u32>,
    pub emissive: Option<u32>,
    pub clearcoat: Option<u32>,
    pub clearcoat_roughness: Option<u32>,
    pub clearcoat_normal: Option<u32>,
    pub sheen_color: Option<u32>,
    pub specular: Option<u32>,
    pub specular_color: Option<u32>,
    pub transmission: Option<u32>,
    pub thickness: Option<u32>,
    pub sheen_roughness: Option<u32>,
}

impl MaterialTextures {
    pub fn any(&self) -> bool {
        *self != Self::default()
    }

    /// Every slot in [`slot`] order.
    pub fn slots(&self) -> [Option<u32>; slot::COUNT] {
        [
            self.base_color,
            self.metallic_roughness,
            self.normal,
            self.occlusion,
            self.emissive,
            self.clearcoat,
            self.clearcoat_roughness,
            self.clearcoat_normal,
            self.sheen_color,
            self.specular,
            self.specular_color,
            self.transmission,
            self.thickness,
            self.sheen_roughness,
        ]
    }

    /// Some extension slot (past [`slot::EMISSIVE`]) is textured.
    pub fn any_extension(&self) -> bool {
        self.slots()[slot::CLEARCOAT..].iter().any(Option::is_some)
    }
}

impl Default for Material {
    fn default() -> Self {
        Self {
            name: "default".into(),
            base_color: Vec3::splat(0.8),
            metallic: 0.0,
            roughness: 0.5,
            reflectance: 0.5,
            emissive: Vec3::ZERO,
            textures: MaterialTextures::default(),
            normal_scale: 1.0,
            occlusion_strength: 1.0,
            double_sided: false,
            uv_transforms: [glam::Affine2::IDENTITY; slot::COUNT],
            tex_coords: [0; slot::COUNT],
            alpha: 1.0,
            alpha_cutoff: None,
            blend: false,
            ior: None,
            specular: 1.0,
            specular_color: Vec3::ONE,
            clearcoat: 0.0,
            clearcoat_roughness: 0.0,
            clearcoat_normal_scale: 1.0,
            sheen_color: Vec3::ZERO,
            sheen_roughness: 0.0,
            transmission: 0.0,
            thickness: 0.0,
            attenuation_color: Vec3::ONE,
            attenuation_distance: f32::INFINITY,
        }
    }
}

/// Marks a pixel no triangle covers, in every renderer's id buffer (triangle ids are global:
/// mesh-major indices into the scene's triangles).
pub const NO_TRIANGLE: u32 = u32::MAX;

/// An indexed triangle mesh in object space.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub name: String,
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub indices: Vec<[u32; 3]>,
    /// Texture coordinates (set 0), one per vertex, or empty.
    pub uvs: Vec<Vec2>,
    /// Texture coordinates of set 1 (glTF `TEXCOORD_1`), one per vertex, or empty: read by
    /// the slots whose [`Material::tex_coords`] is 1 (zero where empty).
    pub uvs1: Vec<Vec2>,
    /// Vertex colours (glTF `COLOR_0`, linear RGB; multiply the base colour), one per
    /// vertex, or empty.
    pub colors: Vec<Vec3>,
    /// Object-space tangents (xyz, unit) with the bitangent sign in w
    /// (bitangent = w · normal × tangent, glTF's convention), one per vertex, or empty.
    pub tangents: Vec<Vec4>,
    pub material: u32,
    /// Object → world.
    pub transform: Mat4,
    /// The mesh occludes lights in the shadow pass (TOML `cast_shadows`, default on).
    pub cast_shadows: CastShadows,
}

/// Whether a mesh casts shadows; a newtype so that `Mesh::default()` casts (the default).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CastShadows(pub bool);

impl Default for CastShadows {
    fn default() -> Self {
        CastShadows(true)
    }
}

impl Mesh {
    /// Undo a mirroring transform's effect (call when `det(transform) < 0`): swap two
    /// corners of every triangle so front faces stay counter-clockwise after the mirror, and
    /// negate the tangents' bitangent sign so `w · N × T` of the world vectors is still the
    /// mirrored bitangent. Calling it twice restores the mesh.
    pub fn flip_handedness(&mut self) {
        for t in &mut self.indices {
            t.swap(1, 2);
        }
        for t in &mut self.tangents {
            t.w = -t.w;
        }
    }

    /// Normal matrix (inverse transpose of the upper 3×3).
    pub fn normal_matrix(&self) -> Mat3 {
        Mat3::from_mat4(self.transform).inverse().transpose()
    }

    /// Object-space bounding box (min, max).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.positions
            .iter()
            .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            })
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightKind {
    /// Light arriving from one direction; `intensity` is illuminance.
    Directional { direction: Vec3 },
    /// Inverse-square point light; `intensity` is radiant intensity. `range` > 0 fades it
    /// smoothly to zero at that distance.
    Point { position: Vec3, range: f32 },
    /// A point light restricted to a cone with a smooth edge between the inner and outer
    /// half-angles (cosines stored).
    Spot {
        position: Vec3,
        direction: Vec3,
        range: f32,
        cos_inner: f32,
        cos_outer: f32,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    /// Colour times intensity.
    pub radiance: Vec3,
    /// The light is occluded by shadow-casting meshes (TOML `cast_shadows`, default on; only
    /// when the scene's [`Scene::shadows`] is on).
    pub cast_shadows: bool,
    /// The emitter's size for soft shadows: the radius of a point or spot light (world
    /// units), the angular diameter of a directional light (radians). 0: a hard shadow.
    pub size: f32,
}

impl Light {
    /// A light that casts hard shadows (size 0).
    pub fn new(kind: LightKind, radiance: Vec3) -> Light {
        Light {
            kind,
            radiance,
            cast_shadows: true,
            size: 0.0,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Scene {
    /// Name for reports (file stem or built-in name).
    pub name: String,
    /// Directory that relative paths were resolved against.
    pub base_dir: PathBuf,
    pub camera: Camera,
    pub image: ImageSettings,
    pub environment: Environment,
    pub materials: Vec<Material>,
    pub meshes: Vec<Mesh>,
    pub lights: Vec<Light>,
    /// The specular geometry term every renderer uses (TOML `[render] geometry`).
    pub geometry: Geometry,
    /// The split sum's prefiltered-radiance lookup direction (TOML `[render] ibl_direction`).
    pub ibl_direction: IblDirection,
    /// Shadow maps for the lights that cast shadows (TOML `[render] shadows`, CLI
    /// `--shadows`). On by default: the rasterizer and the WGSL renderer draw the same maps
    /// (see docs/shadows.md); the pass is skipped when no light or no mesh casts.
    pub shadows: bool,
    /// Image-light occlusion (TOML `[render] occlusion`, CLI `--occlusion`; default off):
    /// the environment's dominant bright region is shadow-mapped and its blocked part
    /// removed from the image light (`shade::occlusion`, docs/shadows.md). Needs `shadows`.
    pub occlusion: bool,
    /// The quality preset (TOML `[render] quality`, CLI `--quality`); what it sets is
    /// `shade::ibl_fis::Preset` (docs/accuracy-fis.md).
    pub quality: Quality,
    /// What is drawn where no geometry is (TOML `[render] background`, CLI `--background`):
    /// the environment (default), transparent or a plain colour.
    pub background: crate::output::Background,
    /// The materials' textures (shared: cloning a scene does not copy texels).
    pub textures: std::sync::Arc<crate::texture::TextureSet>,
    /// Problems that were repaired while loading (dropped triangles, cleaned texels).
    pub warnings: Vec<String>,
}

impl Scene {
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.indices.len()).sum()
    }

    /// True when some mesh has per-pixel material inputs — a material that reads a texture,
    /// or vertex colours (the renderers then run their textured paths; otherwise none of
    /// that code runs).
    pub fn is_textured(&self) -> bool {
        self.has_vertex_colors()
            || self.has_alpha_masks()
            || self.has_blend()
            || self.meshes.iter().any(|m| {
                self.materials
                    .get(m.material as usize)
                    .is_some_and(|mat| mat.textures.any())
            })
    }

    /// True when some mesh's material is alpha-masked.
    pub fn has_alpha_masks(&self) -> bool {
        self.meshes.iter().any(|m| {
            self.materials
                .get(m.material as usize)
                .is_some_and(|mat| mat.alpha_cutoff.is_some())
        })
    }

    /// True when some mesh's material is alpha-blended ([`Material::is_blended`]).
    pub fn has_blend(&self) -> bool {
        self.meshes.iter().any(|m| {
            self.materials
                .get(m.material as usize)
                .is_some_and(Material::is_blended)
        })
    }

    /// True when some mesh's material transmits ([`Material::transmission`] > 0).
    pub fn has_transmission(&self) -> bool {
        self.meshes.iter().any(|m| {
            self.materials
                .get(m.material as usize)
                .is_some_and(|x| x.transmission > 0.0)
        })
    }

    /// The names of the materials some mesh draws that satisfy `pred`, quoted and joined
    /// for a one-line message ("'a', 'b' and 3 more"; at most three named); `None` when
    /// there are none.
    pub fn drawn_materials_where(&self, pred: impl Fn(&Material) -> bool) -> Option<String> {
        let mut ids: Vec<u32> = self
            .meshes
            .iter()
            .map(|m| m.material)
            .filter(|&i| self.materials.get(i as usize).is_some_and(&pred))
            .collect();
        ids.sort_unstable();
        ids.dedup();
        if ids.is_empty() {
            return None;
        }
        let named: Vec<String> = ids
            .iter()
            .take(3)
            .map(|&i| format!("'{}'", self.materials[i as usize].name))
            .collect();
        let more = ids.len().saturating_sub(3);
        Some(if more > 0 {
            format!("{} and {more} more", named.join(", "))
        } else {
            named.join(", ")
        })
    }

    /// True when some mesh has vertex colours.
    pub fn has_vertex_colors(&self) -> bool {
        self.meshes.iter().any(|m| !m.colors.is_empty())
    }
}

/// Make every textured mesh complete, after a loader has built the scene: a mesh whose
/// material reads a texture but that has no texture coordinates gets (0, 0) everywhere (and
/// a warning); a normal-mapped mesh without tangents gets MikkTSpace ones
/// ([`tangents::generate`]). Where no tangent frame can be built the tangents are zero, which
/// the renderers read as "no normal map here". Every loader calls this last.
pub fn complete_textured_meshes(scene: &mut Scene) {
    for mesh in &mut scene.meshes {
        let Some(mat) = scene.materials.get(mesh.material as usize) else {
            continue;
        };
        if !mat.textures.any() {
            continue;
        }
        let nv = mesh.positions.len();
        if mesh.uvs.len() != nv {
            scene.warnings.push(format!(
                "mesh '{}' has no texture coordinates: the textures of material '{}' are read at (0, 0)",
                mesh.name, mat.name
            ));
            mesh.uvs = vec![Vec2::ZERO; nv];
        }
        let mapped = mat.textures.normal.is_some() || mat.textures.clearcoat_normal.is_some();
        if mapped && mesh.tangents.len() != mesh.positions.len() {
            if mesh.normals.len() != nv {
                mesh.normals = obj::generate_normals(&mesh.positions, &mesh.indices);
            }
            if !tangents::generate(mesh) {
                scene.warnings.push(format!(
                    "mesh '{}': no tangent frame could be built, its normal map is ignored",
                    mesh.name
                ));
                mesh.tangents = vec![Vec4::ZERO; mesh.positions.len()];
            }
        }
    }
}

/// A camera framing `meshes` (world space) for a file that has none: it looks at the centre
/// of the vertices' bounding sphere from the +Z side, a little above and to the right
/// (direction (0.3, 0.35, 1)), far enough that the sphere fits the 45° vertical field of view
/// with a 10 % margin; the near plane is at 1 % of that distance.
pub fn default_camera_for(meshes: &[Mesh]) -> Camera {
    let world = || {
        meshes.iter().flat_map(|m| {
            m.positions
                .iter()
                .map(|p| m.transform.transform_point3(*p))
                .filter(|p| p.is_finite())
        })
    };
    let (lo, hi) = world().fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p), hi.max(p))
    });
    let centre = if lo.x <= hi.x {
        (lo + hi) * 0.5
    } else {
        Vec3::ZERO
    };
    let radius = world()
        .map(|p| p.distance(centre))
        .fold(0.0f32, f32::max)
        .max(1e-3 * centre.length().max(1.0));
    let fov_y = 45.0f32;
    let distance = 1.1 * radius / (fov_y.to_radians() * 0.5).sin();
    let dir = Vec3::new(0.3, 0.35, 1.0).normalize();
    Camera {
        eye: centre + dir * distance,
        target: centre,
        up: Vec3::Y,
        fov_y,
        near: 0.01 * distance,
    }
}

/// The environment of a file that has none (glTF, OBJ loaded directly): the built-in studio
/// map at intensity 1, as background and as light.
pub fn default_environment() -> Environment {
    Environment {
        source: EnvSource::Map(crate::assets::normalize(
            &crate::assets::root().join("env").join("studio.exr"),
        )),
        intensity: 1.0,
        rotation_y: 0.0,
        background: true,
        lighting: true,
    }
}

/// A file's stem as a scene name ("scene" when it has none).
pub fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".into())
}

/// A file's stem as a mesh name (empty when it has none).
fn file_stem_or_empty(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// An OBJ file as a whole scene: its meshes (one per MTL material), the default camera
/// and environment.
fn load_obj_scene(path: &Path) -> Result<Scene> {
    let mut textures = crate::texture::TextureSet::new();
    let imp = obj::load_with_materials(path, &mut textures)?;
    let mut materials = imp.materials;
    let mut default = None;
    let meshes: Vec<Mesh> = imp
        .meshes
        .into_iter()
        .map(|(mut m, mat)| {
            m.material = match mat {
                Some(i) => i as u32,
                None => *default.get_or_insert_with(|| {
                    materials.push(Material::default());
                    materials.len() as u32 - 1
                }),
            };
            m
        })
        .collect();
    Ok(standalone_scene(
        path,
        None,
        materials,
        meshes,
        Vec::new(),
        textures,
        imp.warnings,
    ))
}

/// A model file loaded on its own as a scene: its camera or [`default_camera_for`] its
/// meshes, [`default_environment`], default image settings; textured meshes completed.
pub fn standalone_scene(
    path: &Path,
    camera: Option<Camera>,
    materials: Vec<Material>,
    meshes: Vec<Mesh>,
    lights: Vec<Light>,
    textures: crate::texture::TextureSet,
    warnings: Vec<String>,
) -> Scene {
    let mut scene = Scene {
        name: file_stem(path),
        base_dir: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        camera: camera.unwrap_or_else(|| default_camera_for(&meshes)),
        image: ImageSettings::default(),
        environment: default_environment(),
        materials,
        meshes,
        lights,
        geometry: Geometry::default(),
        ibl_direction: IblDirection::default(),
        shadows: true,
        occlusion: false,
        quality: Quality::Default,
        background: crate::output::Background::Env,
        textures: std::sync::Arc::new(textures),
        warnings,
    };
    complete_textured_meshes(&mut scene);
    scene
}

/// Load a scene: a built-in name (see [`builtin::NAMES`]), a glTF file (`.gltf`, `.glb`),
/// an OBJ file (`.obj`, with its MTL materials) or a TOML scene file (anything else).
pub fn load(name_or_path: &str) -> Result<Scene> {
    load_described(name_or_path).map(|(s, _)| s)
}

/// Which camera a scene's render uses.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CameraSource {
    /// The camera a scene file (TOML, built-in) states.
    Scene,
    /// A model file's own camera, by its glTF name (or `camera N` / node name).
    File(String),
    /// The default camera of a model file that has none.
    Default,
}

impl CameraSource {
    /// The camera, in words: `the file's camera 'Camera.001'`, `the default camera`.
    pub fn describe(&self) -> String {
        match self {
            CameraSource::Scene => "the scene's camera".into(),
            CameraSource::File(n) => format!("the file's camera '{n}'"),
            CameraSource::Default => "the default camera (the file has none)".into(),
        }
    }
}

/// [`load`], and which camera the scene got: a scene file's own, a model file's own (by
/// name) or the default one of a model file without a camera (`--fit` says which).
pub fn load_described(name_or_path: &str) -> Result<(Scene, CameraSource)> {
    if let Some(b) = builtin::find(name_or_path) {
        return file::parse_file(&b.path()).map(|s| (s, CameraSource::Scene));
    }
    let path = Path::new(name_or_path);
    if !path.exists() && path.extension().is_none() {
        return Err(Error::invalid(format!(
            "'{name_or_path}' is neither a scene file nor a built-in scene (built-ins: {})",
            builtin::NAMES.join(", ")
        )));
    }
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase());
    match ext.as_deref() {
        Some("gltf" | "glb") => self::gltf::load_described(path),
        Some("obj") => load_obj_scene(path).map(|s| (s, CameraSource::Default)),
        _ => file::parse_file(path).map(|s| (s, CameraSource::Scene)),
    }
}
