//! How far the prefiltered specular cube is from the exact GGX convolution, and what it
//! costs: `cargo run --release --example prefilter_error -- [scene] [directions]`.
//!
//! For the scene's environment (default `spheres`, i.e. the studio map) at the default
//! image-light settings, this builds the radiance cube, then for each prefiltered level
//! (roughness 0.2 … 1) draws `directions` random texels (default 96, a fixed seed) and
//! compares against [`prefilter::convolve_brute`] over every mip-0 texel (the converged
//! oracle): the exact sum over a coarser mip ([`prefilter::convolve8`], what the prefilter
//! does), and the filtered importance sampling it replaced ([`prefilter::prefilter_dir`]
//! with the sample sets of [`prefilter::level_samples_with`]; `VARIANTS=1024:1,256:0.5`
//! lists sample count : lod bias pairs, default 1024, 256, 128, 64 at +1). Errors are
//! relative to the texel, or to a tenth of the map's mean for dark texels (the measure of
//! `tests/env.rs`, `prefiltered_texels_match_brute_force`): worst and RMS per level. The
//! time column is the CPU time of prefiltering the whole level with that set on one thread.
use glam::DVec3;
use specula::internals::env::cubemap::{Faces, radiance_cube, texel_dir};
use specula::internals::env::ibl::{CubeTexel, IblSettings};
use specula::internals::env::{load, prefilter};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = specula::load(args.get(1).map(String::as_str).unwrap_or("spheres")).unwrap();
    let dirs: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(96);
    let (env, _) = load::load_environment(&scene.environment).unwrap();
    let s = IblSettings::default();
    let n = s.face_size as usize;
    let (chain, radiance) = radiance_cube::<CubeTexel>(&env, n);
    let mip0: &Faces = &chain[0];
    let mean = mip0
        .data
        .iter()
        .map(|v| v.max_element() as f64)
        .sum::<f64>()
        / mip0.data.len() as f64;
    let top = (radiance.level_count() - 1) as f32;
    let levels = s.specular_mips as usize;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let variants: Vec<(u32, f32)> = std::env::var("VARIANTS")
        .ok()
        .map(|v| {
            v.split(',')
                .map(|p| {
                    let (m, b) = p.split_once(':').unwrap();
                    (m.parse().unwrap(), b.parse().unwrap())
                })
                .collect()
        })
        .unwrap_or_else(|| vec![(1024, 1.0), (256, 1.0), (128, 1.0), (64, 1.0)]);
    println!("level roughness size | samples bias | worst rms | ms (1 thread, whole level)");
    for m in 1..levels {
        let size = prefilter::level_size(n, m);
        let r = prefilter::level_roughness(m, levels);
        let texels: Vec<(usize, usize, usize)> = (0..dirs)
            .map(|_| {
                (
                    (rnd() % 6) as usize,
                    (rnd() % size as u64) as usize,
                    (rnd() % size as u64) as usize,
                )
            })
            .collect();
        let want: Vec<DVec3> = texels
            .iter()
            .map(|&(f, i, j)| {
                prefilter::convolve_brute(mip0, texel_dir(f, size, i, j).as_dvec3(), r as f64)
            })
            .collect();
        // The exact convolution over a coarser mip (1..=4): what `prefilter` now does, with
        // its 8-lane sum and its time for the whole level.
        for (k, coarse) in chain.iter().enumerate().take(5).skip(1) {
            let source = prefilter::Source::new(coarse);
            let (mut worst, mut sq) = (0.0f64, 0.0f64);
            for (&(f, i, j), w) in texels.iter().zip(&want) {
                let got = prefilter::convolve8(&source, texel_dir(f, size, i, j), r * r);
                let e = (got.as_dvec3() - *w).abs().max_element() / w.max_element().max(0.1 * mean);
                worst = worst.max(e);
                sq += e * e;
            }
            let t = Instant::now();
            let mut sink = 0.0f32;
            for f in 0..6 {
                for j in 0..size {
                    for i in 0..size {
                        sink += prefilter::convolve8(&source, texel_dir(f, size, i, j), r * r).x;
                    }
                }
            }
            let ms = t.elapsed().as_secs_f64() * 1e3;
            std::hint::black_box(sink);
            println!(
                "{m} {r:.1} {size:3} | sum over mip {k} ({:3}²) | {worst:.4} {:.4} | {ms:.1}",
                coarse.size,
                (sq / dirs as f64).sqrt()
            );
        }
        for &(samples, bias) in &variants {
            let set = prefilter::level_samples_with(r, samples, n, top, bias);
            let (mut worst, mut sq) = (0.0f64, 0.0f64);
            for (&(f, i, j), w) in texels.iter().zip(&want) {
                let got = prefilter::prefilter_dir(&radiance, texel_dir(f, size, i, j), &set);
                let e = (got.as_dvec3() - *w).abs().max_element() / w.max_element().max(0.1 * mean);
                worst = worst.max(e);
                sq += e * e;
            }
            let t = Instant::now();
            let mut sink = 0.0f32;
            for f in 0..6 {
                for j in 0..size {
                    for i in 0..size {
                        sink +=
                            prefilter::prefilter_dir(&radiance, texel_dir(f, size, i, j), &set).x;
                    }
                }
            }
            let ms = t.elapsed().as_secs_f64() * 1e3;
            std::hint::black_box(sink);
            println!(
                "{m} {r:.1} {size:3} | {samples:5} {bias:4.2} | {worst:.4} {:.4} | {ms:.1}",
                (sq / dirs as f64).sqrt()
            );
        }
    }
}
