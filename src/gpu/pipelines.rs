//! Bind groups, render pipelines and the render pass.
//!
//! Takes: the uploads of [`super::device`] (scene buffers, image light, material textures)
//! and the shader module. Produces: the bind-group layouts and groups (group 0 for the frame,
//! group 1 per material in textured scenes), the geometry pipelines (back faces culled, and
//! one without culling when a material is double-sided), the background pipeline, the
//! blend pass's pipelines (blended and transmissive materials, two-source blending), and
//! `draw_frame`, which records and runs the frame's render pass and the blend pass.
//!
//! Why here: these are the places where the binding numbers, vertex layouts and depth rules
//! of `pbr.wgsl` meet the Rust side; the depth conventions (reversed-Z, compare Greater for
//! geometry, Equal for the background, draw order = triangle-id order) are all in this file.

use super::device::{Gpu, IblTextures, SceneBuffers, storage_entry};
use super::pack::{
    Draw, PLAIN_ATTRIBUTES, TEXTURE_SLOTS, TEXTURED_ATTRIBUTES, TEXTURED_VERTEX_WORDS, VERTEX_WORDS,
};
use super::readback::{COLOR_FORMAT, DEPTH_FORMAT, ID_FORMAT, Targets};
use crate::error::{Error, Result};
use crate::scene::NO_TRIANGLE;
use crate::scene::Scene;
use crate::scene::slot;
use crate::texture::TextureSet;

/// The material textures' slots, in pbr.wgsl's group 1 order (texture `k` at binding `k`,
/// its sampler at `k + SLOTS`).
const SLOTS: u32 = TEXTURE_SLOTS as u32;

pub(super) fn texture_entry(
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

pub(super) fn sampler_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

/// Bind group entries from (binding, resource) pairs.
fn bind_entries<'a, const N: usize>(
    pairs: [(u32, wgpu::BindingResource<'a>); N],
) -> [wgpu::BindGroupEntry<'a>; N] {
    pairs.map(|(binding, resource)| wgpu::BindGroupEntry { binding, resource })
}

/// Group 0's layout: the frame uniform, MVPs, materials, lights, the image light's textures
/// and its two samplers, then the shadow maps' three buffers.
pub(super) fn frame_layout(dev: &wgpu::Device) -> wgpu::BindGroupLayout {
    let fv = wgpu::ShaderStages::FRAGMENT;
    dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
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
            storage_entry(10, fv, true),
            storage_entry(11, fv, true),
            storage_entry(12, fv, true),
        ],
    })
}

/// Group 0 itself, in [`frame_layout`].
pub(super) fn frame_bind_group(
    dev: &wgpu::Device,
    layout: &wgpu::BindGroupLayout,
    buffers: &SceneBuffers,
    light: &IblTextures,
) -> wgpu::BindGroup {
    let cube_view = |t: &wgpu::Texture| {
        t.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::Cube),
            ..Default::default()
        })
    };
    let (spec_view, irr_view) = (cube_view(&light.specular), cube_view(&light.irradiance));
    let rad_view = light.environment.create_view(&Default::default());
    let lut_view = light.dfg.create_view(&Default::default());
    use wgpu::BindingResource::{Sampler, TextureView};
    dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("pbr"),
        layout,
        entries: &bind_entries([
            (0, buffers.frame.as_entire_binding()),
            (1, buffers.mvps.as_entire_binding()),
            (2, buffers.materials.as_entire_binding()),
            (3, buffers.lights.as_entire_binding()),
            (4, TextureView(&spec_view)),
            (5, TextureView(&rad_view)),
            (6, TextureView(&irr_view)),
            (7, TextureView(&lut_view)),
            (8, Sampler(&light.cube_sampler)),
            (9, Sampler(&light.env_sampler)),
            (10, buffers.shadows.lights.as_entire_binding()),
            (11, buffers.shadows.maps.as_entire_binding()),
            (12, buffers.shadows.data.as_entire_binding()),
        ]),
    })
}

/// Group 1: one bind group per material holding its [`TEXTURE_SLOTS`] textures (base
/// colour, metallic-roughness, normal, occlusion, emissive, then the extensions'; an empty
/// slot binds the built-in white, or flat normal, texture) with each texture's own sampler.
/// Refused in one line where the adapter allows fewer sampled textures per stage than the
/// pipelines bind ([`super::pack::SAMPLED_TEXTURES`]).
pub(super) fn material_groups(
    gpu: &Gpu,
    scene: &Scene,
    textures: &[wgpu::Texture],
) -> Result<(wgpu::BindGroupLayout, Vec<wgpu::BindGroup>)> {
    let dev = &gpu.device;
    if gpu.max_sampled_textures < super::pack::SAMPLED_TEXTURES {
        return Err(Error::invalid(format!(
            "the adapter {} allows {} sampled textures per shader stage; textured scenes need {}",
            gpu.adapter,
            gpu.max_sampled_textures,
            super::pack::SAMPLED_TEXTURES
        )));
    }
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
        // Empty slots bind white (the normal maps: the flat normal); the shader ignores an
        // empty extension slot (pack::extension_mask), so its factor keeps its bits.
        let all = t.slots();
        let slots: [u32; TEXTURE_SLOTS] = std::array::from_fn(|k| {
            let flat = k == slot::NORMAL || k == slot::CLEARCOAT_NORMAL;
            all[k].unwrap_or(if flat { TextureSet::FLAT_NORMAL } else { white })
        });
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

/// The frame's pipelines.
pub(super) struct Pipelines {
    /// Back faces culled (single-sided materials).
    pub geometry: wgpu::RenderPipeline,
    /// No culling (double-sided materials); only when the scene has some.
    pub geometry_two_sided: Option<wgpu::RenderPipeline>,
    pub background: wgpu::RenderPipeline,
    /// The blend pass (back faces culled, and without culling when a blended material is
    /// double-sided); only when the scene blends something.
    pub blend: Option<wgpu::RenderPipeline>,
    pub blend_two_sided: Option<wgpu::RenderPipeline>,
}

/// The blend pass's one target: the radiance, C ← src0 + src1 · C (pbr_blend.wgsl); the
/// alpha channel (unread) is kept.
fn blend_target() -> [Option<wgpu::ColorTargetState>; 1] {
    let keep = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::Zero,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    };
    [Some(wgpu::ColorTargetState {
        format: COLOR_FORMAT,
        blend: Some(wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::Src1,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: keep,
        }),
        write_mask: wgpu::ColorWrites::ALL,
    })]
}

/// The two colour targets every pass writes: radiance and triangle id.
fn color_targets() -> [Option<wgpu::ColorTargetState>; 2] {
    [COLOR_FORMAT, ID_FORMAT].map(|format| {
        Some(wgpu::ColorTargetState {
            format,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })
    })
}

impl Pipelines {
    /// The pipelines over group 0 (`frame`) and, for textured scenes, group 1 (`material`);
    /// the culling-free geometry pipeline only when `two_sided`.
    /// `blend`: which blend pipelines the scene needs (culled, without culling), if any.
    pub fn new(
        gpu: &Gpu,
        frame: &wgpu::BindGroupLayout,
        material: Option<&wgpu::BindGroupLayout>,
        (two_sided, blend): (bool, Option<(bool, bool)>),
        indexed: bool,
        samples: u32,
    ) -> Self {
        let dev = &gpu.device;
        let shader = gpu.shader();
        let pipeline_layout = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("pbr"),
            bind_group_layouts: &[Some(frame)],
            immediate_size: 0,
        });
        let textured_layout = material.map(|ml| {
            dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("pbr textured"),
                bind_group_layouts: &[Some(frame), Some(ml)],
                immediate_size: 0,
            })
        });
        let geometry_layout = textured_layout.as_ref().unwrap_or(&pipeline_layout);
        let textured = textured_layout.is_some();
        let ms = multisample(samples);
        let geometry = |cull| {
            let mode = (textured, indexed, false);
            geometry_pipeline(dev, &shader, geometry_layout, mode, cull, ms)
        };
        let blend_shader = blend.map(|_| gpu.blend_shader());
        let blend_pipeline = |cull| {
            let shader = blend_shader.as_ref().expect("a blend shader");
            let mode = (textured, indexed, true);
            geometry_pipeline(dev, shader, geometry_layout, mode, cull, ms)
        };
        let (culled, uncull) = blend.unwrap_or((false, false));
        Self {
            geometry: geometry(Some(wgpu::Face::Back)),
            geometry_two_sided: two_sided.then(|| geometry(None)),
            background: background_pipeline(dev, &shader, &pipeline_layout, ms),
            blend: culled.then(|| blend_pipeline(Some(wgpu::Face::Back))),
            blend_two_sided: uncull.then(|| blend_pipeline(None)),
        }
    }
}

/// `samples` per pixel, every sample enabled, no alpha to coverage (1: the default state).
fn multisample(samples: u32) -> wgpu::MultisampleState {
    wgpu::MultisampleState {
        count: samples,
        mask: !0,
        alpha_to_coverage_enabled: false,
    }
}

/// The geometry pipeline: `vs_main`/`fs_main` on [`VERTEX_WORDS`]-word vertices, or
/// `vs_textured`/`fs_textured` on [`TEXTURED_VERTEX_WORDS`]-word ones (their `_indexed`
/// twins for indexed draws); depth compare Greater (reversed-Z, ties kept by the earlier
/// triangle), counter-clockwise front faces. `blend`: the blend pass's (`fs_blend` /
/// `fs_textured_blend` from the blend shader, the radiance target alone blended as
/// [`blend_target`], the depth tested against the opaque pass's and not written).
fn geometry_pipeline(
    dev: &wgpu::Device,
    shader: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    (textured, indexed, blend): (bool, bool, bool),
    cull: Option<wgpu::Face>,
    multisample: wgpu::MultisampleState,
) -> wgpu::RenderPipeline {
    let (vs, fs, stride, attributes): (_, _, _, &[wgpu::VertexAttribute]) =
        match (textured, indexed) {
            (true, false) => (
                "vs_textured",
                "fs_textured",
                TEXTURED_VERTEX_WORDS,
                &TEXTURED_ATTRIBUTES,
            ),
            (true, true) => (
                "vs_textured_indexed",
                "fs_textured_indexed",
                TEXTURED_VERTEX_WORDS,
                &TEXTURED_ATTRIBUTES,
            ),
            (false, false) => ("vs_main", "fs_main", VERTEX_WORDS, &PLAIN_ATTRIBUTES),
            (false, true) => ("vs_indexed", "fs_indexed", VERTEX_WORDS, &PLAIN_ATTRIBUTES),
        };
    let fs = match (blend, textured) {
        (false, _) => fs,
        (true, false) => "fs_blend",
        (true, true) => "fs_textured_blend",
    };
    let (opaque_targets, blend_targets) = (color_targets(), blend_target());
    let targets: &[Option<wgpu::ColorTargetState>] = if blend {
        &blend_targets
    } else {
        &opaque_targets
    };
    dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(fs),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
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
            depth_write_enabled: Some(!blend),
            depth_compare: Some(wgpu::CompareFunction::Greater),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample,
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some(fs),
            compilation_options: Default::default(),
            targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The background pipeline: a full-screen triangle at depth 0, compare Equal, no depth
/// writes, so only the pixels no triangle covered run `fs_background`.
fn background_pipeline(
    dev: &wgpu::Device,
    shader: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    multisample: wgpu::MultisampleState,
) -> wgpu::RenderPipeline {
    dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("background"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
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
        multisample,
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some("fs_background"),
            compilation_options: Default::default(),
            targets: &color_targets(),
        }),
        multiview_mask: None,
        cache: None,
    })
}

impl Pipelines {
    /// The blend pass, after the opaque one: the blended triangles back to front over the
    /// radiance target (loaded), depth-tested against the opaque depth (read only).
    fn blend_pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        d: &Drawables,
        ib: &wgpu::Buffer,
        (color, depth): (&wgpu::TextureView, &wgpu::TextureView),
    ) {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("blend"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: color,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Load,
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: Some(depth_attachment(depth, wgpu::LoadOp::Load)),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &d.bind_group, &[]);
        pass.set_vertex_buffer(0, d.vertices.slice(..));
        pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
        for draw in &d.blend_draws {
            let pipeline = if draw.double_sided {
                &self.blend_two_sided
            } else {
                &self.blend
            };
            let Some(pipeline) = pipeline else { continue };
            pass.set_pipeline(pipeline);
            if let Some(g) = d.material_groups.get(draw.material) {
                pass.set_bind_group(1, g, &[]);
            }
            pass.draw_indexed(draw.first..draw.first + draw.count, 0, 0..1);
        }
    }
}

/// The depth attachment, loaded (or cleared) by `load` and stored.
fn depth_attachment(
    view: &wgpu::TextureView,
    load: wgpu::LoadOp<f32>,
) -> wgpu::RenderPassDepthStencilAttachment<'_> {
    wgpu::RenderPassDepthStencilAttachment {
        view,
        depth_ops: Some(wgpu::Operations {
            load,
            store: wgpu::StoreOp::Store,
        }),
        stencil_ops: None,
    }
}

/// A colour attachment cleared to `clear` and stored.
fn attachment(view: &wgpu::TextureView, clear: wgpu::Color) -> wgpu::RenderPassColorAttachment<'_> {
    wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: wgpu::LoadOp::Clear(clear),
            store: wgpu::StoreOp::Store,
        },
    }
}

/// What one frame binds and draws: the frame's bind group, group 1 per material (its five
/// textures and samplers; textured scenes only), the vertex buffer and the draw list.
pub(super) struct Drawables {
    pub bind_group: wgpu::BindGroup,
    pub material_groups: Vec<wgpu::BindGroup>,
    pub vertices: wgpu::Buffer,
    /// Indexed draws' index buffer (u32), or `None` for de-indexed vertices.
    pub indices: Option<wgpu::Buffer>,
    pub draws: Vec<Draw>,
    /// The blend pass's index buffer and draws (empty: no blend pass).
    pub blend_indices: Option<wgpu::Buffer>,
    pub blend_draws: Vec<Draw>,
}

impl Pipelines {
    /// Record the frame's render pass (geometry draws in mesh order, then the background),
    /// submit it and wait until the GPU has finished.
    pub(super) fn draw_frame(&self, gpu: &Gpu, d: &Drawables, t: &Targets) -> Result<()> {
        let dev = &gpu.device;
        let color_view = t.color.create_view(&Default::default());
        let id_view = t.ids.create_view(&Default::default());
        let no_triangle = wgpu::Color {
            r: NO_TRIANGLE as f64,
            g: 0.0,
            b: 0.0,
            a: 0.0,
        };
        let mut enc = dev.create_command_encoder(&Default::default());
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("frame"),
                color_attachments: &[
                    Some(attachment(
                        t.ms.as_ref().map_or(&color_view, |m| &m.color),
                        wgpu::Color::TRANSPARENT,
                    )),
                    Some(attachment(
                        t.ms.as_ref().map_or(&id_view, |m| &m.ids),
                        no_triangle,
                    )),
                ],
                depth_stencil_attachment: Some(depth_attachment(
                    &t.depth,
                    wgpu::LoadOp::Clear(0.0),
                )),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &d.bind_group, &[]);
            pass.set_vertex_buffer(0, d.vertices.slice(..));
            if let Some(ib) = &d.indices {
                pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
            }
            for draw in &d.draws {
                let pipeline = match (&self.geometry_two_sided, draw.double_sided) {
                    (Some(two_sided), true) => two_sided,
                    _ => &self.geometry,
                };
                pass.set_pipeline(pipeline);
                if let Some(g) = d.material_groups.get(draw.material) {
                    pass.set_bind_group(1, g, &[]);
                }
                let range = draw.first..draw.first + draw.count;
                if d.indices.is_some() {
                    // One instance whose index is the draw's first triangle id (ranges are
                    // 3 indices per triangle, mesh-major; see pack::indexed_words).
                    let first_triangle = draw.first / 3;
                    pass.draw_indexed(range, 0, first_triangle..first_triangle + 1);
                } else {
                    pass.draw(range, 0..1);
                }
            }
            pass.set_pipeline(&self.background);
            pass.draw(0..3, 0..1);
        }
        if let Some(ib) = &d.blend_indices {
            self.blend_pass(&mut enc, d, ib, (&color_view, &t.depth));
        }
        gpu.queue.submit([enc.finish()]);
        gpu.wait("render")
    }
}
