//! The measurements at the bench size: references (cached on disk), the one-knob-at-a-time
//! quality sweep, the skip on/off timings, and the lavapipe comparison with the 1080p
//! headline. Errors are measured at the error size ([`Config::error_size`]: each setting
//! drawn once more there) against a reference of that size, the mean of two seeds
//! ([`reference`]); the headline's at its own size.

use super::{Config, RefInfo, Results, Row, SceneSpec, median_min_max};
use crate::compare::compare;
use crate::env::ibl::{DiffuseMode, Ibl, IblSettings};
use crate::error::{Error, Result};
use crate::render::{self, RenderOptions};
use crate::scene::Scene;
use crate::shade::ImageLight;
use glam::Vec3;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};

/// A progress bar of `n` steps (hidden when `show` is false).
pub fn bar(n: u64, msg: &str, show: bool) -> ProgressBar {
    if !show {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(n);
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {elapsed} {wide_msg}")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(msg.to_string());
    pb
}

/// Where the reference of `label` at `w×h`, `spp` (the cap with a noise target) and `seed`
/// is cached. `noise` is the target of the two-seed mean ([`reference`]): each seed's file
/// is named `-n{noise}` though it was rendered to √2 × that.
pub fn reference_path(
    out: &Path,
    label: &str,
    w: u32,
    h: u32,
    spp: u32,
    noise: Option<f64>,
    seed: u64,
) -> PathBuf {
    let n = noise.map_or_else(String::new, |t| format!("-n{t}m2"));
    let s = if seed == 0 {
        String::new()
    } else {
        format!("-s{seed}")
    };
    out.join("refs")
        .join(format!("{label}-{w}x{h}-{spp}{n}{s}.exr"))
}

/// One reference image: pixels, spp, mean rel. std. error, render seconds (`None`: read
/// from the cache) and its path.
type SeedRef = (Vec<Vec3>, u32, f64, Option<f64>, PathBuf);

/// One cached reference image ([`SeedRef`]) of `seed`, rendered to the noise target
/// `seed_noise` (the file is named after `noise`, the two-seed mean's target).
#[allow(clippy::too_many_arguments)]
fn reference_seed(
    scene: &Scene,
    label: &str,
    spp: u32,
    noise: Option<f64>,
    seed_noise: Option<f64>,
    seed: u64,
    out: &Path,
    progress: bool,
) -> Result<SeedRef> {
    let (w, h) = (scene.image.width, scene.image.height);
    let path = reference_path(out, label, w, h, spp, noise, seed);
    let noise_file = crate::pathtrace::noise_path(&path);
    if path.exists() && noise_file.exists() {
        let (rw, rh, px, _) = crate::output::read_image(&path)?;
        let text = std::fs::read_to_string(&noise_file).map_err(|e| Error::file(&noise_file, e))?;
        let json: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| Error::file(&noise_file, e))?;
        let rel = json["mean_rel_std_error"].as_f64();
        let got = json["spp"].as_u64().unwrap_or(spp as u64) as u32;
        if let (true, Some(rel)) = ((rw, rh) == (w, h), rel) {
            return Ok((px, got, rel, None, path));
        }
    }
    let (env, _) = crate::env::load::load_environment(&scene.environment)?;
    let settings = crate::pathtrace::ReferenceSettings {
        visibility: false,
        noise: seed_noise,
        seed,
        ..crate::pathtrace::ReferenceSettings::for_scene(scene, spp)
    };
    let img = crate::pathtrace::run_reference(scene, &env, &settings, &path, progress)?;
    Ok((
        img.radiance,
        img.spp,
        img.mean_rel_std_error,
        Some(img.seconds),
        path,
    ))
}

/// The mean of two independent estimates of the same pixels with `n0` and `n1` samples,
/// weighted by their samples (unbiased, and the least variance for estimates whose variance
/// is ∝ 1/samples), and its mean relative standard error from theirs: each seed's
/// error × √(its samples) is its per-sample spread, and the mean has n0 + n1 samples.
pub fn two_seed_mean(a: (&[Vec3], u32, f64), b: (&[Vec3], u32, f64)) -> (Vec<Vec3>, f64) {
    let (n0, n1) = (f64::from(a.1), f64::from(b.1));
    let (w0, w1) = ((n0 / (n0 + n1)) as f32, (n1 / (n0 + n1)) as f32);
    let px =
        a.0.iter()
            .zip(b.0)
            .map(|(&x, &y)| x * w0 + y * w1)
            .collect();
    let spread = 0.5 * (a.2 * n0.sqrt() + b.2 * n1.sqrt());
    (px, spread / (n0 + n1).sqrt())
}

/// The path-traced reference of `scene` (visibility off: the rasterizer's integral) at the
/// scene's image size: read from `out/refs/` when there, else rendered and written there
/// with its noise JSON.
///
/// With a noise target two independent references are rendered (seeds 0 and 1), each to
/// √2 × the target, and the error is measured against their sample-weighted mean, whose
/// noise is then the target ([`two_seed_mean`]): the same samples as one seed rendered to
/// the target, but they also give the floor, the FLIP between the two seeds
/// ([`RefInfo::floor_flip`]). That floor is of two images each √2 × noisier than the mean
/// measured against, so it over-states (never hides) what the mean's noise adds to an error.
/// Without a target: `spp` samples of seed 0, no floor.
pub fn reference(
    scene: &Scene,
    label: &str,
    spp: u32,
    noise: Option<f64>,
    out: &Path,
    progress: bool,
) -> Result<(Vec<Vec3>, RefInfo)> {
    let (w, h) = (scene.image.width, scene.image.height);
    let seed_noise = noise.map(|t| t * std::f64::consts::SQRT_2);
    let (px, got, rel, secs, path) =
        reference_seed(scene, label, spp, noise, seed_noise, 0, out, progress)?;
    let (px, got, rel, floor_flip, secs) = if noise.is_some() {
        let (px1, got1, rel1, secs1, _) =
            reference_seed(scene, label, spp, noise, seed_noise, 1, out, progress)?;
        let (m, _) = compare(&px, &px1, w, h)?;
        let secs = match (secs, secs1) {
            (None, None) => None,
            (a, b) => Some(a.unwrap_or(0.0) + b.unwrap_or(0.0)),
        };
        let (mean, rel_mean) = two_seed_mean((&px, got, rel), (&px1, got1, rel1));
        (mean, got + got1, rel_mean, Some(m.flip_mean), secs)
    } else {
        (px, got, rel, None, secs)
    };
    let info = RefInfo {
        scene: label.into(),
        width: w,
        height: h,
        spp: got,
        mean_rel_std_error: rel,
        noise_target: noise,
        floor_flip,
        path,
        seconds: secs,
    };
    Ok((px, info))
}

/// Prepare the image light for `settings` (None when the environment gives no light), its
/// DFG table for the scene's geometry term. Returns it with the preparation time in ms and
/// the cache status; its warnings are not shown (the bench draws progress bars, and every
/// setting would repeat them).
pub fn prepare(
    scene: &Scene,
    settings: &IblSettings,
) -> Result<(Option<Ibl>, Option<f64>, String)> {
    let settings = IblSettings {
        geometry: scene.geometry,
        ..settings.clone()
    };
    let prepared = crate::env::prepare_scene_light(&scene.environment, &settings)?;
    Ok(match prepared {
        None => (None, None, String::new()),
        Some((ibl, report)) => (
            Some(ibl),
            Some(report.seconds * 1e3),
            format!("prepare {:?}", report.cache).to_lowercase(),
        ),
    })
}

/// Render one untimed frame, then `runs` frames of `scene` at its image size; the median of
/// `Stats::total()`, and the error against `error`'s reference: of the last frame when the
/// error scene has the same image size, else of one more frame of the error scene (the same
/// scene at the error size, [`Config::error_size`]) with the same light and options.
pub fn measure_cpu(
    scene: &Scene,
    ibl: Option<&Ibl>,
    opts: RenderOptions,
    runs: usize,
    error: Option<(&Scene, &[Vec3])>,
) -> Result<Row> {
    let (w, h) = (scene.image.width, scene.image.height);
    let light = ibl.map(|i| i as &dyn ImageLight);
    // One untimed frame first: allocations, page faults and caches of the first frame are
    // not what a steady frame costs.
    let _ = render::render(scene, w, h, light, opts);
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..runs.max(1) {
        let (frame, stats) = render::render(scene, w, h, light, opts);
        times.push(stats.total().as_secs_f64() * 1e3);
        last = Some(frame);
    }
    let (median, min, max) = median_min_max(&mut times);
    let mut row = Row {
        backend: "cpu".into(),
        width: w,
        height: h,
        threads: rayon::current_num_threads(),
        triangles: scene.triangle_count() as u64,
        runs: times.len(),
        median_ms: median,
        min_ms: min,
        max_ms: max,
        ..Row::default()
    };
    if let (Some((es, r)), Some(f)) = (error, last) {
        let (ew, eh) = (es.image.width, es.image.height);
        let test = if (ew, eh) == (w, h) {
            f.linear()
        } else {
            render::render(es, ew, eh, light, opts).0.linear()
        };
        set_error(&mut row, r, &test, ew, eh)?;
    }
    Ok(row)
}

/// Fill the error columns of `row` from `test` against `reference`.
fn set_error(row: &mut Row, reference: &[Vec3], test: &[Vec3], w: u32, h: u32) -> Result<()> {
    let (m, _) = compare(reference, test, w, h)?;
    row.flip_mean = Some(m.flip_mean);
    row.relmse = Some(m.relmse);
    row.psnr = Some(m.psnr);
    Ok(())
}

/// One point of the sweep: which knob, its value, and the settings it gives.
struct Setting {
    knob: &'static str,
    value: String,
    ibl: IblSettings,
    opts: RenderOptions,
}

fn settings_for(config: &Config, has_ibl: bool) -> Vec<Setting> {
    let d = IblSettings::default();
    let o = RenderOptions::ALL_SKIPS;
    let k = &config.knobs;
    let mut v = Vec::new();
    let mut add = |knob: &'static str, value: String, ibl: IblSettings, opts: RenderOptions| {
        v.push(Setting {
            knob,
            value,
            ibl,
            opts,
        })
    };
    if has_ibl {
        for &f in &k.face_size {
            let ibl = IblSettings {
                face_size: f,
                ..d.clone()
            };
            add("face_size", f.to_string(), ibl, o);
        }
        for &n in &k.prefilter_samples {
            let ibl = IblSettings {
                prefilter_samples: n,
                ..d.clone()
            };
            add("prefilter_samples", n.to_string(), ibl, o);
        }
        for m in &k.diffuse {
            let ibl = IblSettings {
                diffuse: m.clone(),
                ..d.clone()
            };
            let value = match m {
                DiffuseMode::Sh9 => "sh9",
                DiffuseMode::Cubemap => "cubemap",
            };
            add("diffuse", value.into(), ibl, o);
        }
        for &m in &k.multiscatter {
            let ibl = IblSettings {
                multiscatter: m,
                ..d.clone()
            };
            add("multiscatter", if m { "on" } else { "off" }.into(), ibl, o);
        }
        for &dir in &k.ibl_direction {
            let ibl = IblSettings {
                direction: dir,
                ..d.clone()
            };
            add("ibl_direction", dir.name().into(), ibl, o);
        }
        for &n in &k.ibl_lights {
            let ibl = IblSettings {
                bright_lights: n,
                ..d.clone()
            };
            add("ibl_lights", n.to_string(), ibl, o);
        }
    }
    for &s in &k.ssaa {
        add(
            "ssaa",
            s.to_string(),
            d.clone(),
            RenderOptions { ssaa: s, ..o },
        );
    }
    for &m in &k.msaa {
        add(
            "msaa",
            m.to_string(),
            d.clone(),
            RenderOptions { msaa: m, ..o },
        );
    }
    if has_ibl {
        for &n in &k.ibl_mc_samples {
            let opts = RenderOptions {
                ibl_mc_samples: n,
                ..o
            };
            add("ibl_mc_samples", n.to_string(), d.clone(), opts);
        }
        for &n in &k.ibl_fis_samples {
            let opts = RenderOptions {
                ibl_fis_samples: n,
                ..o
            };
            add("ibl_fis_samples", n.to_string(), d.clone(), opts);
        }
    }
    // The presets as `specula render --quality` maps them (no explicit flags).
    for &q in &k.quality {
        let (ibl, opts) = preset(q, has_ibl);
        add("quality", q.name().into(), ibl, opts);
    }
    v
}

/// The image-light settings and render options `specula render --quality q` uses (no
/// explicit flags), from the bench's defaults.
fn preset(q: crate::scene::Quality, has_ibl: bool) -> (IblSettings, RenderOptions) {
    let d = IblSettings::default();
    let o = RenderOptions::ALL_SKIPS;
    let p = crate::shade::ibl_fis::Preset::of(q);
    let ibl = IblSettings {
        face_size: p.face_size.unwrap_or(d.face_size),
        prefilter_samples: p.prefilter_samples.unwrap_or(d.prefilter_samples),
        ..d
    };
    let (fis, mc) = p.ibl.map_or((0, 0), |m| m.samples());
    let opts = RenderOptions {
        msaa: p.msaa.unwrap_or(o.msaa),
        ibl_fis_samples: if has_ibl { fis } else { 0 },
        ibl_mc_samples: if has_ibl { mc } else { 0 },
        ..o
    };
    (ibl, opts)
}

/// The default-quality measurement and the sweep of every knob, on every bench scene.
pub fn run_sweeps(config: &Config, out: &Path, res: &mut Results) -> Result<()> {
    let default_ibl = IblSettings::default();
    let (ew, eh) = config.error_dims();
    let plans: Vec<(SceneSpec, Scene, Scene, Vec<Setting>)> = config
        .scenes
        .iter()
        .map(|spec| {
            let scene = spec.load(config.width, config.height)?;
            let err_scene = spec.load(ew, eh)?;
            let has_ibl = crate::env::needs_preparing(&scene.environment);
            let s = settings_for(config, has_ibl);
            Ok((spec.clone(), scene, err_scene, s))
        })
        .collect::<Result<_>>()?;
    let steps: usize = plans.iter().map(|p| p.3.len() + 2).sum();
    let pb = bar(steps as u64, "sweep", config.progress);
    for (spec, scene, err_scene, settings) in &plans {
        let label = spec.label();
        pb.set_message(format!("{label}: reference"));
        let (reference, info) = pb.suspend(|| {
            reference(
                err_scene,
                &label,
                config.ref_spp,
                config.ref_noise,
                out,
                config.progress,
            )
        })?;
        res.refs.push(info);
        let err = Some((err_scene, reference.as_slice()));
        pb.inc(1);
        pb.set_message(format!("{label}: default"));
        let (ibl, prep_ms, prep_note) = prepare(scene, &default_ibl)?;
        let mut base = measure_cpu(
            scene,
            ibl.as_ref(),
            RenderOptions::ALL_SKIPS,
            config.runs,
            err,
        )?;
        base.section = "sweep".into();
        base.scene = label.clone();
        base.knob = "default".into();
        base.value = "default".into();
        base.prepare_ms = prep_ms;
        res.rows.push(base.clone());
        pb.inc(1);
        for s in settings {
            pb.set_message(format!("{label}: {} {}", s.knob, s.value));
            let row = if s.ibl == default_ibl
                && s.opts.ssaa == 1
                && s.opts.msaa <= 1
                && s.opts.ibl_mc_samples == 0
                && s.opts.ibl_fis_samples == 0
            {
                // The default itself: the same measurement, not a second one.
                Row {
                    knob: s.knob.into(),
                    value: s.value.clone(),
                    ..base.clone()
                }
            } else if s.ibl == default_ibl {
                let mut r = measure_cpu(scene, ibl.as_ref(), s.opts, config.runs, err)?;
                r.prepare_ms = prep_ms;
                r
            } else {
                let (ibl2, ms, _) = prepare(scene, &s.ibl)?;
                let mut r = measure_cpu(scene, ibl2.as_ref(), s.opts, config.runs, err)?;
                r.prepare_ms = ms;
                r
            };
            res.rows.push(Row {
                section: "sweep".into(),
                scene: label.clone(),
                knob: s.knob.into(),
                value: s.value.clone(),
                ..row
            });
            pb.inc(1);
        }
        if !prep_note.is_empty() {
            res.notes.push(format!(
                "{label}: default image light {prep_note} ({:.1} ms)",
                prep_ms.unwrap_or(0.0)
            ));
        }
    }
    pb.finish_and_clear();
    Ok(())
}

type SkipFlip = fn(RenderOptions) -> RenderOptions;

/// Frame time with each skip switched off against all on, and `NO_SKIPS` against
/// `ALL_SKIPS`, on the scenes where each matters; one run.
pub fn run_skips(config: &Config, res: &mut Results) -> Result<()> {
    let plan: [(&str, Vec<(&str, SkipFlip)>); 3] = [
        (
            "many_lights",
            vec![("light_culling", |o| RenderOptions {
                light_culling: false,
                ..o
            })],
        ),
        (
            "suzanne",
            vec![
                ("hiz", |o| RenderOptions { hiz: false, ..o }),
                ("cull_backfaces", |o| RenderOptions {
                    cull_backfaces: false,
                    ..o
                }),
                ("cull_meshes", |o| RenderOptions {
                    cull_meshes: false,
                    ..o
                }),
            ],
        ),
        (
            "lights",
            vec![
                ("specialise", |o| RenderOptions {
                    specialise: false,
                    ..o
                }),
                ("skip_black_background", |o| RenderOptions {
                    skip_black_background: false,
                    ..o
                }),
            ],
        ),
    ];
    let steps: usize = plan.iter().map(|p| p.1.len() + 2).sum();
    let pb = bar(steps as u64, "skips", config.progress);
    for (name, flips) in &plan {
        let spec = SceneSpec::new(name, None);
        let scene = spec.load(config.width, config.height)?;
        let (ibl, _, _) = prepare(&scene, &IblSettings::default())?;
        let mut push = |knob: &str, value: &str, row: Row| {
            res.rows.push(Row {
                section: "skips".into(),
                scene: (*name).into(),
                knob: knob.into(),
                value: value.into(),
                ..row
            })
        };
        pb.set_message(format!("{name}: all on"));
        let on = measure_cpu(
            &scene,
            ibl.as_ref(),
            RenderOptions::ALL_SKIPS,
            config.runs,
            None,
        )?;
        pb.inc(1);
        push("all", "ALL_SKIPS", on.clone());
        pb.set_message(format!("{name}: all off"));
        let off = measure_cpu(
            &scene,
            ibl.as_ref(),
            RenderOptions::NO_SKIPS,
            config.runs,
            None,
        )?;
        pb.inc(1);
        push("all", "NO_SKIPS", off);
        for (knob, flip) in flips {
            pb.set_message(format!("{name}: {knob} off"));
            let r = measure_cpu(
                &scene,
                ibl.as_ref(),
                flip(RenderOptions::ALL_SKIPS),
                config.runs,
                None,
            )?;
            pb.inc(1);
            push(knob, "on", on.clone());
            push(knob, "off", r);
        }
    }
    pb.finish_and_clear();
    Ok(())
}

/// lavapipe: `runs` frames after one warm-up; the medians of render and readback, their
/// sum per frame as the frame time, and the error of the last frame.
#[cfg(feature = "gpu")]
fn measure_gpu(
    scene: &Scene,
    ibl: Option<&Ibl>,
    runs: usize,
    (err_scene, reference): (&Scene, &[Vec3]),
) -> Result<(Row, String)> {
    let (w, h) = (scene.image.width, scene.image.height);
    let renderer = crate::gpu::GpuRenderer::new(scene, ibl, w, h)?;
    renderer.render()?;
    let mut frames = Vec::new();
    for _ in 0..runs.max(1) {
        frames.push(renderer.render()?);
    }
    let mut total: Vec<f64> = frames.iter().map(|f| f.render_ms + f.readback_ms).collect();
    let mut render: Vec<f64> = frames.iter().map(|f| f.render_ms).collect();
    let mut readback: Vec<f64> = frames.iter().map(|f| f.readback_ms).collect();
    let (median, min, max) = median_min_max(&mut total);
    let mut row = Row {
        backend: "lavapipe".into(),
        width: w,
        height: h,
        threads: 0,
        triangles: scene.triangle_count() as u64,
        runs: frames.len(),
        median_ms: median,
        min_ms: min,
        max_ms: max,
        render_ms: Some(median_min_max(&mut render).0),
        readback_ms: Some(median_min_max(&mut readback).0),
        ..Row::default()
    };
    let last = frames.pop().expect("at least one frame");
    let (ew, eh) = (err_scene.image.width, err_scene.image.height);
    if (ew, eh) == (w, h) {
        set_error(&mut row, reference, &last.radiance, w, h)?;
    } else {
        // The error at the error size: the same scene drawn there once.
        let small = crate::gpu::GpuRenderer::new(err_scene, ibl, ew, eh)?.render()?;
        set_error(&mut row, reference, &small.radiance, ew, eh)?;
    }
    Ok((row, renderer.adapter().to_string()))
}

#[cfg(not(feature = "gpu"))]
fn measure_gpu(
    _: &Scene,
    _: Option<&Ibl>,
    _: usize,
    _: (&Scene, &[Vec3]),
) -> Result<(Row, String)> {
    Err(Error::invalid("not built with gpu"))
}

/// lavapipe on every bench scene at the bench size, and the headline (CPU and lavapipe on
/// one scene at a large size). Without the `gpu` feature, or without a Vulkan driver, the
/// CPU part of the headline still runs and `gpu_note` says why lavapipe did not.
pub fn run_gpu(config: &Config, out: &Path, res: &mut Results) -> Result<()> {
    let mut gpu_ok = config.gpu;
    res.gpu_note = if config.gpu {
        String::new()
    } else {
        "lavapipe: not run (disabled in this configuration)".into()
    };
    let n = if config.gpu { config.scenes.len() } else { 0 } + 2;
    let pb = bar(n as u64, "lavapipe", config.progress);
    if config.gpu {
        for spec in &config.scenes {
            let label = spec.label();
            pb.set_message(label.clone());
            let scene = spec.load(config.width, config.height)?;
            let (ew, eh) = config.error_dims();
            let err_scene = spec.load(ew, eh)?;
            let (reference, _) = reference(
                &err_scene,
                &label,
                config.ref_spp,
                config.ref_noise,
                out,
                false,
            )?;
            let (ibl, _, _) = prepare(&scene, &IblSettings::default())?;
            match measure_gpu(&scene, ibl.as_ref(), config.runs, (&err_scene, &reference)) {
                Ok((row, adapter)) => {
                    res.gpu_note = format!("lavapipe: adapter {adapter}");
                    res.rows.push(Row {
                        section: "lavapipe".into(),
                        scene: label,
                        knob: "default".into(),
                        value: "default".into(),
                        ..row
                    });
                }
                Err(e) => {
                    res.gpu_note = format!("lavapipe: {e}");
                    gpu_ok = false;
                    break;
                }
            }
            pb.inc(1);
        }
    }
    if let Some(hl) = &config.headline {
        let label = hl.scene.label();
        let scene = hl.scene.load(hl.width, hl.height)?;
        pb.set_message(format!("{label} {}x{}: reference", hl.width, hl.height));
        let (reference, info) = pb.suspend(|| {
            reference(
                &scene,
                &label,
                hl.ref_spp,
                hl.ref_noise,
                out,
                config.progress,
            )
        })?;
        res.refs.push(info);
        let (ibl, prep_ms, _) = prepare(&scene, &IblSettings::default())?;
        pb.set_message(format!("{label} {}x{}: cpu", hl.width, hl.height));
        let cpu = measure_cpu(
            &scene,
            ibl.as_ref(),
            RenderOptions::ALL_SKIPS,
            config.runs,
            Some((&scene, &reference)),
        )?;
        pb.inc(1);
        res.rows.push(Row {
            section: "headline".into(),
            scene: label.clone(),
            knob: "default".into(),
            value: "default".into(),
            prepare_ms: prep_ms,
            ..cpu
        });
        // The accuracy settings at the headline size (issue #16 states its MSAA cost and
        // its error targets at 1080p): 4× MSAA and the `high` preset, CPU only, against
        // the same reference.
        let has_ibl = crate::env::needs_preparing(&scene.environment);
        let msaa = RenderOptions {
            msaa: 4,
            ..RenderOptions::ALL_SKIPS
        };
        let high = preset(crate::scene::Quality::High, has_ibl);
        for (knob, value, settings) in [
            ("msaa", "4", (IblSettings::default(), msaa)),
            ("quality", "high", high),
        ] {
            pb.set_message(format!(
                "{label} {}x{}: cpu {knob} {value}",
                hl.width, hl.height
            ));
            let (ibl2, ms, _) = prepare(&scene, &settings.0)?;
            let err = Some((&scene, reference.as_slice()));
            let row = measure_cpu(&scene, ibl2.as_ref(), settings.1, config.runs, err)?;
            res.rows.push(Row {
                section: "headline".into(),
                scene: label.clone(),
                knob: knob.into(),
                value: value.into(),
                prepare_ms: ms,
                ..row
            });
        }
        if gpu_ok {
            pb.set_message(format!("{label} {}x{}: lavapipe", hl.width, hl.height));
            match measure_gpu(&scene, ibl.as_ref(), config.runs, (&scene, &reference)) {
                Ok((row, adapter)) => {
                    res.gpu_note = format!("lavapipe: adapter {adapter}");
                    res.rows.push(Row {
                        section: "headline".into(),
                        scene: label.clone(),
                        knob: "default".into(),
                        value: "default".into(),
                        ..row
                    });
                }
                Err(e) => res.gpu_note = format!("lavapipe: {e}"),
            }
            // A second software GPU, when its driver is unpacked (a note, not a table row).
            // The child renders the built-in with its own environment: only when that is
            // the headline's map (spheres' own is studio).
            let own = crate::scene::load(&hl.scene.scene).ok();
            if own.is_some_and(|o| o.environment.source == scene.environment.source) {
                pb.set_message(format!("{label} {}x{}: SwiftShader", hl.width, hl.height));
                let size = (hl.width, hl.height);
                let note = super::swiftshader::measure(&hl.scene.scene, size, config.runs);
                res.notes.extend(note);
            }
        } else if res.gpu_note.is_empty() {
            res.gpu_note = "lavapipe: not built with gpu".into();
        }
        pb.inc(1);
    }
    if !cfg!(feature = "gpu") {
        res.gpu_note = "lavapipe: not built with gpu".into();
    }
    pb.finish_and_clear();
    Ok(())
}

/// Every bench scene at `size` (1080p in the full run): the CPU's median frame, then
/// lavapipe's, whose error columns hold its agreement with the CPU's last frame (FLIP of
/// lavapipe against the CPU image, not against a reference: references at this size for
/// every scene would cost minutes each, and the error against them is what the bench size
/// and the headline measure). Without lavapipe only the CPU rows are written.
pub fn run_large(config: &Config, (w, h): (u32, u32), res: &mut Results) -> Result<()> {
    let pb = bar(
        config.scenes.len() as u64,
        "every scene large",
        config.progress,
    );
    let mut gpu_ok = config.gpu && cfg!(feature = "gpu");
    for spec in &config.scenes {
        let label = spec.label();
        pb.set_message(format!("{label} {w}x{h}"));
        let scene = spec.load(w, h)?;
        let (ibl, prep_ms, _) = prepare(&scene, &IblSettings::default())?;
        let opts = RenderOptions::ALL_SKIPS;
        let cpu = measure_cpu(&scene, ibl.as_ref(), opts, config.runs, None)?;
        let base = Row {
            section: "large".into(),
            scene: label.clone(),
            knob: "default".into(),
            value: "default".into(),
            ..Row::default()
        };
        res.rows.push(Row {
            prepare_ms: prep_ms,
            ..cpu.in_section(&base)
        });
        if gpu_ok {
            let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
            let image = render::render(&scene, w, h, light, opts).0.linear();
            match measure_gpu(&scene, ibl.as_ref(), config.runs, (&scene, &image)) {
                Ok((row, _)) => res.rows.push(row.in_section(&base)),
                Err(e) => {
                    res.notes.push(format!("lavapipe at {w}x{h}: {e}"));
                    gpu_ok = false;
                }
            }
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    Ok(())
}

impl Row {
    /// This measurement under `base`'s section, scene, knob and value.
    fn in_section(self, base: &Row) -> Row {
        Row {
            section: base.section.clone(),
            scene: base.scene.clone(),
            knob: base.knob.clone(),
            value: base.value.clone(),
            ..self
        }
    }
}
