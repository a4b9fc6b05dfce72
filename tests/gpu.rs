//! Feature `gpu`: the wgpu renderer on a Vulkan driver (lavapipe in CI) against the CPU
//! rasterizer — the same scene, the same prepared image light, the same BRDF in WGSL.
//!
//! These tests need a Vulkan adapter and fail (they do not skip) without one: `scripts/test`
//! installs lavapipe (`scripts/install-test-deps`); by hand, `apt-get install
//! mesa-vulkan-drivers`.

use specula::compare;
use specula::env::ibl::{Ibl, IblSettings};
use specula::gpu::{self, BrdfCase};
use specula::render::{self, RenderOptions};
use specula::scene::Scene;
use specula::shade::ImageLight;
use specula::shade::brdf::{self, BrdfParams, KMode};

use crate::common;
use glam::Vec3;
use std::path::PathBuf;
use std::process::Command;

const W: u32 = 256;
const H: u32 = 144;

/// Mean FLIP allowed between the two renderers (the bound).
const MAX_FLIP: f64 = 0.005;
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
    specula::env::needs_preparing(&scene.environment)
        .then(|| Ibl::uncached(&scene.environment, &settings()).expect("prepare IBL"))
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
    let scene = common::builtin(name, W, H);
    let ibl = prepare(&scene);
    let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
    let (frame, _) = render::render(&scene, W, H, light, RenderOptions::default());
    let cpu = frame.linear();
    let cpu_ids = frame.id_rows();
    let g = gpu_frame(&scene, ibl.as_ref());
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
    if m.flip_mean > MAX_FLIP || coverage < MIN_COVERAGE {
        let path = heatmap_path(name);
        compare::heatmap_png(&path, &map, W, H).expect("write heat map");
        panic!(
            "'{name}': CPU vs wgpu mean FLIP {:.5} (max {MAX_FLIP}), coverage {:.4}% (min {}%); heat map: {}",
            m.flip_mean,
            coverage * 100.0,
            MIN_COVERAGE * 100.0,
            path.display()
        );
    }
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

/// The WGSL `eval_cos` (the function `fs_main` calls per light) against `brdf::eval_cos` on
/// a grid of normals, view and light directions (down to 89.5° from the normal, and below
/// the horizon) and materials (roughness from the 0.045 clamp to 1, dielectric to metal,
/// reflectance 0 to 1), both Smith k remaps.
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
                                for mode in [KMode::Punctual, KMode::Ibl] {
                                    cases.push(BrdfCase {
                                        n,
                                        v,
                                        l,
                                        params: BrdfParams::new(base, m, r, refl),
                                        mode,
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
        let n = Vec3::Z;
        let v = Vec3::new(0.6, 0.0, 0.8);
        let l = Vec3::new(-0.6, 0.0, 0.8);
        cases.push(BrdfCase {
            n,
            v,
            l,
            params: BrdfParams::new(base, 1.0, r, 0.5),
            mode: KMode::Punctual,
        });
    }
    let (out, adapter) = gpu::eval_cos_gpu(&cases).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.len(), cases.len());
    let (mut worst, mut worst_at, mut nonzero) = (0.0f32, 0usize, 0usize);
    for (i, (c, g)) in cases.iter().zip(&out).enumerate() {
        let want = brdf::eval_cos(&c.params, c.n, c.v, c.l, c.mode);
        for k in 0..3 {
            let (w, got) = (want[k], g[k]);
            assert!(got.is_finite(), "case {i}: WGSL gave {got}");
            if w == 0.0 {
                assert_eq!(got, 0.0, "case {i} ({c:?}): Rust 0, WGSL {got}");
                continue;
            }
            nonzero += 1;
            let rel = (got - w).abs() / w.abs();
            if rel > worst {
                (worst, worst_at) = (rel, i);
            }
        }
    }
    eprintln!(
        "WGSL eval_cos on {adapter}: {} cases ({nonzero} non-zero channels), worst relative difference {worst:.2e} at case {worst_at}",
        cases.len()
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
