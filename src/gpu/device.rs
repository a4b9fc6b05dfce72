//! The Vulkan device and every upload to it.
//!
//! Takes: nothing but the system's Vulkan driver for [`Gpu::new`]; then host data — the
//! packed words of [`super::pack`], the image light's cubes and equirectangular map, the
//! scene's texture pool. Produces: the device and queue with its capability flags (f32
//! filtering, largest texture), the shader module, and the buffers, textures and samplers
//! the pipelines bind ([`SceneBuffers`], [`IblTextures`], the material textures).
//!
//! Why here: every texel-format decision (Rgba32Float where the adapter filters f32, else
//! Rgba16Float clamped at 65504) and every `create_*_with_data` lives in one place, shared by
//! the renderer and the compute kernels, so both see the very same uploads.

use super::pack::{self, BLEND_SHADER, Draw, INDEXED_SHADER, SHADER, TEXTURED_VERTEX_WORDS};
use crate::env::ibl::Ibl;
use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::texture::{TextureSet, Wrap};
use glam::Vec3;
use std::sync::mpsc;
use wgpu::util::DeviceExt;

/// What to tell a user with no Vulkan adapter.
pub const INSTALL_HINT: &str = "install a Vulkan driver, e.g. Mesa's software lavapipe (Debian/Ubuntu: apt-get install mesa-vulkan-drivers)";

/// A Vulkan device and what it can do.
pub(super) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter: String,
    pub float32_filterable: bool,
    /// `@builtin(primitive_index)` is available (PRIMITIVE_INDEX; lavapipe has it):
    /// the geometry is drawn indexed from shared vertices, else de-indexed.
    pub primitive_index: bool,
    pub max_texture: u32,
    /// The render targets (Rgba32Float radiance, R32Uint ids, Depth32Float) can be 4×
    /// multisampled (`TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES`; lavapipe offers it).
    pub msaa4: bool,
    /// The blend pass can run: two-source blending (`DUAL_SOURCE_BLENDING`) into the
    /// Rgba32Float radiance target (`FLOAT32_BLENDABLE`); lavapipe has both.
    pub blend: bool,
    /// Sampled textures per shader stage the device allows (the adapter's limit).
    pub max_sampled_textures: u32,
}

pub(super) fn gpu_error(what: &str, e: impl std::fmt::Display) -> Error {
    Error::invalid(format!("wgpu: {what}: {e}"))
}

impl Gpu {
    pub fn new() -> Result<Self> {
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
        let primitive_index = adapter.features().contains(wgpu::Features::PRIMITIVE_INDEX);
        let mut required_features = wgpu::Features::empty();
        if float32_filterable {
            required_features |= wgpu::Features::FLOAT32_FILTERABLE;
        }
        if primitive_index {
            required_features |= wgpu::Features::PRIMITIVE_INDEX;
        }
        // 4× multisampled targets: Rgba32Float is not multisampled in core WebGPU, so this
        // needs the adapter-specific format features and every target format at 4 samples.
        let specific = wgpu::Features::TEXTURE_ADAPTER_SPECIFIC_FORMAT_FEATURES;
        let msaa4 = adapter.features().contains(specific)
            && pack::TARGET_FORMATS.iter().all(|&f| {
                adapter
                    .get_texture_format_features(f)
                    .flags
                    .sample_count_supported(4)
            });
        if msaa4 {
            required_features |= specific;
        }
        let blend_features =
            wgpu::Features::DUAL_SOURCE_BLENDING | wgpu::Features::FLOAT32_BLENDABLE;
        let blend = adapter.features().contains(blend_features);
        if blend {
            required_features |= blend_features;
        }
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
            primitive_index,
            max_texture: limits.max_texture_dimension_2d,
            msaa4,
            blend,
            max_sampled_textures: limits.max_sampled_textures_per_shader_stage,
        })
    }

    /// Wait until the device has finished everything submitted (`what` names the step in
    /// the error).
    pub fn wait(&self, what: &str) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| gpu_error(what, e))?;
        Ok(())
    }

    pub fn shader(&self) -> wgpu::ShaderModule {
        self.device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("pbr.wgsl"),
                source: wgpu::ShaderSource::Wgsl(if self.primitive_index {
                    INDEXED_SHADER.into()
                } else {
                    SHADER.into()
                }),
            })
    }

    /// The shader module of the blend pass ([`BLEND_SHADER`]; only where [`Self::blend`]).
    pub fn blend_shader(&self) -> wgpu::ShaderModule {
        self.device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("pbr_blend.wgsl"),
                source: wgpu::ShaderSource::Wgsl(BLEND_SHADER.into()),
            })
    }

    /// A buffer holding `contents`.
    pub fn buffer(&self, label: &str, contents: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage,
            })
    }

    pub fn cube_format(&self) -> wgpu::TextureFormat {
        if self.float32_filterable {
            wgpu::TextureFormat::Rgba32Float
        } else {
            wgpu::TextureFormat::Rgba16Float
        }
    }

    /// A sampled 2D texture of one or more levels from `bytes` (level 0 first).
    fn texture_2d(
        &self,
        label: &str,
        (width, height, levels): (u32, u32, u32),
        format: wgpu::TextureFormat,
        usage: wgpu::TextureUsages,
        bytes: &[u8],
    ) -> wgpu::Texture {
        self.device.create_texture_with_data(
            &self.queue,
            &wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: levels,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            bytes,
        )
    }

    /// The equirectangular map as a 2D texture (one level).
    pub fn equirect(&self, label: &str, map: &crate::env::EnvMap) -> wgpu::Texture {
        let mut bytes: Vec<u8> = Vec::new();
        for c in &map.texels {
            self.push_texel(&mut bytes, *c);
        }
        let size = (map.width as u32, map.height as u32, 1);
        let usage = wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST;
        self.texture_2d(label, size, self.cube_format(), usage, &bytes)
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

    /// A cube texture from `levels[m][face][j·n + i]` (level sizes must halve).
    pub fn cube(&self, label: &str, size: u32, levels: &[[Vec<Vec3>; 6]]) -> wgpu::Texture {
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

    /// Texture `id` of `set` with every level of its mip chain taken from the pool (level 0
    /// first, row 0 = the image's top row = v 0), in the filterable float format.
    pub fn material_texture(&self, set: &TextureSet, id: usize) -> wgpu::Texture {
        let info = &set.textures[id];
        let mut bytes: Vec<u8> = Vec::new();
        for level in 0..info.levels.len() {
            // Decoded as the CPU's fetch decodes them (8-bit textures: sRGB or linear).
            let texels = set.level_texels(id as u32, level);
            if self.float32_filterable {
                bytes.extend_from_slice(bytemuck::cast_slice(&texels));
            } else {
                for t in texels {
                    self.push_rgba(&mut bytes, t);
                }
            }
        }
        let size = (info.width(), info.height(), info.levels.len() as u32);
        let usage = wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_DST
            | wgpu::TextureUsages::COPY_SRC;
        self.texture_2d(&info.name, size, self.cube_format(), usage, &bytes)
    }

    /// Every texture of `set`, in pool order, all levels from the pool.
    pub fn material_textures(&self, set: &TextureSet) -> Vec<wgpu::Texture> {
        (0..set.textures.len())
            .map(|t| self.material_texture(set, t))
            .collect()
    }

    /// The sampler of a material texture: its wrap modes, trilinear.
    pub fn material_sampler(&self, wrap: [Wrap; 2]) -> wgpu::Sampler {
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

/// The image light on the device (group 0, bindings 4–9).
pub(super) struct IblTextures {
    /// The prefiltered specular cube, all levels.
    pub specular: wgpu::Texture,
    /// The equirectangular map itself: the background, as on the CPU.
    pub environment: wgpu::Texture,
    pub irradiance: wgpu::Texture,
    /// The DFG table, Rg32Float (read with `textureLoad`, filtered in the shader).
    pub dfg: wgpu::Texture,
    /// Trilinear, for the cubes.
    pub cube_sampler: wgpu::Sampler,
    /// Bilinear between texel centres, wrapping in u and clamped in v: `EnvMap::radiance`.
    pub env_sampler: wgpu::Sampler,
}

impl Gpu {
    /// Upload the image light (black 1×1 stand-ins without one).
    pub fn image_light(&self, ibl: Option<&Ibl>) -> Result<IblTextures> {
        let ((spec_size, spec_levels), (irr_size, irr_levels)) = pack::image_light_cubes(ibl)?;
        let specular = self.cube("specular", spec_size, &spec_levels);
        let environment = match ibl {
            Some(i) => self.equirect("environment", i.env_map()),
            None => self.equirect("environment", &crate::env::EnvMap::uniform(Vec3::ZERO)),
        };
        let irradiance = self.cube("irradiance", irr_size, &irr_levels);
        let (lut_size, lut_words) = pack::dfg_words(ibl);
        let dfg = self.texture_2d(
            "dfg",
            (lut_size, lut_size, 1),
            wgpu::TextureFormat::Rg32Float,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            bytemuck::cast_slice(&lut_words),
        );
        let cube_sampler = self.device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("cube"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let env_sampler = self.device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("equirect"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        Ok(IblTextures {
            specular,
            environment,
            irradiance,
            dfg,
            cube_sampler,
            env_sampler,
        })
    }
}

/// The scene's buffers on the device (group 0, bindings 0–3, and the vertex buffer) and the
/// draw calls over the vertices.
pub(super) struct SceneBuffers {
    /// `FrameU`.
    pub frame: wgpu::Buffer,
    pub mvps: wgpu::Buffer,
    pub materials: wgpu::Buffer,
    pub lights: wgpu::Buffer,
    pub vertices: wgpu::Buffer,
    /// The index buffer of indexed draws (shared vertices), or `None` (de-indexed vertices).
    pub indices: Option<wgpu::Buffer>,
    pub draws: Vec<Draw>,
    /// The blended triangles, back to front ([`pack::blend_draws`]): their index buffer
    /// (into `vertices`) and draws; `None` and empty when the scene blends nothing.
    pub blend_indices: Option<wgpu::Buffer>,
    pub blend_draws: Vec<Draw>,
    /// The vertices carry uvs, tangents and colours (the scene is textured).
    pub textured: bool,
    /// The CPU's shadow maps (group 0, bindings 10–12).
    pub shadows: super::shadow::ShadowBuffers,
}

impl Gpu {
    /// Pack and upload the scene's buffers for frames of `width × height`: indexed (shared
    /// vertices) when `indexed` and the adapter has `primitive_index`, else de-indexed.
    pub fn scene_buffers(
        &self,
        scene: &Scene,
        ibl: Option<&Ibl>,
        (width, height): (u32, u32),
        indexed: bool,
    ) -> SceneBuffers {
        let frame = self.buffer(
            "frame",
            bytemuck::cast_slice(&pack::frame_uniform(scene, ibl, width, height)),
            wgpu::BufferUsages::UNIFORM,
        );
        let storage = wgpu::BufferUsages::STORAGE;
        let mvps = pack::mesh_mvps(scene, width, height);
        let mvps = self.buffer("mvp", bytemuck::cast_slice(&mvps), storage);
        let materials = self.buffer(
            "materials",
            bytemuck::cast_slice(&pack::material_rows(scene)),
            storage,
        );
        let lights = pack::light_words(scene);
        let lights = self.buffer("lights", bytemuck::cast_slice(&lights), storage);
        let textured = scene.is_textured();
        let indexed = indexed && self.primitive_index;
        let (vwords, iwords, ranges) = if indexed {
            pack::indexed_words(scene, textured)
        } else {
            let (v, r) = pack::vertex_words(scene, textured);
            (v, Vec::new(), r)
        };
        let indices = indexed.then(|| {
            let bytes: &[u8] = if iwords.is_empty() {
                &[0; 12]
            } else {
                bytemuck::cast_slice(&iwords)
            };
            self.buffer("indices", bytes, wgpu::BufferUsages::INDEX)
        });
        let vbytes: &[u8] = if vwords.is_empty() {
            &[0; TEXTURED_VERTEX_WORDS * 4]
        } else {
            bytemuck::cast_slice(&vwords)
        };
        let vertices = self.buffer("vertices", vbytes, wgpu::BufferUsages::VERTEX);
        let (bwords, blend_draws) = pack::blend_draws(scene, indexed, textured);
        let blend_indices = (!bwords.is_empty()).then(|| {
            self.buffer(
                "blend indices",
                bytemuck::cast_slice(&bwords),
                wgpu::BufferUsages::INDEX,
            )
        });
        let w = super::shadow::scene_shadow_words(scene, width, height);
        let shadows = super::shadow::ShadowBuffers {
            lights: self.buffer("shadow lights", bytemuck::cast_slice(&w.lights), storage),
            maps: self.buffer("shadow maps", bytemuck::cast_slice(&w.maps), storage),
            data: self.buffer("shadow depth", bytemuck::cast_slice(&w.data), storage),
            map_count: w.map_count,
        };
        SceneBuffers {
            frame,
            mvps,
            materials,
            lights,
            vertices,
            indices,
            draws: pack::draws(scene, &ranges, textured),
            blend_indices,
            blend_draws,
            textured,
            shadows,
        }
    }
}

/// A storage-buffer binding of a bind group layout (the compute kernels and the render
/// pipelines share it).
pub(super) fn storage_entry(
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

/// Map a whole MAP_READ buffer (its commands already submitted) and copy it out as words.
pub(super) fn map_read(device: &wgpu::Device, buf: &wgpu::Buffer) -> Result<Vec<u32>> {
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
