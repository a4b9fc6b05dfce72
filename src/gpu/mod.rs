//! Feature `gpu`: the same scene drawn by wgpu on a Vulkan driver (Mesa's lavapipe on these
//! machines), headless, as an independent check of the rasterizer and the shader.
//!
//! Takes: a [`Scene`] and the prepared [`Ibl`] the CPU renderer uses. Produces: a
//! [`GpuFrame`] — row-major linear radiance and triangle ids, like
//! [`crate::render::Frame::linear`] and [`crate::render::Frame::id_rows`] — plus the adapter
//! name and the time of the render (submit + wait) and of the readback (copy + map).
//!
//! What is uploaded, once, by [`GpuRenderer::new`]:
//!
//! ```text
//! geometry   de-indexed: 3 vertices per source triangle, object-space position, world
//!            normal (normal matrix applied and normalised on the CPU, as raster::transform
//!            does), flat global triangle id (mesh-major, as Frame::id) and (mesh, material);
//!            the vertex shader multiplies by the mesh's MVP = projection · view · transform,
//!            the product the rasterizer uses, so clip coordinates are computed the same way
//! camera     Camera::view() / projection(aspect): reversed-Z, infinite far; Depth32Float,
//!            cleared to 0, compare Greater; the world position is rebuilt from depth and the
//!            pixel's camera ray exactly as ShadeCtx::shade8 does
//! materials  BrdfParams (f0, f90, c_diff, clamped roughness, α) + emission, then the
//!            authored factors (base, metallic, roughness, reflectance, normal_scale,
//!            occlusion_strength) and the double-sided flag, storage buffer
//! lights     storage buffer (kind, position, normalised direction, range, cone, radiance)
//! IBL        prefiltered specular cube with its mips (level m = roughness m/(N−1), sampled
//!            trilinearly at lod = roughness·(N−1)), the equirectangular map itself (background, bilinear, as `EnvMap::radiance`), the
//!            irradiance cube or SH9 (uniform), the DFG table (Rg32Float, bilinear in the
//!            shader exactly as DfgLut::lookup8)
//! textures   every texture of `scene.textures` (the two built-in 1×1 ones too), all levels
//!            of its mip chain copied from the pool (the GPU generates none, so both renderers
//!            filter the same level data), row 0 = v 0 = the image's top row, in the cube
//!            format below; one sampler per texture from its wrap modes, trilinear
//! ```
//!
//! Textured scenes ([`Scene::is_textured`]) run a second pair of entry points,
//! `vs_textured` / `fs_textured`, whose vertices also carry the uv, the vertex colour and the world tangent
//! (model matrix × object tangent, normalised, bitangent sign in w; zeros where a mesh has
//! none), and which implement the per-point model of the CPU's textured variant: factors ×
//! texels, derived `BrdfParams` per fragment, Gram-Schmidt tangent frame, occlusion on the
//! image light only. Untextured scenes keep the original 9-word vertices and `fs_main`
//! (whose image light is now multiplied by an ao of exactly 1), so their frames are what they
//! were: the four CPU-vs-GPU comparisons measure the same to every printed digit.
//!
//! Binding: one bind group (group 1) per material with its five textures (empty slots bind
//! the built-in white or flat-normal texture) and their samplers, and one draw call per run
//! of consecutive meshes sharing a material — in mesh order, so the draw order is still the
//! triangle-id order the depth tie rule needs. Chosen over a binding array because it needs
//! no optional feature (`TEXTURE_BINDING_ARRAY` + non-uniform indexing), works on any
//! WebGPU-class adapter, keeps every `textureSample` in uniform control flow with a
//! statically known texture, and costs a handful of draw calls per scene (the scenes have
//! a few materials, not thousands). Double-sided materials get a second pipeline without
//! culling; `@builtin(front_facing)` (counter-clockwise in NDC, y up, like the CPU's
//! `is_front_facing`) negates N, T and the sign on their back faces. Level of detail comes
//! from the hardware's 2×2-quad derivatives (`textureSample`), where the CPU uses analytic
//! per-pixel derivatives: the one difference by construction (see `docs/gpu.md`).
//!
//! Cube and material texels are Rgba32Float when the adapter can filter f32
//! (`FLOAT32_FILTERABLE`; lavapipe can, so the material textures hold the pool's f32 texels
//! exactly), else Rgba16Float, which clamps radiance at 65504 (the `esplanade` sun,
//! ≈ 30 000, still fits at intensity 1) and rounds texels to 11 significant bits. The cube faces use the CPU's convention, which is
//! Vulkan's (see [`crate::env::cubemap`]); the driver filters seamlessly across faces, where
//! the CPU uses bordered faces: the two agree except within a texel of the 8 cube corners.
//!
//! The WGSL ([`SHADER`], `pbr.wgsl`) is a term-by-term port of `shade::brdf`,
//! `shade::lights` and `Ibl::shade8`; [`eval_cos_gpu`] runs its `eval_cos` in a compute pass
//! so the tests can compare it with [`brdf::eval_cos`] directly.
//!
//! Conventions that match the CPU rasterizer by construction: Vulkan's pixel centres at
//! +½ and top-left fill rule, counter-clockwise front faces in NDC (y up) with back faces
//! culled, depth ties kept by the earlier triangle (strict Greater, draw order = id order).
//! Background pixels are filled by a full-screen triangle at depth 0 drawn after the
//! geometry with compare Equal, so only uncovered pixels run the background shader.

use crate::env::ibl::{DiffuseMode, Ibl};
use crate::error::{Error, Result};
use crate::scene::{EnvSource, LightKind, Scene};
use crate::shade::brdf::{self, BrdfParams, KMode};
use crate::texture::{TextureSet, Wrap};
use glam::{Mat3, Vec3};
use std::sync::mpsc;
use std::time::Instant;
use wgpu::util::DeviceExt;

/// The WGSL source of every pass (geometry, background, BRDF kernel).
pub const SHADER: &str = include_str!("pbr.wgsl");

/// What to tell a user with no Vulkan adapter.
pub const INSTALL_HINT: &str = "install a Vulkan driver, e.g. Mesa's software lavapipe (Debian/Ubuntu: apt-get install mesa-vulkan-drivers)";

/// Marks a pixel no triangle covers (as [`crate::shade::NO_TRIANGLE`]).
pub const NO_TRIANGLE: u32 = crate::shade::NO_TRIANGLE;

/// A frame read back from the GPU.
#[derive(Clone, Debug)]
pub struct GpuFrame {
    pub width: u32,
    pub height: u32,
    /// Row-major linear radiance, y = 0 at the top.
    pub radiance: Vec<Vec3>,
    /// Row-major global triangle id per pixel, or [`NO_TRIANGLE`].
    pub ids: Vec<u32>,
    /// The adapter that drew it (name and driver).
    pub adapter: String,
    /// Submit of the render pass until the GPU finished it, milliseconds.
    pub render_ms: f64,
    /// Copy of both targets to buffers, map and unpack, milliseconds.
    pub readback_ms: f64,
}

/// A Vulkan device and what it can do.
struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: String,
    float32_filterable: bool,
    max_texture: u32,
}

fn gpu_error(what: &str, e: impl std::fmt::Display) -> Error {
    Error::invalid(format!("wgpu: {what}: {e}"))
}

impl Gpu {
    fn new() -> Result<Self> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::VULKAN;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::None,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| Error::invalid(format!("no Vulkan adapter found ({e}): {INSTALL_HINT}")))?;
        let info = adapter.get_info();
        let name = if info.driver.is_empty() {
            format!("{} ({:?})", info.name, info.device_type)
        } else {
            format!(
                "{} ({:?}, {} {})",
                info.name, info.device_type, info.driver, info.driver_info
            )
        };
        let float32_filterable = adapter
            .features()
            .contains(wgpu::Features::FLOAT32_FILTERABLE);
        let required_features = if float32_filterable {
            wgpu::Features::FLOAT32_FILTERABLE
        } else {
            wgpu::Features::empty()
        };
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("specula"),
            required_features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| gpu_error("cannot open the device", e))?;
        Ok(Self {
            device,
            queue,
            adapter: name,
            float32_filterable,
            max_texture: limits.max_texture_dimension_2d,
        })
    }

    fn shader(&self) -> wgpu::ShaderModule {
        self.device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("pbr.wgsl"),
                source: wgpu::ShaderSource::Wgsl(SHADER.into()),
            })
    }

    fn cube_format(&self) -> wgpu::TextureFormat {
        if self.float32_filterable {
            wgpu::TextureFormat::Rgba32Float
        } else {
            wgpu::TextureFormat::Rgba16Float
        }
    }

    /// A cube texture from `levels[m][face][j·n + i]` (level sizes must halve).
    /// The equirectangular map as a 2D texture (one level).
    fn equirect(&self, label: &str, map: &crate::env::EnvMap) -> wgpu::Texture {
        let mut bytes: Vec<u8> = Vec::new();
        for c in &map.texels {
            self.push_texel(&mut bytes, *c);
        }
        self.device.create_texture_with_data(
            &self.queue,
            &wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: map.width as u32,
                    height: map.height as u32,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: self.cube_format(),
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &bytes,
        )
    }

    /// One texel in the cube format (f32, or f16 clamped at 65504).
    fn push_texel(&self, bytes: &mut Vec<u8>, c: Vec3) {
        self.push_rgba(bytes, [c.x, c.y, c.z, 1.0]);
    }

    /// One RGBA texel in the filterable float format ([`Self::cube_format`]).
    fn push_rgba(&self, bytes: &mut Vec<u8>, rgba: [f32; 4]) {
        if self.float32_filterable {
            bytes.extend_from_slice(bytemuck::cast_slice(&rgba));
        } else {
            for x in rgba {
                let x = if x.is_nan() {
                    0.0
                } else {
                    x.clamp(0.0, 65504.0)
                };
                bytes.extend_from_slice(&half::f16::from_f32(x).to_bits().to_le_bytes());
            }
        }
    }

    fn cube(&self, label: &str, size: u32, levels: &[[Vec<Vec3>; 6]]) -> wgpu::Texture {
        let format = self.cube_format();
        let mut bytes: Vec<u8> = Vec::new();
        // LayerMajor: face 0 all mips, face 1 all mips, ...
        for face in 0..6 {
            for level in levels {
                for c in &level[face] {
                    self.push_texel(&mut bytes, *c);
                }
            }
        }
        self.device.create_texture_with_data(
            &self.queue,
            &wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: size,
                    height: size,
                    depth_or_array_layers: 6,
                },
                mip_level_count: levels.len() as u32,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &bytes,
        )
    }
}

impl Gpu {
    /// Texture `id` of `set` with every level of its mip chain taken from the pool (level 0
    /// first, row 0 = the image's top row = v 0), in the filterable float format.
    fn material_texture(&self, set: &TextureSet, id: usize) -> wgpu::Texture {
        let info = &set.textures[id];
        let mut bytes: Vec<u8> = Vec::new();
        for l in &info.levels {
            let start = l.offset as usize;
            let texels = &set.texels[start..start + (l.width * l.height) as usize];
            if self.float32_filterable {
                bytes.extend_from_slice(bytemuck::cast_slice(texels));
            } else {
                for t in texels {
                    self.push_rgba(&mut bytes, *t);
                }
            }
        }
        self.device.create_texture_with_data(
            &self.queue,
            &wgpu::TextureDescriptor {
                label: Some(&info.name),
                size: wgpu::Extent3d {
                    width: info.width(),
                    height: info.height(),
                    depth_or_array_layers: 1,
                },
                mip_level_count: info.levels.len() as u32,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: self.cube_format(),
                usage: wgpu::TextureUsages::TEXTURE_BINDING
                    | wgpu::TextureUsages::COPY_DST
                    | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            &bytes,
        )
    }

    /// The sampler of a material texture: its wrap modes, trilinear.
    fn material_sampler(&self, wrap: [Wrap; 2]) -> wgpu::Sampler {
        let mode = |w: Wrap| match w {
            Wrap::Repeat => wgpu::AddressMode::Repeat,
            Wrap::Clamp => wgpu::AddressMode::ClampToEdge,
            Wrap::Mirror => wgpu::AddressMode::MirrorRepeat,
        };
        self.device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("material"),
            address_mode_u: mode(wrap[0]),
            address_mode_v: mode(wrap[1]),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        })
    }
}

/// A 1×1 cube of one colour (uniform environments and unused bindings).
fn constant_cube(c: Vec3) -> Vec<[Vec<Vec3>; 6]> {
    vec![std::array::from_fn(|_| vec![c])]
}

/// The levels `range` of a [`crate::env::cubemap::CubeMips`] as interior texels, checking
/// that the sizes halve (a GPU mip chain).
fn cube_levels(
    what: &str,
    cube: &crate::env::cubemap::CubeMips<crate::env::ibl::CubeTexel>,
    count: usize,
) -> Result<(u32, Vec<[Vec<Vec3>; 6]>)> {
    let n0 = cube.levels[0].size;
    let mut out = Vec::new();
    for (m, l) in cube.levels.iter().take(count).enumerate() {
        if l.size != (n0 >> m).max(1) {
            return Err(Error::invalid(format!(
                "the gpu backend needs the {what} levels to halve in size, but level {m} is {}² (level 0 is {n0}²): use a face size of at least 4·2^(levels − 1), e.g. --ibl-face {}",
                l.size,
                4u32 << (cube.levels.len().saturating_sub(1))
            )));
        }
        let n = l.size as usize;
        out.push(std::array::from_fn(|face| {
            (0..n * n)
                .map(|k| cube.texel(m, face, k % n, k / n))
                .collect()
        }));
    }
    Ok((n0, out))
}

/// Bytes per row of a readback buffer: `bytes` rounded up to wgpu's copy alignment.
fn padded_row(bytes: u32) -> u32 {
    bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

fn v4(v: Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

/// The frame uniform (`FrameU` in pbr.wgsl), as 4-float rows.
fn frame_uniform(scene: &Scene, ibl: Option<&Ibl>, width: u32, height: u32) -> Vec<[u32; 4]> {
    let cam = &scene.camera;
    let aspect = width as f32 / height as f32;
    let (right, up, back) = cam.basis();
    let t = (cam.fov_y.to_radians() * 0.5).tan();
    let env = &scene.environment;
    let uniform_bg = match env.source {
        EnvSource::Color(c) if env.background => c * env.intensity,
        _ => Vec3::ZERO,
    };
    let lod_scale = ibl.map_or(0.0, |i| (i.settings().specular_mips - 1) as f32);
    let f = |a: [f32; 4]| a.map(f32::to_bits);
    let mut rows = vec![
        f(v4(cam.eye, cam.near)),
        f(v4(-back, 2.0 / width as f32)),
        f(v4(right * (t * aspect), height as f32)),
        f(v4(up * t, lod_scale)),
        f(v4(uniform_bg, ibl.map_or(0.0, |i| i.env_map().rotation_y))),
    ];
    let irr_cube = ibl.is_some_and(|i| {
        i.cubes().is_none()
            || (i.settings().diffuse == DiffuseMode::Cubemap
                && i.cubes().is_some_and(|c| c.irradiance.is_some()))
    });
    rows.push([
        scene.lights.len() as u32,
        (ibl.is_some() && env.background) as u32,
        (ibl.is_some() && env.lighting) as u32,
        irr_cube as u32,
    ]);
    rows.push([
        ibl.is_some_and(|i| i.settings().multiscatter) as u32,
        ibl.map_or(1, |i| i.lut().size as u32),
        0,
        0,
    ]);
    for k in 0..9 {
        let c = ibl.map_or(Vec3::ZERO, |i| i.sh().c[k]);
        rows.push(f(v4(c, 0.0)));
    }
    rows
}

/// Rows (4 words) per material in pbr.wgsl's `Material`.
const MATERIAL_ROWS: usize = 16;

/// Materials as pbr.wgsl's `Material`: the untextured path's `BrdfParams` and emission,
/// then the factors the textured path multiplies by its texels (and derives `BrdfParams`
/// from per fragment), then flags.
fn material_rows(scene: &Scene) -> Vec<[u32; 4]> {
    let f = |a: [f32; 4]| a.map(f32::to_bits);
    let mut rows = Vec::new();
    for m in &scene.materials {
        let p = m.brdf();
        rows.push(f(v4(p.f0, p.f90)));
        rows.push(f(v4(p.diffuse, p.roughness)));
        rows.push(f(v4(m.emissive, p.alpha)));
        rows.push(f(v4(m.base_color, m.metallic)));
        rows.push(f([
            m.roughness,
            m.reflectance,
            m.normal_scale,
            m.occlusion_strength,
        ]));
        rows.push([
            m.double_sided as u32,
            m.alpha_cutoff.unwrap_or(-1.0).to_bits(),
            m.alpha.to_bits(),
            0,
        ]);
        // Per texture slot, the uv transform (KHR_texture_transform): the 2×2 matrix's
        // columns, then the translation.
        for a in &m.uv_transforms {
            let (c0, c1, t) = (a.matrix2.x_axis, a.matrix2.y_axis, a.translation);
            rows.push(f([c0.x, c0.y, c1.x, c1.y]));
            rows.push(f([t.x, t.y, 0.0, 0.0]));
        }
    }
    if rows.is_empty() {
        rows.resize(MATERIAL_ROWS, [0; 4]);
    }
    rows
}

/// Lights as pbr.wgsl's `Light` (16 words each).
fn light_words(scene: &Scene) -> Vec<u32> {
    let mut out = Vec::new();
    for l in &scene.lights {
        let (kind, pos, dir, range, ci, co) = match l.kind {
            LightKind::Directional { direction } => (
                0u32,
                Vec3::ZERO,
                direction.normalize_or_zero(),
                0.0,
                0.0,
                0.0,
            ),
            LightKind::Point { position, range } => (1, position, Vec3::ZERO, range, 0.0, 0.0),
            LightKind::Spot {
                position,
                direction,
                range,
                cos_inner,
                cos_outer,
            } => (
                2,
                position,
                direction.normalize_or_zero(),
                range,
                cos_inner,
                cos_outer,
            ),
        };
        out.extend([kind, range.to_bits(), ci.to_bits(), co.to_bits()]);
        for v in [v4(pos, 1.0), v4(dir, 0.0), v4(l.radiance, 0.0)] {
            out.extend(v.map(f32::to_bits));
        }
    }
    if out.is_empty() {
        out.resize(16, 0);
    }
    out
}

/// Vertex stride in 32-bit words: position (3), normal (3), triangle (1), mesh + material (2).
const VERTEX_WORDS: usize = 9;
/// Textured scenes add uv (2), the world tangent with its sign (4) and the vertex colour (3).
const TEXTURED_VERTEX_WORDS: usize = VERTEX_WORDS + 9;

/// De-indexed vertices (see the module doc), `textured` adding uvs and world tangents
/// (zeros where a mesh has none), and each mesh's first vertex and vertex count.
fn vertex_words(scene: &Scene, textured: bool) -> (Vec<u32>, Vec<(u32, u32)>) {
    let stride = if textured {
        TEXTURED_VERTEX_WORDS
    } else {
        VERTEX_WORDS
    };
    let mut out = Vec::with_capacity(scene.triangle_count() * 3 * stride);
    let mut ranges = Vec::with_capacity(scene.meshes.len());
    let mut id = 0u32;
    for (mi, mesh) in scene.meshes.iter().enumerate() {
        let first = (out.len() / stride) as u32;
        let nm: Mat3 = mesh.normal_matrix();
        // Tangents are vectors on the surface: the model matrix, not the normal matrix;
        // normalised per vertex as raster::transform does.
        let tm = Mat3::from_mat4(mesh.transform);
        for tri in &mesh.indices {
            for &v in tri {
                let p = mesh.positions[v as usize];
                let n = (nm * mesh.normals[v as usize]).normalize_or_zero();
                out.extend([p.x, p.y, p.z, n.x, n.y, n.z].map(f32::to_bits));
                out.extend([id, mi as u32, mesh.material]);
                if textured {
                    let uv = mesh.uvs.get(v as usize).copied().unwrap_or_default();
                    let t = mesh.tangents.get(v as usize).copied().unwrap_or_default();
                    let tw = (tm * t.truncate()).normalize_or_zero();
                    out.extend([uv.x, uv.y, tw.x, tw.y, tw.z, t.w].map(f32::to_bits));
                    let c = mesh.colors.get(v as usize).copied().unwrap_or(Vec3::ONE);
                    out.extend([c.x, c.y, c.z].map(f32::to_bits));
                }
            }
            id += 1;
        }
        ranges.push((first, (out.len() / stride) as u32 - first));
    }
    (out, ranges)
}

/// A run of consecutive meshes drawn with one pipeline and one material bind group.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Draw {
    first: u32,
    count: u32,
    /// Index into [`GpuRenderer::material_groups`] (textured scenes), else 0.
    material: usize,
    /// No back-face culling (a double-sided material).
    double_sided: bool,
}

/// Draw calls for `ranges` in mesh order (so draw order stays triangle-id order, which the
/// depth test's tie rule needs): consecutive meshes that share a pipeline and (when
/// `textured`) a material are merged into one call.
fn draws(scene: &Scene, ranges: &[(u32, u32)], textured: bool) -> Vec<Draw> {
    let mut out: Vec<Draw> = Vec::new();
    for (mesh, &(first, count)) in scene.meshes.iter().zip(ranges) {
        if count == 0 {
            continue;
        }
        let m = mesh.material as usize;
        let d = Draw {
            first,
            count,
            material: if textured { m } else { 0 },
            double_sided: scene.materials.get(m).is_some_and(|m| m.double_sided),
        };
        match out.last_mut() {
            Some(last)
                if last.material == d.material
                    && last.double_sided == d.double_sided
                    && last.first + last.count == first =>
            {
                last.count += count
            }
            _ => out.push(d),
        }
    }
    out
}

/// Device, pipelines and every buffer and texture of one scene at one size: [`Self::render`]
/// draws it again without uploading anything.
pub struct GpuRenderer {
    gpu: Gpu,
    width: u32,
    height: u32,
    /// Back faces culled (single-sided materials).
    geometry: wgpu::RenderPipeline,
    /// No culling (double-sided materials); only when the scene has some.
    geometry_two_sided: Option<wgpu::RenderPipeline>,
    background: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    /// Group 1 per material (its five textures and samplers); textured scenes only.
    material_groups: Vec<wgpu::BindGroup>,
    /// Every texture of `scene.textures`, in pool order.
    textures: Vec<wgpu::Texture>,
    vertices: wgpu::Buffer,
    draws: Vec<Draw>,
    color: wgpu::Texture,
    ids: wgpu::Texture,
    depth: wgpu::TextureView,
    color_readback: wgpu::Buffer,
    id_readback: wgpu::Buffer,
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

fn storage_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    read_only: bool,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn texture_entry(
    binding: u32,
    dim: wgpu::TextureViewDimension,
    filterable: bool,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable },
            view_dimension: dim,
            multisampled: false,
        },
        count: None,
    }
}

fn sampler_entry(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

/// The material textures' slots, in pbr.wgsl's group 1 order (texture `k` at binding `k`,
/// its sampler at `k + SLOTS`).
const SLOTS: u32 = 5;

/// Group 1: one bind group per material holding its five textures (base colour,
/// metallic-roughness, normal, occlusion, emissive; an empty slot binds the built-in white,
/// or flat normal, texture) with each texture's own sampler.
fn material_groups(
    gpu: &Gpu,
    scene: &Scene,
    textures: &[wgpu::Texture],
) -> Result<(wgpu::BindGroupLayout, Vec<wgpu::BindGroup>)> {
    let dev = &gpu.device;
    let mut entries: Vec<wgpu::BindGroupLayoutEntry> = (0..SLOTS)
        .map(|k| texture_entry(k, wgpu::TextureViewDimension::D2, true))
        .collect();
    entries.extend((0..SLOTS).map(|k| sampler_entry(SLOTS + k, wgpu::ShaderStages::FRAGMENT)));
    let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("material"),
        entries: &entries,
    });
    let set = &scene.textures;
    let views: Vec<wgpu::TextureView> = textures
        .iter()
        .map(|t| t.create_view(&Default::default()))
        .collect();
    let samplers: Vec<wgpu::Sampler> = set
        .textures
        .iter()
        .map(|t| gpu.material_sampler(t.wrap))
        .collect();
    let mut groups = Vec::with_capacity(scene.materials.len());
    for m in &scene.materials {
        let t = &m.textures;
        let white = TextureSet::WHITE;
        let slots = [
            t.base_color.unwrap_or(white),
            t.metallic_roughness.unwrap_or(white),
            t.normal.unwrap_or(TextureSet::FLAT_NORMAL),
            t.occlusion.unwrap_or(white),
            t.emissive.unwrap_or(white),
        ];
        if let Some(bad) = slots.iter().find(|&&i| i as usize >= views.len()) {
            return Err(Error::invalid(format!(
                "material '{}' reads texture {bad}, but the scene has {}",
                m.name,
                views.len()
            )));
        }
        let mut entries: Vec<wgpu::BindGroupEntry> = Vec::with_capacity(2 * SLOTS as usize);
        for (k, &i) in slots.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: k as u32,
                resource: wgpu::BindingResource::TextureView(&views[i as usize]),
            });
        }
        for (k, &i) in slots.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: SLOTS + k as u32,
                resource: wgpu::BindingResource::Sampler(&samplers[i as usize]),
            });
        }
        groups.push(dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&m.name),
            layout: &layout,
            entries: &entries,
        }));
    }
    Ok((layout, groups))
}

/// Bind group entries from (binding, resource) pairs.
fn bind_entries<'a, const N: usize>(
    pairs: [(u32, wgpu::BindingResource<'a>); N],
) -> [wgpu::BindGroupEntry<'a>; N] {
    pairs.map(|(binding, resource)| wgpu::BindGroupEntry { binding, resource })
}

/// One uploaded material texture as the device holds it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuTextureInfo {
    pub width: u32,
    pub height: u32,
    pub mip_levels: u32,
    pub format: wgpu::TextureFormat,
}

impl GpuRenderer {
    /// Open the Vulkan device and upload `scene` (with its prepared image light, if any) for
    /// frames of `width × height`.
    pub fn new(scene: &Scene, ibl: Option<&Ibl>, width: u32, height: u32) -> Result<Self> {
        crate::scene::validate_size(width, height).map_err(Error::invalid)?;
        let gpu = Gpu::new()?;
        if width > gpu.max_texture || height > gpu.max_texture {
            return Err(Error::invalid(format!(
                "image size {width}x{height}: the adapter's largest texture is {0}x{0}",
                gpu.max_texture
            )));
        }
        let dev = &gpu.device;
        let shader = gpu.shader();

        // ---- image light
        let zero = constant_cube(Vec3::ZERO);
        let (spec_levels, irr_levels, spec_size, irr_size);
        match ibl {
            Some(i) => match i.cubes() {
                Some(c) => {
                    let (s, l) = cube_levels("prefiltered specular", &c.specular, usize::MAX)?;
                    (spec_size, spec_levels) = (s, l);
                    match (&c.irradiance, &i.settings().diffuse) {
                        (Some(irr), DiffuseMode::Cubemap) => {
                            let (s, l) = cube_levels("irradiance", irr, 1)?;
                            (irr_size, irr_levels) = (s, l);
                        }
                        _ => (irr_size, irr_levels) = (1, zero.clone()),
                    }
                }
                None => {
                    // Uniform environment: prefiltered = background = L, irradiance = π·L.
                    let l = i.background(Vec3::Z);
                    (spec_size, spec_levels) = (1, constant_cube(l));
                    (irr_size, irr_levels) = (1, constant_cube(i.irradiance(Vec3::Z)));
                }
            },
            None => {
                (spec_size, spec_levels) = (1, zero.clone());
                (irr_size, irr_levels) = (1, zero);
            }
        }
        let cube_view = |t: &wgpu::Texture| {
            t.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::Cube),
                ..Default::default()
            })
        };
        let spec_tex = gpu.cube("specular", spec_size, &spec_levels);
        // The background is the equirectangular map itself, as on the CPU.
        let env_tex = match ibl {
            Some(i) => gpu.equirect("environment", i.env_map()),
            None => gpu.equirect("environment", &crate::env::EnvMap::uniform(Vec3::ZERO)),
        };
        let irr_tex = gpu.cube("irradiance", irr_size, &irr_levels);
        let (lut_size, lut_words) = match ibl {
            Some(i) => {
                let lut = i.lut();
                let w: Vec<f32> = lut.ab.iter().flatten().copied().collect();
                (lut.size as u32, w)
            }
            None => (1, vec![0.0, 0.0]),
        };
        let lut_tex = dev.create_texture_with_data(
            &gpu.queue,
            &wgpu::TextureDescriptor {
                label: Some("dfg"),
                size: wgpu::Extent3d {
                    width: lut_size,
                    height: lut_size,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rg32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            bytemuck::cast_slice(&lut_words),
        );
        let sampler = dev.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("cube"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });

        // ---- buffers
        let buffer = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
        };
        let uniform = buffer(
            "frame",
            bytemuck::cast_slice(&frame_uniform(scene, ibl, width, height)),
            wgpu::BufferUsages::UNIFORM,
        );
        let aspect = width as f32 / height as f32;
        let view_proj = scene.camera.projection(aspect) * scene.camera.view();
        let mut mvps: Vec<[f32; 16]> = scene
            .meshes
            .iter()
            .map(|m| (view_proj * m.transform).to_cols_array())
            .collect();
        if mvps.is_empty() {
            mvps.push([0.0; 16]);
        }
        let storage = wgpu::BufferUsages::STORAGE;
        let mvp_buf = buffer("mvp", bytemuck::cast_slice(&mvps), storage);
        let mat_buf = buffer(
            "materials",
            bytemuck::cast_slice(&material_rows(scene)),
            storage,
        );
        let light_buf = buffer("lights", bytemuck::cast_slice(&light_words(scene)), storage);
        let textured = scene.is_textured();
        let (vwords, ranges) = vertex_words(scene, textured);
        let vbytes: &[u8] = if vwords.is_empty() {
            &[0; TEXTURED_VERTEX_WORDS * 4]
        } else {
            bytemuck::cast_slice(&vwords)
        };
        let vertices = buffer("vertices", vbytes, wgpu::BufferUsages::VERTEX);
        let draws = draws(scene, &ranges, textured);

        // ---- material textures: all of them, every level from the pool
        let set = &scene.textures;
        let textures: Vec<wgpu::Texture> = (0..set.textures.len())
            .map(|t| gpu.material_texture(set, t))
            .collect();

        // ---- layout and pipelines
        let fv = wgpu::ShaderStages::FRAGMENT;
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("pbr"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                storage_entry(1, wgpu::ShaderStages::VERTEX, true),
                storage_entry(2, fv, true),
                storage_entry(3, fv, true),
                texture_entry(4, wgpu::TextureViewDimension::Cube, true),
                texture_entry(5, wgpu::TextureViewDimension::D2, true),
                texture_entry(6, wgpu::TextureViewDimension::Cube, true),
                texture_entry(7, wgpu::TextureViewDimension::D2, false),
                sampler_entry(8, fv),
                sampler_entry(9, fv),
            ],
        });
        let (spec_view, irr_view) = (cube_view(&spec_tex), cube_view(&irr_tex));
        let rad_view = env_tex.create_view(&Default::default());
        // Bilinear between texel centres, wrapping in u and clamped in v: EnvMap::radiance.
        let env_sampler = dev.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("equirect"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let lut_view = lut_tex.create_view(&Default::default());
        use wgpu::BindingResource::{Sampler, TextureView};
        let bind_group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("pbr"),
            layout: &layout,
            entries: &bind_entries([
                (0, uniform.as_entire_binding()),
                (1, mvp_buf.as_entire_binding()),
                (2, mat_buf.as_entire_binding()),
                (3, light_buf.as_entire_binding()),
                (4, TextureView(&spec_view)),
                (5, TextureView(&rad_view)),
                (6, TextureView(&irr_view)),
                (7, TextureView(&lut_view)),
                (8, Sampler(&sampler)),
                (9, Sampler(&env_sampler)),
            ]),
        });
        let (material_layout, material_groups) = if textured {
            let (l, g) = material_groups(&gpu, scene, &textures)?;
            (Some(l), g)
        } else {
            (None, Vec::new())
        };
        let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("pbr"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let textured_layout = material_layout.as_ref().map(|ml| {
            dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("pbr textured"),
                bind_group_layouts: &[Some(&layout), Some(ml)],
                immediate_size: 0,
            })
        });
        let targets = [
            Some(wgpu::ColorTargetState {
                format: COLOR_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            }),
            Some(wgpu::ColorTargetState {
                format: ID_FORMAT,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            }),
        ];
        let plain_attributes = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Uint32, 3 => Uint32x2
        ];
        let textured_attributes = wgpu::vertex_attr_array![
            0 => Float32x3, 1 => Float32x3, 2 => Uint32, 3 => Uint32x2,
            4 => Float32x2, 5 => Float32x4, 6 => Float32x3
        ];
        let geometry_pipeline = |cull: Option<wgpu::Face>| {
            let (layout, vs, fs, stride, attributes): (_, _, _, _, &[wgpu::VertexAttribute]) =
                match &textured_layout {
                    Some(tl) => (
                        tl,
                        "vs_textured",
                        "fs_textured",
                        TEXTURED_VERTEX_WORDS,
                        &textured_attributes,
                    ),
                    None => (
                        &pipeline_layout,
                        "vs_main",
                        "fs_main",
                        VERTEX_WORDS,
                        &plain_attributes,
                    ),
                };
            dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(fs),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: (stride * 4) as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode: cull,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Greater),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let geometry = geometry_pipeline(Some(wgpu::Face::Back));
        let geometry_two_sided = draws
            .iter()
            .any(|d| d.double_sided)
            .then(|| geometry_pipeline(None));
        let background = dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("background"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs_background"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(false),
                depth_compare: Some(wgpu::CompareFunction::Equal),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs_background"),
                compilation_options: Default::default(),
                targets: &targets,
            }),
            multiview_mask: None,
            cache: None,
        });

        // ---- targets
        let target = |label: &str, format, usage| {
            dev.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let rt = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let color = target("radiance", COLOR_FORMAT, rt);
        let ids = target("ids", ID_FORMAT, rt);
        let depth = target(
            "depth",
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        let readback = |label: &str, bytes_per_pixel: u32| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: padded_row(width * bytes_per_pixel) as u64 * height as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        };
        let color_readback = readback("radiance readback", 16);
        let id_readback = readback("id readback", 4);
        // Finish the uploads before the first timed frame.
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| gpu_error("upload", e))?;
        Ok(Self {
            gpu,
            width,
            height,
            geometry,
            geometry_two_sided,
            background,
            bind_group,
            material_groups,
            textures,
            vertices,
            draws,
            color,
            ids,
            depth,
            color_readback,
            id_readback,
        })
    }

    /// The adapter's name and driver.
    pub fn adapter(&self) -> &str {
        &self.gpu.adapter
    }

    /// True when the cubes are stored as Rgba32Float (else Rgba16Float, clamped at 65504).
    pub fn float32_cubes(&self) -> bool {
        self.gpu.float32_filterable
    }

    /// The material textures on the device, in `scene.textures` order (as wgpu reports them).
    pub fn textures(&self) -> Vec<GpuTextureInfo> {
        self.textures
            .iter()
            .map(|t| GpuTextureInfo {
                width: t.width(),
                height: t.height(),
                mip_levels: t.mip_level_count(),
                format: t.format(),
            })
            .collect()
    }

    /// Read level `level` of material texture `tex` back from the device, row 0 first, as
    /// RGBA f32 (f16 texels widened).
    pub fn read_texture_level(&self, tex: usize, level: u32) -> Result<Vec<[f32; 4]>> {
        let t = self
            .textures
            .get(tex)
            .ok_or_else(|| Error::invalid(format!("no texture {tex}")))?;
        if level >= t.mip_level_count() {
            return Err(Error::invalid(format!(
                "texture {tex} has no level {level}"
            )));
        }
        let (w, h) = ((t.width() >> level).max(1), (t.height() >> level).max(1));
        let bpp = t.format().block_copy_size(None).unwrap_or(16);
        let row = padded_row(w * bpp);
        let dev = &self.gpu.device;
        let buf = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("texture readback"),
            size: row as u64 * h as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let mut enc = dev.create_command_encoder(&Default::default());
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: t,
                mip_level: level,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buf,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        self.gpu.queue.submit([enc.finish()]);
        let words = map_read(dev, &buf)?;
        let mut out = Vec::with_capacity((w * h) as usize);
        for r in words.chunks_exact((row / 4) as usize).take(h as usize) {
            if bpp == 16 {
                out.extend(
                    r[..(w * 4) as usize]
                        .chunks_exact(4)
                        .map(|c| std::array::from_fn(|k| f32::from_bits(c[k]))),
                );
            } else {
                // Rgba16Float: two halves per word.
                let halves: Vec<f32> = r[..(w * 2) as usize]
                    .iter()
                    .flat_map(|&x| [x as u16, (x >> 16) as u16])
                    .map(|b| half::f16::from_bits(b).to_f32())
                    .collect();
                out.extend(halves.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]));
            }
        }
        Ok(out)
    }

    /// Draw the frame and read it back.
    pub fn render(&self) -> Result<GpuFrame> {
        let dev = &self.gpu.device;
        let t0 = Instant::now();
        let color_view = self.color.create_view(&Default::default());
        let id_view = self.ids.create_view(&Default::default());
        let mut enc = dev.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("frame"),
                color_attachments: &[
                    Some(wgpu::RenderPassColorAttachment {
                        view: &color_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &id_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color {
                                r: NO_TRIANGLE as f64,
                                g: 0.0,
                                b: 0.0,
                                a: 0.0,
                            }),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(0, self.vertices.slice(..));
            for d in &self.draws {
                let pipeline = match (&self.geometry_two_sided, d.double_sided) {
                    (Some(p), true) => p,
                    _ => &self.geometry,
                };
                pass.set_pipeline(pipeline);
                if let Some(g) = self.material_groups.get(d.material) {
                    pass.set_bind_group(1, g, &[]);
                }
                pass.draw(d.first..d.first + d.count, 0..1);
            }
            pass.set_pipeline(&self.background);
            pass.draw(0..3, 0..1);
        }
        self.gpu.queue.submit([enc.finish()]);
        dev.poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| gpu_error("render", e))?;
        let render_ms = t0.elapsed().as_secs_f64() * 1e3;

        let t1 = Instant::now();
        let mut enc = dev.create_command_encoder(&Default::default());
        let size = wgpu::Extent3d {
            width: self.width,
            height: self.height,
            depth_or_array_layers: 1,
        };
        for (tex, buf, bpp) in [
            (&self.color, &self.color_readback, 16),
            (&self.ids, &self.id_readback, 4),
        ] {
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: tex,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: buf,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(padded_row(self.width * bpp)),
                        rows_per_image: Some(self.height),
                    },
                },
                size,
            );
        }
        self.gpu.queue.submit([enc.finish()]);
        let color_words = self.map_rows(&self.color_readback, 16)?;
        let id_words = self.map_rows(&self.id_readback, 4)?;
        let radiance = color_words
            .chunks_exact(4)
            .map(|c| {
                Vec3::new(
                    f32::from_bits(c[0]),
                    f32::from_bits(c[1]),
                    f32::from_bits(c[2]),
                )
            })
            .collect();
        let readback_ms = t1.elapsed().as_secs_f64() * 1e3;
        Ok(GpuFrame {
            width: self.width,
            height: self.height,
            radiance,
            ids: id_words,
            adapter: self.gpu.adapter.clone(),
            render_ms,
            readback_ms,
        })
    }

    /// Map a readback buffer and return its rows without the alignment padding, as words.
    fn map_rows(&self, buf: &wgpu::Buffer, bytes_per_pixel: u32) -> Result<Vec<u32>> {
        let words = map_read(&self.gpu.device, buf)?;
        let row_words = (padded_row(self.width * bytes_per_pixel) / 4) as usize;
        let used = (self.width * bytes_per_pixel / 4) as usize;
        let mut out = Vec::with_capacity(used * self.height as usize);
        for row in words.chunks_exact(row_words).take(self.height as usize) {
            out.extend_from_slice(&row[..used]);
        }
        Ok(out)
    }
}

/// Map a whole MAP_READ buffer (its commands already submitted) and copy it out as words.
fn map_read(device: &wgpu::Device, buf: &wgpu::Buffer) -> Result<Vec<u32>> {
    let (tx, rx) = mpsc::channel();
    buf.map_async(wgpu::MapMode::Read, .., move |r| {
        let _ = tx.send(r);
    });
    device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| gpu_error("readback", e))?;
    rx.recv()
        .map_err(|e| gpu_error("readback", e))?
        .map_err(|e| gpu_error("readback", e))?;
    let words = {
        let view = buf
            .get_mapped_range(..)
            .map_err(|e| gpu_error("readback", e))?;
        bytemuck::cast_slice::<u8, u32>(&view).to_vec()
    };
    buf.unmap();
    Ok(words)
}

/// Render `scene` once on the GPU (opening the device and uploading everything first; use
/// [`GpuRenderer`] to render repeatedly).
pub fn render_gpu(scene: &Scene, ibl: Option<&Ibl>, width: u32, height: u32) -> Result<GpuFrame> {
    GpuRenderer::new(scene, ibl, width, height)?.render()
}

/// One input of the BRDF kernel: unit vectors and a material.
#[derive(Clone, Copy, Debug)]
pub struct BrdfCase {
    pub n: Vec3,
    pub v: Vec3,
    pub l: Vec3,
    pub params: BrdfParams,
    pub mode: KMode,
}

/// Evaluate pbr.wgsl's `eval_cos` (the function the fragment shader calls per light) for
/// every case in a compute pass, and return its RGB results.
pub fn eval_cos_gpu(cases: &[BrdfCase]) -> Result<(Vec<Vec3>, String)> {
    let gpu = Gpu::new()?;
    let mut rows: Vec<[f32; 4]> = Vec::with_capacity(cases.len() * 6);
    for c in cases {
        let p = &c.params;
        rows.push(v4(c.n, 0.0));
        rows.push(v4(c.v, 0.0));
        rows.push(v4(c.l, 0.0));
        rows.push(v4(p.f0, p.f90));
        rows.push(v4(p.diffuse, p.roughness));
        rows.push([p.alpha, brdf::smith_k(p.roughness, c.mode), 0.0, 0.0]);
    }
    let out = run_kernel(&gpu, "cs_brdf", 20, &rows, cases.len(), &[], &[])?;
    Ok((out, gpu.adapter))
}

/// Sample material texture `tex` of `set`, uploaded exactly as [`GpuRenderer`] uploads it
/// (every pool level, the same format and sampler), with `textureSampleLevel` at each
/// probe's (uv, explicit lod) in a compute pass; returns RGB per probe. The tests compare
/// it with [`TextureSet::sample_grad`] at the same lod: the driver's filtering and wrapping
/// of the very level data the CPU filters.
pub fn sample_texture_gpu(
    set: &TextureSet,
    tex: u32,
    probes: &[(glam::Vec2, f32)],
) -> Result<(Vec<Vec3>, String)> {
    let gpu = Gpu::new()?;
    let info = set
        .textures
        .get(tex as usize)
        .ok_or_else(|| Error::invalid(format!("no texture {tex}")))?;
    let texture = gpu.material_texture(set, tex as usize);
    let view = texture.create_view(&Default::default());
    let sampler = gpu.material_sampler(info.wrap);
    let rows: Vec<[f32; 4]> = probes.iter().map(|(uv, l)| [uv.x, uv.y, *l, 0.0]).collect();
    let cs = wgpu::ShaderStages::COMPUTE;
    let layout = [
        wgpu::BindGroupLayoutEntry {
            visibility: cs,
            ..texture_entry(22, wgpu::TextureViewDimension::D2, true)
        },
        sampler_entry(23, cs),
    ];
    let entries = [
        wgpu::BindGroupEntry {
            binding: 22,
            resource: wgpu::BindingResource::TextureView(&view),
        },
        wgpu::BindGroupEntry {
            binding: 23,
            resource: wgpu::BindingResource::Sampler(&sampler),
        },
    ];
    let out = run_kernel(
        &gpu,
        "cs_sample",
        24,
        &rows,
        probes.len(),
        &layout,
        &entries,
    )?;
    Ok((out, gpu.adapter))
}

/// Run compute entry point `entry` over `count` items: `input` rows at storage binding
/// `input_binding`, one vec4 result per item at binding 21, plus `extra` bindings. Returns
/// the results' RGB.
fn run_kernel(
    gpu: &Gpu,
    entry: &str,
    input_binding: u32,
    input: &[[f32; 4]],
    count: usize,
    extra_layout: &[wgpu::BindGroupLayoutEntry],
    extra: &[wgpu::BindGroupEntry],
) -> Result<Vec<Vec3>> {
    let dev = &gpu.device;
    if count == 0 {
        return Ok(Vec::new());
    }
    let shader = gpu.shader();
    let input = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(entry),
        contents: bytemuck::cast_slice(input),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let out_size = (count * 16) as u64;
    let output = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("kernel out"),
        size: out_size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let readback = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("kernel readback"),
        size: out_size,
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let cs = wgpu::ShaderStages::COMPUTE;
    let mut layout_entries = vec![
        storage_entry(input_binding, cs, true),
        storage_entry(21, cs, false),
    ];
    layout_entries.extend_from_slice(extra_layout);
    let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(entry),
        entries: &layout_entries,
    });
    let mut entries = vec![
        wgpu::BindGroupEntry {
            binding: input_binding,
            resource: input.as_entire_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 21,
            resource: output.as_entire_binding(),
        },
    ];
    entries.extend_from_slice(extra);
    let bind_group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(entry),
        layout: &layout,
        entries: &entries,
    });
    let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(entry),
        bind_group_layouts: &[Some(&layout)],
        immediate_size: 0,
    });
    let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(&pipeline_layout),
        module: &shader,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    let mut enc = dev.create_command_encoder(&Default::default());
    {
        let mut pass = enc.begin_compute_pass(&Default::default());
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups((count as u32).div_ceil(64), 1, 1);
    }
    enc.copy_buffer_to_buffer(&output, 0, &readback, 0, out_size);
    gpu.queue.submit([enc.finish()]);
    let words = map_read(dev, &readback)?;
    Ok(words
        .chunks_exact(4)
        .map(|c| {
            Vec3::new(
                f32::from_bits(c[0]),
                f32::from_bits(c[1]),
                f32::from_bits(c[2]),
            )
        })
        .collect())
}
