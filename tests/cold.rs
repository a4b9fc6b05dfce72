//! The cold CLI's output stages: the parallel PNG encoder, the resolve's lanes, and the
//! `--background` modes (issue #15 target 4, issue #18 output).

use crate::common::{Rng, assert_error, builtin, temp_dir};
use specula::internals::env::ibl::{Ibl, IblSettings};
use specula::internals::output::{self, Background, PngCompression};
use specula::internals::render::{self, Frame, RenderOptions};
use specula::internals::scene::{NO_TRIANGLE, Scene, Tonemap};
use specula::internals::shade::ImageLight;
use specula::internals::{resolve, tonemap};
use std::process::Command;

/// Pixels with what image rows have: smooth gradients, flat runs, zero runs and noise.
fn test_pixels(w: u32, h: u32, ch: usize, seed: u64) -> Vec<u8> {
    let mut rng = Rng(seed);
    let mut px = Vec::with_capacity((w * h) as usize * ch);
    for y in 0..h {
        for x in 0..w {
            for c in 0..ch {
                let v = match (x / 7 + y / 5) % 4 {
                    0 => 0,
                    1 => ((x * 3 + y + c as u32 * 40) % 256) as u8,
                    2 => 200,
                    _ => (rng.next_u64() >> 56) as u8,
                };
                px.push(v);
            }
        }
    }
    px
}

fn decode_png(bytes: &[u8]) -> (u32, u32, png::ColorType, Vec<u8>) {
    let mut r = png::Decoder::new(std::io::Cursor::new(bytes))
        .read_info()
        .expect("png header");
    let mut buf = vec![0; r.output_buffer_size().expect("size")];
    let info = r.next_frame(&mut buf).expect("png frame");
    buf.truncate(info.buffer_size());
    (info.width, info.height, info.color_type, buf)
}

#[test]
fn fast_png_round_trips_at_every_size() {
    let sizes = [
        (1, 1),
        (1, 9),
        (2, 1),
        (3, 3),
        (7, 13),
        (31, 8),
        (33, 17),
        (64, 64),
        (97, 130),
        (255, 7),
        (256, 129),
    ];
    for (w, h) in sizes {
        for ch in [3usize, 4] {
            let px = test_pixels(w, h, ch, (w * 1000 + h) as u64);
            let bytes = output::encode_png_px(
                std::path::Path::new("t.png"),
                w,
                h,
                ch,
                &px,
                PngCompression::Fast,
            )
            .unwrap();
            let (dw, dh, color, got) = decode_png(&bytes);
            assert_eq!((dw, dh), (w, h));
            let want = if ch == 4 {
                png::ColorType::Rgba
            } else {
                png::ColorType::Rgb
            };
            assert_eq!(color, want);
            assert!(got == px, "{w}x{h}x{ch}: png crate decodes other pixels");
            // The image crate (what `specula compare` reads with) agrees.
            let img = image::load_from_memory(&bytes).expect("image crate decodes");
            let raw = if ch == 4 {
                img.into_rgba8().into_raw()
            } else {
                img.into_rgb8().into_raw()
            };
            assert!(raw == px, "{w}x{h}x{ch}: image crate decodes other pixels");
        }
    }
}

#[test]
fn best_png_is_smaller_and_decodes_the_same() {
    let (w, h) = (120, 90);
    let px = test_pixels(w, h, 3, 3);
    let p = std::path::Path::new("t.png");
    let fast = output::encode_png(p, w, h, &px, PngCompression::Fast).unwrap();
    let best = output::encode_png(p, w, h, &px, PngCompression::Best).unwrap();
    assert!(best.len() < fast.len(), "{} vs {}", best.len(), fast.len());
    assert!(decode_png(&best).3 == px);
}

#[test]
fn resolve_lanes_match_the_scalar_encoder_on_every_lane() {
    let mut rng = Rng(11);
    let mut vals: Vec<f32> = vec![
        0.0,
        -0.0,
        -1.0,
        1e-8,
        0.18,
        0.5,
        1.0,
        7.0,
        1e6,
        3e38,
        f32::MAX,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
    ];
    vals.extend((0..2000).map(|_| rng.range(0.0, 1.0).powi(3) * 20.0));
    // Lengths that leave every remainder of 8, so both the 8-lane body and the scalar tail run.
    for len in [vals.len(), vals.len() - 1, vals.len() - 3, 7, 1] {
        let src = &vals[..len];
        for op in [Tonemap::None, Tonemap::Aces, Tonemap::Reinhard] {
            for ev in [-2.0f32, 0.0, 1.5] {
                let scale = ev.exp2();
                let mut got = vec![0u8; len];
                tonemap::encode_values(src, &mut got, scale, op);
                for (k, (&x, &g)) in src.iter().zip(&got).enumerate() {
                    let want = tonemap::encode_pixel(glam::Vec3::splat(x), scale, op)[0];
                    assert_eq!(
                        g,
                        want,
                        "lane {} of value {k} ({x}), {op:?}, ev {ev}",
                        k % 8
                    );
                }
            }
        }
    }
}

fn small_ibl(s: &Scene) -> Ibl {
    Ibl::uncached(
        &s.environment,
        &IblSettings {
            face_size: 32,
            prefilter_samples: 64,
            ..Default::default()
        },
    )
    .unwrap()
}

fn frame(s: &Scene, ibl: &Ibl) -> Frame {
    let (w, h) = (s.image.width, s.image.height);
    render::render(
        s,
        w,
        h,
        Some(ibl as &dyn ImageLight),
        RenderOptions::ALL_SKIPS,
    )
    .0
}

#[test]
fn resolve_equals_the_scalar_encoder_pixel_for_pixel() {
    // 150 px: a partial border tile column and a partial last band of rows.
    let s = builtin("spheres", 150, 83);
    let ibl = small_ibl(&s);
    let f = frame(&s, &ibl);
    let got = resolve::resolve(&f, 0.5, Tonemap::Aces);
    let want: Vec<u8> = f
        .linear()
        .iter()
        .flat_map(|c| tonemap::encode_pixel(*c, 0.5f32.exp2(), Tonemap::Aces))
        .collect();
    assert!(got == want);
}

#[test]
fn background_modes_replace_only_uncovered_pixels() {
    let mut s = builtin("spheres", 96, 54);
    let ibl = small_ibl(&s);
    let env = frame(&s, &ibl);
    let ids = env.id_rows();
    let covered = ids.iter().filter(|&&i| i != NO_TRIANGLE).count();
    assert!(
        covered > 0 && covered < ids.len(),
        "need both kinds of pixel"
    );
    let (e, t) = (s.image.exposure, s.image.tonemap);
    let want_env = resolve::resolve(&env, e, t);
    let (rgb, ch) = resolve::resolve_background(&env, e, t, Background::Env);
    assert_eq!(ch, 3);
    assert!(rgb == want_env, "env must be today's image");

    for bg in [
        Background::Transparent,
        Background::Colour([0x80, 0x12, 0xfe]),
    ] {
        s.background = bg;
        let f = frame(&s, &ibl);
        assert_eq!(f.id_rows(), ids, "{bg}: visibility changed");
        let (px, ch) = resolve::resolve_background(&f, e, t, bg);
        for (i, id) in ids.iter().enumerate() {
            let p = &px[i * ch..i * ch + ch];
            let shaded = &want_env[i * 3..i * 3 + 3];
            match (bg, *id == NO_TRIANGLE) {
                (Background::Transparent, true) => assert_eq!(p, [0, 0, 0, 0], "pixel {i}"),
                (Background::Transparent, false) => {
                    assert_eq!(&p[..3], shaded, "pixel {i}");
                    assert_eq!(p[3], 255, "pixel {i}");
                }
                (Background::Colour(c), true) => assert_eq!(p, c, "pixel {i}"),
                (_, false) => assert_eq!(p, shaded, "pixel {i}"),
                _ => unreachable!(),
            }
        }
    }
}

#[test]
fn background_parses_and_names_bad_values() {
    assert_eq!(Background::parse("env"), Ok(Background::Env));
    assert_eq!(
        Background::parse("transparent"),
        Ok(Background::Transparent)
    );
    assert_eq!(
        Background::parse("#80FFa0"),
        Ok(Background::Colour([0x80, 0xff, 0xa0]))
    );
    for bad in [
        "", "#", "#12345", "#1234567", "#12345g", "808080", "#+12345", "Env",
    ] {
        let e = Background::parse(bad).unwrap_err();
        assert!(e.contains(&format!("'{bad}'")) && !e.contains('\n'), "{e}");
    }
    assert_eq!(
        Background::Colour([0x80, 0x12, 0xfe]).to_string(),
        "#8012fe"
    );
    let lin = Background::Colour([255, 0, 128]).linear().unwrap();
    assert!(lin.x == 1.0 && lin.y == 0.0 && (lin.z - 0.2158605).abs() < 1e-6);
}

fn specula(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_specula"))
        .args(args)
        .env("SPECULA_CACHE_DIR", temp_dir("cold_cli_cache"))
        .output()
        .expect("run specula")
}

#[test]
fn cli_background_png_and_exr() {
    let d = temp_dir("cold_cli_background");
    let out = |n: &str| d.join(n).to_string_lossy().into_owned();
    let size = ["--width", "64", "--height", "36", "-q"];
    let run = |o: &str, extra: &[&str]| {
        let mut a = vec!["render", "spheres", "-o", o];
        a.extend_from_slice(&size);
        a.extend_from_slice(extra);
        let r = specula(&a);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    };
    run(&out("default.png"), &[]);
    run(&out("env.png"), &["--background", "env"]);
    run(&out("grey.png"), &["--background", "#808080"]);
    run(&out("alpha.png"), &["--background", "transparent"]);
    run(&out("alpha.exr"), &["--background", "transparent"]);
    let read = |n: &str| decode_png(&std::fs::read(d.join(n)).unwrap());
    let (_, _, _, def) = read("default.png");
    assert!(
        def == read("env.png").3,
        "--background env must be the default image"
    );
    let (_, _, color, grey) = read("grey.png");
    assert_eq!(color, png::ColorType::Rgb);
    let (_, _, color, rgba) = read("alpha.png");
    assert_eq!(color, png::ColorType::Rgba);
    let (mut empty, mut full) = (0, 0);
    for i in 0..64 * 36 {
        match rgba[i * 4 + 3] {
            0 => {
                empty += 1;
                assert_eq!(&grey[i * 3..i * 3 + 3], [128, 128, 128], "pixel {i}");
            }
            255 => {
                full += 1;
                assert_eq!(grey[i * 3..i * 3 + 3], def[i * 3..i * 3 + 3], "pixel {i}");
                assert_eq!(rgba[i * 4..i * 4 + 3], def[i * 3..i * 3 + 3], "pixel {i}");
            }
            a => panic!("pixel {i}: alpha {a} (one sample per pixel: 0 or 255)"),
        }
    }
    assert!(empty > 0 && full > 0);
    // The EXR has an A channel with the same coverage.
    let img = exr::prelude::read_first_rgba_layer_from_file(
        d.join("alpha.exr"),
        |res, _| vec![0.0f32; res.width() * res.height()],
        |a: &mut Vec<f32>, pos, (_r, _g, _b, alpha): (f32, f32, f32, f32)| {
            a[pos.y() * 64 + pos.x()] = alpha;
        },
    )
    .unwrap();
    let alpha = &img.layer_data.channel_data.pixels;
    for i in 0..64 * 36 {
        assert_eq!(alpha[i] * 255.0, rgba[i * 4 + 3] as f32, "pixel {i}");
    }
}

#[test]
fn cli_bad_background_is_one_line_naming_the_value() {
    let d = temp_dir("cold_cli_bad_background");
    let o = d.join("o.png").to_string_lossy().into_owned();
    let r = specula(&["render", "spheres", "-o", &o, "--background", "#12345g"]);
    assert_error(&r, &["#12345g", "--background"]);
    let scene = d.join("bg.toml");
    std::fs::write(
        &scene,
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n[render]\nbackground = \"grey\"\n",
    )
    .unwrap();
    let r = specula(&["render", &scene.to_string_lossy(), "-o", &o]);
    assert_error(&r, &["bg.toml", "'grey'"]);
    let r = specula(&[
        "render",
        "spheres",
        "-o",
        &o,
        "--background",
        "transparent",
        "--backend",
        "wgpu",
    ]);
    assert_error(&r, &["--background transparent", "wgpu"]);
}

#[test]
fn toml_background_is_read() {
    let d = temp_dir("cold_toml_background");
    let p = d.join("s.toml");
    std::fs::write(
        &p,
        "[camera]\neye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]\n[render]\nbackground = \"#0a0b0c\"\n",
    )
    .unwrap();
    let s = specula::internals::scene::load(&p.to_string_lossy()).unwrap();
    assert_eq!(s.background, Background::Colour([10, 11, 12]));
}
