//! The `specula` command line: `main` parses, `run` does the job, errors become one line on
//! stderr and exit code 2.

use clap::{Parser, Subcommand, ValueEnum};
use specula::internals::bench::median_min_max;
use specula::internals::env::PrepareReport;
use specula::internals::env::ibl::{DiffuseMode, Ibl, IblSettings};
use specula::internals::error::{Error, Result};
use specula::internals::render::{RenderOptions, Stats};
use specula::internals::scene::Quality;
use specula::internals::scene::{self, Geometry, IblDirection, Scene};
use specula::internals::shade::ibl_fis::{IblMode, Preset};
use specula::internals::shade::{DebugView, ImageLight};
use specula::internals::{output, render, resolve};
use std::fmt;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The system allocator with huge pages advised on large blocks (frame buffers, shadow
/// maps): fewer page faults per run (src/hugepages.rs).
#[global_allocator]
static ALLOC: specula::internals::hugepages::HugePages = specula::internals::hugepages::HugePages;

#[derive(Parser)]
#[command(name = "specula", version, about = "A GPU-free physically based renderer", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene (a TOML file or a built-in name) to PNG or EXR.
    Render(RenderArgs),
    /// Render the path-traced one-bounce reference of a scene (linear EXR + noise JSON).
    Reference(ReferenceArgs),
    /// Compare an image against a reference: RMSE, PSNR, relMSE, FLIP; heat map.
    Compare(CompareArgs),
    /// List the built-in scenes.
    Scenes,
    /// Open a live window on a scene: orbit, zoom, pan, switch maps and debug views
    /// (needs the `window` feature and an X display).
    View(ViewArgs),
    /// Benchmark: frame time against error per quality knob, skips, scaling, and the CPU
    /// against lavapipe (with `--features gpu`); CSV, Markdown, JSON and PNG plots.
    Bench(BenchArgs),
    /// Render many frames from a job file (turntables, camera paths, scene lists), sharded
    /// across a job array; manifest with content hashes, resume, previews (docs/batch.md).
    Batch(BatchArgs),
}

#[derive(clap::Args)]
struct BatchArgs {
    /// Job file (TOML): [[job]] tables with a scene or scene list, an optional orbit or
    /// camera path and size, format, quality and environment overrides.
    jobs: PathBuf,
    /// Output folder: DIR/<job>/<frame:05>.png|.exr, DIR/manifest.json, previews.
    #[arg(long)]
    out: PathBuf,
    /// Render only shard I of N (frames i with i mod N = I): `I/N`, `auto` (Slurm array
    /// variables) or `auto/N` (index from JOB_COMPLETION_INDEX or Slurm, count N).
    #[arg(long)]
    shard: Option<String>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar, no report.
    #[arg(short, long)]
    quiet: bool,
    /// Print this shard's frames (job, frame, file, done/todo) and render nothing.
    #[arg(long)]
    list: bool,
    /// Do not write the contact sheet and animated previews.
    #[arg(long)]
    no_previews: bool,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Smaller images, fewer samples, values and runs (a few minutes).
    #[arg(long)]
    quick: bool,
    /// Output folder (references are cached under DIR/refs/).
    #[arg(long, default_value = "bench-results")]
    out: PathBuf,
    /// Only redraw the PNG plots from DIR/results.csv.
    #[arg(long)]
    replot: bool,
}

/// The scene and how it is run, shared by `render`, `reference` and `view`.
#[derive(clap::Args)]
struct SceneArgs {
    /// Scene file (.toml) or built-in scene name (see `specula scenes`).
    scene: String,
    /// Image width in pixels (overrides the scene's).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides the scene's).
    #[arg(long)]
    height: Option<u32>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Specular geometry term (overrides the scene's `[render] geometry`; default
    /// schlick-ggx, the seed's; smith and smith-correlated are the exact Smith-GGX of pbrt
    /// and Mitsuba, and of glTF and Filament).
    #[arg(long, value_enum)]
    geometry: Option<Geometry>,
    /// Where the split sum reads the prefiltered image light: `reflect` (the mirror
    /// direction), `dominant` (pulled towards the normal as roughness grows) or `centroid`
    /// (pulled further at grazing view, to the lobe's mean direction). Overrides the scene's
    /// `[render] ibl_direction`; rasterizer and wgpu only (docs/performance.md).
    #[arg(long, value_enum)]
    ibl_direction: Option<IblDirection>,
    /// Shadow maps for the lights that cast shadows (overrides the scene's `[render]
    /// shadows`, which defaults to on).
    #[arg(long, value_enum)]
    shadows: Option<OnOff>,
    /// Image-light occlusion: the environment's brightest region shadow-mapped (overrides
    /// the scene's `[render] occlusion`, which defaults to off; needs shadows on).
    #[arg(long, value_enum)]
    occlusion: Option<OnOff>,
    /// Frame the whole model: keep the camera's view direction (the file's camera or the
    /// default one), aim at the model's bounding box and move back until it fits the field
    /// of view and the image's aspect. Prints which camera was used.
    #[arg(long)]
    fit: bool,
}

/// `on` or `off`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum OnOff {
    On,
    Off,
}

impl OnOff {
    fn is_on(self) -> bool {
        self == OnOff::On
    }
    fn name(self) -> &'static str {
        if self.is_on() { "on" } else { "off" }
    }
}

/// `render --png-compression`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PngLevel {
    /// fdeflate with the Paeth filter (~9 ms for a 1080p frame).
    Fast,
    /// zlib's highest level, adaptive filter: ~25% smaller files, ~90x slower.
    Best,
}

impl PngLevel {
    fn compression(self) -> output::PngCompression {
        match self {
            PngLevel::Fast => output::PngCompression::Fast,
            PngLevel::Best => output::PngCompression::Best,
        }
    }
}

/// `render --backend`.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    Cpu,
    Wgpu,
}

/// The window is the image: `view` says so in the help of `--width` and `--height`.
#[derive(clap::Args)]
#[command(
    mut_arg("width", |a| a.help("Window width (default: the scene's image width)")),
    mut_arg("height", |a| a.help("Window height (default: the scene's image height)"))
)]
struct ViewArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Render N frames (the last at full quality), then exit.
    #[arg(long)]
    frames: Option<u32>,
    /// PNG for the last frame of a --frames run (and for the P key).
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// Multisampling: 1, 4 or 8 samples per pixel (overrides the scene's `[image] msaa`).
    #[arg(long, value_parser = parse_msaa)]
    msaa: Option<u32>,
}

/// `--msaa`: 1, 4 or 8.
fn parse_msaa(s: &str) -> std::result::Result<u32, String> {
    let n = s
        .parse::<u32>()
        .map_err(|_| format!("msaa = {s} must be 1, 4 or 8"))?;
    specula::internals::raster::msaa::check(n)
}

#[derive(clap::Args)]
struct ReferenceArgs {
    /// Output image: .exr (linear radiance) or .png (tone mapped and sRGB encoded, as
    /// `render` writes it, for looking at); the noise estimate goes next to it as
    /// .noise.json.
    #[arg(short, long, default_value = "reference.exr")]
    output: PathBuf,
    /// Samples per pixel; with --noise, the most samples per pixel (default then 65536).
    #[arg(long)]
    spp: Option<u32>,
    /// Render progressively (passes of 16 samples per pixel) until the mean relative
    /// standard error of luminance is at most this, e.g. 0.005.
    #[arg(long)]
    noise: Option<f64>,
    /// Exposure in EV for a .png output (overrides the scene's).
    #[arg(long)]
    exposure: Option<f32>,
    /// Shadow rays for light and environment (`on`: the true one-bounce image) or none
    /// (`off`: exactly the integral the rasterizer approximates).
    #[arg(long, value_enum, default_value_t = OnOff::On)]
    visibility: OnOff,
    /// Sample each pixel at its centre only (the rasterizer's sample point) instead of
    /// integrating its area: isolates shading error from edge aliasing.
    #[arg(long)]
    pixel_centres: bool,
    /// Random seed (the image is the same for a seed whatever the thread count).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    scene: SceneArgs,
    /// No progress bar.
    #[arg(short, long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct CompareArgs {
    /// Reference image (.exr linear, or .png sRGB).
    reference: PathBuf,
    /// Image to test, same size.
    test: PathBuf,
    /// Write the FLIP error map as a PNG heat map.
    #[arg(long)]
    heatmap: Option<PathBuf>,
    /// Print the figures as JSON.
    #[arg(long)]
    json: bool,
}

/// Image-lighting quality knobs (defaults: `IblSettings::default()`).
#[derive(clap::Args, Clone)]
struct IblArgs {
    /// Radiance cubemap face size (power of two).
    #[arg(long)]
    ibl_face: Option<u32>,
    /// GGX samples per prefiltered texel.
    #[arg(long)]
    ibl_samples: Option<u32>,
    /// Roughness levels of the prefiltered chain.
    #[arg(long)]
    ibl_mips: Option<u32>,
    /// Diffuse irradiance representation.
    #[arg(long, value_enum)]
    ibl_diffuse: Option<DiffuseMode>,
    /// Multiple-scattering energy compensation.
    #[arg(long, value_enum)]
    ibl_multiscatter: Option<OnOff>,
    /// The map's N brightest regions shaded as area lights with the exact BRDF instead of
    /// through the prefiltered cube (0 = off; docs/accuracy-grazing.md)
    #[arg(long)]
    ibl_lights: Option<u32>,
}

impl IblArgs {
    /// The preset's knobs, then the flags given.
    fn settings_with(&self, preset: &Preset) -> IblSettings {
        let mut s = IblSettings::default();
        if let Some(v) = preset.face_size {
            s.face_size = v;
        }
        if let Some(v) = preset.prefilter_samples {
            s.prefilter_samples = v;
        }
        if let Some(v) = self.ibl_face {
            s.face_size = v;
        }
        if let Some(v) = self.ibl_samples {
            s.prefilter_samples = v;
        }
        if let Some(v) = self.ibl_mips {
            s.specular_mips = v;
        }
        if let Some(v) = &self.ibl_diffuse {
            s.diffuse = v.clone();
        }
        if let Some(v) = self.ibl_multiscatter {
            s.multiscatter = v.is_on();
        }
        if let Some(v) = self.ibl_lights {
            s.bright_lights = v;
        }
        s
    }
}

#[derive(clap::Args)]
struct RenderArgs {
    /// Output image; .png (8-bit sRGB, tone mapped) or .exr (linear radiance, f32).
    #[arg(short, long, default_value = "out.png")]
    output: PathBuf,
    // After `output`: `--help` lists the options in the order they always had.
    #[command(flatten)]
    scene: SceneArgs,
    /// Render the frame N times after loading and preparing once; print the median.
    #[arg(long, default_value_t = 1)]
    repeat: u32,
    /// Exposure in EV (overrides the scene's).
    #[arg(long)]
    exposure: Option<f32>,
    /// Do not print the stage report.
    #[arg(short, long)]
    quiet: bool,
    /// Supersampling: S×S shaded samples per pixel, box filtered (1, 2, 3 or 4).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4))]
    ssaa: u32,
    /// Multisampling: coverage and depth at 1, 4 or 8 standard sample positions per pixel,
    /// each (pixel, surface) pair shaded once (overrides the scene's `[image] msaa`).
    #[arg(long, value_parser = parse_msaa)]
    msaa: Option<u32>,
    /// Multisampling: shade every (pixel, triangle) pair, also where a pixel's triangles
    /// are one smooth surface (the GPU's rule; slower, edges of the mesh's own triangles
    /// then anti-aliased too).
    #[arg(long)]
    msaa_exact: bool,
    /// Image light by per-pixel importance sampling with N samples (GGX + cosine, MIS)
    /// instead of the split sum: slow, converges to the path-traced reference.
    #[arg(long, default_value_t = 0)]
    ibl_mc: u32,
    /// Image-light quality: `fast` (split sum, the default), `fis:N` (filtered importance
    /// sampling of the prefiltered cube, N fixed GGX samples per pixel, no noise; `fis` is
    /// fis:8) or `mc:N` (Monte Carlo, N random samples; as --ibl-mc N).
    #[arg(long = "ibl", value_parser = IblMode::parse)]
    ibl_mode: Option<IblMode>,
    /// Quality preset: draft (64² cube, cheaper preparation), default (today's settings),
    /// high (--ibl fis:8), reference (--ibl fis:256 --msaa 8); explicit flags override it.
    /// Overrides the scene's `[render] quality` (docs/accuracy-fis.md).
    #[arg(long, value_parser = Quality::parse)]
    quality: Option<Quality>,
    /// Switch off every work-skipping optimisation (mesh culling, hierarchical depth, light
    /// culling, shader specialisation, background skip) — same image, more work.
    #[arg(long)]
    no_skips: bool,
    /// Debug view: normals, base-color, roughness, metallic, depth, overdraw, tiles.
    #[arg(long, value_enum, default_value_t = DebugView::Off)]
    debug: DebugView,
    /// Renderer: the CPU rasterizer, or wgpu on a Vulkan driver (needs `--features gpu`).
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
    /// PNG compression: fast (default) or best (smallest files, far slower).
    #[arg(long, value_enum, default_value_t = PngLevel::Fast)]
    png_compression: PngLevel,
    /// Behind the geometry: env (the environment, default), transparent (PNG with alpha,
    /// EXR with an A channel) or #rrggbb (exactly that sRGB colour in the PNG). Overrides
    /// the scene's `[render] background`. CPU backend only.
    #[arg(long)]
    background: Option<String>,
    #[command(flatten)]
    ibl: IblArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("specula: error: {e}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Scenes => {
            for b in scene::builtin::ALL {
                println!("{:<10} {}", b.name, b.about);
            }
            Ok(())
        }
        Command::Render(args) => render_cmd(args),
        Command::Reference(args) => reference_cmd(args),
        Command::Compare(args) => compare_cmd(args),
        Command::View(args) => view_cmd(args),
        Command::Bench(a) => {
            specula::internals::bench::run(&specula::internals::bench::BenchOptions {
                quick: a.quick,
                out: a.out,
                command_line: std::env::args().collect::<Vec<_>>().join(" "),
                replot: a.replot,
            })
            .map(|_| ())
        }
        Command::Batch(a) => {
            specula::internals::batch::run(&specula::internals::batch::BatchOptions {
                jobs: a.jobs,
                out: a.out,
                shard: a.shard,
                threads: a.threads,
                quiet: a.quiet,
                list: a.list,
                previews: !a.no_previews,
            })
            .map(|_| ())
        }
    }
}

#[cfg(feature = "window")]
fn view_cmd(a: ViewArgs) -> Result<()> {
    specula::internals::view::run(&specula::internals::view::ViewConfig {
        scene: a.scene.scene,
        width: a.scene.width,
        height: a.scene.height,
        threads: a.scene.threads,
        geometry: a.scene.geometry,
        ibl_direction: a.scene.ibl_direction,
        shadows: a.scene.shadows.map(|s| s.is_on()),
        frames: a.frames,
        screenshot: a.screenshot,
        msaa: a.msaa,
    })
}

#[cfg(not(feature = "window"))]
fn view_cmd(_: ViewArgs) -> Result<()> {
    Err(Error::invalid(
        "this specula was built without the `window` feature; build it with `cargo build --release --features window` (needs libX11 and libXcursor at run time)",
    ))
}

/// A warning on stderr, one line, as every command prints them.
fn warn(msg: impl fmt::Display) {
    eprintln!("specula: warning: {msg}");
}

fn warn_all(warnings: &[String]) {
    warnings.iter().for_each(warn);
}

impl SceneArgs {
    /// The worker threads of `--threads`.
    fn thread_pool(&self) -> Result<rayon::ThreadPool> {
        if self.threads == Some(0) {
            return Err(Error::invalid("--threads must be at least 1"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(self.threads.unwrap_or(0))
            .build()
            .map_err(|e| Error::invalid(format!("cannot start threads: {e}")))
    }

    /// The scene at the size asked for; its warnings are printed.
    fn load(&self) -> Result<Scene> {
        let (mut scene, camera) = scene::load_described(&self.scene)?;
        if let Some(w) = self.width {
            scene.image.width = w;
        }
        if let Some(h) = self.height {
            scene.image.height = h;
        }
        if self.fit {
            let aspect = scene.image.width as f32 / scene.image.height.max(1) as f32;
            scene.camera = scene::fit::fit_camera(&scene.camera, &scene.meshes, aspect);
            eprintln!(
                "specula: camera: fitted to the model, view direction of {}",
                camera.describe()
            );
        } else if camera != scene::CameraSource::Scene {
            eprintln!("specula: camera: {}", camera.describe());
        }
        if let Some(g) = self.geometry {
            scene.geometry = g;
        }
        if let Some(d) = self.ibl_direction {
            scene.ibl_direction = d;
        }
        if let Some(s) = self.shadows {
            scene.shadows = s.is_on();
        }
        if let Some(o) = self.occlusion {
            scene.occlusion = o.is_on();
        }
        scene::validate_size(scene.image.width, scene.image.height).map_err(Error::invalid)?;
        warn_all(&scene.warnings);
        Ok(scene)
    }
}

/// Milliseconds, printed as `12.34 ms`.
struct Ms(f64);

impl fmt::Display for Ms {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{:.2} ms", self.0)
    }
}

fn ms(d: Duration) -> Ms {
    Ms(d.as_secs_f64() * 1e3)
}

/// How the image light was prepared: the `prepare` line of the stage reports.
struct Prepared {
    /// `None`: nothing to prepare (no environment light or background).
    report: Option<PrepareReport>,
    settings: IblSettings,
}

impl fmt::Display for Prepared {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let Some(report) = &self.report else {
            return write!(f, "skipped (no environment light or background)");
        };
        let s = &self.settings;
        write!(
            f,
            "{} (image light, {:?}; cubemap {}², {} roughness levels, {} samples, {:?} diffuse, multiscatter {}, geometry {}, direction {})",
            ms(Duration::from_secs_f64(report.seconds)),
            report.cache,
            s.face_size,
            s.specular_mips,
            s.prefilter_samples,
            s.diffuse,
            if s.multiscatter { "on" } else { "off" },
            s.geometry.name(),
            s.direction.name()
        )
    }
}

/// Prepare the scene's image light (from the disk cache when possible; its DFG table for
/// the scene's geometry term) and print its warnings; `None` when the environment gives no
/// light and no background.
fn prepare_light(scene: &Scene, settings: IblSettings) -> Result<(Option<Ibl>, Prepared)> {
    let settings = IblSettings {
        geometry: scene.geometry,
        direction: scene.ibl_direction,
        ..settings
    };
    let (ibl, report) =
        specula::internals::env::prepare_scene_light(&scene.environment, &settings)?.unzip();
    if let Some(r) = &report {
        warn_all(&r.warnings);
    }
    Ok((ibl, Prepared { report, settings }))
}

fn reference_cmd(a: ReferenceArgs) -> Result<()> {
    let spp = a.spp.unwrap_or(if a.noise.is_some() { 65536 } else { 256 });
    if spp == 0 {
        return Err(Error::invalid("--spp must be at least 1"));
    }
    if let Some(t) = a.noise
        && !(t.is_finite() && t > 0.0 && t < 1.0)
    {
        return Err(Error::invalid(format!(
            "--noise must be in (0, 1), got {t}"
        )));
    }
    let format = output::Format::from_path(&a.output)?;
    if a.exposure.is_some_and(|e| !e.is_finite()) {
        return Err(Error::invalid("--exposure must be finite"));
    }
    let pool = a.scene.thread_pool()?;
    let scene = a.scene.load()?;
    let (env, warnings) = specula::internals::env::load::load_environment(&scene.environment)?;
    warn_all(&warnings);
    let mut settings = specula::internals::pathtrace::ReferenceSettings::for_scene(&scene, spp);
    settings.noise = a.noise;
    settings.visibility = a.visibility.is_on();
    settings.seed = a.seed;
    settings.pixel_centres = a.pixel_centres;
    let img = pool.install(|| -> Result<_> {
        use specula::internals::pathtrace;
        match format {
            output::Format::Exr => {
                pathtrace::run_reference(&scene, &env, &settings, &a.output, !a.quiet)
            }
            output::Format::Png => {
                let img = pathtrace::render_reference(&scene, &env, &settings, !a.quiet)?;
                let exposure = a.exposure.unwrap_or(scene.image.exposure);
                let rgb = resolve::resolve_linear(&img.radiance, exposure, scene.image.tonemap);
                output::write_png_rgb8(&a.output, img.width, img.height, &rgb)?;
                output::write_atomic(
                    &pathtrace::noise_path(&a.output),
                    img.noise_json().as_bytes(),
                )?;
                Ok(img)
            }
        }
    })?;
    let target = a
        .noise
        .map_or_else(String::new, |t| format!(" (target {t})"));
    println!(
        "reference '{}' {}x{}, {} spp, geometry {}, visibility {}: {:.2} s ({:.2} M samples/s, BVH {:.0} ms), mean relative standard error {:.4}{target} -> {} (+ {})",
        scene.name,
        img.width,
        img.height,
        img.spp,
        scene.geometry.name(),
        a.visibility.name(),
        img.seconds,
        img.samples_per_sec / 1e6,
        img.bvh_seconds * 1e3,
        img.mean_rel_std_error,
        a.output.display(),
        specula::internals::pathtrace::noise_path(&a.output).display()
    );
    if let Some(t) = a.noise
        && img.mean_rel_std_error > t
    {
        warn(format_args!(
            "the noise target {t} was not reached within {spp} samples per pixel (raise --spp)"
        ));
    }
    if img.rejected_samples > 0 {
        warn(format_args!(
            "{} non-finite or negative samples were replaced by 0",
            img.rejected_samples
        ));
    }
    Ok(())
}

fn compare_cmd(a: CompareArgs) -> Result<()> {
    let (m, map, w, h) = specula::internals::compare::compare_files(&a.reference, &a.test)?;
    if let Some(p) = &a.heatmap {
        specula::internals::compare::heatmap_png(p, &map, w, h)?;
    }
    if a.json {
        println!("{}", m.to_json());
    } else {
        println!(
            "{} vs {} ({w}x{h})",
            a.test.display(),
            a.reference.display()
        );
        println!("{}", m.report());
        if let Some(p) = &a.heatmap {
            println!("heat map -> {}", p.display());
        }
    }
    Ok(())
}

fn render_cmd(a: RenderArgs) -> Result<()> {
    let format = output::Format::from_path(&a.output)?;
    if a.repeat == 0 {
        return Err(Error::invalid("--repeat must be at least 1"));
    }
    let pool = a.scene.thread_pool()?;
    let t_load = Instant::now();
    let mut scene = a.scene.load()?;
    if let Some(b) = &a.background {
        scene.background = output::Background::parse(b)
            .map_err(|e| Error::invalid(format!("--background: {e}")))?;
    }
    let load = t_load.elapsed();
    let preset = Preset::of(a.quality.unwrap_or(scene.quality));
    let msaa = a.msaa.or(preset.msaa).unwrap_or(scene.image.msaa);
    // An explicit --ibl-mc keeps the preset's image-light mode out.
    let ibl_mode = a.ibl_mode.or(preset.ibl.filter(|_| a.ibl_mc == 0));
    let (ibl, prepared) = prepare_light(&scene, a.ibl.settings_with(&preset))?;
    let (w, h) = (scene.image.width, scene.image.height);
    let exposure = a.exposure.unwrap_or(scene.image.exposure);
    if !exposure.is_finite() {
        return Err(Error::invalid("--exposure must be finite"));
    }
    if a.backend == Backend::Wgpu {
        if prepared.settings.bright_lights > 0 {
            // src/gpu/pbr.wgsl has no cap lights: it reads the specular cube they were
            // taken out of (docs/accuracy-grazing.md).
            warn(
                "--ibl-lights: the wgpu backend does not shade the extracted lights, so their specular is missing (--backend cpu shades them)",
            );
        }
        // What the WGSL renderer does not read, named per material (docs/materials.md):
        // alpha blending and transmission are drawn by its blend pass (docs/gpu.md), the
        // extension textures are read except sheenRoughnessTexture.
        if let Some(names) = scene.drawn_materials_where(|m| m.textures.sheen_roughness.is_some()) {
            warn(format!(
                "material {names}: the sheen roughness texture is not read by the wgpu backend, \
                 its factor alone is used (--backend cpu reads it)"
            ));
        }
        if scene.background != output::Background::Env {
            return Err(Error::invalid(format!(
                "--background {}: the wgpu backend draws only the environment (use --backend cpu)",
                scene.background
            )));
        }
        // A preset's 8× becomes the 4× the wgpu backend has; an explicit 8 is refused.
        let msaa = a
            .msaa
            .or(preset.msaa.map(|m| m.min(4)))
            .unwrap_or(scene.image.msaa);
        if msaa != 1 && msaa != 4 {
            // Refused before any device is opened (the same words as gpu::check_samples).
            return Err(Error::invalid(format!(
                "--msaa {msaa}: the wgpu backend renders 1 or 4 samples per pixel (use --backend cpu for {msaa})"
            )));
        }
        #[cfg(feature = "gpu")]
        return render_with_wgpu(&scene, ibl.as_ref(), &prepared, &a, format, exposure, msaa);
        #[cfg(not(feature = "gpu"))]
        return Err(Error::invalid(
            "--backend wgpu: built without the `gpu` feature: cargo build --features gpu",
        ));
    }

    // False-colour debug views are shown as they are: no exposure, no tone curve.
    let (exposure, tonemap) = if a.debug.is_false_colour() {
        (0.0, scene::Tonemap::None)
    } else {
        (exposure, scene.image.tonemap)
    };
    let base = if a.no_skips {
        RenderOptions::NO_SKIPS
    } else {
        RenderOptions::ALL_SKIPS
    };
    let opts = RenderOptions {
        debug: a.debug,
        ssaa: a.ssaa,
        msaa,
        msaa_exact: a.msaa_exact,
        ibl_mc_samples: a.ibl_mc,
        ..base
    };
    render::check_blend(&scene, opts.msaa).map_err(Error::invalid)?;
    let opts = match ibl_mode {
        None => opts,
        Some(m) => {
            let (fis, mc) = m.samples();
            RenderOptions {
                ibl_fis_samples: fis,
                ibl_mc_samples: mc.max(a.ibl_mc),
                ..opts
            }
        }
    };
    let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
    let mut last: Option<(render::Frame, Stats)> = None;
    let mut totals_ms = Vec::new();
    pool.install(|| {
        for _ in 0..a.repeat {
            // Keep only the last frame: a dropped frame's buffers are reused by the next.
            drop(last.take());
            // A PNG's 8-bit encode runs in the tile pass, each tile while it is in cache.
            let encode =
                (format == output::Format::Png).then_some(render::Encode { exposure, tonemap });
            let (f, st) = render::render_encoded(&scene, w, h, light, opts, encode);
            totals_ms.push(st.total().as_secs_f64() * 1e3);
            last = Some((f, st));
        }
    });
    let (frame, stats) = last.expect("at least one frame");

    let t_out = Instant::now();
    let t = Instant::now();
    let resolve_t = match format {
        output::Format::Png => {
            let bg = scene.background;
            let (mut px, ch) =
                pool.install(|| resolve::resolve_background(&frame, exposure, tonemap, bg));
            let cov = &stats.blend_coverage;
            specula::internals::matte::apply(&mut px, ch, &frame, cov, bg, exposure, tonemap);
            let resolve_t = t.elapsed();
            pool.install(|| {
                output::write_png_px(&a.output, w, h, ch, &px, a.png_compression.compression())
            })?;
            resolve_t
        }
        output::Format::Exr => {
            let mut lin = resolve::linear_background(&frame, scene.background);
            let cov = &stats.blend_coverage;
            specula::internals::matte::apply_linear(&mut lin, &frame, cov, scene.background);
            let resolve_t = t.elapsed();
            if scene.background == output::Background::Transparent {
                let alpha = specula::internals::matte::alpha(&frame, cov);
                output::write_exr_rgba(&a.output, w, h, &lin, &alpha)?;
            } else {
                output::write_exr(&a.output, w, h, &lin)?;
            }
            resolve_t
        }
    };
    let out_time = t_out.elapsed();

    if !a.quiet {
        let report = StageReport {
            scene: &scene,
            threads: pool.current_num_threads(),
            output: &a.output,
            load,
            prepared: &prepared,
            stats: &stats,
            resolve: resolve_t,
            write: out_time.saturating_sub(resolve_t),
            frame_ms: median_min_max(&mut totals_ms),
            runs: a.repeat,
        };
        print!("{report}");
    }
    Ok(())
}

/// What `specula render` (CPU) prints: one line per stage of the last frame.
struct StageReport<'a> {
    scene: &'a Scene,
    threads: usize,
    output: &'a Path,
    load: Duration,
    prepared: &'a Prepared,
    stats: &'a Stats,
    resolve: Duration,
    /// Writing the file, without the resolve.
    write: Duration,
    /// Median, min and max frame time over `runs` frames.
    frame_ms: (f64, f64, f64),
    runs: u32,
}

impl fmt::Display for StageReport<'_> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let (scene, st) = (self.scene, self.stats);
        let (fr, raster) = (&st.front, &st.raster);
        writeln!(
            f,
            "rendered '{}' {}x{}: {} triangles, {} lights, {} threads -> {}",
            scene.name,
            scene.image.width,
            scene.image.height,
            scene.triangle_count(),
            scene.lights.len(),
            self.threads,
            self.output.display()
        )?;
        writeln!(f, "  load       {}", ms(self.load))?;
        writeln!(f, "  prepare    {}", self.prepared)?;
        writeln!(f, "  transform  {}", ms(st.transform))?;
        writeln!(
            f,
            "  setup+bin  {}  ({} set up, {} culled: {} frustum, {} back-face, {} zero-area, {} no pixel centre; {} clipped)",
            ms(st.front_end),
            fr.raster_tris,
            fr.culled_frustum + fr.culled_backface + fr.culled_zero_area + fr.culled_no_sample,
            fr.culled_frustum,
            fr.culled_backface,
            fr.culled_zero_area,
            fr.culled_no_sample,
            fr.clipped
        )?;
        if st.shadows_skipped > 0 {
            writeln!(
                f,
                "  shadows    skipped (no light casts a shadow, or shadows off)"
            )?;
        } else {
            let sh = &st.shadow;
            writeln!(
                f,
                "  shadows    {}  ({} lights, {} maps, {:.2} M texels, {} triangles set up, {} meshes skipped)",
                ms(st.shadows),
                sh.lights,
                sh.maps,
                sh.texels as f64 / 1e6,
                sh.raster_tris,
                sh.meshes_skipped
            )?;
        }
        if st.occlusion_skipped > 0 {
            writeln!(
                f,
                "  occlusion  skipped (off, no image light, or no dominant region in the map)"
            )?;
        } else {
            writeln!(
                f,
                "  occlusion  {}  (environment lobe: {:.2} M texels)",
                ms(st.occlusion),
                st.occlusion_texels as f64 / 1e6
            )?;
        }
        writeln!(
            f,
            "  tiles      {}  (raster {} + shade {} CPU time; {} empty tiles)",
            ms(st.tiles),
            ms(st.raster_cpu),
            ms(st.shade_cpu),
            st.tiles_empty
        )?;
        writeln!(
            f,
            "  shading    {} visible pixels, {:.3} shader lanes per visible pixel (1 + helper lanes)",
            st.visible_pixels,
            st.shaded_lanes as f64 / st.visible_pixels.max(1) as f64
        )?;
        if st.msaa_merged_pairs > 0 {
            writeln!(
                f,
                "  msaa       {} (pixel, triangle) pairs merged into one surface's shade (--msaa-exact shades them)",
                st.msaa_merged_pairs
            )?;
        }
        writeln!(
            f,
            "  skips      shader variant '{}'; {:.2} lights evaluated per visible pixel (of {}); 8x8 blocks: {} full, {} partial, {} rejected by edges, {} by hierarchical depth; {} black background spans not written",
            st.variant.map(|v| v.name()).unwrap_or("-"),
            st.lights_per_pixel(),
            scene.lights.len(),
            raster.blocks_full,
            raster.blocks_partial,
            raster.blocks_rejected,
            raster.blocks_hiz_rejected,
            st.background_spans_skipped
        )?;
        writeln!(f, "  resolve    {}", ms(self.resolve))?;
        writeln!(f, "  write      {}", ms(self.write))?;
        let (median, min, max) = self.frame_ms;
        if self.runs > 1 {
            writeln!(
                f,
                "  frame      median {} of {} runs (min {}, max {})",
                Ms(median),
                self.runs,
                Ms(min),
                Ms(max)
            )
        } else {
            writeln!(f, "  frame      {}", Ms(median))
        }
    }
}

/// `render --backend wgpu`: upload once, render `--repeat` times on the Vulkan adapter,
/// write the last frame; prints the adapter and the median render and readback times.
#[cfg(feature = "gpu")]
fn render_with_wgpu(
    scene: &Scene,
    ibl: Option<&Ibl>,
    prepared: &Prepared,
    a: &RenderArgs,
    format: output::Format,
    exposure: f32,
    msaa: u32,
) -> Result<()> {
    let (w, h) = (scene.image.width, scene.image.height);
    let t_up = Instant::now();
    let renderer = specula::internals::gpu::GpuRenderer::new_msaa(scene, ibl, w, h, msaa)?;
    let upload = t_up.elapsed();
    let mut frames = Vec::new();
    for _ in 0..a.repeat {
        frames.push(renderer.render()?);
    }
    let mut render: Vec<f64> = frames.iter().map(|f| f.render_ms).collect();
    let mut readback: Vec<f64> = frames.iter().map(|f| f.readback_ms).collect();
    let (render_ms, _, _) = median_min_max(&mut render);
    let (readback_ms, _, _) = median_min_max(&mut readback);
    let frame = frames.pop().expect("at least one frame");
    match format {
        output::Format::Png => {
            let rgb = resolve::resolve_linear(&frame.radiance, exposure, scene.image.tonemap);
            output::write_png(&a.output, w, h, &rgb, a.png_compression.compression())?;
        }
        output::Format::Exr => output::write_exr(&a.output, w, h, &frame.radiance)?,
    }
    println!("adapter: {}", renderer.adapter());
    if !a.quiet {
        println!(
            "rendered '{}' {}x{} with wgpu: {} triangles, {} lights -> {}",
            scene.name,
            w,
            h,
            scene.triangle_count(),
            scene.lights.len(),
            a.output.display()
        );
        println!("  prepare    {prepared}");
        println!(
            "  upload     {} (device, pipelines, buffers, textures)",
            ms(upload)
        );
        println!(
            "  render     {:.2} ms (submit + wait; median of {} runs)",
            render_ms, a.repeat
        );
        println!("  readback   {readback_ms:.2} ms (copy + map)");
    }
    Ok(())
}
