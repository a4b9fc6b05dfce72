//! The cap lights' lobe widening (`shade::ibl::KAPPA`, `widened_alpha`), measured two ways:
//! `cargo run --release --example cap_widening -- [OUT_DIR]`.
//!
//! 1. Known answers: for a white conductor (F0 = 1) under a cap of uniform radiance 1
//!    centred on the mirror direction (and one 1.5 radii off it, out of the plane of
//!    incidence), the cap light's value (`cap_lights_f64`) against the cap integrated
//!    numerically (`cap_integrated_f64`, a 400 × 1600 polar grid), for the form in
//!    use, α′² = α² + (½ tan ρ)² / n·v, and the linear form α′ = α + ¼ tan ρ it replaced
//!    (the same value rescaled by the ratio of the two (α/α′)²). Also the worst pixels
//!    (relative squared error) of `--quality high` on spheres-esplanade.
//! 2. Images: the bench's image-lit scenes at its error size 480×270 with `--ibl-lights 2`
//!    and `--quality high` (FIS 8) against its cached references under `OUT_DIR/refs/`
//!    (default `/work/bench-refs`; noise 0.01, two seeds): FLIP mean, relMSE, PSNR.
use glam::{DVec3, Vec3};
use specula::internals::bench::SceneSpec;
use specula::internals::bench::sweep::{prepare, reference};
use specula::internals::brdf::{BrdfParams, Geometry};
use specula::internals::compare::compare;
use specula::internals::env::ibl::IblSettings;
use specula::internals::env::lights::CapLight;
use specula::internals::render::{self, RenderOptions};
use specula::internals::shade::ImageLight;
use specula::internals::shade::ibl::{KAPPA, cap_integrated_f64, cap_lights_f64};
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/work/bench-refs".into()),
    );
    println!("known answers: cap value / integrated cap (1 = exact)");
    println!("roughness | n·v | ρ° | offset | in use (κ={KAPPA}, ÷ n·v) | linear κ=0.25");
    let n = DVec3::Y;
    for &rough in &[0.05f32, 0.1, 0.2, 0.4, 0.6] {
        for &nv in &[1.0f64, 0.35] {
            let v = DVec3::new((1.0 - nv * nv).sqrt(), nv, 0.0);
            let r = n * (2.0 * n.dot(v)) - v;
            for &deg in &[1.0f64, 3.6, 12.4] {
                for &off in &[0.0f64, 1.5] {
                    let rho = deg.to_radians();
                    // Tilt the cap's centre from r by `off` radii, out of the plane of
                    // incidence (the z axis).
                    let t = off * rho;
                    let dir = (r * t.cos() + DVec3::Z * t.sin()).normalize();
                    let omega = std::f64::consts::TAU * (1.0 - rho.cos());
                    let cap = CapLight {
                        dir: dir.as_vec3(),
                        power: Vec3::splat(omega as f32),
                        cos_r: rho.cos() as f32,
                        sin_r: rho.sin() as f32,
                    };
                    let p = BrdfParams::new(Vec3::ONE, 1.0, rough, 0.5);
                    let exact = cap_integrated_f64(&p, n, v, dir, rho.cos(), DVec3::ONE, 400).x;
                    let got = cap_lights_f64(&[cap], &p, n, v, Geometry::SchlickGgx).x;
                    let a = p.alpha as f64;
                    let w = KAPPA as f64 * rho.tan();
                    let quad = (a * a + w * w / nv).sqrt().min(1.0);
                    let lin = (a + 0.25 * rho.tan()).min(1.0);
                    let old = got * (quad / lin).powi(2);
                    println!(
                        "{rough:.2} | {nv:.2} | {deg:.1} | {off:.1} | {:.3} | {:.3}",
                        got / exact,
                        old / exact
                    );
                }
            }
        }
    }
    println!();
    println!("images at 480x270 against the bench references (FLIP mean / relMSE / PSNR dB)");
    for name in [
        "spheres-studio",
        "spheres-esplanade",
        "suzanne-studio",
        "suzanne-esplanade",
        "bunny-studio",
        "bunny-esplanade",
        "textured-studio",
    ] {
        let (scene, map) = name.split_once('-').expect("SCENE-MAP");
        let spec = SceneSpec::new(scene, Some(map));
        let s = spec.load(480, 270).expect("scene");
        let (refpx, info) =
            reference(&s, &spec.label(), 4096, Some(0.01), &out, false).expect("reference");
        let mut line = format!(
            "{name}: ref noise {:.4} floor {:.4}",
            info.mean_rel_std_error,
            info.floor_flip.unwrap_or(f64::NAN)
        );
        for (label, lights, fis) in [
            ("default", 0, 0),
            ("ibl-lights 2", 2, 0),
            ("high (fis 8)", 0, 8),
        ] {
            let settings = IblSettings {
                bright_lights: lights,
                ..IblSettings::default()
            };
            let (ibl, _, _) = prepare(&s, &settings).expect("image light");
            let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
            let opts = RenderOptions {
                ibl_fis_samples: fis,
                ..RenderOptions::ALL_SKIPS
            };
            let img = render::render(&s, 480, 270, light, opts).0.linear();
            let (m, _) = compare(&refpx, &img, 480, 270).expect("compare");
            if name == "spheres-esplanade" && fis > 0 {
                let mut e: Vec<(f32, usize)> = (0..img.len())
                    .map(|i| {
                        let (t, r) = (img[i].x, refpx[i].x);
                        ((t - r) * (t - r) / (r * r + 1e-2), i)
                    })
                    .collect();
                e.sort_by(|a, b| b.0.total_cmp(&a.0));
                for &(err, i) in &e[..6] {
                    println!(
                        "  worst: x {} y {} rel.sq.err {err:.1} ours {} ref {}",
                        i % 480,
                        i / 480,
                        img[i],
                        refpx[i]
                    );
                }
            }
            line += &format!(
                " | {label} {:.4} / {:.4} / {:.2}",
                m.flip_mean, m.relmse, m.psnr
            );
        }
        println!("{line}");
    }
}
