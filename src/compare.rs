//! Image metrics: how far a test image is from a reference, in the units that matter.
//!
//! Takes: two linear HDR RGB images of the same size (row-major, top row first). Produces:
//! [`Metrics`] and the per-pixel FLIP error map, which [`heatmap_png`] turns into a picture.
//!
//! Definitions (stated once, used by every report):
//! - RMSE over all 3·W·H linear channel values.
//! - PSNR = 20 log10(peak / RMSE), peak = the largest channel value of the *reference*
//!   (1.0 if the reference is black); +∞ for identical images (`null` in JSON).
//! - relMSE = mean over channels of (t − r)² / (r² + ε), ε = 1e-2.
//! - FLIP: LDR-FLIP (Andersson et al. 2020) through the `nv-flip` crate (NVIDIA's C++
//!   implementation), at its default 67 pixels per degree, on both images tone mapped
//!   identically: exposure 0 (scale 1), Narkowicz's ACES fit, sRGB encoded, quantised to
//!   8 bits. Mean and percentiles (p50, p95, p99, nearest rank, unweighted) come from the
//!   error map.
//!
//! Non-finite values in either image are refused: a NaN pixel is a bug to report, not a
//! number to average.

use crate::error::{Error, Result};
use crate::output::linear_to_srgb;
use glam::Vec3;
use std::path::Path;

/// ε in relMSE's denominator r² + ε.
pub const RELMSE_EPS: f64 = 1e-2;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics {
    pub rmse: f64,
    /// dB, peak = max channel of the reference (1.0 for a black reference).
    pub psnr: f64,
    pub relmse: f64,
    pub flip_mean: f64,
    pub flip_p50: f64,
    pub flip_p95: f64,
    pub flip_p99: f64,
}

fn json_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.6e}")
    } else {
        "null".into()
    }
}

impl Metrics {
    /// One JSON object; PSNR of identical images (+∞) is written as `null`.
    pub fn to_json(&self) -> String {
        format!(
            "{{\"rmse\": {}, \"psnr\": {}, \"relmse\": {}, \"flip_mean\": {}, \"flip_p50\": {}, \"flip_p95\": {}, \"flip_p99\": {}}}",
            json_num(self.rmse),
            json_num(self.psnr),
            json_num(self.relmse),
            json_num(self.flip_mean),
            json_num(self.flip_p50),
            json_num(self.flip_p95),
            json_num(self.flip_p99)
        )
    }

    /// A short human-readable report.
    pub fn report(&self) -> String {
        format!(
            "RMSE {:.5}  PSNR {:.2} dB  relMSE {:.5}  FLIP mean {:.4} (p50 {:.4}, p95 {:.4}, p99 {:.4})",
            self.rmse,
            self.psnr,
            self.relmse,
            self.flip_mean,
            self.flip_p50,
            self.flip_p95,
            self.flip_p99
        )
    }
}

/// Narkowicz 2015 ACES filmic fit, per channel, on linear input; output in [0, 1].
#[inline]
pub fn aces(x: f32) -> f32 {
    let x = x.max(0.0);
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

/// The LDR image FLIP sees: ACES, sRGB, 8 bits.
pub fn tonemap_srgb8(img: &[Vec3]) -> Vec<u8> {
    img.iter()
        .flat_map(|c| [c.x, c.y, c.z])
        .map(|x| (linear_to_srgb(aces(x)) * 255.0 + 0.5).clamp(0.0, 255.0) as u8)
        .collect()
}

fn check(what: &str, img: &[Vec3], width: u32, height: u32) -> Result<()> {
    let n = width as usize * height as usize;
    if width == 0 || height == 0 {
        return Err(Error::invalid(format!(
            "compare: image size {width}x{height} is empty"
        )));
    }
    if img.len() != n {
        return Err(Error::invalid(format!(
            "compare: the {what} has {} pixels, not {width}x{height} = {n} (images differ in size)",
            img.len()
        )));
    }
    if let Some(i) = img.iter().position(|c| !c.is_finite()) {
        return Err(Error::invalid(format!(
            "compare: the {what} has a non-finite value at pixel ({}, {})",
            i % width as usize,
            i / width as usize
        )));
    }
    Ok(())
}

/// Compare `test` against `reference`. Errors when either does not hold width×height finite
/// pixels.
pub fn compare(
    reference: &[Vec3],
    test: &[Vec3],
    width: u32,
    height: u32,
) -> Result<(Metrics, Vec<f32>)> {
    check("reference", reference, width, height)?;
    check("test image", test, width, height)?;
    let (mut se, mut rel) = (0.0f64, 0.0f64);
    let mut peak = 0.0f64;
    for (r, t) in reference.iter().zip(test) {
        for c in 0..3 {
            let (r, t) = (r[c] as f64, t[c] as f64);
            let d = t - r;
            se += d * d;
            rel += d * d / (r * r + RELMSE_EPS);
            peak = peak.max(r);
        }
    }
    let n = 3.0 * reference.len() as f64;
    let rmse = (se / n).sqrt();
    let peak = if peak > 0.0 { peak } else { 1.0 };
    let psnr = if rmse > 0.0 {
        20.0 * (peak / rmse).log10()
    } else {
        f64::INFINITY
    };

    let ref8 = nv_flip::FlipImageRgb8::with_data(width, height, &tonemap_srgb8(reference));
    let test8 = nv_flip::FlipImageRgb8::with_data(width, height, &tonemap_srgb8(test));
    let map = nv_flip::flip(ref8, test8, nv_flip::DEFAULT_PIXELS_PER_DEGREE).to_vec();
    let flip_mean = map.iter().map(|&e| e as f64).sum::<f64>() / map.len() as f64;
    let mut sorted = map.clone();
    sorted.sort_by(f32::total_cmp);
    let pct = |p: f64| {
        let k = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
        sorted[k] as f64
    };
    let m = Metrics {
        rmse,
        psnr,
        relmse: rel / n,
        flip_mean,
        flip_p50: pct(0.5),
        flip_p95: pct(0.95),
        flip_p99: pct(0.99),
    };
    Ok((m, map))
}

/// Read two image files (EXR, PNG or HDR; see [`crate::output::read_image`]) and compare
/// them. Returns the metrics, the FLIP map and its size.
pub fn compare_files(reference: &Path, test: &Path) -> Result<(Metrics, Vec<f32>, u32, u32)> {
    let (rw, rh, r, _) = crate::output::read_image(reference)?;
    let (tw, th, t, _) = crate::output::read_image(test)?;
    if (rw, rh) != (tw, th) {
        return Err(Error::file(
            test,
            format!(
                "is {tw}x{th} but the reference {} is {rw}x{rh}",
                reference.display()
            ),
        ));
    }
    let (m, map) = compare(&r, &t, rw, rh)?;
    Ok((m, map, rw, rh))
}

/// Write an error map in [0, 1] as a PNG through the magma colour map (FLIP's own LUT).
pub fn heatmap_png(
    path: impl AsRef<Path>,
    error_map: &[f32],
    width: u32,
    height: u32,
) -> Result<()> {
    let path = path.as_ref();
    if width == 0 || height == 0 || error_map.len() != width as usize * height as usize {
        return Err(Error::file(
            path,
            format!(
                "error map has {} values, not {width}x{height}",
                error_map.len()
            ),
        ));
    }
    let clean: Vec<f32> = error_map
        .iter()
        .map(|&e| {
            if e.is_finite() {
                e.clamp(0.0, 1.0)
            } else {
                1.0
            }
        })
        .collect();
    let img = nv_flip::FlipImageFloat::with_data(width, height, &clean);
    let rgb = img.apply_color_lut(&nv_flip::magma_lut()).to_vec();
    crate::output::write_png_rgb8(path, width, height, &rgb)
}
