//! The default PNG encoder: Paeth filter and deflate in row bands on all cores.
//!
//! Takes: 8-bit RGB or RGBA pixels, row-major. Produces: the bytes of a PNG file (IHDR, one
//! IDAT, IEND).
//!
//! Why this way: the `png` crate's fastest setting (fdeflate + Paeth) is one thread, 7.4 ms
//! of CPU for a 1080p frame — more than the resolve and most of a warm CLI run's tail. Here
//! the image is cut into bands of ~256 KiB of filtered rows; each band is filtered (SIMD
//! Paeth, `simd::paeth_filter_row16`; every row's filter reads only input bytes, so bands
//! need nothing from each other but their previous input row), checksummed (Adler-32,
//! `simd-adler32`) and coded (`deflate.rs`: its own Huffman code per band) on the rayon
//! pool, then the pieces are joined: a zlib header, the bands' byte-aligned deflate blocks
//! in order, and the Adler-32 of the whole stream combined from the bands' sums. Matches
//! never reach into an earlier band, so each band is independent; the cost is a block
//! header and a 5-byte sync flush per band. The bands run as about two rayon jobs per
//! thread, each job making its scratch (filter rows, bit writer, the coder's 256 KiB pair
//! table) once. Measured sizes and times: docs/performance.md, "PNG" and "Fourth pass:
//! PNG".

use super::deflate::{BitWriter, compress_band};
use crate::simd::paeth_filter_row16;
use rayon::prelude::*;

/// Target filtered bytes per band: small enough that a band stays in a core's L2 between
/// the coder's two passes and that 2 cores get many bands to balance, large enough that the
/// per-band header is noise (~100 bytes against tens of KB coded).
const BAND_BYTES: usize = 256 << 10;

const ADLER_MOD: u32 = 65_521;

/// Adler-32 of `A ‖ B` from `adler(A)`, `adler(B)` and `len(B)`: with `a` = 1 + Σ bytes and
/// `b` = Σ of the running `a` after each byte, `a(AB) = a(A) + a(B) − 1` and
/// `b(AB) = b(A) + b(B) + len(B)·(a(A) − 1)` (mod 65521).
pub fn adler32_combine(first: u32, second: u32, len_second: usize) -> u32 {
    let m = ADLER_MOD as u64;
    let (a1, b1) = ((first & 0xffff) as u64, (first >> 16) as u64);
    let (a2, b2) = ((second & 0xffff) as u64, (second >> 16) as u64);
    let n = len_second as u64 % m;
    let a = (a1 + a2 + m - 1) % m;
    let b = (b1 + b2 + n * ((a1 + m - 1) % m)) % m;
    (b << 16 | a) as u32
}

/// One band's output.
struct Band {
    deflate: Vec<u8>,
    adler: u32,
    len: usize,
}

/// Filter rows `y0..y1` into `out` (each row: the filter type byte 4, then the filtered
/// bytes). `out` is a worker's reused scratch: after its first band it is neither
/// allocated nor zeroed again.
fn filter_band(px: &[u8], stride: usize, bpp: usize, y0: usize, y1: usize, out: &mut Vec<u8>) {
    out.resize((y1 - y0) * (stride + 1), 0);
    for (k, dst) in out.chunks_exact_mut(stride + 1).enumerate() {
        let y = y0 + k;
        let raw = &px[y * stride..(y + 1) * stride];
        dst[0] = 4;
        if y == 0 {
            paeth_filter_row16(raw, &vec![0u8; stride], bpp, &mut dst[1..]);
        } else {
            paeth_filter_row16(raw, &px[(y - 1) * stride..y * stride], bpp, &mut dst[1..]);
        }
    }
}

/// Encode `px` (`channels` = 3 or 4 bytes per pixel, row-major, `width·height` pixels; the
/// caller checks the sizes) as a PNG.
pub fn encode(width: u32, height: u32, channels: usize, px: &[u8]) -> Vec<u8> {
    let (w, h) = (width as usize, height as usize);
    let stride = w * channels;
    let rows = (BAND_BYTES / (stride + 1)).clamp(1, h.max(1));
    let nbands = h.div_ceil(rows);
    // About two jobs per thread: each job makes its scratch once (filter rows, writer, pair
    // table: ~0.6 MB of fresh pages), so rayon's default splitting (8 jobs on one thread)
    // paid that several times over.
    let per_job = nbands.div_ceil(2 * rayon::current_num_threads()).max(1);
    let bands: Vec<Band> = (0..nbands)
        .into_par_iter()
        .with_min_len(per_job)
        .map_init(
            || {
                (
                    Vec::new(),
                    BitWriter::with_capacity(BAND_BYTES / 4),
                    Vec::new(),
                )
            },
            |(data, bw, pairs), b| {
                let (y0, y1) = (b * rows, ((b + 1) * rows).min(h));
                filter_band(px, stride, channels, y0, y1, data);
                let mut adler = simd_adler32::Adler32::new();
                adler.write(data);
                bw.clear();
                compress_band(data, b + 1 == nbands, bw, pairs);
                Band {
                    deflate: bw.written().to_vec(),
                    adler: adler.finish(),
                    len: data.len(),
                }
            },
        )
        .collect();
    // A zero-height image still needs one (final, empty) block.
    let empty = if bands.is_empty() {
        let mut bw = BitWriter::with_capacity(8);
        compress_band(&[], true, &mut bw, &mut Vec::new());
        bw.finish()
    } else {
        Vec::new()
    };
    let mut adler = 1u32;
    for b in &bands {
        adler = adler32_combine(adler, b.adler, b.len);
    }
    let pieces = || std::iter::once(&empty[..]).chain(bands.iter().map(|b| &b.deflate[..]));
    let idat_len = 2 + pieces().map(<[u8]>::len).sum::<usize>() + 4;

    let mut out = Vec::with_capacity(idat_len + 64);
    out.extend_from_slice(&[137, 80, 78, 71, 13, 10, 26, 10]);
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    // Bit depth 8; colour type 2 (RGB) or 6 (RGBA); deflate, adaptive filters, no interlace.
    ihdr.extend_from_slice(&[8, if channels == 4 { 6 } else { 2 }, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    // zlib header: deflate with a 32 KiB window, no dictionary, "fastest" level; the check
    // bits make 0x7801 a multiple of 31.
    let zlib_head = [0x78u8, 0x01];
    let zlib_tail = adler.to_be_bytes();
    if idat_len <= 1 << 30 {
        // One IDAT, the bands' pieces copied once, straight into the file (was: joined into
        // a zlib stream, then copied into the chunk: two more fresh ~0.8 MB buffers at 1080p).
        out.extend_from_slice(&(idat_len as u32).to_be_bytes());
        let body = out.len();
        out.extend_from_slice(b"IDAT");
        out.extend_from_slice(&zlib_head);
        for p in pieces() {
            out.extend_from_slice(p);
        }
        out.extend_from_slice(&zlib_tail);
        let crc = crc32fast::hash(&out[body..]);
        out.extend_from_slice(&crc.to_be_bytes());
    } else {
        // PNG chunks hold at most 2³¹ − 1 bytes; the zlib stream spans several IDATs.
        let mut idat = Vec::with_capacity(idat_len);
        idat.extend_from_slice(&zlib_head);
        for p in pieces() {
            idat.extend_from_slice(p);
        }
        idat.extend_from_slice(&zlib_tail);
        for piece in idat.chunks(1 << 30) {
            chunk(&mut out, b"IDAT", piece);
        }
    }
    chunk(&mut out, b"IEND", &[]);
    out
}

/// Append one PNG chunk: length, type, data, CRC-32 of type and data.
fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let mut crc = crc32fast::Hasher::new();
    crc.update(kind);
    crc.update(data);
    out.extend_from_slice(&crc.finalize().to_be_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The file decodes (with the `png` crate) to the pixels at sizes of one and of several
    /// bands, RGB and RGBA, and its one IDAT's length and CRC are right (the decoder
    /// checks the CRC).
    #[test]
    fn encoded_png_decodes_to_the_pixels() {
        for (w, h, ch) in [
            (1u32, 1u32, 3usize),
            (37, 5, 4),
            (300, 700, 3),
            (1001, 97, 4),
        ] {
            let px: Vec<u8> = (0..w as usize * h as usize * ch)
                .map(|i| ((i * 7 + i / 301) % 251) as u8 & if i % 5 == 0 { 0xff } else { 0x0f })
                .collect();
            let file = encode(w, h, ch, &px);
            let mut dec = png::Decoder::new(std::io::Cursor::new(&file[..]));
            dec.ignore_checksums(false);
            let mut r = dec.read_info().expect("PNG header");
            let mut got = vec![0u8; r.output_buffer_size().expect("size")];
            let info = r.next_frame(&mut got).expect("PNG data");
            assert_eq!((info.width, info.height), (w, h));
            assert!(got[..info.buffer_size()] == px[..], "{w}x{h}x{ch}");
            let idats = file.windows(4).filter(|k| *k == b"IDAT").count();
            assert_eq!(idats, 1, "{w}x{h}x{ch}");
        }
    }
}
