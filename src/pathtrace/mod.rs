//! The path-traced reference: a one-bounce Monte Carlo solution of the reflectance equation
//! for the same [`Scene`] the rasterizer draws.
//!
//! Takes: a scene, the environment's [`EnvMap`] and [`ReferenceSettings`] (samples per
//! pixel, visibility on/off, seed, size, threads). Produces: a [`ReferenceImage`] of linear
//! radiance with the per-pixel standard error of the mean, and [`run_reference`] writes it as
//! `ref.exr` plus `ref.noise.json` (the convergence it was rendered to).
//!
//! Why it is built this way:
//! - *One bounce, same BRDF, same k per light type* ([`integrator`]): the rasterizer's
//!   error is then measured against the integral it approximates, not against a different
//!   light transport or material model. With `visibility` off the lighting integrals ignore
//!   occlusion, which is exactly what the rasterizer computes; with it on the image is the
//!   true one-bounce image with shadows.
//! - *Pixel area integrated*: each pixel averages jittered sub-pixel positions (the first
//!   ⌊√spp⌋² on a stratified grid, the rest uniform), using the rasterizer's pixel mapping:
//!   pixel (px, py), py = 0 the top row, covers ndc_x ∈ [2px/W − 1, 2(px+1)/W − 1] and
//!   ndc_y = 1 − 2(py + jitter)/H, through [`crate::scene::Camera::ray_dir`].
//! - *Deterministic*: each pixel has its own PCG stream seeded from (seed, pixel index), so an
//!   image depends on the seed only, never on the number of threads or their scheduling.
//! - *Measured convergence*: the standard error of each pixel's mean comes from the sample
//!   variance (it overestimates the error of stratified sampling slightly, so it is a safe
//!   bound); the summary is the mean relative standard error of luminance.
//! - *Never a NaN*: a sample that is not finite and non-negative is replaced by 0 and counted.

pub mod bvh;
pub mod integrator;
pub mod rng;

use crate::brdf::sampling::luminance;
use crate::env::EnvMap;
use crate::error::{Error, Result};
use crate::scene::{Scene, validate_size};
use glam::{DVec3, Vec2, Vec3};
use indicatif::{ProgressBar, ProgressStyle};
use integrator::Prepared;
use rayon::prelude::*;
use rng::Rng;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// How to render the reference.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceSettings {
    /// Samples per pixel (≥ 1).
    pub spp: u32,
    /// Shadow rays for the lighting integrals (true one-bounce) or not (the rasterizer's
    /// integral).
    pub visibility: bool,
    pub seed: u64,
    /// Worker threads; `None` runs on the current rayon pool.
    pub threads: Option<usize>,
    pub width: u32,
    pub height: u32,
    /// Sample every pixel at its centre only (the rasterizer's sample position) instead of
    /// integrating its area: isolates shading differences from anti-aliasing ones.
    pub pixel_centres: bool,
}

impl ReferenceSettings {
    /// The scene's own image size, visibility on, seed 0, the current thread pool.
    pub fn for_scene(scene: &Scene, spp: u32) -> Self {
        Self {
            spp,
            visibility: true,
            seed: 0,
            threads: None,
            width: scene.image.width,
            height: scene.image.height,
            pixel_centres: false,
        }
    }
}

/// A rendered reference.
#[derive(Clone, Debug)]
pub struct ReferenceImage {
    pub width: u32,
    pub height: u32,
    /// Linear RGB radiance, row-major from the top row.
    pub radiance: Vec<Vec3>,
    /// Standard error of each pixel's mean, per channel.
    pub std_error: Vec<Vec3>,
    pub spp: u32,
    pub seed: u64,
    pub visibility: bool,
    /// Wall-clock render time (BVH build included), seconds.
    pub seconds: f64,
    /// BVH build time, seconds.
    pub bvh_seconds: f64,
    /// Camera samples per second (render loop only).
    pub samples_per_sec: f64,
    /// Samples that were NaN, infinite or negative and were replaced by 0.
    pub rejected_samples: u64,
    /// Mean over pixels with luminance > 1e-6 of SE(luminance) / luminance.
    pub mean_rel_std_error: f64,
    /// Mean over all pixels of SE(luminance).
    pub mean_std_error: f64,
}

impl ReferenceImage {
    /// The noise estimate as JSON (written next to the image by [`run_reference`]).
    pub fn noise_json(&self) -> String {
        format!(
            "{{\n  \"width\": {},\n  \"height\": {},\n  \"spp\": {},\n  \"seed\": {},\n  \"visibility\": {},\n  \
             \"mean_std_error\": {:e},\n  \"mean_rel_std_error\": {:e},\n  \"rejected_samples\": {},\n  \
             \"seconds\": {:.3},\n  \"samples_per_sec\": {:.0}\n}}\n",
            self.width,
            self.height,
            self.spp,
            self.seed,
            self.visibility,
            self.mean_std_error,
            self.mean_rel_std_error,
            self.rejected_samples,
            self.seconds,
            self.samples_per_sec
        )
    }
}

/// Per-pixel running sums in f64.
#[derive(Clone, Copy, Default)]
struct Stats {
    sum: DVec3,
    sum2: DVec3,
    lum: f64,
    lum2: f64,
}

/// Render the one-bounce reference. Errors (bad size, zero spp, a thread pool that cannot be
/// built) are one line.
pub fn render_reference(
    scene: &Scene,
    env: &EnvMap,
    settings: &ReferenceSettings,
    progress: bool,
) -> Result<ReferenceImage> {
    validate_size(settings.width, settings.height).map_err(Error::invalid)?;
    if settings.spp == 0 {
        return Err(Error::invalid("reference: --spp must be at least 1"));
    }
    match settings.threads {
        Some(0) => Err(Error::invalid("reference: threads must be at least 1")),
        Some(n) => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .map_err(|e| Error::invalid(format!("reference: cannot start {n} threads: {e}")))?;
            pool.install(|| render_in_pool(scene, env, settings, progress))
        }
        None => render_in_pool(scene, env, settings, progress),
    }
}

fn render_in_pool(
    scene: &Scene,
    env: &EnvMap,
    s: &ReferenceSettings,
    progress: bool,
) -> Result<ReferenceImage> {
    let start = Instant::now();
    let prepared = Prepared::new(scene, env, s.visibility);
    let bvh_seconds = start.elapsed().as_secs_f64();
    let (w, h, spp) = (s.width as usize, s.height as usize, s.spp);
    let aspect = w as f32 / h as f32;
    let total = w as u64 * h as u64 * spp as u64;
    let bar = if progress {
        let b = ProgressBar::new(total);
        b.set_style(
            ProgressStyle::with_template(
                "reference {bar:40} {percent:>3}% {human_pos}/{human_len} samples, {per_sec}, ETA {eta}",
            )
            .expect("static template"),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let rejected = AtomicU64::new(0);
    let strata = (spp as f64).sqrt().floor() as u32;
    let render_start = Instant::now();
    let rows: Vec<Vec<Stats>> = (0..h)
        .into_par_iter()
        .map(|py| {
            let mut row = vec![Stats::default(); w];
            let mut bad = 0u64;
            for (px, st) in row.iter_mut().enumerate() {
                let mut rng = Rng::new(s.seed, (py * w + px) as u64);
                for k in 0..spp {
                    let j = if s.pixel_centres {
                        Vec2::splat(0.5)
                    } else if k < strata * strata {
                        let (sx, sy) = ((k % strata) as f32, (k / strata) as f32);
                        (Vec2::new(sx, sy) + rng.next_2d()) / strata as f32
                    } else {
                        rng.next_2d()
                    };
                    let ndc_x = 2.0 * (px as f32 + j.x) / w as f32 - 1.0;
                    let ndc_y = 1.0 - 2.0 * (py as f32 + j.y) / h as f32;
                    let dir = scene.camera.ray_dir(aspect, ndc_x, ndc_y);
                    let mut l = prepared.radiance(dir, &mut rng);
                    if !(l.is_finite() && l.min_element() >= 0.0) {
                        bad += 1;
                        l = Vec3::ZERO;
                    }
                    let ld = l.as_dvec3();
                    let y = luminance(l) as f64;
                    st.sum += ld;
                    st.sum2 += ld * ld;
                    st.lum += y;
                    st.lum2 += y * y;
                }
            }
            rejected.fetch_add(bad, Ordering::Relaxed);
            bar.inc(w as u64 * spp as u64);
            row
        })
        .collect();
    bar.finish_and_clear();
    let render_secs = render_start.elapsed().as_secs_f64();

    let n = spp as f64;
    let se = |sum: f64, sum2: f64| -> f64 {
        if spp < 2 {
            return 0.0;
        }
        let mean = sum / n;
        let var = ((sum2 - n * mean * mean) / (n - 1.0)).max(0.0);
        (var / n).sqrt()
    };
    let mut radiance = Vec::with_capacity(w * h);
    let mut std_error = Vec::with_capacity(w * h);
    let (mut rel_sum, mut rel_n, mut se_sum) = (0.0f64, 0usize, 0.0f64);
    for st in rows.iter().flatten() {
        radiance.push((st.sum / n).as_vec3());
        std_error.push(
            DVec3::new(
                se(st.sum.x, st.sum2.x),
                se(st.sum.y, st.sum2.y),
                se(st.sum.z, st.sum2.z),
            )
            .as_vec3(),
        );
        let mean_l = st.lum / n;
        let se_l = se(st.lum, st.lum2);
        se_sum += se_l;
        if mean_l > 1e-6 {
            rel_sum += se_l / mean_l;
            rel_n += 1;
        }
    }
    Ok(ReferenceImage {
        width: s.width,
        height: s.height,
        radiance,
        std_error,
        spp,
        seed: s.seed,
        visibility: s.visibility,
        seconds: start.elapsed().as_secs_f64(),
        bvh_seconds,
        samples_per_sec: total as f64 / render_secs.max(1e-9),
        rejected_samples: rejected.into_inner(),
        mean_rel_std_error: if rel_n > 0 {
            rel_sum / rel_n as f64
        } else {
            0.0
        },
        mean_std_error: se_sum / (w * h) as f64,
    })
}

/// The noise file written next to `image_path`: `ref.exr` → `ref.noise.json`.
pub fn noise_path(image_path: &Path) -> PathBuf {
    image_path.with_extension("noise.json")
}

/// Everything `specula reference SCENE --spp N -o ref.exr` does after loading the scene and
/// its environment: render, write the EXR (atomically) and the noise JSON beside it.
pub fn run_reference(
    scene: &Scene,
    env: &EnvMap,
    settings: &ReferenceSettings,
    out: &Path,
    progress: bool,
) -> Result<ReferenceImage> {
    let img = render_reference(scene, env, settings, progress)?;
    crate::output::write_exr(out, img.width, img.height, &img.radiance)?;
    crate::output::write_atomic(&noise_path(out), img.noise_json().as_bytes())?;
    Ok(img)
}
