//! `specula batch`: many frames from one job file — turntables, camera paths, lists of scenes
//! — split across the processes of a job array.
//!
//! Takes: a job file ([`jobs`]), an output folder, optionally a shard ([`shard`]). Produces:
//! `DIR/<job>/<frame:05>.png|.exr` for the frames this shard owns, its journal and the merged
//! `DIR/manifest.json` ([`manifest`]), and, once the whole batch is on disk, a contact sheet
//! and animated previews ([`preview`]).
//!
//! ```text
//! jobs.rs (parse, check, expand: the frame list)  ─►  shard.rs (frame i ↦ shard i mod N)
//!   ─►  manifest.rs (journals: skip frames already complete)  ─►  work.rs (per scene: load
//!   and prepare once, frames back to back on all cores, atomic writes, journal lines)
//!   ─►  manifest.rs (merge)  ─►  preview.rs (contact sheet, APNG)
//! ```
//!
//! Why it is built this way: the frame list is a function of the job file alone, a frame's
//! identity is its job and index, and every output is written by exactly one shard with a
//! temporary file and a rename; so shards need no coordination beyond the shared folder,
//! a killed shard restarted with the same arguments skips what it finished, and the union of
//! N shards is the unsharded run bit for bit (frames and manifest). Camera maths in
//! [`camera`], hashes in [`digest`].

pub mod camera;
pub mod digest;
pub mod jobs;
pub mod manifest;
pub mod preview;
pub mod shard;
pub mod work;

use crate::error::{Error, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub use jobs::Batch;
pub use shard::Shard;

/// The `specula batch` command's settings.
#[derive(Clone, Debug, Default)]
pub struct BatchOptions {
    /// The job file.
    pub jobs: PathBuf,
    /// The output folder (created if missing).
    pub out: PathBuf,
    /// `--shard`: `I/N`, `auto` or `auto/N` (`None`: the whole batch).
    pub shard: Option<String>,
    /// Worker threads (`None`: all cores).
    pub threads: Option<usize>,
    /// No progress bar and no report.
    pub quiet: bool,
    /// Only print this shard's frames and whether each is done; render nothing.
    pub list: bool,
    /// Write the contact sheet and animations when the batch is complete.
    pub previews: bool,
}

/// What a run did.
#[derive(Debug)]
pub struct BatchReport {
    pub shard: Shard,
    /// Frames in the whole batch, and owned by this shard.
    pub frames: usize,
    pub owned: usize,
    /// Owned frames found complete on disk and not rendered again.
    pub skipped: usize,
    pub totals: work::Totals,
    pub threads: usize,
    pub manifest: Option<manifest::Manifest>,
    pub previews: preview::Written,
    pub seconds: f64,
}

fn ms(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s >= 10.0 {
        format!("{s:.1} s")
    } else if s >= 1.0 {
        format!("{s:.2} s")
    } else {
        format!("{:.1} ms", s * 1e3)
    }
}

/// Run a batch (or a shard of it).
pub fn run(o: &BatchOptions) -> Result<BatchReport> {
    let start = Instant::now();
    let shard = match &o.shard {
        Some(s) => Shard::parse(s, |k| std::env::var(k).ok())?,
        None => Shard::ALL,
    };
    if o.threads == Some(0) {
        return Err(Error::invalid("--threads must be at least 1"));
    }
    let batch = jobs::load(&o.jobs)?;
    let out = &o.out;
    if out.exists() && !out.is_dir() {
        return Err(Error::file(out, "the output folder is a file"));
    }
    let owned: Vec<&jobs::Frame> = batch
        .frames
        .iter()
        .enumerate()
        .filter(|(i, _)| shard.owns(*i))
        .map(|(_, f)| f)
        .collect();
    let known = manifest::read_known(out);
    let done: Vec<bool> = owned.iter().map(|f| known.is_done(out, f)).collect();
    let todo: Vec<&jobs::Frame> = owned
        .iter()
        .zip(&done)
        .filter(|(_, d)| !**d)
        .map(|(f, _)| *f)
        .collect();
    if o.list {
        for (f, d) in owned.iter().zip(&done) {
            println!(
                "{}\t{}\t{}\t{}",
                f.spec.job,
                f.spec.frame,
                f.spec.file,
                if *d { "done" } else { "todo" }
            );
        }
        return Ok(BatchReport {
            shard,
            frames: batch.frames.len(),
            owned: owned.len(),
            skipped: owned.len() - todo.len(),
            totals: work::Totals::default(),
            threads: 0,
            manifest: None,
            previews: preview::Written::default(),
            seconds: start.elapsed().as_secs_f64(),
        });
    }
    std::fs::create_dir_all(out).map_err(|e| Error::file(out, format!("cannot create: {e}")))?;
    let files: Vec<&str> = owned.iter().map(|f| f.spec.file.as_str()).collect();
    work::remove_stale_temporaries(out, &files);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(o.threads.unwrap_or(0))
        .build()
        .map_err(|e| Error::invalid(format!("cannot start threads: {e}")))?;
    let threads = pool.current_num_threads();
    let bar = if !o.quiet && std::io::stderr().is_terminal() && !todo.is_empty() {
        let b = ProgressBar::new(todo.len() as u64);
        b.set_style(
            ProgressStyle::with_template(
                "batch {bar:30} {pos}/{len} frames, {per_sec}, ETA {eta} {wide_msg}",
            )
            .expect("static template"),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let totals = if todo.is_empty() {
        work::Totals::default()
    } else {
        let mut journal =
            manifest::Journal::open(manifest::journal_path(out, shard.index, shard.count))?;
        let r = work::render_frames(
            &o.jobs,
            &todo,
            out,
            &mut journal,
            &shard.label(),
            &pool,
            &bar,
        );
        bar.finish_and_clear();
        r?
    };
    let merged = manifest::merge(&batch, out)?;
    let mut previews = preview::Written::default();
    if o.previews && merged.complete {
        let animated: Vec<&str> = batch
            .jobs
            .iter()
            .filter(|j| j.animated && j.count > 1)
            .map(|j| j.name.as_str())
            .collect();
        let missing = !preview::sheet_path(out).is_file()
            || animated
                .iter()
                .any(|j| !preview::animation_path(out, j).is_file());
        if totals.rendered > 0 || missing {
            previews = preview::write(out, &merged, &animated)?;
        }
    }
    let report = BatchReport {
        shard,
        frames: batch.frames.len(),
        owned: owned.len(),
        skipped: owned.len() - todo.len(),
        totals,
        threads,
        manifest: Some(merged),
        previews,
        seconds: start.elapsed().as_secs_f64(),
    };
    if !o.quiet {
        print_report(&o.jobs, out, &batch, &report);
    }
    Ok(report)
}

/// "1 job", "2 jobs".
fn count(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}

fn print_report(
    jobs_path: &std::path::Path,
    out: &std::path::Path,
    batch: &Batch,
    r: &BatchReport,
) {
    let t = &r.totals;
    println!(
        "batch '{}' shard {}: {} in {}; this shard owns {}: {} rendered, {} already complete",
        jobs_path.display(),
        r.shard.label(),
        count(r.frames, "frame"),
        count(batch.jobs.len(), "job"),
        r.owned,
        t.rendered,
        r.skipped
    );
    if t.rendered > 0 {
        let n = t.rendered as f64;
        let cores = r.threads.max(1) as f64;
        println!("  load       {} ({})", ms(t.load), count(t.scenes, "scene"));
        let reused = if t.prepares_reused > 0 {
            format!(
                "; {} reused the previous scene's",
                count(t.prepares_reused, "scene")
            )
        } else {
            String::new()
        };
        println!(
            "  prepare    {} ({}: {} from the cache, {} built{reused})",
            ms(t.prepare),
            count(t.prepares, "image light"),
            t.cache_hits,
            t.cache_misses,
        );
        let fps = n / t.render.as_secs_f64().max(1e-9);
        println!(
            "  render     {} ({}, {:.2} ms each: {:.2} frames/s, {:.2} per core on {})",
            ms(t.render),
            count(t.rendered, "frame"),
            t.render.as_secs_f64() * 1e3 / n,
            fps,
            fps / cores,
            count(r.threads, "thread")
        );
        println!(
            "  write      {} (encode, hash, rename, journal)",
            ms(t.write)
        );
        let all = n / r.seconds.max(1e-9);
        println!(
            "  total      {}: {:.2} frames/s, {:.2} per core, load and prepare included",
            ms(Duration::from_secs_f64(r.seconds)),
            all,
            all / cores
        );
    }
    if let Some(m) = &r.manifest {
        println!(
            "  manifest   {}: {} of {} frames{}",
            manifest::manifest_path(out).display(),
            m.frames_done,
            m.frames_total,
            if m.complete { " (complete)" } else { "" }
        );
    }
    let mut shown: Vec<String> = r
        .previews
        .sheet
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    shown.extend(
        r.previews
            .animations
            .iter()
            .map(|p| p.display().to_string()),
    );
    if !shown.is_empty() {
        println!("  previews   {}", shown.join(", "));
    }
}
