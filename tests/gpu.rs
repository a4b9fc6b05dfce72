//! Feature `gpu`: the wgpu renderer on a Vulkan driver (lavapipe in CI) against the CPU
//! rasterizer — the same scene, the same prepared image light, the same BRDF in WGSL.
//!
//! These tests need a Vulkan adapter and fail (they do not skip) without one: `scripts/test`
//! installs lavapipe (`scripts/install-test-deps`); by hand, `apt-get install
//! mesa-vulkan-drivers`.

use specula::internals::brdf::{self, BrdfParams, Geometry, KMode};
use specula::internals::compare;
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::gpu::{self, BrdfCase};
use specula::internals::render::{self, RenderOptions};
use specula::internals::scene::Scene;
use specula::internals::shade::ImageLight;

use crate::common;
use glam::Vec3;
use specula::internals::scene::MaterialTextures;
use specula::internals::texture::{TextureSet, Wrap};
use std::path::{Path, PathBuf};
use std::process::Command;

const W: u32 = 256;
const H: u32 = 144;

/// Mean FLIP allowed between the two renderers (the issue's bound).
const MAX_FLIP: f64 = 0.005;
/// Mean FLIP allowed on the textured test scene at 256×144. The level of detail differs by
/// construction (the GPU's derivatives come from 2×2 pixel quads and the driver's own lod
/// and filter arithmetic, the CPU's are analytic per pixel), and at this size most texels
/// are minified, so texture edges land on different mip blends. Measured on lavapipe
/// (Mesa 22.3.6): 0.00486 (0.00484 with shadows on by default); bound = 1.5 × that. (The same scene at 1024×576 measures
/// 0.0002, at 2048×1152 0.0001: the model agrees, the filtering footprint does not.)
const MAX_TEXTURED_FLIP: f64 = 0.0075;
/// The built-in `textured` scene at 256×144: a 4× tiled checker whose squares switch between
/// metal (gold, roughness 0.4) and rough dielectric, and emissive bricks at 4×, so a
/// different mip blend at a square's edge changes the shading a lot. Measured on lavapipe:
/// 0.01035, 0.01038 with shadows on by default (960×540: 0.0026, 1920×1080: 0.0012);
/// bound = 1.5 × that.
const MAX_TEXTURED_BUILTIN_FLIP: f64 = 0.0155;
/// Mean FLIP allowed on the glTF cube at 256×144: its maps are 4×4 and 2×2, minified to
/// their last levels, where the two lods pick nearly the same blend. Measured on lavapipe:
/// 0.00062 (p99 0.0105); bound = 0.001 (1.6 × that).
const MAX_GLTF_FLIP: f64 = 0.001;
/// Largest per-channel difference allowed between the driver's trilinear sample and
/// `TextureSet::sample_grad` at the same lod (random texels in [0, 1]). Measured on lavapipe:
/// 2.98e-6 worst over 1600 probes (f32 weights; the CPU's lod is 2e-5 off through its
/// approximate log2). 1e-3 leaves room for drivers with 10-bit filter weights (Vulkan
/// requires only 4) and still fails a wrong wrap mode, level or row order by two orders.
const MAX_SAMPLER_DIFF: f32 = 1e-3;
/// Fraction of pixels whose coverage (triangle id, or background) must agree.
const MIN_COVERAGE: f64 = 0.999;

/// Small IBL settings for speed (both renderers use the same `Ibl`, so its quality does not
/// enter the comparison). 64² faces with 5 levels: the chain halves down to 4², as a GPU
/// mip chain must.
fn settings() -> IblSettings {
    IblSettings {
        face_size: 64,
        specular_mips: 5,
        prefilter_samples: 64,
        lut_size: 32,
        ..IblSettings::default()
    }
}

fn prepare(scene: &Scene) -> Option<Ibl> {
    let s = IblSettings {
        geometry: scene.geometry,
        direction: scene.ibl_direction,
        ..settings()
    };
    specula::internals::env::needs_preparing(&scene.environment)
        .then(|| Ibl::uncached(&scene.environment, &s).expect("prepare IBL"))
}

fn gpu_frame(scene: &Scene, ibl: Option<&Ibl>) -> gpu::GpuFrame {
    gpu::render_gpu(scene, ibl, W, H)
        .unwrap_or_else(|e| panic!("wgpu render of '{}' failed: {e}", scene.name))
}

fn heatmap_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("gpu-vs-cpu-{name}-flip.png"))
}

/// CPU vs wgpu on one built-in scene: mean FLIP and coverage agreement.
fn cpu_matches_gpu(name: &str) {
    cpu_matches_gpu_bound(name, MAX_FLIP);
}

fn cpu_matches_gpu_bound(name: &str, max_flip: f64) {
    let scene = common::builtin(name, W, H);
    assert_cpu_matches_gpu(name, &scene, max_flip);
}

/// CPU vs wgpu on `scene`: mean FLIP at most `max_flip` and coverage agreement; returns the
/// metrics.
fn assert_cpu_matches_gpu(name: &str, scene: &Scene, max_flip: f64) -> compare::Metrics {
    let ibl = prepare(scene);
    let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
    let (frame, _) = render::render(scene, W, H, light, RenderOptions::default());
    let cpu = frame.linear();
    let cpu_ids = frame.id_rows();
    let g = gpu_frame(scene, ibl.as_ref());
    assert_eq!((g.width, g.height), (W, H));

    let same = cpu_ids.iter().zip(&g.ids).filter(|(a, b)| a == b).count();
    let coverage = same as f64 / cpu_ids.len() as f64;
    let covered = cpu_ids.iter().filter(|&&i| i != gpu::NO_TRIANGLE).count();
    assert!(covered > 0, "'{name}': the CPU frame shows no triangle");
    // `compare` refuses non-finite pixels: this also checks the GPU wrote no NaN or Inf.
    let (m, map) = compare::compare(&cpu, &g.radiance, W, H).expect("compare frames");
    eprintln!(
        "gpu '{name}' {W}x{H} on {}: mean FLIP {:.5} (p99 {:.4}), coverage {:.4}% identical, RMSE {:.3e}",
        g.adapter,
        m.flip_mean,
        m.flip_p99,
        coverage * 100.0,
        m.rmse
    );
    if m.flip_mean > max_flip || coverage < MIN_COVERAGE {
        let path = heatmap_path(name);
        compare::heatmap_png(&path, &map, W, H).expect("write heat map");
        panic!(
            "'{name}': CPU vs wgpu mean FLIP {:.5} (max {max_flip}), coverage {:.4}% (min {}%); heat map: {}",
            m.flip_mean,
            coverage * 100.0,
            MIN_COVERAGE * 100.0,
            path.display()
        );
    }
    m
}

#[test]
fn gpu_matches_cpu_spheres() {
    cpu_matches_gpu("spheres");
}

#[test]
fn gpu_matches_cpu_suzanne() {
    cpu_matches_gpu("suzanne");
}

#[test]
fn gpu_matches_cpu_bunny() {
    cpu_matches_gpu("bunny");
}

#[test]
fn gpu_matches_cpu_lights() {
    cpu_matches_gpu("lights");
}

/// `spheres` (the roughness × metallic grid under image light and three lights) with each
/// exact geometry term: the WGSL's lights use it and its DFG table was built for it.
fn cpu_matches_gpu_with(g: Geometry) {
    let mut scene = common::builtin("spheres", W, H);
    scene.geometry = g;
    assert_cpu_matches_gpu(&format!("spheres-{}", g.name()), &scene, MAX_FLIP);
}

#[test]
fn gpu_matches_cpu_spheres_smith() {
    cpu_matches_gpu_with(Geometry::Smith);
}

#[test]
fn gpu_matches_cpu_spheres_smith_correlated() {
    cpu_matches_gpu_with(Geometry::SmithCorrelated);
}

/// `spheres` and the built-in `textured` (the flat floor at grazing view) with the split sum
/// read along the other directions (`--ibl-direction reflect|centroid`): the WGSL's
/// `flags2.w` branches against the CPU's `lookup_dir8`, under the default's bounds.
#[test]
fn gpu_matches_cpu_ibl_directions() {
    use specula::internals::scene::IblDirection;
    for d in [IblDirection::Reflect, IblDirection::Centroid] {
        let mut scene = common::builtin("spheres", W, H);
        scene.ibl_direction = d;
        assert_cpu_matches_gpu(&format!("spheres-{}", d.name()), &scene, MAX_FLIP);
        let mut scene = common::builtin("textured", W, H);
        scene.ibl_direction = d;
        let name = format!("textured-{}", d.name());
        assert_cpu_matches_gpu(&name, &scene, MAX_TEXTURED_BUILTIN_FLIP);
    }
}

/// An image light prepared for another term than the scene's is refused with one line.
#[test]
fn gpu_refuses_an_image_light_of_another_geometry() {
    let mut scene = common::builtin("spheres", 16, 9);
    let ibl = prepare(&scene);
    scene.geometry = Geometry::Smith;
    let e = gpu::GpuRenderer::new(&scene, ibl.as_ref(), 16, 9)
        .err()
        .expect("mismatch refused");
    assert!(e.to_string().contains("geometry schlick-ggx"), "{e}");
}

/// Rendering twice with one [`gpu::GpuRenderer`] gives the same frame (nothing is consumed
/// by a render), and the timings are measured.
#[test]
fn gpu_renderer_renders_repeatedly() {
    let scene = common::builtin("lights", 64, 48);
    let r = gpu::GpuRenderer::new(&scene, None, 64, 48).unwrap_or_else(|e| panic!("{e}"));
    let a = r.render().expect("first frame");
    let b = r.render().expect("second frame");
    assert_eq!(a.ids, b.ids);
    assert_eq!(a.radiance, b.radiance);
    assert!(a.render_ms > 0.0 && a.readback_ms > 0.0);
    assert_eq!(a.radiance.len(), 64 * 48);
}

/// Indexed draws (shared vertices, ids from `primitive_index` + the draw's first triangle)
/// give exactly the frame of de-indexed ones (three vertices per triangle carrying its id):
/// the same clip positions per vertex, so the same coverage, ids and radiance bit for bit.
/// `spheres` has many meshes merged into one draw (ids must continue across meshes);
/// the textured test scene has one draw per material and double-sided materials (the
/// second pipeline, and first triangles ≠ 0 per draw).
#[test]
fn gpu_indexed_draws_equal_de_indexed() {
    let spheres = common::builtin("spheres", 128, 72);
    let ibl = prepare(&spheres);
    for (scene, ibl) in [(spheres, ibl), (textured_scene("gpu-indexed"), None)] {
        let frame = |indexed| {
            let r = gpu::GpuRenderer::new_with(&scene, ibl.as_ref(), 128, 72, indexed)
                .unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(r.indexed(), indexed, "lavapipe offers primitive_index");
            r.render().expect("frame")
        };
        let (a, b) = (frame(true), frame(false));
        assert!(a.ids.iter().any(|&i| i != gpu::NO_TRIANGLE && i > 0));
        assert_eq!(a.ids, b.ids, "{}: triangle ids", scene.name);
        assert_eq!(a.radiance, b.radiance, "{}: radiance", scene.name);
    }
}

/// The WGSL `eval_cos` (the function `fs_main` calls per light) against `brdf::eval_cos` on
/// a grid of normals, view and light directions (down to 89.5° from the normal, and below
/// the horizon) and materials (roughness from the 0.045 clamp to 1, dielectric to metal,
/// reflectance 0 to 1), every geometry term (Schlick-GGX with both k remaps).
#[test]
fn gpu_wgsl_brdf_matches_rust() {
    let normals = [
        Vec3::Z,
        Vec3::new(0.3, -0.5, 0.81).normalize(),
        Vec3::new(-0.9, 0.1, -0.2).normalize(),
    ];
    let thetas = [0.0f32, 0.1, 0.5, 0.9, 1.3, 1.55, 1.5621, 1.7];
    let phis = [0.0f32, 1.1, 2.9, 4.4];
    let roughness = [0.0f32, 0.045, 0.1, 0.3, 0.6, 1.0];
    let metal_refl = [
        (0.0f32, 0.5f32),
        (0.0, 0.0),
        (0.0, 1.0),
        (0.5, 0.5),
        (1.0, 0.5),
    ];
    let base = Vec3::new(0.9, 0.55, 0.25);
    let terms = [
        (Geometry::SchlickGgx, KMode::Punctual),
        (Geometry::SchlickGgx, KMode::Ibl),
        (Geometry::Smith, KMode::Punctual),
        (Geometry::SmithCorrelated, KMode::Punctual),
    ];
    let mut cases = Vec::new();
    for n in normals {
        let (t, b) = n.any_orthonormal_pair();
        let dir = |th: f32, ph: f32| {
            (t * (th.sin() * ph.cos()) + b * (th.sin() * ph.sin()) + n * th.cos()).normalize()
        };
        for &tv in &thetas[..7] {
            for &pv in &phis[..2] {
                let v = dir(tv, pv);
                for &tl in &thetas {
                    for &pl in &phis {
                        let l = dir(tl, pl);
                        for &r in &roughness {
                            for &(m, refl) in &metal_refl {
                                for (geometry, mode) in terms {
                                    cases.push(BrdfCase {
                                        n,
                                        v,
                                        l,
                                        params: BrdfParams::new(base, m, r, refl),
                                        mode,
                                        geometry,
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    // The mirror direction, where D peaks: the hardest case for f32.
    for &r in &roughness {
        for geometry in Geometry::ALL {
            let n = Vec3::Z;
            let v = Vec3::new(0.6, 0.0, 0.8);
            let l = Vec3::new(-0.6, 0.0, 0.8);
            cases.push(BrdfCase {
                n,
                v,
                l,
                params: BrdfParams::new(base, 1.0, r, 0.5),
                mode: KMode::Punctual,
                geometry,
            });
        }
    }
    let (out, adapter) = gpu::eval_cos_gpu(&cases).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.len(), cases.len());
    let (mut worst, mut worst_at, mut nonzero) = (0.0f32, 0usize, 0usize);
    let mut worst_per_term = [0.0f32; 3];
    for (i, (c, g)) in cases.iter().zip(&out).enumerate() {
        let want = brdf::eval_cos(&c.params, c.n, c.v, c.l, c.geometry, c.mode);
        for k in 0..3 {
            let (w, got) = (want[k], g[k]);
            assert!(got.is_finite(), "case {i}: WGSL gave {got}");
            if w == 0.0 {
                assert_eq!(got, 0.0, "case {i} ({c:?}): Rust 0, WGSL {got}");
                continue;
            }
            nonzero += 1;
            let rel = (got - w).abs() / w.abs();
            let t = &mut worst_per_term[c.geometry as usize];
            *t = t.max(rel);
            if rel > worst {
                (worst, worst_at) = (rel, i);
            }
        }
    }
    eprintln!(
        "WGSL eval_cos on {adapter}: {} cases ({nonzero} non-zero channels), worst relative difference {worst:.2e} at case {worst_at}; per term (schlick-ggx, smith, smith-correlated) {:.2e} {:.2e} {:.2e}",
        cases.len(),
        worst_per_term[0],
        worst_per_term[1],
        worst_per_term[2]
    );
    assert!(nonzero > cases.len(), "the grid should be mostly lit");
    // Both sides are f32 with the same operations in the same order; what differs is the
    // driver's division, sqrt and fma (Vulkan allows 2.5 ulp for x/y). Measured on lavapipe
    // (Mesa 22.3.6): worst 4.4e-7 relative, a few ulp. 1e-4 leaves room for other drivers'
    // precision and still catches a wrong term: f90 = 1 instead of saturate(16.5·ΣF0) fails
    // at 5.6.
    assert!(
        worst <= 1e-4,
        "WGSL eval_cos differs from brdf::eval_cos by {worst:.3e} (relative) at case {worst_at}: {:?}",
        cases[worst_at]
    );
}

/// Without a Vulkan driver, `--backend wgpu` fails with one line that says how to get one.
#[test]
fn gpu_cli_without_vulkan_says_how_to_install() {
    let out = Command::new(env!("CARGO_BIN_EXE_specula"))
        .args([
            "render",
            "lights",
            "--backend",
            "wgpu",
            "--width",
            "32",
            "--height",
            "16",
        ])
        .arg("-o")
        .arg(common::temp_dir("gpu-cli-no-vulkan").join("out.png"))
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .output()
        .expect("run specula");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(lines.len(), 1, "want one error line, got: {err}");
    assert!(
        lines[0].contains("apt-get install mesa-vulkan-drivers"),
        "{err}"
    );
}

/// `--backend wgpu` renders and names the adapter.
#[test]
fn gpu_cli_renders_with_wgpu() {
    let dir = common::temp_dir("gpu-cli");
    let png = dir.join("out.png");
    let out = Command::new(env!("CARGO_BIN_EXE_specula"))
        .args([
            "render",
            "lights",
            "--backend",
            "wgpu",
            "--width",
            "64",
            "--height",
            "36",
        ])
        .arg("-o")
        .arg(&png)
        .output()
        .expect("run specula");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("adapter"), "stdout: {stdout}");
    assert!(png.exists());
}

// ---------------------------------------------------------------------------------------
// textures

/// Write the textured test scene's PNGs into `dir`: a 64² sRGB checkerboard (base colour), a
/// 32² metallic-roughness map (metal in B across, roughness in G down), a 64² normal map of
/// round bumps, a 32² occlusion map (dark rings) and a 16² emissive map (two glowing cells).
fn write_test_textures(dir: &Path) {
    let save = |name: &str, w: u32, h: u32, f: &dyn Fn(u32, u32) -> [u8; 4]| {
        image::RgbaImage::from_fn(w, h, |x, y| image::Rgba(f(x, y)))
            .save(dir.join(name))
            .expect("write test texture");
    };
    save("base.png", 64, 64, &|x, y| {
        if (x / 8 + y / 8) % 2 == 0 {
            [230, 200, 60, 255]
        } else {
            [40, 90, 200, 255]
        }
    });
    save("mr.png", 32, 32, &|x, y| {
        [0, (40 + y * 6) as u8, (x * 8).min(255) as u8, 255]
    });
    save("normal.png", 64, 64, &|x, y| {
        // Bumps of radius 6 texels on a 16-texel grid: the gradient of a cosine cap.
        let (dx, dy) = ((x % 16) as f32 - 7.5, (y % 16) as f32 - 7.5);
        let r = (dx * dx + dy * dy).sqrt();
        let (nx, ny) = if r < 6.0 {
            let s = 0.8 * (r / 6.0 * std::f32::consts::PI).sin() / r.max(1e-3);
            (dx * s, dy * s)
        } else {
            (0.0, 0.0)
        };
        let n = Vec3::new(nx, ny, 1.0).normalize();
        let q = |c: f32| ((c * 0.5 + 0.5) * 255.0).round() as u8;
        [q(n.x), q(n.y), q(n.z), 255]
    });
    save("ao.png", 32, 32, &|x, y| {
        let (dx, dy) = (x as f32 - 15.5, y as f32 - 15.5);
        let r = (dx * dx + dy * dy).sqrt();
        let v = (160.0 + 95.0 * (r * 0.8).cos()) as u8;
        [v, v, v, 255]
    });
    save("emissive.png", 16, 16, &|x, y| match (x / 4, y / 4) {
        (1, 1) => [255, 140, 40, 255],
        (2, 3) => [60, 255, 120, 255],
        _ => [0, 0, 0, 255],
    });
}

/// A floor (checker, metallic-roughness, normal and occlusion maps, repeat, tiled 3×), a
/// wall facing the camera (base colour, normal, emissive, occlusion at strength 0.7, mirror
/// wrap over uvs to 2.5 × 1.5) and a double-sided card seen from behind (clamp wrap), under
/// a uniform sky and two punctual lights.
const TEXTURED_TOML: &str = r#"
[camera]
eye = [0.0, 1.5, 3.4]
target = [0.0, 0.4, 0.0]
fov_y = 45.0

[image]
width = 256
height = 144

[environment]
color = [0.55, 0.6, 0.7]

[[material]]
name = "floor"
base_color = [1.0, 1.0, 1.0]
metallic = 1.0
roughness = 1.0
base_color_map = "base.png"
metallic_roughness_map = "mr.png"
normal_map = "normal.png"
occlusion_map = "ao.png"

[[material]]
name = "wall"
base_color = [0.9, 0.9, 0.9]
roughness = 0.6
emissive = [3.0, 3.0, 3.0]
base_color_map = "base.png"
normal_map = "normal.png"
normal_scale = 0.8
occlusion_map = "ao.png"
occlusion_strength = 0.7
emissive_map = "emissive.png"
wrap = "mirror"

[[material]]
name = "card"
base_color = [1.0, 0.9, 0.8]
metallic = 0.5
roughness = 0.8
base_color_map = "base.png"
metallic_roughness_map = "mr.png"
normal_map = "normal.png"
wrap = "clamp"
double_sided = true

[[mesh]]
plane = { size = [6.0, 6.0], uv_scale = [3.0, 3.0] }
material = "floor"

[[mesh]]
plane = { size = [2.0, 1.2], uv_scale = [2.5, 1.5] }
material = "wall"
rotate = [90.0, 0.0, 0.0]
translate = [-0.7, 0.6, -1.0]

[[mesh]]
plane = { size = [1.0, 1.0], uv_scale = [1.4, 1.4] }
material = "card"
rotate = [-90.0, 25.0, 0.0]
translate = [1.2, 0.6, 0.2]

[[light]]
type = "directional"
direction = [-0.4, -0.8, -0.5]
intensity = 2.0

[[light]]
type = "point"
position = [0.5, 1.5, 1.5]
color = [1.0, 0.8, 0.6]
intensity = 4.0
"#;

/// The textured test scene, its PNGs written to a temp dir named after `test`.
fn textured_scene(test: &str) -> Scene {
    let dir = common::temp_dir(test);
    write_test_textures(&dir);
    let path = dir.join("textured.toml");
    let scene = specula::internals::scene::file::parse_str(TEXTURED_TOML, &path, &dir, "textured")
        .expect("the textured test scene parses");
    assert!(scene.is_textured());
    // 2 built-ins + 5 files per material that uses them (each material loads its own).
    assert!(scene.textures.textures.len() > 7);
    scene
}

/// The same scene with some texture slots emptied (`keep` says which survive).
fn without_textures(scene: &Scene, keep: impl Fn(&mut MaterialTextures)) -> Scene {
    let mut s = scene.clone();
    for m in &mut s.materials {
        keep(&mut m.textures);
    }
    s
}

/// Every texture of the pool is on the device with all its levels, and each level holds
/// the pool's texels (row 0 first): exactly in Rgba32Float, to f16 rounding otherwise.
#[test]
fn gpu_uploads_every_texture_level() {
    let scene = textured_scene("gpu-tex-upload");
    let r = gpu::GpuRenderer::new(&scene, None, 64, 36).unwrap_or_else(|e| panic!("{e}"));
    let set: &TextureSet = &scene.textures;
    let on_gpu = r.textures();
    assert_eq!(on_gpu.len(), set.textures.len());
    let f32_format = r.float32_cubes();
    let mut levels = 0;
    for (i, (g, t)) in on_gpu.iter().zip(&set.textures).enumerate() {
        assert_eq!((g.width, g.height), (t.width(), t.height()), "texture {i}");
        assert_eq!(g.mip_levels as usize, t.levels.len(), "texture {i}");
        assert_eq!(
            g.format,
            if f32_format {
                wgpu::TextureFormat::Rgba32Float
            } else {
                wgpu::TextureFormat::Rgba16Float
            }
        );
        for k in 0..t.levels.len() {
            let got = r.read_texture_level(i, k as u32).expect("read level");
            // What the CPU's fetch decodes (8-bit textures: through the sRGB/linear table).
            let want = &set.level_texels(i as u32, k);
            assert_eq!(got.len(), want.len(), "texture {i} level {k}");
            for (j, (a, b)) in got.iter().zip(want).enumerate() {
                for c in 0..4 {
                    let tol = if f32_format { 0.0 } else { b[c].abs() * 1e-3 };
                    assert!(
                        (a[c] - b[c]).abs() <= tol,
                        "texture {i} level {k} texel {j}: GPU {a:?}, pool {b:?}"
                    );
                }
            }
            levels += 1;
        }
    }
    eprintln!(
        "gpu textures: {} textures, {levels} levels, {:?}",
        on_gpu.len(),
        on_gpu[0].format
    );
}

/// The textures are used: the GPU image of the textured scene differs clearly from the same
/// scene without textures, and from the scene with any one slot emptied.
#[test]
fn gpu_textures_change_the_image() {
    let scene = textured_scene("gpu-tex-used");
    let ibl = prepare(&scene);
    let full = gpu_frame(&scene, ibl.as_ref());
    let flip = |s: &Scene| {
        let g = gpu_frame(s, ibl.as_ref());
        assert_eq!(g.ids, full.ids, "textures must not change coverage");
        compare::compare(&full.radiance, &g.radiance, W, H)
            .expect("compare")
            .0
            .flip_mean
    };
    let none = flip(&without_textures(&scene, |t| {
        *t = MaterialTextures::default()
    }));
    eprintln!("gpu textured vs untextured: mean FLIP {none:.4}");
    // Measured on lavapipe: 0.505 without any texture; 0.472 / 0.226 / 0.061 / 0.176 / 0.084
    // without the base colour / metallic-roughness / normal / occlusion / emissive map alone.
    // The bounds are 10× to 100× below: a slot left unread (or bound to the built-in 1×1
    // texture) fails them; both sides are GPU frames, deterministic on one driver.
    assert!(
        none > 0.05,
        "textures barely change the image: mean FLIP {none:.4}"
    );
    type Clear = fn(&mut MaterialTextures);
    let slots: [(&str, Clear); 5] = [
        ("base colour", |t| t.base_color = None),
        ("metallic-roughness", |t| t.metallic_roughness = None),
        ("normal", |t| t.normal = None),
        ("occlusion", |t| t.occlusion = None),
        ("emissive", |t| t.emissive = None),
    ];
    for (name, clear) in slots {
        let d = flip(&without_textures(&scene, clear));
        eprintln!("gpu textured vs without the {name} map: mean FLIP {d:.4}");
        assert!(
            d > 0.002,
            "the {name} map barely changes the image: mean FLIP {d:.4}"
        );
    }
}

/// CPU rasterizer vs wgpu on the textured test scene (every slot, every wrap mode, a
/// double-sided back face).
#[test]
fn gpu_matches_cpu_textured_test_scene() {
    let scene = textured_scene("gpu-tex-cpu");
    assert_cpu_matches_gpu("textured-test", &scene, MAX_TEXTURED_FLIP);
    // The card (mesh 2: triangles 4 and 5) faces away from the camera: only the
    // double-sided pipeline draws it (identical coverage above says the CPU agrees).
    let g = gpu_frame(&scene, prepare(&scene).as_ref());
    let card = g.ids.iter().filter(|&&i| i == 4 || i == 5).count();
    assert!(card > 500, "the double-sided card covers {card} pixels");
}

/// The untextured path with a double-sided material (the test scene without its textures):
/// the back face is drawn and shaded with the reversed normal, as on the CPU.
#[test]
fn gpu_matches_cpu_double_sided_untextured() {
    let scene = without_textures(&textured_scene("gpu-two-sided"), |t| {
        *t = MaterialTextures::default()
    });
    assert!(!scene.is_textured() && scene.materials.iter().any(|m| m.double_sided));
    assert_cpu_matches_gpu("double-sided", &scene, MAX_FLIP);
}

/// CPU rasterizer vs wgpu on the built-in `textured` scene (environment map).
#[test]
fn gpu_matches_cpu_textured_builtin() {
    cpu_matches_gpu_bound("textured", MAX_TEXTURED_BUILTIN_FLIP);
}

/// CPU vs wgpu with vertex colours on the built-in `textured` scene (a different colour at
/// every vertex): the same bound as without them — the colour is interpolated per fragment
/// on the GPU and from the same barycentrics as the uv on the CPU. Measured on lavapipe:
/// 0.01043 (0.01035 without the colours).
#[test]
fn gpu_matches_cpu_vertex_colours() {
    let scene = crate::textures::with_vertex_colours(common::builtin("textured", W, H));
    assert_cpu_matches_gpu("vertex colours", &scene, MAX_TEXTURED_BUILTIN_FLIP);
}

/// CPU vs wgpu with a different uv transform (KHR_texture_transform) on every slot of the
/// built-in `textured` scene: the GPU samples with gradients mapped by the slot's matrix, the
/// CPU maps its analytic derivatives the same way. Measured on lavapipe: 0.00918; the bound
/// of the untransformed scene.
#[test]
fn gpu_matches_cpu_uv_transforms() {
    let scene = crate::textures::with_uv_transforms(common::builtin("textured", W, H));
    assert_cpu_matches_gpu("uv transforms", &scene, MAX_TEXTURED_BUILTIN_FLIP);
}

/// CPU vs wgpu on an alpha-masked cut-out in front of a wall: the GPU discards where the
/// alpha fails, the CPU drops those pixels from coverage before the depth test; coverage
/// must agree as everywhere (the texture is magnified: both read level 0).
#[test]
fn gpu_matches_cpu_alpha_mask() {
    let scene = crate::textures::cutout_scene(W, H);
    let m = assert_cpu_matches_gpu("alpha mask", &scene, MAX_FLIP);
    println!("alpha mask: mean FLIP {:.5}", m.flip_mean);
}

/// The driver's sampler against [`TextureSet::sample_grad`] on the same level data: odd and
/// power-of-two sizes, every wrap mode on each axis, uvs from −1.3 to 2.3 (so every wrap is
/// exercised), explicit lods from magnification through fractional blends to past the last
/// level (the CPU gets the lod through derivatives (2^lod / width, 0)).
#[test]
fn gpu_sampler_matches_cpu_trilinear() {
    use glam::Vec2;
    let mut rng = common::Rng(0x7e57_5a4d);
    let mut set = TextureSet::new();
    let wraps = [
        [Wrap::Repeat, Wrap::Repeat],
        [Wrap::Clamp, Wrap::Mirror],
        [Wrap::Mirror, Wrap::Clamp],
        [Wrap::Repeat, Wrap::Mirror],
    ];
    let sizes = [(16u32, 16u32), (7, 5), (33, 9), (1, 4)];
    let ids: Vec<u32> = sizes
        .iter()
        .zip(wraps)
        .map(|(&(w, h), wrap)| {
            let texels = (0..w * h)
                .map(|_| [rng.f32(), rng.f32(), rng.f32(), 1.0])
                .collect();
            set.add_linear("probe", w, h, texels, wrap)
        })
        .collect();
    let lods = [0.0f32, 0.3, 1.0, 1.5, 2.75, 9.0];
    let (mut worst, mut n) = (0.0f32, 0usize);
    for &t in &ids {
        let info = &set.textures[t as usize];
        let probes: Vec<(Vec2, f32)> = (0..400)
            .map(|k| {
                let uv = Vec2::new(rng.range(-1.3, 2.3), rng.range(-1.3, 2.3));
                (uv, lods[k % lods.len()])
            })
            .collect();
        let (got, _) = gpu::sample_texture_gpu(&set, t, &probes).unwrap_or_else(|e| panic!("{e}"));
        for (&(uv, l), g) in probes.iter().zip(&got) {
            let dx = Vec2::new(l.exp2() / info.width() as f32, 0.0);
            let want = set.sample_grad(t, uv, dx, Vec2::ZERO);
            let d = (*g - want).abs().max_element();
            assert!(
                d <= MAX_SAMPLER_DIFF,
                "texture {t} ({}x{}, {:?}) at uv {uv} lod {l}: GPU {g}, CPU {want}",
                info.width(),
                info.height(),
                info.wrap
            );
            worst = worst.max(d);
            n += 1;
        }
    }
    eprintln!("gpu sampler vs TextureSet::sample_grad: {n} probes, worst difference {worst:.2e}");
}

/// CPU rasterizer vs wgpu on a glTF cube (tests/gltf_gen.rs: every slot filled, a
/// double-sided material, base colour / normal / emissive on a REPEAT sampler and
/// metallic-roughness / occlusion on a CLAMP × MIRROR one, so one material binds two
/// different samplers), seen from a corner so three faces show.
#[test]
fn gpu_matches_cpu_textured_gltf() {
    use crate::gltf_gen::{self, GenOptions, Shape};
    let dir = common::temp_dir("gpu-gltf");
    let opts = GenOptions {
        shape: Shape::Cube,
        lights: true,
        ..GenOptions::default()
    };
    let path = gltf_gen::write_textured_gltf(&dir, &opts);
    let mut scene =
        specula::internals::scene::load(path.to_str().unwrap()).unwrap_or_else(|e| panic!("{e}"));
    assert!(scene.is_textured());
    let (lo, hi) = scene.meshes[0].bounds();
    let c = scene.meshes[0].transform.transform_point3((lo + hi) * 0.5);
    scene.camera.eye = c + Vec3::new(4.0, 3.5, 5.0);
    scene.camera.target = c;
    scene.camera.up = Vec3::Y;
    scene.image.width = W;
    scene.image.height = H;
    assert_cpu_matches_gpu("gltf-cube", &scene, MAX_GLTF_FLIP);
}

/// glTF `TEXCOORD_1` in the WGSL renderer: the textured built-in with one material's meshes
/// moved to coordinate set 1 (garbage in set 0; `textures::with_second_uv_set`) draws the
/// original picture.
#[test]
fn gpu_reads_the_second_uv_set() {
    let mut plain = common::builtin("textured", W, H);
    for m in &mut plain.meshes {
        for uv in &mut m.uvs {
            *uv *= 0.03;
        }
    }
    let moved = crate::textures::with_second_uv_set(plain.clone());
    let a = gpu_frame(&plain, None);
    let b = gpu_frame(&moved, None);
    // The same varyings and samples: equal to the bit (lavapipe is deterministic).
    assert_eq!(a.radiance, b.radiance);
    let mut wrong = moved.clone();
    wrong.materials[0].tex_coords = [0; specula::internals::scene::slot::COUNT];
    assert_ne!(gpu_frame(&wrong, None).radiance, a.radiance);
}

/// Mean FLIP allowed between the renderers on the built-in `shadows` scene (sun, spot and
/// point light all casting, each with a size: PCSS on every light; sky light) at 256×144.
/// The GPU reads the CPU's own maps and ports its scalar lookup op for op, so what differs
/// is float rounding (the CPU's FMAs) flipping a tap's depth test at a few penumbra pixels.
/// Measured on lavapipe (Mesa 22.3.6): 0.00143 (p99 0.0137; the unshadowed scenes measure
/// about the same), so the issue's bound for every scene, 0.005, holds unchanged.
const MAX_SHADOWS_FLIP: f64 = MAX_FLIP;

/// CPU vs wgpu on the `shadows` scene: the shadows are drawn (maps uploaded, and the frame
/// differs from the unshadowed one far more than the bound), and the two renderers agree.
#[test]
fn gpu_matches_cpu_shadows() {
    let mut scene = common::builtin("shadows", W, H);
    scene.shadows = true;
    let ibl = prepare(&scene);
    let r = gpu::GpuRenderer::new(&scene, ibl.as_ref(), W, H).unwrap_or_else(|e| panic!("{e}"));
    // One sun map, one spot map and a point light's six cube faces.
    assert_eq!(r.shadow_maps(), 8);
    let on = r.render().expect("frame");
    let m = assert_cpu_matches_gpu("shadows", &scene, MAX_SHADOWS_FLIP);
    assert!(m.flip_mean > 0.0);
    scene.shadows = false;
    let r = gpu::GpuRenderer::new(&scene, ibl.as_ref(), W, H).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.shadow_maps(), 0);
    let off = r.render().expect("frame");
    let (d, _) = compare::compare(&off.radiance, &on.radiance, W, H).expect("compare");
    eprintln!(
        "gpu 'shadows': shadows on vs off mean FLIP {:.5}",
        d.flip_mean
    );
    // Measured 0.0381 on lavapipe: 5× the bound still tells a GPU that draws no shadow.
    assert!(
        d.flip_mean > 5.0 * MAX_SHADOWS_FLIP,
        "the GPU's shadows change the frame by only {:.5}",
        d.flip_mean
    );
}

/// 4× MSAA on both renderers: the same standard sample positions, coverage and resolve.
/// Sample 0's ids agree as the 1× ids do, the resolved radiance is within the 1× bound,
/// and the GPU's 4× frame is nearer the CPU's 4× frame than its own 1× frame is (so the
/// driver really resolves the edges the CPU resolves; a 1×-only GPU path fails this).
#[test]
fn gpu_msaa4_matches_cpu_msaa4() {
    let scene = common::builtin("spheres", W, H);
    let ibl = prepare(&scene);
    let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
    let opts = RenderOptions {
        msaa: 4,
        ..RenderOptions::default()
    };
    let (frame, _) = render::render(&scene, W, H, light, opts);
    let cpu = frame.linear();
    let cpu_ids = frame.id_rows();
    let g = gpu::GpuRenderer::new_msaa(&scene, ibl.as_ref(), W, H, 4)
        .unwrap_or_else(|e| panic!("{e}"))
        .render()
        .expect("4x frame");
    let g1 = gpu_frame(&scene, ibl.as_ref());
    assert_eq!(g.samples, 4);
    assert_eq!(g.sample_ids.len(), (W * H * 4) as usize);
    let same = cpu_ids.iter().zip(&g.ids).filter(|(a, b)| a == b).count();
    let coverage = same as f64 / cpu_ids.len() as f64;
    // Pixels whose 4 samples do not all hold one id: the edges multisampling resolves.
    let edges = g
        .sample_ids
        .chunks_exact(4)
        .filter(|s| s.iter().any(|&i| i != s[0]))
        .count();
    let (m4, _) = compare::compare(&cpu, &g.radiance, W, H).expect("compare 4x");
    let (m1, _) = compare::compare(&cpu, &g1.radiance, W, H).expect("compare 1x");
    eprintln!(
        "gpu msaa 4 'spheres' {W}x{H} on {}: FLIP vs CPU 4x {:.5} (GPU 1x: {:.5}), sample-0 coverage {:.4}%, {edges} edge pixels",
        g.adapter,
        m4.flip_mean,
        m1.flip_mean,
        coverage * 100.0
    );
    assert!(coverage >= MIN_COVERAGE, "sample 0 coverage {coverage}");
    assert!(
        edges > 100,
        "only {edges} pixels have samples of two triangles"
    );
    assert!(m4.flip_mean <= MAX_FLIP, "FLIP {} vs CPU 4x", m4.flip_mean);
    assert!(
        m4.flip_mean < 0.75 * m1.flip_mean,
        "GPU 4x ({}) is not nearer CPU 4x than GPU 1x ({})",
        m4.flip_mean,
        m1.flip_mean
    );
}

/// KHR_materials_ior / _specular on both renderers: the untextured path (packed F0 / f90)
/// on the extension spheres, and the textured path (brdf_params_specular per fragment) on
/// the built-in `textured` scene with the extensions on its materials.
#[test]
fn gpu_matches_cpu_ior_specular() {
    let s = crate::materials::ext_spheres(W, H);
    assert_cpu_matches_gpu("ior-specular", &s, MAX_FLIP);
    let mut t = common::builtin("textured", W, H);
    for (i, m) in t.materials.iter_mut().enumerate() {
        crate::materials::with_ext(m, i + 4);
    }
    assert_cpu_matches_gpu("ior-specular-textured", &t, MAX_TEXTURED_BUILTIN_FLIP);
}

/// KHR_materials_clearcoat on both renderers: coated columns of the spheres, and the
/// textured scene's materials coated (the coat keeps the interpolated normal under the
/// normal-mapped base).
#[test]
fn gpu_matches_cpu_clearcoat() {
    let s = crate::materials::coat_spheres(W, H);
    assert_cpu_matches_gpu("clearcoat", &s, MAX_FLIP);
    let mut t = common::builtin("textured", W, H);
    for (i, m) in t.materials.iter_mut().enumerate() {
        crate::materials::with_coat(m, i);
    }
    assert_cpu_matches_gpu("clearcoat-textured", &t, MAX_TEXTURED_BUILTIN_FLIP);
}

/// KHR_materials_sheen on both renderers: sheened columns of the spheres (the Charlie lobe
/// per light, the albedo table in the material rows, the image light as Lambertian).
#[test]
fn gpu_matches_cpu_sheen() {
    let s = crate::sheen::sheen_spheres(W, H);
    assert_cpu_matches_gpu("sheen", &s, MAX_FLIP);
}

/// Mean FLIP allowed between the CPU rasterizer and wgpu on the generated quad with every
/// extension texture the WGSL reads (tests/ext_textures.rs's quad at 256×144, 8×8 maps
/// minified to a few texels per pixel). Measured on lavapipe (Mesa 22.3.6, 2026-12-25):
/// 0.00000 (RMSE 1.6e-6); the bound is the issue's MAX_FLIP. The same GPU without the
/// extension textures (its factors alone, what it drew before) measures 0.06623.
const MAX_EXT_TEXTURES_FLIP: f64 = 0.005;

/// The material extensions' textures on the wgpu backend (clearcoat R, clearcoat roughness
/// G, clearcoat normal, sheen colour, specular A, specular colour, with a uv transform on
/// one): the GPU image agrees with the CPU rasterizer's, and each texture changes the GPU
/// image (so a slot the shader dropped fails).
#[test]
fn gpu_matches_cpu_extension_textures() {
    use crate::gltf_gen::png_rgba;
    use serde_json::json;
    let ramp = |x: u32| (40 + 215 * x / 7) as u8;
    let pngs = [
        // 5: clearcoat (R) and its roughness (G) in one texture, as in exported models.
        png_rgba(8, 8, |x, y| [ramp(x), ramp(7 - y), 0, 255]),
        // 6: the coat's normal map, tilted along u in alternate columns.
        png_rgba(8, 8, |x, _| {
            [if x % 2 == 0 { 200 } else { 90 }, 128, 230, 255]
        }),
        // 7: sheen colour (sRGB), a checker.
        png_rgba(8, 8, |x, y| {
            if (x + y) % 2 == 0 {
                [250, 200, 120, 255]
            } else {
                [60, 120, 250, 255]
            }
        }),
        // 8: specular (A).
        png_rgba(8, 8, |_, y| [255, 255, 255, ramp(y)]),
        // 9: specular colour (sRGB).
        png_rgba(8, 8, |x, y| [ramp(x), 180, ramp(y), 255]),
    ];
    let ext = json!({
        "KHR_materials_clearcoat": {"clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.5,
            "clearcoatTexture": {"index": 5}, "clearcoatRoughnessTexture": {"index": 5},
            "clearcoatNormalTexture": {"index": 6, "scale": 0.8}},
        "KHR_materials_sheen": {"sheenColorFactor": [1.0, 0.9, 0.8], "sheenRoughnessFactor": 0.5,
            "sheenColorTexture": {"index": 7}},
        "KHR_materials_ior": {"ior": 1.7},
        "KHR_materials_specular": {"specularFactor": 1.0, "specularColorFactor": [1.0, 0.9, 0.8],
            "specularTexture": {"index": 8},
            "specularColorTexture": {"index": 9, "extensions": {"KHR_texture_transform":
                {"scale": [2.0, 2.0], "offset": [0.25, 0.0]}}}},
    });
    let mut s = crate::ext_textures::scene_png("gpu-ext", ext, &pngs);
    let t = s.materials[0].textures;
    assert!(
        t.clearcoat.is_some() && t.sheen_color.is_some() && t.specular_color.is_some(),
        "{:?}",
        s.warnings
    );
    assert!(s.materials[0].uv_transforms[10] != glam::Affine2::IDENTITY);
    s.image.width = W;
    s.image.height = H;
    assert_cpu_matches_gpu("ext-textures", &s, MAX_EXT_TEXTURES_FLIP);
    // What a GPU that dropped them all would give (its factors alone, as before this
    // branch) is far from the CPU image: the bound above separates the two.
    let (frame, _) = render::render(&s, W, H, None, RenderOptions::default());
    let mut bare = s.clone();
    let t = &mut bare.materials[0].textures;
    (t.clearcoat, t.clearcoat_roughness, t.clearcoat_normal) = (None, None, None);
    (t.sheen_color, t.specular, t.specular_color) = (None, None, None);
    let (m, _) =
        compare::compare(&frame.linear(), &gpu_frame(&bare, None).radiance, W, H).expect("compare");
    eprintln!(
        "cpu vs gpu without the extension textures: mean FLIP {:.5}",
        m.flip_mean
    );
    assert!(m.flip_mean > 2.0 * MAX_EXT_TEXTURES_FLIP, "{}", m.flip_mean);
    // Each texture, dropped on its own, changes the GPU image.
    let g = gpu_frame(&s, None).radiance;
    type Drop = (&'static str, fn(&mut MaterialTextures));
    let drops: [Drop; 6] = [
        ("clearcoat", |t| t.clearcoat = None),
        ("clearcoat roughness", |t| t.clearcoat_roughness = None),
        ("clearcoat normal", |t| t.clearcoat_normal = None),
        ("sheen colour", |t| t.sheen_color = None),
        ("specular", |t| t.specular = None),
        ("specular colour", |t| t.specular_color = None),
    ];
    for (name, drop) in drops {
        let mut d = s.clone();
        drop(&mut d.materials[0].textures);
        let (m, _) = compare::compare(&g, &gpu_frame(&d, None).radiance, W, H).expect("compare");
        eprintln!(
            "gpu ext textures vs without the {name} texture: mean FLIP {:.5}",
            m.flip_mean
        );
        assert!(
            m.flip_mean > MIN_EXT_TEXTURE_EFFECT,
            "the {name} texture barely changes the GPU image: mean FLIP {:.5}",
            m.flip_mean
        );
    }
}

/// Mean FLIP each extension texture must make on the GPU image of
/// `gpu_matches_cpu_extension_textures` (against the same without it). Measured on
/// lavapipe: 0.00824 (sheen colour, the smallest) to 0.02691 (specular colour); bound =
/// half the smallest.
const MIN_EXT_TEXTURE_EFFECT: f64 = 0.004;

// ---- alpha blending and transmission (the blend pass, pbr_blend.wgsl)

/// Mean FLIP between the CPU frame of `cpu` and the GPU frame of `gpu` (two versions of
/// one scene; the image light prepared for `cpu`'s environment).
fn cpu_vs_gpu(cpu: &Scene, gpu_scene: &Scene) -> compare::Metrics {
    let ibl = prepare(cpu);
    let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
    let (frame, _) = render::render(cpu, W, H, light, RenderOptions::default());
    let g = gpu_frame(gpu_scene, ibl.as_ref());
    compare::compare(&frame.linear(), &g.radiance, W, H)
        .expect("compare frames")
        .0
}

/// `s` with every material drawn opaque (no blending, no transmission).
fn all_opaque(s: &Scene) -> Scene {
    let mut o = s.clone();
    for m in &mut o.materials {
        m.blend = false;
        m.transmission = 0.0;
    }
    assert!(!o.has_blend());
    o
}

/// tests/blend.rs's two blended squares over an opaque wall, plus a closed blended ball
/// (double-sided, so its back shows through its front) in front of them: the triangle
/// order matters where the ball's faces overlap each other and the squares.
fn blended_ball(w: u32, h: u32) -> Scene {
    use specula::internals::scene::Material;
    let mut s = crate::blend::layered(w, h, false);
    s.materials.push(Material {
        name: "ball".into(),
        base_color: Vec3::new(0.3, 0.9, 0.4),
        alpha: 0.35,
        blend: true,
        double_sided: true,
        roughness: 0.3,
        ..Default::default()
    });
    let mut ball = specula::internals::scene::primitives::uv_sphere(0.45, 32, 16);
    ball.transform = glam::Mat4::from_translation(Vec3::new(0.1, -0.25, 0.9));
    ball.material = 3;
    s.meshes.push(ball);
    s
}

/// Mean FLIP allowed on tests/blend.rs's layered squares (256×144): measured on lavapipe
/// (Mesa 22.3.6) 0.00000 to five places (RMSE 9.8e-9: the same shader, the same order);
/// the bound is a round 1e-4, far under what the GPU gives drawing them opaque (0.12068).
const MAX_BLEND_LAYERS_FLIP: f64 = 1e-4;
/// The same with [`blended_ball`]: measured 0.00039 (p99 0.0115), where the per-triangle
/// order of the ball's faces differs from the CPU's per-pixel one (pack::blend_key);
/// bound = 1.5 × that. Drawn opaque: 0.13670.
const MAX_BLEND_BALL_FLIP: f64 = 0.0006;
/// tests/transmission.rs's glass layers (opaque-mode glass, t = 0.9, behind alpha glass
/// with t = 0.5 and a volume) in the studio environment: measured 0.00022 (p99 0.0049);
/// bound = 1.5 × that. Drawn opaque: 0.15902.
const MAX_TRANSMISSION_FLIP: f64 = 0.00035;
/// The glTF quad with transmission and thickness textures (and a volume): measured
/// 0.00000 to five places (RMSE 1.1e-7); a round 1e-4, far under the GPU without the two
/// textures (0.10061).
const MAX_TRANSMISSION_TEXTURES_FLIP: f64 = 1e-4;

#[test]
fn gpu_matches_cpu_blended_layers() {
    // (scene, bound, least FLIP of the GPU drawing it opaque: half the measured value)
    for (name, s, bound, opaque_min) in [
        (
            "blend-layers",
            crate::blend::layered(W, H, false),
            MAX_BLEND_LAYERS_FLIP,
            0.06,
        ),
        ("blend-ball", blended_ball(W, H), MAX_BLEND_BALL_FLIP, 0.07),
    ] {
        let m = assert_cpu_matches_gpu(name, &s, bound);
        let o = cpu_vs_gpu(&s, &all_opaque(&s));
        eprintln!(
            "  '{name}': the GPU drawing every material opaque vs the CPU blending: mean FLIP {:.5}",
            o.flip_mean
        );
        assert!(o.flip_mean > opaque_min, "'{name}': {}", m.flip_mean);
    }
}

#[test]
fn gpu_matches_cpu_transmission() {
    let mut s = crate::transmission::glass_layers(W, H);
    s.environment = specula::internals::scene::default_environment();
    let m = assert_cpu_matches_gpu("transmission", &s, MAX_TRANSMISSION_FLIP);
    let o = cpu_vs_gpu(&s, &all_opaque(&s));
    eprintln!(
        "  'transmission': the GPU drawing every material opaque vs the CPU: mean FLIP {:.5}",
        o.flip_mean
    );
    // Half the measured 0.15902.
    assert!(o.flip_mean > 0.08, "{}", m.flip_mean);
}

#[test]
fn gpu_matches_cpu_transmission_textures() {
    use crate::gltf_gen::png_rgba;
    use serde_json::json;
    let ramp = |x: u32| (40 + 215 * x / 7) as u8;
    let pngs = [
        // 5: transmission (R), a ramp along u.
        png_rgba(8, 8, |x, _| [ramp(x), 0, 0, 255]),
        // 6: thickness (G), a ramp along v.
        png_rgba(8, 8, |_, y| [0, ramp(y), 0, 255]),
    ];
    let ext = json!({
        "KHR_materials_transmission": {"transmissionFactor": 0.9,
            "transmissionTexture": {"index": 5}},
        "KHR_materials_volume": {"thicknessFactor": 0.5, "thicknessTexture": {"index": 6},
            "attenuationColor": [0.9, 0.5, 0.2], "attenuationDistance": 0.3},
    });
    let s = crate::ext_textures::scene_png("gpu-trans-tex", ext, &pngs);
    let t = s.materials[0].textures;
    assert!(
        t.transmission.is_some() && t.thickness.is_some(),
        "{:?}",
        s.warnings
    );
    assert_cpu_matches_gpu("transmission-textures", &s, MAX_TRANSMISSION_TEXTURES_FLIP);
    let (frame, _) = render::render(&s, W, H, None, RenderOptions::default());
    let mut bare = s.clone();
    let t = &mut bare.materials[0].textures;
    (t.transmission, t.thickness) = (None, None);
    let (b, _) =
        compare::compare(&frame.linear(), &gpu_frame(&bare, None).radiance, W, H).expect("compare");
    eprintln!(
        "cpu vs gpu without the transmission and thickness textures: mean FLIP {:.5}",
        b.flip_mean
    );
    assert!(b.flip_mean > 0.05, "{}", b.flip_mean);
}
