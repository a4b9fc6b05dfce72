//! The `specula` command line: `main` parses, `run` does the job, errors become one line on
//! stderr and exit code 2.

use clap::{Parser, Subcommand};
use specula::env::ibl::{DiffuseMode, Ibl, IblSettings};
use specula::error::{Error, Result};
use specula::render::{RenderOptions, Stats};
use specula::scene::{self, Scene};
use specula::shade::{DebugView, ImageLight};
use specula::{output, render, resolve};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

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

#[derive(clap::Args)]
struct ViewArgs {
    /// Scene file (.toml) or built-in scene name.
    scene: String,
    /// Window width (default: the scene's image width).
    #[arg(long)]
    width: Option<u32>,
    /// Window height (default: the scene's image height).
    #[arg(long)]
    height: Option<u32>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Render N frames (the last at full quality), then exit.
    #[arg(long)]
    frames: Option<u32>,
    /// PNG for the last frame of a --frames run (and for the P key).
    #[arg(long)]
    screenshot: Option<PathBuf>,
}

#[derive(clap::Args)]
struct ReferenceArgs {
    /// Scene file (.toml) or built-in scene name.
    scene: String,
    /// Output EXR (linear radiance); the noise estimate goes next to it as .noise.json.
    #[arg(short, long, default_value = "reference.exr")]
    output: PathBuf,
    /// Samples per pixel.
    #[arg(long, default_value_t = 256)]
    spp: u32,
    /// Shadow rays for light and environment (`on`: the true one-bounce image) or none
    /// (`off`: exactly the integral the rasterizer approximates).
    #[arg(long, default_value = "on", value_parser = ["on", "off"])]
    visibility: String,
    /// Sample each pixel at its centre only (the rasterizer's sample point) instead of
    /// integrating its area: isolates shading error from edge aliasing.
    #[arg(long)]
    pixel_centres: bool,
    /// Random seed (the image is the same for a seed whatever the thread count).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    width: Option<u32>,
    #[arg(long)]
    height: Option<u32>,
    #[arg(long)]
    threads: Option<usize>,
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
    #[arg(long, value_parser = ["sh9", "cubemap"])]
    ibl_diffuse: Option<String>,
    /// Multiple-scattering energy compensation.
    #[arg(long, value_parser = ["on", "off"])]
    ibl_multiscatter: Option<String>,
}

impl IblArgs {
    fn settings(&self) -> IblSettings {
        let mut s = IblSettings::default();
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
            s.diffuse = if v == "cubemap" {
                DiffuseMode::Cubemap
            } else {
                DiffuseMode::Sh9
            };
        }
        if let Some(v) = &self.ibl_multiscatter {
            s.multiscatter = v == "on";
        }
        s
    }
}

#[derive(clap::Args)]
struct RenderArgs {
    /// Scene file (.toml) or built-in scene name (see `specula scenes`).
    scene: String,
    /// Output image; .png (8-bit sRGB, tone mapped) or .exr (linear radiance, f32).
    #[arg(short, long, default_value = "out.png")]
    output: PathBuf,
    /// Image width in pixels (overrides the scene's).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides the scene's).
    #[arg(long)]
    height: Option<u32>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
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
    /// Image light by per-pixel importance sampling with N samples (GGX + cosine, MIS)
    /// instead of the split sum: slow, converges to the path-traced reference.
    #[arg(long, default_value_t = 0)]
    ibl_mc: u32,
    /// Switch off every work-skipping optimisation (mesh culling, hierarchical depth, light
    /// culling, shader specialisation, background skip) — same image, more work.
    #[arg(long)]
    no_skips: bool,
    /// Debug view: normals, base-color, roughness, metallic, depth, overdraw, tiles.
    #[arg(long, value_parser = ["off", "normals", "base-color", "roughness", "metallic", "depth", "overdraw", "tiles"], default_value = "off")]
    debug: String,
    /// Renderer: the CPU rasterizer, or wgpu on a Vulkan driver (needs `--features gpu`).
    #[arg(long, default_value = "cpu", value_parser = ["cpu", "wgpu"])]
    backend: String,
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
        Command::Bench(a) => specula::bench::run(&specula::bench::BenchOptions {
            quick: a.quick,
            out: a.out,
            command_line: std::env::args().collect::<Vec<_>>().join(" "),
            replot: a.replot,
        })
        .map(|_| ()),
        Command::Batch(a) => specula::batch::run(&specula::batch::BatchOptions {
            jobs: a.jobs,
            out: a.out,
            shard: a.shard,
            threads: a.threads,
            quiet: a.quiet,
            list: a.list,
            previews: !a.no_previews,
        })
        .map(|_| ()),
    }
}

#[cfg(feature = "window")]
fn view_cmd(a: ViewArgs) -> Result<()> {
    specula::view::run(&specula::view::ViewConfig {
        scene: a.scene,
        width: a.width,
        height: a.height,
        threads: a.threads,
        frames: a.frames,
        screenshot: a.screenshot,
    })
}

#[cfg(not(feature = "window"))]
fn view_cmd(_: ViewArgs) -> Result<()> {
    Err(Error::invalid(
        "this specula was built without the `window` feature; build it with `cargo build --release --features window` (needs libX11 and libXcursor at run time)",
    ))
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    if threads == Some(0) {
        return Err(Error::invalid("--threads must be at least 1"));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::invalid(format!("cannot start threads: {e}")))
}

fn ms(d: Duration) -> String {
    format!("{:.2} ms", d.as_secs_f64() * 1e3)
}

fn load_scene(name: &str, width: Option<u32>, height: Option<u32>) -> Result<Scene> {
    let mut scene = scene::load(name)?;
    if let Some(w) = width {
        scene.image.width = w;
    }
    if let Some(h) = height {
        scene.image.height = h;
    }
    scene::validate_size(scene.image.width, scene.image.height).map_err(Error::invalid)?;
    for w in &scene.warnings {
        eprintln!("specula: warning: {w}");
    }
    Ok(scene)
}

/// Prepare the scene's image light (from the disk cache when possible). Returns it and a
/// line for the report; `None` when the environment gives no light and no background.
fn prepare_ibl(scene: &Scene, settings: &IblSettings) -> Result<(Option<Ibl>, String)> {
    if !specula::env::needs_preparing(&scene.environment) {
        return Ok((None, "skipped (no environment light or background)".into()));
    }
    let (ibl, report) = Ibl::prepare(&scene.environment, settings)?;
    for w in &report.warnings {
        eprintln!("specula: warning: {w}");
    }
    let line = format!(
        "{} (image light, {:?}; cubemap {}², {} roughness levels, {} samples, {:?} diffuse, multiscatter {})",
        ms(Duration::from_secs_f64(report.seconds)),
        report.cache,
        settings.face_size,
        settings.specular_mips,
        settings.prefilter_samples,
        settings.diffuse,
        if settings.multiscatter { "on" } else { "off" }
    );
    Ok((Some(ibl), line))
}

fn reference_cmd(a: ReferenceArgs) -> Result<()> {
    if a.spp == 0 {
        return Err(Error::invalid("--spp must be at least 1"));
    }
    output::Format::from_path(&a.output).and_then(|f| {
        if f == output::Format::Exr {
            Ok(())
        } else {
            Err(Error::file(
                &a.output,
                "the reference is written as .exr (linear radiance)",
            ))
        }
    })?;
    let pool = thread_pool(a.threads)?;
    let scene = load_scene(&a.scene, a.width, a.height)?;
    let (env, warnings) = specula::env::load::load_environment(&scene.environment)?;
    for w in &warnings {
        eprintln!("specula: warning: {w}");
    }
    let mut settings = specula::pathtrace::ReferenceSettings::for_scene(&scene, a.spp);
    settings.visibility = a.visibility == "on";
    settings.seed = a.seed;
    settings.pixel_centres = a.pixel_centres;
    let img = pool.install(|| {
        specula::pathtrace::run_reference(&scene, &env, &settings, &a.output, !a.quiet)
    })?;
    println!(
        "reference '{}' {}x{}, {} spp, visibility {}: {:.2} s ({:.2} M samples/s, BVH {:.0} ms), mean relative standard error {:.4} -> {} (+ {})",
        scene.name,
        img.width,
        img.height,
        img.spp,
        a.visibility,
        img.seconds,
        img.samples_per_sec / 1e6,
        img.bvh_seconds * 1e3,
        img.mean_rel_std_error,
        a.output.display(),
        specula::pathtrace::noise_path(&a.output).display()
    );
    if img.rejected_samples > 0 {
        eprintln!(
            "specula: warning: {} non-finite or negative samples were replaced by 0",
            img.rejected_samples
        );
    }
    Ok(())
}

fn compare_cmd(a: CompareArgs) -> Result<()> {
    let (m, map, w, h) = specula::compare::compare_files(&a.reference, &a.test)?;
    if let Some(p) = &a.heatmap {
        specula::compare::heatmap_png(p, &map, w, h)?;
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
    let pool = thread_pool(a.threads)?;
    let t_load = Instant::now();
    let scene = load_scene(&a.scene, a.width, a.height)?;
    let load_time = t_load.elapsed();
    let (ibl, prep) = prepare_ibl(&scene, &a.ibl.settings())?;
    let (w, h) = (scene.image.width, scene.image.height);
    let exposure = a.exposure.unwrap_or(scene.image.exposure);
    if !exposure.is_finite() {
        return Err(Error::invalid("--exposure must be finite"));
    }
    if a.backend == "wgpu" {
        #[cfg(feature = "gpu")]
        return render_with_wgpu(&scene, ibl.as_ref(), &prep, &a, format, exposure);
        #[cfg(not(feature = "gpu"))]
        return Err(Error::invalid(
            "--backend wgpu: built without the `gpu` feature: cargo build --features gpu",
        ));
    }

    let debug = DebugView::parse(&a.debug).unwrap_or_default();
    // False-colour debug views are shown as they are: no exposure, no tone curve.
    let (exposure, tonemap) = if debug.is_false_colour() {
        (0.0, scene::Tonemap::None)
    } else {
        (exposure, scene.image.tonemap)
    };
    let mut frames: Vec<(render::Frame, Stats)> = Vec::new();
    let mut totals_all: Vec<Duration> = Vec::new();
    pool.install(|| {
        for _ in 0..a.repeat {
            let light = ibl.as_ref().map(|i| i as &dyn ImageLight);
            let base = if a.no_skips {
                RenderOptions::NO_SKIPS
            } else {
                RenderOptions::ALL_SKIPS
            };
            let opts = RenderOptions {
                debug,
                ssaa: a.ssaa,
                ibl_mc_samples: a.ibl_mc,
                ..base
            };
            // Keep only the last frame: a dropped frame's buffers are reused by the next.
            frames.clear();
            let (f, st) = render::render(&scene, w, h, light, opts);
            totals_all.push(st.total());
            frames.push((f, st));
        }
    });
    let mut totals = totals_all;
    totals.sort();
    let median = totals[totals.len() / 2];
    let (frame, stats) = frames.pop().expect("at least one frame");

    let t_out = Instant::now();
    let resolve_t;
    match format {
        output::Format::Png => {
            let t = Instant::now();
            let rgb = pool.install(|| resolve::resolve(&frame, exposure, tonemap));
            resolve_t = t.elapsed();
            output::write_png_rgb8(&a.output, w, h, &rgb)?;
        }
        output::Format::Exr => {
            let t = Instant::now();
            let lin = frame.linear();
            resolve_t = t.elapsed();
            output::write_exr(&a.output, w, h, &lin)?;
        }
    }
    let out_time = t_out.elapsed();

    if !a.quiet {
        println!(
            "rendered '{}' {}x{}: {} triangles, {} lights, {} threads -> {}",
            scene.name,
            w,
            h,
            scene.triangle_count(),
            scene.lights.len(),
            pool.current_num_threads(),
            a.output.display()
        );
        println!("  load       {}", ms(load_time));
        println!("  prepare    {prep}");
        println!("  transform  {}", ms(stats.transform));
        println!(
            "  setup+bin  {}  ({} set up, {} culled: {} frustum, {} back-face, {} zero-area; {} clipped)",
            ms(stats.front_end),
            stats.front.raster_tris,
            stats.front.culled_frustum + stats.front.culled_backface + stats.front.culled_zero_area,
            stats.front.culled_frustum,
            stats.front.culled_backface,
            stats.front.culled_zero_area,
            stats.front.clipped
        );
        println!(
            "  tiles      {}  (raster {} + shade {} CPU time; {} empty tiles)",
            ms(stats.tiles),
            ms(stats.raster_cpu),
            ms(stats.shade_cpu),
            stats.tiles_empty
        );
        let lanes_per_px = stats.shaded_lanes as f64 / stats.visible_pixels.max(1) as f64;
        println!(
            "  shading    {} visible pixels, {:.3} shader lanes per visible pixel (1 + helper lanes)",
            stats.visible_pixels, lanes_per_px
        );
        println!(
            "  skips      shader variant '{}'; {:.2} lights evaluated per visible pixel (of {}); 8x8 blocks: {} full, {} partial, {} rejected by edges, {} by hierarchical depth; {} black background spans not written",
            stats.variant.map(|v| v.name()).unwrap_or("-"),
            stats.lights_per_pixel(),
            scene.lights.len(),
            stats.raster.blocks_full,
            stats.raster.blocks_partial,
            stats.raster.blocks_rejected,
            stats.raster.blocks_hiz_rejected,
            stats.background_spans_skipped
        );
        println!("  resolve    {}", ms(resolve_t));
        println!("  write      {}", ms(out_time.saturating_sub(resolve_t)));
        if a.repeat > 1 {
            println!(
                "  frame      median {} of {} runs (min {}, max {})",
                ms(median),
                a.repeat,
                ms(totals[0]),
                ms(totals[totals.len() - 1])
            );
        } else {
            println!("  frame      {}", ms(median));
        }
    }
    Ok(())
}

/// `render --backend wgpu`: upload once, render `--repeat` times on the Vulkan adapter,
/// write the last frame; prints the adapter and the median render and readback times.
#[cfg(feature = "gpu")]
fn render_with_wgpu(
    scene: &Scene,
    ibl: Option<&Ibl>,
    prep: &str,
    a: &RenderArgs,
    format: output::Format,
    exposure: f32,
) -> Result<()> {
    let (w, h) = (scene.image.width, scene.image.height);
    let t_up = Instant::now();
    let renderer = specula::gpu::GpuRenderer::new(scene, ibl, w, h)?;
    let upload = t_up.elapsed();
    let mut frames = Vec::new();
    for _ in 0..a.repeat {
        frames.push(renderer.render()?);
    }
    let median = |f: fn(&specula::gpu::GpuFrame) -> f64| {
        let mut v: Vec<f64> = frames.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (render_ms, readback_ms) = (median(|f| f.render_ms), median(|f| f.readback_ms));
    let frame = frames.pop().expect("at least one frame");
    match format {
        output::Format::Png => {
            let rgb = resolve::resolve_linear(&frame.radiance, exposure, scene.image.tonemap);
            output::write_png_rgb8(&a.output, w, h, &rgb)?;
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
        println!("  prepare    {prep}");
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
