//! Loading equirectangular environment maps: OpenEXR (`exr`) and Radiance `.hdr` (`image`).
//!
//! Takes: a scene's [`Environment`] (a uniform colour or a map path). Produces: an [`EnvMap`]
//! of finite, non-negative linear radiance with `intensity` applied and `rotation_y` set (in
//! radians), plus warnings for whatever was repaired.
//!
//! Why this way: the files are read as bytes through [`crate::assets::read`], so built-in maps
//! embedded in the binary load the same way as files on disk, and the same bytes are hashed
//! for the on-disk IBL cache ([`super::cache`]). The header is checked (size, zero or absurd
//! dimensions) before any pixel buffer is allocated. Real HDRIs carry negative texels from
//! lossy source compression (the shared `esplanade` reached −3890 next to its sun; the
//! bundled copies in assets/env were cleaned once by `examples/clean_env_maps.rs`, the same
//! rule, so they load without a warning): negative values become 0 and NaN/±Inf become 0, and
//! the count is reported as
//! `"<file>: replaced N negative and M non-finite texels with 0"`. A texel is counted once, as
//! non-finite if any channel is non-finite, else as negative if any channel is negative.
//! Decoder failures (missing file, truncated or garbage data, no RGB channels) are one-line
//! [`Error::File`]s naming the file; a decoder panic on malformed data is caught and turned
//! into such an error too, so bad input never aborts the renderer.

use super::EnvMap;
use crate::error::{Error, Result};
use crate::scene::{EnvSource, Environment};
use exr::prelude::traits::{ReadChannels as _, ReadLayers as _};
use glam::Vec3;
use std::borrow::Cow;
use std::io::Cursor;
use std::path::Path;

/// Largest accepted map side and texel count (16384 × 8192): refused before allocating.
pub const MAX_SIDE: usize = 16384;
pub const MAX_TEXELS: usize = 16384 * 8192;

/// Load the scene's environment: a map file or a uniform colour, intensity applied.
pub fn load_environment(env: &Environment) -> Result<(EnvMap, Vec<String>)> {
    load_with_bytes(env).map(|(m, w, _)| (m, w))
}

/// A cleaned map, its warnings and the file's bytes (`None` for a colour).
pub type Loaded = (EnvMap, Vec<String>, Option<Cow<'static, [u8]>>);

/// [`load_environment`], also returning the file's bytes (the cache key hashes them);
/// `None` for a uniform colour.
pub fn load_with_bytes(env: &Environment) -> Result<Loaded> {
    if !env.intensity.is_finite() || env.intensity < 0.0 {
        return Err(Error::invalid(format!(
            "environment intensity = {} must be finite and >= 0",
            env.intensity
        )));
    }
    if !env.rotation_y.is_finite() {
        return Err(Error::invalid("environment rotation_y must be finite"));
    }
    match &env.source {
        EnvSource::Color(c) => {
            let c = clean_color(*c * env.intensity);
            let mut map = EnvMap::uniform(c);
            map.rotation_y = env.rotation_y.to_radians();
            Ok((map, Vec::new(), None))
        }
        EnvSource::Map(path) => {
            let bytes = crate::assets::read(path)?;
            let (mut map, warnings) = decode_map(path, &bytes, env.intensity)?;
            map.rotation_y = env.rotation_y.to_radians();
            Ok((map, warnings, Some(bytes)))
        }
    }
}

fn clean_color(c: Vec3) -> Vec3 {
    let f = |x: f32| if x.is_finite() { x.max(0.0) } else { 0.0 };
    Vec3::new(f(c.x), f(c.y), f(c.z))
}

/// Decode a map from bytes (EXR or Radiance HDR, told apart by the magic number), clean it
/// and scale it by `intensity`. `path` only names the file in errors and warnings.
pub fn decode_map(path: &Path, bytes: &[u8], intensity: f32) -> Result<(EnvMap, Vec<String>)> {
    let (width, height, raw) = if bytes.starts_with(&[0x76, 0x2f, 0x31, 0x01]) {
        decode_exr(path, bytes)?
    } else if bytes.starts_with(b"#?") {
        decode_hdr(path, bytes)?
    } else if bytes.is_empty() {
        return Err(Error::file(
            path,
            "empty file, expected an OpenEXR or Radiance HDR map",
        ));
    } else {
        return Err(Error::file(
            path,
            "not an OpenEXR or Radiance HDR file (unknown magic number)",
        ));
    };
    if raw.len() != width * height {
        return Err(Error::file(
            path,
            format!("decoded {} texels, expected {width}x{height}", raw.len()),
        ));
    }
    let (texels, negative, non_finite) = clean(raw, intensity);
    let mut warnings = Vec::new();
    if negative + non_finite > 0 {
        warnings.push(format!(
            "{}: replaced {negative} negative and {non_finite} non-finite texels with 0",
            path.display()
        ));
    }
    Ok((
        EnvMap {
            width,
            height,
            texels,
            rotation_y: 0.0,
        },
        warnings,
    ))
}

/// Replace negative and non-finite texels by 0 (whole texel counted once) and scale.
/// Returns (texels, negative count, non-finite count).
pub fn clean(raw: Vec<[f32; 3]>, intensity: f32) -> (Vec<Vec3>, usize, usize) {
    let (mut negative, mut non_finite) = (0, 0);
    let texels = raw
        .into_iter()
        .map(|c| {
            if c.iter().any(|x| !x.is_finite()) {
                non_finite += 1;
            } else if c.iter().any(|x| *x < 0.0) {
                negative += 1;
            }
            let f = |x: f32| {
                if x.is_finite() && x > 0.0 {
                    x * intensity
                } else {
                    0.0
                }
            };
            // `x * intensity` may overflow to +Inf for absurd intensities: clamp to f32::MAX.
            Vec3::new(f(c[0]), f(c[1]), f(c[2])).min(Vec3::splat(f32::MAX))
        })
        .collect();
    (texels, negative, non_finite)
}

fn check_size(path: &Path, w: usize, h: usize) -> Result<()> {
    if w == 0 || h == 0 {
        return Err(Error::file(path, format!("map has zero size ({w}x{h})")));
    }
    if w > MAX_SIDE || h > MAX_SIDE || w.saturating_mul(h) > MAX_TEXELS {
        return Err(Error::file(
            path,
            format!(
                "map size {w}x{h} is too large (at most {MAX_SIDE} per side, {MAX_TEXELS} texels)"
            ),
        ));
    }
    Ok(())
}

/// Run a decoder, turning a panic inside it (malformed data) into an error naming the file.
fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => Err(Error::file(
            path,
            "malformed image data (the decoder failed)",
        )),
    }
}

type Raw = (usize, usize, Vec<[f32; 3]>);

fn decode_exr(path: &Path, bytes: &[u8]) -> Result<Raw> {
    guarded(path, || {
        let meta = exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false)
            .map_err(|e| Error::file(path, format!("invalid OpenEXR header: {e}")))?;
        let header = meta
            .headers
            .first()
            .ok_or_else(|| Error::file(path, "OpenEXR file has no layers"))?;
        let size = header.layer_size;
        check_size(path, size.width(), size.height())?;
        let image = exr::prelude::read()
            .no_deep_data()
            .largest_resolution_level()
            .rgb_channels(
                |res, _| (res.width(), vec![[0.0f32; 3]; res.width() * res.height()]),
                |px: &mut (usize, Vec<[f32; 3]>), pos, (r, g, b): (f32, f32, f32)| {
                    px.1[pos.y() * px.0 + pos.x()] = [r, g, b];
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
            .map_err(|e| Error::file(path, format!("cannot decode OpenEXR: {e}")))?;
        let res = image.layer_data.size;
        check_size(path, res.width(), res.height())?;
        let (_, px) = image.layer_data.channel_data.pixels;
        Ok((res.width(), res.height(), px))
    })
}

fn decode_hdr(path: &Path, bytes: &[u8]) -> Result<Raw> {
    use image::ImageDecoder;
    guarded(path, || {
        let dec = image::codecs::hdr::HdrDecoder::new(Cursor::new(bytes))
            .map_err(|e| Error::file(path, format!("invalid Radiance HDR header: {e}")))?;
        let (w, h) = dec.dimensions();
        check_size(path, w as usize, h as usize)?;
        let img = image::DynamicImage::from_decoder(dec)
            .map_err(|e| Error::file(path, format!("cannot decode Radiance HDR: {e}")))?
            .into_rgb32f();
        let px = img.pixels().map(|p| p.0).collect();
        Ok((w as usize, h as usize, px))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clean_counts_each_texel_once() {
        let raw = vec![
            [1.0, -2.0, -3.0],
            [f32::NAN, -1.0, 0.0],
            [f32::INFINITY, 1.0, 1.0],
            [0.5, 0.5, 0.5],
        ];
        let (t, neg, nf) = clean(raw, 2.0);
        assert_eq!((neg, nf), (1, 2));
        assert_eq!(
            t,
            vec![
                Vec3::new(2.0, 0.0, 0.0),
                Vec3::ZERO,
                Vec3::new(0.0, 2.0, 2.0),
                Vec3::ONE
            ]
        );
    }

    #[test]
    fn garbage_is_an_error_naming_the_file() {
        let p = Path::new("x/bad.exr");
        for bytes in [
            &b""[..],
            b"hello",
            &[0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0, 1, 2, 3],
        ] {
            let e = decode_map(p, bytes, 1.0).unwrap_err().to_string();
            assert!(e.starts_with("x/bad.exr: ") && !e.contains('\n'), "{e}");
        }
    }
}
