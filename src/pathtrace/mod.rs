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
//! - *Measured convergence*: the summary is the mean relative standard error of luminance.
//!   A fixed-spp render estimates each pixel's standard error from the sample variance,
//!   which overestimates the error of stratified sampling (much so at edges, where the
//!   samples split between two surfaces but every 4×4 stratum gets its share).
//! - *Converged on request* (`noise`): the render runs in passes of [`PASS_SPP`] samples (a
//!   4×4 stratified grid each), and the error estimate is the spread of the pass means
//!   (batch means), which measures the stratified estimator's true error. After each round
//!   it predicts the passes the target needs (error ∝ 1/√passes) and runs at most as many
//!   again as are done, until the target or the `spp` cap. Each pixel keeps its random
//!   stream between passes, so a progressive image too depends on the seed only.
//!   Measured alternative: per-pixel adaptive sampling was not built; the uniform passes
//!   keep every pixel's estimate unbiased and the stopping rule global.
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
    /// Samples per pixel (≥ 1); with `noise`, the most samples per pixel.
    pub spp: u32,
    /// Render progressively, in passes of [`PASS_SPP`] samples, until the mean relative
    /// standard error of luminance is at most this (or `spp` is reached). `None`: exactly
    /// `spp` samples in one pass (the image is then the same as before progressive renders
    /// existed).
    pub noise: Option<f64>,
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
            noise: None,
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
    /// Samples per pixel rendered.
    pub spp: u32,
    /// Passes the error estimate is over: 1 for a fixed-spp render (the estimate is then
    /// the sample variance), else the number of [`PASS_SPP`]-sample passes (the estimate is
    /// the spread of the pass means).
    pub passes: u32,
    /// The noise target asked for, if any.
    pub noise_target: Option<f64>,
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
            "{{\n  \"width\": {},\n  \"height\": {},\n  \"spp\": {},\n  \"passes\": {},\n  \"noise_target\": {},\n  \"seed\": {},\n  \"visibility\": {},\n  \
             \"mean_std_error\": {:e},\n  \"mean_rel_std_error\": {:e},\n  \"rejected_samples\": {},\n  \
             \"seconds\": {:.3},\n  \"samples_per_sec\": {:.0}\n}}\n",
            self.width,
            self.height,
            self.spp,
            self.passes,
            self.noise_target
                .map_or_else(|| "null".to_string(), |t| format!("{t:e}")),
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

/// Samples per pixel in one pass of a progressive (noise-targeted) render: a 4×4 stratified
/// grid of pixel positions.
pub const PASS_SPP: u32 = 16;
/// Passes of the first round of a progressive render: the batch-means error estimate needs a
/// few passes before it means anything.
const FIRST_PASSES: u32 = 4;

/// Per-pixel sums of one run of samples, in f64.
#[derive(Clone, Copy, Default)]
struct Stats {
    sum: DVec3,
    sum2: DVec3,
    lum: f64,
    lum2: f64,
}

/// A pixel of a render: its random stream (kept between passes) and its sums. In a fixed-spp
/// render `acc` holds the per-sample sums; in a progressive one it holds the sums of the
/// per-pass means (the batch means whose spread gives the error estimate).
#[derive(Clone)]
struct Pixel {
    rng: Rng,
    acc: Stats,
}

/// Standard error of the mean of `n` values with sum `sum` and sum of squares `sum2`.
fn std_err(sum: f64, sum2: f64, n: f64) -> f64 {
    if n < 2.0 {
        return 0.0;
    }
    let mean = sum / n;
    let var = ((sum2 - n * mean * mean) / (n - 1.0)).max(0.0);
    (var / n).sqrt()
}

/// (mean relative standard error of luminance, mean standard error) over the pixels whose
/// sums are `acc` of `n` values each.
fn noise_of(px: &[Pixel], n: f64) -> (f64, f64) {
    let (mut rel_sum, mut rel_n, mut se_sum) = (0.0f64, 0usize, 0.0f64);
    for p in px {
        let mean_l = p.acc.lum / n;
        let se_l = std_err(p.acc.lum, p.acc.lum2, n);
        se_sum += se_l;
        if mean_l > 1e-6 {
            rel_sum += se_l / mean_l;
            rel_n += 1;
        }
    }
    let rel = if rel_n > 0 {
        rel_sum / rel_n as f64
    } else {
        0.0
    };
    (rel, se_sum / px.len().max(1) as f64)
}

/// Render the one-bounce reference. Errors (bad size, zero spp, a bad noise target, a thread
/// pool that cannot be built) are one line.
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
    if let Some(t) = settings.noise
        && !(t.is_finite() && t > 0.0 && t < 1.0)
    {
        return Err(Error::invalid(format!(
            "reference: --noise must be in (0, 1), got {t}"
        )));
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

/// The camera samples of one pass, all pixels in parallel (rows): `passes` runs of `n`
/// samples per pixel (sub-pixel positions stratified on ⌊√n⌋² cells within each run). With
/// `batch`, each run's mean is folded into the pixel's sums (progressive); without, every
/// sample is (fixed spp, a single run).
struct Pass<'p, 'a> {
    prepared: &'p Prepared<'a>,
    scene: &'p Scene,
    s: &'p ReferenceSettings,
    bar: &'p ProgressBar,
    rejected: &'p AtomicU64,
}

impl Pass<'_, '_> {
    fn run(&self, pixels: &mut [Pixel], passes: u32, n: u32, batch: bool) {
        let (w, h) = (self.s.width as usize, self.s.height as usize);
        let aspect = w as f32 / h as f32;
        let strata = (n as f64).sqrt().floor() as u32;
        let rays = self.scene.camera.rays(aspect);
        pixels.par_chunks_mut(w).enumerate().for_each(|(py, row)| {
            let mut bad = 0u64;
            // Eight neighbouring pixels at a time: sample k of each is traced in one 8-ray
            // traversal, and each pixel still draws from its own generator in its own order
            // (jitter, then the shading's numbers, sample after sample), so the image is the
            // one pixel-by-pixel tracing gives (`Prepared::first_hits8`).
            for (c, group) in row.chunks_mut(8).enumerate() {
                let m = group.len();
                for _ in 0..passes {
                    let mut st = [Stats::default(); 8];
                    for k in 0..n {
                        let mut dirs = [Vec3::Z; 8];
                        for (i, pix) in group.iter_mut().enumerate() {
                            let rng = &mut pix.rng;
                            let j = if self.s.pixel_centres {
                                Vec2::splat(0.5)
                            } else if k < strata * strata {
                                let (sx, sy) = ((k % strata) as f32, (k / strata) as f32);
                                (Vec2::new(sx, sy) + rng.next_2d()) / strata as f32
                            } else {
                                rng.next_2d()
                            };
                            let px = c * 8 + i;
                            let ndc_x = 2.0 * (px as f32 + j.x) / w as f32 - 1.0;
                            let ndc_y = 1.0 - 2.0 * (py as f32 + j.y) / h as f32;
                            dirs[i] = rays.dir(ndc_x, ndc_y);
                        }
                        let hits = self.prepared.first_hits8(&dirs, m);
                        for (i, (s, pix)) in st.iter_mut().zip(group.iter_mut()).enumerate() {
                            let l = self.prepared.radiance_from(dirs[i], hits[i], &mut pix.rng);
                            let l = if l.is_finite() && l.min_element() >= 0.0 {
                                l
                            } else {
                                bad += 1;
                                Vec3::ZERO
                            };
                            let ld = l.as_dvec3();
                            let y = luminance(l) as f64;
                            s.sum += ld;
                            s.sum2 += ld * ld;
                            s.lum += y;
                            s.lum2 += y * y;
                        }
                    }
                    for (pix, st) in group.iter_mut().zip(&st) {
                        if batch {
                            let m = st.sum / n as f64;
                            let ml = st.lum / n as f64;
                            pix.acc.sum += m;
                            pix.acc.sum2 += m * m;
                            pix.acc.lum += ml;
                            pix.acc.lum2 += ml * ml;
                        } else {
                            pix.acc = *st;
                        }
                    }
                }
            }
            self.rejected.fetch_add(bad, Ordering::Relaxed);
            self.bar.inc(w as u64 * (passes * n) as u64);
        });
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
    let (w, h) = (s.width as usize, s.height as usize);
    let pixels_n = (w * h) as u64;
    let bar = if progress {
        let b = ProgressBar::new(pixels_n * s.spp as u64);
        b.set_style(
            ProgressStyle::with_template(
                "reference {bar:40} {percent:>3}% {human_pos}/{human_len} samples, {per_sec}, ETA {eta} {msg}",
            )
            .expect("static template"),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let rejected = AtomicU64::new(0);
    let mut pixels: Vec<Pixel> = (0..w * h)
        .map(|i| Pixel {
            rng: Rng::new(s.seed, i as u64),
            acc: Stats::default(),
        })
        .collect();
    let pass = Pass {
        prepared: &prepared,
        scene,
        s,
        bar: &bar,
        rejected: &rejected,
    };
    let render_start = Instant::now();
    // `n`: values in each pixel's sums (samples, or pass means); `spp`: samples per pixel.
    let (n, spp, passes) = match s.noise {
        None => {
            pass.run(&mut pixels, 1, s.spp, false);
            (s.spp as f64, s.spp, 1)
        }
        Some(target) => {
            let max_passes = s.spp.div_ceil(PASS_SPP).max(FIRST_PASSES);
            let mut done = 0u32;
            let mut round = FIRST_PASSES;
            bar.set_length(pixels_n * (round * PASS_SPP) as u64);
            loop {
                pass.run(&mut pixels, round, PASS_SPP, true);
                done += round;
                let (e, _) = noise_of(&pixels, done as f64);
                bar.set_message(format!("noise {e:.4} → {target}"));
                if e <= target || done >= max_passes {
                    break;
                }
                // Error ∝ 1/√passes: the passes the target needs (5% margin), at most double
                // what is done per round so that the estimate is refreshed on the way.
                let need = (done as f64 * (e / target).powi(2) * 1.05).ceil() as u32;
                round = need
                    .saturating_sub(done)
                    .clamp(1, done)
                    .min(max_passes - done);
                bar.set_length(pixels_n * (need.min(max_passes) * PASS_SPP) as u64);
            }
            (done as f64, done * PASS_SPP, done)
        }
    };
    bar.finish_and_clear();
    let render_secs = render_start.elapsed().as_secs_f64();
    let total = pixels_n * spp as u64;

    let (mean_rel_std_error, mean_std_error) = noise_of(&pixels, n);
    let mut radiance = Vec::with_capacity(w * h);
    let mut std_error = Vec::with_capacity(w * h);
    for p in &pixels {
        let a = &p.acc;
        radiance.push((a.sum / n).as_vec3());
        std_error.push(
            DVec3::new(
                std_err(a.sum.x, a.sum2.x, n),
                std_err(a.sum.y, a.sum2.y, n),
                std_err(a.sum.z, a.sum2.z, n),
            )
            .as_vec3(),
        );
    }
    Ok(ReferenceImage {
        width: s.width,
        height: s.height,
        radiance,
        std_error,
        spp,
        passes,
        noise_target: s.noise,
        seed: s.seed,
        visibility: s.visibility,
        seconds: start.elapsed().as_secs_f64(),
        bvh_seconds,
        samples_per_sec: total as f64 / render_secs.max(1e-9),
        rejected_samples: rejected.into_inner(),
        mean_rel_std_error,
        mean_std_error,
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
