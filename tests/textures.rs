//! Textures: the sampler lane for lane against its scalar twin and an f64 oracle, the
//! per-pixel material and normal-map twins, the built-in textured scene's assets, and the
//! textured rasterizer against the path-traced reference.

use crate::common::{Rng, builtin};
use glam::{DVec3, Vec2, Vec3};
use specula::internals::brdf::surface::{normal_map, normal_map8};
use specula::internals::brdf::{BrdfParams, BrdfParams8};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::procedural;
use specula::internals::simd::{F8, V3x8};
use specula::internals::texture::{ColorSpace, TexelFormat, TextureSet, Wrap, wrap_index};

#[test]
fn builtin_textures_are_what_the_generator_makes() {
    let dir = specula::internals::assets::root().join("textures");
    for img in procedural::textures() {
        let png = procedural::png(&img);
        let path = dir.join(img.name);
        if std::env::var_os("SPECULA_REGENERATE_TEXTURES").is_some() {
            std::fs::write(&path, &png).unwrap();
        }
        let on_disk = std::fs::read(&path).unwrap_or_default();
        assert!(
            on_disk == png,
            "{} differs from src/scene/procedural.rs (regenerate with SPECULA_REGENERATE_TEXTURES=1)",
            path.display()
        );
    }
}

/// A small set of textures with odd sizes and every wrap mode.
fn test_set(rng: &mut Rng) -> TextureSet {
    let mut s = TextureSet::new();
    for (i, (w, h)) in [(7u32, 5u32), (16, 16), (33, 9), (1, 4)]
        .into_iter()
        .enumerate()
    {
        let texels = (0..w * h)
            .map(|_| [rng.f32(), rng.f32() * 4.0, rng.f32(), 1.0])
            .collect();
        let wrap = [
            [Wrap::Repeat, Wrap::Clamp, Wrap::Mirror][i % 3],
            [Wrap::Mirror, Wrap::Repeat, Wrap::Clamp][i % 3],
        ];
        s.add_linear("t", w, h, texels, wrap);
    }
    // 8-bit textures (how PNG and JPEG maps are kept): sRGB and linear, odd sizes.
    for (i, (w, h)) in [(9u32, 6u32), (16, 8), (5, 17)].into_iter().enumerate() {
        let rgba: Vec<u8> = (0..4 * w * h)
            .map(|_| (rng.next_u64() % 256) as u8)
            .collect();
        let space = [ColorSpace::Srgb, ColorSpace::Linear][i % 2];
        let wrap = [[Wrap::Repeat, Wrap::Mirror], [Wrap::Clamp, Wrap::Repeat]][i % 2];
        s.add_rgba8("t8", w, h, &rgba, space, wrap);
    }
    s
}

/// The trilinear sample written out directly from the definition, in f64.
fn oracle(s: &TextureSet, tex: u32, uv: Vec2, dx: Vec2, dy: Vec2) -> DVec3 {
    let info = &s.textures[tex as usize];
    let (w, h) = (info.width() as f64, info.height() as f64);
    let rho2 = ((dx.x as f64 * w).powi(2) + (dx.y as f64 * h).powi(2))
        .max((dy.x as f64 * w).powi(2) + (dy.y as f64 * h).powi(2));
    let top = (info.levels.len() - 1) as f64;
    let lod = if rho2 > 0.0 { 0.5 * rho2.log2() } else { 0.0 };
    let lod = lod.clamp(0.0, top);
    let bilinear = |l: usize| {
        let lv = info.levels[l];
        let x = uv.x as f64 * lv.width as f64 - 0.5;
        let y = uv.y as f64 * lv.height as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let t = |i: f64, j: f64| {
            let xi = wrap_index(i as i64, lv.width, info.wrap[0]);
            let yi = wrap_index(j as i64, lv.height, info.wrap[1]);
            let p = s.texel(info.format, lv.offset + yi * lv.width + xi);
            DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
        };
        let a = t(x0, y0) * (1.0 - fx) + t(x0 + 1.0, y0) * fx;
        let b = t(x0, y0 + 1.0) * (1.0 - fx) + t(x0 + 1.0, y0 + 1.0) * fx;
        a * (1.0 - fy) + b * fy
    };
    let l0 = lod.floor();
    let c0 = bilinear(l0 as usize);
    if l0 as usize + 1 > top as usize {
        return c0;
    }
    c0 * (1.0 - (lod - l0)) + bilinear(l0 as usize + 1) * (lod - l0)
}

#[test]
fn sampler_lanes_equal_scalar_and_match_the_f64_oracle() {
    let mut rng = Rng(0x7e57);
    let s = test_set(&mut rng);
    let n_tex = s.textures.len() as u32;
    let mut worst = 0.0f64;
    for case in 0..4000 {
        // Half the spans read one texture (the common case), half mix textures per lane.
        let one = rng.next_u64() % n_tex as u64;
        let tex: [u32; 8] = std::array::from_fn(|_| {
            if case % 2 == 0 {
                one as u32
            } else {
                (rng.next_u64() % n_tex as u64) as u32
            }
        });
        let mut g = || std::array::from_fn::<f32, 8, _>(|_| rng.range(-2.5, 3.5));
        let (u, v) = (g(), g());
        // Derivatives from magnified (1e-4) to far beyond the coarsest level (2).
        let mut d = || {
            std::array::from_fn::<f32, 8, _>(|_| {
                let e = rng.range(-4.0, 0.5);
                10f32.powf(e) * if rng.f32() < 0.5 { -1.0 } else { 1.0 }
            })
        };
        let (ux, vx, uy, vy) = (d(), d(), d(), d());
        let out = s.sample_grad8(
            tex,
            F8::from(u),
            F8::from(v),
            F8::from(ux),
            F8::from(vx),
            F8::from(uy),
            F8::from(vy),
        );
        for i in 0..8 {
            let (uv, dx, dy) = (
                Vec2::new(u[i], v[i]),
                Vec2::new(ux[i], vx[i]),
                Vec2::new(uy[i], vy[i]),
            );
            let scalar = s.sample_grad(tex[i], uv, dx, dy);
            assert_eq!(out.lane(i), scalar, "lane {i} case {case}");
            let o = oracle(&s, tex[i], uv, dx, dy);
            let e = (scalar.as_dvec3() - o).abs().max_element();
            worst = worst.max(e);
        }
    }
    println!("sampler vs f64 oracle: worst absolute error {worst:.2e} (texels in [0, 4])");
    // The sampler's lod comes from `log2_approx` (≤ 2.5e-5 off, tested below); between two
    // levels whose texels differ by up to 4 that moves a result by ≤ 1e-4. Measured 1.8e-5
    // (3.6e-7 with an exact log2: the f32 weights alone).
    assert!(worst < 1e-4, "worst {worst}");
}

/// 8-bit textures stay 8-bit: level 0 decodes to exactly the values the f32 pool held
/// (sRGB curve of `byte / 255`, linear `byte / 255`), mips are the linear mean within half a
/// code, every code survives a decode/encode round trip, and a 2048² map with its mips
/// takes ≤ 6 bytes a texel.
#[test]
fn eight_bit_textures_decode_exactly_and_stay_small() {
    use specula::internals::texture::srgb_to_linear;
    let mut s = TextureSet::new();
    let (w, h) = (256u32, 4u32);
    // Every code in every channel.
    let rgba: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            let c = (i % 256) as u8;
            [c, 255 - c, c.wrapping_mul(7), c]
        })
        .collect();
    let srgb = s.add_rgba8("srgb", w, h, &rgba, ColorSpace::Srgb, [Wrap::Repeat; 2]);
    let lin = s.add_rgba8("lin", w, h, &rgba, ColorSpace::Linear, [Wrap::Repeat; 2]);
    for (tex, decode) in [
        (srgb, srgb_to_linear as fn(f32) -> f32),
        (lin, (|c| c) as fn(f32) -> f32),
    ] {
        let info = s.textures[tex as usize].clone();
        assert_ne!(info.format, TexelFormat::Float);
        let l0 = s.level_texels(tex, 0);
        for (i, t) in l0.iter().enumerate() {
            let p = &rgba[4 * i..4 * i + 4];
            let want = [
                decode(p[0] as f32 / 255.0),
                decode(p[1] as f32 / 255.0),
                decode(p[2] as f32 / 255.0),
                p[3] as f32 / 255.0,
            ];
            assert_eq!(*t, want, "texel {i} of {}", info.name);
        }
        // Level 1 (128×2): each texel the mean of a 2×2 block of level 0, re-quantised to
        // the nearest code: no code's value lies nearer the exact mean (up to the encoder's
        // 16-bit quantisation of the mean, 1.5e-5 wide).
        let codes = |c: usize| -> Vec<f64> {
            (0..256)
                .map(|k| {
                    let v = k as f32 / 255.0;
                    (if c < 3 { decode(v) } else { v }) as f64
                })
                .collect()
        };
        let l1 = s.level_texels(tex, 1);
        let (w1, _) = (info.levels[1].width, info.levels[1].height);
        for (i, t) in l1.iter().enumerate() {
            let (x, y) = (i as u32 % w1, i as u32 / w1);
            let mut mean = [0.0f64; 4];
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let q = l0[((2 * y + dy) * w + 2 * x + dx) as usize];
                for c in 0..4 {
                    mean[c] += q[c] as f64 / 4.0;
                }
            }
            for c in 0..4 {
                let best = codes(c)
                    .iter()
                    .map(|v| (v - mean[c]).abs())
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    (t[c] as f64 - mean[c]).abs() <= best + 1.6e-5,
                    "{}: level 1 texel {i} channel {c}: {} vs mean {}",
                    info.name,
                    t[c],
                    mean[c]
                );
            }
        }
    }
    // A uniform texture keeps its code on every level (decode → mean → encode is exact).
    let grey: Vec<u8> = (0..64 * 64).flat_map(|_| [3u8, 128, 250, 77]).collect();
    let g = s.add_rgba8("grey", 64, 64, &grey, ColorSpace::Srgb, [Wrap::Clamp; 2]);
    let levels = s.textures[g as usize].levels.len();
    let top = s.level_texels(g, levels - 1);
    assert_eq!(top, vec![s.level_texels(g, 0)[0]]);
    // Memory: a 2048² 8-bit map with its 12 levels.
    let mut big = TextureSet::new();
    let before = big.resident_bytes();
    let px = vec![200u8; 2048 * 2048 * 4];
    big.add_rgba8("big", 2048, 2048, &px, ColorSpace::Srgb, [Wrap::Repeat; 2]);
    let per_texel = (big.resident_bytes() - before) as f64 / (2048.0 * 2048.0);
    assert!(per_texel <= 6.0, "{per_texel} bytes a texel");
}

#[test]
fn log2_approx_is_within_2_5e_5_and_its_lanes_equal_scalar() {
    use specula::internals::texture::{log2_approx, log2_approx8};
    let mut worst = 0.0f64;
    let mut x = 1e-30f32;
    while x < 1e30 {
        let xs: [f32; 8] = std::array::from_fn(|i| x * (1.0 + i as f32 * 0.123));
        let l8 = log2_approx8(F8::from(xs)).to_array();
        for i in 0..8 {
            assert_eq!(l8[i], log2_approx(xs[i]));
            worst = worst.max((l8[i] as f64 - (xs[i] as f64).log2()).abs());
        }
        x *= 1.37;
    }
    println!("log2_approx: worst absolute error {worst:.2e}");
    assert!(worst < 2.5e-5, "worst {worst}");
    assert!(log2_approx(0.0) < -126.0 && log2_approx(f32::INFINITY) > 127.0);
}

#[test]
fn wrap_modes_at_the_sampler() {
    let mut rng = Rng(3);
    let s = test_set(&mut rng);
    let z = Vec2::ZERO;
    // Texture 2 (16×16): clamp in u, repeat in v.
    let at = |t: u32, u: f32, v: f32| s.sample_grad(t, Vec2::new(u, v), z, z);
    // Shifted coordinates are equal up to f32 rounding of u·size (a few ulps of the weights).
    let same = |a: Vec3, b: Vec3| assert!((a - b).abs().max_element() < 1e-5, "{a:?} vs {b:?}");
    // Texture 3 (16×16): clamp in u, repeat in v.
    same(at(3, 1.7, 0.3), at(3, 1.0, 0.3));
    same(at(3, 0.4, 1.3), at(3, 0.4, 0.3));
    assert!((at(3, 0.4, 0.3) - at(3, 0.4, 0.6)).abs().max_element() > 1e-3);
    // Texture 2 (7×5): repeat in u, mirror in v.
    same(at(2, 1.25, 0.5), at(2, 0.25, 0.5));
    same(at(2, 0.25, -0.2), at(2, 0.25, 0.2));
    same(at(2, 0.25, 1.2), at(2, 0.25, 0.8));
    // NaN coordinates read a texel, not garbage.
    assert!(at(2, f32::NAN, f32::INFINITY).is_finite());
}

#[test]
fn per_pixel_material_and_normal_map_lanes_equal_scalar() {
    let mut rng = Rng(0xb0b);
    for _ in 0..2000 {
        let base: [Vec3; 8] = std::array::from_fn(|_| Vec3::new(rng.f32(), rng.f32(), rng.f32()));
        let mut g = || std::array::from_fn::<f32, 8, _>(|_| rng.range(-0.1, 1.1));
        let (m, r, f) = (g(), g(), g());
        let p8 = BrdfParams8::new8(
            V3x8::from_lanes(base),
            F8::from(m),
            F8::from(r),
            F8::from(f),
        );
        for i in 0..8 {
            let p = BrdfParams::new(base[i], m[i], r[i], f[i]);
            assert_eq!(p8.f0.lane(i), p.f0);
            assert_eq!(p8.diffuse.lane(i), p.diffuse);
            assert_eq!(p8.f90.to_array()[i], p.f90);
            assert_eq!(p8.alpha.to_array()[i], p.alpha);
        }
        let mut v3 = |s: f32| -> [Vec3; 8] {
            std::array::from_fn(|_| Vec3::new(rng.range(-s, s), rng.range(-s, s), rng.range(-s, s)))
        };
        let n: [Vec3; 8] = v3(1.0).map(|v| v.normalize_or(Vec3::Y));
        let t = v3(2.0);
        let tn = v3(1.0);
        let sign: [f32; 8] = std::array::from_fn(|i| if i % 3 == 0 { -1.0 } else { 1.0 });
        let o = normal_map8(
            V3x8::from_lanes(n),
            V3x8::from_lanes(t),
            F8::from(sign),
            V3x8::from_lanes(tn),
        );
        for i in 0..8 {
            let s = normal_map(n[i], t[i], sign[i], tn[i]);
            let e = (o.lane(i) - s).abs().max_element();
            // The 8-lane normalisation and dot products round differently from glam's
            // (measured up to ~6e-7 on unit vectors); allow 2e-6.
            assert!(e < 2e-6, "lane {i}: {:?} vs {s:?}", o.lane(i));
        }
    }
}

#[test]
fn normal_map_tilts_toward_image_up() {
    // A map whose every texel tilts the normal toward the image's top (green > ½): on the
    // built-in's floor orientation (plane facing +Y, v running toward +z), image-up is −z,
    // so the shaded normal must lean to −z. This pins the tangent convention (MikkTSpace
    // fed (u, 1 − v), bitangent = sign · n × t) that all three renderers share.
    let dir = crate::common::temp_dir("normal_map_up");
    let tn = Vec3::new(0.0, 0.6, 0.8);
    let texel = ((tn * 0.5 + 0.5) * 255.0).round();
    let img = image::RgbaImage::from_pixel(
        4,
        4,
        image::Rgba([texel.x as u8, texel.y as u8, texel.z as u8, 255]),
    );
    img.save(dir.join("n.png")).unwrap();
    let toml = r#"
[camera]
eye = [0.0, 3.0, 0.0001]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
[image]
width = 32
height = 32
[[material]]
name = "m"
normal_map = "n.png"
[[mesh]]
plane = { size = [4.0, 4.0] }
material = "m"
"#;
    let s =
        specula::internals::scene::file::parse_str(toml, &dir.join("s.toml"), &dir, "s").unwrap();
    assert!(s.is_textured());
    let opts = RenderOptions {
        debug: specula::internals::shade::DebugView::Normals,
        ..RenderOptions::default()
    };
    let (frame, _) = render::render(&s, 32, 32, None, opts);
    let c = frame.linear()[16 * 32 + 16];
    let n = c * 2.0 - Vec3::ONE;
    let expect = Vec3::new(0.0, 0.8, -0.6);
    assert!(
        (n - expect).length() < 0.02,
        "normal {n:?}, expected {expect:?}"
    );
}

#[test]
fn textured_builtin_uses_its_textures() {
    let (w, h) = (96, 54);
    let s = builtin("textured", w, h);
    assert!(s.is_textured());
    let (a, st) = render::render(&s, w, h, None, RenderOptions::default());
    assert_eq!(st.variant.map(|v| v.name()), Some("lights+textures"));
    let mut plain = s.clone();
    for m in &mut plain.materials {
        m.textures = Default::default();
    }
    let (b, st) = render::render(&plain, w, h, None, RenderOptions::default());
    assert_eq!(st.variant.map(|v| v.name()), Some("lights"));
    let (la, lb) = (a.linear(), b.linear());
    let differ = la
        .iter()
        .zip(&lb)
        .filter(|(x, y)| (**x - **y).abs().max_element() > 0.05)
        .count();
    // The textures change most of the frame (floor and wall cover ~all of it).
    assert!(
        differ > la.len() / 2,
        "only {differ} of {} pixels changed",
        la.len()
    );
    assert!(la.iter().all(|c| c.is_finite()));
}

/// The built-in textured scene with its textures magnified (uvs × 0.03, so a texel covers
/// several pixels even at the floor's grazing back): the rasterizer then reads level 0, as
/// the path tracer does. (At × 0.15 the back of the floor is minified — lod > 0 mixes gold
/// and white squares there, worst error 58× — and at × 0.06 a few grazing pixels still
/// are: worst 1.6e-2, mean 1.9e-5. That is the mip filter at work, tested elsewhere.)
fn magnified_textured(w: u32, h: u32) -> specula::internals::scene::Scene {
    let mut s = builtin("textured", w, h);
    for m in &mut s.meshes {
        for uv in &mut m.uvs {
            *uv *= 0.03;
        }
    }
    s
}

/// Rasterizer against the pixel-centre reference with punctual lights only, over interior
/// pixels (the 3×3 neighbourhood shows one triangle): (pixels compared, worst, mean relative
/// error).
fn punctual_agreement(
    mut s: specula::internals::scene::Scene,
    w: u32,
    h: u32,
) -> (usize, f32, f64) {
    s.environment.lighting = false;
    s.environment.background = false;
    // The reference below has visibility off: the rasterizer without shadows.
    s.shadows = false;
    let (frame, _) = render::render(&s, w, h, None, RenderOptions::default());
    let (env, _) = specula::internals::env::load::load_environment(&s.environment).unwrap();
    let set = specula::internals::pathtrace::ReferenceSettings {
        visibility: false,
        pixel_centres: true,
        ..specula::internals::pathtrace::ReferenceSettings::for_scene(&s, 1)
    };
    let reference = specula::internals::pathtrace::render_reference(&s, &env, &set, false).unwrap();
    let ids = frame.id_rows();
    let raster = frame.linear();
    let peak = reference
        .radiance
        .iter()
        .map(|c| c.max_element())
        .fold(0.0, f32::max);
    let (mut compared, mut worst, mut sum) = (0, 0.0f32, 0.0f64);
    let wu = w as usize;
    for y in 1..h as usize - 1 {
        for x in 1..wu - 1 {
            let id = ids[y * wu + x];
            let interior = id != specula::internals::scene::NO_TRIANGLE
                && (0..9).all(|k| ids[(y + k / 3 - 1) * wu + x + k % 3 - 1] == id);
            if !interior {
                continue;
            }
            let (a, b) = (raster[y * wu + x], reference.radiance[y * wu + x]);
            let e = ((a - b).abs() / b.max(Vec3::splat(1e-3 * peak))).max_element();
            worst = worst.max(e);
            sum += e as f64;
            compared += 1;
        }
    }
    (compared, worst, sum / compared.max(1) as f64)
}

#[test]
fn textured_punctual_lights_agree_with_the_reference_inside_triangles() {
    let (w, h) = (160, 90);
    let (compared, worst, mean) = punctual_agreement(magnified_textured(w, h), w, h);
    println!("textured punctual agreement: {compared} px, worst {worst:.2e}, mean {mean:.2e}");
    assert!(compared > 5000, "only {compared} interior pixels");
    // Same texel fetches (level 0, bilinear) and the same per-point material, normal map
    // and BRDF on both sides; what differs is the uv at the pixel (barycentrics from the
    // matrix vs the ray hit, ~1e-6) and the position (from depth vs the hit). Measured:
    // worst 1.4e-4, mean 1.6e-5; the bounds are the untextured test's 1e-3 for the worst
    // pixel and 1e-4 for the mean.
    assert!(mean < 1e-4, "mean relative error {mean}");
    assert!(worst < 1e-3, "worst relative error {worst}");
}

/// The magnified textured scene with a different colour at every vertex.
pub fn with_vertex_colours(
    mut s: specula::internals::scene::Scene,
) -> specula::internals::scene::Scene {
    let palette = [
        Vec3::new(1.0, 0.4, 0.2),
        Vec3::new(0.2, 1.0, 0.5),
        Vec3::new(0.3, 0.5, 1.0),
        Vec3::new(0.9, 0.9, 0.1),
    ];
    for m in &mut s.meshes {
        m.colors = (0..m.positions.len()).map(|i| palette[i % 4]).collect();
    }
    s
}

/// The scene with a different uv transform (KHR_texture_transform) on every texture slot.
pub fn with_uv_transforms(
    mut s: specula::internals::scene::Scene,
) -> specula::internals::scene::Scene {
    use specula::internals::texture::khr_uv_transform;
    for m in &mut s.materials {
        for (k, t) in m.uv_transforms.iter_mut().enumerate() {
            let k = k as f32;
            *t = khr_uv_transform(
                [0.1 * k, -0.2 + 0.05 * k],
                0.3 + 0.4 * k,
                [1.2 - 0.1 * k, 0.7 + 0.2 * k],
            );
        }
    }
    s
}

/// A variant of the magnified textured scene agrees with the reference as tightly as the
/// plain one (the bounds of `textured_punctual_lights_agree…`: the variant's inputs are
/// interpolated or mapped exactly alike on both sides), and changes more than
/// `min_changed` of the frame against the plain scene (so the feature is really used).
fn assert_variant_agrees_and_changes(
    label: &str,
    s: specula::internals::scene::Scene,
    min_changed: f64,
) {
    let (w, h) = (s.image.width, s.image.height);
    let (compared, worst, mean) = punctual_agreement(s.clone(), w, h);
    println!("{label} punctual agreement: {compared} px, worst {worst:.2e}, mean {mean:.2e}");
    assert!(compared > 5000, "only {compared} interior pixels");
    assert!(mean < 1e-4, "mean relative error {mean}");
    assert!(worst < 1e-3, "worst relative error {worst}");
    let opts = RenderOptions::default();
    let (a, _) = render::render(&s, w, h, None, opts);
    let (b, _) = render::render(&magnified_textured(w, h), w, h, None, opts);
    let differ = a
        .linear()
        .iter()
        .zip(b.linear())
        .filter(|(x, y)| (**x - *y).abs().max_element() > 0.02)
        .count();
    let frac = differ as f64 / (w * h) as f64;
    assert!(frac > min_changed, "{label} changed only {differ} pixels");
}

#[test]
fn uv_transforms_agree_with_the_reference_and_change_the_image() {
    // Measured: worst 2.6e-4, mean 3.7e-5.
    let s = with_uv_transforms(magnified_textured(160, 90));
    assert_variant_agrees_and_changes("uv transforms", s, 0.25);
}

#[test]
fn uv_transform_scales_the_mip_level() {
    // Scaling uvs by 8 must pick a level 3 higher: a magnified checker then reads its mean.
    let (w, h) = (32, 32);
    let dir = crate::common::temp_dir("uv_transform_lod");
    let base =
        std::fs::canonicalize(specula::internals::assets::root().join("textures/checker_base.png"))
            .unwrap();
    let toml = format!(
        "[camera]\neye = [0.0, 10.0, 0.0001]\ntarget = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, -1.0]\nfov_y = 10.0\n[[material]]\nname = \"m\"\nbase_color = [1.0, 1.0, 1.0]\nbase_color_map = \"{}\"\n[[mesh]]\nplane = {{ size = [2.0, 2.0], uv_scale = [32.0, 32.0] }}\nmaterial = \"m\"\n",
        base.display()
    );
    let mut s =
        specula::internals::scene::file::parse_str(&toml, &dir.join("s.toml"), &dir, "s").unwrap();
    let opts = RenderOptions {
        debug: specula::internals::shade::DebugView::BaseColor,
        ..RenderOptions::default()
    };
    let spread = |s: &specula::internals::scene::Scene| {
        let (f, _) = render::render(s, w, h, None, opts);
        // Blue: the channel in which the two squares differ most (0.67 against 0.12).
        let l: Vec<f32> = f.linear().iter().map(|c| c.z).collect();
        l.iter().cloned().fold(f32::MIN, f32::max) - l.iter().cloned().fold(f32::MAX, f32::min)
    };
    // 32 tiles: ~112 texels a pixel, already near the mean.
    let plain = spread(&s);
    s.materials[0].uv_transforms[specula::internals::scene::slot::BASE_COLOR] =
        specula::internals::texture::khr_uv_transform([0.0, 0.0], 0.0, [1.0 / 64.0, 1.0 / 64.0]);
    // Scaled down 64×: 1.75 texels a pixel, the squares (16 texels) visible again.
    let scaled = spread(&s);
    assert!(
        plain < 0.02 && scaled > 0.3,
        "spread {plain} untransformed, {scaled} scaled"
    );
}

#[test]
fn vertex_colours_agree_with_the_reference_and_change_the_image() {
    // Measured: worst 1.4e-4, mean 1.6e-5 (as without colours).
    let s = with_vertex_colours(magnified_textured(160, 90));
    assert!(s.has_vertex_colors());
    assert_variant_agrees_and_changes("vertex colours", s, 0.5);
}

#[test]
fn textured_image_light_error_is_bounded() {
    use specula::internals::env::ibl::{Ibl, IblSettings};
    use specula::internals::shade::ImageLight;
    let (w, h) = (96, 54);
    let mut s = builtin("textured", w, h);
    // The reference below has visibility off: the rasterizer without shadows.
    s.shadows = false;
    let ibl = Ibl::uncached(&s.environment, &IblSettings::default()).unwrap();
    let (frame, _) = render::render(
        &s,
        w,
        h,
        Some(&ibl as &dyn ImageLight),
        RenderOptions::default(),
    );
    let set = specula::internals::pathtrace::ReferenceSettings {
        visibility: false,
        ..specula::internals::pathtrace::ReferenceSettings::for_scene(&s, 64)
    };
    let reference =
        specula::internals::pathtrace::render_reference(&s, ibl.env_map(), &set, false).unwrap();
    let (m, _) =
        specula::internals::compare::compare(&reference.radiance, &frame.linear(), w, h).unwrap();
    println!("textured, default IBL vs 64 spp reference: {}", m.report());
    // Measured: FLIP mean 0.132, relMSE 0.141 (96×54). Besides the split-sum error of the
    // untextured case (0.171 on spheres), the floor's checker is minified many times: the
    // reference integrates the texture over each pixel's area, the rasterizer reads one
    // isotropic trilinear sample, which over-blurs along the grazing direction. Bounds
    // ~25% above the measured values.
    assert!(m.flip_mean < 0.165, "FLIP mean {}", m.flip_mean);
    assert!(m.relmse < 0.18, "relMSE {}", m.relmse);
}

#[test]
fn minified_texture_reads_its_mean_and_magnified_its_texels() {
    // A checker (128 texels, 16-texel squares) seen from straight above; the view spans
    // 1.75 of the 2-unit plane, so a pixel covers 3.5 · tiles texels per side. With 256 tiles
    // (~900 texels a pixel) every pixel must read the texture's linear mean (the coarse mip
    // levels); with ¼ tile (0.875 texel a pixel: level 0) the two square colours themselves.
    let dir = crate::common::temp_dir("minified_checker");
    let base =
        std::fs::canonicalize(specula::internals::assets::root().join("textures/checker_base.png"))
            .unwrap();
    let run = |tiles: f32| {
        let toml = format!(
            r#"
[camera]
eye = [0.0, 10.0, 0.0001]
target = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
fov_y = 10.0
[[material]]
name = "m"
base_color = [1.0, 1.0, 1.0]
base_color_map = "{}"
[[mesh]]
plane = {{ size = [2.0, 2.0], uv_scale = [{tiles}, {tiles}] }}
material = "m"
"#,
            base.display()
        );
        let s = specula::internals::scene::file::parse_str(&toml, &dir.join("s.toml"), &dir, "s")
            .unwrap();
        let opts = RenderOptions {
            debug: specula::internals::shade::DebugView::BaseColor,
            ..RenderOptions::default()
        };
        let (frame, _) = render::render(&s, 32, 32, None, opts);
        frame.linear()
    };
    let lin = |c: [u8; 3]| {
        Vec3::from_array(c.map(|v| specula::internals::texture::srgb_to_linear(v as f32 / 255.0)))
    };
    let (a, b) = (lin([230, 226, 214]), lin([214, 178, 96]));
    let mean = (a + b) * 0.5;
    // fov 10° at distance 10: the view is 1.75 wide, inside the 2-wide plane: all covered.
    for c in run(256.0) {
        assert!(
            (c - mean).abs().max_element() < 0.01,
            "{c:?} vs mean {mean:?}"
        );
    }
    let near = |c: Vec3, t: Vec3| (c - t).abs().max_element() < 0.01;
    let px = run(0.25);
    let exact = px.iter().filter(|c| near(**c, a) || near(**c, b)).count();
    // Squares are ~18 pixels wide: all but the pixels on a square's bilinear edge read one
    // square's colour.
    assert!(
        exact > px.len() * 3 / 4,
        "{exact} of {} pixels read a square colour",
        px.len()
    );
}

#[test]
fn bad_texture_files_are_one_line_errors_naming_the_file() {
    let dir = crate::common::temp_dir("bad_textures");
    std::fs::write(dir.join("garbage.png"), b"\x89PNG\r\n\x1a\nnot really").unwrap();
    let scene = |map: &str, extra: &str| {
        format!(
            "[camera]\neye = [0.0, 1.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n[[material]]\nname = \"m\"\n{map}\n{extra}\n[[mesh]]\nplane = {{ size = [1.0, 1.0] }}\nmaterial = \"m\"\n"
        )
    };
    let load = |text: String| {
        specula::internals::scene::file::parse_str(&text, &dir.join("s.toml"), &dir, "s")
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    let cases = [
        (
            r#"base_color_map = "missing.png""#,
            "",
            ["missing.png", "not found"],
        ),
        (
            r#"normal_map = "garbage.png""#,
            "",
            ["garbage.png", "cannot decode texture"],
        ),
        (
            r#"base_color_map = "garbage.png""#,
            r#"wrap = "wobble""#,
            ["s.toml", "unknown wrap 'wobble'"],
        ),
        (
            "occlusion_strength = 2.0",
            "",
            ["s.toml", "occlusion_strength"],
        ),
    ];
    for (map, extra, needles) in cases {
        let e = load(scene(map, extra));
        assert!(
            needles.iter().all(|n| e.contains(n)) && !e.contains('\n'),
            "{map}: {e}"
        );
    }
}

#[test]
fn oversized_textures_are_refused_before_decoding_them_all() {
    let mut set = TextureSet::new();
    let big = image::RgbaImage::new(specula::internals::texture::MAX_TEXTURE_DIM + 1, 1);
    let mut png = Vec::new();
    image::DynamicImage::ImageRgba8(big)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    let e = set
        .add_encoded(
            &png,
            std::path::Path::new("wide.png"),
            specula::internals::texture::ColorSpace::Srgb,
            [Wrap::Repeat; 2],
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("wide.png") && e.contains("8193x1"), "{e}");
}

#[test]
fn textured_mesh_without_uvs_warns() {
    // An OBJ without `vt` lines: a textured material on it is read at (0, 0), with a
    // warning naming the mesh and the material, and the frame stays finite.
    let dir = crate::common::temp_dir("textured_no_uvs");
    std::fs::write(
        dir.join("tri.obj"),
        "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n",
    )
    .unwrap();
    let base =
        std::fs::canonicalize(specula::internals::assets::root().join("textures/checker_base.png"))
            .unwrap();
    let toml = format!(
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n[[material]]\nname = \"m\"\nbase_color_map = \"{}\"\n[[mesh]]\nobj = \"tri.obj\"\nmaterial = \"m\"\n",
        base.display()
    );
    let s =
        specula::internals::scene::file::parse_str(&toml, &dir.join("s.toml"), &dir, "s").unwrap();
    assert!(
        s.warnings
            .iter()
            .any(|w| w.contains("no texture coordinates") && w.contains("'m'")),
        "{:?}",
        s.warnings
    );
    let (frame, _) = render::render(&s, 32, 18, None, RenderOptions::default());
    assert!(frame.linear().iter().all(|c| c.is_finite()));
}

#[test]
fn textured_sphere_shows_its_checker_without_a_seam_gap() {
    // The sphere primitive's uvs, seen across the seam: a checker on it shows both square
    // colours, each on more than a fifth of the sphere's pixels (without uvs it would read
    // one texel everywhere, with a wrapped seam the mean colour along it).
    let dir = crate::common::temp_dir("textured_sphere");
    let base =
        std::fs::canonicalize(specula::internals::assets::root().join("textures/checker_base.png"))
            .unwrap();
    let toml = format!(
        "[camera]\neye = [3.0, 0.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nfov_y = 50.0\n[[material]]\nname = \"m\"\nbase_color = [1.0, 1.0, 1.0]\nbase_color_map = \"{}\"\nwrap = \"clamp\"\n[[mesh]]\nsphere = {{ radius = 1.0 }}\nmaterial = \"m\"\n",
        base.display()
    );
    let s =
        specula::internals::scene::file::parse_str(&toml, &dir.join("s.toml"), &dir, "s").unwrap();
    assert!(
        s.warnings
            .iter()
            .all(|w| !w.contains("texture coordinates"))
    );
    let opts = RenderOptions {
        debug: specula::internals::shade::DebugView::BaseColor,
        ..RenderOptions::default()
    };
    // Looking along −X at the seam (u = 0 | 1 faces +X).
    let (frame, _) = render::render(&s, 64, 64, None, opts);
    let ids = frame.id_rows();
    let lin = |c: [u8; 3]| {
        Vec3::from_array(c.map(|v| specula::internals::texture::srgb_to_linear(v as f32 / 255.0)))
    };
    let (a, b) = (lin([230, 226, 214]), lin([214, 178, 96]));
    let px: Vec<Vec3> = frame
        .linear()
        .into_iter()
        .zip(ids)
        .filter(|(_, id)| *id != specula::internals::scene::NO_TRIANGLE)
        .map(|(c, _)| c)
        .collect();
    let near = |c: &Vec3, t: Vec3| (*c - t).abs().max_element() < 0.02;
    let (na, nb) = (
        px.iter().filter(|c| near(c, a)).count(),
        px.iter().filter(|c| near(c, b)).count(),
    );
    assert!(
        na > px.len() / 5 && nb > px.len() / 5,
        "{na} light, {nb} gold of {}",
        px.len()
    );
}

/// A cut-out: an alpha-masked quad (a disc of alpha 1 in a 64² texture, 0 around it,
/// cutoff ½) in front of a grey wall, the quad first in mesh order so that a wrong
/// hierarchical-depth update would hide the wall behind the quad's transparent corners.
/// Triangle ids: 0, 1 the quad, 2, 3 the wall.
pub fn cutout_scene(w: u32, h: u32) -> specula::internals::scene::Scene {
    let dir = crate::common::temp_dir(&format!("cutout_{w}x{h}"));
    let img = image::RgbaImage::from_fn(64, 64, |x, y| {
        let (dx, dy) = (x as f32 + 0.5 - 32.0, y as f32 + 0.5 - 32.0);
        let inside = dx * dx + dy * dy < 24.0 * 24.0;
        image::Rgba([
            200,
            120 + (x * 2) as u8,
            60 + (y * 2) as u8,
            if inside { 255 } else { 0 },
        ])
    });
    img.save(dir.join("disc.png")).unwrap();
    let toml = format!(
        r#"
[camera]
eye = [0.3, 0.2, 3.0]
target = [0.0, 0.0, 0.0]
fov_y = 40.0
[image]
width = {w}
height = {h}
[[material]]
name = "cut"
base_color = [1.0, 1.0, 1.0]
roughness = 0.4
base_color_map = "disc.png"
alpha_cutoff = 0.5
wrap = "clamp"
[[material]]
name = "wall"
base_color = [0.5, 0.5, 0.5]
[[mesh]]
plane = {{ size = [1.6, 1.6] }}
material = "cut"
rotate = [90.0, 0.0, 0.0]
translate = [0.0, 0.0, 0.5]
[[mesh]]
plane = {{ size = [6.0, 6.0] }}
material = "wall"
rotate = [90.0, 0.0, 0.0]
[[light]]
type = "directional"
direction = [-0.3, -0.4, -1.0]
intensity = 2.0
[[light]]
type = "point"
position = [0.8, 0.6, 1.5]
intensity = 1.5
"#
    );
    specula::internals::scene::file::parse_str(&toml, &dir.join("s.toml"), &dir, "s").unwrap()
}

#[test]
fn alpha_mask_cuts_the_quad_and_shows_the_wall_behind() {
    let (w, h) = (160, 90);
    let s = cutout_scene(w, h);
    assert!(s.has_alpha_masks() && s.is_textured());
    let (frame, _) = render::render(&s, w, h, None, RenderOptions::default());
    let ids = frame.id_rows();
    let quad = ids.iter().filter(|&&i| i < 2).count();
    let wall = ids.iter().filter(|&&i| i == 2 || i == 3).count();
    // The quad (1.6 wide at distance 2.5 in a 40° view) covers ~80×80 px unmasked; the
    // disc is 44% of it (~2800 px; measured 2673), its transparent corners show the wall.
    let centre = ids[(h as usize / 2) * w as usize + w as usize / 2];
    assert!(
        centre < 2,
        "the disc's centre shows the quad, got id {centre}"
    );
    assert!((2000..3400).contains(&quad), "{quad} quad pixels");
    let mut opaque = s.clone();
    opaque.materials[0].alpha_cutoff = None;
    let (full, _) = render::render(&opaque, w, h, None, RenderOptions::default());
    let unmasked = full.id_rows().iter().filter(|&&i| i < 2).count();
    assert!(unmasked > 5000, "{unmasked} pixels of the unmasked quad");
    assert!(
        wall + quad == (w * h) as usize,
        "{wall} wall + {quad} quad pixels"
    );
    // Everything off: the same bits (the masked quad must not feed the hierarchical depth).
    let (off, _) = render::render(&s, w, h, None, RenderOptions::NO_SKIPS);
    assert_eq!(off.id_rows(), ids);
    assert!(off.linear() == frame.linear());
}

#[test]
fn alpha_mask_applies_per_pair_with_msaa() {
    // MSAA: the alpha is evaluated once per (pixel, triangle) pair and cuts all of that
    // pair's samples; skips on/off still give the same bits, and the disc covers about as
    // many pixels (by first sample) as with one sample.
    let (w, h) = (160, 90);
    let s = cutout_scene(w, h);
    let (one, _) = render::render(&s, w, h, None, RenderOptions::default());
    let quad1 = one.id_rows().iter().filter(|&&i| i < 2).count();
    for msaa in [4, 8] {
        let o = RenderOptions {
            msaa,
            ..RenderOptions::default()
        };
        let (on, _) = render::render(&s, w, h, None, o);
        let (off, _) = render::render(
            &s,
            w,
            h,
            None,
            RenderOptions {
                msaa,
                ..RenderOptions::NO_SKIPS
            },
        );
        assert!(
            on.linear() == off.linear(),
            "msaa {msaa}: skips change pixels"
        );
        let quad = on.id_rows().iter().filter(|&&i| i < 2).count();
        // Measured 2673 px at 1×; the first sample sits ≤ 0.44 px from the centre, so only
        // the disc's rim (~190 px around) may change hands.
        assert!(quad.abs_diff(quad1) < 200, "msaa {msaa}: {quad} vs {quad1}");
        assert!(on.linear().iter().all(|c| c.is_finite()));
    }
}

#[test]
fn alpha_mask_agrees_with_the_reference() {
    // The path tracer tests the same alpha at every candidate hit (camera and shadow rays);
    // interior pixels (one triangle in the 3×3 neighbourhood) agree as tightly as the
    // unmasked case.
    let (w, h) = (160, 90);
    let (compared, worst, mean) = punctual_agreement(cutout_scene(w, h), w, h);
    println!("alpha mask punctual agreement: {compared} px, worst {worst:.2e}, mean {mean:.2e}");
    assert!(compared > 8000, "only {compared} interior pixels");
    assert!(mean < 1e-4, "mean relative error {mean}");
    assert!(worst < 1e-3, "worst relative error {worst}");
}

/// The magnified textured scene with the first material's meshes moved to texture
/// coordinate set 1 (glTF `TEXCOORD_1`, every slot `texCoord` 1) and garbage in their set
/// 0: each renderer must draw exactly the original picture. The other material stays on
/// set 0, so spans across the material edge mix the sets lane by lane.
pub fn with_second_uv_set(
    mut s: specula::internals::scene::Scene,
) -> specula::internals::scene::Scene {
    s.materials[0].tex_coords = [1; specula::internals::scene::slot::COUNT];
    for m in s.meshes.iter_mut().filter(|m| m.material == 0) {
        m.uvs1 = m.uvs.clone();
        for (i, uv) in m.uvs.iter_mut().enumerate() {
            *uv = Vec2::new(0.37 * i as f32, 5.0 - 0.11 * i as f32);
        }
    }
    s
}

#[test]
fn second_uv_set_renders_like_the_first() {
    let (w, h) = (160, 90);
    let plain = magnified_textured(w, h);
    let moved = with_second_uv_set(plain.clone());
    assert!(
        moved.meshes.iter().any(|m| m.material == 0)
            && moved.meshes.iter().any(|m| m.material != 0)
    );
    let opts = RenderOptions::default();
    let (a, _) = render::render(&plain, w, h, None, opts);
    let (b, _) = render::render(&moved, w, h, None, opts);
    // The same texel fetches at the same coordinates: bit-identical.
    assert_eq!(a.linear(), b.linear(), "set 1 in the rasterizer");
    // The garbage set 0 really is read when the material says set 0 (the test can fail).
    let mut wrong = moved.clone();
    wrong.materials[0].tex_coords = [0; specula::internals::scene::slot::COUNT];
    let (c, _) = render::render(&wrong, w, h, None, opts);
    assert_ne!(a.linear(), c.linear());
    // The path tracer reads set 1 too: the same agreement bounds as the plain scene
    // (textured_punctual_lights_agree_with_the_reference_inside_triangles).
    let (compared, worst, mean) = punctual_agreement(moved, w, h);
    println!("second uv set punctual agreement: {compared} px, worst {worst:.2e}, mean {mean:.2e}");
    assert!(compared > 5000, "only {compared} interior pixels");
    assert!(mean < 1e-4, "mean relative error {mean}");
    assert!(worst < 1e-3, "worst relative error {worst}");
}
