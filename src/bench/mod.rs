//! `specula bench`: frame time against error, and the CPU rasterizer against lavapipe.
//!
//! Takes: [`BenchOptions`] (quick or full, output folder). Produces in that folder:
//! `results.csv` (one row per measurement), `results.md` (the same as Markdown tables),
//! `summary.json` (per scene: CPU and lavapipe time and error at default quality, machine
//! info) and PNG plots (`time_vs_error.png`, `time_vs_triangles.png`, `time_vs_pixels.png`).
//!
//! How it measures (see DESIGN.md, "Measuring"):
//! - *Error* against a path-traced reference with visibility off, i.e. the integral the
//!   rasterizer approximates; references are cached under `DIR/refs/` with their noise
//!   level ([`sweep::reference`]), which the report states next to every error with the
//!   reference's two-seed floor.
//! - *Error at its own size* ([`Config::error_size`]): the full run times frames at 960×540
//!   but measures their error at 480×270 (the same settings rendered once more there, CPU
//!   and lavapipe), because a reference converged enough to resolve the sweep's
//!   differences costs samples per pixel: at 960×540 the old noise target 0.04 left FLIP
//!   floors of 0.012–0.025, as large as the differences between knobs; a quarter of the
//!   pixels buys four times the samples (docs/performance.md, "References").
//! - *Time* is the median of several runs of [`crate::render::render`] (`Stats::total()`);
//!   preparing the image light is not frame time and is reported on its own.
//! - *One knob at a time* from the defaults ([`crate::env::ibl::IblSettings::default`],
//!   [`RenderOptions::ALL_SKIPS`]), all in one run so that ratios compare like with like on
//!   a noisy shared machine.
//!
//! [`run_config`] does the work for any [`Config`]; [`run`] picks the quick or full one.

pub mod plot;
pub mod report;
pub mod scaling;
pub mod sweep;
pub mod swiftshader;

use crate::env::ibl::DiffuseMode;
use crate::error::{Error, Result};
use crate::scene::{self, EnvSource, Scene};
use std::path::{Path, PathBuf};

#[cfg(doc)]
use crate::render::RenderOptions;

/// What the command line asks for.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Smaller images, fewer samples, values and runs.
    pub quick: bool,
    /// Output folder.
    pub out: PathBuf,
    /// The command line, for the summary.
    pub command_line: String,
    /// Only redraw the plots from `out/results.csv` (no measuring).
    pub replot: bool,
}

/// One bench scene: a built-in, optionally with another environment map.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneSpec {
    pub scene: String,
    /// Map name under `assets/env/` (without `.exr`); `None`: the scene's own environment.
    pub map: Option<String>,
}

impl SceneSpec {
    pub fn new(scene: &str, map: Option<&str>) -> Self {
        Self {
            scene: scene.into(),
            map: map.map(String::from),
        }
    }

    /// `spheres-studio`, `lights-none`.
    pub fn label(&self) -> String {
        format!("{}-{}", self.scene, self.map.as_deref().unwrap_or("none"))
    }

    /// Load the scene at `width × height` with its map.
    pub fn load(&self, width: u32, height: u32) -> Result<Scene> {
        let mut s = scene::load(&self.scene)?;
        s.image.width = width;
        s.image.height = height;
        scene::validate_size(width, height).map_err(Error::invalid)?;
        // The references are path traced with visibility off (the integral the rasterizer
        // approximates without shadows), so every renderer here draws no shadow maps: the
        // CPU and lavapipe alike. Shadows are measured in docs/shadows.md, against
        // references with visibility on.
        s.shadows = false;
        if let Some(m) = &self.map {
            s.environment.source =
                EnvSource::Map(crate::assets::root().join(format!("env/{m}.exr")));
        }
        Ok(s)
    }
}

/// The values each knob is swept over (one knob at a time, the others at their default).
#[derive(Clone, Debug)]
pub struct Knobs {
    pub face_size: Vec<u32>,
    pub prefilter_samples: Vec<u32>,
    pub diffuse: Vec<DiffuseMode>,
    pub multiscatter: Vec<bool>,
    /// The split sum's lookup direction (`--ibl-direction`).
    pub ibl_direction: Vec<crate::scene::IblDirection>,
    /// The map's brightest regions shaded as cap lights (`--ibl-lights N`).
    pub ibl_lights: Vec<u32>,
    pub ssaa: Vec<u32>,
    /// Multisampling (`--msaa N`).
    pub msaa: Vec<u32>,
    pub ibl_mc_samples: Vec<u32>,
    /// Filtered importance sampling (`--ibl fis:N`).
    pub ibl_fis_samples: Vec<u32>,
    /// Quality presets (`--quality`; `shade::ibl_fis::Preset`).
    pub quality: Vec<crate::scene::Quality>,
}

/// The resolutions, triangle counts and thread counts of the scaling runs.
#[derive(Clone, Debug)]
pub struct ScalingConfig {
    /// Target triangle counts of the sphere grid, rendered at `triangles_size`.
    pub triangles: Vec<u64>,
    pub triangles_size: (u32, u32),
    /// Resolutions of `spheres`.
    pub resolutions: Vec<(u32, u32)>,
    /// Thread counts (on `spheres` at `threads_size`).
    pub threads: Vec<usize>,
    pub threads_size: (u32, u32),
}

/// The headline: one scene at a large size, CPU against lavapipe.
#[derive(Clone, Debug)]
pub struct Headline {
    pub scene: SceneSpec,
    pub width: u32,
    pub height: u32,
    pub ref_spp: u32,
    /// The headline reference's noise target (as [`Config::ref_noise`]; its own, because a
    /// 1080p reference costs four times the pixels of the bench size).
    pub ref_noise: Option<f64>,
}

/// Everything a bench run does.
#[derive(Clone, Debug)]
pub struct Config {
    pub quick: bool,
    /// Size of the timed sweeps, the skips and the lavapipe comparison.
    pub width: u32,
    pub height: u32,
    /// Size the sweep's and the lavapipe comparison's errors are measured at (each setting
    /// rendered once more at this size against a reference of this size); `None`: the
    /// timed frame itself, at `width × height`.
    pub error_size: Option<(u32, u32)>,
    /// Samples per pixel of the references: the cap when `ref_noise` is set.
    pub ref_spp: u32,
    /// References render progressively to this mean relative standard error (of the mean
    /// of two seeds, each rendered to √2 × this; the FLIP between the two seeds is the
    /// floor); `None`: `ref_spp` samples, one seed.
    pub ref_noise: Option<f64>,
    /// Timed runs per measurement (the median is reported).
    pub runs: usize,
    pub scenes: Vec<SceneSpec>,
    pub knobs: Knobs,
    /// Skip on/off timings (many_lights, suzanne, lights).
    pub skips: bool,
    /// Compare with lavapipe (only when built with the `gpu` feature).
    pub gpu: bool,
    pub headline: Option<Headline>,
    /// Every bench scene also timed at this size on the CPU and on lavapipe (issue #15's
    /// "every bench scene at 1080p ≥ 5× lavapipe"): frame times and the two renderers'
    /// agreement; the error against references stays at the bench size.
    pub large: Option<(u32, u32)>,
    pub scaling: Option<ScalingConfig>,
    pub plots: bool,
    pub progress: bool,
}

impl Config {
    /// The size errors are measured at ([`Config::error_size`], else the bench size).
    pub fn error_dims(&self) -> (u32, u32) {
        self.error_size.unwrap_or((self.width, self.height))
    }

    /// The bench scenes: three under two maps each, the textured built-in under its own
    /// map, plus punctual-only `lights`.
    pub fn default_scenes() -> Vec<SceneSpec> {
        let mut v = Vec::new();
        for s in ["spheres", "suzanne", "bunny"] {
            for m in ["studio", "esplanade"] {
                v.push(SceneSpec::new(s, Some(m)));
            }
        }
        v.push(SceneSpec::new("textured", Some("studio")));
        v.push(SceneSpec::new("lights", None));
        v
    }

    /// `specula bench --quick`.
    pub fn quick() -> Self {
        Self {
            quick: true,
            width: 480,
            height: 270,
            error_size: Some((240, 135)),
            ref_spp: 1024,
            ref_noise: Some(0.02),
            runs: 3,
            scenes: Self::default_scenes(),
            knobs: Knobs {
                face_size: vec![64, 128],
                prefilter_samples: vec![256],
                diffuse: vec![DiffuseMode::Sh9, DiffuseMode::Cubemap],
                multiscatter: vec![false, true],
                ibl_direction: crate::scene::IblDirection::ALL.to_vec(),
                ibl_lights: vec![2],
                ssaa: vec![1, 2],
                msaa: vec![4],
                ibl_mc_samples: vec![16, 64],
                ibl_fis_samples: vec![4],
                quality: vec![crate::scene::Quality::High],
            },
            skips: true,
            gpu: true,
            headline: Some(Headline {
                scene: SceneSpec::new("spheres", Some("studio")),
                width: 1920,
                height: 1080,
                ref_spp: 64,
                ref_noise: Some(0.08),
            }),
            large: None,
            scaling: Some(ScalingConfig {
                triangles: vec![10_000, 100_000, 1_000_000],
                triangles_size: (1920, 1080),
                resolutions: vec![(1280, 720), (1920, 1080)],
                threads: vec![1, 2],
                threads_size: (1920, 1080),
            }),
            plots: true,
            progress: true,
        }
    }

    /// `specula bench`.
    pub fn full() -> Self {
        Self {
            quick: false,
            width: 960,
            height: 540,
            error_size: Some((480, 270)),
            ref_spp: 4096,
            ref_noise: Some(0.01),
            runs: 7,
            scenes: Self::default_scenes(),
            knobs: Knobs {
                face_size: vec![32, 64, 128, 256],
                prefilter_samples: vec![64, 256, 1024],
                diffuse: vec![DiffuseMode::Sh9, DiffuseMode::Cubemap],
                multiscatter: vec![false, true],
                ibl_direction: crate::scene::IblDirection::ALL.to_vec(),
                ibl_lights: vec![2, 8],
                ssaa: vec![1, 2, 3],
                msaa: vec![4, 8],
                ibl_mc_samples: vec![16, 64, 256],
                ibl_fis_samples: vec![2, 8, 32],
                quality: crate::scene::Quality::ALL.to_vec(),
            },
            skips: true,
            gpu: true,
            headline: Some(Headline {
                scene: SceneSpec::new("spheres", Some("studio")),
                width: 1920,
                height: 1080,
                ref_spp: 256,
                // Two seeds of 64 samples (the least a progressive render takes) reach it:
                // 0.0285 per seed at 1080p in the 2026-12-18 run.
                ref_noise: Some(0.03),
            }),
            large: Some((1920, 1080)),
            scaling: Some(ScalingConfig {
                triangles: vec![10_000, 100_000, 1_000_000],
                triangles_size: (1920, 1080),
                resolutions: vec![(1280, 720), (1920, 1080), (3840, 2160)],
                threads: vec![1, 2],
                threads_size: (1920, 1080),
            }),
            plots: true,
            progress: true,
        }
    }
}

/// One measurement: a row of `results.csv`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Row {
    /// `sweep`, `skips`, `lavapipe`, `headline`, `large`, `triangles`, `resolution`,
    /// `threads`.
    pub section: String,
    pub scene: String,
    pub knob: String,
    pub value: String,
    /// `cpu` or `lavapipe`.
    pub backend: String,
    pub width: u32,
    pub height: u32,
    pub threads: usize,
    pub triangles: u64,
    pub runs: usize,
    /// Median frame time (CPU: `Stats::total()`; lavapipe: render + readback).
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    /// lavapipe only: median submit + wait, and median copy + map.
    pub render_ms: Option<f64>,
    pub readback_ms: Option<f64>,
    /// Image-light preparation (not frame time; from the disk cache when it says so).
    pub prepare_ms: Option<f64>,
    pub flip_mean: Option<f64>,
    pub relmse: Option<f64>,
    pub psnr: Option<f64>,
}

/// A reference used by the run and how converged it is.
#[derive(Clone, Debug, PartialEq)]
pub struct RefInfo {
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub mean_rel_std_error: f64,
    /// The noise target it was rendered to, if any.
    pub noise_target: Option<f64>,
    /// FLIP mean between this reference and an independent one (another seed, same
    /// settings): the floor no renderer's error against it can go below.
    pub floor_flip: Option<f64>,
    pub path: PathBuf,
    /// Render time in seconds, or `None` when read from the cache.
    pub seconds: Option<f64>,
}

/// Everything a run measured.
#[derive(Clone, Debug, Default)]
pub struct Results {
    pub rows: Vec<Row>,
    pub refs: Vec<RefInfo>,
    /// (timed size, error size) when the errors of rows at the timed size were measured
    /// at another size ([`Config::error_size`]).
    pub error_size: Option<((u32, u32), (u32, u32))>,
    /// "lavapipe: …" status line (adapter, or why it did not run).
    pub gpu_note: String,
    pub notes: Vec<String>,
}

impl Results {
    /// The reference the errors of `scene`'s rows at `width`×`height` were measured
    /// against, if any: the one of that size, or of the error size when the rows of that
    /// size were timed there but measured at the error size ([`Results::error_size`]).
    pub fn reference_of(&self, scene: &str, width: u32, height: u32) -> Option<&RefInfo> {
        let size = match self.error_size {
            Some((timed, error)) if timed == (width, height) => error,
            _ => (width, height),
        };
        self.refs
            .iter()
            .find(|r| r.scene == scene && (r.width, r.height) == size)
    }
}

/// Median, min and max of `v`: the one median of the bench and the CLI (`render
/// --repeat`, `--backend wgpu`). Sorts `v` in place. The median of an even count is the
/// upper of the two middle values (a measured value, not a mean of two).
///
/// Contract: `v` is not empty (panics otherwise) and holds no NaN (times are never NaN; a
/// NaN would sort to an end and come back as min or max).
pub fn median_min_max(v: &mut [f64]) -> (f64, f64, f64) {
    debug_assert!(
        !v.iter().any(|x| x.is_nan()),
        "median_min_max: NaN in {v:?}"
    );
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

/// `specula bench`: run the quick or full configuration and write the report into
/// `opts.out`.
pub fn run(opts: &BenchOptions) -> Result<Results> {
    let config = if opts.quick {
        Config::quick()
    } else {
        Config::full()
    };
    if opts.replot {
        let path = opts.out.join("results.csv");
        let text = std::fs::read_to_string(&path).map_err(|e| Error::file(&path, e))?;
        let res = Results {
            rows: report::parse_csv(&text)?,
            ..Results::default()
        };
        plot::write_plots(&config, &opts.out, &res)?;
        println!("bench: plots redrawn from {}", path.display());
        return Ok(res);
    }
    let res = run_config(&config, &opts.out, &opts.command_line)?;
    println!(
        "bench: {} measurements -> {}",
        res.rows.len(),
        opts.out.join("results.md").display()
    );
    Ok(res)
}

/// Run `config`, writing references under `out/refs/` and the report files into `out`.
pub fn run_config(config: &Config, out: &Path, command_line: &str) -> Result<Results> {
    std::fs::create_dir_all(out.join("refs"))
        .map_err(|e| Error::file(out, format!("cannot create the output folder: {e}")))?;
    let mut res = Results {
        error_size: config
            .error_size
            .filter(|&e| e != (config.width, config.height))
            .map(|e| ((config.width, config.height), e)),
        ..Results::default()
    };
    sweep::run_sweeps(config, out, &mut res)?;
    if config.skips {
        sweep::run_skips(config, &mut res)?;
    }
    sweep::run_gpu(config, out, &mut res)?;
    if let Some(size) = config.large {
        sweep::run_large(config, size, &mut res)?;
    }
    if let Some(s) = &config.scaling {
        scaling::run_scaling(config, s, &mut res)?;
    }
    if config.plots
        && let Err(e) = plot::write_plots(config, out, &res)
    {
        eprintln!("specula: warning: plots not written: {e}");
        res.notes.push(format!("plots not written: {e}"));
    }
    report::write_all(config, out, command_line, &res)?;
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::median_min_max;

    #[test]
    fn median_of_odd_and_even_unsorted_lengths() {
        assert_eq!(median_min_max(&mut [7.0]), (7.0, 7.0, 7.0));
        let mut odd = [3.0, 1.0, 2.0];
        assert_eq!(median_min_max(&mut odd), (2.0, 1.0, 3.0));
        assert_eq!(odd, [1.0, 2.0, 3.0], "sorted in place");
        // Even: the upper middle value.
        assert_eq!(median_min_max(&mut [4.0, 1.0, 3.0, 2.0]), (3.0, 1.0, 4.0));
        assert_eq!(median_min_max(&mut [0.5, 0.25]), (0.5, 0.25, 0.5));
        assert_eq!(
            median_min_max(&mut [5.0, 9.0, 1.0, 5.0, 2.0]),
            (5.0, 1.0, 9.0)
        );
    }

    #[test]
    #[should_panic]
    fn median_of_nothing_panics() {
        median_min_max(&mut []);
    }
}
