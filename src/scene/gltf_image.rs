//! Texture images in the formats web pipelines write: `EXT_texture_webp` (WebP, lossy and
//! lossless) and `KHR_texture_basisu` (KTX2 containers), beside the PNG and JPEG that the
//! `gltf` crate decodes itself.
//!
//! Takes: a glTF texture (its core `source` and its extensions' `source`), an image's
//! bytes (a buffer view, a relative file URI or a base64 data URI). Produces: which image a
//! texture reads (and the core image to fall back on), and decoded texels as the same
//! `gltf::image::Data` the crate gives for PNG, so `add_image` in `gltf.rs` takes every
//! format alike.
//!
//! Choice of image: the extension's `source` wins over the core `source` (a reader that
//! knows the extension uses it; the core one is the fallback for readers that do not).
//! WebP before KTX2 when a texture names both, since every WebP decodes here. A texture
//! whose extension is required may have no core `source`; [`fill_sources`] gives it the
//! extension's before the crate's validation, which would refuse it.
//!
//! Decoders: WebP through the `image` crate's `webp` feature (`image-webp`, pure Rust,
//! lossy VP8 and lossless VP8L, alpha); KTX2 through `ktx2` (container parsing: header,
//! level index, data format descriptor) with the texels read here: level 0 of a 2D,
//! single-layer, single-face texture, either no supercompression in the plain 8-bit
//! formats R8, R8G8, R8G8B8, R8G8B8A8 (UNORM or SRGB; the texture slot decides the colour
//! space, as it does for PNG), or Basis Universal ETC1S in BasisLZ (supercompression
//! scheme 1) through our own transcoder, [`super::basis`] (RGB8, or RGBA8 with an alpha
//! slice), or Basis Universal UASTC LDR 4×4, uncompressed or Zstandard (scheme 2), through
//! the `basisu` crate behind [`basis::decode_uastc`] (RGB8, or RGBA8 when the DFD names
//! alpha); both texel-identical to basisu 1.16.3's own decoding on the test files. Mip
//! levels in the file are not read: the texture set builds its own from level 0.
//!
//! Refused with one line naming the image and the format: supercompressed plain levels
//! (Zstandard, ZLIB), UASTC with ZLIB, block-compressed and other vkFormats, cube maps,
//! arrays and 3D textures, two-channel ETC1S (RRR + GGG slices).
//! When such an image has a core fallback, the fallback is used with a warning instead.

use super::basis;
use gltf::json::Root;
use std::path::Path;

/// `EXT_texture_webp`, as in `extensionsRequired`.
pub const WEBP: &str = "EXT_texture_webp";
/// `KHR_texture_basisu`, as in `extensionsRequired`.
pub const BASISU: &str = "KHR_texture_basisu";

/// Why an image did not decode: `Unsupported` (a format refused on purpose, where a
/// texture's fallback image may serve) or `Broken` (bad data: always an error).
#[derive(Debug)]
pub enum Failure {
    Unsupported(String),
    Broken(String),
}

impl Failure {
    pub fn message(self) -> String {
        match self {
            Failure::Unsupported(m) | Failure::Broken(m) => m,
        }
    }
}

/// The image index an extension of texture JSON names as its `source`: `Ok(None)` when
/// the extension is absent, an error when its `source` is not an image of the file.
fn ext_source(
    tex: Option<&serde_json::Map<String, serde_json::Value>>,
    ext: &str,
    images: usize,
) -> Result<Option<usize>, String> {
    let Some(v) = tex.and_then(|m| m.get(ext)) else {
        return Ok(None);
    };
    match v.get("source") {
        None => Ok(None),
        Some(s) => match s.as_u64() {
            Some(i) if (i as usize) < images => Ok(Some(i as usize)),
            _ => Err(format!(
                "{ext} source {s} is not an image index (the file has {images} images)"
            )),
        },
    }
}

/// Check every texture's extension `source` and give a texture that has only an
/// extension image (allowed when the extension is required) that image as its core
/// `source`, so the crate's validation accepts it.
pub fn fill_sources(json: &mut Root) -> Result<(), String> {
    let images = json.images.len();
    for (i, t) in json.textures.iter_mut().enumerate() {
        let ext = t.extensions.as_ref().map(|e| &e.others);
        let webp = ext_source(ext, WEBP, images).map_err(|m| format!("texture {i}: {m}"))?;
        let basisu = ext_source(ext, BASISU, images).map_err(|m| format!("texture {i}: {m}"))?;
        if t.source.value() == u32::MAX as usize
            && let Some(s) = webp.or(basisu)
        {
            t.source = gltf::json::Index::new(s as u32);
        }
    }
    Ok(())
}

/// The image a texture reads and, when it differs, the core image to fall back on.
pub fn texture_images<'a>(
    tex: &gltf::Texture<'a>,
    doc: &'a gltf::Document,
) -> (gltf::Image<'a>, Option<gltf::Image<'a>>) {
    let core = tex.source();
    let n = doc.images().len();
    let ext = tex.extensions();
    // Indices were checked by `fill_sources`.
    let chosen = ext_source(ext, WEBP, n)
        .ok()
        .flatten()
        .or_else(|| ext_source(ext, BASISU, n).ok().flatten());
    match chosen.and_then(|i| doc.images().nth(i)) {
        Some(img) if img.index() != core.index() => (img, Some(core)),
        Some(img) => (img, None),
        None => (core, None),
    }
}

/// What an image's source says its format is.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Kind {
    Webp,
    Ktx2,
    /// PNG, JPEG or unknown: the `gltf` crate's decoder.
    Other,
}

fn kind_of(mime: Option<&str>, uri: Option<&str>) -> Kind {
    let by_mime = match mime {
        Some("image/webp") => Some(Kind::Webp),
        Some("image/ktx2") => Some(Kind::Ktx2),
        Some(_) => Some(Kind::Other),
        None => None,
    };
    by_mime.unwrap_or_else(|| {
        let ext = uri
            .and_then(|u| u.rsplit('.').next())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("webp") => Kind::Webp,
            Some("ktx2") => Kind::Ktx2,
            _ => Kind::Other,
        }
    })
}

/// Decode one glTF image if it is WebP or KTX2 (by MIME type, a data URI's type or the
/// file name); `Ok(None)` for the rest (PNG, JPEG), which `gltf.rs` gives the `gltf` crate
/// as before.
pub fn decode(
    image: &gltf::Image,
    base: &Path,
    buffers: &[gltf::buffer::Data],
) -> Result<Option<gltf::image::Data>, Failure> {
    let (kind, bytes) = match image.source() {
        gltf::image::Source::View { view, mime_type } => {
            let kind = kind_of(Some(mime_type), None);
            let bytes = buffers.get(view.buffer().index()).and_then(|b| {
                let end = view.offset().checked_add(view.length())?;
                b.get(view.offset()..end)
            });
            match (kind, bytes) {
                (Kind::Other, _) => (kind, None),
                (_, Some(b)) => (kind, Some(std::borrow::Cow::Borrowed(b))),
                (_, None) => {
                    return Err(Failure::Broken(
                        "its buffer view runs past the end of its buffer".into(),
                    ));
                }
            }
        }
        gltf::image::Source::Uri { uri, mime_type } => {
            if let Some(rest) = uri.strip_prefix("data:") {
                let (head, payload) = rest.split_once(',').unwrap_or((rest, ""));
                let data_mime = head.split(';').next().filter(|m| !m.is_empty());
                let kind = kind_of(data_mime.or(mime_type), None);
                if kind == Kind::Other {
                    (kind, None)
                } else if !head.ends_with(";base64") {
                    return Err(Failure::Broken("data URI is not base64".into()));
                } else {
                    let b = base64_decode(payload)
                        .ok_or_else(|| Failure::Broken("data URI holds invalid base64".into()))?;
                    (kind, Some(std::borrow::Cow::Owned(b)))
                }
            } else {
                let kind = kind_of(mime_type, Some(uri));
                if kind == Kind::Other {
                    (kind, None)
                } else {
                    let rel = percent_decode(uri).ok_or_else(|| {
                        Failure::Broken(format!("URI '{uri}' is not valid percent-encoded UTF-8"))
                    })?;
                    let p = base.join(rel);
                    let b = std::fs::read(&p).map_err(|e| {
                        Failure::Broken(format!("cannot read {}: {e}", p.display()))
                    })?;
                    (kind, Some(std::borrow::Cow::Owned(b)))
                }
            }
        }
    };
    match (kind, bytes) {
        (Kind::Webp, Some(b)) => decode_webp(&b).map(Some),
        (Kind::Ktx2, Some(b)) => decode_ktx2(&b).map(Some),
        _ => Ok(None),
    }
}

/// Base64 (standard alphabet, `=` padding optional) to bytes; `None` on a bad character.
fn base64_decode(s: &str) -> Option<Vec<u8>> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let s = s.trim_end_matches('=').as_bytes();
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for &c in s {
        acc = (acc << 6) | val(c)?;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

/// `%XX` escapes decoded (a `%` without two hex digits kept as it is); `None` when the
/// result is not UTF-8.
pub fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = (b[i] == b'%')
            .then(|| b.get(i + 1..i + 3))
            .flatten()
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u8::from_str_radix(h, 16).ok());
        match hex {
            Some(v) => {
                out.push(v);
                i += 3;
            }
            None => {
                out.push(b[i]);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

/// A decoded `image` crate picture as glTF image data (8-bit grey, grey + alpha, RGB,
/// RGBA kept as they are; anything else converted to RGBA8).
fn from_dynamic(img: image::DynamicImage) -> gltf::image::Data {
    use gltf::image::Format as F;
    use image::DynamicImage as D;
    let (width, height) = (img.width(), img.height());
    let (format, pixels) = match img {
        D::ImageLuma8(b) => (F::R8, b.into_raw()),
        D::ImageLumaA8(b) => (F::R8G8, b.into_raw()),
        D::ImageRgb8(b) => (F::R8G8B8, b.into_raw()),
        D::ImageRgba8(b) => (F::R8G8B8A8, b.into_raw()),
        other => (F::R8G8B8A8, other.to_rgba8().into_raw()),
    };
    gltf::image::Data {
        pixels,
        format,
        width,
        height,
    }
}

/// One line of a decoder's error text.
pub(super) use super::basis::one_line;

fn decode_webp(bytes: &[u8]) -> Result<gltf::image::Data, Failure> {
    let mut reader =
        image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::WebP);
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(crate::texture::MAX_TEXTURE_DIM);
    limits.max_image_height = Some(crate::texture::MAX_TEXTURE_DIM);
    reader.limits(limits);
    let img = reader
        .decode()
        .map_err(|e| Failure::Broken(one_line(format!("WebP does not decode: {e}"))))?;
    Ok(from_dynamic(img))
}

/// The vkFormats read: (format, channels, name for messages).
const KTX2_FORMATS: &[(ktx2::Format, usize, &str)] = &[
    (ktx2::Format::R8_UNORM, 1, "R8_UNORM"),
    (ktx2::Format::R8_SRGB, 1, "R8_SRGB"),
    (ktx2::Format::R8G8_UNORM, 2, "R8G8_UNORM"),
    (ktx2::Format::R8G8_SRGB, 2, "R8G8_SRGB"),
    (ktx2::Format::R8G8B8_UNORM, 3, "R8G8B8_UNORM"),
    (ktx2::Format::R8G8B8_SRGB, 3, "R8G8B8_SRGB"),
    (ktx2::Format::R8G8B8A8_UNORM, 4, "R8G8B8A8_UNORM"),
    (ktx2::Format::R8G8B8A8_SRGB, 4, "R8G8B8A8_SRGB"),
];

/// Level 0 of a KTX2 file's bytes as texels (public for `examples/ktx2_decode.rs` and the
/// tests, which decode bare `.ktx2` files).
pub fn decode_ktx2(bytes: &[u8]) -> Result<gltf::image::Data, Failure> {
    use gltf::image::Format as F;
    use ktx2::SupercompressionScheme as S;
    let unsupported = |m: String| Failure::Unsupported(format!("KTX2 {m}"));
    let r = ktx2::Reader::new(bytes)
        .map_err(|e| Failure::Broken(format!("not a valid KTX2 file ({e})")))?;
    let h = r.header();
    if h.supercompression_scheme == Some(S::BasisLZ) {
        return decode_etc1s(&r);
    }
    let Some(format) = h.format else {
        return if r.color_model() == Some(ktx2::ColorModel::UASTC) {
            decode_uastc(&r)
        } else {
            Err(unsupported(
                "with vkFormat 0 (UNDEFINED) and no Basis payload".into(),
            ))
        };
    };
    let Some(&(_, channels, _)) = KTX2_FORMATS.iter().find(|(f, _, _)| *f == format) else {
        let names: Vec<&str> = KTX2_FORMATS.iter().map(|f| f.2).collect();
        return Err(unsupported(format!(
            "vkFormat {} ({format:?}) is not supported (supported: {})",
            format.value(),
            names.join(", ")
        )));
    };
    match h.supercompression_scheme {
        None => {}
        Some(S::Zstandard) => {
            return Err(unsupported(
                "Zstandard supercompression is not supported".into(),
            ));
        }
        Some(S::ZLIB) => return Err(unsupported("ZLIB supercompression is not supported".into())),
        Some(s) => {
            return Err(unsupported(format!(
                "supercompression scheme {} is not supported",
                s.value()
            )));
        }
    }
    let (w, ht) = check_2d(&h)?;
    let need = w as usize * ht as usize * channels;
    let level = r
        .levels()
        .next()
        .ok_or_else(|| Failure::Broken("KTX2 has no mip level".into()))?;
    if level.data.len() != need {
        return Err(Failure::Broken(format!(
            "KTX2 level 0 holds {} bytes, {w}x{ht} with {channels} channels needs {need}",
            level.data.len()
        )));
    }
    Ok(gltf::image::Data {
        pixels: level.data.to_vec(),
        format: [F::R8, F::R8G8, F::R8G8B8, F::R8G8B8A8][channels - 1],
        width: w,
        height: ht,
    })
}

/// Image 0 of level 0 of a 2D KTX2 side within the texture limits.
fn check_2d(h: &ktx2::Header) -> Result<(u32, u32), Failure> {
    if h.face_count != 1 || h.layer_count > 1 || h.pixel_depth > 1 {
        return Err(Failure::Unsupported(format!(
            "KTX2 {} faces, {} layers, depth {}: only 2D textures are read",
            h.face_count, h.layer_count, h.pixel_depth
        )));
    }
    let (w, ht) = (h.pixel_width, h.pixel_height.max(1));
    if w == 0 || w > crate::texture::MAX_TEXTURE_DIM || ht > crate::texture::MAX_TEXTURE_DIM {
        return Err(Failure::Broken(format!(
            "KTX2 is {w}x{ht}: texture sides must be 1..={}",
            crate::texture::MAX_TEXTURE_DIM
        )));
    }
    Ok((w, ht))
}

/// The channel types of the basic data format descriptor's samples (none without one).
fn dfd_channels<D: AsRef<[u8]>>(r: &ktx2::Reader<D>) -> Vec<u8> {
    r.basic_dfd()
        .map(|d| {
            d.sample_information
                .iter()
                .map(|s| s.channel_type)
                .collect()
        })
        .unwrap_or_default()
}

/// Basis Universal ETC1S in BasisLZ: level 0 through [`basis`]. The DFD's samples say
/// which slices there are: RGB (channel 0) or grey (RRR, 3), then optionally alpha (AAA,
/// 15).
fn decode_etc1s<D: AsRef<[u8]>>(r: &ktx2::Reader<D>) -> Result<gltf::image::Data, Failure> {
    use gltf::image::Format as F;
    let broken = |m: String| Failure::Broken(format!("KTX2 ETC1S (BasisLZ): {m}"));
    let h = r.header();
    let (w, ht) = check_2d(&h)?;
    if r.color_model() != Some(ktx2::ColorModel::ETC1S) {
        return Err(broken(format!(
            "the data format descriptor's colour model is {:?}, not ETC1S",
            r.color_model()
        )));
    }
    let channels = dfd_channels(r);
    let alpha = match channels.as_slice() {
        [0] | [3] => false,
        [0, 15] | [3, 15] => true,
        other => {
            return Err(Failure::Unsupported(format!(
                "KTX2 ETC1S with DFD channels {other:?}: only RGB or grey (0 or 3), optionally with alpha (15), are read"
            )));
        }
    };
    let level = r
        .levels()
        .next()
        .ok_or_else(|| broken("the file has no mip level".into()))?;
    let g = basis::read_global(
        r.supercompression_global_data(),
        h.level_count.max(1) as usize,
    )
    .map_err(broken)?;
    let pixels =
        basis::decode_etc1s(&g, level.data, (w, ht), 1 + alpha as usize).map_err(broken)?;
    Ok(gltf::image::Data {
        pixels,
        format: if alpha { F::R8G8B8A8 } else { F::R8G8B8 },
        width: w,
        height: ht,
    })
}

/// Basis Universal UASTC (LDR 4×4), uncompressed or Zstandard: level 0 through
/// [`basis::decode_uastc`]. The DFD's one sample says RGB (channel 0), RGBA (3), RRR (4),
/// RRRG (5) or RG (6); the two with a second value in alpha give RGBA8, the rest RGB8.
fn decode_uastc<D: AsRef<[u8]>>(r: &ktx2::Reader<D>) -> Result<gltf::image::Data, Failure> {
    use gltf::image::Format as F;
    use ktx2::SupercompressionScheme as S;
    let broken = |m: String| Failure::Broken(format!("KTX2 UASTC: {m}"));
    let h = r.header();
    let (w, ht) = check_2d(&h)?;
    let zstd = match h.supercompression_scheme {
        None => false,
        Some(S::Zstandard) => true,
        Some(s) => {
            return Err(Failure::Unsupported(format!(
                "KTX2 UASTC with supercompression scheme {} ({s:?}) is not supported (none or Zstandard are read)",
                s.value()
            )));
        }
    };
    let channels = dfd_channels(r);
    let alpha = match channels.as_slice() {
        [0] | [4] | [6] => false,
        [3] | [5] => true,
        other => {
            return Err(Failure::Unsupported(format!(
                "KTX2 UASTC with DFD channels {other:?}: one sample of RGB, RGBA, RRR, RRRG or RG (0, 3, 4, 5 or 6) is read"
            )));
        }
    };
    let level = r
        .levels()
        .next()
        .ok_or_else(|| broken("the file has no mip level".into()))?;
    let zstd = zstd.then_some(level.uncompressed_byte_length);
    let pixels = basis::decode_uastc(level.data, zstd, (w, ht), alpha).map_err(broken)?;
    Ok(gltf::image::Data {
        pixels,
        format: if alpha { F::R8G8B8A8 } else { F::R8G8B8 },
        width: w,
        height: ht,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_and_percent_decoding() {
        assert_eq!(base64_decode("aGVsbG8=").as_deref(), Some(&b"hello"[..]));
        assert_eq!(base64_decode("aGVsbG8").as_deref(), Some(&b"hello"[..]));
        assert_eq!(
            base64_decode("AAECAw==").as_deref(),
            Some(&[0u8, 1, 2, 3][..])
        );
        assert!(base64_decode("a*b").is_none());
        assert_eq!(percent_decode("a%20b.webp").as_deref(), Some("a b.webp"));
        assert!(percent_decode("%ff").is_none());
    }
}
