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

/// Evenly pick at most `max` of `items`, keeping their order.
fn sample<T>(items: &[T], max: usize) -> Vec<&T> {
    if items.len() <= max {
        return items.iter().collect();
    }
    (0..max).map(|i| &items[i * items.len() / max]).collect()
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
    image::imageops::resize(img, w, h, image::imageops::FilterType::Triangle)
}

/// The contact sheet of `entries` as PNG bytes.
pub fn contact_sheet(out: &Path, entries: &[Entry]) -> Result<Vec<u8>> {
    let picked = sample(entries, SHEET_MAX);
    let mut thumbs = Vec::with_capacity(picked.len());
    for e in &picked {
        thumbs.push(fit(&read_rgb8(out, e)?, SHEET_THUMB, SHEET_THUMB));
    }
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

/// An animated PNG of `entries` (all frames the size of the first) as bytes.
pub fn animation(out: &Path, entries: &[Entry]) -> Result<Vec<u8>> {
    let picked = sample(entries, ANIMATION_MAX);
    let first = fit(&read_rgb8(out, picked[0])?, ANIMATION_BOX, ANIMATION_BOX);
    let (w, h) = first.dimensions();
    let target = animation_path(out, &picked[0].spec.job);
    let png_err = |e: png::EncodingError| Error::file(&target, format!("cannot encode APNG: {e}"));
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_animated(picked.len() as u32, 0).map_err(png_err)?;
        enc.set_frame_delay(1, ANIMATION_FPS).map_err(png_err)?;
        let mut writer = enc.write_header().map_err(png_err)?;
        writer.write_image_data(first.as_raw()).map_err(png_err)?;
        for e in &picked[1..] {
            let mut img = fit(&read_rgb8(out, e)?, ANIMATION_BOX, ANIMATION_BOX);
            if img.dimensions() != (w, h) {
                img = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
            }
            writer.write_image_data(img.as_raw()).map_err(png_err)?;
        }
        writer.finish().map_err(png_err)?;
    }
    Ok(bytes)
}

/// Write the contact sheet and the animations of the jobs named in `animated`.
pub fn write(out: &Path, manifest: &Manifest, animated: &[&str]) -> Result<Written> {
    let mut written = Written::default();
    if manifest.frames.is_empty() {
        return Ok(written);
    }
    let sheet = sheet_path(out);
    crate::output::write_atomic(&sheet, &contact_sheet(out, &manifest.frames)?)?;
    written.sheet = Some(sheet);
    for job in animated {
        let entries: Vec<Entry> = manifest
            .frames
            .iter()
            .filter(|e| e.spec.job == *job)
            .cloned()
            .collect();
        if entries.len() < 2 {
            continue;
        }
        let path = animation_path(out, job);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|e| Error::file(dir, format!("cannot create: {e}")))?;
        }
        crate::output::write_atomic(&path, &animation(out, &entries)?)?;
        written.animations.push(path);
    }
    Ok(written)
}
