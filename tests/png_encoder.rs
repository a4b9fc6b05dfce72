//! The default PNG encoder (`output::pngenc` + `output::deflate`) writes files that other
//! decoders read back exactly: the `image` crate (png + fdeflate) for the pixels, `flate2`
//! (miniz) for the zlib stream itself: two inflaters written independently of ours and of
//! each other. Each SIMD helper it uses is checked against its scalar twin.

use crate::common::Rng;
use flate2::read::ZlibDecoder;
use specula::internals::output::deflate::{canonical_codes, code_lengths, find_runs};
use specula::internals::output::pngenc::{self, adler32_combine};
use specula::internals::simd::{
    eq_prev_mask32, eq_prev_mask32_scalar, paeth_filter_row16, paeth_predict,
};
use std::io::Read;

/// Test images of `channels` bytes a pixel: smooth gradients (long runs after the filter),
/// noise (no runs: every byte a literal), all zeros (runs only), and a mix of flat bands
/// and noise (runs that start and end at every offset).
fn image(kind: &str, w: usize, h: usize, channels: usize, seed: u64) -> Vec<u8> {
    let mut rng = Rng(seed | 1);
    let mut px = vec![0u8; w * h * channels];
    for y in 0..h {
        for x in 0..w {
            for c in 0..channels {
                let i = (y * w + x) * channels + c;
                px[i] = match kind {
                    "smooth" => ((x * 255 / w.max(1)) as u8).wrapping_add((y / 3 + c * 40) as u8),
                    "noise" => rng.next_u64() as u8,
                    "zero" => 0,
                    // Smooth with one noisy byte in ~400: residuals nearly all small, every
                    // byte value present but rare, so the unlimited Huffman tree is deeper
                    // than the coder's 12-bit limit and the length-limiting path is taken.
                    "sparse" => {
                        let r = rng.next_u64();
                        if r.is_multiple_of(400) {
                            (r >> 32) as u8
                        } else {
                            ((x * 255 / w.max(1)) as u8).wrapping_add((y / 3 + c * 40) as u8)
                        }
                    }
                    _ => {
                        if (x / 7 + y / 5) % 3 == 0 {
                            rng.next_u64() as u8
                        } else {
                            (c * 60) as u8
                        }
                    }
                };
            }
        }
    }
    px
}

/// Decode with the `image` crate (an independent PNG decoder and inflater).
fn decode(bytes: &[u8]) -> (u32, u32, usize, Vec<u8>) {
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .expect("our PNG decodes");
    let (w, h) = (img.width(), img.height());
    let ch = img.color().channel_count() as usize;
    (w, h, ch, img.into_bytes())
}

/// The IDAT payload (the zlib stream) of a PNG, chunks concatenated; every chunk's CRC
/// checked on the way.
fn idat(bytes: &[u8]) -> Vec<u8> {
    assert_eq!(
        &bytes[..8],
        &[137, 80, 78, 71, 13, 10, 26, 10],
        "PNG signature"
    );
    let mut at = 8;
    let mut z = Vec::new();
    while at < bytes.len() {
        let len = u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        let kind = &bytes[at + 4..at + 8];
        let data = &bytes[at + 8..at + 8 + len];
        let crc = u32::from_be_bytes(bytes[at + 8 + len..at + 12 + len].try_into().unwrap());
        let mut h = crc32fast::Hasher::new();
        h.update(kind);
        h.update(data);
        assert_eq!(
            h.finalize(),
            crc,
            "CRC of chunk {:?}",
            std::str::from_utf8(kind)
        );
        if kind == b"IDAT" {
            z.extend_from_slice(data);
        }
        at += 12 + len;
    }
    z
}

/// Every row as the Paeth filter of the PNG specification defines it, written out
/// byte by byte (filter type 4 first).
fn paeth_rows_scalar(px: &[u8], w: usize, h: usize, bpp: usize) -> Vec<u8> {
    let stride = w * bpp;
    let mut out = Vec::with_capacity(h * (stride + 1));
    for y in 0..h {
        out.push(4);
        for x in 0..stride {
            let get = |yy: Option<usize>, xx: Option<usize>| match (yy, xx) {
                (Some(yy), Some(xx)) => px[yy * stride + xx],
                _ => 0,
            };
            let up = y.checked_sub(1);
            let left = x.checked_sub(bpp);
            let p = paeth_predict(get(Some(y), left), get(up, Some(x)), get(up, left));
            out.push(px[y * stride + x].wrapping_sub(p));
        }
    }
    out
}

#[test]
fn png_roundtrips_through_two_independent_decoders() {
    // Sizes: 1×1, odd widths, heights that are not a multiple of the encoder's band
    // (a 1001×97 RGB image is several bands of ~87 rows), a single row, RGBA.
    let sizes = [
        (1, 1),
        (3, 2),
        (17, 5),
        (255, 33),
        (1001, 97),
        (640, 1),
        (1, 300),
    ];
    for (i, &(w, h)) in sizes.iter().enumerate() {
        for channels in [3usize, 4] {
            for kind in ["smooth", "noise", "zero", "mixed", "sparse"] {
                let px = image(kind, w, h, channels, i as u64 * 31 + channels as u64);
                let png = pngenc::encode(w as u32, h as u32, channels, &px);
                let (dw, dh, dch, back) = decode(&png);
                assert_eq!(
                    (dw, dh, dch),
                    (w as u32, h as u32, channels),
                    "{kind} {w}x{h}"
                );
                assert_eq!(back, px, "{kind} {w}x{h}x{channels}: pixels differ");
                // The zlib stream alone, through miniz: the filtered rows, exactly.
                let mut raw = Vec::new();
                ZlibDecoder::new(&idat(&png)[..])
                    .read_to_end(&mut raw)
                    .expect("zlib stream inflates (header, blocks, Adler-32)");
                assert_eq!(
                    raw,
                    paeth_rows_scalar(&px, w, h, channels),
                    "{kind} {w}x{h}"
                );
            }
        }
    }
}

#[test]
fn png_of_a_rendered_frame_is_smaller_than_the_png_crates_fast_setting() {
    // The claim of docs/performance.md "PNG": smaller files than `png` + fdeflate. A
    // smooth image with a noisy band stands in for a frame (gradient background, a
    // textured object): if the coder's Huffman codes were poor (e.g. flat), this fails.
    let (w, h) = (480usize, 270usize);
    let mut px = image("smooth", w, h, 3, 7);
    let noise = image("noise", w, h, 3, 9);
    for y in 100..140 {
        for x in 0..w * 3 {
            px[y * w * 3 + x] = px[y * w * 3 + x].wrapping_add(noise[y * w * 3 + x] >> 5);
        }
    }
    let ours = pngenc::encode(w as u32, h as u32, 3, &px);
    let mut theirs = Vec::new();
    let mut e = png::Encoder::new(&mut theirs, w as u32, h as u32);
    e.set_color(png::ColorType::Rgb);
    e.set_depth(png::BitDepth::Eight);
    e.set_compression(png::Compression::Fast);
    e.set_filter(png::Filter::Paeth);
    let mut wr = e.write_header().unwrap();
    wr.write_image_data(&px).unwrap();
    wr.finish().unwrap();
    assert!(
        ours.len() < theirs.len(),
        "ours {} bytes, png crate fast {} bytes",
        ours.len(),
        theirs.len()
    );
}

#[test]
fn paeth_filter_row16_matches_the_scalar_predictor() {
    let mut rng = Rng(0x5eed);
    for n in [0usize, 1, 2, 3, 4, 15, 16, 17, 31, 33, 100, 3 * 67] {
        for bpp in [3usize, 4] {
            let raw: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            let prior: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            let mut out = vec![0u8; n];
            paeth_filter_row16(&raw, &prior, bpp, &mut out);
            for x in 0..n {
                let (a, c) = if x >= bpp {
                    (raw[x - bpp], prior[x - bpp])
                } else {
                    (0, 0)
                };
                let want = raw[x].wrapping_sub(paeth_predict(a, prior[x], c));
                assert_eq!(out[x], want, "n {n} bpp {bpp} x {x}");
            }
        }
    }
    // The predictor itself against the specification's worked rule on every (a, b, c)
    // with a step of 5 (ties in the order a, b, c).
    for a in (0..=255u8).step_by(5) {
        for b in (0..=255u8).step_by(5) {
            for c in (0..=255u8).step_by(5) {
                let p = a as i32 + b as i32 - c as i32;
                let (pa, pb, pc) = (
                    (p - a as i32).abs(),
                    (p - b as i32).abs(),
                    (p - c as i32).abs(),
                );
                let want = if pa <= pb && pa <= pc {
                    a
                } else if pb <= pc {
                    b
                } else {
                    c
                };
                assert_eq!(paeth_predict(a, b, c), want, "{a} {b} {c}");
            }
        }
    }
}

#[test]
fn eq_prev_mask32_matches_scalar() {
    let mut rng = Rng(77);
    // Bytes from a 3-symbol alphabet: many equal neighbours, at every bit position.
    let data: Vec<u8> = (0..300).map(|_| (rng.next_u64() % 3) as u8).collect();
    for i in 1..=data.len() - 32 {
        assert_eq!(
            eq_prev_mask32(&data, i),
            eq_prev_mask32_scalar(&data, i),
            "at {i}"
        );
    }
}

#[test]
fn find_runs_is_the_greedy_run_list() {
    // The definition written out: scan left to right; at i, the run is the bytes equal to
    // data[i - 1] (at most 258); taken when at least 6 long, else step one byte.
    fn greedy(data: &[u8]) -> Vec<(usize, usize)> {
        let mut runs = Vec::new();
        let mut i = 1;
        while i < data.len() {
            let len = data[i..]
                .iter()
                .take(258)
                .take_while(|&&b| b == data[i - 1])
                .count();
            if len >= 6 {
                runs.push((i, len));
                i += len;
            } else {
                i += 1;
            }
        }
        runs
    }
    let mut rng = Rng(4242);
    for case in 0..40 {
        // Stretches of repeats of random lengths (1..600, past the 258 cap) and noise.
        let mut data = Vec::new();
        while data.len() < 3000 {
            let b = (rng.next_u64() % 4) as u8;
            let len = 1 + (rng.next_u64() % if case % 2 == 0 { 12 } else { 600 }) as usize;
            data.extend(std::iter::repeat_n(b, len));
        }
        assert_eq!(find_runs(&data), greedy(&data), "case {case}");
    }
    assert_eq!(find_runs(&[]), vec![]);
    assert_eq!(find_runs(&[9; 7]), vec![(1, 6)]);
}

#[test]
fn adler32_combine_equals_the_checksum_of_the_whole() {
    let mut rng = Rng(99);
    let data: Vec<u8> = (0..200_000).map(|_| rng.next_u64() as u8).collect();
    let whole = {
        let mut a = simd_adler32::Adler32::new();
        a.write(&data);
        a.finish()
    };
    for cut in [0usize, 1, 5552, 65_521, 100_000, 199_999, 200_000] {
        let sum = |d: &[u8]| {
            let mut a = simd_adler32::Adler32::new();
            a.write(d);
            a.finish()
        };
        let (a, b) = data.split_at(cut);
        assert_eq!(
            adler32_combine(sum(a), sum(b), b.len()),
            whole,
            "cut at {cut}"
        );
    }
}

/// A code for `freq` is within `limit`, complete (Kraft sum exactly 1: every inflater
/// accepts it) and gives a length to exactly the used symbols.
fn assert_complete_and_limited(freq: &[u32], lens: &[u8], limit: u8) {
    assert!(lens.iter().all(|&l| l <= limit), "{lens:?}");
    let kraft: f64 = lens
        .iter()
        .filter(|&&l| l > 0)
        .map(|&l| 0.5f64.powi(l as i32))
        .sum();
    assert!((kraft - 1.0).abs() < 1e-12, "Kraft sum {kraft}");
    for (s, &f) in freq.iter().enumerate() {
        assert_eq!(f > 0, lens[s] > 0, "symbol {s}: used iff coded");
    }
}

#[test]
fn huffman_codes_are_prefix_free_and_length_limited() {
    // Fibonacci-like counts force an unlimited tree ~40 deep: the limit must hold, the
    // code must stay complete (Kraft sum exactly 1) and no code may prefix another.
    let mut freq = vec![0u32; 286];
    let (mut a, mut b) = (1u32, 1u32);
    for f in freq.iter_mut().take(40) {
        *f = a;
        (a, b) = (b, a.saturating_add(b));
    }
    freq[100] = 3;
    let lens = code_lengths(&freq, 15);
    assert_complete_and_limited(&freq, &lens, 15);
    let codes = canonical_codes(&lens);
    let coded: Vec<(u32, u8)> = (0..286)
        .filter(|&s| lens[s] > 0)
        .map(|s| (codes[s], lens[s]))
        .collect();
    for (i, &(ci, li)) in coded.iter().enumerate() {
        for &(cj, lj) in &coded[i + 1..] {
            // Codes are stored bit-reversed (LSB first): a prefix is a match of the low bits.
            let l = li.min(lj) as u32;
            let mask = (1u32 << l) - 1;
            assert_ne!(ci & mask, cj & mask, "one code prefixes another");
        }
    }
}

#[test]
fn huffman_codes_at_the_12_bit_limit_stay_near_optimal() {
    // A frame-like literal histogram: counts falling geometrically from 2^20 (residual 0)
    // to 1 over all 256 byte values, plus a few length symbols — an unlimited tree ~20
    // deep. At the encoder's 12-bit limit (two literals per pair-table entry) the code
    // must be complete, limited, and cost little over the unlimited optimum.
    let mut freq = vec![0u32; 286];
    for (b, f) in freq.iter_mut().enumerate().take(256) {
        *f = ((1u64 << 20) >> (b / 12).min(20)).max(1) as u32;
    }
    freq[256] = 1;
    freq[260] = 500;
    freq[284] = 40;
    let unlimited = code_lengths(&freq, 30);
    assert!(
        *unlimited.iter().max().unwrap() > 12,
        "the case must need limiting"
    );
    let lens = code_lengths(&freq, 12);
    assert_complete_and_limited(&freq, &lens, 12);
    let cost = |l: &[u8]| -> f64 { freq.iter().zip(l).map(|(&f, &l)| f as f64 * l as f64).sum() };
    let (c12, cu) = (cost(&lens), cost(&unlimited));
    // Measured on this case (the excess is printed): 1.0112 for the clamp + Kraft
    // repayment; halving all counts until the tree fits (the earlier rule, ~10 rebuilds)
    // gives 1.0073 (a Python Huffman, 2026-12-18). 1.5% allowed: a flat or badly repaid
    // code (e.g. all lengths 9) costs several times that.
    println!("12-bit code costs {:.4}x the unlimited one", c12 / cu);
    assert!(c12 <= 1.015 * cu, "12-bit {c12} bits vs unlimited {cu}");
}
