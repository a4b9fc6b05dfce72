//! The `specula` command line: `main` parses, `run` does the job, errors become one line on
//! stderr and exit code 2.

use clap::{Parser, Subcommand};
use specula::error::{Error, Result};
use specula::render::{RenderOptions, Stats};
use specula::scene::{self, Scene};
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
    /// List the built-in scenes.
    Scenes,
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
    }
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

fn render_cmd(a: RenderArgs) -> Result<()> {
    let format = output::Format::from_path(&a.output)?;
    if a.repeat == 0 {
        return Err(Error::invalid("--repeat must be at least 1"));
    }
    let pool = thread_pool(a.threads)?;
    let t_load = Instant::now();
    let scene = load_scene(&a.scene, a.width, a.height)?;
    let load_time = t_load.elapsed();
    let (w, h) = (scene.image.width, scene.image.height);
    let exposure = a.exposure.unwrap_or(scene.image.exposure);
    if !exposure.is_finite() {
        return Err(Error::invalid("--exposure must be finite"));
    }

    let mut frames: Vec<(render::Frame, Stats)> = Vec::new();
    pool.install(|| {
        for _ in 0..a.repeat {
            frames.push(render::render(&scene, w, h, None, RenderOptions::default()));
        }
    });
    let mut totals: Vec<Duration> = frames.iter().map(|(_, s)| s.total()).collect();
    totals.sort();
    let median = totals[totals.len() / 2];
    let (frame, stats) = frames.pop().expect("at least one frame");

    let t_out = Instant::now();
    let resolve_t;
    match format {
        output::Format::Png => {
            let t = Instant::now();
            let rgb = pool.install(|| resolve::resolve(&frame, exposure, scene.image.tonemap));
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
