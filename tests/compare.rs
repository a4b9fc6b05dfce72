//! Image comparison: metrics on known differences, errors on bad input, the heat map.

use glam::Vec3;
use specula::internals::compare::{
    Metrics, RELMSE_EPS, compare, compare_files, heatmap_png, tonemap_srgb8,
};
use specula::internals::output::{read_image, write_exr, write_png_rgb8};

/// A 64×48 image with structure: a gradient, a bright square and some HDR values.
fn test_image() -> (u32, u32, Vec<Vec3>) {
    let (w, h) = (64u32, 48u32);
    let mut px = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let g = x as f32 / w as f32;
            let sq = (20..36).contains(&x) && (12..28).contains(&y);
            px.push(if sq {
                Vec3::new(4.0, 3.0, 2.5)
            } else {
                Vec3::new(g, 0.5 * g + 0.1, 0.3)
            });
        }
    }
    (w, h, px)
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("specula-cmp-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn compare_identical_images_have_zero_error() {
    let (w, h, img) = test_image();
    let (m, map) = compare(&img, &img, w, h).unwrap();
    assert_eq!(m.rmse, 0.0);
    assert_eq!(m.relmse, 0.0);
    assert!(m.psnr.is_infinite());
    assert_eq!(
        (m.flip_mean, m.flip_p50, m.flip_p95, m.flip_p99),
        (0.0, 0.0, 0.0, 0.0)
    );
    assert_eq!(map.len(), (w * h) as usize);
    assert!(m.to_json().contains("\"psnr\": null"));
}

#[test]
fn compare_known_perturbation_gives_expected_metrics() {
    let (w, h, r) = test_image();
    // Add +δ to every channel of every other pixel: RMSE = δ/√2 exactly.
    let delta = 0.05f32;
    let t: Vec<Vec3> = r
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if i % 2 == 0 {
                *c + Vec3::splat(delta)
            } else {
                *c
            }
        })
        .collect();
    let (m, map) = compare(&r, &t, w, h).unwrap();
    let want_rmse = delta as f64 / 2f64.sqrt();
    assert!(
        (m.rmse - want_rmse).abs() < 1e-6,
        "rmse {} vs {want_rmse}",
        m.rmse
    );
    // peak = max of the reference = 4.0
    let want_psnr = 20.0 * (4.0 / want_rmse).log10();
    assert!(
        (m.psnr - want_psnr).abs() < 1e-4,
        "psnr {} vs {want_psnr}",
        m.psnr
    );
    let mut rel = 0.0;
    for (i, c) in r.iter().enumerate() {
        if i % 2 == 0 {
            for k in 0..3 {
                rel += (delta as f64).powi(2) / ((c[k] as f64).powi(2) + RELMSE_EPS);
            }
        }
    }
    rel /= 3.0 * r.len() as f64;
    // t − r is rounded in f32, so agreement to 1e-6 relative.
    assert!(
        (m.relmse - rel).abs() < 1e-6 * rel,
        "relmse {} vs {rel}",
        m.relmse
    );
    // A visible high-frequency pattern: FLIP sees it, the percentiles are ordered.
    assert!(
        m.flip_mean > 0.005 && m.flip_mean < 0.5,
        "flip mean {}",
        m.flip_mean
    );
    assert!(m.flip_p50 <= m.flip_p95 && m.flip_p95 <= m.flip_p99 && m.flip_p99 <= 1.0);
    assert!(map.iter().all(|e| (0.0..=1.0).contains(e)));
    // The same pattern twice as strong: RMSE doubles exactly, FLIP grows.
    let t2: Vec<Vec3> = r
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if i % 2 == 0 {
                *c + Vec3::splat(2.0 * delta)
            } else {
                *c
            }
        })
        .collect();
    let (m2, _) = compare(&r, &t2, w, h).unwrap();
    assert!(
        (m2.rmse - 2.0 * m.rmse).abs() < 1e-6,
        "{} vs 2 × {}",
        m2.rmse,
        m.rmse
    );
    assert!(
        m2.flip_mean > m.flip_mean,
        "FLIP {} should exceed {}",
        m2.flip_mean,
        m.flip_mean
    );
    let rep = m.report();
    assert!(rep.contains("RMSE") && rep.contains("FLIP") && !rep.contains('\n'));
    let json = m.to_json();
    for key in [
        "rmse",
        "psnr",
        "relmse",
        "flip_mean",
        "flip_p50",
        "flip_p95",
        "flip_p99",
    ] {
        assert!(json.contains(&format!("\"{key}\": ")), "{json}");
    }
}

#[test]
fn compare_size_mismatch_and_nan_are_errors() {
    let (w, h, r) = test_image();
    let e = compare(&r, &r[..r.len() - 1], w, h)
        .unwrap_err()
        .to_string();
    assert!(e.contains("size") && !e.contains('\n'), "{e}");
    assert!(compare(&r, &r, w + 1, h).is_err());
    assert!(compare(&[], &[], 0, 0).is_err());
    let mut bad = r.clone();
    bad[70].y = f32::NAN;
    let e = compare(&r, &bad, w, h).unwrap_err().to_string();
    assert!(e.contains("non-finite") && e.contains("(6, 1)"), "{e}");
    // Files of different sizes: an error that names the test file.
    let (a, b) = (tmp("a.exr"), tmp("b.exr"));
    write_exr(&a, w, h, &r).unwrap();
    write_exr(&b, 8, 8, &r[..64]).unwrap();
    let e = compare_files(&a, &b).unwrap_err().to_string();
    assert!(e.contains("b.exr") && e.contains("8x8"), "{e}");
}

#[test]
fn compare_files_exr_and_png_round_trip() {
    let (w, h, r) = test_image();
    let exr = tmp("r.exr");
    write_exr(&exr, w, h, &r).unwrap();
    let (rw, rh, back, linear) = read_image(&exr).unwrap();
    assert_eq!((rw, rh, linear), (w, h, true));
    assert_eq!(back, r, "EXR is lossless f32");
    // PNG: 8-bit sRGB, decoded to linear; values in [0, 1] come back within quantisation.
    let ldr: Vec<Vec3> = r.iter().map(|c| c.min(Vec3::ONE)).collect();
    let bytes: Vec<u8> = ldr
        .iter()
        .flat_map(|c| [c.x, c.y, c.z])
        .map(|x| (specula::internals::output::linear_to_srgb(x) * 255.0).round() as u8)
        .collect();
    let png = tmp("r.png");
    write_png_rgb8(&png, w, h, &bytes).unwrap();
    let (_, _, back, linear) = read_image(&png).unwrap();
    assert!(!linear);
    for (a, b) in back.iter().zip(&ldr) {
        assert!((*a - *b).abs().max_element() < 0.01, "{a} vs {b}");
    }
    let (m, _, mw, mh) = compare_files(&exr, &exr).unwrap();
    assert_eq!((m.rmse, mw, mh), (0.0, w, h));
    let e = read_image(tmp("missing.exr")).unwrap_err().to_string();
    assert!(e.contains("missing.exr"), "{e}");
    let e = read_image(tmp("x.tga")).unwrap_err().to_string();
    assert!(e.contains("x.tga") && e.contains("format"), "{e}");
    // A truncated EXR is an error, not a panic.
    let trunc = tmp("trunc.exr");
    let data = std::fs::read(&exr).unwrap();
    std::fs::write(&trunc, &data[..data.len() / 3]).unwrap();
    assert!(read_image(&trunc).is_err());
}

#[test]
fn compare_heatmap_png_is_written_with_the_colour_map() {
    let (w, h) = (32u32, 8u32);
    let map: Vec<f32> = (0..w * h)
        .map(|i| (i % w) as f32 / (w - 1) as f32)
        .collect();
    let path = tmp("heat.png");
    heatmap_png(&path, &map, w, h).unwrap();
    let img = image::open(&path).unwrap().into_rgb8();
    assert_eq!(img.dimensions(), (w, h));
    let (lo, hi) = (img.get_pixel(0, 0), img.get_pixel(w - 1, 0));
    let lum = |p: &image::Rgb<u8>| p[0] as u32 + p[1] as u32 + p[2] as u32;
    assert!(
        lum(lo) < 60 && lum(hi) > 400,
        "magma runs from dark to bright: {lo:?} → {hi:?}"
    );
    assert!(heatmap_png(&path, &map[1..], w, h).is_err());
}

#[test]
fn compare_tonemap_is_aces_then_srgb() {
    let px = [Vec3::ZERO, Vec3::splat(0.18), Vec3::splat(1e6)];
    let b = tonemap_srgb8(&px);
    assert_eq!(&b[0..3], &[0, 0, 0]);
    assert_eq!(&b[6..9], &[255, 255, 255]);
    // ACES(0.18) = 0.086724 / 0.324932 = 0.26690, sRGB → 0.5534, × 255 → 141
    assert_eq!(b[3], 141);
    let _ = Metrics {
        rmse: 0.0,
        psnr: 0.0,
        relmse: 0.0,
        flip_mean: 0.0,
        flip_p50: 0.0,
        flip_p95: 0.0,
        flip_p99: 0.0,
    };
}
