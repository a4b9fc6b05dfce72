//! The CPU side of the layouts `pbr.wgsl` reads: scene data packed into plain words.
//!
//! Takes: a [`Scene`] and its prepared [`Ibl`] (and the frame size). Produces: the frame
//! uniform and the material rows as `[u32; 4]` rows (one WGSL `vec4` each), the lights and the
//! vertices (shared + indices, or de-indexed) as `u32` words, each mesh's vertex range and the draw calls over them,
//! the image light's cube levels, the DFG table and the meshes' MVPs — all as host memory, no
//! device involved, so everything here is testable without a GPU (see the tests below).
//!
//! Why a file of its own: these layouts are a contract with the WGSL. The row and word counts
//! are declared on both sides (`const NAME: u32 = <n>u;` in `pbr.wgsl`) and the `const _`
//! assertions at the end of this file read the WGSL's values out of [`SHADER`] at compile
//! time, so a layout changed on one side only does not build.

use crate::brdf::{BrdfParams, Geometry};
use crate::env::ibl::{DiffuseMode, Ibl};
use crate::error::{Error, Result};
use crate::scene::{EnvSource, LightKind, Scene};
use glam::{Mat3, Vec3};

/// The render targets' formats (here, below the device and the readback that both need
/// them).
pub(super) const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
pub(super) const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
pub(super) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// Every render target's format (all must support the sample count for multisampling).
pub(super) const TARGET_FORMATS: [wgpu::TextureFormat; 3] = [COLOR_FORMAT, ID_FORMAT, DEPTH_FORMAT];

/// The WGSL source of every pass (geometry, background, BRDF kernel): the layouts below
/// are what it reads.
pub const SHADER: &str = include_str!("pbr.wgsl");

/// [`SHADER`] with the fragment entry points of indexed draws (`pbr_indexed.wgsl`), which
/// read `@builtin(primitive_index)`: compiled only on adapters with
/// `PRIMITIVE_INDEX`, since the `enable` directive fails elsewhere.
pub const INDEXED_SHADER: &str = concat!(
    "enable primitive_index;\n",
    include_str!("pbr.wgsl"),
    include_str!("pbr_indexed.wgsl")
);

/// [`SHADER`] with the blend pass's fragment entry points (`pbr_blend.wgsl`), which write
/// two blend sources: compiled only on adapters with `DUAL_SOURCE_BLENDING`.
pub const BLEND_SHADER: &str = concat!(
    "enable dual_source_blending;\n",
    include_str!("pbr.wgsl"),
    include_str!("pbr_blend.wgsl")
);

/// One WGSL `vec4<f32>` or `vec4<u32>` of a uniform or storage struct, as four words.
pub(super) type Row = [u32; 4];

/// A cube as uploaded: its level-0 face size and `levels[m][face][j·n + i]`.
pub(super) type CubeData = (u32, Vec<[Vec<Vec3>; 6]>);

/// A 1×1 cube of one colour (uniform environments and unused bindings).
pub(super) fn constant_cube(c: Vec3) -> Vec<[Vec<Vec3>; 6]> {
    vec![std::array::from_fn(|_| vec![c])]
}

/// The levels `range` of a [`crate::env::cubemap::CubeMips`] as interior texels, checking
/// that the sizes halve (a GPU mip chain).
pub(super) fn cube_levels(
    what: &str,
    cube: &crate::env::cubemap::CubeMips<crate::env::ibl::CubeTexel>,
    count: usize,
) -> Result<CubeData> {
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

/// The image light's two cubes: (prefiltered specular with all its levels, irradiance).
/// Without a cube (a uniform environment) both are 1×1: prefiltered = background = L,
/// irradiance = π·L; without an image light both are black.
pub(super) fn image_light_cubes(ibl: Option<&Ibl>) -> Result<(CubeData, CubeData)> {
    let zero = constant_cube(Vec3::ZERO);
    match ibl {
        Some(i) => match i.cubes() {
            Some(c) => {
                let spec = cube_levels("prefiltered specular", &c.specular, usize::MAX)?;
                let irr = match (&c.irradiance, &i.settings().diffuse) {
                    (Some(irr), DiffuseMode::Cubemap) => cube_levels("irradiance", irr, 1)?,
                    _ => (1, zero),
                };
                Ok((spec, irr))
            }
            None => {
                let l = i.background(Vec3::Z);
                Ok((
                    (1, constant_cube(l)),
                    (1, constant_cube(i.irradiance(Vec3::Z))),
                ))
            }
        },
        None => Ok(((1, zero.clone()), (1, zero))),
    }
}

/// The DFG table as (size, row-major (A, B) pairs), or a 1×1 zero table without an image
/// light.
pub(super) fn dfg_words(ibl: Option<&Ibl>) -> (u32, Vec<f32>) {
    match ibl {
        Some(i) => {
            let lut = i.lut();
            let w: Vec<f32> = lut.ab.iter().flatten().copied().collect();
            (lut.size as u32, w)
        }
        None => (1, vec![0.0, 0.0]),
    }
}

/// Bytes per row of a readback buffer: `bytes` rounded up to wgpu's copy alignment.
pub(super) fn padded_row(bytes: u32) -> u32 {
    bytes.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

pub(super) fn v4(v: Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

/// SH9 coefficients in pbr.wgsl's `FrameU.sh`.
pub(super) const SH_COEFFS: usize = 9;
/// Rows of pbr.wgsl's `FrameU`: seven named rows, then the SH9 coefficients.
pub(super) const FRAME_ROWS: usize = 7 + SH_COEFFS;

/// The frame uniform (`FrameU` in pbr.wgsl), as 4-float rows.
pub(super) fn frame_uniform(scene: &Scene, ibl: Option<&Ibl>, width: u32, height: u32) -> Vec<Row> {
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
        geometry_code(scene.geometry),
        // pbr.wgsl's ibl_shade: 0 dominant, 1 reflect (the mirror direction), 2 centroid.
        ibl.map_or(0, |i| match i.settings().direction {
            crate::scene::IblDirection::Dominant => 0,
            crate::scene::IblDirection::Reflect => 1,
            crate::scene::IblDirection::Centroid => 2,
        }),
    ]);
    for k in 0..SH_COEFFS {
        let c = ibl.map_or(Vec3::ZERO, |i| i.sh().c[k]);
        rows.push(f(v4(c, 0.0)));
    }
    rows
}

/// pbr.wgsl's `GEOMETRY_*` code of a geometry term (`FrameU.flags2.z`, `BrdfCase.alpha_k.z`).
pub(super) fn geometry_code(g: Geometry) -> u32 {
    match g {
        Geometry::SchlickGgx => 0,
        Geometry::Smith => 1,
        Geometry::SmithCorrelated => 2,
    }
}

/// Each mesh's `projection(aspect) · view() · transform`, column-major (pbr.wgsl's `mvps`);
/// one zero matrix when there are no meshes (a storage buffer cannot be empty).
pub(super) fn mesh_mvps(scene: &Scene, width: u32, height: u32) -> Vec<[f32; 16]> {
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
    mvps
}

/// Texture slots per material: the five core ones (base colour, metallic-roughness, normal,
/// occlusion, emissive), then the material extensions' the WGSL reads (clearcoat R,
/// clearcoatRoughness G, clearcoatNormal, sheenColor, specular A, specularColor): the first
/// [`TEXTURE_SLOTS`] of [`crate::scene::slot`], in its order. pbr.wgsl's group 1 binds
/// texture `k` at binding `k` and its sampler at `k + TEXTURE_SLOTS`, and `Material` holds
/// two uv-transform rows per slot. With group 0's four textures and two samplers that is
/// 18 sampled textures and 16 samplers per fragment stage: past WebGPU's default 16
/// sampled textures, so the device is opened with the adapter's own limits (lavapipe's
/// are far higher) and an adapter below 18 is refused in one line.
pub(super) const TEXTURE_SLOTS: usize = crate::scene::slot::COUNT;
/// Sampled textures per fragment stage of the textured pipelines (group 0's four and the
/// material's).
pub(super) const SAMPLED_TEXTURES: u32 = 4 + TEXTURE_SLOTS as u32;
/// Rows (4 words) per material in pbr.wgsl's `Material`: six named rows, two per slot, then
/// the specular row (KHR_materials_ior / _specular), the clear-coat row, the sheen row, four
/// rows of the sheen's albedo table, two rows the extension textures need (the
/// specular colour and unclamped F0; the coat's normal scale and roughness factor), and
/// four of KHR_materials_transmission / _volume (see [`material_rows`]).
pub(super) const MATERIAL_ROWS: usize = 19 + 2 * TEXTURE_SLOTS;

/// `Material.flags.w`: bit `k` set when texture slot `k` (an extension slot,
/// [`crate::scene::slot::CLEARCOAT`] …) is bound to a texture of the material's, so that a
/// material without one keeps the values (and bits) of its factors.
pub(super) fn extension_mask(m: &crate::scene::Material) -> u32 {
    m.textures.slots()[..TEXTURE_SLOTS]
        .iter()
        .enumerate()
        .skip(crate::scene::slot::CLEARCOAT)
        .filter(|(_, t)| t.is_some())
        .fold(0, |acc, (k, _)| acc | 1 << k)
}

pub(super) fn material_rows(scene: &Scene) -> Vec<Row> {
    let f = |a: [f32; 4]| a.map(f32::to_bits);
    let mut rows = Vec::new();
    for m in &scene.materials {
        let p = BrdfParams::from_material(m);
        // KHR_materials_transmission: the Lambert lobe keeps 1 − t (shade's MaterialTable).
        let tw = crate::brdf::transmission::weight(m);
        rows.push(f(v4(p.f0, p.f90)));
        rows.push(f(v4(p.diffuse * (1.0 - tw), p.roughness)));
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
            extension_mask(m),
        ]);
        // Per texture slot, the uv transform (KHR_texture_transform): the 2×2 matrix's
        // columns, then the translation and the texture coordinate set (0 or 1).
        for (a, &set) in m
            .uv_transforms
            .iter()
            .zip(&m.tex_coords)
            .take(TEXTURE_SLOTS)
        {
            let (c0, c1, t) = (a.matrix2.x_axis, a.matrix2.y_axis, a.translation);
            rows.push(f([c0.x, c0.y, c1.x, c1.y]));
            rows.push(f([t.x, t.y, set as f32, 0.0]));
        }
        rows.push(f(v4(crate::brdf::dielectric_f0(m), m.specular)));
        let coat = BrdfParams::coat(m.clearcoat_roughness);
        let cc = if m.clearcoat > 0.0 {
            m.clearcoat.min(1.0)
        } else {
            0.0
        };
        rows.push(f([cc, coat.roughness, coat.alpha, 0.0]));
        let sheen = crate::brdf::sheen::has_sheen(m);
        let sc = if sheen { m.sheen_color } else { Vec3::ZERO };
        rows.push(f(v4(
            sc,
            crate::brdf::sheen::sheen_alpha(m.sheen_roughness),
        )));
        let e = if sheen {
            crate::brdf::sheen::sheen_albedo_nodes(m.sheen_roughness)
        } else {
            [0.0; crate::brdf::sheen::SHEEN_NODES]
        };
        for r in e.chunks(4) {
            rows.push(f([r[0], r[1], r[2], r[3]]));
        }
        // What the extension textures multiply: specularColorFactor beside the F0 before
        // it (brdf::dielectric_f0_with's parts), the coat normal map's scale and the
        // coat's roughness factor (clamped after the texel, as BrdfParams::coat).
        rows.push(f(v4(
            m.specular_color,
            crate::brdf::ior_or_reflectance_f0(m),
        )));
        rows.push(f([
            m.clearcoat_normal_scale,
            m.clearcoat_roughness,
            0.0,
            0.0,
        ]));
        // Transmission (brdf::transmission): t · A and t; the transmitted share's Fresnel
        // F0_d, f90_d; the volume (attenuation colour, distance) and thickness, then
        // whether the material covers fully (transmissive but not alpha-blended: alpha 1,
        // as render.rs's `transmit_opaque`) and the sheen roughness factor.
        rows.push(f(v4(crate::brdf::transmission::tint(m), tw)));
        let (tf0, tf90) = crate::brdf::transmission::dielectric_fresnel(m);
        rows.push(f(v4(tf0, tf90)));
        rows.push(f(v4(m.attenuation_color, m.attenuation_distance)));
        let covers = tw > 0.0 && !m.blend;
        rows.push(f([
            m.thickness,
            covers as u32 as f32,
            m.sheen_roughness,
            0.0,
        ]));
    }
    if rows.is_empty() {
        rows.resize(MATERIAL_ROWS, [0; 4]);
    }
    rows
}

/// Words per light in pbr.wgsl's `Light`: kind, range and the cone (4), then position,
/// direction and radiance (a `vec4` each).
pub(super) const LIGHT_WORDS: usize = 4 + 3 * 4;

/// Lights as pbr.wgsl's `Light` ([`LIGHT_WORDS`] words each).
pub(super) fn light_words(scene: &Scene) -> Vec<u32> {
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
        out.resize(LIGHT_WORDS, 0);
    }
    out
}

/// Vertex stride in 32-bit words: position (3), normal (3), triangle (1), mesh + material (2).
pub(super) const VERTEX_WORDS: usize = 9;
/// Textured scenes add uv (2), the world tangent with its sign (4), the vertex colour (3)
/// and the uv of texture coordinate set 1 (2).
pub(super) const TEXTURED_VERTEX_WORDS: usize = VERTEX_WORDS + 11;

/// The vertex attributes of [`VERTEX_WORDS`]-word vertices (pbr.wgsl's `VertexIn`).
pub(super) const PLAIN_ATTRIBUTES: [wgpu::VertexAttribute; 4] = wgpu::vertex_attr_array![
    0 => Float32x3, 1 => Float32x3, 2 => Uint32, 3 => Uint32x2
];
/// The vertex attributes of [`TEXTURED_VERTEX_WORDS`]-word vertices (`TexVertexIn`).
pub(super) const TEXTURED_ATTRIBUTES: [wgpu::VertexAttribute; 8] = wgpu::vertex_attr_array![
    0 => Float32x3, 1 => Float32x3, 2 => Uint32, 3 => Uint32x2,
    4 => Float32x2, 5 => Float32x4, 6 => Float32x3, 7 => Float32x2
];

/// One vertex's words: position, world normal, `triangle`, mesh and material, then (when
/// `textured`) uv, world tangent with its sign and colour.
fn push_vertex(
    out: &mut Vec<u32>,
    mesh: &crate::scene::Mesh,
    mi: usize,
    v: usize,
    frame: (&Mat3, &Mat3),
    triangle: u32,
    textured: bool,
) {
    let (nm, tm) = frame;
    let p = mesh.positions[v];
    let n = (*nm * mesh.normals[v]).normalize_or_zero();
    out.extend([p.x, p.y, p.z, n.x, n.y, n.z].map(f32::to_bits));
    out.extend([triangle, mi as u32, mesh.material]);
    if textured {
        let uv = mesh.uvs.get(v).copied().unwrap_or_default();
        let t = mesh.tangents.get(v).copied().unwrap_or_default();
        let tw = (*tm * t.truncate()).normalize_or_zero();
        out.extend([uv.x, uv.y, tw.x, tw.y, tw.z, t.w].map(f32::to_bits));
        let c = mesh.colors.get(v).copied().unwrap_or(Vec3::ONE);
        out.extend([c.x, c.y, c.z].map(f32::to_bits));
        let uv1 = mesh.uvs1.get(v).copied().unwrap_or_default();
        out.extend([uv1.x, uv1.y].map(f32::to_bits));
    }
}

fn vertex_stride(textured: bool) -> usize {
    if textured {
        TEXTURED_VERTEX_WORDS
    } else {
        VERTEX_WORDS
    }
}

/// De-indexed vertices (see the module doc), `textured` adding uvs and world tangents
/// (zeros where a mesh has none), and each mesh's first vertex and vertex count.
pub(super) fn vertex_words(scene: &Scene, textured: bool) -> (Vec<u32>, Vec<(u32, u32)>) {
    let stride = vertex_stride(textured);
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
                push_vertex(&mut out, mesh, mi, v as usize, (&nm, &tm), id, textured);
            }
            id += 1;
        }
        ranges.push((first, (out.len() / stride) as u32 - first));
    }
    (out, ranges)
}

/// Shared vertices for indexed draws: each mesh's vertices once (the same words as
/// [`vertex_words`], with `triangle` = 0: the shader takes the id from the draw and
/// `primitive_index`), the index list with every mesh's indices offset to its first vertex,
/// and each mesh's first index and index count — the same numbers as [`vertex_words`]'
/// ranges (3 per triangle, mesh-major), so [`draws`] and the triangle ids (first index / 3)
/// are shared by both paths. `spheres`: 583 k de-indexed vertices become 97 k.
pub(super) fn indexed_words(
    scene: &Scene,
    textured: bool,
) -> (Vec<u32>, Vec<u32>, Vec<(u32, u32)>) {
    let stride = vertex_stride(textured);
    let verts: usize = scene.meshes.iter().map(|m| m.positions.len()).sum();
    let mut out = Vec::with_capacity(verts * stride);
    let mut indices = Vec::with_capacity(scene.triangle_count() * 3);
    let mut ranges = Vec::with_capacity(scene.meshes.len());
    for (mi, mesh) in scene.meshes.iter().enumerate() {
        let base = (out.len() / stride) as u32;
        let nm: Mat3 = mesh.normal_matrix();
        let tm = Mat3::from_mat4(mesh.transform);
        for v in 0..mesh.positions.len() {
            push_vertex(&mut out, mesh, mi, v, (&nm, &tm), 0, textured);
        }
        let first = indices.len() as u32;
        indices.extend(mesh.indices.iter().flatten().map(|&i| base + i));
        ranges.push((first, indices.len() as u32 - first));
    }
    (out, indices, ranges)
}

/// A run of consecutive meshes drawn with one pipeline and one material bind group.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Draw {
    pub first: u32,
    pub count: u32,
    /// Index into `GpuRenderer::material_groups` (textured scenes), else 0.
    pub material: usize,
    /// No back-face culling (a double-sided material).
    pub double_sided: bool,
}

/// Draw calls for `ranges` in mesh order (so draw order stays triangle-id order, which the
/// depth test's tie rule needs): consecutive meshes that share a pipeline and (when
/// `textured`) a material are merged into one call. Meshes of alpha-blended or transmissive
/// materials ([`crate::scene::Material::is_blended`]) are left out: [`blend_draws`] draws
/// them after the opaque pass, as the rasterizer leaves them out of its depth buffer.
pub(super) fn draws(scene: &Scene, ranges: &[(u32, u32)], textured: bool) -> Vec<Draw> {
    let mut out: Vec<Draw> = Vec::new();
    for (mesh, &(first, count)) in scene.meshes.iter().zip(ranges) {
        let m = mesh.material as usize;
        let blended = scene.materials.get(m).is_some_and(|m| m.is_blended());
        if count == 0 || blended {
            continue;
        }
        push_draw(&mut out, draw_of(scene, m, first, count, textured));
    }
    out
}

/// A draw of `count` vertices (or indices) from `first` with material `m`'s pipeline and
/// (when `textured`) bind group.
fn draw_of(scene: &Scene, m: usize, first: u32, count: u32, textured: bool) -> Draw {
    Draw {
        first,
        count,
        material: if textured { m } else { 0 },
        double_sided: scene.materials.get(m).is_some_and(|m| m.double_sided),
    }
}

/// Append `d`, merged into the last draw when it continues it with the same pipeline and
/// material.
fn push_draw(out: &mut Vec<Draw>, d: Draw) {
    match out.last_mut() {
        Some(last)
            if last.material == d.material
                && last.double_sided == d.double_sided
                && last.first + last.count == d.first =>
        {
            last.count += d.count
        }
        _ => out.push(d),
    }
}

/// The blended triangles' draws: every triangle of a mesh whose material is
/// [`crate::scene::Material::is_blended`], sorted back to front by its view-space depth
/// ([`blend_key`]; ties: the lower triangle id first, as the rasterizer's per-pixel sort
/// puts it behind), as an index list into the vertex buffer (`indexed`: the shared
/// vertices of [`indexed_words`]; else the de-indexed ones of [`vertex_words`]), and the
/// draw calls over it — runs of consecutive triangles sharing a pipeline and (when
/// `textured`) a material. The camera does not move between frames, so the order is
/// computed once, at upload.
pub(super) fn blend_draws(scene: &Scene, indexed: bool, textured: bool) -> (Vec<u32>, Vec<Draw>) {
    let view = scene.camera.view();
    // (depth, triangle id, material, the three vertex indices)
    let mut tris: Vec<(f32, u32, usize, [u32; 3])> = Vec::new();
    let (mut base, mut id) = (0u32, 0u32);
    for mesh in &scene.meshes {
        let m = mesh.material as usize;
        let blended = scene.materials.get(m).is_some_and(|m| m.is_blended());
        if blended {
            let mv = view * mesh.transform;
            for (t, idx) in mesh.indices.iter().enumerate() {
                let p = idx.map(|v| mv.transform_point3(mesh.positions[v as usize]));
                let v = if indexed {
                    idx.map(|v| base + v)
                } else {
                    std::array::from_fn(|c| base + 3 * t as u32 + c as u32)
                };
                tris.push((blend_key(p), id + t as u32, m, v));
            }
        }
        id += mesh.indices.len() as u32;
        base += if indexed {
            mesh.positions.len() as u32
        } else {
            3 * mesh.indices.len() as u32
        };
    }
    // Farthest first; equal depths in triangle-id order.
    tris.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut indices = Vec::with_capacity(3 * tris.len());
    let mut out = Vec::new();
    for (_, _, m, v) in tris {
        push_draw(
            &mut out,
            draw_of(scene, m, indices.len() as u32, 3, textured),
        );
        indices.extend(v);
    }
    (indices, out)
}

/// The sort key of a blended triangle from its view-space corners (the eye at the
/// origin): the distance from the eye to its centroid. Measured against the CPU's exact
/// per-pixel order on tests/gpu.rs's blended ball (256×144, mean FLIP): centroid distance
/// 0.00039, centroid depth along the view axis 0.00041, nearest corner's depth 0.00054,
/// farthest corner's 0.00102.
fn blend_key(p: [Vec3; 3]) -> f32 {
    ((p[0] + p[1] + p[2]) / 3.0).length()
}

// ---- the layouts against pbr.wgsl, checked at compile time

/// The value of the WGSL declaration `const NAME: u32 = <digits>u;` (at the start of a
/// line, spelled exactly so) in `src`, evaluated by the compiler when used in a const.
/// Panics — a compile error in a const — when `src` has no such declaration.
pub(super) const fn wgsl_const(src: &str, name: &str) -> u32 {
    const fn at(s: &[u8], i: usize, p: &[u8]) -> bool {
        if i + p.len() > s.len() {
            return false;
        }
        let mut k = 0;
        while k < p.len() {
            if s[i + k] != p[k] {
                return false;
            }
            k += 1;
        }
        true
    }
    let (s, n) = (src.as_bytes(), name.as_bytes());
    let (head, ty) = (b"const ".as_slice(), b": u32 = ".as_slice());
    let mut i = 0;
    while i < s.len() {
        if (i == 0 || s[i - 1] == b'\n')
            && at(s, i, head)
            && at(s, i + head.len(), n)
            && at(s, i + head.len() + n.len(), ty)
        {
            let start = i + head.len() + n.len() + ty.len();
            let (mut j, mut value) = (start, 0u32);
            while j < s.len() && s[j].is_ascii_digit() {
                value = value * 10 + (s[j] - b'0') as u32;
                j += 1;
            }
            assert!(
                j > start && at(s, j, b"u;"),
                "a WGSL u32 constant is not spelled `<digits>u;`"
            );
            return value;
        }
        i += 1;
    }
    panic!("the WGSL has no `const NAME: u32 = <digits>u;` for a name asserted in gpu/pack.rs")
}

/// The byte length of a vertex described by `attributes` (packed, in order).
const fn attributes_end(attributes: &[wgpu::VertexAttribute]) -> usize {
    let last = attributes[attributes.len() - 1];
    (last.offset + last.format.size()) as usize
}

/// Bytes of one WGSL `vec4` (a row).
const VEC4_BYTES: usize = 16;

// The counts pbr.wgsl declares are the ones packed here.
const _: () = assert!(wgsl_const(SHADER, "SH_COEFFS") as usize == SH_COEFFS);
const _: () = assert!(wgsl_const(SHADER, "FRAME_ROWS") as usize == FRAME_ROWS);
const _: () = assert!(wgsl_const(SHADER, "TEXTURE_SLOTS") as usize == TEXTURE_SLOTS);
const _: () = assert!(wgsl_const(SHADER, "MATERIAL_ROWS") as usize == MATERIAL_ROWS);
const _: () = assert!(wgsl_const(SHADER, "LIGHT_WORDS") as usize == LIGHT_WORDS);
const _: () = assert!(wgsl_const(SHADER, "VERTEX_WORDS") as usize == VERTEX_WORDS);
const _: () =
    assert!(wgsl_const(SHADER, "TEXTURED_VERTEX_WORDS") as usize == TEXTURED_VERTEX_WORDS);

// Byte sizes: what is uploaded per item is what the WGSL struct occupies.
// FrameU and Material are vec4s and vec4 arrays only: 16 bytes per row, no padding.
const _: () = assert!(std::mem::size_of::<Row>() == VEC4_BYTES);
const _: () = assert!(
    std::mem::size_of::<Row>() * FRAME_ROWS
        == VEC4_BYTES * wgsl_const(SHADER, "FRAME_ROWS") as usize
);
const _: () = assert!(
    std::mem::size_of::<Row>() * MATERIAL_ROWS
        == VEC4_BYTES * wgsl_const(SHADER, "MATERIAL_ROWS") as usize
);
// Light: four scalars then three vec4s; its size is a multiple of its 16-byte alignment, so
// the storage array's stride is exactly LIGHT_WORDS words.
const _: () = assert!(
    std::mem::size_of::<u32>() * LIGHT_WORDS == 4 * wgsl_const(SHADER, "LIGHT_WORDS") as usize
        && (std::mem::size_of::<u32>() * LIGHT_WORDS).is_multiple_of(VEC4_BYTES)
);
// mvps: one mat4x4<f32> (64 bytes) per mesh.
const _: () = assert!(std::mem::size_of::<[f32; 16]>() == 4 * VEC4_BYTES);
// The vertex attributes end exactly at the stride the vertices are packed with.
const _: () = assert!(attributes_end(&PLAIN_ATTRIBUTES) == 4 * VERTEX_WORDS);
const _: () = assert!(attributes_end(&TEXTURED_ATTRIBUTES) == 4 * TEXTURED_VERTEX_WORDS);

/// The RGB of each 4-word RGBA f32 texel.
pub(super) fn rgb_of_rgba(words: &[u32]) -> Vec<Vec3> {
    words
        .chunks_exact(4)
        .map(|c| {
            Vec3::new(
                f32::from_bits(c[0]),
                f32::from_bits(c[1]),
                f32::from_bits(c[2]),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(name: &str) -> Scene {
        crate::scene::load(name).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    /// The words of vertex `k` of a `stride`-word buffer.
    fn vertex(words: &[u32], stride: usize, k: usize) -> &[u32] {
        &words[k * stride..(k + 1) * stride]
    }

    /// The word at attribute `a`'s offset (plus `c` components) of one vertex.
    fn attr(v: &[u32], a: &wgpu::VertexAttribute, c: usize) -> u32 {
        v[a.offset as usize / 4 + c]
    }

    #[test]
    fn wgsl_const_reads_the_declarations() {
        assert_eq!(wgsl_const(SHADER, "MATERIAL_ROWS"), 47);
        assert_eq!(wgsl_const(SHADER, "VERTEX_WORDS"), 9);
        assert_eq!(wgsl_const(SHADER, "TEXTURED_VERTEX_WORDS"), 20);
        let src = "// const A: u32 = 1u;\nconst AB: u32 = 2u;\nconst A: u32 = 30u;\n";
        assert_eq!(wgsl_const(src, "A"), 30, "not a comment, not a longer name");
        assert_eq!(wgsl_const(src, "AB"), 2);
    }

    #[test]
    #[should_panic(expected = "no `const NAME")]
    fn wgsl_const_refuses_a_suffix() {
        wgsl_const("const TEXTURED_VERTEX_WORDS: u32 = 18u;\n", "VERTEX_WORDS");
    }

    #[test]
    #[should_panic(expected = "not spelled")]
    fn wgsl_const_refuses_an_abstract_literal() {
        wgsl_const("const N: u32 = 18;\n", "N");
    }

    /// Indexed vertices through their indices are the de-indexed vertices, word for word
    /// except the triangle id (which indexed draws take from the draw and primitive_index),
    /// and both share the ranges, so the draws and first-triangle ids are the same.
    #[test]
    fn indexed_words_resolve_to_the_de_indexed_vertices() {
        let s = scene("spheres");
        for textured in [false, true] {
            let stride = vertex_stride(textured);
            let (de, de_ranges) = vertex_words(&s, textured);
            let (shared, indices, ranges) = indexed_words(&s, textured);
            assert_eq!(ranges, de_ranges);
            assert_eq!(indices.len(), s.triangle_count() * 3);
            let tri = PLAIN_ATTRIBUTES[2].offset as usize / 4;
            assert!(shared.len() < de.len() / 3, "vertices are shared");
            for (k, &i) in indices.iter().enumerate() {
                let a = vertex(&shared, stride, i as usize);
                let b = vertex(&de, stride, k);
                assert_eq!(b[tri], k as u32 / 3);
                for w in (0..stride).filter(|&w| w != tri) {
                    assert_eq!(a[w], b[w], "index {k} word {w}");
                }
            }
        }
    }

    #[test]
    fn vertex_words_de_index_every_triangle_in_mesh_order() {
        let mut s = scene("spheres");
        assert!(s.meshes.len() > 1);
        // Mesh index and material index differ, so a swap of the two words shows.
        let n = s.materials.len() as u32;
        for (k, m) in s.meshes.iter_mut().enumerate() {
            m.material = (7 * k as u32 + 3) % n;
        }
        let (words, ranges) = vertex_words(&s, false);
        assert_eq!(words.len(), s.triangle_count() * 3 * VERTEX_WORDS);
        assert_eq!(ranges.len(), s.meshes.len());
        let [pos, nrm, tri, mm] = &PLAIN_ATTRIBUTES;
        let (mut next, mut id) = (0u32, 0u32);
        for (mi, (mesh, &(first, count))) in s.meshes.iter().zip(&ranges).enumerate() {
            assert_eq!((first, count), (next, 3 * mesh.indices.len() as u32));
            next += count;
            let nm = mesh.normal_matrix();
            for (t, idx) in mesh.indices.iter().enumerate() {
                for (c, &vi) in idx.iter().enumerate() {
                    let v = vertex(&words, VERTEX_WORDS, (first as usize) + 3 * t + c);
                    let p = mesh.positions[vi as usize].to_array();
                    let n = (nm * mesh.normals[vi as usize]).normalize_or_zero();
                    for k in 0..3 {
                        assert_eq!(attr(v, pos, k), p[k].to_bits());
                        assert_eq!(attr(v, nrm, k), n[k].to_bits());
                    }
                    assert_eq!(attr(v, tri, 0), id, "global triangle id, mesh-major");
                    assert_eq!([attr(v, mm, 0), attr(v, mm, 1)], [mi as u32, mesh.material]);
                }
                id += 1;
            }
        }
        assert_eq!(id as usize, s.triangle_count());
    }

    #[test]
    fn textured_vertices_carry_uv_tangent_and_colour() {
        let mut s = scene("textured");
        // A mesh without tangents or colours gets zeros and white.
        s.meshes[0].tangents.clear();
        s.meshes[0].colors.clear();
        s.meshes[1].colors = vec![Vec3::new(0.25, 0.5, 0.75); s.meshes[1].positions.len()];
        let (words, ranges) = vertex_words(&s, true);
        assert_eq!(words.len(), s.triangle_count() * 3 * TEXTURED_VERTEX_WORDS);
        let (plain, _) = vertex_words(&s, false);
        let [_, _, _, _, uv, tan, col, _] = &TEXTURED_ATTRIBUTES;
        for (mesh, &(first, _)) in s.meshes.iter().zip(&ranges) {
            let tm = Mat3::from_mat4(mesh.transform);
            for (t, idx) in mesh.indices.iter().enumerate() {
                for (c, &vi) in idx.iter().enumerate() {
                    let k = first as usize + 3 * t + c;
                    let v = vertex(&words, TEXTURED_VERTEX_WORDS, k);
                    // The first VERTEX_WORDS words are the untextured vertex.
                    assert_eq!(&v[..VERTEX_WORDS], vertex(&plain, VERTEX_WORDS, k));
                    let u = mesh.uvs[vi as usize];
                    assert_eq!(
                        [attr(v, uv, 0), attr(v, uv, 1)],
                        [u.x.to_bits(), u.y.to_bits()]
                    );
                    let (tw, w) = match mesh.tangents.get(vi as usize) {
                        Some(t4) => ((tm * t4.truncate()).normalize_or_zero(), t4.w),
                        None => (Vec3::ZERO, 0.0),
                    };
                    let want = [tw.x, tw.y, tw.z, w].map(f32::to_bits);
                    assert_eq!(std::array::from_fn(|j| attr(v, tan, j)), want);
                    let rgb = mesh.colors.get(vi as usize).copied().unwrap_or(Vec3::ONE);
                    assert_eq!(
                        std::array::from_fn(|j| attr(v, col, j)),
                        rgb.to_array().map(f32::to_bits)
                    );
                }
            }
        }
        assert!(
            !s.meshes[1].tangents.is_empty(),
            "the test must see real tangents too"
        );
    }

    #[test]
    fn material_rows_hold_the_brdf_params_bit_for_bit() {
        let mut s = scene("spheres");
        s.materials[1].double_sided = true;
        s.materials[1].alpha_cutoff = Some(0.375);
        s.materials[1].alpha = 0.625;
        s.materials[2].emissive = Vec3::new(1.5, 2.5, 3.5);
        s.materials[2].uv_transforms[3] = glam::Affine2::from_scale_angle_translation(
            glam::Vec2::new(2.0, 3.0),
            0.5,
            glam::Vec2::new(0.25, -0.75),
        );
        // Extension slots with a texture set their bit; the core slots do not.
        s.materials[1].textures.clearcoat = Some(0);
        s.materials[1].textures.specular_color = Some(0);
        s.materials[1].textures.transmission = Some(0);
        s.materials[1].textures.base_color = Some(0);
        s.materials[3].transmission = 0.75;
        s.materials[3].thickness = 0.5;
        s.materials[3].attenuation_color = Vec3::new(0.5, 0.25, 0.125);
        s.materials[3].attenuation_distance = 2.0;
        let rows = material_rows(&s);
        assert_eq!(rows.len(), s.materials.len() * MATERIAL_ROWS);
        assert_eq!(rows[MATERIAL_ROWS + 5][3], 1 << 5 | 1 << 10 | 1 << 11);
        assert_eq!(rows[5][3], 0);
        let bits = |a: [f32; 4]| a.map(f32::to_bits);
        for (m, r) in s.materials.iter().zip(rows.chunks_exact(MATERIAL_ROWS)) {
            let p = BrdfParams::from_material(m);
            assert_eq!(r[0], bits([p.f0.x, p.f0.y, p.f0.z, p.f90]), "{}", m.name);
            // The Lambert lobe keeps 1 − t.
            let d = p.diffuse * (1.0 - crate::brdf::transmission::weight(m));
            assert_eq!(r[1], bits([d.x, d.y, d.z, p.roughness]));
            assert_eq!(
                r[2],
                bits([m.emissive.x, m.emissive.y, m.emissive.z, p.alpha])
            );
            let b = m.base_color;
            assert_eq!(r[3], bits([b.x, b.y, b.z, m.metallic]));
            let f = [
                m.roughness,
                m.reflectance,
                m.normal_scale,
                m.occlusion_strength,
            ];
            assert_eq!(r[4], bits(f));
            let cutoff = m.alpha_cutoff.map_or(-1.0f32, |c| c).to_bits();
            let mask = extension_mask(m);
            assert_eq!(
                r[5],
                [m.double_sided as u32, cutoff, m.alpha.to_bits(), mask]
            );
            for (k, a) in m.uv_transforms.iter().take(TEXTURE_SLOTS).enumerate() {
                let (c0, c1, t) = (a.matrix2.x_axis, a.matrix2.y_axis, a.translation);
                assert_eq!(r[6 + 2 * k], bits([c0.x, c0.y, c1.x, c1.y]));
                assert_eq!(r[7 + 2 * k], bits([t.x, t.y, 0.0, 0.0]));
            }
            let d = crate::brdf::dielectric_f0(m);
            assert_eq!(r[6 + 2 * TEXTURE_SLOTS], bits([d.x, d.y, d.z, m.specular]));
            let c = m.specular_color;
            let f0 = crate::brdf::ior_or_reflectance_f0(m);
            assert_eq!(r[MATERIAL_ROWS - 6], bits([c.x, c.y, c.z, f0]));
            let coat = [m.clearcoat_normal_scale, m.clearcoat_roughness, 0.0, 0.0];
            assert_eq!(r[MATERIAL_ROWS - 5], bits(coat));
            let tw = crate::brdf::transmission::weight(m);
            let tint = crate::brdf::transmission::tint(m);
            assert_eq!(r[MATERIAL_ROWS - 4], bits([tint.x, tint.y, tint.z, tw]));
            let (tf0, tf90) = crate::brdf::transmission::dielectric_fresnel(m);
            assert_eq!(r[MATERIAL_ROWS - 3], bits([tf0.x, tf0.y, tf0.z, tf90]));
            let a = m.attenuation_color;
            let vol = [a.x, a.y, a.z, m.attenuation_distance];
            assert_eq!(r[MATERIAL_ROWS - 2], bits(vol));
            let covers = if tw > 0.0 && !m.blend { 1.0 } else { 0.0 };
            let last = [m.thickness, covers, m.sheen_roughness, 0.0];
            assert_eq!(r[MATERIAL_ROWS - 1], bits(last));
        }
        // Material 3 transmits: t · A = 0.75 · (0.5, 0.25, 0.125)^(0.5 / 2).
        let t3 = f32::from_bits(rows[4 * MATERIAL_ROWS - 4][0]);
        assert!((t3 - 0.75 * 0.5f32.powf(0.25)).abs() < 1e-6, "{t3}");
        assert_eq!(
            f32::from_bits(rows[4 * MATERIAL_ROWS - 1][1]),
            1.0,
            "covers"
        );
        assert_eq!(
            rows[MATERIAL_ROWS + 5][0],
            1,
            "double-sided flag of material 1"
        );
        assert_eq!(f32::from_bits(rows[MATERIAL_ROWS + 5][1]), 0.375);
        assert_ne!(rows[2 * MATERIAL_ROWS + 6 + 6], bits([1.0, 0.0, 0.0, 1.0]));
        // The grid's materials differ (roughness across, metallic down): so do their rows.
        let distinct = |r: usize| {
            let mut v: Vec<Row> = rows
                .iter()
                .skip(r)
                .step_by(MATERIAL_ROWS)
                .copied()
                .collect();
            v.sort();
            v.dedup();
            v.len()
        };
        assert!(distinct(0) > 1 && distinct(1) > 1);
        // No materials: one zero material (a storage buffer cannot be empty).
        s.materials.clear();
        assert_eq!(material_rows(&s), vec![[0; 4]; MATERIAL_ROWS]);
    }

    #[test]
    fn light_words_pack_kind_range_cone_and_vectors() {
        let mut s = scene("lights");
        let mut extra = s.lights[0];
        extra.kind = LightKind::Directional {
            direction: Vec3::new(0.0, -3.0, 4.0),
        };
        extra.radiance = Vec3::new(1.0, 2.0, 3.0);
        s.lights.push(extra);
        let w = light_words(&s);
        assert_eq!(w.len(), s.lights.len() * LIGHT_WORDS);
        let f = |x: u32| f32::from_bits(x);
        let mut kinds = Vec::new();
        for (l, w) in s.lights.iter().zip(w.chunks_exact(LIGHT_WORDS)) {
            kinds.push(w[0]);
            let v = |r: usize| Vec3::new(f(w[4 + 4 * r]), f(w[5 + 4 * r]), f(w[6 + 4 * r]));
            assert_eq!(v(2), l.radiance);
            assert_eq!(
                (f(w[7]), f(w[11]), f(w[15])),
                (1.0, 0.0, 0.0),
                "w of pos, dir, L"
            );
            match l.kind {
                LightKind::Directional { direction } => {
                    assert_eq!(w[0], 0);
                    assert_eq!(v(1), direction.normalize_or_zero());
                }
                LightKind::Point { position, range } => {
                    assert_eq!((w[0], f(w[1])), (1, range));
                    assert_eq!(v(0), position);
                }
                LightKind::Spot {
                    position,
                    direction,
                    range,
                    cos_inner,
                    cos_outer,
                } => {
                    assert_eq!(
                        (w[0], f(w[1]), f(w[2]), f(w[3])),
                        (2, range, cos_inner, cos_outer)
                    );
                    assert_eq!((v(0), v(1)), (position, direction.normalize_or_zero()));
                }
            }
        }
        kinds.sort();
        kinds.dedup();
        assert_eq!(kinds, [0, 1, 2], "the scene has every kind");
        let last = &w[(s.lights.len() - 1) * LIGHT_WORDS..];
        let dir = Vec3::new(f(last[8]), f(last[9]), f(last[10]));
        assert!(
            (dir - Vec3::new(0.0, -0.6, 0.8)).length() < 1e-6,
            "unit direction {dir}"
        );
        s.lights.clear();
        assert_eq!(light_words(&s), vec![0; LIGHT_WORDS]);
    }

    /// The draws' vertex ranges, concatenated, are 0..total once each in order, and every
    /// mesh's range lies in one draw whose pipeline and material are the mesh's.
    fn check_draws(s: &Scene, textured: bool) -> Vec<Draw> {
        let (words, ranges) = vertex_words(s, textured);
        let stride = if textured {
            TEXTURED_VERTEX_WORDS
        } else {
            VERTEX_WORDS
        };
        let d = draws(s, &ranges, textured);
        let mut next = 0;
        for x in &d {
            assert_eq!(x.first, next, "{d:?}");
            assert!(x.count > 0);
            next += x.count;
        }
        assert_eq!(next as usize * stride, words.len());
        for (mesh, &(first, count)) in s.meshes.iter().zip(&ranges) {
            if count == 0 {
                continue;
            }
            let x = d
                .iter()
                .find(|x| x.first <= first && first + count <= x.first + x.count)
                .expect("the mesh lies in one draw");
            let m = mesh.material as usize;
            assert_eq!(x.double_sided, s.materials[m].double_sided);
            assert_eq!(x.material, if textured { m } else { 0 });
        }
        d
    }

    #[test]
    fn draws_cover_every_triangle_once_in_mesh_order() {
        let mut s = scene("spheres");
        // Untextured, all single-sided: one draw for the whole grid.
        let d = check_draws(&s, false);
        assert_eq!(d.len(), 1);
        // One material per sphere: a draw per mesh when the material group matters.
        assert_eq!(check_draws(&s, true).len(), s.meshes.len());
        // Runs: materials 0 0 1 1 0 with 1 double-sided, and an empty mesh in a run.
        s.meshes.truncate(5);
        for (mesh, m) in s.meshes.iter_mut().zip([0, 0, 1, 1, 0]) {
            mesh.material = m;
        }
        s.meshes[1].indices.clear();
        s.materials[1].double_sided = true;
        let n = |k: usize| 3 * s.meshes[k].indices.len() as u32;
        let d = check_draws(&s, true);
        let want = [
            (0, n(0), 0, false),
            (n(0), n(2) + n(3), 1, true),
            (n(0) + n(2) + n(3), n(4), 0, false),
        ];
        let got: Vec<_> = d
            .iter()
            .map(|x| (x.first, x.count, x.material, x.double_sided))
            .collect();
        assert_eq!(got, want);
        // Untextured: the material does not split a draw, the pipeline does.
        assert_eq!(check_draws(&s, false).len(), 3);
        s.materials[1].double_sided = false;
        assert_eq!(check_draws(&s, false).len(), 1);
        assert_eq!(check_draws(&s, true).len(), 3);
    }

    #[test]
    fn padded_rows_align_to_256_bytes() {
        assert_eq!(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT, 256);
        for bytes in [1, 4, 255, 256, 257, 511, 512, 64 * 16, 1000 * 4, 1920 * 16] {
            let p = padded_row(bytes);
            assert_eq!(p % 256, 0, "{bytes}");
            assert!(p >= bytes && p - bytes < 256, "{bytes} → {p}");
        }
        assert_eq!(
            (padded_row(256), padded_row(257), padded_row(4 * 100)),
            (256, 512, 512)
        );
    }

    #[test]
    fn frame_uniform_rows() {
        let s = scene("lights");
        let rows = frame_uniform(&s, None, 320, 180);
        assert_eq!(rows.len(), FRAME_ROWS);
        let f = |r: usize, c: usize| f32::from_bits(rows[r][c]);
        let cam = &s.camera;
        assert_eq!([f(0, 0), f(0, 1), f(0, 2), f(0, 3)], v4(cam.eye, cam.near));
        assert_eq!((f(1, 3), f(2, 3)), (2.0 / 320.0, 180.0));
        let (_, _, back) = cam.basis();
        assert_eq!(Vec3::new(f(1, 0), f(1, 1), f(1, 2)), -back);
        assert_eq!(rows[5], [s.lights.len() as u32, 0, 0, 0], "no image light");
        assert_eq!(rows[6], [0, 1, 0, 0]);
        assert!(rows[7..].iter().all(|r| *r == [0; 4]), "SH9 is zero");
        let mut s = s;
        for (g, code) in [(Geometry::Smith, 1), (Geometry::SmithCorrelated, 2)] {
            s.geometry = g;
            assert_eq!(
                frame_uniform(&s, None, 320, 180)[6],
                [0, 1, code, 0],
                "{g:?}"
            );
        }
    }

    #[test]
    fn mvps_are_the_rasterizers_product() {
        let mut s = scene("lights");
        let m = mesh_mvps(&s, 320, 180);
        assert_eq!(m.len(), s.meshes.len());
        let vp = s.camera.projection(320.0 / 180.0) * s.camera.view();
        for (mesh, m) in s.meshes.iter().zip(&m) {
            assert_eq!(*m, (vp * mesh.transform).to_cols_array());
        }
        s.meshes.clear();
        assert_eq!(mesh_mvps(&s, 320, 180), vec![[0.0; 16]]);
    }

    #[test]
    fn constant_cubes_and_no_image_light() {
        let c = constant_cube(Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(c.len(), 1);
        assert!(c[0].iter().all(|f| *f == [Vec3::new(1.0, 2.0, 3.0)]));
        let ((ss, sl), (is, il)) = image_light_cubes(None).unwrap();
        assert_eq!((ss, is), (1, 1));
        assert_eq!(
            (sl, il),
            (constant_cube(Vec3::ZERO), constant_cube(Vec3::ZERO))
        );
        assert_eq!(dfg_words(None), (1, vec![0.0, 0.0]));
    }
}
