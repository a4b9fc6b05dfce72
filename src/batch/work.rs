//! The render loop of a batch: each scene loaded and its image light prepared once, then its
//! frames rendered back to back on all cores.
//!
//! Takes: the frames a shard still has to render (in batch order), the output folder, the
//! shard's journal and a thread pool. Produces: one file per frame, written atomically
//! (temporary file + rename), its journal line appended after the rename, and the time
//! spent loading, preparing, rendering and writing.
//!
//! Frames are grouped by what loading and preparing depend on — the scene, the environment
//! override and the image-light settings — in order of first appearance, so a turntable's
//! 120 frames cost one load and one prepare. Within a frame the renderer already uses every
//! thread of the pool (tiles in parallel), so frames run one after another rather than side
//! by side: that keeps one frame's buffers in memory and makes the progress bar's rate the
//! frame rate. A frame's pixels go through exactly the CLI's `render` steps
//! ([`crate::render::render_encoded`], [`crate::resolve::resolve`], the same encoders), so a batch
//! frame is byte for byte the file `specula render` writes for that scene, camera and size.

use super::camera;
use super::digest::sha256_hex;
use super::jobs::{Around, CameraSpec, EnvSpec, Frame, ibl_settings};
use super::manifest::{Entry, Journal, JournalLine, Resolved};
use crate::env::cache::CacheStatus;
use crate::error::{Error, Result};
use crate::render::{self, RenderOptions};
use crate::scene::{self, EnvSource, Environment};
use crate::shade::ImageLight;
use indicatif::ProgressBar;
use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

/// Time and counts of a shard's rendering.
#[derive(Clone, Debug, Default)]
pub struct Totals {
    pub rendered: usize,
    pub scenes: usize,
    pub load: Duration,
    pub prepare: Duration,
    /// Image lights prepared, and scenes that reused the previous scene's.
    pub prepares: usize,
    pub prepares_reused: usize,
    pub cache_hits: usize,
    pub cache_misses: usize,
    /// Render + resolve (the frame's pixels).
    pub render: Duration,
    /// Encode + hash + write + journal.
    pub write: Duration,
}

/// What loading and preparing a frame's scene depend on.
fn group_key(f: &Frame) -> String {
    let q = &f.spec.settings.quality;
    format!(
        "{}\n{}\n{} {} {} {} {}",
        f.scene_ref,
        serde_json::to_string(&f.spec.settings.environment).expect("serialises"),
        q.ibl_face,
        q.ibl_samples,
        q.ibl_mips,
        q.ibl_diffuse,
        q.ibl_multiscatter
    )
}

/// The scene's environment with the job's override applied.
fn apply_environment(env: &mut Environment, o: &EnvSpec, map: Option<&Path>) {
    if let Some(c) = o.color {
        env.source = EnvSource::Color(glam::Vec3::from_array(c));
    }
    if let Some(p) = map {
        env.source = EnvSource::Map(p.to_path_buf());
    }
    if let Some(v) = o.intensity {
        env.intensity = v;
    }
    if let Some(v) = o.rotation_y {
        env.rotation_y = v;
    }
    if let Some(v) = o.background {
        env.background = v;
    }
    if let Some(v) = o.lighting {
        env.lighting = v;
    }
}

/// Render `todo` (frames not yet done, in batch order) into `out`.
pub fn render_frames(
    jobs_path: &Path,
    todo: &[&Frame],
    out: &Path,
    journal: &mut Journal,
    shard: &str,
    pool: &rayon::ThreadPool,
    bar: &ProgressBar,
) -> Result<Totals> {
    let mut order: Vec<String> = Vec::new();
    let mut groups: HashMap<String, Vec<&Frame>> = HashMap::new();
    for f in todo {
        let k = group_key(f);
        if !groups.contains_key(&k) {
            order.push(k.clone());
        }
        groups.entry(k).or_default().push(f);
    }
    let mut totals = Totals::default();
    // The last image light: the next scene reuses it when its environment and settings are
    // the same (a list of models under one map prepares it once).
    let mut light: Option<(
        Environment,
        crate::env::IblSettings,
        Option<crate::env::Ibl>,
    )> = None;
    // Each distinct warning once per run, not once per scene.
    let mut warned = std::collections::HashSet::new();
    let mut warn = |w: &str| {
        if warned.insert(w.to_string()) {
            bar.suspend(|| eprintln!("specula: warning: {w}"));
        }
    };
    for key in &order {
        let frames = &groups[key];
        let first = frames[0];
        bar.set_message(format!("loading {}", first.spec.scene));
        let t = Instant::now();
        let mut scene = scene::load(&first.scene_ref)?;
        if let Some(o) = &first.spec.settings.environment {
            apply_environment(&mut scene.environment, o, first.env_map.as_deref());
        }
        totals.load += t.elapsed();
        totals.scenes += 1;
        for w in &scene.warnings {
            warn(w);
        }
        let mut settings = ibl_settings(&first.spec.settings.quality);
        // The DFG table is built for the scene's geometry term (`render` asserts they match).
        settings.geometry = scene.geometry;
        settings.direction = scene.ibl_direction;
        let reuse = matches!(&light, Some((e, s, _)) if *e == scene.environment && *s == settings);
        if reuse {
            totals.prepares_reused += 1;
        } else {
            bar.set_message(format!("preparing {}", first.spec.scene));
            drop(light.take()); // free the previous image light before building the next
            let t = Instant::now();
            let prepared = crate::env::prepare_scene_light(&scene.environment, &settings)?;
            totals.prepare += t.elapsed();
            totals.prepares += 1;
            if let Some((_, report)) = &prepared {
                for w in &report.warnings {
                    warn(w);
                }
                match report.cache {
                    CacheStatus::Hit => totals.cache_hits += 1,
                    CacheStatus::Miss => totals.cache_misses += 1,
                    CacheStatus::NotUsed => {}
                }
            }
            light = Some((
                scene.environment.clone(),
                settings,
                prepared.map(|(i, _)| i),
            ));
        }
        let ibl = light.as_ref().and_then(|(_, _, i)| i.as_ref());
        let base = scene.camera.clone();
        let mut model_camera = None;
        for f in frames {
            bar.set_message(f.spec.file.clone());
            let t = Instant::now();
            let cam = match &f.spec.camera {
                CameraSpec::Scene => base.clone(),
                CameraSpec::Orbit { around, degrees } => {
                    let around_cam = match around {
                        Around::Camera => &base,
                        Around::Model => model_camera
                            .get_or_insert_with(|| scene::default_camera_for(&scene.meshes)),
                    };
                    camera::orbit(around_cam, *degrees)
                }
                CameraSpec::Path {
                    eye,
                    target,
                    up,
                    fov,
                } => camera::PathPoint {
                    eye: glam::Vec3::from_array(*eye),
                    target: glam::Vec3::from_array(*target),
                    up: glam::Vec3::from_array(*up),
                    fov: *fov,
                }
                .camera(&base),
            };
            let frame_err = |msg: String| {
                Error::file(
                    jobs_path,
                    format!("job '{}' frame {}: {msg}", f.spec.job, f.spec.frame),
                )
            };
            cam.validate().map_err(frame_err)?;
            let s = &f.spec.settings;
            let (w, h) = (
                s.width.unwrap_or(scene.image.width),
                s.height.unwrap_or(scene.image.height),
            );
            scene::validate_size(w, h).map_err(frame_err)?;
            let exposure = s.exposure.unwrap_or(scene.image.exposure);
            let tonemap = f.tonemap().unwrap_or(scene.image.tonemap);
            scene.camera = cam.clone();
            let opts = RenderOptions {
                ssaa: s.quality.ssaa,
                msaa: s.quality.msaa,
                ibl_mc_samples: s.quality.ibl_mc,
                ..RenderOptions::ALL_SKIPS
            };
            let path = out.join(&f.spec.file);
            let light = ibl.map(|i| i as &dyn ImageLight);
            render::check_blend(&scene, opts.msaa).map_err(frame_err)?;
            // A PNG's 8-bit encode runs in the tile pass, each tile while it is in cache (as
            // `specula render` does; the resolve then copies tile rows).
            let encode = (s.format != "exr").then_some(render::Encode { exposure, tonemap });
            let (frame, st) =
                pool.install(|| render::render_encoded(&scene, w, h, light, opts, encode));
            // The scene's `[render] background` (env unless the file says otherwise); where
            // only alpha-blended surfaces cover a pixel, `matte` applies their coverage.
            let bg = scene.background;
            let cov = &st.blend_coverage;
            let pixels = if s.format == "exr" {
                let alpha = (bg == crate::output::Background::Transparent)
                    .then(|| crate::matte::alpha(&frame, cov));
                let mut lin = crate::resolve::linear_background(&frame, bg);
                crate::matte::apply_linear(&mut lin, &frame, cov, bg);
                Pixels::Linear(lin, alpha)
            } else {
                let (mut px, ch) = pool
                    .install(|| crate::resolve::resolve_background(&frame, exposure, tonemap, bg));
                crate::matte::apply(&mut px, ch, &frame, cov, bg, exposure, tonemap);
                Pixels::Srgb8(px, ch)
            };
            drop(frame);
            let t_write = Instant::now();
            totals.render += t_write - t;
            let bytes = match &pixels {
                Pixels::Linear(lin, None) => crate::output::encode_exr(&path, w, h, lin)?,
                Pixels::Linear(lin, Some(a)) => {
                    crate::output::encode_exr_rgba(&path, w, h, lin, a)?
                }
                Pixels::Srgb8(px, ch) => pool.install(|| {
                    crate::output::encode_png_px(&path, w, h, *ch, px, Default::default())
                })?,
            };
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
            }
            crate::output::write_atomic(&path, &bytes)?;
            let entry = Entry {
                spec: f.spec.clone(),
                resolved: Resolved {
                    width: w,
                    height: h,
                    exposure,
                    tonemap: tonemap_name(tonemap).into(),
                    eye: cam.eye.to_array(),
                    target: cam.target.to_array(),
                    up: cam.up.to_array(),
                    fov_y: cam.fov_y,
                    near: cam.near,
                },
                spec_sha256: f.spec_sha256.clone(),
                sha256: sha256_hex(&bytes),
                bytes: bytes.len() as u64,
            };
            journal.append(&JournalLine {
                entry,
                shard: shard.to_string(),
                seconds: t.elapsed().as_secs_f64(),
            })?;
            totals.write += t_write.elapsed();
            totals.rendered += 1;
            bar.inc(1);
        }
    }
    Ok(totals)
}

enum Pixels {
    /// Linear RGB, and the alpha of a transparent background.
    Linear(Vec<glam::Vec3>, Option<Vec<f32>>),
    /// 8-bit pixels of 3 or 4 channels.
    Srgb8(Vec<u8>, usize),
}

fn tonemap_name(t: scene::Tonemap) -> &'static str {
    match t {
        scene::Tonemap::None => "none",
        scene::Tonemap::Aces => "aces",
        scene::Tonemap::Reinhard => "reinhard",
    }
}

/// Remove temporary files a killed run left beside `files` (frames this shard owns; other
/// shards' temporaries are not touched, they may be writing).
pub fn remove_stale_temporaries(out: &Path, files: &[&str]) {
    let mut by_dir: HashMap<&str, Vec<&str>> = HashMap::new();
    for f in files {
        if let Some((dir, name)) = f.rsplit_once('/') {
            by_dir.entry(dir).or_default().push(name);
        }
    }
    for (dir, names) in by_dir {
        let names: std::collections::HashSet<&str> = names.into_iter().collect();
        let Ok(rd) = std::fs::read_dir(out.join(dir)) else {
            continue;
        };
        for e in rd.flatten() {
            let n = e.file_name();
            let Some(n) = n.to_str() else { continue };
            if let Some(rest) = n.strip_prefix('.')
                && let Some((frame, _)) = rest.split_once(".tmp")
                && names.contains(frame)
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}
