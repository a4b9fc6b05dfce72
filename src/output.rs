//! Image files: linear f32 RGB EXR out, EXR/PNG/HDR in (for comparisons).
//!
//! Takes: row-major linear RGB pixels (top row first). Produces: files written atomically —
//! to a temporary file in the same directory, then renamed over the target — so an old
//! output is never left half-overwritten by a failed or interrupted write. Reading gives
//! linear RGB back: EXR and Radiance HDR as stored, 8-bit PNG decoded from sRGB, with a flag
//! saying whether the file was linear to begin with.
//!
//! Reproducible bytes: the same pixels always give the same file, so that `cmp`, content
//! hashes (`specula batch`'s manifest) and caches agree run after run. PNG is so by
//! construction: the parallel encoder below splits the image into bands by its height
//! alone, never by the thread count.
//! EXR is compressed in 64×64 RLE tiles on a thread pool; with the exr crate's default
//! line order (`Unspecified`) each tile was stored in the order its compression finished,
//! and four runs of one render gave files that differed in 133 315 bytes. The tiles are
//! now declared `Increasing`, which makes the crate's writer put them back in index order
//! before they are stored (still compressed in parallel); `tests/batch.rs` writes one image
//! many times, also from several threads at once, and compares the bytes.

use crate::error::{Error, Result};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// Output formats of `render`, chosen by the file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// 8-bit sRGB, tone mapped.
    Png,
    /// Linear radiance, f32.
    Exr,
}

impl Format {
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("png") => Ok(Self::Png),
            Some("exr") => Ok(Self::Exr),
            _ => Err(Error::file(
                path,
                "unsupported output extension (use .png or .exr)",
            )),
        }
    }
}

/// A temporary path beside `path` (same directory, so the rename stays on one file system):
/// `.NAME.tmp` then the process id, a counter and the clock's nanoseconds, so that threads of
/// one process, and processes of different hosts writing to a shared folder (the shards of a
/// batch), never write the same temporary file.
pub fn temp_path(path: &Path) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    path.with_file_name(format!(".{name}.tmp{}.{n}.{nanos:x}", std::process::id()))
}

/// Run `write` on a temporary file beside `path`, then rename it over `path`.
fn atomically(
    path: &Path,
    write: impl FnOnce(&Path) -> std::result::Result<(), String>,
) -> Result<()> {
    if path.file_name().is_none() {
        return Err(Error::file(path, "not a file name"));
    }
    if path.is_dir() {
        return Err(Error::file(path, "is a directory"));
    }
    if let Some(dir) = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty() && !d.is_dir())
    {
        let msg = format!("directory {} does not exist", dir.display());
        return Err(Error::file(path, msg));
    }
    let tmp = temp_path(path);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::file(path, format!("cannot write: {e}")));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::file(path, format!("cannot write: {e}"))
    })
}

/// Write bytes atomically (temporary file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    atomically(path, |tmp| {
        std::fs::write(tmp, bytes).map_err(|e| e.to_string())
    })
}

fn check_len(path: &Path, width: u32, height: u32, n: usize) -> Result<()> {
    if width == 0 || height == 0 || (width as usize) * (height as usize) != n {
        return Err(Error::file(
            path,
            format!("{n} pixels do not make a {width}x{height} image"),
        ));
    }
    Ok(())
}

/// Encode a linear f32 RGB EXR in memory: RLE-compressed 64×64 tiles, stored in increasing
/// order whatever order the threads compress them in, so equal pixels give equal bytes.
/// `path` only names the file in errors.
pub fn encode_exr(path: &Path, width: u32, height: u32, rgb: &[Vec3]) -> Result<Vec<u8>> {
    use exr::prelude::*;
    check_len(path, width, height, rgb.len())?;
    let w = width as usize;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let c = rgb[y * w + x];
        (c.x, c.y, c.z)
    });
    let encoding = Encoding {
        line_order: LineOrder::Increasing,
        ..Encoding::FAST_LOSSLESS
    };
    let image = Image::from_encoded_channels((w, height as usize), encoding, channels);
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| crate::error::Error::file(path, format!("cannot encode EXR: {e}")))?;
    Ok(bytes.into_inner())
}

/// [`encode_exr`] with a fourth channel `A` (straight alpha, one value per pixel): what
/// `--background transparent` writes.
pub fn encode_exr_rgba(
    path: &Path,
    width: u32,
    height: u32,
    rgb: &[Vec3],
    alpha: &[f32],
) -> Result<Vec<u8>> {
    use exr::prelude::*;
    check_len(path, width, height, rgb.len())?;
    check_len(path, width, height, alpha.len())?;
    let w = width as usize;
    let channels = SpecificChannels::rgba(|Vec2(x, y): Vec2<usize>| {
        let c = rgb[y * w + x];
        (c.x, c.y, c.z, alpha[y * w + x])
    });
    let encoding = Encoding {
        line_order: LineOrder::Increasing,
        ..Encoding::FAST_LOSSLESS
    };
    let image = Image::from_encoded_channels((w, height as usize), encoding, channels);
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write()
        .to_buffered(&mut bytes)
        .map_err(|e| crate::error::Error::file(path, format!("cannot encode EXR: {e}")))?;
    Ok(bytes.into_inner())
}

/// Write a linear f32 RGBA EXR ([`encode_exr_rgba`], then [`write_atomic`]).
pub fn write_exr_rgba(
    path: impl AsRef<Path>,
    width: u32,
    height: u32,
    rgb: &[Vec3],
    alpha: &[f32],
) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode_exr_rgba(path, width, height, rgb, alpha)?;
    write_atomic(path, &bytes)
}

/// Write a linear f32 RGB EXR ([`encode_exr`], then [`write_atomic`]).
pub fn write_exr(path: impl AsRef<Path>, width: u32, height: u32, rgb: &[Vec3]) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode_exr(path, width, height, rgb)?;
    write_atomic(path, &bytes)
}

/// How hard PNG encoding compresses. Measured on the 1080p `spheres` image (6.2 MB of RGB8;
/// CPU time per encode from `perf stat -e task-clock` over 10 encodes, png 0.18 on one core
/// of the loaded 2-core machine): fdeflate + Paeth through the `png` crate 8.7 ms and
/// 927 KB; `Best` (zlib level 9, adaptive filter) 765 ms and 702 KB. The `image` crate's
/// default that this replaced (fdeflate, adaptive filter) took 9.9 ms for 975 KB: Paeth on
/// every row is both smaller and faster here than choosing a filter per row. `Fast` is now
/// the same coding split into bands on all cores ([`encode_png_px`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PngCompression {
    /// Fast (fdeflate's coding, Paeth filter, bands on every core): the default.
    #[default]
    Fast,
    /// Smallest files (zlib's highest level, adaptive filter, one thread): ~90× slower.
    Best,
}

/// Encode an 8-bit RGB PNG in memory (already encoded values, row-major). `path` only names
/// the file in errors.
pub fn encode_png(
    path: &Path,
    width: u32,
    height: u32,
    rgb8: &[u8],
    compression: PngCompression,
) -> Result<Vec<u8>> {
    encode_png_px(path, width, height, 3, rgb8, compression)
}

/// Encode an 8-bit PNG of `channels` = 3 (RGB) or 4 (RGBA, straight alpha) interleaved
/// values per pixel, row-major. `Fast` runs [`deflate_bands`] on the rayon pool; `Best` the
/// `png` crate's zlib at its highest level.
pub fn encode_png_px(
    path: &Path,
    width: u32,
    height: u32,
    channels: usize,
    px: &[u8],
    compression: PngCompression,
) -> Result<Vec<u8>> {
    let color = match channels {
        3 => png::ColorType::Rgb,
        4 => png::ColorType::Rgba,
        _ => return Err(Error::file(path, format!("{channels} channels per pixel"))),
    };
    check_len(path, width, height, px.len() / channels)?;
    if !px.len().is_multiple_of(channels) {
        return Err(Error::file(path, "pixel data is not whole pixels"));
    }
    if compression == PngCompression::Fast {
        return Ok(png_fast(width, height, channels, px));
    }
    let mut bytes = Vec::with_capacity(px.len() / 4);
    let mut e = png::Encoder::new(&mut bytes, width, height);
    e.set_color(color);
    e.set_depth(png::BitDepth::Eight);
    e.set_compression(png::Compression::High);
    e.set_filter(png::Filter::Adaptive);
    e.write_header()
        .and_then(|mut w| {
            w.write_image_data(px)?;
            w.finish()
        })
        .map_err(|e| Error::file(path, format!("cannot encode PNG: {e}")))?;
    Ok(bytes)
}

/// A PNG file of [`deflate_bands`]' zlib stream: signature, IHDR, one IDAT, IEND — the
/// stream written straight into the file's buffer (no copy of it).
fn png_fast(width: u32, height: u32, channels: usize, px: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(px.len() / 5 + 1024);
    out.extend_from_slice(&[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n']);
    let mut ihdr = [0u8; 13];
    ihdr[..4].copy_from_slice(&width.to_be_bytes());
    ihdr[4..8].copy_from_slice(&height.to_be_bytes());
    // Bit depth 8; colour type 2 (RGB) or 6 (RGBA); deflate; adaptive filtering; no interlace.
    ihdr[8..].copy_from_slice(&[8, if channels == 4 { 6 } else { 2 }, 0, 0, 0]);
    chunk(&mut out, b"IHDR", |o| o.extend_from_slice(&ihdr));
    chunk(&mut out, b"IDAT", |o| {
        deflate_bands_into(o, width, height, channels, px)
    });
    chunk(&mut out, b"IEND", |_| {});
    out
}

/// Append a PNG chunk whose data `fill` appends: length, type, data, CRC-32.
fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], fill: impl FnOnce(&mut Vec<u8>)) {
    let at = out.len();
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(kind);
    fill(out);
    let len = (out.len() - at - 8) as u32;
    out[at..at + 4].copy_from_slice(&len.to_be_bytes());
    let crc = crc32fast::hash(&out[at + 4..]);
    out.extend_from_slice(&crc.to_be_bytes());
}

/// Rows per band of [`deflate_bands`] for an image `height` rows high: about 16 bands, at
/// least 8 rows each. A function of the size alone, so the bytes never depend on the
/// number of threads.
pub fn band_rows(height: u32) -> usize {
    (height as usize).div_ceil(16).max(8)
}

/// The zlib stream of a PNG's filtered rows, compressed band by band in parallel.
///
/// Each band of [`band_rows`] rows is Paeth-filtered (its first row against the raw row
/// above it, as a decoder sees it) and coded as one deflate block with fdeflate's fixed
/// code for filtered image data (literals, and runs of zeros as distance-1 matches: what
/// `png::Compression::Fast` does, ported here because fdeflate writes only whole zlib
/// streams). Every band but the last then ends with an empty stored block, which brings the
/// stream to a byte boundary (a zlib "sync flush"), so the bands' bytes simply concatenate.
/// The Adler-32 of the whole is combined from the bands' own. Measured (1080p `spheres`,
/// see docs/performance.md, "Cold CLI"): the same size as the one-thread fdeflate file
/// within a few hundred bytes, in half the wall time on 2 cores.
pub fn deflate_bands(width: u32, height: u32, channels: usize, px: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    deflate_bands_into(&mut out, width, height, channels, px);
    out
}

/// [`deflate_bands`], appended to `out`. Each band filters one row at a time into a small
/// reused buffer and codes it at once (the coder's state runs on across rows), so no
/// filtered copy of the image is made (its fresh pages cost more than its arithmetic in a
/// cold process).
pub fn deflate_bands_into(out: &mut Vec<u8>, width: u32, height: u32, channels: usize, px: &[u8]) {
    use rayon::prelude::*;
    let stride = width as usize * channels;
    let rows = band_rows(height);
    let bands: Vec<(Vec<u8>, u32, usize)> = px
        .par_chunks(stride * rows)
        .enumerate()
        .map(|(b, band)| {
            let first = b * rows;
            let last = first + rows >= height as usize;
            let mut coder = BlockCoder::new(last, band.len() / 5 + 64);
            let mut filtered = vec![0u8; stride + 1];
            let mut adler = simd_adler32::Adler32::new();
            for (r, row) in band.chunks(stride).enumerate() {
                let y = first + r;
                let prev = (y > 0).then(|| &px[(y - 1) * stride..y * stride]);
                paeth_row(prev, row, channels, &mut filtered);
                adler.write(&filtered);
                coder.feed(&filtered);
            }
            (
                coder.finish(),
                adler.finish(),
                band.len() + band.len() / stride,
            )
        })
        .collect();
    out.reserve(bands.iter().map(|b| b.0.len()).sum::<usize>() + 6);
    out.extend_from_slice(&[0x78, 0x01]);
    let mut adler = 1u32;
    for (coded, a, len) in &bands {
        out.extend_from_slice(coded);
        adler = adler32_combine(adler, *a, *len);
    }
    out.extend_from_slice(&adler.to_be_bytes());
}

/// The Adler-32 of a concatenation from the parts' (zlib's `adler32_combine`).
pub fn adler32_combine(a1: u32, a2: u32, len2: usize) -> u32 {
    const BASE: u64 = 65521;
    let rem = len2 as u64 % BASE;
    let (s1a, s2a) = ((a1 & 0xffff) as u64, (a1 >> 16) as u64);
    let (s1b, s2b) = ((a2 & 0xffff) as u64, (a2 >> 16) as u64);
    let s1 = (s1a + s1b + BASE - 1) % BASE;
    let s2 = (s2a + s2b + rem * s1a % BASE + BASE - rem) % BASE;
    ((s2 << 16) | s1) as u32
}

/// PNG filter type 4 (Paeth) of one row into `out` (the type byte, then the row).
fn paeth_row(prev: Option<&[u8]>, row: &[u8], bpp: usize, out: &mut [u8]) {
    out[0] = 4;
    let out = &mut out[1..];
    match prev {
        // No row above: the predictor sees zeros there, and Paeth is the left neighbour.
        None => {
            out[..bpp].copy_from_slice(&row[..bpp]);
            for i in bpp..row.len() {
                out[i] = row[i].wrapping_sub(row[i - bpp]);
            }
        }
        Some(up) => {
            for i in 0..bpp {
                out[i] = row[i].wrapping_sub(up[i]);
            }
            for i in bpp..row.len() {
                out[i] = row[i].wrapping_sub(paeth(row[i - bpp], up[i], up[i - bpp]));
            }
        }
    }
}

#[inline(always)]
fn paeth(a: u8, b: u8, c: u8) -> u8 {
    let (ia, ib, ic) = (a as i16, b as i16, c as i16);
    let pa = (ib - ic).abs();
    let pb = (ia - ic).abs();
    let pc = (ia + ib - 2 * ic).abs();
    // The spec's `pa <= pb && pa <= pc → a, else pb <= pc → b, else c`, as two selects
    // (no branch: the row loop vectorises).
    let (ab, pab) = if pa <= pb { (a, pa) } else { (b, pb) };
    if pab <= pc { ab } else { c }
}

/// fdeflate 0.3's fixed literal/length code lengths, tuned for filtered PNG rows (MIT OR
/// Apache-2.0, the image-rs developers; copied because the crate keeps them private). The
/// block header below declares exactly this code, and one distance code (distance 1).
const HUFFMAN_LENGTHS: [u8; 286] = [
    2, 3, 4, 5, 5, 6, 6, 7, 7, 7, 8, 8, 8, 8, 8, 9, 9, 9, 9, 9, 9, 9, 10, 10, 10, 10, 10, 10, 10,
    10, 10, 11, 11, 11, 11, 11, 11, 11, 11, 11, 11, 11, 11, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 11, 11, 11, 11, 11, 11, 11,
    11, 11, 11, 10, 11, 10, 10, 10, 10, 10, 10, 10, 10, 10, 9, 9, 9, 9, 9, 8, 9, 8, 8, 8, 8, 8, 7,
    7, 7, 6, 6, 6, 5, 4, 3, 12, 12, 12, 9, 9, 11, 10, 11, 11, 10, 11, 11, 11, 11, 11, 11, 12, 11,
    12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 9,
];

/// The dynamic block header (after the 2-byte zlib header) that declares
/// [`HUFFMAN_LENGTHS`]: 51 bytes and 5 bits, BFINAL in bit 0 of the first byte (fdeflate's).
const BLOCK_HEADER: [u8; 52] = [
    237, 192, 3, 160, 36, 89, 150, 198, 241, 255, 119, 238, 141, 200, 204, 167, 114, 75, 99, 174,
    109, 219, 182, 109, 219, 182, 109, 219, 182, 109, 105, 140, 158, 150, 74, 175, 158, 50, 51, 34,
    238, 249, 118, 183, 106, 122, 166, 135, 59, 107, 213, 15,
];

/// Canonical (bit-reversed, LSB-first) codes of a set of lengths, as deflate stores them.
const fn huffman_codes(lengths: &[u8; 286]) -> [u16; 286] {
    let mut codes = [0u16; 286];
    let mut code = 0u32;
    let mut len = 1;
    while len <= 15 {
        let mut i = 0;
        while i < 286 {
            if lengths[i] == len {
                codes[i] = (code as u16).reverse_bits() >> (16 - len);
                code += 1;
            }
            i += 1;
        }
        code <<= 1;
        len += 1;
    }
    codes
}
const HUFFMAN_CODES: [u16; 286] = huffman_codes(&HUFFMAN_LENGTHS);

/// Deflate length symbols 257..=285: base length and extra bits.
const LEN_BASE: [u16; 29] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 13, 15, 17, 19, 23, 27, 31, 35, 43, 51, 59, 67, 83, 99, 115, 131,
    163, 195, 227, 258,
];
const LEN_EXTRA: [u8; 29] = [
    0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3, 4, 4, 4, 4, 5, 5, 5, 5, 0,
];

/// Little-endian bit writer into a byte vector.
struct Bits {
    out: Vec<u8>,
    acc: u64,
    n: u32,
}

impl Bits {
    #[inline(always)]
    fn put(&mut self, bits: u64, n: u32) {
        // n ≤ 24 at every call site and self.n < 32 between calls: no bit is lost.
        self.acc |= bits << self.n;
        self.n += n;
        if self.n >= 32 {
            self.out.extend_from_slice(&(self.acc as u32).to_le_bytes());
            self.acc >>= 32;
            self.n -= 32;
        }
    }
    /// Pad with zero bits to a byte boundary and write what is left.
    fn align(&mut self) {
        let bytes = self.n.div_ceil(8);
        self.out
            .extend_from_slice(&self.acc.to_le_bytes()[..bytes as usize]);
        self.acc = 0;
        self.n = 0;
    }
    #[inline(always)]
    fn literal(&mut self, b: u8) {
        self.put(
            HUFFMAN_CODES[b as usize] as u64,
            HUFFMAN_LENGTHS[b as usize] as u32,
        );
    }
    /// Two literals in one write (≤ 24 bits).
    #[inline(always)]
    fn literal2(&mut self, a: u8, b: u8) {
        let na = HUFFMAN_LENGTHS[a as usize] as u32;
        let bits = HUFFMAN_CODES[a as usize] as u64 | ((HUFFMAN_CODES[b as usize] as u64) << na);
        self.put(bits, na + HUFFMAN_LENGTHS[b as usize] as u32);
    }
    /// A run of `run` ≥ 1 zero bytes: a literal zero, then distance-1 matches.
    fn zeros(&mut self, run: u32) {
        self.literal(0);
        let mut run = run - 1;
        while run >= 258 {
            // Length 258 (symbol 285), then the one-bit distance code `0`.
            self.put(HUFFMAN_CODES[285] as u64, HUFFMAN_LENGTHS[285] as u32 + 1);
            run -= 258;
        }
        if run >= 3 {
            let s = LEN_BASE.partition_point(|&b| b as u32 <= run) - 1;
            let sym = 257 + s;
            let n = HUFFMAN_LENGTHS[sym] as u32;
            let bits = n + LEN_EXTRA[s] as u32 + 1;
            // A short run is cheaper as zero literals (2 bits each) than as a match.
            if bits < run * HUFFMAN_LENGTHS[0] as u32 {
                let extra = (run - LEN_BASE[s] as u32) as u64;
                // Length code, its extra bits, then the distance code `0`.
                self.put(HUFFMAN_CODES[sym] as u64 | (extra << n), bits);
                return;
            }
        }
        for _ in 0..run {
            self.literal(0);
        }
    }
}

/// One deflate block with fdeflate's fixed code, fed in pieces: final, or followed by an
/// empty stored block (a byte-aligned end, so that the next band's block can follow).
struct BlockCoder {
    w: Bits,
    /// Zero bytes seen and not yet coded.
    run: u32,
    last: bool,
}

impl BlockCoder {
    fn new(last: bool, capacity: usize) -> Self {
        let mut w = Bits {
            out: Vec::with_capacity(capacity),
            acc: 0,
            n: 0,
        };
        let mut header = BLOCK_HEADER;
        if !last {
            header[0] &= !1;
        }
        w.out.extend_from_slice(&header[..51]);
        w.put(header[51] as u64, 5);
        Self { w, run: 0, last }
    }

    fn feed(&mut self, data: &[u8]) {
        let (w, mut run) = (&mut self.w, self.run);
        let mut chunks = data.chunks_exact(8);
        for chunk in &mut chunks {
            let word = u64::from_le_bytes(chunk.try_into().expect("8 bytes"));
            if word == 0 {
                run += 8;
                continue;
            }
            // Leading zero bytes of this chunk continue the run; trailing ones start the next.
            let lead = (word.trailing_zeros() / 8) as usize;
            let trail = (word.leading_zeros() / 8) as usize;
            if run + lead as u32 > 0 {
                w.zeros(run + lead as u32);
            }
            let mut lits = chunk[lead..8 - trail].chunks_exact(2);
            for p in &mut lits {
                w.literal2(p[0], p[1]);
            }
            for &b in lits.remainder() {
                w.literal(b);
            }
            run = trail as u32;
        }
        for &b in chunks.remainder() {
            if b == 0 {
                run += 1;
            } else {
                if run > 0 {
                    w.zeros(run);
                    run = 0;
                }
                w.literal(b);
            }
        }
        self.run = run;
    }

    fn finish(mut self) -> Vec<u8> {
        let w = &mut self.w;
        if self.run > 0 {
            w.zeros(self.run);
        }
        // End of block.
        w.put(HUFFMAN_CODES[256] as u64, HUFFMAN_LENGTHS[256] as u32);
        if !self.last {
            // An empty stored block: BFINAL 0, BTYPE 00, pad to a byte, LEN 0, NLEN 0xffff.
            w.put(0, 3);
            w.align();
            w.out.extend_from_slice(&[0, 0, 0xff, 0xff]);
        } else {
            w.align();
        }
        self.w.out
    }
}

/// [`encode_png`] with the default (fast) compression.
pub fn encode_png_rgb8(path: &Path, width: u32, height: u32, rgb8: &[u8]) -> Result<Vec<u8>> {
    encode_png(path, width, height, rgb8, PngCompression::Fast)
}

/// Write an 8-bit RGB PNG ([`encode_png`], then [`write_atomic`]).
pub fn write_png(
    path: impl AsRef<Path>,
    width: u32,
    height: u32,
    rgb8: &[u8],
    compression: PngCompression,
) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode_png(path, width, height, rgb8, compression)?;
    write_atomic(path, &bytes)
}

/// Write an 8-bit PNG of 3 or 4 channels ([`encode_png_px`], then [`write_atomic`]).
pub fn write_png_px(
    path: impl AsRef<Path>,
    width: u32,
    height: u32,
    channels: usize,
    px: &[u8],
    compression: PngCompression,
) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode_png_px(path, width, height, channels, px, compression)?;
    write_atomic(path, &bytes)
}

/// Write an 8-bit RGB PNG with the default compression ([`write_png`]).
pub fn write_png_rgb8(path: impl AsRef<Path>, width: u32, height: u32, rgb8: &[u8]) -> Result<()> {
    write_png(path, width, height, rgb8, PngCompression::Fast)
}

/// What is drawn where no geometry covers a pixel (`--background`, TOML `[render]
/// background`).
///
/// `Env` (the default) draws the environment as before: images are unchanged. The other two
/// switch the environment's background off in the shader (so those pixels are not even
/// shaded) and are applied after the tone map, by the triangle ids of the frame:
/// `Transparent` writes RGBA with straight alpha = the pixel's coverage (255 covered, 0
/// where only background; EXR gains an `A` channel), `Colour` writes the given sRGB bytes
/// exactly — a user who asks for `#808080` finds 128 in the PNG whatever the exposure and
/// tone curve (an EXR gets the colour decoded to linear, also untouched by exposure).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Background {
    #[default]
    Env,
    Transparent,
    /// sRGB-encoded 8-bit colour, as written `#rrggbb`.
    Colour([u8; 3]),
}

impl Background {
    /// `env`, `transparent` or `#rrggbb` (hex digits, either case). The error names the value.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s {
            "env" => return Ok(Self::Env),
            "transparent" => return Ok(Self::Transparent),
            _ => {}
        }
        let bad = || format!("unknown background '{s}' (one of: env, transparent, #rrggbb)");
        let hex = s.strip_prefix('#').ok_or_else(bad)?;
        if hex.len() != 6 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(bad());
        }
        let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).map_err(|_| bad());
        Ok(Self::Colour([byte(0)?, byte(2)?, byte(4)?]))
    }

    /// Linear RGB of a `Colour` (sRGB decoded), for linear outputs (EXR).
    pub fn linear(self) -> Option<Vec3> {
        match self {
            Self::Colour(c) => Some(Vec3::from_array(
                c.map(|v| srgb_to_linear(v as f32 / 255.0)),
            )),
            _ => None,
        }
    }
}

impl std::fmt::Display for Background {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Env => write!(f, "env"),
            Self::Transparent => write!(f, "transparent"),
            Self::Colour([r, g, b]) => write!(f, "#{r:02x}{g:02x}{b:02x}"),
        }
    }
}

/// sRGB transfer function, encoded [0, 1] → linear.
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear [0, 1] → sRGB encoded.
#[inline]
pub fn linear_to_srgb(c: f32) -> f32 {
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// Read an image as linear RGB: (width, height, pixels, was_linear). EXR and .hdr are linear;
/// PNG (8 or 16 bit) is sRGB and decoded to linear. The format comes from the extension.
pub fn read_image(path: impl AsRef<Path>) -> Result<(u32, u32, Vec<Vec3>, bool)> {
    let path = path.as_ref();
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "exr" => {
            if !path.is_file() {
                return Err(Error::file(path, "no such file"));
            }
            let img = exr::prelude::read_first_rgba_layer_from_file(
                path,
                |res, _| (res.width(), vec![Vec3::ZERO; res.width() * res.height()]),
                |(w, px): &mut (usize, Vec<Vec3>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
                    px[pos.y() * *w + pos.x()] = Vec3::new(r, g, b);
                },
            )
            .map_err(|e| Error::file(path, format!("cannot read EXR: {e}")))?;
            let size = img.layer_data.size;
            let (_, px) = img.layer_data.channel_data.pixels;
            Ok((size.width() as u32, size.height() as u32, px, true))
        }
        "png" | "hdr" => {
            let img = image::open(path)
                .map_err(|e| Error::file(path, format!("cannot read image: {e}")))?;
            let (w, h) = (img.width(), img.height());
            if ext == "hdr" {
                let px = img
                    .into_rgb32f()
                    .pixels()
                    .map(|p| Vec3::new(p[0], p[1], p[2]))
                    .collect();
                Ok((w, h, px, true))
            } else {
                let px = img
                    .into_rgb32f()
                    .pixels()
                    .map(|p| {
                        Vec3::new(
                            srgb_to_linear(p[0]),
                            srgb_to_linear(p[1]),
                            srgb_to_linear(p[2]),
                        )
                    })
                    .collect();
                Ok((w, h, px, false))
            }
        }
        _ => Err(Error::file(
            path,
            "unknown image format (expected .exr, .png or .hdr)",
        )),
    }
}
