//! Feature `gpu`: the same scene drawn by wgpu on a Vulkan driver (Mesa's lavapipe on these
//! machines), headless, as an independent check of the rasterizer and the shader.
//!
//! Takes: a [`Scene`] and the prepared [`Ibl`] the CPU renderer uses. Produces: a
//! [`GpuFrame`] — row-major linear radiance and triangle ids, like
//! [`crate::frame::Frame::linear`] and [`crate::frame::Frame::id_rows`] — plus the adapter
//! name and the time of the render (submit + wait) and of the readback (copy + map).
//!
//! What is uploaded, once, by [`GpuRenderer::new`]:
//!
//! ```text
//! geometry   indexed: each mesh's vertices once, object-space position, world normal
//!            (normal matrix applied and normalised on the CPU, as raster::transform does)
//!            and (mesh, material), plus u32 indices; the global triangle id (mesh-major, as
//!            Frame::id) is the draw's first triangle (its one instance index) +
//!            primitive_index. Adapters without PRIMITIVE_INDEX get de-indexed vertices (3
//!            per triangle, the id a flat attribute); same frame, bit for bit. Indexing cut
//!            lavapipe's CPU time per 1080p `spheres` frame by 9% (docs/gpu.md); the vertex
//!            shader multiplies by the mesh's MVP = projection · view · transform, the
//!            product the rasterizer uses, so clip coordinates are computed the same way
//! camera     Camera::view() / projection(aspect): reversed-Z, infinite far; Depth32Float,
//!            cleared to 0, compare Greater; the world position is rebuilt from depth and the
//!            pixel's camera ray exactly as ShadeCtx::shade8 does
//! materials  BrdfParams (f0, f90, c_diff, clamped roughness, α) + emission, then the
//!            authored factors (base, metallic, roughness, reflectance, normal_scale,
//!            occlusion_strength) and the double-sided flag, storage buffer
//! lights     storage buffer (kind, position, normalised direction, range, cone, radiance)
//! shadows    the shadow maps the CPU draws with its own rasterizer (crate::shadow) and the
//!            filter's kernel, three storage buffers (see shadow.rs); the fragment shader
//!            ports shadow::filter::visibility, so the maps, taps, rotations and biases
//!            are the CPU's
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
//! Binding: one bind group (group 1) per material with its fourteen textures
//! (`pack::TEXTURE_SLOTS`: base colour, metal-rough, normal, occlusion, emissive, then the
//! nine clear-coat, sheen, specular, transmission and thickness ones; empty slots bind the
//! built-in white or flat-normal texture) and their samplers, and one draw call per run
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
//! The WGSL ([`SHADER`], `pbr.wgsl`) is a term-by-term port of `brdf`,
//! `brdf::lights` and `Ibl::shade8`; [`eval_cos_gpu`] runs its `eval_cos` in a compute pass
//! so the tests can compare it with [`crate::brdf::eval_cos`] directly.
//!
//! Conventions that match the CPU rasterizer by construction: Vulkan's pixel centres at
//! +½ and top-left fill rule, counter-clockwise front faces in NDC (y up) with back faces
//! culled, depth ties kept by the earlier triangle (strict Greater, draw order = id order).
//! Background pixels are filled by a full-screen triangle at depth 0 drawn after the
//! geometry with compare Equal, so only uncovered pixels run the background shader.
//!
//! Alpha-blended and transmissive materials (`Material::is_blended`) are left out of that
//! pass and drawn after it by a blend pass: their triangles sorted back to front at upload
//! (`pack::blend_draws`), depth-tested against the opaque depth, each fragment writing two
//! blend sources (α·S and α·T + 1 − α, `pbr_blend.wgsl`) that the blend unit combines into
//! the CPU's `C ← α·(S + T·C) + (1 − α)·C` (docs/transparency.md).
//!
//! Files:
//!
//! ```text
//! mod.rs        this doc, the public surface (GpuRenderer::new / render, GpuFrame, …)
//! device.rs     Gpu: adapter and device, capability flags, shader module; every upload
//!               (buffers, cubes, equirect, material textures, samplers)
//! pack.rs       the scene packed into the words pbr.wgsl reads (frame uniform, materials,
//!               lights, vertices, draw ranges, cube levels), no device; the compile-time
//!               assertions that its row and word counts are the WGSL's
//! pipelines.rs  bind-group layouts and groups, render pipelines, the render pass
//! readback.rs   render targets, texture-to-buffer copies, mapping and unpacking
//! msaa.rs       4× multisampled targets and their compute resolve (msaa.wgsl)
//! shadow.rs     the CPU's shadow maps (crate::shadow::prepare) and the filter's kernel
//!               packed into the three storage buffers pbr.wgsl's shadow_visibility reads
//! kernels.rs    compute kernels for the tests: eval_cos, texture sampling
//! pbr.wgsl      the shaders (pbr_indexed.wgsl, pbr_blend.wgsl: entry points appended
//!               where the adapter has the feature they enable)
//! ```

mod device;
mod kernels;
mod msaa;
mod pack;
mod pipelines;
mod readback;
mod shadow;

pub use device::INSTALL_HINT;
pub use kernels::{BrdfCase, eval_cos_gpu, sample_texture_gpu};
pub use pack::SHADER;

use crate::env::ibl::Ibl;
use crate::error::{Error, Result};
use crate::scene::Scene;
use device::Gpu;
use glam::Vec3;
use pipelines::{Drawables, Pipelines};
use readback::Targets;
use std::time::Instant;

/// Marks a pixel no triangle covers (as [`crate::scene::NO_TRIANGLE`]).
pub const NO_TRIANGLE: u32 = crate::scene::NO_TRIANGLE;

/// A frame read back from the GPU.
#[derive(Clone, Debug)]
pub struct GpuFrame {
    pub width: u32,
    pub height: u32,
    /// Row-major linear radiance, y = 0 at the top.
    pub radiance: Vec<Vec3>,
    /// Row-major global triangle id per pixel, or [`NO_TRIANGLE`] (multisampled: sample
    /// 0's, as the CPU's `Frame::id`).
    pub ids: Vec<u32>,
    /// Multisampled frames: the id of every sample, pixel-major (`samples` per pixel, in
    /// the standard pattern's order); empty at one sample.
    pub sample_ids: Vec<u32>,
    /// Samples per pixel (1 or 4).
    pub samples: u32,
    /// The adapter that drew it (name and driver).
    pub adapter: String,
    /// Submit of the render pass until the GPU finished it, milliseconds.
    pub render_ms: f64,
    /// Copy of both targets to buffers, map and unpack, milliseconds.
    pub readback_ms: f64,
}

/// One uploaded material texture as the device holds it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GpuTextureInfo {
    pub width: u32,
    pub height: u32,
    pub mip_levels: u32,
    pub format: wgpu::TextureFormat,
}

/// Device, pipelines and every buffer and texture of one scene at one size: [`Self::render`]
/// draws it again without uploading anything.
pub struct GpuRenderer {
    gpu: Gpu,
    width: u32,
    height: u32,
    pipelines: Pipelines,
    drawables: Drawables,
    /// Every texture of `scene.textures`, in pool order.
    textures: Vec<wgpu::Texture>,
    targets: Targets,
    /// Shadow maps uploaded (0: shadows off or no light casts).
    shadow_maps: u32,
    samples: u32,
}

impl GpuRenderer {
    /// Open the Vulkan device and upload `scene` (with its prepared image light, if any) for
    /// frames of `width × height`.
    pub fn new(scene: &Scene, ibl: Option<&Ibl>, width: u32, height: u32) -> Result<Self> {
        Self::new_with(scene, ibl, width, height, true)
    }

    /// [`Self::new`], choosing the draws: `indexed` (shared vertices, triangle ids from
    /// `primitive_index`; used where the adapter has it) or de-indexed (three vertices per
    /// triangle carrying its id; the only way without `primitive_index`). Both give the
    /// same frame (`tests/gpu.rs` checks it), the indexed one sooner.
    pub fn new_with(
        scene: &Scene,
        ibl: Option<&Ibl>,
        width: u32,
        height: u32,
        indexed: bool,
    ) -> Result<Self> {
        Self::new_full(scene, ibl, (width, height), indexed, 1)
    }

    /// [`Self::new`] with `samples` per pixel: 1, or 4 (multisampled targets, resolved to
    /// the mean of each pixel's samples; see `msaa.rs`). Other counts, or 4 on an adapter
    /// without 4× Rgba32Float / R32Uint / Depth32Float targets, are one-line errors.
    pub fn new_msaa(
        scene: &Scene,
        ibl: Option<&Ibl>,
        width: u32,
        height: u32,
        samples: u32,
    ) -> Result<Self> {
        Self::new_full(scene, ibl, (width, height), true, samples)
    }

    fn new_full(
        scene: &Scene,
        ibl: Option<&Ibl>,
        (width, height): (u32, u32),
        indexed: bool,
        samples: u32,
    ) -> Result<Self> {
        check_samples(samples)?;
        crate::scene::validate_size(width, height).map_err(Error::invalid)?;
        if let Some(i) = ibl.filter(|i| i.settings().geometry != scene.geometry) {
            return Err(Error::invalid(format!(
                "the image light was prepared for geometry {}, the scene uses {}",
                i.settings().geometry.name(),
                scene.geometry.name()
            )));
        }
        let gpu = Gpu::new()?;
        if width > gpu.max_texture || height > gpu.max_texture {
            return Err(Error::invalid(format!(
                "image size {width}x{height}: the adapter's largest texture is {0}x{0}",
                gpu.max_texture
            )));
        }
        if samples > 1 && !gpu.msaa4 {
            return Err(Error::invalid(format!(
                "--msaa {samples}: the adapter {} has no 4x multisampled Rgba32Float, R32Uint and Depth32Float targets",
                gpu.adapter
            )));
        }
        if scene.has_blend() {
            // As the CPU (render::check_blend): blended layers are composited per pixel.
            if samples > 1 {
                return Err(Error::invalid(format!(
                    "--msaa {samples}: alpha-blended or transmissive materials are drawn without MSAA only (use --msaa 1)"
                )));
            }
            if !gpu.blend {
                return Err(Error::invalid(format!(
                    "the adapter {} has no dual-source blending into Rgba32Float, which alpha-blended and transmissive materials need (use --backend cpu)",
                    gpu.adapter
                )));
            }
        }
        let light = gpu.image_light(ibl)?;
        let buffers = gpu.scene_buffers(scene, ibl, (width, height), indexed);
        // All material textures, every level from the pool.
        let textures = gpu.material_textures(&scene.textures);
        let frame_layout = pipelines::frame_layout(&gpu.device);
        let bind_group = pipelines::frame_bind_group(&gpu.device, &frame_layout, &buffers, &light);
        let (material_layout, material_groups) = if buffers.textured {
            let (l, g) = pipelines::material_groups(&gpu, scene, &textures)?;
            (Some(l), g)
        } else {
            (None, Vec::new())
        };
        let two_sided = buffers.draws.iter().any(|d| d.double_sided);
        let bd = &buffers.blend_draws;
        let blend = (!bd.is_empty()).then(|| {
            let culled = bd.iter().any(|d| !d.double_sided);
            (culled, bd.iter().any(|d| d.double_sided))
        });
        let indexed = buffers.indices.is_some();
        let pipelines = Pipelines::new(
            &gpu,
            &frame_layout,
            material_layout.as_ref(),
            (two_sided, blend),
            indexed,
            samples,
        );
        let targets = Targets::new(&gpu, width, height, samples);
        let shadow_maps = buffers.shadows.map_count;
        // Finish the uploads before the first timed frame.
        gpu.wait("upload")?;
        Ok(Self {
            gpu,
            width,
            height,
            pipelines,
            drawables: Drawables {
                bind_group,
                material_groups,
                vertices: buffers.vertices,
                indices: buffers.indices,
                draws: buffers.draws,
                blend_indices: buffers.blend_indices,
                blend_draws: buffers.blend_draws,
            },
            textures,
            targets,
            shadow_maps,
            samples,
        })
    }

    /// The adapter's name and driver.
    pub fn adapter(&self) -> &str {
        &self.gpu.adapter
    }

    /// True when the geometry is drawn indexed (shared vertices).
    pub fn indexed(&self) -> bool {
        self.drawables.indices.is_some()
    }

    /// Shadow maps on the device (the CPU's, [`crate::shadow::prepare`]); 0 when shadows
    /// are off or no light casts one.
    pub fn shadow_maps(&self) -> u32 {
        self.shadow_maps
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
        readback::read_texture_level(&self.gpu, t, tex, level)
    }

    /// Draw the frame and read it back.
    pub fn render(&self) -> Result<GpuFrame> {
        let t0 = Instant::now();
        self.pipelines
            .draw_frame(&self.gpu, &self.drawables, &self.targets)?;
        let render_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        let (radiance, ids, sample_ids) =
            self.targets
                .read_frame(&self.gpu, self.width, self.height)?;
        let readback_ms = t1.elapsed().as_secs_f64() * 1e3;
        Ok(GpuFrame {
            width: self.width,
            height: self.height,
            radiance,
            ids,
            sample_ids,
            samples: self.samples,
            adapter: self.gpu.adapter.clone(),
            render_ms,
            readback_ms,
        })
    }
}

/// Samples per pixel the wgpu backend draws: 1 or 4 (the count Vulkan requires every
/// device to offer for colour and depth, and the one lavapipe has).
pub fn check_samples(samples: u32) -> Result<()> {
    match samples {
        1 | 4 => Ok(()),
        n => Err(Error::invalid(format!(
            "--msaa {n}: the wgpu backend renders 1 or 4 samples per pixel (use --backend cpu for {n})"
        ))),
    }
}

/// Render `scene` once on the GPU (opening the device and uploading everything first; use
/// [`GpuRenderer`] to render repeatedly).
pub fn render_gpu(scene: &Scene, ibl: Option<&Ibl>, width: u32, height: u32) -> Result<GpuFrame> {
    GpuRenderer::new(scene, ibl, width, height)?.render()
}
