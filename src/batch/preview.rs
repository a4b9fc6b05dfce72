//! Previews of a finished batch: a contact sheet of its frames and an animated PNG per
//! turntable or camera path.
//!
//! Takes: the merged [`Manifest`] (what is on disk, with each frame's exposure and tone
//! map) and the output folder. Produces: `DIR/contact-sheet.png` (every frame as a
//! thumbnail that fits 160×160, 12 to a row in batch order; at most 400, evenly picked, for
//! larger batches) and `DIR/previews/<job>.png` for each job that moves the camera (an APNG,
//! 25 frames per second, looping; thumbnails fitting 320×320; browsers and most viewers
//! animate it, others show its first frame). EXR frames are tone mapped with their job's
//! exposure and tone map. Written only when the batch is complete, by whichever shard
//! completes it; the pixels and the encoders are deterministic, so shards that both see it
//! complete write the same bytes.

use super::manifest::{Entry, Manifest};
use crate::error::{Error, Result};
use crate::scene::Tonemap;
use image::RgbImage;
use image::imageops::FilterType;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Thumbnail box of the contact sheet.
pub const SHEET_THUMB: u32 = 160;
/// Thumbnails per row of the contact sheet.
pub const SHEET_COLUMNS: usize = 12;
/// Most frames on the contact sheet.
pub const SHEET_MAX: usize = 400;
/// Frame box of the animated previews.
pub const ANIMATION_BOX: u32 = 320;
/// Most frames in an animated preview.
pub const ANIMATION_MAX: usize = 1000;
/// Frames per second of the animated previews.
pub const ANIMATION_FPS: u16 = 25;

/// What [`write`] wrote.
#[derive(Debug, Default)]
pub struct Written {
    pub sheet: Option<PathBuf>,
    pub animations: Vec<PathBuf>,
}

pub fn sheet_path(out: &Path) -> PathBuf {
    out.join("contact-sheet.png")
}

pub fn animation_path(out: &Path, job: &str) -> PathBuf {
    out.join("previews").join(format!("{job}.png"))
}

/// The frame's file as 8-bit sRGB.
fn read_rgb8(out: &Path, e: &Entry) -> Result<RgbImage> {
    let path = out.join(&e.spec.file);
    if e.spec.settings.format == "exr" {
        let (w, h, px, _) = crate::output::read_image(&path)?;
        let op = Tonemap::parse(&e.resolved.tonemap).unwrap_or(Tonemap::Aces);
        let rgb = crate::resolve::resolve_linear(&px, e.resolved.exposure, op);
        RgbImage::from_raw(w, h, rgb).ok_or_else(|| Error::file(&path, "EXR size mismatch"))
    } else {
        let img = image::open(&path)
            .map_err(|err| Error::file(&path, format!("cannot read image: {err}")))?;
        Ok(img.to_rgb8())
    }
}

/// `img` scaled to fit `w_box × h_box` (never enlarged).
fn fit(img: &RgbImage, w_box: u32, h_box: u32) -> RgbImage {
    let s = (w_box as f64 / img.width() as f64)
        .min(h_box as f64 / img.height() as f64)
        .min(1.0);
    let w = ((img.width() as f64 * s).round() as u32).max(1);
    let h = ((img.height() as f64 * s).round() as u32).max(1);
    if (w, h) == img.dimensions() {
        return img.clone();
    }
    image::imageops::resize(img, w, h, FilterType::Triangle)
}

/// Compose the contact sheet of `thumbs` (in order, 12 to a row) as PNG bytes.
fn contact_sheet(out: &Path, thumbs: &[RgbImage]) -> Result<Vec<u8>> {
    let cell_w = thumbs.iter().map(|t| t.width()).max().unwrap_or(1);
    let cell_h = thumbs.iter().map(|t| t.height()).max().unwrap_or(1);
    let gap = 2;
    let cols = thumbs.len().clamp(1, SHEET_COLUMNS) as u32;
    let rows = thumbs.len().div_ceil(cols as usize).max(1) as u32;
    let (w, h) = (
        cols * cell_w + (cols + 1) * gap,
        rows * cell_h + (rows + 1) * gap,
    );
    let mut sheet = RgbImage::from_pixel(w, h, image::Rgb([24, 24, 24]));
    for (i, t) in thumbs.iter().enumerate() {
        let (c, r) = (i as u32 % cols, i as u32 / cols);
        let x = gap + c * (cell_w + gap) + (cell_w - t.width()) / 2;
        let y = gap + r * (cell_h + gap) + (cell_h - t.height()) / 2;
        image::imageops::replace(&mut sheet, t, x as i64, y as i64);
    }
    crate::output::encode_png_rgb8(&sheet_path(out), w, h, sheet.as_raw())
}

/// Positions `i * n / max` (all of `0..n` when `n <= max`): an even pick, in order.
fn picks(n: usize, max: usize) -> BTreeSet<usize> {
    if n <= max {
        (0..n).collect()
    } else {
        (0..max).map(|i| i * n / max).collect()
    }
}

/// An animated PNG being encoded into a buffer.
struct Apng<'a> {
    writer: png::Writer<&'a mut Vec<u8>>,
    size: (u32, u32),
}

impl<'a> Apng<'a> {
    fn new(
        sink: &'a mut Vec<u8>,
        size: (u32, u32),
        frames: u32,
    ) -> Result<Self, png::EncodingError> {
        let mut enc = png::Encoder::new(sink, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        // fdeflate: the default (miniz) took 60% of a 120-frame preview's time.
        enc.set_compression(png::Compression::Fast);
        enc.set_animated(frames, 0)?;
        enc.set_frame_delay(1, ANIMATION_FPS)?;
        Ok(Apng {
            writer: enc.write_header()?,
            size,
        })
    }

    /// Add a frame (resized to the first frame's size if it differs).
    fn add(&mut self, img: &RgbImage) -> Result<(), png::EncodingError> {
        let (w, h) = self.size;
        if img.dimensions() == (w, h) {
            self.writer.write_image_data(img.as_raw())
        } else {
            let img = image::imageops::resize(img, w, h, FilterType::Triangle);
            self.writer.write_image_data(img.as_raw())
        }
    }
}

/// Thumbnails of one job's entries: the contact-sheet ones pushed to `thumbs` (for the
/// entries whose batch position is in `on_sheet`; the job starts at position `first`), and,
/// when `animate`, its animation encoded into `apng_bytes`. Returns whether it animated.
fn job_previews(
    out: &Path,
    entries: &[Entry],
    first: usize,
    on_sheet: &BTreeSet<usize>,
    animate: bool,
    thumbs: &mut Vec<RgbImage>,
    apng_bytes: &mut Vec<u8>,
) -> Result<bool> {
    let path = animation_path(out, &entries[0].spec.job);
    let png_err = |e: png::EncodingError| Error::file(&path, format!("cannot encode APNG: {e}"));
    let in_animation = if animate {
        picks(entries.len(), ANIMATION_MAX)
    } else {
        BTreeSet::new()
    };
    let mut sink = Some(apng_bytes);
    let mut apng: Option<Apng> = None;
    for (k, e) in entries.iter().enumerate() {
        let (sheet, anim) = (on_sheet.contains(&(first + k)), in_animation.contains(&k));
        if !sheet && !anim {
            continue;
        }
        let full = read_rgb8(out, e)?;
        let small = anim.then(|| fit(&full, ANIMATION_BOX, ANIMATION_BOX));
        if let Some(img) = &small {
            let a = match &mut apng {
                Some(a) => a,
                None => {
                    let buf = sink.take().expect("one animation per job");
                    let a = Apng::new(buf, img.dimensions(), in_animation.len() as u32);
                    apng.insert(a.map_err(png_err)?)
                }
            };
            a.add(img).map_err(png_err)?;
        }
        if sheet {
            let src = small.as_ref().unwrap_or(&full);
            thumbs.push(fit(src, SHEET_THUMB, SHEET_THUMB));
        }
    }
    match apng {
        Some(a) => a.writer.finish().map_err(png_err).map(|()| true),
        None => Ok(false),
    }
}

/// Write the contact sheet and the animations of the jobs named in `animated`. Each frame
/// file is decoded once: its animation thumbnail is made from it, and its contact-sheet
/// thumbnail from that; an animation is encoded as its frames come (never all in memory).
pub fn write(out: &Path, manifest: &Manifest, animated: &[&str]) -> Result<Written> {
    let mut written = Written::default();
    let frames = &manifest.frames;
    if frames.is_empty() {
        return Ok(written);
    }
    let on_sheet = picks(frames.len(), SHEET_MAX);
    let mut thumbs = Vec::with_capacity(on_sheet.len());
    let mut start = 0;
    while start < frames.len() {
        // The entries of one job are consecutive (the manifest is in batch order).
        let job = frames[start].spec.job.as_str();
        let n = frames[start..]
            .iter()
            .take_while(|e| e.spec.job == job)
            .count();
        let entries = &frames[start..start + n];
        let animate = animated.contains(&job) && n >= 2;
        let mut bytes = Vec::new();
        if job_previews(
            out,
            entries,
            start,
            &on_sheet,
            animate,
            &mut thumbs,
            &mut bytes,
        )? {
            let path = animation_path(out, job);
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)
                    .map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
            }
            crate::output::write_atomic(&path, &bytes)?;
            written.animations.push(path);
        }
        start += n;
    }
    let sheet = sheet_path(out);
    crate::output::write_atomic(&sheet, &contact_sheet(out, &thumbs)?)?;
    written.sheet = Some(sheet);
    Ok(written)
}
