// pbr.wgsl — the wgpu renderer's shaders: the same BRDF, lights and split-sum image light as
// the CPU rasterizer (src/shade/brdf.rs, src/shade/lights.rs, src/env/ibl.rs), term by term,
// in the same order and with the same clamps, so that the two renderers differ only by f32
// rounding, texture filtering and rasterization.
//
// Entry points:
//   vs_main / fs_main   geometry: object-space positions × the mesh's MVP, world normals,
//                       flat triangle id and material; outputs radiance and the triangle id
//   vs_indexed,         the same for indexed draws of shared vertices: the triangle id is
//   vs_textured_indexed the draw's first id (instance index) + primitive_index, which the
//                       fragment entry points of pbr_indexed.wgsl add (that file needs
//                       `enable primitive_index;`, so it is compiled only where the
//                       adapter has the feature; gpu::pack::INDEXED_SHADER)
//   vs_textured /       the same plus uvs and world tangents, sampling the material's
//   fs_textured         textures (group 1); used for every mesh when the scene is textured
//   fs_blend,           (pbr_blend.wgsl) the blend pass: alpha-blended and transmissive
//   fs_textured_blend   materials after the opaque pass, two blend sources (α·S, α·T + 1 − α)
//   vs_background /     full-screen triangle at depth 0 drawn after the geometry with depth
//   fs_background       compare Equal, so it fills exactly the pixels no triangle covered
//   cs_brdf             eval_cos over a buffer of inputs (the BRDF test against Rust)
//   cs_sample           textureSampleLevel of one material texture (the sampler test)
//
// Layouts shared with Rust: the counts below declared as `const NAME: u32 = <n>u;` (at the
// start of a line, spelled exactly so: SH_COEFFS, FRAME_ROWS, TEXTURE_SLOTS, MATERIAL_ROWS,
// LIGHT_WORDS, VERTEX_WORDS, TEXTURED_VERTEX_WORDS) are read out of this file at compile time
// by src/gpu/pack.rs and asserted equal to the Rust side's, so the two cannot drift apart;
// the const_asserts next to them tie each count to the struct it describes.

const PI: f32 = 3.14159265358979323846;
const INV_PI: f32 = 0.31830988618379067154;
// brdf::MIN_NV
const MIN_NV: f32 = 1e-4;
// brdf::MIN_ROUGHNESS
const MIN_ROUGHNESS: f32 = 0.045;
// lights::MIN_DIST2
const MIN_DIST2: f32 = 1e-4;
const NO_TRIANGLE: u32 = 0xffffffffu;
const F32_MAX: f32 = 3.40282347e38;

// brdf::Geometry (gpu::pack::geometry_code)
const GEOMETRY_SCHLICK_GGX: u32 = 0u;
const GEOMETRY_SMITH: u32 = 1u;
const GEOMETRY_SMITH_CORRELATED: u32 = 2u;

const LIGHT_DIRECTIONAL: u32 = 0u;
const LIGHT_POINT: u32 = 1u;
const LIGHT_SPOT: u32 = 2u;

// SH9 coefficients in FrameU.sh (Rust: gpu::pack::SH_COEFFS).
const SH_COEFFS: u32 = 9u;
// vec4 rows of FrameU: seven named rows, then the SH9 coefficients (gpu::pack::FRAME_ROWS).
const FRAME_ROWS: u32 = 16u;
const_assert FRAME_ROWS == 7u + SH_COEFFS;

// Per-frame constants (Rust: gpu::pack::frame_uniform).
struct FrameU {
    // xyz eye, w near
    eye: vec4<f32>,
    // xyz forward (unit), w = 2 / width
    forward: vec4<f32>,
    // xyz right · tan(fov/2) · aspect, w = height
    right: vec4<f32>,
    // xyz up · tan(fov/2), w = specular lod scale (levels − 1)
    up: vec4<f32>,
    // xyz uniform background (× intensity; black when hidden), w the map's rotation_y (rad)
    background: vec4<f32>,
    // x light count, y env background on, z env lighting on, w diffuse (0 SH9, 1 cube)
    flags: vec4<u32>,
    // x multiscatter, y DFG table size, z geometry term (GEOMETRY_*), w split-sum lookup
    // direction (0 dominant, 1 reflect, 2 centroid: scene::IblDirection)
    flags2: vec4<u32>,
    // premultiplied SH9 irradiance coefficients (env::sh::Sh9::c), rgb
    sh: array<vec4<f32>, SH_COEFFS>,
}

// Texture slots per material (base, metallic-roughness, normal, occlusion, emissive): group 1
// binds texture k at binding k and its sampler at TEXTURE_SLOTS + k (gpu::pack::TEXTURE_SLOTS).
// Texture slots (gpu::pack::TEXTURE_SLOTS): the five core ones, then the extensions' in
// scene::slot order (clearcoat, clearcoat roughness, clearcoat normal, sheen colour,
// specular, specular colour, transmission, thickness, sheen roughness).
const TEXTURE_SLOTS: u32 = 14u;
const SLOT_CLEARCOAT: u32 = 5u;
const SLOT_CLEARCOAT_ROUGHNESS: u32 = 6u;
const SLOT_CLEARCOAT_NORMAL: u32 = 7u;
const SLOT_SHEEN_COLOR: u32 = 8u;
const SLOT_SPECULAR: u32 = 9u;
const SLOT_SPECULAR_COLOR: u32 = 10u;
const SLOT_TRANSMISSION: u32 = 11u;
const SLOT_THICKNESS: u32 = 12u;
const SLOT_SHEEN_ROUGHNESS: u32 = 13u;
// vec4 rows of Material: six named rows, then two per texture slot (gpu::pack::MATERIAL_ROWS).
const MATERIAL_ROWS: u32 = 47u;
const_assert MATERIAL_ROWS == 19u + 2u * TEXTURE_SLOTS;
// n·v nodes of the sheen albedo table (brdf::sheen::SHEEN_NODES), four per row.
const SHEEN_NODES: u32 = 16u;

// Material constants (Rust: gpu::pack::material_rows). The first three rows are
// shade::brdf::BrdfParams + emission (the untextured path); the textured path multiplies the
// factors of the next two rows by its texels and derives BrdfParams per fragment.
struct Material {
    f0_f90: vec4<f32>,
    diffuse_roughness: vec4<f32>,
    emissive_alpha: vec4<f32>,
    // xyz base colour, w metallic (factors as authored)
    base_metallic: vec4<f32>,
    // x roughness (as authored), y reflectance, z normal_scale, w occlusion_strength
    factors: vec4<f32>,
    // x double-sided (1) or not (0); y alpha cutoff (f32 bits; < 0: opaque); z alpha factor;
    // w bit k: extension slot k has a texture (gpu::pack::extension_mask)
    flags: vec4<u32>,
    // per texture slot (base, metallic-roughness, normal, occlusion, emissive, then the
    // extensions' six): the uv
    // transform's matrix columns (xy, zw), then its translation (xy) and the texture
    // coordinate set it reads (z: 0 or 1)
    uv_xform: array<vec4<f32>, 2u * TEXTURE_SLOTS>,
    // KHR_materials_ior / _specular: xyz the dielectric F0 before the weight
    // (brdf::dielectric_f0), w the specular weight (the textured path's)
    specular: vec4<f32>,
    // KHR_materials_clearcoat: x the layer's weight (0: none), y its clamped roughness, z α
    coat: vec4<f32>,
    // KHR_materials_sheen (brdf::sheen): xyz the colour (0: none), w α; then the lobe's
    // albedo E at n·v = i / 15, four nodes per row
    sheen: vec4<f32>,
    sheen_albedo: array<vec4<f32>, 4>,
    // what the extension textures multiply: xyz specularColorFactor, w the F0 before it
    // (brdf::ior_or_reflectance_f0)
    specular_ext: vec4<f32>,
    // x the coat normal map's scale, y the coat's roughness factor (unclamped)
    coat_ext: vec4<f32>,
    // KHR_materials_transmission / _volume (brdf::transmission): xyz t · A, w t
    transmission: vec4<f32>,
    // the transmitted share's Fresnel: xyz F0_d, w f90_d (transmission::dielectric_fresnel)
    transmission_fresnel: vec4<f32>,
    // xyz the attenuation colour, w the attenuation distance (+Inf: none)
    volume: vec4<f32>,
    // x the thickness factor, y 1 when the material covers fully (transmissive and not
    // alpha-blended: alpha 1), z the sheen roughness factor
    blend: vec4<f32>,
}

// A slot's uv after its transform (KHR_texture_transform; identity when absent): `a` holds
// the matrix columns, `t` the translation.
fn xform_uv(a: vec4<f32>, t: vec4<f32>, uv: vec2<f32>) -> vec2<f32> {
    return xform_d(a, uv) + t.xy;
}

// The slot's texture coordinate set out of both (xy set 0, zw set 1): `t.z` is the set.
fn set_uv(t: vec4<f32>, uv: vec4<f32>) -> vec2<f32> {
    return select(uv.xy, uv.zw, t.z > 0.5);
}

// A uv derivative through the slot's matrix (columns in `a`).
fn xform_d(a: vec4<f32>, d: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x * d.x + a.z * d.y, a.y * d.x + a.w * d.y);
}

// Words of Light: four scalars, then three vec4s (gpu::pack::LIGHT_WORDS); a multiple of
// the struct's 16-byte alignment, so it is also the array stride.
const LIGHT_WORDS: u32 = 16u;
const_assert LIGHT_WORDS == 4u + 3u * 4u;

// Rust: gpu::pack::light_words.
struct Light {
    kind: u32,
    range: f32,
    cos_inner: f32,
    cos_outer: f32,
    position: vec4<f32>,
    // directional: the direction light travels; spot: the cone axis (normalised on upload)
    direction: vec4<f32>,
    radiance: vec4<f32>,
}

@group(0) @binding(0) var<uniform> frame: FrameU;
@group(0) @binding(1) var<storage, read> mvps: array<mat4x4<f32>>;
@group(0) @binding(2) var<storage, read> materials: array<Material>;
@group(0) @binding(3) var<storage, read> lights: array<Light>;
@group(0) @binding(4) var specular_cube: texture_cube<f32>;
@group(0) @binding(5) var env_map: texture_2d<f32>;
@group(0) @binding(6) var irradiance_cube: texture_cube<f32>;
@group(0) @binding(7) var dfg_lut: texture_2d<f32>;
@group(0) @binding(8) var cube_sampler: sampler;
@group(0) @binding(9) var env_sampler: sampler;
// The CPU's shadow maps (gpu::shadow): a row per light, a row per map, and the kernel
// followed by every map's depth.
@group(0) @binding(10) var<storage, read> shadow_lights: array<ShadowLight>;
@group(0) @binding(11) var<storage, read> shadow_maps: array<ShadowMapRow>;
@group(0) @binding(12) var<storage, read> shadow_data: array<f32>;

// Group 1 (textured scenes only): the material's TEXTURE_SLOTS textures, each with its own sampler
// (its wrap modes; trilinear). Empty slots bind the built-in white / flat-normal texture.
@group(1) @binding(0) var base_color_tex: texture_2d<f32>;
@group(1) @binding(1) var metallic_roughness_tex: texture_2d<f32>;
@group(1) @binding(2) var normal_tex: texture_2d<f32>;
@group(1) @binding(3) var occlusion_tex: texture_2d<f32>;
@group(1) @binding(4) var emissive_tex: texture_2d<f32>;
@group(1) @binding(TEXTURE_SLOTS) var base_color_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 1u) var metallic_roughness_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 2u) var normal_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 3u) var occlusion_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 4u) var emissive_smp: sampler;
@group(1) @binding(5) var clearcoat_tex: texture_2d<f32>;
@group(1) @binding(6) var clearcoat_roughness_tex: texture_2d<f32>;
@group(1) @binding(7) var clearcoat_normal_tex: texture_2d<f32>;
@group(1) @binding(8) var sheen_color_tex: texture_2d<f32>;
@group(1) @binding(9) var specular_tex: texture_2d<f32>;
@group(1) @binding(10) var specular_color_tex: texture_2d<f32>;
@group(1) @binding(TEXTURE_SLOTS + 5u) var clearcoat_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 6u) var clearcoat_roughness_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 7u) var clearcoat_normal_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 8u) var sheen_color_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 9u) var specular_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 10u) var specular_color_smp: sampler;
@group(1) @binding(11) var transmission_tex: texture_2d<f32>;
@group(1) @binding(12) var thickness_tex: texture_2d<f32>;
@group(1) @binding(13) var sheen_roughness_tex: texture_2d<f32>;
@group(1) @binding(TEXTURE_SLOTS + 11u) var transmission_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 12u) var thickness_smp: sampler;
@group(1) @binding(TEXTURE_SLOTS + 13u) var sheen_roughness_smp: sampler;

// ---------------------------------------------------------------------------------------
// helpers

// glam / simd normalize_or_zero: 0 for a (near) zero vector instead of NaN.
fn normalize_or_zero(v: vec3<f32>) -> vec3<f32> {
    let len2 = dot(v, v);
    if len2 > 1e-30 {
        return v * (1.0 / sqrt(len2));
    }
    return vec3<f32>(0.0);
}

fn is_nan(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7fffffffu) > 0x7f800000u;
}

// shade::finite_or_zero: NaN → 0, negative → 0, +Inf → f32::MAX.
fn finite_or_zero(c: vec3<f32>) -> vec3<f32> {
    var o = vec3<f32>(0.0);
    for (var i = 0; i < 3; i++) {
        let x = c[i];
        if !is_nan(x) {
            o[i] = min(max(x, 0.0), F32_MAX);
        }
    }
    return o;
}

// ---------------------------------------------------------------------------------------
// BRDF (shade/brdf.rs)

struct Brdf {
    f0: vec3<f32>,
    f90: f32,
    diffuse: vec3<f32>,
    roughness: f32,
    alpha: f32,
}

fn material_brdf(m: Material) -> Brdf {
    return Brdf(m.f0_f90.xyz, m.f0_f90.w, m.diffuse_roughness.xyz, m.diffuse_roughness.w,
        m.emissive_alpha.w);
}

// BrdfParams::new(base, metallic, roughness, reflectance), per fragment.
fn brdf_params(base: vec3<f32>, metallic_in: f32, roughness_in: f32, reflectance: f32) -> Brdf {
    let metallic = clamp(metallic_in, 0.0, 1.0);
    // brdf::clamp_roughness: NaN → 1.
    var r = 1.0;
    if !is_nan(roughness_in) {
        r = clamp(roughness_in, MIN_ROUGHNESS, 1.0);
    }
    let dielectric_f0 = vec3<f32>(0.16 * reflectance * reflectance);
    // glam's Vec3::lerp: a·(1 − t) + b·t.
    let f0 = dielectric_f0 * (1.0 - metallic) + base * metallic;
    let f90 = clamp(16.5 * (f0.x + f0.y + f0.z), 0.0, 1.0);
    return Brdf(f0, f90, base * (1.0 - metallic), r, r * r);
}

// BrdfParams::with_specular(base, metallic, roughness, d, specular), per fragment; with
// d = 0.16·reflectance² and specular = 1 the same values as brdf_params.
fn brdf_params_specular(base: vec3<f32>, metallic_in: f32, roughness_in: f32, d: vec3<f32>,
        specular: f32) -> Brdf {
    let metallic = clamp(metallic_in, 0.0, 1.0);
    var r = 1.0;
    if !is_nan(roughness_in) {
        r = clamp(roughness_in, MIN_ROUGHNESS, 1.0);
    }
    let w = clamp(specular, 0.0, 1.0);
    let fu = d * (1.0 - metallic) + base * metallic;
    let f0 = (d * w) * (1.0 - metallic) + base * metallic;
    let f90 = clamp(16.5 * (fu.x + fu.y + fu.z), 0.0, 1.0) * fma(1.0 - w, metallic, w);
    return Brdf(f0, f90, base * (1.0 - metallic), r, r * r);
}

// brdf::smith_k, KMode::Punctual.
fn smith_k_punctual(roughness: f32) -> f32 {
    let r1 = roughness + 1.0;
    return r1 * r1 * 0.125;
}


// brdf::shading_nv.
fn shading_nv(nv: f32) -> f32 {
    return max(abs(nv), MIN_NV);
}

// brdf::ggx_d_cs: α² / (π (cos²·α² + sin²)²).
fn ggx_d_cs(cos2: f32, sin2: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    let d = fma(cos2, a2, sin2);
    return a2 / (PI * d * d);
}

// brdf::smith_vis: G / (4 (n·l)(n·v)) with the n·x cancelled.
fn smith_vis(nv: f32, nl: f32, k: f32) -> f32 {
    let omk = 1.0 - k;
    return 0.25 / (fma(nl, omk, k) * fma(nv, omk, k));
}

// brdf::smith_s: √(α² + (1 − α²)(n·x)²).
fn smith_s(nx: f32, alpha: f32) -> f32 {
    let a2 = alpha * alpha;
    return sqrt(fma(nx * nx, 1.0 - a2, a2));
}

// brdf::geometry_vis8: the visibility G / (4 (n·l)(n·v)) of the frame's geometry term; `k`
// is Schlick-GGX's (the other terms use α).
fn geometry_vis(g: u32, nv: f32, nl: f32, k: f32, alpha: f32) -> f32 {
    if g == GEOMETRY_SMITH {
        // brdf::smith_vis_separable8: 1 / ((n·l + S_l)(n·v + S_v)).
        return 1.0 / ((nl + smith_s(nl, alpha)) * (nv + smith_s(nv, alpha)));
    }
    if g == GEOMETRY_SMITH_CORRELATED {
        // brdf::smith_vis_correlated8: ½ / ((n·l) S_v + (n·v) S_l).
        return 0.5 / fma(nl, smith_s(nv, alpha), nv * smith_s(nl, alpha));
    }
    return smith_vis(nv, nl, k);
}

// (1 − l·h)⁵ as simd::pow5_8: x²·x²·x.
fn schlick_w(lh: f32) -> f32 {
    let x = clamp(1.0 - lh, 0.0, 1.0);
    let x2 = x * x;
    return x2 * x2 * x;
}

// brdf::eval_cos / eval_cos8: the BRDF times n·l, RGB; zero where n·l ≤ 0 (or NaN).
// `g` is the geometry term (GEOMETRY_*), `k` the Smith-Schlick k (smith_k_punctual for
// lights; used by GEOMETRY_SCHLICK_GGX only).
fn eval_cos(p: Brdf, n: vec3<f32>, v: vec3<f32>, l: vec3<f32>, g: u32, k: f32) -> vec3<f32> {
    let nl_raw = dot(n, l);
    if !(nl_raw > 0.0) {
        return vec3<f32>(0.0);
    }
    let nl = min(nl_raw, 1.0);
    let nv = shading_nv(dot(n, v));
    let h = normalize_or_zero(l + v);
    let nh = clamp(dot(n, h), 0.0, 1.0);
    let lh = clamp(dot(l, h), 0.0, 1.0);
    // sin²θh = |n × h|²; h = 0 (l = −v) counts as perpendicular to n.
    var sin2 = 1.0;
    if dot(h, h) > 0.5 {
        let c = cross(n, h);
        sin2 = min(dot(c, c), 1.0);
    }
    let dv = ggx_d_cs(nh * nh, sin2, p.alpha) * geometry_vis(g, nv, nl, k, p.alpha);
    let w = schlick_w(lh);
    let f = fma(vec3<f32>(p.f90) - p.f0, vec3<f32>(w), p.f0);
    return fma(f, vec3<f32>(dv), p.diffuse * (vec3<f32>(1.0) - f) * INV_PI) * nl;
}

// ---------------------------------------------------------------------------------------
// punctual lights (shade/lights.rs, incident8)

fn point_falloff(d2: f32, range: f32) -> f32 {
    let inv = 1.0 / max(d2, MIN_DIST2);
    if range > 0.0 {
        let r = d2 * (1.0 / (range * range));
        let w = clamp(1.0 - r * r, 0.0, 1.0);
        return inv * w * w;
    }
    return inv;
}

fn spot_cone(cos_theta: f32, cos_inner: f32, cos_outer: f32) -> f32 {
    let span = cos_inner - cos_outer;
    if span <= 1e-6 {
        return select(0.0, 1.0, cos_theta >= cos_outer);
    }
    let t = clamp((cos_theta - cos_outer) / span, 0.0, 1.0);
    return t * t;
}

// Returns (l, attenuation): unit direction to the light and the factor on its radiance.
struct Incident {
    l: vec3<f32>,
    atten: f32,
}

fn incident(li: Light, p: vec3<f32>) -> Incident {
    if li.kind == LIGHT_DIRECTIONAL {
        return Incident(-li.direction.xyz, 1.0);
    }
    let to = li.position.xyz - p;
    let d2 = dot(to, to);
    let l = normalize_or_zero(to);
    var atten = point_falloff(d2, li.range);
    if li.kind == LIGHT_SPOT {
        atten *= spot_cone(-dot(l, li.direction.xyz), li.cos_inner, li.cos_outer);
    }
    // A light exactly at the point delivers nothing (no direction).
    return Incident(l, select(0.0, atten, d2 > 0.0));
}

// ---------------------------------------------------------------------------------------
// shadows (shadow/filter.rs, `visibility`, the scalar twin, op for op; the maps are the
// CPU's, drawn by its rasterizer and uploaded by gpu::shadow)

// Words of ShadowLight and ShadowMapRow and of the kernel at the start of shadow_data
// (gpu::shadow::SHADOW_*_WORDS).
const SHADOW_LIGHT_WORDS: u32 = 8u;
const SHADOW_MAP_WORDS: u32 = 24u;
const SHADOW_KERNEL_WORDS: u32 = 72u;
const_assert SHADOW_LIGHT_WORDS == 4u + 4u;
const_assert SHADOW_MAP_WORDS == 6u * 4u;
const_assert SHADOW_KERNEL_WORDS == 2u * 16u + 2u * 16u + 8u;

// filter::RING: the PCF taps read first
const SHADOW_RING: u32 = 8u;

// filter::Soft
const SOFT_HARD: u32 = 0u;
const SOFT_RADIUS: u32 = 1u;

struct ShadowLight {
    // first map (index into shadow_maps) and how many: 0 (no shadow), 1, or 6 cube faces
    first: u32,
    count: u32,
    // SOFT_* and its value (radius; or tan of half the angular diameter)
    soft_kind: u32,
    soft: f32,
    // xyz the cube's centre
    cube_at: vec4<f32>,
}

struct ShadowMapRow {
    // rows 0, 1 and 3 of the light's view-projection
    row0: vec4<f32>,
    row1: vec4<f32>,
    row3: vec4<f32>,
    // xyz origin, w texel size (at unit depth for a perspective map)
    origin_texel: vec4<f32>,
    // xyz unit axis, w near plane
    axis_near: vec4<f32>,
    // x size, y orthographic (1) or perspective (0), z first depth word in shadow_data
    info: vec4<u32>,
}

// Kernel words in shadow_data: Poisson taps at 0, rotations at 32, then these scalars.
const K_ROTATIONS: u32 = 32u;
const K_NORMAL_OFFSET: u32 = 64u;
const K_CONST_BIAS: u32 = 65u;
const K_SLOPE_BIAS: u32 = 66u;
const K_PCF_RADIUS: u32 = 67u;
const K_MAX_FILTER: u32 = 68u;

// Depth of texel (tx, ty), row-major (ShadowMap::offset).
fn shadow_texel(m: ShadowMapRow, tx: u32, ty: u32) -> f32 {
    return shadow_data[m.info.z + ty * m.info.x + tx];
}

// Tap k of the rotated Poisson disk of radius r (texels) around (u, v).
fn shadow_tap(m: ShadowMapRow, uv: vec2<f32>, rot: vec2<f32>, k: u32, r: f32) -> f32 {
    let px = shadow_data[2u * k];
    let py = shadow_data[2u * k + 1u];
    let o = vec2<f32>(px * rot.x - py * rot.y, px * rot.y + py * rot.x) * r;
    let hi = f32(m.info.x) - 1.0;
    let tx = u32(clamp(floor(uv.x + o.x), 0.0, hi));
    let ty = u32(clamp(floor(uv.y + o.y), 0.0, hi));
    return shadow_texel(m, tx, ty);
}

// Visibility of light `li` at `p` (unit normal n, unit direction to the light l) seen at
// pixel `pix`: 1 where the light casts no shadow.
fn shadow_visibility(li: u32, p: vec3<f32>, n: vec3<f32>, l: vec3<f32>, pix: vec2<u32>) -> f32 {
    let s = shadow_lights[li];
    if s.count == 0u {
        return 1.0;
    }
    var f = 0u;
    if s.count == 6u {
        let d = p - s.cube_at.xyz;
        let a = abs(d);
        if a.x >= a.y && a.x >= a.z {
            f = select(1u, 0u, d.x >= 0.0);
        } else if a.y >= a.z {
            f = select(3u, 2u, d.y >= 0.0);
        } else {
            f = select(5u, 4u, d.z >= 0.0);
        }
    }
    let m = shadow_maps[s.first + f];
    let ortho = m.info.y != 0u;
    let nl = clamp(dot(n, l), 0.0, 1.0);
    let sin_t = sqrt(max(1.0 - nl * nl, 0.0));
    let d0 = dot(p - m.origin_texel.xyz, m.axis_near.xyz);
    let tw = select(m.origin_texel.w * max(d0, 1e-6), m.origin_texel.w, ortho);
    let q = p + n * (tw * shadow_data[K_NORMAL_OFFSET] * sin_t);
    let q4 = vec4<f32>(q, 1.0);
    let cx = dot(m.row0, q4);
    let cy = dot(m.row1, q4);
    let cw = dot(m.row3, q4);
    let inv_w = 1.0 / cw;
    let size = f32(m.info.x);
    let u = (cx * inv_w * 0.5 + 0.5) * size;
    let v = (0.5 - cy * inv_w * 0.5) * size;
    let d = dot(q - m.origin_texel.xyz, m.axis_near.xyz);
    let behind = select(d, max(d - m.axis_near.w, 0.0), ortho);
    let tan_t = min(sin_t / max(nl, 1e-3), 10.0);
    let dr = d - tw * (shadow_data[K_CONST_BIAS] + shadow_data[K_SLOPE_BIAS] * tan_t);
    let inside = u >= 0.0 && u < size && v >= 0.0 && v < size && (ortho || cw > 0.0);
    if !inside {
        return 1.0;
    }
    let ri = K_ROTATIONS + 2u * ((pix.y & 3u) * 4u + (pix.x & 3u));
    let rot = vec2<f32>(shadow_data[ri], shadow_data[ri + 1u]);
    let uv = vec2<f32>(u, v);
    let pcf = shadow_data[K_PCF_RADIUS];
    let max_r = shadow_data[K_MAX_FILTER];
    var radius = pcf;
    if s.soft_kind != SOFT_HARD {
        // PCSS: blocker search over the light's footprint, then the penumbra's width.
        let search = select(s.soft * behind, s.soft, s.soft_kind == SOFT_RADIUS);
        let rs_tex = clamp(search / tw, pcf, max_r);
        var sum = 0.0;
        var count = 0.0;
        for (var k = 0u; k < 16u; k += 2u) {
            let z = shadow_tap(m, uv, rot, k, rs_tex);
            if z < dr {
                sum += z;
                count += 1.0;
            }
        }
        if count == 0.0 {
            return 1.0;
        }
        let db = max(sum / count, 1e-6);
        let w = select(s.soft * (dr - db), s.soft * (dr - db) / db, s.soft_kind == SOFT_RADIUS);
        radius = clamp(w / tw, pcf, max_r);
    }
    // The first ring (filter::RING taps): all pass or all fail decides alone.
    var lit = 0.0;
    for (var k = 0u; k < SHADOW_RING; k++) {
        if shadow_tap(m, uv, rot, k, radius) >= dr {
            lit += 1.0;
        }
    }
    if lit == 0.0 || lit == f32(SHADOW_RING) {
        return lit * (1.0 / f32(SHADOW_RING));
    }
    for (var k = SHADOW_RING; k < 16u; k++) {
        if shadow_tap(m, uv, rot, k, radius) >= dr {
            lit += 1.0;
        }
    }
    return lit * (1.0 / 16.0);
}

// ---------------------------------------------------------------------------------------
// image light (env/ibl.rs, Ibl::shade8)

// DFG (A, B) at (n·v, roughness): bilinear between texel centres, clamped at the edges,
// exactly DfgLut::lookup8 (manual, so Rg32Float needs no filtering support).
fn dfg(nv: f32, roughness: f32) -> vec2<f32> {
    let s = f32(frame.flags2.y);
    let top = s - 1.0;
    var px = fma(nv, s, -0.5);
    var py = fma(roughness, s, -0.5);
    if is_nan(px) { px = 0.0; }
    if is_nan(py) { py = 0.0; }
    px = clamp(px, 0.0, top);
    py = clamp(py, 0.0, top);
    let x0 = floor(px);
    let y0 = floor(py);
    let x1 = min(x0 + 1.0, top);
    let y1 = min(y0 + 1.0, top);
    let fx = px - x0;
    let fy = py - y0;
    let t00 = textureLoad(dfg_lut, vec2<i32>(i32(x0), i32(y0)), 0).xy;
    let t10 = textureLoad(dfg_lut, vec2<i32>(i32(x1), i32(y0)), 0).xy;
    let t01 = textureLoad(dfg_lut, vec2<i32>(i32(x0), i32(y1)), 0).xy;
    let t11 = textureLoad(dfg_lut, vec2<i32>(i32(x1), i32(y1)), 0).xy;
    let a = fma(t10 - t00, vec2<f32>(fx), t00);
    let b = fma(t11 - t01, vec2<f32>(fx), t01);
    return fma(b - a, vec2<f32>(fy), a);
}

// Sh9::irradiance8: Σ c_k b_k(n), b = (1, y, z, x, xy, yz, 3z²−1, xz, x²−y²), clamped at 0.
fn sh9_irradiance(n: vec3<f32>) -> vec3<f32> {
    let x = n.x;
    let y = n.y;
    let z = n.z;
    var b = array<f32, SH_COEFFS>(1.0, y, z, x, x * y, y * z, 3.0 * z * z - 1.0, x * z,
        x * x - y * y);
    var e = vec3<f32>(0.0);
    for (var k = 0; k < i32(SH_COEFFS); k++) {
        e = fma(frame.sh[k].xyz, vec3<f32>(b[k]), e);
    }
    return max(e, vec3<f32>(0.0));
}

fn irradiance(n: vec3<f32>) -> vec3<f32> {
    if frame.flags.w == 1u {
        return textureSampleLevel(irradiance_cube, cube_sampler, n, 0.0).rgb;
    }
    return sh9_irradiance(n);
}

// Ibl::shade8: split-sum specular and the (1 − E·comp)-weighted diffuse.
fn ibl_shade(p: Brdf, n: vec3<f32>, v: vec3<f32>, nv: f32) -> vec3<f32> {
    // shade::ibl::lookup_dir: the mirror direction, or (dominant_dir) that pulled towards n
    // for rough surfaces.
    let refl = n * (2.0 * dot(n, v)) - v;
    let s = 1.0 - p.alpha;
    var t = s * (sqrt(s) + p.alpha);
    if frame.flags2.w == 2u {
        // centroid_dir: the factor scaled down at grazing view.
        t *= 1.0 - 0.8 * p.alpha / (p.alpha + 0.3) * (1.0 - clamp(dot(n, v), 0.0, 1.0));
    }
    var r = normalize_or_zero(mix(n, refl, t));
    if frame.flags2.w == 1u {
        r = refl;
    }
    let ab = dfg(nv, p.roughness);
    let a = ab.x;
    let b = ab.y;
    let spec = textureSampleLevel(specular_cube, cube_sampler, r, p.roughness * frame.up.w).rgb;
    let irr = irradiance(n);
    var inv_ess = 0.0;
    if frame.flags2.x != 0u {
        inv_ess = 1.0 / max(a + b, 1e-4) - 1.0;
    }
    let fb = p.f90 * b;
    let e = fma(p.f0, vec3<f32>(a), vec3<f32>(fb));
    let comp = fma(p.f0, vec3<f32>(inv_ess), vec3<f32>(1.0));
    let ec = e * comp;
    let wd = max(vec3<f32>(1.0) - ec, vec3<f32>(0.0));
    let out = fma(spec, ec, p.diffuse * irr * INV_PI * wd);
    var o = vec3<f32>(0.0);
    for (var i = 0; i < 3; i++) {
        if !is_nan(out[i]) {
            o[i] = out[i];
        }
    }
    return o;
}

// ---------------------------------------------------------------------------------------
// camera rays (ShadeCtx::ray8)

// The unnormalised ray through framebuffer position `xy` (pixel centres at +½), with unit
// forward component.
fn camera_ray(xy: vec2<f32>) -> vec3<f32> {
    let ndc_x = xy.x * frame.forward.w - 1.0;
    let ndc_y = 1.0 - 2.0 * xy.y / frame.right.w;
    return frame.forward.xyz + frame.right.xyz * ndc_x + frame.up.xyz * ndc_y;
}

// The equirectangular map along `ray` (env::EnvMap::radiance): undo rotation_y, then
// u = 0.5 + atan2(x, −z)/2π, v = acos(y)/π; bilinear, u wraps, v clamps.
fn background(ray: vec3<f32>) -> vec3<f32> {
    if frame.flags.y != 0u {
        let d0 = normalize_or_zero(ray);
        let s = sin(-frame.background.w);
        let c = cos(-frame.background.w);
        let d = vec3<f32>(c * d0.x + s * d0.z, d0.y, -s * d0.x + c * d0.z);
        let u = fract(0.5 + atan2(d.x, -d.z) / 6.283185307179586);
        let v = acos(clamp(d.y, -1.0, 1.0)) / 3.141592653589793;
        return textureSampleLevel(env_map, env_sampler, vec2<f32>(u, v), 0.0).rgb;
    }
    return frame.background.xyz;
}

// ---------------------------------------------------------------------------------------
// geometry pass

// Vertex stride in words of VertexIn: position 3, normal 3, triangle 1, mesh + material 2
// (gpu::pack::VERTEX_WORDS, the stride of the vertex buffer).
const VERTEX_WORDS: u32 = 9u;
const_assert VERTEX_WORDS == 3u + 3u + 1u + 2u;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) triangle: u32,
    // x mesh (its MVP), y material
    @location(3) mesh_material: vec2<u32>,
}

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) @interpolate(flat) triangle: u32,
    @location(2) @interpolate(flat) material: u32,
}

struct FragmentOut {
    @location(0) radiance: vec4<f32>,
    @location(1) id: u32,
}

@vertex
fn vs_main(in: VertexIn) -> VertexOut {
    return transform_vertex(in);
}

fn transform_vertex(in: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = mvps[in.mesh_material.x] * vec4<f32>(in.position, 1.0);
    out.normal = in.normal;
    out.triangle = in.triangle;
    out.material = in.mesh_material.y;
    return out;
}

// Indexed draws (shared vertices; their `triangle` word is unused): the draw's first
// triangle id comes in as the instance index (each draw is one instance, first_instance =
// its first triangle), and pbr_indexed.wgsl's fragment entry points add primitive_index.
@vertex
fn vs_indexed(in: VertexIn, @builtin(instance_index) first: u32) -> VertexOut {
    var out = transform_vertex(in);
    out.triangle = first;
    return out;
}

// Emission + Σ punctual lights + ao × image light at world point `p` seen along `ray`
// (ShadeCtx::shade8's sum; the untextured path passes ao = 1, which changes nothing).
fn shade_point(brdf: Brdf, n: vec3<f32>, ray: vec3<f32>, p: vec3<f32>, emissive: vec3<f32>,
    ao: f32, pix: vec2<u32>) -> vec3<f32> {
    let v = normalize_or_zero(-ray);
    let nv = shading_nv(dot(n, v));
    let k = smith_k_punctual(brdf.roughness);
    var c = emissive;
    for (var i = 0u; i < frame.flags.x; i++) {
        let li = lights[i];
        let inc = incident(li, p);
        var atten = inc.atten;
        // Only points the light reaches, facing it, ask the map (as shade's light loop).
        if atten > 0.0 && dot(n, inc.l) > 0.0 {
            atten *= shadow_visibility(i, p, n, inc.l, pix);
        }
        let f = eval_cos(brdf, n, v, inc.l, frame.flags2.z, k);
        c += f * li.radiance.xyz * atten;
    }
    if frame.flags.z != 0u {
        c += ibl_shade(brdf, n, v, nv) * ao;
    }
    return finite_or_zero(c);
}

// KHR_materials_clearcoat (brdf::coat_fresnel): what shade_point gave for the material
// below the coat keeps 1 − w, w = clearcoat · Fc(n_c·v); the coat's lobe (the BRDF with
// F0 = f90 = 1, no diffuse, at the coat's roughness and normal n_c) adds w times its light.
fn coated(c: vec3<f32>, m: Material, n_coat: vec3<f32>, ray: vec3<f32>, p: vec3<f32>, ao: f32,
        pix: vec2<u32>) -> vec3<f32> {
    if m.coat.x <= 0.0 {
        return c;
    }
    let v = normalize_or_zero(-ray);
    let w = coat_weight(m, n_coat, v);
    let layer = Brdf(vec3<f32>(1.0), 1.0, vec3<f32>(0.0), m.coat.y, m.coat.z);
    let cl = shade_point(layer, n_coat, ray, p, vec3<f32>(0.0), ao, pix);
    return finite_or_zero(c * (1.0 - w) + cl * w);
}

// The coat's weight w = clearcoat · Fc(n_c·v) (brdf::coat_fresnel8).
fn coat_weight(m: Material, n_coat: vec3<f32>, v: vec3<f32>) -> f32 {
    let x = clamp(1.0 - shading_nv(dot(n_coat, v)), 0.0, 1.0);
    let x2 = x * x;
    return m.coat.x * fma(0.96, x2 * x2 * x, 0.04);
}

// KHR_materials_sheen (brdf::sheen): the Charlie lobe with the Ashikhmin/Neubelt visibility
// on the base normal n; what is below keeps 1 − max(colour)·E(n·v). The image light treats
// the lobe as Lambertian with albedo colour·E(n·v) (as shade's ShadeCtx).
fn charlie_d(nh: f32, alpha: f32) -> f32 {
    let inv = 1.0 / alpha;
    let sin2 = max(1.0 - nh * nh, 0.0);
    var p = 0.0;
    if sin2 > 0.0 {
        p = exp(log(sin2) * (0.5 * inv));
    }
    return (2.0 + inv) * p * (0.5 / PI);
}

fn sheen_albedo(m: Material, nv: f32) -> f32 {
    let t = clamp(nv, 0.0, 1.0) * f32(SHEEN_NODES - 1u);
    let i = min(u32(t), SHEEN_NODES - 2u);
    let f = t - f32(i);
    // A local copy: dynamic indices into a function variable (not a let value).
    var tab = m.sheen_albedo;
    let e0 = tab[i / 4u][i % 4u];
    let e1 = tab[(i + 1u) / 4u][(i + 1u) % 4u];
    return fma(e1 - e0, f, e0);
}

fn sheened(c: vec3<f32>, m: Material, n: vec3<f32>, ray: vec3<f32>, p: vec3<f32>, ao: f32,
        pix: vec2<u32>) -> vec3<f32> {
    if max(m.sheen.x, max(m.sheen.y, m.sheen.z)) <= 0.0 {
        return c;
    }
    let v = normalize_or_zero(-ray);
    let nv = shading_nv(dot(n, v));
    let e_raw = sheen_albedo(m, nv);
    // The lobe normalised to albedo ≤ 1 (brdf::sheen::sheen_norm).
    let norm = 1.0 / max(e_raw, 1.0);
    let e = min(e_raw, 1.0);
    let color = m.sheen.xyz;
    var cs = vec3<f32>(0.0);
    for (var i = 0u; i < frame.flags.x; i++) {
        let li = lights[i];
        let inc = incident(li, p);
        var atten = inc.atten;
        let nl_raw = dot(n, inc.l);
        if atten > 0.0 && nl_raw > 0.0 {
            atten *= shadow_visibility(i, p, n, inc.l, pix);
            let nl = min(nl_raw, 1.0);
            let h = normalize_or_zero(inc.l + v);
            let nh = clamp(dot(n, h), 0.0, 1.0);
            let f = charlie_d(nh, m.sheen.w) * (0.25 / (nl + nv - nl * nv)) * nl;
            cs += color * li.radiance.xyz * (f * atten * norm);
        }
    }
    if frame.flags.z != 0u {
        let lambert = Brdf(vec3<f32>(0.0), 0.0, color * e, 1.0, 1.0);
        cs += ibl_shade(lambert, n, v, nv) * ao;
    }
    let below = 1.0 - max(color.x, max(color.y, color.z)) * e;
    return finite_or_zero(c * below + cs);
}

// What a sheen lets through to the layers below it: 1 − max(colour)·min(E(n·v), 1)
// (brdf::sheen::sheen_below_scale), 1 without a sheen.
fn sheen_below(m: Material, n: vec3<f32>, v: vec3<f32>) -> f32 {
    let top = max(m.sheen.x, max(m.sheen.y, m.sheen.z));
    if top <= 0.0 {
        return 1.0;
    }
    return 1.0 - top * min(sheen_albedo(m, shading_nv(dot(n, v))), 1.0);
}

// ---------------------------------------------------------------------------------------
// transmission (brdf::transmission; shade's shade8_transmit)

// transmission::attenuation: colour^(thickness / distance) per channel; 1 for a thin wall
// (thickness ≤ 0 or NaN) or a distance that is not finite and positive.
fn volume_attenuation(c: vec3<f32>, d: f32, thickness: f32) -> vec3<f32> {
    let finite = (bitcast<u32>(d) & 0x7fffffffu) < 0x7f800000u;
    if is_nan(thickness) || thickness <= 0.0 || !finite || d <= 0.0 {
        return vec3<f32>(1.0);
    }
    return pow(clamp(c, vec3<f32>(0.0), vec3<f32>(1.0)), vec3<f32>(thickness / d));
}

// transmission::transmitted8: T = tint · base · (1 − F_d(n·v)) · (1 − metallic), ≥ 0.
fn transmitted(tint: vec3<f32>, base: vec3<f32>, metallic_in: f32, f0: vec3<f32>, f90: f32,
        nv: f32) -> vec3<f32> {
    let m = clamp(metallic_in, 0.0, 1.0);
    let w = schlick_w(nv);
    let f = vec3<f32>(1.0) - fma(vec3<f32>(f90) - f0, vec3<f32>(w), f0);
    return max(tint * base * f * (1.0 - m), vec3<f32>(0.0));
}

// T below the layers: what the sheen and the clear coat let through scale it (as they
// scale everything below them); `mx` holds the layers' textured factors.
fn transmitted_layered(t: vec3<f32>, mx: Material, n: vec3<f32>, n_coat: vec3<f32>,
        ray: vec3<f32>) -> vec3<f32> {
    let v = normalize_or_zero(-ray);
    var tt = t * sheen_below(mx, n, v);
    if mx.coat.x > 0.0 {
        tt = tt * (1.0 - coat_weight(mx, n_coat, v));
    }
    return finite_or_zero(tt);
}

// A surface point as the blend pass composites it: its radiance S, the colour T that
// multiplies what is behind it (zero when it does not transmit) and its alpha in (0, 1]
// (≤ 0 or NaN: not drawn).
struct Shaded {
    radiance: vec3<f32>,
    transmit: vec3<f32>,
    alpha: f32,
}

// The alpha of a blended fragment: the material's factor × the base colour map's alpha
// (render.rs's alpha8), 1 for a transmissive material that is not alpha-blended.
fn blend_alpha(m: Material, texel_alpha: f32) -> f32 {
    if m.blend.y != 0.0 {
        return 1.0;
    }
    return min(bitcast<f32>(m.flags.z) * texel_alpha, 1.0);
}

// The world position of a fragment from its depth: distance along forward = near / (z/w).
fn world_position(clip: vec4<f32>, ray: vec3<f32>) -> vec3<f32> {
    let dist = frame.eye.w / max(clip.z, 1e-30);
    return frame.eye.xyz + ray * dist;
}

@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> FragmentOut {
    return shade_geometry(in, front);
}

fn shade_geometry(in: VertexOut, front: bool) -> FragmentOut {
    var out: FragmentOut;
    out.radiance = vec4<f32>(shade_plain(in, front).radiance, 1.0);
    out.id = in.triangle;
    return out;
}

fn shade_plain(in: VertexOut, front: bool) -> Shaded {
    let ray = camera_ray(in.clip.xy);
    let p = world_position(in.clip, ray);
    let m = materials[in.material];
    var n = normalize_or_zero(in.normal);
    // Double-sided materials: a back face is shaded with the normal reversed.
    if m.flags.x != 0u && !front {
        n = -n;
    }
    let c = sheened(shade_point(material_brdf(m), n, ray, p, m.emissive_alpha.xyz, 1.0,
        vec2<u32>(in.clip.xy)), m, n, ray, p, 1.0, vec2<u32>(in.clip.xy));
    let radiance = coated(c, m, n, ray, p, 1.0, vec2<u32>(in.clip.xy));
    var t = vec3<f32>(0.0);
    if m.transmission.w > 0.0 {
        let nv = shading_nv(dot(n, normalize_or_zero(-ray)));
        t = transmitted(m.transmission.xyz, m.base_metallic.xyz, m.base_metallic.w,
            m.transmission_fresnel.xyz, m.transmission_fresnel.w, nv);
        t = transmitted_layered(t, m, n, n, ray);
    }
    return Shaded(radiance, t, blend_alpha(m, 1.0));
}

// ---------------------------------------------------------------------------------------
// textured geometry pass (/tmp/texspec.md's per-point model; Rust: shade's textured path)

// TexVertexIn adds uv 2, tangent 4, colour 3 and uv1 2 (gpu::pack::TEXTURED_VERTEX_WORDS).
const TEXTURED_VERTEX_WORDS: u32 = 20u;
const_assert TEXTURED_VERTEX_WORDS == VERTEX_WORDS + 2u + 4u + 3u + 2u;

struct TexVertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) triangle: u32,
    @location(3) mesh_material: vec2<u32>,
    @location(4) uv: vec2<f32>,
    // xyz world tangent (model matrix × object tangent, normalised), w bitangent sign
    @location(5) tangent: vec4<f32>,
    // linear RGB vertex colour (white where the mesh has none); multiplies the base colour
    @location(6) color: vec3<f32>,
    // texture coordinate set 1 (zero where the mesh has none)
    @location(7) uv1: vec2<f32>,
}

struct TexVertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) @interpolate(flat) triangle: u32,
    @location(2) @interpolate(flat) material: u32,
    @location(3) uv: vec2<f32>,
    @location(4) tangent: vec4<f32>,
    @location(5) color: vec3<f32>,
    @location(6) uv1: vec2<f32>,
}

@vertex
fn vs_textured(in: TexVertexIn) -> TexVertexOut {
    return transform_textured(in);
}

fn transform_textured(in: TexVertexIn) -> TexVertexOut {
    var out: TexVertexOut;
    out.clip = mvps[in.mesh_material.x] * vec4<f32>(in.position, 1.0);
    out.normal = in.normal;
    out.triangle = in.triangle;
    out.material = in.mesh_material.y;
    out.uv = in.uv;
    out.tangent = in.tangent;
    out.color = in.color;
    out.uv1 = in.uv1;
    return out;
}

// vs_indexed's twin for textured vertices.
@vertex
fn vs_textured_indexed(in: TexVertexIn, @builtin(instance_index) first: u32) -> TexVertexOut {
    var out = transform_textured(in);
    out.triangle = first;
    return out;
}

// The shading normal: the tangent-space normal `tn_texel` (a normal-map texel) in the frame
// (T, B, N) Gram-Schmidt-built from the interpolated normal and tangent; N where the tangent
// vanishes ("no normal map here").
fn mapped_normal(n: vec3<f32>, t_in: vec3<f32>, s: f32, tn_texel: vec3<f32>,
    scale: f32) -> vec3<f32> {
    // shade::normal_map8: the same threshold, and a map normal that cancels to zero keeps N.
    let tp = t_in - n * dot(n, t_in);
    if !(dot(tp, tp) > 1e-12) {
        return n;
    }
    let t = normalize_or_zero(tp);
    let b = cross(n, t) * s;
    var tn = fma(tn_texel, vec3<f32>(2.0), vec3<f32>(-1.0));
    tn.x *= scale;
    tn.y *= scale;
    let mapped = normalize_or_zero(t * tn.x + b * tn.y + n * tn.z);
    if dot(mapped, mapped) > 0.0 {
        return mapped;
    }
    return n;
}

// Whether extension slot `k` has a texture (Material.flags.w).
fn has_slot(mask: u32, k: u32) -> bool {
    return (mask & (1u << k)) != 0u;
}

@fragment
fn fs_textured(in: TexVertexOut, @builtin(front_facing) front: bool) -> FragmentOut {
    return shade_textured(in, front);
}

fn shade_textured(in: TexVertexOut, front: bool) -> FragmentOut {
    var out: FragmentOut;
    out.radiance = vec4<f32>(shade_textured_point(in, front).radiance, 1.0);
    out.id = in.triangle;
    return out;
}

fn shade_textured_point(in: TexVertexOut, front: bool) -> Shaded {
    // Every sample first, in uniform control flow, each slot at its own transformed uv.
    // The gradients are the quad's derivatives of the interpolated uv (varyings, exact in
    // helper lanes too) mapped by the slot's matrix: computing them from the transformed
    // uv instead differences values loaded from the material buffer, which lavapipe's
    // helper lanes do not load (measured: mean FLIP vs the CPU 0.0106 instead of 0.0026 at
    // 960×540, all of it along triangle edges).
    let m = materials[in.material];
    let x = m.uv_xform;
    // Both coordinate sets side by side (xy set 0, zw set 1); each slot picks its set
    // (x[2k + 1].z) without a branch.
    let uv = vec4<f32>(in.uv, in.uv1);
    let dx = dpdx(uv);
    let dy = dpdy(uv);
    let base_rgba = textureSampleGrad(base_color_tex, base_color_smp,
        xform_uv(x[0], x[1], set_uv(x[1], uv)), xform_d(x[0], set_uv(x[1], dx)),
        xform_d(x[0], set_uv(x[1], dy)));
    let base_texel = base_rgba.rgb;
    let mr_texel = textureSampleGrad(metallic_roughness_tex, metallic_roughness_smp,
        xform_uv(x[2], x[3], set_uv(x[3], uv)), xform_d(x[2], set_uv(x[3], dx)),
        xform_d(x[2], set_uv(x[3], dy))).rgb;
    let normal_texel = textureSampleGrad(normal_tex, normal_smp,
        xform_uv(x[4], x[5], set_uv(x[5], uv)), xform_d(x[4], set_uv(x[5], dx)),
        xform_d(x[4], set_uv(x[5], dy))).rgb;
    let occlusion_texel = textureSampleGrad(occlusion_tex, occlusion_smp,
        xform_uv(x[6], x[7], set_uv(x[7], uv)), xform_d(x[6], set_uv(x[7], dx)),
        xform_d(x[6], set_uv(x[7], dy))).r;
    let emissive_texel = textureSampleGrad(emissive_tex, emissive_smp,
        xform_uv(x[8], x[9], set_uv(x[9], uv)), xform_d(x[8], set_uv(x[9], dx)),
        xform_d(x[8], set_uv(x[9], dy))).rgb;
    // The material extensions' textures (each × its factor, read only where the material
    // has one: extension_mask; shade's and the path tracer's TexturedHit).
    let cc_texel = textureSampleGrad(clearcoat_tex, clearcoat_smp,
        xform_uv(x[10], x[11], set_uv(x[11], uv)), xform_d(x[10], set_uv(x[11], dx)),
        xform_d(x[10], set_uv(x[11], dy))).r;
    let ccr_texel = textureSampleGrad(clearcoat_roughness_tex, clearcoat_roughness_smp,
        xform_uv(x[12], x[13], set_uv(x[13], uv)), xform_d(x[12], set_uv(x[13], dx)),
        xform_d(x[12], set_uv(x[13], dy))).g;
    let ccn_texel = textureSampleGrad(clearcoat_normal_tex, clearcoat_normal_smp,
        xform_uv(x[14], x[15], set_uv(x[15], uv)), xform_d(x[14], set_uv(x[15], dx)),
        xform_d(x[14], set_uv(x[15], dy))).rgb;
    let sheen_texel = textureSampleGrad(sheen_color_tex, sheen_color_smp,
        xform_uv(x[16], x[17], set_uv(x[17], uv)), xform_d(x[16], set_uv(x[17], dx)),
        xform_d(x[16], set_uv(x[17], dy))).rgb;
    // The specular texture's alpha, copied into a grey texture at load.
    let spec_texel = textureSampleGrad(specular_tex, specular_smp,
        xform_uv(x[18], x[19], set_uv(x[19], uv)), xform_d(x[18], set_uv(x[19], dx)),
        xform_d(x[18], set_uv(x[19], dy))).r;
    let spec_color_texel = textureSampleGrad(specular_color_tex, specular_color_smp,
        xform_uv(x[20], x[21], set_uv(x[21], uv)), xform_d(x[20], set_uv(x[21], dx)),
        xform_d(x[20], set_uv(x[21], dy))).rgb;
    let trans_texel = textureSampleGrad(transmission_tex, transmission_smp,
        xform_uv(x[22], x[23], set_uv(x[23], uv)), xform_d(x[22], set_uv(x[23], dx)),
        xform_d(x[22], set_uv(x[23], dy))).r;
    let thick_texel = textureSampleGrad(thickness_tex, thickness_smp,
        xform_uv(x[24], x[25], set_uv(x[25], uv)), xform_d(x[24], set_uv(x[25], dx)),
        xform_d(x[24], set_uv(x[25], dy))).g;

    // Alpha masking (after every sample: derivatives need the whole quad).
    let cutoff = bitcast<f32>(m.flags.y);
    if cutoff >= 0.0 && !(bitcast<f32>(m.flags.z) * base_rgba.a >= cutoff) {
        discard;
    }

    let ray = camera_ray(in.clip.xy);
    let p = world_position(in.clip, ray);
    var n = normalize_or_zero(in.normal);
    var t = in.tangent.xyz;
    var s = select(-1.0, 1.0, in.tangent.w >= 0.0);
    // Double-sided materials: a back face reverses N, T and the bitangent sign.
    if m.flags.x != 0u && !front {
        n = -n;
        t = -t;
        s = -s;
    }
    let ext = m.flags.w;
    var n_coat = n;
    if has_slot(ext, SLOT_CLEARCOAT_NORMAL) {
        n_coat = mapped_normal(n, t, s, ccn_texel, m.coat_ext.x);
    }
    n = mapped_normal(n, t, s, normal_texel, m.factors.z);
    // The layers' factors × their texels, on a copy of the material coated() and sheened()
    // read.
    var mx = m;
    if has_slot(ext, SLOT_CLEARCOAT) {
        mx.coat.x = m.coat.x * cc_texel;
    }
    if has_slot(ext, SLOT_CLEARCOAT_ROUGHNESS) {
        // BrdfParams::coat: clamp_roughness (NaN → 1), α = r².
        var r = 1.0;
        let rin = m.coat_ext.y * ccr_texel;
        if !is_nan(rin) {
            r = clamp(rin, MIN_ROUGHNESS, 1.0);
        }
        mx.coat.y = r;
        mx.coat.z = r * r;
    }
    if has_slot(ext, SLOT_SHEEN_COLOR) {
        mx.sheen = vec4<f32>(m.sheen.xyz * sheen_texel, m.sheen.w);
    }
    // brdf::dielectric_f0_with(f0, colour × texel) and specular × texel.
    var d = m.specular.xyz;
    if has_slot(ext, SLOT_SPECULAR_COLOR) {
        d = min(vec3<f32>(m.specular_ext.w) * (m.specular_ext.xyz * spec_color_texel),
            vec3<f32>(1.0));
    }
    var spec_w = m.specular.w;
    if has_slot(ext, SLOT_SPECULAR) {
        spec_w = m.specular.w * spec_texel;
    }
    let base = m.base_metallic.xyz * base_texel * in.color;
    let metallic = m.base_metallic.w * mr_texel.b;
    let roughness = m.factors.x * mr_texel.g;
    var brdf = brdf_params_specular(base, metallic, roughness, d, spec_w);
    // KHR_materials_transmission: t × its texel; the Lambert lobe keeps 1 − t.
    var tw = m.transmission.w;
    if has_slot(ext, SLOT_TRANSMISSION) {
        tw = tw * trans_texel;
    }
    if m.transmission.w > 0.0 {
        brdf.diffuse = brdf.diffuse * (1.0 - tw);
    }
    let emissive = m.emissive_alpha.xyz * emissive_texel;
    let ao = 1.0 + m.factors.w * (occlusion_texel - 1.0);
    let c = sheened(shade_point(brdf, n, ray, p, emissive, ao, vec2<u32>(in.clip.xy)), mx, n, ray,
        p, ao, vec2<u32>(in.clip.xy));
    let radiance = coated(c, mx, n_coat, ray, p, ao, vec2<u32>(in.clip.xy));
    var tr = vec3<f32>(0.0);
    if m.transmission.w > 0.0 {
        // t · A, A at the textured thickness (per fragment), or the material's t · A × the
        // transmission texel.
        var tint = m.transmission.xyz;
        if has_slot(ext, SLOT_THICKNESS) {
            tint = volume_attenuation(m.volume.xyz, m.volume.w, m.blend.x * thick_texel) * tw;
        } else if has_slot(ext, SLOT_TRANSMISSION) {
            tint = tint * trans_texel;
        }
        // The transmitted share's Fresnel from the textured specular (as brdf_params_specular
        // before the metal mix), else the material's.
        var tf0 = m.transmission_fresnel.xyz;
        var tf90 = m.transmission_fresnel.w;
        if has_slot(ext, SLOT_SPECULAR) || has_slot(ext, SLOT_SPECULAR_COLOR) {
            let wc = clamp(spec_w, 0.0, 1.0);
            tf0 = d * wc;
            tf90 = clamp(16.5 * (d.x + d.y + d.z), 0.0, 1.0) * wc;
        }
        let nv = shading_nv(dot(n, normalize_or_zero(-ray)));
        tr = transmitted_layered(transmitted(tint, base, metallic, tf0, tf90, nv), mx, n,
            n_coat, ray);
    }
    return Shaded(radiance, tr, blend_alpha(m, base_rgba.a));
}

// ---------------------------------------------------------------------------------------
// background pass

@vertex
fn vs_background(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    // One triangle covering the viewport, at depth 0 (the cleared, "nothing here" depth).
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    return vec4<f32>(x, y, 0.0, 1.0);
}

@fragment
fn fs_background(@builtin(position) pos: vec4<f32>) -> FragmentOut {
    var out: FragmentOut;
    out.radiance = vec4<f32>(finite_or_zero(background(camera_ray(pos.xy))), 1.0);
    out.id = NO_TRIANGLE;
    return out;
}

// ---------------------------------------------------------------------------------------
// BRDF test kernel

struct BrdfCase {
    n: vec4<f32>,
    v: vec4<f32>,
    l: vec4<f32>,
    f0_f90: vec4<f32>,
    diffuse_roughness: vec4<f32>,
    // x α, y Smith k, z the geometry term (GEOMETRY_*, u32 bits)
    alpha_k: vec4<f32>,
}

@group(0) @binding(20) var<storage, read> brdf_cases: array<BrdfCase>;
@group(0) @binding(21) var<storage, read_write> brdf_out: array<vec4<f32>>;

@compute @workgroup_size(64)
fn cs_brdf(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&brdf_cases) {
        return;
    }
    let c = brdf_cases[i];
    let p = Brdf(c.f0_f90.xyz, c.f0_f90.w, c.diffuse_roughness.xyz, c.diffuse_roughness.w,
        c.alpha_k.x);
    brdf_out[i] = vec4<f32>(eval_cos(p, c.n.xyz, c.v.xyz, c.l.xyz, bitcast<u32>(c.alpha_k.z),
        c.alpha_k.y), 0.0);
}

// ---------------------------------------------------------------------------------------
// texture probe kernel (gpu::sample_texture_gpu): one material texture, uploaded and
// sampled as the geometry pass does, at explicit (uv, lod)

@group(0) @binding(22) var probe_tex: texture_2d<f32>;
@group(0) @binding(23) var probe_smp: sampler;
// xy uv, z lod
@group(0) @binding(24) var<storage, read> probes: array<vec4<f32>>;

@compute @workgroup_size(64)
fn cs_sample(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if i >= arrayLength(&probes) {
        return;
    }
    let q = probes[i];
    brdf_out[i] = vec4<f32>(textureSampleLevel(probe_tex, probe_smp, q.xy, q.z).rgb, 0.0);
}
